"""The DEM twins: integrateD, integrateAndHashD, collideSpheres, collideD."""
from __future__ import annotations

import numpy as np

_F = np.float32


def _xyz(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return a[..., 0], a[..., 1], a[..., 2]


class DEMReference:
    """The sample's DEM step functions (float32, one operation at a time in the kernels' order)."""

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
        periods = self._dem_periods()
        origin = p.worldOrigin.as_array()
        # the kernel's order: x high, x low, y high, z high, z low, y low (a periodic axis,
        # PARTICLES_DEM_PERIODIC, wraps into [origin, origin + P) instead)
        for k, coord, velc, bound, above in ((0, px, vx, hi, True), (0, px, vx, lo, False),
                                             (1, py, vy, hi, True), (2, pz, vz, hi, True),
                                             (2, pz, vz, lo, False), (1, py, vy, lo, False)):
            if periods[k] > 0:
                if above:
                    coord -= periods[k] * np.floor((coord - origin[k]) / periods[k])
                continue
            hit = coord > bound if above else coord < bound
            coord[hit] = bound
            velc[hit] = velc[hit] * bounce
        pos[:n, 0], pos[:n, 1], pos[:n, 2] = px, py, pz
        vel[:n, 0], vel[:n, 1], vel[:n, 2] = vx, vy, vz

    def _dem_periods(self) -> np.ndarray:
        """The DEM box's period per axis (float32; 0: walls), the kernels' sphPeriodX/Y/Z
        with PARTICLES_DEM_PERIODIC, else none."""
        p = self.params
        if not self.flags["PARTICLES_DEM_PERIODIC"]:
            return np.zeros(3, dtype=_F)
        return np.array([p.sphPeriodX, p.sphPeriodY, p.sphPeriodZ], dtype=_F)

    def integrate_and_hash(self, pos: np.ndarray, vel: np.ndarray, grid_particle_hash: np.ndarray,
                           grid_particle_index: np.ndarray, delta_time: float,
                           num_particles: int) -> None:
        """integrateAndHashD's twin: integrate_system, then calc_hash of the new positions."""
        self.integrate_system(pos, vel, delta_time, num_particles)
        self.calc_hash(grid_particle_hash, grid_particle_index, pos, num_particles)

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
        periods = self._dem_periods()
        # each of the 27 cells' forces summed on its own, then added to the total: collideD's
        # order of additions (force += collideCell(...)), so the same bits
        for start, count in self.neighbour_cells(grid_pos, cell_start, cell_end, 1):
            cell_force = np.zeros((n, 3), dtype=_F)
            for k in range(int(count.max(initial=0))):
                j = start + k
                use = (k < count) & (j != me)
                jj = np.where(use, j, 0)
                other = sorted_pos[jj, :3].astype(_F)
                for axis in np.nonzero(periods > 0)[0]:  # the image next to pos (demImage)
                    P = periods[axis]
                    other[:, axis] = other[:, axis] - P * np.rint(
                        (other[:, axis] - pos[:, axis]) / P)
                f = self.collide_spheres(pos, other, vel, sorted_vel[jj, :3],
                                         radius, radius, attraction)
                cell_force = np.where(use[:, None], cell_force + f, cell_force)
            force = force + cell_force
        if self.flags["PARTICLES_COLLIDER"]:
            collider = np.array(np.broadcast_to(p.colliderPos.as_array(), pos.shape))
            for axis in np.nonzero(periods > 0)[0]:  # the sphere's image nearest pos
                P = periods[axis]
                collider[:, axis] = collider[:, axis] - P * np.rint(
                    (collider[:, axis] - pos[:, axis]) / P)
            force = force + self.collide_spheres(pos, collider, vel, np.zeros_like(vel), radius,
                                                 _F(p.colliderRadius), _F(0.0))
        out = np.zeros((n, 4), dtype=_F)
        out[:, :3] = vel + force
        new_vel[grid_particle_index[:n]] = out

