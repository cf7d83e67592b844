"""SPHSystem: one SPH scene's particles on a backend, stepped by its integrator."""
from __future__ import annotations

import math

import numpy as np

from ...backends import make_backend
from ...backends.cellsort_plan import cell_scan_tiles
from ...backends.ordered_bits import from_ordered_bits
from ...backends.sph_clock import (
    CLOCK_DT,
    CLOCK_TIME,
    NO_PARTICLE,
    Q_ACCELERATION,
    Q_DENSITY,
    Q_VELOCITY,
    QUANTITIES,
    STATUS_COUNT,
    STATUS_PARTICLE,
    STATUS_QUANTITY,
    STATUS_STEP,
    VALUE_TIME,
    StepRecord,
    split,
)
from ...decomposition import provisional_window
from ...grid import (
    MAX_DOMAIN_CELLS,
    MAX_WIDE_GRID_CELLS,
    NeighbourGrid,
    grown_capacity,
    hash_cells,
    hash_defines,
)
from ...params import SimParams, Uint3, params_bytes, params_from_bytes
from ..base import Model, ModelDivergence, ModelStateError, require_state
from .flags import check_flags, model_flags
from .scene import FLUID, OPT_IN_FLAGS, TYPE_LABELS, SPHScene, check_scene, state_dtype
from .setup import build_particles, check_skin, check_stencil, grid_for, sim_params

# the host reads the step's record (clock and divergence checks) every this many steps:
# a run that goes wrong stops at most CHECK_EVERY - 1 steps later, naming the step, the
# particle and the value at which it went wrong
CHECK_EVERY = 20
# weakly compressible SPH holds far below its sound speed (the scenes take c0 = 10 times
# the flow's speed): a fluid particle at c0 is a run gone wrong, even where no density has
# left its range yet
SPEED_LIMIT_MACH = 1.0
# the neighbour list's offsets are uint32: from this many particles (2^32 entries at 2048 a
# particle) a build also counts its entries in 64 bits (a small allocation per build)
LIST_SUM_CHECK_FROM = 2 ** 21


def sph_model_bytes(real_bytes: int = 4) -> int:
    """Device bytes per particle SPHSystem holds beside the grid's: 6 real4 (pos, vel, their
    half-step copies, acc, acc_h), 11 reals (rho, mass, rho_h, drho, drho_h, the sorted
    rho, mass and pressure, the two density sums, the static case's initial rho) and 2
    uint32 (the type and its sorted copy)."""
    return 6 * 4 * real_bytes + 11 * real_bytes + 2 * 4


def sph_bytes_per_particle(real_bytes: int = 4) -> int:
    """Device bytes per particle of SPHSystem and its grid with ``real_bytes``-byte reals (4,
    or 8 for precision "float64"): 8 real4, 11 real and 6 uint32 arrays."""
    return sph_model_bytes(real_bytes) + 2 * 4 * real_bytes + 4 * 4


SPH_BYTES_PER_PARTICLE = sph_bytes_per_particle(4)  # float32 and mixed


class SPHDivergence(ModelDivergence):
    """A run stopped because a particle's state left the allowed range."""

    def __init__(self, step: int, index: int, quantity: str, value, message: str):
        super().__init__(message)
        self.step, self.index, self.quantity, self.value = step, index, quantity, value


# the per-particle arrays of a step (set_particle_arrays keeps them in buffers of a
# capacity), and those a new system starts at zero
_PER_PARTICLE = ("pos", "vel", "rho", "mass", "ptype", "pos_h", "vel_h", "rho_h", "acc",
                 "acc_h", "drho", "drho_h", "grad_c", "grad_vx", "grad_vy", "grad_vz",
                 "sorted_rho", "sorted_mass", "sorted_press", "sorted_type", "densidad",
                 "kernel_sum")
_ZEROED = ("pos_h", "vel_h", "rho_h", "acc", "acc_h", "drho", "drho_h")


class SPHSystem(Model):
    """Particles of one scene on a backend, stepped with the symplectic scheme or Verlet.

    One symplectic step: evaluate [hash, sort, reorder, (density), EOS, wall pressures,
    forces] at state n -> the time step -> predictor (half state) -> evaluate at the half
    state -> corrector. One Verlet step: evaluate at state n -> the time step ->
    sphVerletD (one evaluation per step instead of two). The time step is computed and
    applied on the device (sphTimeStepD, the clock of ``record``), so a step reads
    nothing back and, on the GPU, is replayed as one captured CUDA graph.

    Each step also checks the state on the device (fluid densities in [0.5, 1.5] rho_0,
    positions and velocities finite, fluid inside the grid; the CFL maxima finite) and
    records the first failure; the host reads that record every ``check_every`` steps and
    raises SPHDivergence with the step, the particle and the value that went wrong.
    The state arrays are of dtype ``real``: float32, or float64 for precision "float64"
    (PARTICLES_SPH_FLOAT64); host_state and checkpoints keep it.

    ``fast``: the grid's fast mode (particles/grid.py), the counting sort into cells in
    place of the sort and reorder; with the symplectic scheme on one process the state is
    also kept in the cell order of each step's first search (pos, vel, rho, mass and type
    taken from their sorted copies, the derivatives written in slot order), the grid's ids
    mapping it back: host views, frames and checkpoints give the particles in their own
    order. (Verlet's previous state, a static scene and a decomposed run keep the
    particles' order.)

    ``stencil``: the neighbour search's reach in cells (PARTICLES_SPH_STENCIL): 1, cells of
    the kernel support and the 27 (9 in 2D) around; 2, cells of half the support and the
    125 (25) around, fewer candidates per pair sum (125 (h)^3 searched against 27 (2h)^3)
    in another visiting order: the fast mode only, one process.

    ``skin``: a neighbour list kept over several steps (PARTICLES_SPH_NEIGHBOUR_LIST; the
    fast mode's symplectic scheme on one process, stencil 1): cells of the support and the
    skin (``skin`` a fraction of the support 2h), each particle's candidates within that
    radius listed in the cell walk's order, which the pair kernels walk instead of the
    cells. A step first finds the largest move of a fluid particle since the list was built,
    |x - x_built| + dt_max / 2 |v| (one small read from the device, so the step is launched
    kernel by kernel, not as a graph); past half the skin it sorts into cells again (the
    state permuted into the new cell order) and builds a new list, else it keeps both.
    ``list_builds`` counts the builds; the list regrows (``list_regrows``) when a build holds
    more candidates than it has room for.
    """

    kind = "sph"
    color_fields = ("speed", "density", "pressure")
    field_units = {"speed": "m/s", "density": "kg/m^3", "pressure": "Pa"}

    def __init__(self, scene: SPHScene, backend: str = "auto", check_every: int = CHECK_EVERY,
                 defines: dict | None = None, cuda_graph: bool = True, part=None,
                 fast: bool = False, grid_window: bool = False, stencil: int = 1,
                 skin: float | None = None):
        check_scene(scene)
        self.stencil = check_stencil(stencil)
        self.skin = None if skin is None else check_skin(skin)
        if self.skin is not None:
            why = ("grid mode 'fast' (the state kept in cell order between steps)" if not fast
                   else "stencil 1 (the list is built on cells of the support and the skin)"
                   if self.stencil != 1 else "one process" if grid_window
                   else "a moving scene (this one is static)" if scene.static
                   else "the symplectic integrator" if scene.integrator != "symplectic"
                   else None)
            if why is not None:
                raise ValueError(f"skin {skin} (a neighbour list kept over steps) needs {why}; "
                                 f"allowed otherwise: no skin")
        listed = (defines or {}).get("PARTICLES_SPH_NEIGHBOUR_LIST", int(self.skin is not None))
        if listed != int(self.skin is not None):
            raise ValueError(f"model flag PARTICLES_SPH_NEIGHBOUR_LIST={listed} but skin is "
                             f"{self.skin}: give the skin alone (it sets the flag)")
        if self.stencil != 1 and not fast:
            raise ValueError(f"stencil {stencil} (cells of half the support) visits the "
                             f"neighbours in another order: it needs grid mode 'fast'; "
                             f"allowed in grid mode 'exact': stencil 1")
        if self.stencil != 1 and grid_window:
            raise ValueError(f"stencil {stencil} runs on one process; a decomposed run's "
                             f"halo is counted in cells of the support: use stencil 1")
        if defines is None:  # terms compiled only when a scene asks for them, the sums' type
            defines = {k: v for k, v in model_flags(scene).items() if k in OPT_IN_FLAGS and v} \
                or None
        given = (defines or {}).get("PARTICLES_SPH_STENCIL", self.stencil)
        if given != self.stencil:
            raise ValueError(f"model flag PARTICLES_SPH_STENCIL={given} but stencil is "
                             f"{self.stencil}: give the stencil alone (it sets the flag)")
        if self.stencil != 1:
            defines = dict(defines or {}, PARTICLES_SPH_STENCIL=self.stencil)
        if self.skin is not None:
            defines = dict(defines or {}, PARTICLES_SPH_NEIGHBOUR_LIST=1)
        self.flags = check_flags(scene, defines)
        self.scene = scene
        self.first_scene = scene  # retune changes ``scene``; the sliders' ranges follow this
        self.real = state_dtype(scene)  # the flags agree (check_flags)
        # ``part`` (lo, hi): the particles of those global ids alone (a decomposed run's
        # share); the grid is the whole scene's either way
        self.particles = build_particles(scene, part)
        parts = self.particles
        self.n = n = parts.n
        self._store = None  # set_particle_arrays' buffers (a decomposed run's capacity)
        # grid_window: a process of a decomposed run, which hashes into a window of the
        # domain (set_grid_sides) that may hold more cells than one grid can
        # (one process hashes up to 2^31 cells in the 32-bit build, as many as a domain)
        self.origin, self.cell, self.sides = grid_for(
            scene, parts.pos, parts.info["bounds"],
            limit=MAX_DOMAIN_CELLS if grid_window else MAX_WIDE_GRID_CELLS, stencil=self.stencil,
            radius=None if self.skin is None else self.list_radius)
        # beyond 2^24 cells (one process's grid, or a domain whose windows may be as wide)
        # the hash multiplies in 32 bits: the same keys, so the same bits, below
        if self.stencil == 1:
            defines = hash_defines(defines, self.sides, f"scene {scene.name!r}: ")
            self.flags = check_flags(scene, defines)
        # a decomposed run's process allocates a window's cells only once its slab is cut
        hashed = provisional_window(self.sides, self.periodic_axes) if grid_window \
            else self.sides
        self._backend, self.backend_note = make_backend(backend, defines)
        real = self.real
        self.grid_mode = "fast" if fast else "exact"
        self.grid = NeighbourGrid(self._backend, n, hashed, real, mode=self.grid_mode,
                                  max_cells=self._max_cells,
                                  model_bytes=sph_model_bytes(np.dtype(real).itemsize),
                                  what=f"scene {scene.name!r}: ", hint=": lower the resolution",
                                  graph=cuda_graph and not scene.static)
        if self.grid.note:
            self.backend_note += "; " + self.grid.note
        self.num_cells = self.grid.num_cells
        self.sort = self.grid.sort if self._backend.name == "cuda" or fast else "numpy"
        # the state kept in cell order (the class doc says where not)
        self._adopt = bool(fast) and not scene.static and scene.integrator == "symplectic"
        b, xp = self._backend, self._backend.xp
        self.params = sim_params(scene, n, self.origin, self.cell, hashed, self.stencil)
        b.set_parameters(self.params)
        # copies: the step works in place (and the fast mode permutes), self.particles stays
        up = lambda a: xp.array(np.ascontiguousarray(a), copy=True)  # noqa: E731
        self.pos, self.vel = up(parts.pos), up(parts.vel)
        self.rho, self.mass, self.ptype = up(parts.rho), up(parts.mass), up(parts.ptype)
        self.pos_h, self.vel_h = xp.zeros_like(self.pos), xp.zeros_like(self.vel)
        self.rho_h = xp.zeros_like(self.rho)
        # the static case's volumes V_j = m_j / rho_j stay those of the initial state
        self.rho_initial = self.rho.copy() if scene.static else None
        self.acc, self.acc_h = xp.zeros_like(self.pos), xp.zeros_like(self.pos)
        self.drho, self.drho_h = xp.zeros_like(self.rho), xp.zeros_like(self.rho)
        # particle shifting's concentration gradient (scenes with shifting > 0 or with a
        # transport velocity's background pressure)
        self.grad_c = xp.zeros_like(self.pos) \
            if scene.shifting > 0 or scene.transport_pressure > 0 else None
        # the velocity gradient (rows: grad v_x, v_y, v_z) for the transport shift's correction
        transport = scene.transport_pressure > 0
        self.grad_vx, self.grad_vy, self.grad_vz = (
            xp.zeros_like(self.pos) if transport else None for _ in range(3))
        self.sorted_rho, self.sorted_mass = b.empty(n, real), b.empty(n, real)
        self.sorted_press = b.empty(n, real)
        self.sorted_type = b.empty(n, np.uint32)
        self.densidad, self.kernel_sum = b.empty(n, real), b.empty(n, real)
        self._fluid = xp.asarray(parts.ptype == FLUID)
        self.max_bits = xp.zeros(2, dtype=np.uint64 if real is np.float64 else np.uint32)
        self.record = StepRecord(xp)
        self.steps = 0
        self._known = (0, 0.0, 0.0)  # (steps, time, last dt) as last read from the record
        self.check_every = int(check_every)
        # the grid's bounds for the check (a periodic axis cannot leave: wrapped each step;
        # a slab's z is left out, a case's periodic axes get (-inf, inf))
        lo = np.array(self.origin, dtype=np.float64)
        hi = lo + np.array(self.sides) * self.cell
        for k, period in enumerate(scene.periods if scene.periodic else ()):
            if period > 0:
                lo[k], hi[k] = -np.inf, np.inf
        self._check_axes = 2 if scene.periodic_z else 3
        self._grid_lo = tuple(lo.astype(real).tolist())
        self._grid_hi = tuple(hi.astype(real).tolist())
        if self.skin is not None:
            self._init_list()

    @property
    def list_radius(self) -> float:
        """The neighbour list's radius (m): the support 2h and the skin, (1 + skin) 2h."""
        return self.scene.support * (1.0 + self.skin)

    @property
    def skin_length(self) -> float:
        """The skin in metres: skin 2h."""
        return self.scene.support * self.skin

    def _init_list(self) -> None:
        """The neighbour list's arrays, and its first build (so that a step allocates
        nothing unless a build needs more room than the last)."""
        xp, n = self._backend.xp, self.n
        # the step reads the largest displacement back: launched kernel by kernel
        self.grid.capture.enabled = False
        self._list_count = xp.zeros(n + 1, dtype=np.uint32)  # [n] stays 0: the scan's total
        self._list_offsets = xp.zeros(n + 1, dtype=np.uint32)
        self._list_tiles = xp.zeros(cell_scan_tiles(n + 1), dtype=np.uint32)
        self.pos_built = xp.zeros_like(self.pos)
        self._moved_bits = xp.zeros(1, dtype=self.max_bits.dtype)
        self.neighbour_list = None
        self.list_builds = self.list_regrows = 0
        self.list_candidates = 0  # the last build's entries
        self.last_displacement = 0.0
        self._list_stale = True
        self._build_list()

    def _build_list(self) -> None:
        """The counting sort into cells at the state's positions, the state taken in that
        order, the positions kept (pos_built) and each particle's candidates within
        list_radius listed (count, scan, fill); the list regrows where they do not fit."""
        b, g, n = self._backend, self.grid, self.n
        self.neighbours(self.pos, self.vel, self.rho)
        self._adopt_sorted()
        b.copy_array(self.pos_built, self.pos)
        b.sph_list_count(self._list_count, self.pos, g.cell_start, g.cell_end,
                         self.list_radius, n)
        b.sph_list_offsets(self._list_offsets, self._list_count, self._list_tiles, n)
        total = int(b.to_host(self._list_offsets[n:n + 1])[0])
        if n >= LIST_SUM_CHECK_FROM:  # where 2^32 entries are within reach: counted in 64 bits
            entries = int(self._backend.xp.sum(self._list_count[:n], dtype=np.uint64))
            if entries >= 2 ** 32:
                raise ValueError(f"scene {self.scene.name!r}: the neighbour list would hold "
                                 f"{entries} entries ({entries / n:.1f} per particle), beyond "
                                 f"the 2^32 its uint32 offsets index: lower the resolution "
                                 f"or the skin")
        held = 0 if self.neighbour_list is None else len(self.neighbour_list)
        if total > held:
            size = max(1, grown_capacity(total, held))
            have, memory = b.available_memory()
            if 4 * size > have:
                raise MemoryError(f"scene {self.scene.name!r}: the neighbour list needs {size} "
                                  f"entries ({4 * size / 2**30:.2f} GiB of {memory}, "
                                  f"{total / n:.1f} per particle); only {have / 2**30:.2f} "
                                  f"GiB are free: lower the resolution or the skin")
            if self.neighbour_list is not None:
                self.list_regrows += 1
            self.neighbour_list = None  # the old list freed before the new one is taken
            self.neighbour_list = b.empty(size, np.uint32)
        b.sph_list_fill(self.neighbour_list, self._list_offsets, self.pos, g.cell_start,
                        g.cell_end, self.list_radius, n)
        self.list_candidates = total
        self.list_builds += 1
        self._list_stale = False

    def _list_step(self) -> None:
        """A step's start with the neighbour list: rebuilt where a fluid particle may have
        moved more than half the skin since the last build, |x - x_built| + dt_max / 2 |v|
        (the half state's positions within it too), else kept with the state's order."""
        if not self._list_stale:
            b = self._backend
            self._moved_bits.fill(0)
            b.sph_list_displacement(self._moved_bits, self.pos, self.pos_built, self.vel,
                                    self.ptype, 0.5 * self.max_dt(), self.n)
            moved = float(from_ordered_bits(b.to_host(self._moved_bits), self.real)[0])
            self.last_displacement = moved
            if moved <= 0.5 * self.skin_length:  # NaN: rebuilt (and the checks report it)
                return
        self._build_list()
    @property
    def _max_cells(self) -> int:
        """The cells one process's hash holds: 2^24, or 2^31 in the 32-bit build
        (PARTICLES_WIDE_HASH, or stencil 2)."""
        return hash_cells(self.flags)

    # -- description --------------------------------------------------------------------
    @property
    def grad_v(self):
        """The velocity gradient's rows (grad v_x, grad v_y, grad v_z), or None."""
        return None if self.grad_vx is None else (self.grad_vx, self.grad_vy, self.grad_vz)

    @property
    def num_particles(self) -> int:
        return self.n

    def device_arrays(self) -> list:
        if self._store is not None:  # the buffers of a capacity, as allocated
            return [a for k, a in self._store.items() if k != "capacity"] + \
                [self._fluid, self.max_bits, self.record.buffer] + self.grid.arrays()
        own = [self.pos, self.vel, self.rho, self.mass, self.ptype, self.pos_h, self.vel_h,
               self.rho_h, self.acc, self.acc_h, self.drho, self.drho_h, self.sorted_rho,
               self.sorted_mass, self.sorted_press, self.sorted_type, self.densidad,
               self.kernel_sum, self._fluid, self.max_bits, self.record.buffer]
        return own + ([self.rho_initial] if self.rho_initial is not None else []) + \
            ([self.grad_c] if self.grad_c is not None else []) + \
            (list(self.grad_v) if self.grad_v is not None else []) + self._list_arrays() + \
            self.grid.arrays()

    def _list_arrays(self) -> list:
        """The neighbour list's arrays (none without a skin)."""
        if self.skin is None:
            return []
        return [self.neighbour_list, self._list_count, self._list_offsets, self._list_tiles,
                self.pos_built, self._moved_bits]

    @property
    def cell_start(self):
        return self.grid.cell_start

    @property
    def cell_end(self):
        return self.grid.cell_end

    @property
    def sorted_pos(self):
        return self.grid.sorted_pos

    @property
    def sorted_vel(self):
        return self.grid.sorted_vel

    @property
    def bytes_per_particle(self) -> int:
        """Device bytes per particle of this system's arrays (8-byte reals for float64)."""
        return sph_bytes_per_particle(np.dtype(self.real).itemsize)

    # -- pieces ------------------------------------------------------------------
    def neighbours(self, pos, vel, rho) -> None:
        """The grid's search (hash, sort, reorder pos and vel), then rho, masses and types
        reordered with them, and the pressures of those densities (the EOS)."""
        index = self.grid.update(pos, vel)
        self._backend.sph_reorder(self.sorted_rho, self.sorted_mass, self.sorted_type,
                                  self.sorted_press, index, rho, self.mass, self.ptype, self.n)

    def density_summation(self, index=None):
        """Densidad_updateD on the current neighbour lists: (sum m W, sum V W), unsorted
        (written through ``index``, the sorted indices unless given)."""
        g = self.grid
        self._backend.sph_density(self.densidad, self.kernel_sum, g.sorted_pos,
                                  self.sorted_mass, self.sorted_rho,
                                  g.sorted_index if index is None else index,
                                  g.cell_start, g.cell_end, self.n)
        return self.densidad, self.kernel_sum

    def _adopt_sorted(self) -> None:
        """The fast mode's state taken in cell order from the search's sorted copies
        (device copies); from here the step writes through the grid's ``slots``."""
        b, g = self._backend, self.grid
        for state, ordered in ((self.vel, g.sorted_vel), (self.rho, self.sorted_rho),
                               (self.mass, self.sorted_mass), (self.ptype, self.sorted_type)):
            b.copy_array(state, ordered)
        g.adopt_sorted(self.pos)

    def _in_particle_order(self, rows: np.ndarray) -> np.ndarray:
        """Host rows of the state in the particles' order (the fast mode's cell order
        mapped back through the grid's ids)."""
        if not self._adopt:
            return rows
        out = np.empty_like(rows)
        out[self.grid.host_ids()] = rows
        return out

    def _particle_order_ids(self) -> None:
        """The state was just written in the particles' order: the ids the identity (and
        the neighbour list, built on the old order, built again before the next step)."""
        if self._adopt:
            self._backend.copy_array(self.grid.ids, self.grid.slots)
        if self.skin is not None:
            self._list_stale = True

    def evaluate(self, pos, vel, rho, acc, drho, adopt: bool = False) -> None:
        """Derivatives (acc, drho) of the state (pos, vel, rho); ``adopt``: the state taken
        in the search's cell order first (the fast mode's first evaluation of a step)."""
        if self.skin is not None:
            self._evaluate_listed(pos, vel, rho, acc, drho)
            return
        b, n, g = self._backend, self.n, self.grid
        self.neighbours(pos, vel, rho)
        index = g.sorted_index
        if adopt:
            self._adopt_sorted()
            index = g.slots
        if self.scene.density_mode == "summation":
            # plain summation rho_i = sum_j m_j W_ij: it answers compression. (The Shepard
            # ratio sum m W / sum (m/rho) W that the static thesis case prints is a
            # weighted mean of the current densities, a fixed point that never changes.)
            dens, _ = self.density_summation(index)
            b.sph_summation(rho, dens, self.ptype, n)
            b.sph_reorder(self.sorted_rho, self.sorted_mass, self.sorted_type,
                          self.sorted_press, index, rho, self.mass, self.ptype, n)
        if self.flags["PARTICLES_SPH_WALLS"]:
            b.sph_wall_pressure(self.sorted_press, self.sorted_rho, g.sorted_vel, g.sorted_pos,
                                self.sorted_type, g.cell_start, g.cell_end, n)
        b.sph_forces(acc, drho, g.sorted_pos, g.sorted_vel, self.sorted_rho, self.sorted_press,
                     self.sorted_mass, self.sorted_type, index, g.cell_start,
                     g.cell_end, n)

    def _evaluate_listed(self, pos, vel, rho, acc, drho) -> None:
        """``evaluate`` on the neighbour list: the state is in the list's slot order already,
        so the pair kernels read pos itself, a copy of vel (the wall pressures rewrite the
        walls' entries) and rho, mass and type gathered through the identity with the EOS."""
        b, n, g = self._backend, self.n, self.grid
        index, pairs = g.slots, (self.neighbour_list, self._list_offsets)
        b.copy_array(g.sorted_vel, vel)
        b.sph_reorder(self.sorted_rho, self.sorted_mass, self.sorted_type, self.sorted_press,
                      index, rho, self.mass, self.ptype, n)
        if self.scene.density_mode == "summation":
            b.sph_density(self.densidad, self.kernel_sum, pos, self.sorted_mass,
                          self.sorted_rho, index, *pairs, n)
            b.sph_summation(rho, self.densidad, self.ptype, n)
            b.sph_reorder(self.sorted_rho, self.sorted_mass, self.sorted_type,
                          self.sorted_press, index, rho, self.mass, self.ptype, n)
        if self.flags["PARTICLES_SPH_WALLS"]:
            b.sph_wall_pressure(self.sorted_press, self.sorted_rho, g.sorted_vel, pos,
                                self.sorted_type, *pairs, n)
        b.sph_forces(acc, drho, pos, g.sorted_vel, self.sorted_rho, self.sorted_press,
                     self.sorted_mass, self.sorted_type, index, *pairs, n)
        self._listed_pos = pos  # the shift gradient's positions (the half state's)

    def _time_step_args(self) -> tuple:
        """sphTimeStepD's scalars: h, c0, CFL, the laminar limit, the fixed step (0: CFL),
        the settling phase's length and time constant, Verlet's N_s."""
        s = self.scene
        fixed = s.fixed_dt if s.fixed_dt is not None else (s.stable_dt() if s.static else 0.0)
        return (s.h, s.c0, s.cfl, s.viscous_dt(), fixed, s.settle_time,
                s.settle_tau if s.settle_tau > 0 else 1.0, s.corrective_every)

    def _time_step(self, acc, args: tuple) -> None:
        """sphMaxAccelerationD (unless the step is fixed), then sphTimeStepD: dt on the
        device, the clock moved on."""
        b, r = self._backend, self.record
        if not args[4] > 0:  # sphTimeStepD zeroes the maxima it reads
            if self.owned is None:
                b.sph_max_acceleration(self.max_bits, acc, self.n)
            else:  # a decomposed run: the halo's accelerations are incomplete
                mine = acc[self.owned]
                if len(mine):
                    b.sph_max_acceleration(self.max_bits, mine, len(mine))
            if self.allreduce_max is not None:
                self.allreduce_max(self.max_bits)
        b.sph_time_step(r.clock, self.max_bits, r.status, r.status_value, *args)

    def reduction_stand_ins(self) -> list:
        """The step's one reduction, of the largest acceleration and speed (none where
        its dt is fixed): zeros, the ordered bits' least value."""
        if self._time_step_args()[4] > 0:
            return []
        return [self._backend.xp.zeros_like(self.max_bits)]

    def _check_state(self) -> None:
        """sphCheckD and sphCheckRecordD on the state after the step."""
        b, r, rho0 = self._backend, self.record, self.scene.rest_density
        pos, vel, rho, ptype = self.pos, self.vel, self.rho, self.ptype
        if self.owned is not None:  # the owned particles alone (the halo's may be off)
            pos, vel, rho, ptype = pos[self.owned], vel[self.owned], rho[self.owned], \
                ptype[self.owned]
        if len(pos):
            b.sph_check(r.status, r.clock, pos, vel, rho, ptype, 0.5 * rho0, 1.5 * rho0,
                        self._speed_limit() ** 2, self._grid_lo, self._grid_hi,
                        self._check_axes, len(pos))
            b.sph_check_record(r.status, r.status_value, r.clock, pos, vel, rho)

    def _speed_limit(self) -> float:
        """The largest fluid speed a step may leave (m/s): SPEED_LIMIT_MACH c0."""
        return SPEED_LIMIT_MACH * self.scene.c0

    def _launch_step(self, args: tuple) -> None:
        """One step of the scene's integrator, every launch queued, nothing read back."""
        b, n, clock = self._backend, self.n, self.record.clock
        if self.skin is not None:
            self._list_step()
        self.evaluate(self.pos, self.vel, self.rho, self.acc, self.drho, adopt=self._adopt)
        self._time_step(self.acc, args)
        if self.scene.integrator == "verlet":
            self._shift_gradient()  # on state n's neighbour lists
            # vel_h, rho_h hold v^{n-1}, rho^{n-1}; the first step and every N_s-th are the
            # first-order corrective step (so no v^{-1} is needed)
            b.sph_verlet(self.pos, self.vel, self.rho, self.vel_h, self.rho_h, self.acc,
                         self.drho, self.ptype, clock, n)
        else:
            b.sph_predictor(self.pos_h, self.vel_h, self.rho_h, self.pos, self.vel, self.rho,
                            self.acc, self.drho, self.ptype, clock, n)
            self.evaluate(self.pos_h, self.vel_h, self.rho_h, self.acc_h, self.drho_h)
            self._shift_gradient()  # on the half state's neighbour lists
            b.sph_corrector(self.pos, self.vel, self.rho, self.rho_h, self.acc_h, self.drho_h,
                            self.ptype, clock, n)
        if self.grad_c is not None:
            coef = 0.5 * self.scene.transport_pressure if self.scene.transport_pressure > 0 \
                else self.scene.shifting * self.scene.h
            if self.grad_v is not None:  # the velocity carried along first (Lind et al.)
                b.sph_shift_vel(self.vel, self.grad_v, self.grad_c, self.ptype, clock, coef, n)
            b.sph_shift(self.pos, self.vel, self.grad_c, self.ptype, clock, coef, n)
        if self.scene.settle_time > 0:  # relaxation: damp the velocities (walls are 0)
            b.sph_settle(self.vel, clock, n)
        self._check_state()

    def _shift_gradient(self) -> None:
        """sphShiftGradD on the grid's current sorted state (particle shifting only)."""
        if self.grad_c is None:
            return
        g = self.grid
        pos, index, start, end = g.sorted_pos, g.sorted_index, g.cell_start, g.cell_end
        if self.skin is not None:  # the last evaluation's list, in slot order
            pos, index, start, end = self._listed_pos, g.slots, self.neighbour_list, \
                self._list_offsets
        self._backend.sph_shift_grad(self.grad_c, pos, self.sorted_mass,
                                     self.sorted_rho, self.sorted_type, index, start, end, self.n)
        if self.grad_v is not None:
            self._backend.sph_vel_grad(self.grad_v, pos, g.sorted_vel, self.sorted_mass,
                                       self.sorted_rho, self.sorted_type, index, start, end,
                                       self.n)

    def _launch_static_step(self, args: tuple) -> None:
        """The thesis's static evaluation: Densidad_updateD on the unmoved particles,
        Shepard-normalised with the initial volumes (as ``particles validate thesis``);
        the clock advances by the scene's step."""
        xp = self._backend.xp
        self.neighbours(self.pos, self.vel, self.rho_initial)
        dens, ksum = self.density_summation()
        self.rho[...] = xp.where(self._fluid, dens / ksum, self.rho_initial)
        self._time_step(self.acc, args)

    # -- the model protocol (models/base.py) -----------------------------------------------
    def advance(self, count: int = 1) -> None:
        """``count`` steps queued on the backend; the record is read every check_every
        steps (and SPHDivergence raised for a step that went wrong)."""
        launch = self._launch_static_step if self.scene.static else self._launch_step
        args = self._time_step_args()  # what a captured step bakes in: its key
        for _ in range(int(count)):
            self.grid.capture.run(args, lambda: launch(args))
            self.steps += 1
            if self.check_every and self.steps % self.check_every == 0:
                self.check()

    def replace_backend(self, backend) -> None:
        super().replace_backend(backend)
        backend.set_parameters(self.params)

    def step_launches(self) -> None:
        """One step kernel by kernel (never a graph; kernel timing), the record unread."""
        (self._launch_static_step if self.scene.static else self._launch_step)(
            self._time_step_args())
        self.steps += 1

    def step(self) -> float:
        """One step; returns its dt (a read of the record: use ``advance`` for speed)."""
        self.advance(1)
        return self.last_dt

    def check(self) -> None:
        """Read the step's record: the clock, and SPHDivergence if a step went wrong."""
        host = self._backend.to_host(self.record.buffer)
        clock, value, status = split(host)
        self._known = (self.steps, float(clock[CLOCK_TIME]), float(clock[CLOCK_DT]))
        failed_at = int(status[STATUS_STEP])
        if failed_at:
            raise self._divergence(failed_at, status, value)

    def _divergence(self, step: int, status, value) -> SPHDivergence:
        q = int(status[STATUS_QUANTITY])
        name = QUANTITIES[q]
        if q == Q_ACCELERATION:
            return SPHDivergence(step, -1, name, float(value[0]),
                                 f"SPH run diverged at step {step}: non-finite acceleration "
                                 f"(max |a|^2 = {float(value[0])})")
        i = int(status[STATUS_PARTICLE])
        if i != NO_PARTICLE and self._adopt:  # the slot's particle
            i = int(self.grid.host_ids()[i])
        count = int(status[STATUS_COUNT + q])
        lo, hi = 0.5 * self.scene.rest_density, 1.5 * self.scene.rest_density
        if q == Q_DENSITY:
            shown = f"{float(value[0]):.6g} kg/m^3 (allowed [{lo:g}, {hi:g}])"
            found = self.real(value[0])
        else:
            shown = "(" + ", ".join(f"{float(c):.6g}" for c in value[:3]) + ")"
            found = np.asarray(value[:3], dtype=self.real)
            speed = math.hypot(*(float(c) for c in value[:3])) if q == Q_VELOCITY else None
            if speed is not None and math.isfinite(speed):
                shown += (f" m/s, |v| = {speed:.6g} (allowed up to the sound speed c0 = "
                          f"{self._speed_limit():.6g} m/s)")
        return SPHDivergence(step, i if i != NO_PARTICLE else -1, name, found,
                             f"SPH run diverged at step {step} (t = {float(value[VALUE_TIME]):.6g}"
                             f" s): particle {i} has {name} {shown}; {count} particles out of "
                             f"range")

    def _clock(self) -> tuple[int, float, float]:
        if self._known[0] != self.steps:
            self.check()
        return self._known

    @property
    def time(self) -> float:
        """Simulated time (s) after the steps done (a read of the record when it moved)."""
        return self._clock()[1]

    @property
    def last_dt(self) -> float:
        return self._clock()[2]

    def max_dt(self) -> float:
        """No step is longer: CFL h / c0 (the sound-speed limit at rest), the laminar limit,
        or the scene's fixed step."""
        s = self.scene
        if s.fixed_dt is not None:
            return float(s.fixed_dt)
        if s.static:
            return s.stable_dt()
        return min(s.cfl * (s.h / s.c0), s.viscous_dt())

    def run(self, t_end: float, callback=None, every: float | None = None,
            max_steps: int = 10_000_000) -> None:
        """Step until time t_end; ``callback(self)`` at t = 0 and every ``every`` seconds.
        Between callbacks it advances as far as surely ends before the next one, reading
        the clock only then."""
        next_t = 0.0
        if callback is not None:
            callback(self)
            next_t = every if every else math.inf
        time = self.time
        while time < t_end - 1e-12 and self.steps < max_steps:
            target = min(t_end, next_t) if callback is not None else t_end
            self.advance(min(self.safe_steps(target - time), max_steps - self.steps))
            time = self.time
            if callback is not None and time >= next_t - 1e-12:
                callback(self)
                next_t += every

    def fields(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(points (N, 3), {velocity, density, pressure, type}) on the host, in the state's
        dtype (float64 for precision "float64")."""
        st = self.host_state()
        real = st["rho"].dtype
        n = len(st["rho"])
        return st["pos"][:, :3].copy(), {
            "velocity": st["vel"][:, :3].copy(), "density": st["rho"].copy(),
            "pressure": np.asarray(st["press"], dtype=real),
            "type": np.asarray(st["type"], dtype=np.int32),
            "mass": np.asarray(self._in_particle_order(self._backend.to_host(self.mass)),
                               dtype=real),
            "smoothing_length": np.full(n, self.scene.h, dtype=real),
            "id": np.arange(n, dtype=np.int32)}

    def frame_metadata(self) -> dict:
        """A frame's field data: SI units, the names of the ``type`` values, the spacing,
        the box the views draw (the tank's inside)."""
        lo, hi = self.box()
        return {"model": "SPH", "grid_mode": self.grid_mode,
                "units": ["length: m", "time: s", "velocity: m/s", "density: kg/m^3",
                          "pressure: Pa", "mass: kg", "smoothing_length: m"],
                "type_labels": [label for _, label in sorted(TYPE_LABELS.items())],
                "particle_spacing": np.float64(self.scene.dx),
                "box_min": np.asarray(lo, np.float64), "box_max": np.asarray(hi, np.float64)}

    def fields_of(self, arrays: dict) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        rho = np.asarray(arrays["density"])
        return np.asarray(arrays["position"])[:, :3].copy(), {
            "velocity": np.asarray(arrays["velocity"])[:, :3].copy(), "density": rho.copy(),
            "pressure": np.asarray(_host_pressure(self.params, rho), dtype=rho.dtype),
            "type": np.asarray(arrays["ptype"], dtype=np.int32),
            "mass": np.asarray(arrays["mass"], dtype=rho.dtype),
            "smoothing_length": np.full(len(rho), self.scene.h, dtype=rho.dtype),
            "id": np.asarray(arrays["id"] if "id" in arrays else np.arange(len(rho)),
                             dtype=np.int32)}

    def lost_of(self, points: np.ndarray, arrays: dict) -> int:
        finite = np.isfinite(points).all(axis=1)
        lo = np.asarray(self.origin, dtype=np.float64)
        hi = lo + np.asarray(self.sides, dtype=np.float64) * self.cell
        inside = ((points >= lo) & (points <= hi)).all(axis=1)
        return int(((np.asarray(arrays["ptype"]) == FLUID) & ~(finite & inside)).sum())

    # -- a decomposed run (distributed.py) ----------------------------------------------
    def _particle_names(self) -> list[tuple[str, str]]:
        names = [("pos", "position"), ("vel", "velocity"), ("rho", "density"),
                 ("mass", "mass"), ("ptype", "ptype")]
        if self.scene.integrator == "verlet":  # v^{n-1}, rho^{n-1} go with the particle
            names += [("vel_h", "velocity_prev"), ("rho_h", "density_prev")]
        return names

    def particle_arrays(self) -> dict:
        return {key: getattr(self, name) for name, key in self._particle_names()}

    def set_particle_arrays(self, arrays: dict) -> None:
        if self.scene.static:
            raise ValueError(f"scene {self.scene.name!r} is static (one evaluation of the "
                             f"initial state); it runs on one process only")
        if self.skin is not None:
            raise ValueError(f"skin {self.skin} (a neighbour list kept over steps) runs on one "
                             f"process; a decomposed run takes no skin")
        n = len(arrays["position"])
        if n < 1:
            raise ValueError("a process needs at least one particle to step")
        xp = self._backend.xp
        grid = self.grid
        if n > grid.capacity:  # a capacity with room, so that the next counts fit
            self.grid = grid = grid.rebuilt(n, capacity=grown_capacity(n, grid.capacity),
                                            graph=False)
        grid.resize(n)
        capacity = grid.capacity
        store = self._store
        if store is None or store["capacity"] < capacity:  # every per-particle array
            like = {name: getattr(self, name) for name in _PER_PARTICLE}
            store = self._store = {name: xp.empty((capacity,) + tuple(a.shape[1:]), a.dtype)
                                   for name, a in like.items() if a is not None}
            store["capacity"] = capacity
        for name in _PER_PARTICLE:
            if name in store:
                setattr(self, name, store[name][:n])
        for name, key in self._particle_names():  # copies: the step works in place
            getattr(self, name)[...] = xp.asarray(arrays[key], dtype=getattr(self, name).dtype)
        kept = {name for name, _ in self._particle_names()}
        for name in _ZEROED:  # as a freshly built system holds them
            if name not in kept:
                getattr(self, name).fill(0)
        self.n = n
        self._fluid = self.ptype == FLUID
        self._adopt = False  # a decomposed run's rows stay in the order they were given

    def set_grid_sides(self, sides) -> None:
        """Hash into a grid of these sides (the global cells, each axis wrapped at its
        side: a decomposed run's window); ``sides`` (the domain's) stays for the checks."""
        sides = tuple(int(v) for v in sides)
        self.params.gridSize = Uint3(*sides)
        self.params.numCells = sides[0] * sides[1] * sides[2]
        self._backend.set_parameters(self.params)
        if sides != self.grid.sides:
            self.grid = self.grid.rebuilt(self.n, sides=sides, graph=False)
            self.num_cells = self.grid.num_cells

    def halo_stages(self) -> tuple[bool, ...]:
        """Per evaluation: the density sum (summation), the wall pressures (walls), the
        forces; the symplectic scheme evaluates at state n and again at the half state,
        whose positions have moved."""
        s = self.scene
        per = 1 + int(s.density_mode == "summation") + int(bool(self.flags["PARTICLES_SPH_WALLS"]))
        if s.static or s.integrator == "verlet":
            return (False,) * per
        return (False,) * per + (True,) * per

    @property
    def periodic_axes(self) -> tuple[bool, bool, bool]:
        return tuple(period > 0 for period in self.scene.periods)

    @property
    def domain_sides(self) -> tuple[int, int, int]:
        return tuple(self.sides)

    @property
    def probe_every(self) -> int:
        return self.scene.probe_every if self.scene.probes else 0

    def probe_values(self) -> dict[str, float]:
        """The scene's pressure probes now (name -> Pa): models/sph/probes.py."""
        from .probes import probe_pressures
        names = [name for name, _ in self.scene.probes]
        values = probe_pressures(self, [point for _, point in self.scene.probes])
        return dict(zip(names, (float(v) for v in values)))

    def diagnostic_masses(self, data):
        return np.asarray(data["mass"], dtype=np.float64), data["type"] == FLUID

    def lost(self, points: np.ndarray) -> int:
        """Fluid particles outside the grid or whose position is not finite."""
        finite = np.isfinite(points).all(axis=1)
        lo = np.asarray(self.origin, dtype=np.float64)
        hi = lo + np.asarray(self.sides, dtype=np.float64) * self.cell
        fluid = np.asarray(self.particles.ptype) == FLUID
        inside = ((points >= lo) & (points <= hi)).all(axis=1)
        return int((fluid & ~(finite & inside)).sum())

    def state(self) -> dict[str, np.ndarray]:
        b = self._backend
        host = lambda a: self._in_particle_order(b.to_host(a))  # noqa: E731
        out = {"position": host(self.pos), "velocity": host(self.vel),
               "density": host(self.rho), "mass": host(self.mass),
               "ptype": host(self.ptype), "params": params_bytes(self.params),
               "steps": np.array(self.steps, dtype=np.int64),
               "time": np.array(self.time, dtype=np.float64),
               "last_dt": np.array(self.last_dt, dtype=np.float64)}
        if self.scene.integrator == "verlet":  # v^{n-1}, rho^{n-1} of the two-step update
            out.update(velocity_prev=b.to_host(self.vel_h), density_prev=b.to_host(self.rho_h))
        return out

    def load(self, state: dict) -> None:
        xp = self._backend.xp
        arrays = [("pos", "position"), ("vel", "velocity"), ("rho", "density"),
                  ("mass", "mass"), ("ptype", "ptype")]
        if self.scene.integrator == "verlet":
            arrays += [("vel_h", "velocity_prev"), ("rho_h", "density_prev")]
        values = {name: require_state(state, key, getattr(self, name), "checkpoint")
                  for name, key in arrays}  # all checked before any is written
        for name, value in values.items():  # stored bits, restored as they are
            getattr(self, name)[...] = xp.asarray(value)
        self._particle_order_ids()
        try:
            self.params = params_from_bytes(state["params"])
        except KeyError:
            raise ModelStateError("checkpoint has no 'params' array") from None
        self._backend.set_parameters(self.params)
        self.steps = int(state["steps"])
        time, dt = float(state["time"]), float(state["last_dt"])
        self.record.reset(time, self.steps, dt)
        self._known = (self.steps, time, dt)

    # -- settings changed while it runs (the desktop program's sliders) ---------------------
    parameter_format = ".4g"
    parameter_units = {"fixed dt": "s", "gravity": "m/s^2", "sound speed": "m/s"}

    def parameters(self) -> dict:
        """name -> (value, low, high, step, setter): the time step (CFL number, or a fixed
        dt, 0 for CFL), Monaghan's alpha, delta-SPH (continuity density only), gravity and
        the sound speed (its coefficient where the scene gives c0 = coef sqrt(g H)). The
        ranges follow the scene as it started; each setter is ``retune``."""
        s, s0 = self.scene, self.first_scene
        dt_top = 0.5 * min(s0.h / s0.c0, math.sqrt(s0.h / s0.gravity))  # CFL 0.5's limit
        out = {
            "CFL number": (s.cfl, 0.02, 0.5, 0.01, lambda v: self.retune(cfl=v)),
            "fixed dt": (s.fixed_dt or 0.0, 0.0, dt_top, dt_top / 50,
                         lambda v: self.retune(fixed_dt=v if v > 0 else None)),
            "viscosity alpha": (s.visc_alpha, 0.0, max(0.5, 2.0 * s0.visc_alpha), 0.005,
                                lambda v: self.retune(visc_alpha=v)),
        }
        if s.density_mode == "continuity":
            out["delta-SPH"] = (s.delta_sph, 0.0, max(0.5, 2.0 * s0.delta_sph), 0.01,
                                lambda v: self.retune(delta_sph=v))
        out["gravity"] = (s.gravity, 0.1 * s0.gravity, 2.0 * s0.gravity, 0.02 * s0.gravity,
                          lambda v: self.retune(gravity=v))
        if s0.sound_speed is None:  # c0 = coef sqrt(g H): follows the gravity, as in DualSPHysics
            out["sound-speed coef"] = (s.coef_sound, 0.25 * s0.coef_sound, 2.0 * s0.coef_sound,
                                       0.025 * s0.coef_sound,
                                       lambda v: self.retune(coef_sound=v))
        else:
            out["sound speed"] = (s.c0, 0.25 * s0.c0, 2.0 * s0.c0, 0.025 * s0.c0,
                                  lambda v: self.retune(sound_speed=v))
        return out

    def field_range(self, name: str) -> tuple[float, float]:
        """The span a colour scale of ``name`` may be set in, from the scene as it started:
        speed up to twice sqrt(2 g H), density within 5 % of rho_0, pressure from -1 to 3
        times gamma H (H: the fluid's height, gamma = rho_0 g its specific weight)."""
        if name not in self.color_fields:
            raise ValueError(f"colour field must be one of {self.color_fields}; got {name!r}")
        s = self.first_scene
        if name == "speed":
            return 0.0, 2.0 * math.sqrt(2.0 * s.gravity * s.fluid_height)
        if name == "density":
            return 0.95 * s.rest_density, 1.05 * s.rest_density
        weight = s.gamma_w * s.fluid_height
        return -weight, 3.0 * weight

    def retune(self, **changes) -> str | None:
        """Change settings of the scene (SPHScene fields: cfl, fixed_dt, visc_alpha,
        delta_sph, gravity, coef_sound, sound_speed) between steps. The new scene is checked
        as a scene file is, SimParams rebuilt from it and uploaded (the EOS constants follow
        c0); the time step's scalars key the captured step, so the next step recaptures it.
        A fixed dt above the stable limit is clamped to it: the returned note says so (None
        when everything was taken as given). ValueError for a term the kernels were built
        without (they are compiled for the scene's terms only) or a value a scene refuses."""
        scene = self.scene.replace(**changes)
        need = model_flags(scene)
        for flag, key in (("PARTICLES_SPH_VISCOSITY", "visc_alpha"),
                          ("PARTICLES_SPH_DELTA", "delta_sph")):
            if need[flag] and not self.flags[flag]:
                raise ValueError(f"{key} must stay 0: this scene's kernels were built without "
                                 f"that term ({key} = 0 in the scene); set {key} in the scene "
                                 f"file to use it")
        note = None
        if scene.fixed_dt_past_limit():
            limit = scene.stable_dt()
            note = (f"fixed dt {scene.fixed_dt:.4g} s is above the stable limit {limit:.4g} s "
                    f"(CFL {scene.cfl:g} x min(h / c0, sqrt(h / g))): clamped to {limit:.4g} s")
            scene = scene.replace(fixed_dt=limit)
        check_scene(scene)
        self.scene = scene
        self.params = sim_params(scene, self.n, self.origin, self.cell, self.grid.sides,
                                 self.stencil)
        self._backend.set_parameters(self.params)
        return note

    # -- host views -------------------------------------------------------------
    def xp_array(self, a) -> object:
        """An array of the backend in the state's dtype (device memory on the GPU)."""
        return self._backend.xp.asarray(np.ascontiguousarray(a, dtype=self.real))

    def host_state(self) -> dict:
        """Host copies of the state in its own dtype (float64 for precision "float64"):
        pos, vel, rho, press (the EOS of rho, in the same precision), type, layer."""
        b = self._backend
        rho = self._in_particle_order(b.to_host(self.rho))
        press = _host_pressure(self.params, rho)
        return {"pos": self._in_particle_order(b.to_host(self.pos)),
                "vel": self._in_particle_order(b.to_host(self.vel)), "rho": rho,
                "press": press, "type": self.particles.ptype, "layer": self.particles.layer}

    def positions(self) -> np.ndarray:
        """(N, 4) float32 positions in metres, w = 1 (what OpenGL draws)."""
        pos = self._in_particle_order(self._backend.to_host(self.pos))
        out = np.ones((len(pos), 4), dtype=np.float32)
        out[:, :3] = pos[:, :3]
        return out

    def velocities(self) -> np.ndarray:
        return self._in_particle_order(self._backend.to_host(self.vel)).astype(np.float32)

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """The box the views fit: the particles' initial bounds (fluid and walls), widened
        by a tenth so that the scene fills nine tenths of the view."""
        pos = self.particles.pos[:, :3].astype(np.float64)
        lo, hi = pos.min(axis=0), pos.max(axis=0)
        centre, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max()) / 0.9
        return centre - half, centre + half

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """The box the views draw: the tank's inside (its walls' inner faces; a slab's z the
        period), or without a tank the fluid block's cells; flat in z for a 2D scene."""
        s, info = self.scene, self.particles.info
        if s.wall_layers > 0 and s.tank_size[0] > 0:  # the lattice's tank, as build_particles
            lo = np.zeros(3)
            hi = np.array([round(s.tank_size[k] / s.dx) * s.dx for k in range(3)])
            if s.periodic_z:
                hi[2] = s.period_z
        else:
            lo = np.asarray(info["origin"], dtype=np.float64)
            counts = list(info["counts"]) + [0] * (3 - len(info["counts"]))
            hi = lo + np.asarray(counts, dtype=np.float64) * s.dx
        if s.dim == 2:
            lo[2] = hi[2] = 0.0
        return lo, hi

    @property
    def particle_radius(self) -> float:
        return 0.5 * self.scene.dx

    def field_values(self, name: str) -> np.ndarray:
        """Speed, density or pressure per particle; NaN for walls (drawn grey)."""
        values = super().field_values(name)
        return np.where(np.asarray(self.particles.ptype) == FLUID, values, np.nan)

    def reset(self, _config: str = "grid") -> None:
        """Keys 1 and 2: the scene's initial state again."""
        xp = self._backend.xp
        parts = self.particles
        for name in ("pos", "vel", "rho", "mass", "ptype"):  # (the fast mode moves them all)
            getattr(self, name)[...] = xp.asarray(getattr(parts, name))
        self._particle_order_ids()
        for name in ("pos_h", "vel_h", "rho_h", "acc", "acc_h", "drho", "drho_h"):
            getattr(self, name)[...] = 0
        self.steps = 0
        self.record.reset()
        self.max_bits[...] = 0
        self._known = (0, 0.0, 0.0)


def _host_pressure(params: SimParams, rho: np.ndarray) -> np.ndarray:
    from ...backends.reference import ReferenceBackend
    ref = ReferenceBackend({"PARTICLES_SPH_FLOAT64": int(rho.dtype == np.float64)})
    ref.set_parameters(params)
    return ref.sph_pressure(rho)
