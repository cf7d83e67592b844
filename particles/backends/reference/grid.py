"""The grid's twins: calcGridPos, calcGridHash, calcHashD, the stable sort,
reorderDataAndFindCellStartD, the fast mode's counting sort (kernels/cellsort.cuh), and
the neighbour-cell loop the pair kernels share (forEachNeighbourCell in
kernels/neighbours.cuh: ``neighbour_cells``)."""
from __future__ import annotations

import numpy as np

EMPTY_CELL = np.uint32(0xFFFFFFFF)


def find_cell_ranges(cell_start: np.ndarray, cell_end: np.ndarray, hashes: np.ndarray) -> None:
    """The cells of sorted ``hashes``, in place: cell_start[h] / cell_end[h] the first and
    one past the last index holding h; every other cell_start is EMPTY_CELL (its
    cell_end is left as it was, as the kernel leaves it)."""
    n = len(hashes)
    cell_start[:] = EMPTY_CELL
    if n == 0:
        return
    first = np.ones(n, dtype=bool)
    first[1:] = hashes[1:] != hashes[:-1]
    starts = np.nonzero(first)[0]
    cell_start[hashes[starts]] = starts.astype(np.uint32)
    ends = np.append(starts[1:], n)
    cell_end[hashes[starts]] = ends.astype(np.uint32)


class GridReference:
    """Hashing, sorting and reordering on host arrays; ``self.params`` is the constant memory."""

    def calc_grid_pos(self, p: np.ndarray) -> np.ndarray:
        """floorf((p - worldOrigin) / cellSize) as int32, saturating like CUDA's cvt; in
        float64 with PARTICLES_SPH_FLOAT64 (the kernels' calcGridPos(double3))."""
        params = self.params
        origin = params.worldOrigin.as_array().astype(self.real)
        cell = params.cellSize.as_array().astype(self.real)
        g = np.floor((p[..., :3].astype(self.real) - origin) / cell).astype(np.float64)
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
                       num_particles: int, reorder=None) -> tuple[np.ndarray, np.ndarray]:
        """Stable sort of (hash, index) by hash; returns the arrays holding the result.
        ``reorder`` (sorted_pos, sorted_vel, old_pos, old_vel): the one-sweep sort's fused
        last pass (onesweepReorderPass<I>D), whose twin is the sort followed by the
        reorder's gather."""
        n = num_particles
        order = np.argsort(grid_particle_hash[:n], kind="stable")
        grid_particle_hash[:n] = grid_particle_hash[:n][order]
        grid_particle_index[:n] = grid_particle_index[:n][order]
        if reorder is not None:
            sorted_pos, sorted_vel, old_pos, old_vel = reorder
            index = grid_particle_index[:n]
            sorted_pos[:n] = old_pos[index]
            sorted_vel[:n] = old_vel[index]
        return grid_particle_hash, grid_particle_index

    def find_cell_start(self, cell_start, cell_end, grid_particle_hash, num_particles: int,
                        num_cells: int) -> None:
        """findCellStartD: the reorder's cell ranges alone, from the sorted hashes."""
        find_cell_ranges(cell_start[:num_cells], cell_end[:num_cells],
                         grid_particle_hash[:num_particles])

    def reorder_data_and_find_cell_start(self, cell_start, cell_end, sorted_pos, sorted_vel,
                                         grid_particle_hash, grid_particle_index, old_pos,
                                         old_vel, num_particles: int, num_cells: int) -> None:
        n = num_particles
        find_cell_ranges(cell_start[:num_cells], cell_end[:num_cells], grid_particle_hash[:n])
        index = grid_particle_index[:n]
        sorted_pos[:n] = old_pos[index]
        sorted_vel[:n] = old_vel[index]

    def cell_sort(self, cell_start, cell_end, sorted_pos, sorted_vel, grid_particle_index,
                  sorted_id, scratch, grid_particle_hash, old_pos, old_vel, old_id,
                  num_particles: int, num_cells: int) -> None:
        """The fast mode's counting sort (countCellsD, scanCellsD, scanCellTotalsD,
        cellRangesD, scatterCellsD): every cell's range, EMPTY_CELL as the start of an empty
        one and its end its scan; pos, vel and ids moved to their slots; each slot's old
        index in ``grid_particle_index``. Within a cell the order is by old index (the
        kernels' is the atomics', any order), so the ranges and the set of each cell are
        the kernels' exactly. ``scratch``: (counts, ranks, tile totals), as the kernels'."""
        n, cells = num_particles, num_cells
        counts, ranks, _tiles = scratch
        hashes = grid_particle_hash[:n].astype(np.int64)
        order = np.argsort(hashes, kind="stable")
        count = np.bincount(hashes, minlength=cells)[:cells]
        scan = np.cumsum(count) - count  # exclusive
        counts[:cells] = count
        # the rank of each particle in its cell: its place among the cell's, by old index
        ranks[order] = (np.arange(n) - scan[hashes[order]]).astype(np.uint32)
        cell_end[:cells] = scan + count
        cell_start[:cells] = np.where(count > 0, scan, EMPTY_CELL)
        slot = scan[hashes] + ranks[:n]
        sorted_pos[slot] = old_pos[:n]
        sorted_vel[slot] = old_vel[:n]
        grid_particle_index[slot] = np.arange(n, dtype=np.uint32)
        sorted_id[slot] = old_id[:n]

    def copy_array(self, dst, src) -> None:
        """dst[...] = src (a device-to-device copy on the GPU)."""
        dst[...] = src

    def neighbour_cells(self, grid_pos: np.ndarray, cell_start: np.ndarray,
                        cell_end: np.ndarray, z_range: int, reach: int = 1):
        """The neighbour cells of every cell in ``grid_pos`` ((m, 3) integers), in the
        kernels' order (forEachNeighbourCell<R>, R = ``reach``): grid_pos + (dx, dy, dz), dz
        outer from -z_range to z_range (1: 27 cells; 0: the 9 of a 2D scene), then dy, then
        dx, each from -reach to reach (2: SPH's cells of half the support, 125 cells), through
        calc_grid_hash's wrap (a periodic z reaches across the seam).
        Yields per cell (start, count), int64 arrays of m: the cell's first sorted index
        and how many it holds, count 0 for an empty cell (cell_start EMPTY_CELL)."""
        gp = np.asarray(grid_pos).astype(np.int64)
        for dz in range(-z_range, z_range + 1):
            for dy in range(-reach, reach + 1):
                for dx in range(-reach, reach + 1):
                    h = self.calc_grid_hash(gp + np.array([dx, dy, dz]))
                    start = cell_start[h]
                    occupied = start != EMPTY_CELL
                    start = np.where(occupied, start, 0).astype(np.int64)
                    count = np.where(occupied, cell_end[h].astype(np.int64) - start, 0)
                    yield start, count
