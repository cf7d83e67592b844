"""Two MPI processes sharing one GPU give the one-process bits, for both models.

The small DEM scene and dam break of tests/test_mpi.py, and the sample's own scene
(16384 particles, 64^3), 200 steps with ``--backend cuda``: the final checkpoints of
``particles run`` on one process and of ``mpiexec -n 2 particles run`` (both processes
on the first GPU: CUDA_VISIBLE_DEVICES) byte for byte.
"""
from __future__ import annotations

import pytest

from tests.helpers.mpi import (
    assert_same_bits,
    mpiexec_or_skip,
    one_and_two_on_one_gpu,
    small_scene_files,
)

pytestmark = pytest.mark.gpu
STEPS = 200


@pytest.mark.parametrize("kind", ["dem", "sph", "default"])
def test_two_processes_on_one_gpu_have_the_one_process_bits(tmp_path, kind):
    mpiexec_or_skip()
    scene = "default" if kind == "default" else str(small_scene_files(tmp_path)[kind])

    def check_two(stderr):  # one GPU for both: MPI (NCCL refuses two processes on one GPU)
        assert "exchange through MPI" in stderr, stderr
        assert stderr.count("processes share GPUs on") == 1, stderr  # said once
    one, two = one_and_two_on_one_gpu(tmp_path, scene, STEPS, check_two=check_two)
    assert_same_bits(one, two, f"{kind}: two processes on one GPU against one")


def test_four_processes_on_one_gpu_build_their_share_and_hold_a_window(tmp_path):
    """tests/test_mpi.py's memory test with --backend cuda: each of 4 processes (all on
    the first GPU) builds its 1024 ids alone, holds about its share and halo in buffers
    that stop growing (the model's, and the exchange's: the same ones, and the memory
    pool's bytes in use steady after the second step), hashes into a window of the 64^3
    grid, and after 19 steps the bits are one process's on the GPU."""
    import json
    import subprocess
    import sys

    from tests.helpers.mpi import ROOT, environment, first_gpu_env
    n, ranks = 4096, 4
    done = subprocess.run([mpiexec_or_skip(), "-n", str(ranks), sys.executable,
                           str(ROOT / "tests" / "helpers" / "mpi_held.py"), "random", str(n),
                           "19", "cuda"], cwd=tmp_path,
                          env=environment(first_gpu_env()),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    reports = sorted((json.loads(line) for line in done.stdout.splitlines() if line.strip()),
                     key=lambda r: r["rank"])
    assert [r["rank"] for r in reports] == list(range(ranks))
    for r in reports:
        assert r["backend"] == "cuda", r
        assert r["first_grid_particles"] == n // ranks, r
        assert r["most_grid_particles"] <= 2 * n // ranks, r
        assert r["grids_built_after_two_steps"] == 0, r
        assert r["exchange_allocations_after_two_steps"] == 0, r
        assert r["exchange_buffers_kept"] is True, r
        assert r["grid_cells"] < r["global_cells"], r
        # the pool's bytes in use after each step move only with the step's own masks (a
        # bool per local particle, in 512-byte units); a buffer of rows reallocated would
        # add a quarter of its count times the row's 40 bytes
        used, local = r["pool_used_bytes"], r["local_counts"]
        assert len(used) == 19 - 2, r
        assert max(used) - min(used) <= 2 * (max(local) - min(local)) + 2 * 1024, r
    assert reports[0]["same_bits"] is True
