"""The fast grid mode's counting sort checked against its NumPy twin: random inputs, the
outputs poisoned first, and what any valid order within a cell must give."""
from __future__ import annotations

import numpy as np

from particles.backends.cellsort_plan import cell_scan_tiles
from particles.backends.reference import EMPTY_CELL, ReferenceBackend

POISON = 0xFFFFFFFF


def random_inputs(n: int, num_cells: int, rng: np.random.Generator, real=np.float32) -> dict:
    """Hashes crowded into a few cells and spread over the rest, pos and vel of NaN-free
    random values, ids a permutation: the cell sort's inputs."""
    hashes = rng.integers(0, num_cells, n, dtype=np.uint32)
    hashes[: n // 3] = rng.integers(0, min(7, num_cells), n // 3, dtype=np.uint32)
    return {"hash": hashes, "pos": rng.standard_normal((n, 4)).astype(real),
            "vel": rng.standard_normal((n, 4)).astype(real),
            "ids": rng.permutation(n).astype(np.uint32)}


def poisoned_outputs(n: int, num_cells: int, real=np.float32) -> dict:
    """Every output and scratch array filled with POISON (NaN for the reals)."""
    u = lambda size: np.full(size, POISON, dtype=np.uint32)  # noqa: E731
    return {"cell_start": u(num_cells), "cell_end": u(num_cells),
            "sorted_pos": np.full((n, 4), np.nan, real),
            "sorted_vel": np.full((n, 4), np.nan, real),
            "index": u(n), "sorted_ids": u(n), "counts": u(num_cells), "ranks": u(n),
            "tiles": u(cell_scan_tiles(num_cells))}


def reference_sort(inputs: dict, num_cells: int) -> dict:
    """The twin's outputs (within a cell: by old index)."""
    n = len(inputs["hash"])
    out = poisoned_outputs(n, num_cells, inputs["pos"].dtype)
    ReferenceBackend().cell_sort(out["cell_start"], out["cell_end"], out["sorted_pos"],
                                 out["sorted_vel"], out["index"], out["sorted_ids"],
                                 (out["counts"], out["ranks"], out["tiles"]), inputs["hash"],
                                 inputs["pos"], inputs["vel"], inputs["ids"], n, num_cells)
    return out


def check_against_reference(got: dict, inputs: dict, num_cells: int) -> None:
    """The cell ranges exactly the twin's; each cell's particles the same set; every slot
    holds the pos, vel and id of the old index it names (so nothing lost or doubled)."""
    want = reference_sort(inputs, num_cells)
    np.testing.assert_array_equal(got["cell_start"], want["cell_start"])
    np.testing.assert_array_equal(got["cell_end"], want["cell_end"])
    n = len(inputs["hash"])
    index = got["index"].astype(np.int64)
    np.testing.assert_array_equal(np.sort(index), np.arange(n))  # a permutation
    for cell in np.nonzero(want["cell_start"] != EMPTY_CELL)[0]:
        lo, hi = int(want["cell_start"][cell]), int(want["cell_end"][cell])
        np.testing.assert_array_equal(np.sort(index[lo:hi]), np.sort(want["index"][lo:hi]))
    np.testing.assert_array_equal(inputs["hash"][index], np.sort(inputs["hash"]))
    np.testing.assert_array_equal(got["sorted_pos"], inputs["pos"][index])
    np.testing.assert_array_equal(got["sorted_vel"], inputs["vel"][index])
    np.testing.assert_array_equal(got["sorted_ids"], inputs["ids"][index])
