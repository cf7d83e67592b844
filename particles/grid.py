"""The neighbour-search core both models stand on: the uniform grid of the CUDA sample.

Cell keys (calcHash), the sort and its policy, the reorder into cell order with each
cell's start and end, the memory budget, and the capture of a step as a CUDA graph.

Two modes: "exact" (the default) keeps the sample's bits: a stable sort by cell key, then
reorderDataAndFindCellStartD. "fast" allows other bits for the same physics: a counting
sort into cells (kernels/cellsort.cuh) whose order within a cell is the atomics', and a
model may keep its state in that order between steps (``adopt_sorted``), an id per slot
(``ids``) mapping it back to the particles' order.
"""
from __future__ import annotations

import numbers

import numpy as np

from .backends.cellsort_plan import cell_scan_tiles
from .backends.radix_plan import FUSED_REORDER_SORTS, onesweep_items, onesweep_plan
from .checks import require_int

# auto: by N; ours over the key bits in use; ours in one block for at most 16384 keys
# and ours in one sweep (one kernel per digit; both opt-in until timed on a GPU); cupy's
# Thrust
SORTS = ("auto", "radix", "radix-block", "onesweep", "cupy")
MODES = ("exact", "fast")
COUNTING_SORT = "counting"  # the fast mode's sort, as ``sort`` names it
# "auto" takes cupy's sort from this many particles up: the faster from there as measured
# (docs/PERFORMANCE.md)
CUPY_SORT_FROM = 2 ** 20
EMPTY_CELL = 0xFFFFFFFF
# the grid's device bytes per particle: hash and index and the sort's second copies
# (uint32 each), and the sorted positions and velocities (two real4)
GRID_INDEX_BYTES = 4 * 4
BYTES_PER_CELL = 2 * 4  # cellStart, cellEnd
# the fast mode: hash, index, rank in the cell, the id per slot and its sorted copy, the
# identity (a step's writes in slot order); a count per cell
FAST_INDEX_BYTES = 6 * 4
FAST_BYTES_PER_CELL = 3 * 4
# cupy's sort holds more than ours' second key/value buffers: the 64-bit permutation and
# Thrust's scratch (measured: 104.2 against 88.3 B per particle held, docs/PERFORMANCE.md)
CUPY_SORT_EXTRA_BYTES = 16
MAX_PARTICLES = 2 ** 31 - 1  # indices are uint32 and kernels index with int
MAX_GRID_CELLS = 2 ** 24  # calcGridHash multiplies with __umul24: the cells of the sample's hash
# the build with PARTICLES_WIDE_HASH (or SPH's stencil 2) multiplies in 32 bits: the same
# keys below 2^24 cells, grids up to this many on one process
MAX_WIDE_GRID_CELLS = 2 ** 31
WIDE_HASH = "PARTICLES_WIDE_HASH"
# a domain decomposed over processes may hold more (each hashes a window of it); its cell
# count is SimParams.numCells, a uint32, in a checkpoint's parameters
MAX_DOMAIN_CELLS = 2 ** 31


def grid_bytes_per_particle(real=np.float32, mode: str = "exact") -> int:
    """Device bytes per particle the grid holds: indices and the sorted pos and vel."""
    index = FAST_INDEX_BYTES if mode == "fast" else GRID_INDEX_BYTES
    return index + 2 * 4 * np.dtype(real).itemsize


def check_mode(mode) -> str:
    """The grid mode: "exact" (the sample's bits) or "fast" (the bits may differ)."""
    if not isinstance(mode, str) or mode not in MODES:
        raise ValueError(f"grid mode must be one of {MODES}; got {mode!r}")
    return mode


# the DEM system's device bytes per particle: its pos and vel (float4) and the grid's
BYTES_PER_PARTICLE = 2 * 16 + grid_bytes_per_particle(np.float32)


def sort_extra_bytes(backend_name: str, sort: str, num_particles: int = 1,
                     key_bits: int = 24) -> int:
    """Device bytes per particle a sort holds beyond the grid's second buffers: cupy's
    permutation and scratch; the one-sweep sort's counters, histograms and status words
    (a few bytes per particle below 2^20, under one from 2^22)."""
    if backend_name != "cuda":
        return 0
    if sort == "cupy":
        return CUPY_SORT_EXTRA_BYTES
    if sort == "onesweep":
        n = max(1, int(num_particles))
        words = onesweep_plan(n, key_bits, onesweep_items(n)).zero_words
        return -(-4 * words // n)
    return 0


def resolve_sort(sort: str, num_particles: int) -> str:
    """The sort that runs: the policy "auto" names the faster for N as measured."""
    if not isinstance(sort, str) or sort not in SORTS:
        raise ValueError(f"sort must be one of {SORTS}; got {sort!r}")
    if sort != "auto":
        return sort
    return "cupy" if num_particles >= CUPY_SORT_FROM else "radix"


def needs_wide_hash(sides) -> bool:
    """Whether a grid of these sides holds more cells than the sample's 24-bit hash."""
    return int(sides[0]) * int(sides[1]) * int(sides[2]) > MAX_GRID_CELLS


def hash_defines(defines: dict | None, sides, what: str = "") -> dict | None:
    """The model flags with PARTICLES_WIDE_HASH=1 added where a grid of ``sides`` (one
    process's, or a decomposed run's domain, whose windows may be as wide) holds more than
    2^24 cells; unchanged otherwise, so a build that fits keeps its PTX. ValueError where
    the flag is given as 0 for such a grid."""
    if not needs_wide_hash(sides):
        return defines
    given = (defines or {}).get(WIDE_HASH, 1)
    if given != 1:
        cells = int(sides[0]) * int(sides[1]) * int(sides[2])
        raise ValueError(f"{what}a grid of {tuple(int(v) for v in sides)} = {cells} cells "
                         f"needs the model flag {WIDE_HASH} = 1 (more than {MAX_GRID_CELLS}, "
                         f"2^24, the 24-bit hash's), got {given!r}")
    return dict(defines or {}, **{WIDE_HASH: 1})


def hash_cells(defines: dict | None) -> int:
    """The cells one process's hash holds under these model flags: 2^31 in the 32-bit
    build (PARTICLES_WIDE_HASH, or SPH's PARTICLES_SPH_STENCIL=2), else 2^24."""
    defines = defines or {}
    wide = int(defines.get(WIDE_HASH, 0)) or int(defines.get("PARTICLES_SPH_STENCIL", 1)) > 1
    return MAX_WIDE_GRID_CELLS if wide else MAX_GRID_CELLS


def check_grid_size(grid_size, limit: int = MAX_GRID_CELLS) -> tuple[int, int, int]:
    """Grid sides: one int or three, each a power of two (the hash wraps with a mask), at
    most ``limit`` cells: MAX_GRID_CELLS for the grid a process hashes into, or
    MAX_DOMAIN_CELLS for a domain a decomposed run cuts into windows."""
    sides = (grid_size,) * 3 if isinstance(grid_size, numbers.Integral) else tuple(grid_size)
    if len(sides) != 3:
        raise ValueError(f"grid_size must be one side or three, got {grid_size!r}")
    out = []
    for axis, side in zip("xyz", sides):
        side = require_int(f"grid_size.{axis}", side, 1)
        if side & (side - 1):
            raise ValueError(f"grid_size.{axis} must be a power of two (the hash wraps with "
                             f"& (side - 1)), got {side}")
        out.append(side)
    cells = out[0] * out[1] * out[2]
    if cells > limit:
        why = "(2^24, the limit of the hash's 24-bit multiplies, built without " \
              f"{WIDE_HASH})" if limit == MAX_GRID_CELLS else \
              "(2^31, the limit of the 32-bit hash and of a domain) are allowed"
        raise ValueError(f"grid_size {tuple(out)} has {cells} cells; at most {limit} {why}")
    return tuple(out)


# a count beyond the capacity held grows it to this much more than the count, so that a
# decomposed run's local count, which moves a little every step, soon stops allocating
GROWTH = 0.25


def grown_capacity(count: int, capacity: int) -> int:
    """The capacity that holds ``count``: the present one if it does, else count plus
    GROWTH of it (at most MAX_PARTICLES)."""
    return capacity if count <= capacity else min(MAX_PARTICLES, count + int(count * GROWTH))


def available_memory(backend) -> tuple[int, str]:
    """(bytes free, where) on the backend's memory: the GPU's, or the host's."""
    return backend.available_memory()


def check_memory(num_particles: int, bytes_per_particle: int, num_cells: int, where: str,
                 backend, what: str = "", hint: str = "",
                 bytes_per_cell: int = BYTES_PER_CELL) -> None:
    """Refuse arrays that would not fit: MemoryError naming the need and what is free."""
    need = num_particles * bytes_per_particle + num_cells * bytes_per_cell
    have, memory = available_memory(backend)
    if need > have:
        raise MemoryError(
            f"{what}{num_particles} particles on a {where} grid need {need / 2**30:.2f} GiB of "
            f"{memory} ({bytes_per_particle} B per particle, {bytes_per_cell} B per cell); only "
            f"{have / 2**30:.2f} GiB are free{hint}")


class NeighbourGrid:
    """The uniform grid of one system, shared by both models.

    It holds the cell key and index of every particle (``hash``, ``index``), each cell's
    range in sorted order (``cell_start``, ``cell_end``: EMPTY_CELL for an empty cell),
    the positions and velocities in that order (``sorted_pos``, ``sorted_vel``), the sort
    (``sort``: the policy resolved for N) and, on the GPU, the capture of a step as one
    CUDA graph (``capture``). A model's step calls ``hash`` (or fills hash and index
    itself, as DEM's fused integrateAndHashD) and ``sort_and_reorder``; its pair kernels
    then read the cell ranges. Everything is allocated here, once: the step allocates
    nothing.

    ``model_bytes``: the model's own device bytes per particle, so that the memory
    budget is checked once for the system as a whole, before anything is allocated.

    ``mode``: "exact" or "fast" (MODES). The fast mode sorts by counting into cells (the
    ``sort`` policy is not used; ``sort`` reads "counting") and holds ``ids`` (the
    particle of each slot of a model's state, the identity until ``adopt_sorted``),
    ``sorted_ids`` (the same in cell order after a search) and ``slots`` (the identity:
    as the index of a pair kernel, it writes its output in cell order).

    ``max_cells``: the cells the kernels' hash holds (hash_cells: MAX_GRID_CELLS;
    MAX_WIDE_GRID_CELLS for a build whose hash multiplies in 32 bits).

    ``fuse_reorder``: where the sort is one of FUSED_REORDER_SORTS (exact mode), its last
    pass also writes pos and vel in sorted order (onesweepReorderPass<I>D) and only the
    cell ranges are found after it (findCellStartD): the same arrays, bit for bit, without
    the reorder's second read of the sorted indices. ``self.fuse_reorder`` says whether it
    is done (the numpy backend runs the twin: the sort, then the gather).
    """

    def __init__(self, backend, num_particles: int, sides, real=np.float32, sort: str = "auto",
                 model_bytes: int = 0, what: str = "", hint: str = "", graph: bool = True,
                 capacity: int | None = None, mode: str = "exact",
                 max_cells: int = MAX_GRID_CELLS, fuse_reorder: bool = True):
        n = require_int("num_particles", num_particles, 1, MAX_PARTICLES)
        capacity = n if capacity is None else require_int("capacity", capacity, n, MAX_PARTICLES)
        # what rebuilt() passes again: a regrown or re-windowed grid keeps every choice
        self._settings = dict(real=real, sort=sort, model_bytes=model_bytes, what=what,
                              hint=hint, graph=graph, mode=mode, max_cells=max_cells,
                              fuse_reorder=fuse_reorder)
        self.mode = check_mode(mode)
        fast = self.fast
        self.backend = backend
        self.capacity = capacity
        self.max_cells = int(max_cells)
        self.sides = check_grid_size(sides, max_cells)
        self.num_cells = self.sides[0] * self.sides[1] * self.sides[2]
        self.key_bits = max(1, (self.num_cells - 1).bit_length())
        self.sort = resolve_sort(sort, capacity)  # checked either way
        if fast:
            self.sort = COUNTING_SORT
        self.fuse_reorder = bool(fuse_reorder) and self.sort in FUSED_REORDER_SORTS
        self.real = real
        self.bytes_per_particle = (model_bytes + grid_bytes_per_particle(real, self.mode)
                                   + sort_extra_bytes(backend.name, self.sort, capacity,
                                                      self.key_bits))
        cell_bytes = FAST_BYTES_PER_CELL if fast else BYTES_PER_CELL
        check_memory(capacity, self.bytes_per_particle, self.num_cells, str(self.sides),
                     backend, what, hint, bytes_per_cell=cell_bytes)
        b, xp = backend, backend.xp
        self._store = (b.empty(capacity, np.uint32), b.empty(capacity, np.uint32),
                       b.empty((capacity, 4), real), b.empty((capacity, 4), real))
        self.cell_start = xp.full(self.num_cells, EMPTY_CELL, dtype=np.uint32)
        self.cell_end = xp.zeros(self.num_cells, dtype=np.uint32)
        if fast:
            # ranks, ids, sorted ids, the identity; counts per cell, the scan's tile totals
            self._fast_store = tuple(b.empty(capacity, np.uint32) for _ in range(3)) + \
                (xp.arange(capacity, dtype=np.uint32),)
            self._cell_scratch = (xp.zeros(self.num_cells, dtype=np.uint32),
                                  xp.zeros(cell_scan_tiles(self.num_cells), dtype=np.uint32))
        else:
            self._fast_store = self._cell_scratch = ()
            b.prepare_sort(capacity, self.key_bits, self.sort)
        self.resize(n)
        self.capture, self.note = StepCapture.for_backend(backend, graph)

    @property
    def fast(self) -> bool:
        return self.mode == "fast"

    def rebuilt(self, num_particles: int | None = None, sides=None,
                capacity: int | None = None, **changes) -> NeighbourGrid:
        """A new grid with this one's settings (sort, mode, cell limit, memory budget,
        capture, fused reorder), for ``num_particles`` in a grid of ``sides`` with room for
        ``capacity`` (each this grid's where not given); ``changes`` overrides a setting.
        The model adopts it in place of this one: cell ranges and sorted arrays are new."""
        unknown = set(changes) - set(self._settings)
        if unknown:
            raise TypeError(f"rebuilt() takes the settings {sorted(self._settings)}, "
                            f"not {sorted(unknown)}")
        n = self.num_particles if num_particles is None else num_particles
        capacity = self.capacity if capacity is None else capacity
        return NeighbourGrid(self.backend, n, self.sides if sides is None else sides,
                             capacity=max(capacity, n), **{**self._settings, **changes})

    def resize(self, num_particles: int) -> None:
        """Hold ``num_particles`` (at most ``capacity``) from now on: the per-particle
        arrays become the first rows of the ones allocated, nothing is allocated (the
        fast mode's ids become the identity: the state is taken in the particles' order)."""
        n = require_int("num_particles", num_particles, 1, self.capacity)
        self.num_particles = n
        self.hash, self.index, self.sorted_pos, self.sorted_vel = (a[:n] for a in self._store)
        self.sorted_index = self.index  # the array the last sort left the indices in
        if self.fast:
            self._ranks, self.ids, self.sorted_ids, self.slots = \
                (a[:n] for a in self._fast_store)
            self.backend.copy_array(self.ids, self.slots)

    # -- one step's neighbour search ------------------------------------------------
    def hash_particles(self, pos) -> None:
        """calcHashD: each particle's cell key and its index."""
        self.backend.calc_hash(self.hash, self.index, pos, self.num_particles)

    def sort_and_reorder(self, pos, vel):
        """Sort by cell key, then reorderDataAndFindCellStartD: the cell ranges and pos,
        vel in cell order (the fast mode: the counting sort, which also moves the ids into
        ``sorted_ids``; ``fuse_reorder``: the sort's last pass moves pos and vel, then
        findCellStartD). Returns the sorted particle indices (each slot's old index)."""
        b, n = self.backend, self.num_particles
        if self.fast:
            counts, tiles = self._cell_scratch
            b.cell_sort(self.cell_start, self.cell_end, self.sorted_pos, self.sorted_vel,
                        self.index, self.sorted_ids, (counts, self._ranks, tiles), self.hash,
                        pos, vel, self.ids, n, self.num_cells)
            self.sorted_index = self.index
            return self.index
        if self.fuse_reorder:
            hashes, index = b.sort_particles(self.hash, self.index, n,
                                             reorder=(self.sorted_pos, self.sorted_vel, pos, vel))
            b.find_cell_start(self.cell_start, self.cell_end, hashes, n, self.num_cells)
            self.sorted_index = index
            return index
        hashes, index = b.sort_particles(self.hash, self.index, n)
        b.reorder_data_and_find_cell_start(self.cell_start, self.cell_end, self.sorted_pos,
                                           self.sorted_vel, hashes, index, pos, vel, n,
                                           self.num_cells)
        self.sorted_index = index
        return index

    def update(self, pos, vel):
        """hash_particles then sort_and_reorder."""
        self.hash_particles(pos)
        return self.sort_and_reorder(pos, vel)

    def adopt_sorted(self, pos) -> None:
        """The fast mode's state kept in cell order: ``pos`` becomes the sorted positions
        and ``ids`` the sorted ids (two device copies; the model wrote its velocities in
        slot order through ``slots``)."""
        if not self.fast:
            raise ValueError("adopt_sorted needs grid mode 'fast'; this grid is 'exact'")
        self.backend.copy_array(pos, self.sorted_pos)
        self.backend.copy_array(self.ids, self.sorted_ids)

    def host_ids(self) -> np.ndarray:
        """The particle (its id) of each slot of the state, on the host; the identity in
        exact mode."""
        if not self.fast:
            return np.arange(self.num_particles)
        return self.backend.to_host(self.ids).astype(np.int64)

    # -- what the last search found ---------------------------------------------------
    def cell_counts(self) -> np.ndarray:
        """Particles in each occupied cell after the last search (a host read)."""
        start = self.backend.to_host(self.cell_start)
        end = self.backend.to_host(self.cell_end)
        used = start != EMPTY_CELL
        return end[used].astype(np.int64) - start[used]

    def max_cell_occupancy(self) -> int:
        """The most particles in one cell (the sample's dumpGrid)."""
        counts = self.cell_counts()
        return int(counts.max()) if counts.size else 0

    def occupied_cells(self) -> int:
        return int(self.cell_counts().size)

    def arrays(self) -> list:
        """The arrays the grid holds on the backend, and its sort's scratch."""
        if self.fast:
            return [*self._store, *self._fast_store, self.cell_start, self.cell_end,
                    *self._cell_scratch]
        return [*self._store, self.cell_start, self.cell_end] + self.backend.sort_arrays()


class StepCapture:
    """Runs a model's step, on the GPU as one captured CUDA graph where it can be.

    ``run(key, record)``: ``record()`` launches one step; the graph is captured from it
    and replayed while ``key`` (what the launches bake in: scalars, buffer addresses)
    stays the same. Without a graph (the numpy backend, a sort that allocates, graphs
    turned off) ``record()`` simply runs. ``captures`` counts the steps whose key was
    not the one before (each a capture where a graph runs; the same count on the CPU).
    """

    def __init__(self, graph=None):
        self.graph = graph
        self.enabled = True  # off: launched kernel by kernel (a count that changes each step)
        self.captures = 0
        self._key = None

    @classmethod
    def for_backend(cls, backend, wanted: bool) -> tuple[StepCapture, str]:
        graph, note = backend.new_step_graph() if wanted else (None, "")
        return cls(graph), note

    @property
    def active(self) -> bool:
        return self.graph is not None

    def run(self, key, record) -> None:
        if key != self._key:
            self.captures += 1
            self._key = key
        if self.graph is None or not self.enabled:
            record()
        else:
            self.graph.run(key, record)
