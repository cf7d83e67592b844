"""ParticleSystem: the sample's particleSystem.cpp in Python.

A thin class: it owns the particle arrays (on the GPU with the cuda backend,
in host memory with the numpy one), keeps SimParams, and runs one step as
the sample's sequence of kernels::

    set_parameters (only when changed) -> integrate_system -> calc_hash ->
    sort_particles -> reorder_data_and_find_cell_start -> collide

The DEM model is the sample's and dimensionless: box [-1, 1]^3, gravity
0.0003, the collision force used directly as a change of velocity.
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from .. import rng
from ..backends import make_backend
from ..checks import require_float, require_int, require_vector
from ..decomposition import provisional_window
from ..grid import (
    MAX_DOMAIN_CELLS,
    MAX_PARTICLES,
    MAX_WIDE_GRID_CELLS,
    NeighbourGrid,
    check_grid_size,
    grown_capacity,
    hash_cells,
    hash_defines,
)
from ..params import Float3, SimParams, Uint3, params_bytes, params_from_bytes
from .base import Model, require_state

ARRAYS = ("position", "velocity")
CONFIGS = ("grid", "random")
MODEL_BYTES_PER_PARTICLE = 2 * 16  # pos, vel (float4); the grid adds its own


AXES = ("x", "y", "z")
DEM_PERIOD = 2.0  # the box [-1, 1) on a periodic axis


def dem_periods(periodic, sides, cell) -> tuple[float, float, float]:
    """The period of each axis (DEM_PERIOD on the axes named in ``periodic``, else 0), the
    grid checked: the hash's wrap is the periodic image only where the grid spans the box
    exactly (side x cell = 2), and -1, 0, +1 are distinct cells only from 4 cells."""
    if isinstance(periodic, str) or not all(a in AXES for a in periodic) or \
            len(set(periodic)) != len(tuple(periodic)):
        raise ValueError(f"periodic must name distinct axes of {AXES}, got {periodic!r}")
    out = [0.0, 0.0, 0.0]
    for a in periodic:
        k = AXES.index(a)
        span = float(sides[k]) * float(cell[k])
        if sides[k] < 4 or abs(span - DEM_PERIOD) > 1e-6:
            raise ValueError(f"a periodic {a} needs grid side {a} >= 4 with side x cell (one "
                             f"diameter) = the box's {DEM_PERIOD:g}; got side {sides[k]}, cell "
                             f"{float(cell[k]):.6g} (span {span:.6g}); allowed: particle_radius "
                             f"= 1 / grid side {a}")
        out[k] = DEM_PERIOD
    return tuple(out)


class Collider:
    """The sample's collider sphere, moved with the mouse in the desktop program."""

    def __init__(self, system: ParticleSystem):
        self._system = system

    @property
    def position(self) -> np.ndarray:
        return self._system.get_collider_pos()

    @position.setter
    def position(self, pos) -> None:
        self._system.set_collider_pos(pos)

    @property
    def radius(self) -> float:
        return self._system.get_collider_radius()


class ParticleSystem(Model):
    """The sample's ParticleSystem: ``reset``, ``add_sphere``, ``update``, arrays, dumps.

    Parameters
    ----------
    num_particles : int >= 1
    grid_size : int or three ints, powers of two (the sample's 64)
    backend : "auto" (cuda where a GPU is usable, else numpy), "cuda" or "numpy"
    particle_radius : the sample's 1/64; the cell size stays one diameter
    cuda_graph : on the GPU, replay each step as one captured CUDA graph
        (fewer launches from Python; 1.7x faster at 16384 particles, the same
        within 1 % from 262144 up, docs/PERFORMANCE.md); ignored by the numpy backend
    defines : model flags (backends/flags.py), e.g. {"PARTICLES_COLLIDER": 0}
        for a scene without the collider; None builds today's kernels
    fuse_integrate_hash : integrate and hash in one kernel (integrateAndHashD),
        bit-identical to the two; the numpy backend runs its twin
    sort : "radix" (ours, over the key bits in use), "cupy" (cupy's Thrust
        sort) or "auto" (radix below CUPY_SORT_FROM particles, cupy from there,
        the faster of the two as measured); "radix-block" (ours in one block of
        1024 threads for at most 16384 particles, "radix" above: opt-in until it
        is timed on a GPU); "onesweep" (ours, one kernel per digit with decoupled
        look-back, opt-in until timed on a GPU); all stable, so the results are the
        same; the numpy backend always sorts with NumPy. ``self.sort`` says
        which sort runs.
    fast : the grid's fast mode (particles/grid.py): the counting sort into cells, and
        the state kept in cell order between steps (no gather of pos and vel by the
        sorted indices, collideD writes in slot order); get_array, fields, state and
        checkpoints give the particles in their own order as the exact mode does. The
        bits differ from the exact mode's (the order of each cell's force sum); ``sort``
        is not used. The desktop program draws from host copies (no interop).
    fuse_reorder : with sort "onesweep" (exact mode), the sort's last pass also writes
        pos and vel in sorted order and findCellStartD finds the cells from the keys,
        in place of reorderDataAndFindCellStartD (the same bits); other sorts ignore it.
        ``self.fuse_reorder`` says whether it is done
    periodic : axis names ("x", "y", "z") on which the box [-1, 1) is periodic (period 2)
        instead of walled: particles wrap, pairs across the face collide as neighbours
        (the model flag PARTICLES_DEM_PERIODIC, set here when ``defines`` leaves it out);
        each such axis needs grid side x cell (one diameter) = 2, at least 4 cells
    The defaults (graph, fused, auto sort) are the measured fastest choices;
    ``cuda_graph=False, fuse_integrate_hash=False, sort="radix"`` runs the
    sample's kernel sequence launch by launch, with the same bits.
    """

    kind = "dem"
    interior_first = True  # integrate, sort, collide: neighbours only
    color_fields = ("index", "speed")
    supports_interop = True
    takes_spheres = True

    def __init__(self, num_particles: int = 16384, grid_size=64, backend: str = "auto",
                 particle_radius: float = 1.0 / 64.0, cuda_graph: bool = True,
                 defines: dict[str, object] | None = None, fuse_integrate_hash: bool = True,
                 sort: str = "auto", fast: bool = False, periodic=(),
                 grid_window: bool = False, fuse_reorder: bool = True):
        n = require_int("num_particles", num_particles, 1, MAX_PARTICLES)
        # grid_window: a process of a decomposed run, which hashes into a window of the
        # domain (set_grid_sides) that may hold more cells than one grid can
        # (one process hashes up to 2^31 cells in the 32-bit build, as many as a domain)
        self._domain_sides = domain = check_grid_size(
            grid_size, MAX_DOMAIN_CELLS if grid_window else MAX_WIDE_GRID_CELLS)
        radius = require_float("particle_radius", particle_radius, 0.0, 1.0, low_open=True)
        params = SimParams.defaults(n, domain, radius)
        periods = dem_periods(periodic, domain, params.cellSize.as_array())
        if any(periods):
            defines = dict(defines or {})
            if defines.setdefault("PARTICLES_DEM_PERIODIC", 1) != 1:
                raise ValueError(f"periodic axes {tuple(periodic)} need the model flag "
                                 f"PARTICLES_DEM_PERIODIC = 1, got "
                                 f"{defines['PARTICLES_DEM_PERIODIC']!r}")
        params.sphPeriodX, params.sphPeriodY, params.sphPeriodZ = periods
        self.periodic_axes = tuple(bool(v) for v in periods)
        # beyond 2^24 cells (one process's grid, or a domain whose windows may be as wide)
        # the hash multiplies in 32 bits: the same keys, so the same bits, below
        defines = hash_defines(defines, domain, "DEM: ")
        self._hash_cells = hash_cells(defines)
        # a decomposed run's process allocates a window's cells only once its slab is cut
        sides = provisional_window(domain, self.periodic_axes) if grid_window else domain
        params.gridSize = Uint3(*sides)
        params.numCells = sides[0] * sides[1] * sides[2]
        self.fuse_integrate_hash = bool(fuse_integrate_hash)
        self._backend, self.backend_note = make_backend(backend, defines)
        self._num_particles = n
        self.params = params
        self.fast = bool(fast)
        self.supports_interop = not self.fast  # the views' colours are in the particles' order
        self.grid = NeighbourGrid(self._backend, n, sides, np.float32, sort,
                                  model_bytes=MODEL_BYTES_PER_PARTICLE, graph=cuda_graph,
                                  mode=self.grid_mode, max_cells=self._hash_cells,
                                  fuse_reorder=fuse_reorder)
        if self.grid.note:
            self.backend_note += "; " + self.grid.note
        self.sort = self.grid.sort
        self._iterations = 1
        self.timestep = 0.5  # the sample's; step() takes it, update(dt) any other
        self.steps = 0
        self._clock_base = (0, 0.0)  # (steps, time) where the present timestep began
        xp = self._backend.xp
        self._pos = xp.zeros((n, 4), dtype=np.float32)
        self._vel = xp.zeros((n, 4), dtype=np.float32)
        self._store = None  # set_particle_arrays' buffers (a decomposed run's capacity)
        self._params_dirty = True
        self.collider = Collider(self)

    # -- description -----------------------------------------------------------------------
    @property
    def num_particles(self) -> int:
        return self._num_particles

    @property
    def fuse_reorder(self) -> bool:
        """Whether the sort's last pass writes pos and vel in sorted order (sort onesweep)."""
        return self.grid.fuse_reorder

    @property
    def grid_mode(self) -> str:
        return "fast" if self.fast else "exact"

    @property
    def grid_size(self) -> tuple[int, int, int]:
        return self.grid.sides

    @property
    def domain_sides(self) -> tuple[int, int, int]:
        return self._domain_sides

    @property
    def num_cells(self) -> int:
        return self.grid.num_cells

    @property
    def key_bits(self) -> int:
        """Bits of the cell hash that the sort looks at (18 for 64^3)."""
        return self.grid.key_bits

    # -- the step ------------------------------------------------------------------
    def update(self, delta_time: float) -> None:
        """Advance ``iterations`` steps of ``delta_time / iterations`` (one step by default).

        On the GPU every kernel is queued on the current stream: nothing is
        allocated and nothing waits for the device.
        """
        dt = require_float("delta_time", delta_time, 0.0)
        if self._params_dirty:
            self._backend.set_parameters(self.params)
            self._params_dirty = False
        sub_dt = dt / self._iterations
        # the count and the buffers' addresses: a decomposed run hands over new counts
        pos = self._pos
        key = (sub_dt, self._iterations, self._num_particles,
               pos.data.ptr if hasattr(pos.data, "ptr") else pos.ctypes.data)
        self.grid.capture.run(key, lambda: self._step(sub_dt))

    def _step(self, sub_dt: float) -> None:
        """The sample's kernel sequence, ``iterations`` times."""
        b, n, grid = self._backend, self._num_particles, self.grid
        for _ in range(self._iterations):
            if self.fuse_integrate_hash:
                b.integrate_and_hash(self._pos, self._vel, grid.hash, grid.index, sub_dt, n)
            else:
                b.integrate_system(self._pos, self._vel, sub_dt, n)
                grid.hash_particles(self._pos)
            index = grid.sort_and_reorder(self._pos, self._vel)
            if self.fast:  # velocities written in slot order, positions taken from the sort
                b.collide(self._vel, grid.sorted_pos, grid.sorted_vel, grid.slots,
                          grid.cell_start, grid.cell_end, n, grid.num_cells)
                grid.adopt_sorted(self._pos)
                continue
            b.collide(self._vel, grid.sorted_pos, grid.sorted_vel, index, grid.cell_start,
                      grid.cell_end, n, grid.num_cells)

    # -- the model protocol (models/base.py) ---------------------------------------------
    def step_launches(self) -> None:
        """One step(), kernel by kernel (never a graph), parameters uploaded first."""
        if self._params_dirty:
            self._backend.set_parameters(self.params)
            self._params_dirty = False
        self._step(self.timestep / self._iterations)
        self.steps += 1

    def device_arrays(self) -> list:
        own = list(self._store) if self._store is not None else [self._pos, self._vel]
        return own + self.grid.arrays()

    def replace_backend(self, backend) -> None:
        super().replace_backend(backend)
        self._params_dirty = True

    def step(self) -> float:
        """One update(timestep); returns the timestep."""
        self.update(self.timestep)
        self.steps += 1
        return self.timestep

    def set_timestep(self, dt: float) -> None:
        """The step that step() takes from now on (the sample's time step slider)."""
        dt = require_float("timestep", dt, 0.0)
        self._clock_base = (self.steps, self.time)
        self.timestep = dt

    @property
    def time(self) -> float:
        steps, time = self._clock_base
        return time + (self.steps - steps) * self.timestep

    @property
    def last_dt(self) -> float:
        return self.timestep

    def max_dt(self) -> float:
        return self.timestep

    def fields(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(points (N, 3), {velocity, radius, id}) on the host; a DEM particle has no
        density or pressure, so a frame holds none."""
        return self.fields_of({"position": self.get_array("position"),
                               "velocity": self.get_array("velocity")})

    def fields_of(self, arrays: dict) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        pos, vel = arrays["position"], arrays["velocity"]
        n = len(pos)
        ids = arrays["id"] if "id" in arrays else np.arange(n)
        return pos[:, :3].copy(), {"velocity": vel[:, :3].copy(),
                                   "radius": np.full(n, self.params.particleRadius, np.float32),
                                   "id": np.asarray(ids, dtype=np.int32)}

    def frame_metadata(self) -> dict:
        """A frame's field data: the sample's units are those of its box [-1, 1]^3."""
        out = {"model": "DEM", "grid_mode": self.grid_mode,
               "units": ["length: the sample's box [-1, 1] (dimensionless)",
                         "time: the sample's steps times the time step (dimensionless)",
                         "velocity: length per time", "radius: length"]}
        if self.collider is not None:  # the sample's sphere, drawn by `particles movie`
            out.update(collider_position=self.get_collider_pos().astype(np.float64),
                       collider_radius=np.float64(self.get_collider_radius()))
        return out

    def lost(self, points: np.ndarray) -> int:
        """Particles outside the box [-1, 1]^3 or whose position is not finite."""
        finite = np.isfinite(points).all(axis=1)
        inside = (np.abs(points) <= 1.0 + 1e-6).all(axis=1)
        return int((~(finite & inside)).sum())

    def state(self) -> dict[str, np.ndarray]:
        return {"position": self.get_array("position"), "velocity": self.get_array("velocity"),
                "iterations": np.array(self._iterations, dtype=np.int64),
                "steps": np.array(self.steps, dtype=np.int64),
                "timestep": np.array(self.timestep, dtype=np.float64),
                "params": params_bytes(self.params)}

    def load(self, state: dict) -> None:
        like = np.empty((self._num_particles, 4), np.float32)
        pos = require_state(state, "position", like, "checkpoint")
        vel = require_state(state, "velocity", like, "checkpoint")
        self.set_array("position", pos)
        self.set_array("velocity", vel)
        self.set_iterations(int(state["iterations"]))
        self.params = params_from_bytes(state["params"])
        self._params_dirty = True
        self.steps = int(state["steps"])
        if "timestep" in state:
            self.timestep = float(state["timestep"])
        self._clock_base = (0, 0.0)

    def particle_arrays(self) -> dict:
        self._to_particle_order()  # a decomposed run's rows are the particles' order
        return {"position": self._pos, "velocity": self._vel}

    def set_particle_arrays(self, arrays: dict) -> None:
        pos, vel = arrays["position"], arrays["velocity"]
        n = require_int("particle count", len(pos), 1, MAX_PARTICLES)
        if tuple(vel.shape) != (n, 4) or tuple(pos.shape) != (n, 4):
            raise ValueError(f"position and velocity must both be ({n}, 4), got "
                             f"{tuple(pos.shape)} and {tuple(vel.shape)}")
        xp = self._backend.xp
        grid = self.grid
        if n > grid.capacity:  # a capacity with room, so that the next counts fit
            self.grid = grid = grid.rebuilt(n, capacity=grown_capacity(n, grid.capacity))
        grid.resize(n)
        if self._store is None or len(self._store[0]) < grid.capacity:
            self._store = (xp.empty((grid.capacity, 4), np.float32),
                           xp.empty((grid.capacity, 4), np.float32))
        self._num_particles = n
        self._pos, self._vel = self._store[0][:n], self._store[1][:n]
        self._pos[...] = xp.asarray(pos, dtype=np.float32)  # copies: the step is in place
        self._vel[...] = xp.asarray(vel, dtype=np.float32)

    def set_grid_sides(self, sides) -> None:
        """Hash into a grid of these sides from now on (the cells stay the global grid's
        and the hash wraps each axis at its side: a decomposed run's process holds a
        window of its slab and halo); the grid is reallocated only when they change."""
        sides = check_grid_size(sides, self._hash_cells)
        self.params.gridSize = Uint3(*sides)
        self.params.numCells = sides[0] * sides[1] * sides[2]
        self._params_dirty = True
        if sides != self.grid.sides:
            self._to_particle_order()  # a new grid's ids are the identity
            self.grid = self.grid.rebuilt(self._num_particles, sides=sides)

    def halo_stages(self) -> tuple[bool, ...]:
        """collideD, on the positions integrateD has just moved."""
        return (True,) * self._iterations

    def positions(self) -> np.ndarray:
        return self.get_array("position")

    def velocities(self) -> np.ndarray:
        return self.get_array("velocity")

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """The box the views fit: the sample's [-1, 1]^3."""
        return -np.ones(3), np.ones(3)

    @property
    def particle_radius(self) -> float:
        return float(self.params.particleRadius)

    def parameters(self) -> dict:
        """The sample's sliders (initParams): name -> (value, low, high, step, setter)."""
        p = self.params

        def short(v):  # a float32 as its shortest decimal: 0.0003, not 0.00030000001
            return float(np.format_float_positional(np.float32(v), unique=True))
        return {
            "time step": (self.timestep, 0.0, 1.0, 0.01, self.set_timestep),
            "damping": (short(p.globalDamping), 0.0, 1.0, 0.001, self.set_damping),
            "gravity": (-short(p.gravity.y), 0.0, 0.001, 0.0001,
                        lambda g: self.set_gravity(-g)),
            "collide spring": (short(p.spring), 0.0, 1.0, 0.001, self.set_collide_spring),
            "collide damping": (short(p.damping), 0.0, 0.1, 0.001, self.set_collide_damping),
            "collide shear": (short(p.shear), 0.0, 0.1, 0.001, self.set_collide_shear),
            "collide attract": (short(p.attraction), 0.0, 0.1, 0.001,
                                self.set_collide_attraction),
        }

    # -- arrays ------------------------------------------------------------------
    def _array(self, name: str):
        if not isinstance(name, str):
            raise TypeError(f"array name must be a string, one of {ARRAYS}; got {name!r}")
        if name not in ARRAYS:
            raise ValueError(f"array name must be one of {ARRAYS}; got {name!r}")
        return self._pos if name == "position" else self._vel

    def get_array(self, name: str) -> np.ndarray:
        """A host float32 copy of shape (N, 4): "position" (x, y, z, w) or "velocity", in
        the particles' order (the fast mode's cell order mapped back through the ids)."""
        rows = self._backend.to_host(self._array(name))
        if not self.fast:
            return rows
        out = np.empty_like(rows)
        out[self.grid.host_ids()] = rows
        return out

    def _to_particle_order(self) -> None:
        """The fast mode's state back in the particles' order, the ids the identity (before
        rows are written by particle index; nothing to do when they already are)."""
        if not self.fast:
            return
        ids = self.grid.host_ids()
        if np.array_equal(ids, np.arange(len(ids))):
            return
        b = self._backend
        for target in (self._pos, self._vel):
            rows = b.to_host(target)
            ordered = np.empty_like(rows)
            ordered[ids] = rows
            b.copy_from_host(target, ordered)
        b.copy_array(self.grid.ids, self.grid.slots)

    def set_array(self, name: str, data, start: int = 0) -> None:
        """Write rows ``start, start + 1, ...`` of "position" or "velocity" from (k, 4) data."""
        target = self._array(name)
        start = require_int("start", start, 0, self._num_particles - 1)
        values = np.asarray(data)
        if not (np.issubdtype(values.dtype, np.floating)
                or np.issubdtype(values.dtype, np.integer)):
            raise TypeError(f"set_array({name!r}) data must be real numbers (float32 preferred), "
                            f"got dtype {values.dtype}")
        if values.ndim == 1 and values.size % 4 == 0:
            values = values.reshape(-1, 4)
        if values.ndim != 2 or values.shape[1] != 4:
            raise ValueError(f"set_array({name!r}) data must have shape (k, 4), "
                             f"got {np.shape(data)}")
        count = values.shape[0]
        if start + count > self._num_particles:
            raise ValueError(f"set_array({name!r}) rows {start}..{start + count - 1} exceed the "
                             f"{self._num_particles} particles")
        values = values.astype(np.float32)
        self._to_particle_order()
        bad = ~np.isfinite(values)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise ValueError(f"set_array({name!r}) data must be finite; row {row} component "
                             f"{'xyzw'[col]} is {values[row, col]} ({int(bad.any(axis=1).sum())} "
                             f"rows are not finite)")
        self._backend.copy_from_host(target, np.ascontiguousarray(values), start)

    @property
    def position_buffer(self):
        """The backend's own (N, 4) position array (device memory on the GPU)."""
        return self._pos

    def bind_position_buffer(self, buffer, copy: bool = True) -> None:
        """Use ``buffer`` (same backend, (N, 4) float32) as the position array from now on.

        The current positions are copied into it, unless ``copy`` is False:
        then ``buffer`` is taken as it is (the same storage seen at a new
        address, e.g. an OpenGL buffer mapped again, already holds them).
        Drawing code uses this to step in place in an OpenGL buffer mapped
        into CUDA.
        """
        if self.fast:
            raise ValueError("grid mode 'fast' keeps the positions in cell order; an OpenGL "
                             "buffer is drawn in the particles' order: use grid mode 'exact'")
        if tuple(buffer.shape) != (self._num_particles, 4) or buffer.dtype != np.float32:
            raise ValueError(f"position buffer must be float32 of shape ({self._num_particles}, 4),"
                             f" got {buffer.dtype} {tuple(buffer.shape)}")
        if buffer is not self._pos:
            if copy:
                buffer[...] = self._pos
            self._pos = buffer

    # -- initial states ------------------------------------------------------------
    def reset(self, config: str = "grid") -> None:
        """The sample's CONFIG_GRID ("grid", key 1) or CONFIG_RANDOM ("random", key 2).

        "grid" seeds the C library stream with srand(1973) and fills a cube of
        side s = ceil(cbrt(N)) particles spaced one diameter from the corner
        (-1, -1, -1), each jittered by 1 % of the radius: the same floats as
        the C++ sample on Linux. For very large N the cube does not fit the
        box (s * diameter > 2) and the particles beyond it are pushed onto the
        walls by the first step, as in the sample. "random" draws three
        frand() per particle from the same stream, without reseeding.
        """
        if not isinstance(config, str) or config not in CONFIGS:
            raise ValueError(f"reset config must be one of {CONFIGS}; got {config!r}")
        n = self._num_particles
        pos = grid_positions(n, self.params.particleRadius) if config == "grid" \
            else random_positions(n)
        self.set_array("position", pos)
        self.set_array("velocity", np.zeros((n, 4), dtype=np.float32))

    def add_sphere(self, start: int, pos, vel, r: int, spacing: float) -> int:
        """The sample's addSphere: a jittered lattice ball written from particle ``start`` on.

        ``pos`` and ``vel`` are 4 numbers (pos[3] becomes w). Returns how many
        particles were written (the ball is cut at the last particle).
        """
        start = require_int("start", start, 0, self._num_particles - 1)
        centre = require_vector("pos", pos, 4)
        velocity = require_vector("vel", vel, 4)
        r = require_int("r", r, 0)
        spacing = np.float32(require_float("spacing", spacing, 0.0, low_open=True))
        rows, vels = sphere_rows(centre, velocity, r, float(spacing), self.params.particleRadius,
                                 self._num_particles - start)
        if len(rows):
            self.set_array("position", rows, start)
            self.set_array("velocity", vels, start)
        return len(rows)

    # -- parameters (the sample's setters) ---------------------------------------
    def _set(self, field: str, value) -> None:
        setattr(self.params, field, value)
        self._params_dirty = True

    def set_iterations(self, iterations: int) -> None:
        """Sub-steps per update(); each advances delta_time / iterations."""
        self._iterations = require_int("iterations", iterations, 1, 1000)

    def get_iterations(self) -> int:
        return self._iterations

    def set_damping(self, damping: float) -> None:
        """Global velocity damping per step (1 = none)."""
        self._set("globalDamping", require_float("damping", damping, 0.0, 1.0))

    def set_gravity(self, gravity) -> None:
        """A number g gives gravity (0, g, 0) as the sample's setGravity; or three components."""
        if isinstance(gravity, numbers.Real) and not isinstance(gravity, bool):
            vec = np.array([0.0, require_float("gravity", gravity), 0.0], dtype=np.float32)
        else:
            vec = require_vector("gravity", gravity, 3)
        self._set("gravity", Float3(*vec))

    def set_collide_spring(self, value: float) -> None:
        self._set("spring", require_float("collide spring", value, 0.0))

    def set_collide_damping(self, value: float) -> None:
        self._set("damping", require_float("collide damping", value, 0.0))

    def set_collide_shear(self, value: float) -> None:
        self._set("shear", require_float("collide shear", value, 0.0))

    def set_collide_attraction(self, value: float) -> None:
        self._set("attraction", require_float("collide attraction", value, 0.0))

    def set_boundary_damping(self, value: float) -> None:
        """Velocity factor on hitting a wall (the sample's -0.5)."""
        self._set("boundaryDamping", require_float("boundary damping", value, -1.0, 0.0))

    def set_collider_pos(self, pos) -> None:
        self._set("colliderPos", Float3(*require_vector("collider position", pos, 3)))

    def get_collider_pos(self) -> np.ndarray:
        return self.params.colliderPos.as_array()

    def set_collider_radius(self, radius: float) -> None:
        self._set("colliderRadius", require_float("collider radius", radius, 0.0))

    def get_collider_radius(self) -> float:
        return float(self.params.colliderRadius)

    def get_particle_radius(self) -> float:
        return float(self.params.particleRadius)


def sphere_offsets(r: int, spacing: float, particle_radius: float) -> np.ndarray:
    """addSphere's lattice: offsets (k, 3) float32 of the ball of ``r`` diameters, z outer."""
    f = np.float32
    spacing, particle_radius = f(spacing), f(particle_radius)
    steps = np.arange(-r, r + 1)
    zz, yy, xx = np.meshgrid(steps, steps, steps, indexing="ij")  # z outer, x inner
    d = np.stack([xx.ravel(), yy.ravel(), zz.ravel()], axis=1).astype(f) * spacing
    length = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
    return d[length <= particle_radius * f(2.0) * f(r)]


def sphere_rows(centre, velocity, r: int, spacing: float, particle_radius: float, limit: int,
                stream=None) -> tuple[np.ndarray, np.ndarray]:
    """addSphere's rows: positions and velocities (k, 4) float32 of the jittered ball, at
    most ``limit``, drawing 3 frand() per particle from ``stream`` (the global one)."""
    f = np.float32
    centre, velocity = np.asarray(centre, f), np.asarray(velocity, f)
    spacing, particle_radius = f(spacing), f(particle_radius)
    jitter = particle_radius * f(0.01)
    d = sphere_offsets(r, float(spacing), float(particle_radius))[:max(0, limit)]
    count = len(d)
    u = (stream or rng.stream()).frand_array(3 * count).reshape(count, 3)
    rows = np.empty((count, 4), dtype=f)
    rows[:, :3] = centre[:3] + d + (u * f(2.0) - f(1.0)) * jitter
    rows[:, 3] = centre[3]
    return rows, np.tile(velocity, (count, 1))


def part_draw(stream, per: int, part, total: int) -> np.ndarray:
    """frand() values ``per`` particle for the particles ``part`` = (lo, hi) of a draw of
    ``total`` particles that starts where ``stream`` is: (hi - lo, per) float32; the stream
    is left where the whole draw leaves it (jumped, not drawn, past the others)."""
    lo, hi = part
    if lo == 0 and hi == total:
        return stream.frand_array(per * total).reshape(total, per)
    ahead = stream.copy()
    ahead.skip(per * lo)
    u = ahead.frand_array(per * (hi - lo)).reshape(hi - lo, per)
    stream.skip(per * total)
    return u


def grid_cube_side(num_particles: int) -> int:
    """The sample's (int) ceilf(powf((float) N, 1.0f / 3.0f)), with the C library's powf."""
    return int(math.ceil(_powf(float(np.float32(num_particles)), float(np.float32(1.0 / 3.0)))))


def _powf(x: float, y: float) -> float:
    try:
        import ctypes
        import ctypes.util
        libm = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6")
        libm.powf.restype = ctypes.c_float
        libm.powf.argtypes = (ctypes.c_float, ctypes.c_float)
        return float(libm.powf(x, y))
    except (OSError, AttributeError):  # no C math library: correctly rounded float32 instead
        return float(np.float32(float(x) ** float(y)))


def grid_positions(num_particles: int, particle_radius: float, part=None,
                   stream=None) -> np.ndarray:
    """The sample's initGrid, vectorised, in the same float32 operations; ``part`` (lo,
    hi): the rows lo..hi-1 alone, the stream left as the whole leaves it."""
    f = np.float32
    n = num_particles
    lo, hi = part or (0, n)
    radius = f(particle_radius)
    spacing = radius * f(2.0)
    jitter = radius * f(0.01)
    s = grid_cube_side(n)
    i = np.arange(lo, hi, dtype=np.int64)
    lattice = np.stack([i % s, (i // s) % s, i // (s * s)], axis=1).astype(f)
    stream = stream or rng.stream()
    stream.srand(1973)
    u = part_draw(stream, 3, (lo, hi), n)  # x, y, z in that order, particle by particle
    pos = np.empty((hi - lo, 4), dtype=f)
    pos[:, :3] = (spacing * lattice + radius - f(1.0)) + (u * f(2.0) - f(1.0)) * jitter
    pos[:, 3] = f(1.0)
    return pos


def random_positions(num_particles: int, part=None, stream=None) -> np.ndarray:
    """The sample's CONFIG_RANDOM: 2 * (frand() - 0.5) per axis, stream not reseeded;
    ``part`` as grid_positions'."""
    f = np.float32
    lo, hi = part or (0, num_particles)
    u = part_draw(stream or rng.stream(), 3, (lo, hi), num_particles)
    pos = np.empty((hi - lo, 4), dtype=f)
    pos[:, :3] = f(2.0) * (u - f(0.5))
    pos[:, 3] = f(1.0)
    return pos
