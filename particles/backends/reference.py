"""The NumPy reference backend: the oracle every GPU kernel is tested against.

Each function mirrors one kernel of kernels/particles_kernel_impl.cuh with the
same conventions: the hash wraps each grid coordinate with ``& (side - 1)``,
the sort is stable, an empty cell has ``cellStart = 0xffffffff``, and collide
writes each particle's new velocity to its original (unsorted) slot with w = 0.
The arithmetic is float32, one operation at a time in the kernels' order, so
that with the module compiled ``--fmad=false`` the GPU and this backend agree
to the bit.
"""
from __future__ import annotations

import numpy as np

from ..params import SimParams
from .cuda_source import BASE_OPTIONS
from .flags import options as flag_options
from .flags import resolve

EMPTY_CELL = np.uint32(0xFFFFFFFF)
_F = np.float32


def _xyz(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return a[..., 0], a[..., 1], a[..., 2]


class ReferenceBackend:
    """Step functions on host arrays; the kernels' constant memory is ``self.params``."""

    name = "numpy"
    xp = np

    def __init__(self, defines: dict[str, object] | None = None) -> None:
        self.params = SimParams()
        self.defines = dict(defines or {})
        self.options = BASE_OPTIONS + flag_options(self.defines)  # as the cuda module's
        self.flags = resolve(self.defines)

    # -- memory ---------------------------------------------------------------
    def empty(self, shape, dtype) -> np.ndarray:
        return np.empty(shape, dtype=dtype)

    def to_host(self, array) -> np.ndarray:
        return np.array(array, copy=True)

    def copy_from_host(self, dst: np.ndarray, src: np.ndarray, start: int = 0) -> None:
        dst[start:start + len(src)] = src

    def synchronize(self) -> None:
        pass

    def describe(self) -> str:
        return "numpy (CPU reference)"

    # -- the sample's C wrappers ---------------------------------------------
    def set_parameters(self, params: SimParams) -> None:
        self.params = params.copy()

    def integrate_system(self, pos: np.ndarray, vel: np.ndarray, delta_time: float,
                         num_particles: int) -> None:
        p = self.params
        dt = _F(delta_time)
        n = num_particles
        px, py, pz = (pos[:n, k].copy() for k in range(3))
        vx, vy, vz = (vel[:n, k].copy() for k in range(3))
        g = p.gravity.as_array()
        damping = _F(p.globalDamping)

        vx = vx + g[0] * dt
        vy = vy + g[1] * dt
        vz = vz + g[2] * dt
        vx, vy, vz = vx * damping, vy * damping, vz * damping
        px = px + vx * dt
        py = py + vy * dt
        pz = pz + vz * dt

        r = _F(p.particleRadius)
        hi, lo = _F(1.0) - r, _F(-1.0) + r
        bounce = _F(p.boundaryDamping)
        # the kernel's order: x high, x low, y high, z high, z low, y low
        for coord, velc, bound, above in ((px, vx, hi, True), (px, vx, lo, False),
                                          (py, vy, hi, True), (pz, vz, hi, True),
                                          (pz, vz, lo, False), (py, vy, lo, False)):
            hit = coord > bound if above else coord < bound
            coord[hit] = bound
            velc[hit] = velc[hit] * bounce
        pos[:n, 0], pos[:n, 1], pos[:n, 2] = px, py, pz
        vel[:n, 0], vel[:n, 1], vel[:n, 2] = vx, vy, vz

    def calc_grid_pos(self, p: np.ndarray) -> np.ndarray:
        """floorf((p - worldOrigin) / cellSize) as int32, saturating like CUDA's cvt."""
        params = self.params
        origin = params.worldOrigin.as_array()
        cell = params.cellSize.as_array()
        g = np.floor((p[..., :3].astype(_F) - origin) / cell).astype(np.float64)
        g = np.nan_to_num(g, nan=0.0, posinf=2147483647.0, neginf=-2147483648.0)
        return np.clip(g, -2147483648.0, 2147483647.0).astype(np.int64).astype(np.int32)

    def calc_grid_hash(self, grid_pos: np.ndarray) -> np.ndarray:
        size = self.params.gridSize.as_array().astype(np.int64)
        gp = grid_pos.astype(np.int64)
        x = gp[..., 0] & (size[0] - 1)
        y = gp[..., 1] & (size[1] - 1)
        z = gp[..., 2] & (size[2] - 1)
        return ((z * size[1] * size[0] + y * size[0] + x) & 0xFFFFFFFF).astype(np.uint32)

    def calc_hash(self, grid_particle_hash: np.ndarray, grid_particle_index: np.ndarray,
                  pos: np.ndarray, num_particles: int) -> None:
        n = num_particles
        grid_particle_hash[:n] = self.calc_grid_hash(self.calc_grid_pos(pos[:n]))
        grid_particle_index[:n] = np.arange(n, dtype=np.uint32)

    def sort_particles(self, grid_particle_hash: np.ndarray, grid_particle_index: np.ndarray,
                       num_particles: int) -> tuple[np.ndarray, np.ndarray]:
        """Stable sort of (hash, index) by hash; returns the arrays holding the result."""
        n = num_particles
        order = np.argsort(grid_particle_hash[:n], kind="stable")
        grid_particle_hash[:n] = grid_particle_hash[:n][order]
        grid_particle_index[:n] = grid_particle_index[:n][order]
        return grid_particle_hash, grid_particle_index

    def reorder_data_and_find_cell_start(self, cell_start, cell_end, sorted_pos, sorted_vel,
                                         grid_particle_hash, grid_particle_index, old_pos,
                                         old_vel, num_particles: int, num_cells: int) -> None:
        n = num_particles
        hashes = grid_particle_hash[:n]
        cell_start[:num_cells] = EMPTY_CELL
        first = np.ones(n, dtype=bool)
        first[1:] = hashes[1:] != hashes[:-1]
        starts = np.nonzero(first)[0]
        cell_start[hashes[starts]] = starts.astype(np.uint32)
        ends = np.append(starts[1:], n)
        cell_end[hashes[starts]] = ends.astype(np.uint32)
        index = grid_particle_index[:n]
        sorted_pos[:n] = old_pos[index]
        sorted_vel[:n] = old_vel[index]

    def collide_spheres(self, pos_a, pos_b, vel_a, vel_b, radius_a, radius_b, attraction):
        """The DEM pair force, vectorised over the leading axes (float32, kernel order)."""
        p = self.params
        ax, ay, az = _xyz(pos_a)
        bx, by, bz = _xyz(pos_b)
        rx, ry, rz = bx - ax, by - ay, bz - az
        dist = np.sqrt(rx * rx + ry * ry + rz * rz)
        collide_dist = _F(radius_a) + _F(radius_b)
        touching = (dist < collide_dist) & (dist > 0)
        safe = np.where(touching, dist, _F(1.0))
        nx, ny, nz = rx / safe, ry / safe, rz / safe
        uax, uay, uaz = _xyz(vel_a)
        ubx, uby, ubz = _xyz(vel_b)
        wx, wy, wz = ubx - uax, uby - uay, ubz - uaz
        normal_speed = wx * nx + wy * ny + wz * nz
        tx, ty, tz = wx - normal_speed * nx, wy - normal_speed * ny, wz - normal_speed * nz
        spring = -_F(p.spring) * (collide_dist - dist)
        damping, shear, attr = _F(p.damping), _F(p.shear), _F(attraction)
        fx = spring * nx + damping * wx + shear * tx + attr * rx
        fy = spring * ny + damping * wy + shear * ty + attr * ry
        fz = spring * nz + damping * wz + shear * tz + attr * rz
        zero = _F(0.0)
        return np.stack([np.where(touching, fx, zero), np.where(touching, fy, zero),
                         np.where(touching, fz, zero)], axis=-1)

    def collide(self, new_vel, sorted_pos, sorted_vel, grid_particle_index, cell_start, cell_end,
                num_particles: int, num_cells: int) -> None:
        p = self.params
        n = num_particles
        pos = sorted_pos[:n, :3].astype(_F)
        vel = sorted_vel[:n, :3].astype(_F)
        grid_pos = self.calc_grid_pos(pos)
        radius, attraction = _F(p.particleRadius), _F(p.attraction)
        me = np.arange(n)
        force = np.zeros((n, 3), dtype=_F)
        for dz in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    neighbour = grid_pos.astype(np.int64) + np.array([dx, dy, dz])
                    h = self.calc_grid_hash(neighbour)
                    start = cell_start[h]
                    occupied = start != EMPTY_CELL
                    start = np.where(occupied, start, 0).astype(np.int64)
                    count = np.where(occupied, cell_end[h].astype(np.int64) - start, 0)
                    cell_force = np.zeros((n, 3), dtype=_F)
                    for k in range(int(count.max(initial=0))):
                        j = start + k
                        use = (k < count) & (j != me)
                        jj = np.where(use, j, 0)
                        f = self.collide_spheres(pos, sorted_pos[jj, :3], vel, sorted_vel[jj, :3],
                                                 radius, radius, attraction)
                        cell_force = np.where(use[:, None], cell_force + f, cell_force)
                    force = force + cell_force
        if self.flags["PARTICLES_COLLIDER"]:
            collider = np.broadcast_to(p.colliderPos.as_array(), pos.shape)
            force = force + self.collide_spheres(pos, collider, vel, np.zeros_like(vel), radius,
                                                 _F(p.colliderRadius), _F(0.0))
        out = np.zeros((n, 4), dtype=_F)
        out[:, :3] = vel + force
        new_vel[grid_particle_index[:n]] = out
