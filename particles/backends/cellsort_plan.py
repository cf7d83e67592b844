"""The shape of the fast grid mode's counting sort (kernels/cellsort.cuh): plain Python,
so that the grid sizes its scratch and the CUDA backend launches the same plan."""
from __future__ import annotations

# must match cellsort.cuh
CELL_SCAN_THREADS = 256
CELL_SCAN_ITEMS = 8
CELL_SCAN_TILE = CELL_SCAN_THREADS * CELL_SCAN_ITEMS


def cell_scan_tiles(num_cells: int) -> int:
    """Blocks of scanCellsD for ``num_cells`` cells (the tiles' totals held)."""
    return max(1, -(-int(num_cells) // CELL_SCAN_TILE))
