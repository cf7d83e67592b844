"""A decomposed DEM step replayed as a CUDA graph per process gives the bits of launches.

tests/helpers/mpi_graph.py on the GPU, two and three processes sharing the first GPU:
the rows padded to the model's capacity, the step captured a few times in 60 steps (no
capture failed), the whole state after them equal to 60 steps of the same scene on one
process launched kernel by kernel; with --overlap too.
"""
from __future__ import annotations

import os

import pytest

from tests.helpers.mpi import mpiexec_or_skip
from tests.test_mpi_overlap import run_graph_helper

pytestmark = pytest.mark.gpu


@pytest.mark.parametrize("ranks,overlap,grid", [(2, False, 64), (3, False, 128), (2, True, 64)])
def test_graph_replay_has_the_bits_of_launches(tmp_path, ranks, overlap, grid):
    mpiexec_or_skip()
    pytest.importorskip("cupy")
    first_gpu = os.environ.get("CUDA_VISIBLE_DEVICES", "0").split(",")[0]
    steps = 60
    reports, same = run_graph_helper(tmp_path, ranks, steps, "cuda", None, overlap,
                                     {"CUDA_VISIBLE_DEVICES": first_gpu}, grid=grid)
    assert same
    for r in reports:
        assert r["padded"] and r["padded_steps"] == steps, r
        assert r["graph_failure"] is None, r
        assert r["captures"] <= 2 + 2 * (steps // 20), r
