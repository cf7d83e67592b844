"""Two MPI processes sharing one GPU give the one-process bits, for both models.

The small DEM scene and dam break of tests/test_mpi.py, and the sample's own scene
(16384 particles, 64^3), 200 steps with ``--backend cuda``: the final checkpoints of
``particles run`` on one process and of ``mpiexec -n 2 particles run`` (both processes
on the first GPU: CUDA_VISIBLE_DEVICES) byte for byte.
"""
from __future__ import annotations

import os

import pytest

from tests.helpers.mpi import (
    assert_same_bits,
    checkpoint_arrays,
    mpiexec_or_skip,
    run_particles,
    small_scene_files,
)

pytestmark = pytest.mark.gpu
STEPS = 200


@pytest.mark.parametrize("kind", ["dem", "sph", "default"])
def test_two_processes_on_one_gpu_have_the_one_process_bits(tmp_path, kind):
    mpiexec_or_skip()
    scene = "default" if kind == "default" else str(small_scene_files(tmp_path)[kind])
    first_gpu = os.environ.get("CUDA_VISIBLE_DEVICES", "0").split(",")[0]
    env = {"CUDA_VISIBLE_DEVICES": first_gpu}
    outs = {}
    for ranks in (0, 2):
        out = tmp_path / f"out_{ranks}"
        done = run_particles(ranks, ["run", scene, "--steps", str(STEPS), "--every",
                                     str(STEPS), "--backend", "cuda", "--out", str(out)],
                             tmp_path, extra_env=env)
        assert done.returncode == 0, done.stderr
        outs[ranks] = out
    name = f"checkpoint_{STEPS:08d}.npz"
    assert_same_bits(checkpoint_arrays(outs[0] / name), checkpoint_arrays(outs[2] / name),
                     f"{kind}: two processes on one GPU against one")
