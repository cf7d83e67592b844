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

# a particle may cross at most this many cells along the slab axis in one step (the
# run stops, naming the step, if one crosses more); SPH's CFL step and the DEM
# sample's move far less than a cell
CELLS_MOVED_PER_STEP = 1
# the cell this module computes in float64 may differ by one from the kernels' (float32)
# at a cell face
ROUNDING_CELLS = 1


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


def balanced_bounds(counts: np.ndarray, ranks: int) -> np.ndarray:
    """Boundaries that give each slab about the same number of particles: slab k ends
    after the first cell where the running count reaches (k + 1) / ranks of the total;
    every slab at least one cell wide. Integer arithmetic alone, so every process finds
    the same boundaries from the same counts."""
    counts = np.asarray(counts, dtype=np.int64)
    cells = len(counts)
    total = int(counts.sum())
    cum = np.cumsum(counts)
    bounds = np.zeros(ranks + 1, dtype=np.int64)
    bounds[ranks] = cells
    for k in range(1, ranks):
        cut = int(np.searchsorted(cum * ranks, k * total, side="left")) + 1 if total else \
            (k * cells) // ranks
        bounds[k] = min(max(cut, bounds[k - 1] + 1), cells - (ranks - k))
    return bounds


class Slabs:
    """Slabs of cells along one axis of the global grid, one per process.

    ``origin``, ``cell``, ``sides``: the grid's worldOrigin, cellSize and gridSize;
    ``periodic``: per axis; ``ranks``: the processes. ``bounds`` (ranks + 1 ints): slab
    k holds the cells [bounds[k], bounds[k + 1]) along ``axis``.
    """

    def __init__(self, origin, cell, sides, periodic, ranks: int):
        self.axis = slab_axis(sides, periodic)
        self.cells = int(sides[self.axis])
        self.periodic = bool(periodic[self.axis])
        self.ranks = int(ranks)
        if self.ranks > self.cells:
            raise ValueError(f"{self.ranks} processes for a grid of {self.cells} cells along "
                             f"{'xyz'[self.axis]}: at most {self.cells} (one slab of at least "
                             f"one cell each)")
        self.origin = float(origin[self.axis])
        self.cell = float(cell[self.axis])
        self.bounds = even_bounds(self.cells, self.ranks)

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
        new = balanced_bounds(cell_counts, self.ranks)
        moved = not np.array_equal(new, self.bounds)
        self.bounds = new
        return moved


def _to_host(a):
    return a.get() if hasattr(a, "get") else a
