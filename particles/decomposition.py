"""The grid cut into slabs, one per process: the geometry of a decomposed run.

Every process keeps the global grid (origin, cell size, sides, the hash's wrap), so a
particle's cell and its neighbours' order within a cell are those of a one-process run.
Here: the slab axis, each process's range of cells along it (``bounds``), who owns a
particle (by its cell along the axis), which particles a process needs as its halo
(those within ``depth`` cells of its slab), the depth one step needs, and the balance
of the slabs by particle counts. Plain array arithmetic on NumPy or CuPy arrays
(``xp``); the transport and the stepping live in transport.py and distributed.py.
"""
from __future__ import annotations

import numpy as np

from .grid import MAX_GRID_CELLS, MAX_WIDE_GRID_CELLS

# a particle may cross at most this many cells along the slab axis in one step (the
# run stops, naming the step, if one crosses more); SPH's CFL step and the DEM
# sample's move far less than a cell
CELLS_MOVED_PER_STEP = 1
# the cell this module computes in float64 may differ by one from the kernels' (float32)
# at a cell face
ROUNDING_CELLS = 1
# cells beyond the halo a step of a process may read: a move, the rounding, one stencil
STEP_REACH = CELLS_MOVED_PER_STEP + ROUNDING_CELLS + 1


def halo_depth(stages, moves: int = CELLS_MOVED_PER_STEP) -> int:
    """Cells of halo one step needs on each side of a slab: every stage that reads
    neighbours' values reaches one stencil (one cell) further; a stage on positions that
    have moved since the step began reaches ``moves`` more cells for the particle and as
    many for its neighbours; plus a cell for rounding. ``stages``: Model.halo_stages()."""
    stages = tuple(stages)
    if not stages:
        raise ValueError("a model step must name at least one neighbour stage")
    return sum(1 + (2 * moves if moved else 0) for moved in stages) + ROUNDING_CELLS


def slab_axis(sides, periodic) -> int:
    """The longest axis in cells, a non-periodic one where there is one (the first of
    equals)."""
    order = [k for k in range(3) if not periodic[k]] or [0, 1, 2]
    return max(order, key=lambda k: (sides[k], -k))


def even_bounds(cells: int, ranks: int) -> np.ndarray:
    """ranks + 1 cell boundaries cutting ``cells`` into slabs of (nearly) equal width."""
    return np.array([(k * cells) // ranks for k in range(ranks + 1)], dtype=np.int64)


def provisional_window(sides, periodic) -> tuple[int, int, int]:
    """The sides a process of a decomposed run may build its model's grid with before its
    slab is cut: the domain's where the 24-bit hash holds it, else one cell along the slab
    axis (few cells allocated; the model steps only after Slabs.window has replaced it)."""
    sides = tuple(int(v) for v in sides)
    if sides[0] * sides[1] * sides[2] <= MAX_GRID_CELLS:
        return sides
    out = list(sides)
    out[slab_axis(sides, periodic)] = 1
    return tuple(out)


def balanced_bounds(counts: np.ndarray, ranks: int, widest: int | None = None) -> np.ndarray:
    """Boundaries that give each slab about the same number of particles: slab k ends
    after the first cell where the running count reaches (k + 1) / ranks of the total;
    every slab at least one cell wide and at most ``widest`` (so that its window of the
    grid fits the hash: a sparse end is cut by cells). Integer arithmetic alone, so every
    process finds the same boundaries from the same counts."""
    counts = np.asarray(counts, dtype=np.int64)
    cells = len(counts)
    widest = cells if widest is None else int(widest)
    if ranks * widest < cells:
        raise ValueError(f"{ranks} slabs of at most {widest} cells cannot cover {cells}")
    total = int(counts.sum())
    cum = np.cumsum(counts)
    bounds = np.zeros(ranks + 1, dtype=np.int64)
    bounds[ranks] = cells
    for k in range(1, ranks):
        cut = int(np.searchsorted(cum * ranks, k * total, side="left")) + 1 if total else \
            (k * cells) // ranks
        low = max(bounds[k - 1] + 1, cells - (ranks - k) * widest)  # room for the rest
        high = min(bounds[k - 1] + widest, cells - (ranks - k))
        bounds[k] = min(max(cut, low), high)
    return bounds


def window_side(cells: int) -> int:
    """The hash's side along the slab axis for a slab and its halo of ``cells`` cells: a
    power of two with two cells more each side (a particle that steps out, and its
    stencil), so that no two cells a step visits share a key."""
    return 1 << max(0, (cells + 4 - 1).bit_length())


def hash_name(limit: int) -> str:
    """The hash that holds ``limit`` cells, for a refusal's line."""
    return "2^24, the hash's 24-bit multiplies" if limit <= MAX_GRID_CELLS else \
        "2^31, the 32-bit hash's"


def widest_slab(sides, axis: int, periodic: bool, depth: int,
                limit: int = MAX_GRID_CELLS) -> int:
    """The widest slab (cells along ``axis``) whose window of the grid, with a halo of
    ``depth`` cells each side, holds at most ``limit`` cells (MAX_GRID_CELLS, or
    MAX_WIDE_GRID_CELLS where the model hashes in 32 bits): the whole axis where the whole
    grid does. ValueError where no slab's window fits."""
    sides = [int(v) for v in sides]
    total = sides[0] * sides[1] * sides[2]
    if total <= limit:
        return sides[axis]
    cross = total // sides[axis]
    shape = "x".join(str(v) for v in sides)
    if periodic:
        raise ValueError(f"a grid of {shape} = {total} cells, periodic along "
                         f"{'xyz'[axis]}: its windows are the whole grid, at most {limit} "
                         f"cells ({hash_name(limit)}) are allowed")
    side = 1 << max(0, (limit // cross).bit_length() - 1) if cross <= limit else 0
    widest = side - 4 - 2 * depth
    if widest < 1:
        raise ValueError(f"a grid of {shape} = {total} cells: a window of it one cell wide "
                         f"along {'xyz'[axis]} with the halo of {depth} cells holds more "
                         f"than {limit} cells ({hash_name(limit)}); allowed: "
                         f"a cross-section of at most {limit // window_side(1 + 2 * depth)} "
                         f"cells")
    return widest


class Slabs:
    """Slabs of cells along one axis of the global grid, one per process.

    ``origin``, ``cell``, ``sides``: the grid's worldOrigin, cellSize and gridSize (the
    whole domain's, which may hold more cells than one process's hash may); ``periodic``:
    per axis; ``ranks``: the processes; ``depth``: the halo's cells each side. ``bounds``
    (ranks + 1 ints): slab k holds the cells [bounds[k], bounds[k + 1]) along ``axis``,
    none wider than ``widest`` cells, so that each process's window (``window``) is
    within the ``limit`` cells the model's hash holds (MAX_GRID_CELLS; MAX_WIDE_GRID_CELLS
    in the 32-bit build, which a domain of more than 2^24 cells gets).
    """

    def __init__(self, origin, cell, sides, periodic, ranks: int, depth: int = 0,
                 limit: int = MAX_GRID_CELLS):
        self.sides = tuple(int(v) for v in sides)
        self.axis = slab_axis(sides, periodic)
        self.cells = int(sides[self.axis])
        self.periodic = bool(periodic[self.axis])
        self.ranks = int(ranks)
        self.depth = int(depth)
        if self.ranks > self.cells:
            raise ValueError(f"{self.ranks} processes for a grid of {self.cells} cells along "
                             f"{'xyz'[self.axis]}: at most {self.cells} (one slab of at least "
                             f"one cell each)")
        if limit not in (MAX_GRID_CELLS, MAX_WIDE_GRID_CELLS):
            raise ValueError(f"limit {limit}: the hash holds {MAX_GRID_CELLS} or "
                             f"{MAX_WIDE_GRID_CELLS} cells")
        self.limit = int(limit)
        self.widest = widest_slab(self.sides, self.axis, self.periodic, self.depth, limit)
        if self.ranks * self.widest < self.cells:
            shape = "x".join(str(v) for v in self.sides)
            need = -(-self.cells // self.widest)
            raise ValueError(f"{self.ranks} processes for a grid of {shape} = "
                             f"{int(np.prod(self.sides))} cells: each window of the grid holds "
                             f"at most {limit} cells ({hash_name(limit)}), a slab at most "
                             f"{self.widest} cells along "
                             f"{'xyz'[self.axis]}; allowed: at least {need} processes")
        self.origin = float(origin[self.axis])
        self.cell = float(cell[self.axis])
        self.bounds = even_bounds(self.cells, self.ranks)

    def window(self, rank: int) -> tuple[int, int, int]:
        """The grid sides process ``rank`` hashes into: along the slab axis its slab and
        halo (window_side), the whole grid's side where that is as narrow (or the axis is
        periodic); the other axes whole."""
        lo = max(0, int(self.bounds[rank]) - self.depth)
        hi = min(self.cells, int(self.bounds[rank + 1]) + self.depth)
        side = window_side(hi - lo)
        sides = list(self.sides)
        if not self.periodic and side < sides[self.axis]:
            sides[self.axis] = side
        return tuple(sides)

    # -- where particles are ------------------------------------------------------------
    def cell_of(self, xp, pos):
        """The cell index along the axis of each position ((n, >= 3) array): floor((p -
        origin) / cell), wrapped on a periodic axis, else clipped to the grid (the hash
        wraps a particle outside; its neighbours there are in the same clipped cell)."""
        c = xp.floor((pos[:, self.axis].astype(np.float64) - self.origin) / self.cell)
        c = xp.nan_to_num(c, nan=0.0, posinf=self.cells, neginf=-1.0)
        c = xp.clip(c, -2.0 ** 62, 2.0 ** 62).astype(np.int64)
        return c % self.cells if self.periodic else xp.clip(c, 0, self.cells - 1)

    def owner(self, xp, cells):
        """The process owning each cell."""
        edges = xp.asarray(self.bounds[1:-1])
        return xp.searchsorted(edges, cells, side="right")

    def distance(self, xp, cells, rank: int):
        """Cells between each cell and slab ``rank`` (0 inside it), across the seam of a
        periodic axis."""
        lo, hi = int(self.bounds[rank]), int(self.bounds[rank + 1]) - 1
        if self.periodic:
            inside = (cells >= lo) & (cells <= hi)
            d = xp.minimum((lo - cells) % self.cells, (cells - hi) % self.cells)
            return xp.where(inside, 0, d)
        return xp.maximum(xp.maximum(lo - cells, cells - hi), 0)

    def face_distance(self, xp, cells, rank: int):
        """Cells between each cell and the nearest cell of another process's slab (0 for
        a cell outside slab ``rank``; a slab end that borders no other slab is no face):
        a particle further than the step's halo depth from that face reads no particle
        held by another process."""
        others = [self.distance(xp, cells, r) for r in range(self.ranks) if r != rank]
        if not others:
            return xp.full(cells.shape, self.cells + 1, dtype=np.int64)
        out = others[0]
        for d in others[1:]:
            out = xp.minimum(out, d)
        return out

    def padding_column(self, rank: int, window: int, margin: int = 1,
                       allowed: tuple[int, int] | None = None) -> int | None:
        """A cell column along the axis (of the global grid) whose key in a window of
        ``window`` columns (the hash wraps there), and ``margin`` keys either side of it
        (room for what stand-ins may move in a step), no particle of process ``rank``'s
        step reads: its slab and halo (within the grid on a closed axis), the cells they
        may cross in the step and the rounding, one stencil further (STEP_REACH); the
        one furthest from the slab of the columns ``allowed`` (first, last; all if None),
        or None where the window has no such room. Stand-in
        rows placed there are never read, so a step may run at a fixed count (its CUDA
        graph replayed while the count changes)."""
        lo, hi = int(self.bounds[rank]) - self.depth, int(self.bounds[rank + 1]) + self.depth
        if not self.periodic:
            lo, hi = max(lo, 0), min(hi, self.cells)
        used = {c % window for c in range(lo - STEP_REACH, hi + STEP_REACH)}
        slab = (int(self.bounds[rank]), int(self.bounds[rank + 1]))
        first, last = (0, self.cells - 1) if allowed is None else allowed
        for c in sorted(range(max(first, 0), min(last, self.cells - 1) + 1),
                        key=lambda c: -self._gap(c, *slab)):
            if not {(c + d) % window for d in range(-margin, margin + 1)} & used:
                return c
        return None

    def _gap(self, c: int, lo: int, hi: int) -> int:
        d = max(lo - c, c - hi + 1, 0)
        return min(d, self.cells - d) if self.periodic else d

    def cells_moved(self, xp, before, after):
        """How many cells each particle crossed along the axis (the shorter way round on a
        periodic axis)."""
        d = xp.abs(after - before)
        return xp.minimum(d, self.cells - d) if self.periodic else d

    # -- balance ------------------------------------------------------------------------
    def counts(self, xp, cells) -> np.ndarray:
        """Particles per cell along the axis (host int64)."""
        return np.asarray(_to_host(xp.bincount(cells, minlength=self.cells)), dtype=np.int64)

    def slab_counts(self, cell_counts: np.ndarray) -> np.ndarray:
        cum = np.concatenate([[0], np.cumsum(cell_counts)])
        return cum[self.bounds[1:]] - cum[self.bounds[:-1]]

    def imbalance(self, cell_counts: np.ndarray) -> float:
        """The fullest slab's particles over the mean (1: balanced)."""
        per = self.slab_counts(cell_counts)
        mean = per.sum() / self.ranks
        return float(per.max() / mean) if mean > 0 else 1.0

    def rebalance(self, cell_counts: np.ndarray) -> bool:
        """Move the boundaries to balance these counts; True if they moved."""
        new = balanced_bounds(cell_counts, self.ranks, self.widest)
        moved = not np.array_equal(new, self.bounds)
        self.bounds = new
        return moved


def _to_host(a):
    return a.get() if hasattr(a, "get") else a
