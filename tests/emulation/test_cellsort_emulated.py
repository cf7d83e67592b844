"""The fast grid mode's counting sort (kernels/cellsort.cuh) compiled for the host with each
block's threads std::threads, its atomics and barriers real (tests/emulation/emu_cellsort.cpp),
against its NumPy twin: a check of the kernels' logic without a GPU (needs g++ with C++20).
The GPU test is tests/gpu/test_fast_mode_gpu.py's."""
from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers.cell_sort import check_against_reference, poisoned_outputs, random_inputs

from particles.backends import cellsort_plan

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]

pytestmark = pytest.mark.skipif(shutil.which("g++") is None, reason="needs g++")


@pytest.fixture(scope="module")
def emu(tmp_path_factory):
    out = tmp_path_factory.mktemp("emu_cellsort") / "emu_cellsort.so"
    subprocess.run(["g++", "-std=c++20", "-O1", "-pthread", "-shared", "-fPIC", "-w",
                    f"-I{ROOT}", str(HERE / "emu_cellsort.cpp"), "-o", str(out)], check=True)
    return ctypes.CDLL(str(out))


def _ptr(a: np.ndarray):
    return ctypes.c_void_p(a.ctypes.data)


@pytest.mark.parametrize("n, num_cells", [(1, 1), (7, 3), (1000, 64), (3000, 4096 + 5),
                                          (2500, 2 ** 13 + 1)])
def test_the_emulated_cell_sort_agrees_with_the_twin(emu, n, num_cells):
    rng = np.random.default_rng()  # fresh inputs every run
    inputs = random_inputs(n, num_cells, rng)
    out = poisoned_outputs(n, num_cells)
    emu.emuCellSort(*(_ptr(out[k]) for k in ("cell_start", "cell_end", "sorted_pos",
                                             "sorted_vel", "index", "sorted_ids", "counts",
                                             "ranks", "tiles")),
                    *(_ptr(inputs[k]) for k in ("hash", "pos", "vel", "ids")),
                    ctypes.c_uint(n), ctypes.c_uint(num_cells))
    check_against_reference(out, inputs, num_cells)


def test_the_totals_scan_carries_over_passes_of_the_block(emu):
    """More tiles than one pass of scanCellTotalsD's block holds (2^24 cells give 8192)."""
    rng = np.random.default_rng()
    totals = rng.integers(0, 5000, 3 * cellsort_plan.CELL_SCAN_TILE + 17, dtype=np.uint32)
    got = totals.copy()
    emu.emuScanTotals(_ptr(got), ctypes.c_uint(len(got)))
    want = np.concatenate([[0], np.cumsum(totals.astype(np.int64))[:-1]]).astype(np.uint32)
    np.testing.assert_array_equal(got, want)


def test_the_host_plan_is_the_headers(emu):
    """particles/backends/cellsort_plan.py launches what cellsort.cuh is written for."""
    text = (ROOT / "kernels" / "cellsort.cuh").read_text()
    for name in ("CELL_SCAN_THREADS", "CELL_SCAN_ITEMS"):
        header = int(re.search(rf"#define {name} (\d+)", text).group(1))
        assert header == getattr(cellsort_plan, name), name
    assert emu.emuCellScanTile() == cellsort_plan.CELL_SCAN_TILE
    assert emu.emuCellScanThreads() == cellsort_plan.CELL_SCAN_THREADS
