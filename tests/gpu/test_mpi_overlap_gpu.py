"""The overlapped DEM step on the GPU: two MPI processes sharing one GPU, ``--overlap``,
give the one-process bits.

tests/test_mpi_overlap.py's spread scene (an interior on each process) and the sample's
own scene (16384 particles, 64^3), 200 steps with ``--backend cuda``: the final
checkpoints of ``particles run`` on one process and of ``mpiexec -n 2 particles run
--overlap`` (both processes on the first GPU) byte for byte, with a real interior
stepped while the halo travelled (MPI_Ialltoallv through pinned host buffers, or device
buffers with a CUDA-aware MPI).
"""
from __future__ import annotations

import os
import re

import pytest

from tests.helpers.mpi import assert_same_bits, checkpoint_arrays, mpiexec_or_skip, run_particles
from tests.test_mpi_overlap import _spread_scene

pytestmark = pytest.mark.gpu
STEPS = 200


@pytest.mark.parametrize("kind", ["spread", "default"])
def test_overlap_on_one_gpu_has_the_one_process_bits(tmp_path, kind):
    mpiexec_or_skip()
    pytest.importorskip("cupy")
    scene = "default" if kind == "default" else str(_spread_scene(tmp_path))
    first_gpu = os.environ.get("CUDA_VISIBLE_DEVICES", "0").split(",")[0]
    env = {"CUDA_VISIBLE_DEVICES": first_gpu}
    outs = {}
    for ranks in (0, 2):
        out = tmp_path / f"out_{ranks}"
        done = run_particles(ranks, ["run", scene, "--steps", str(STEPS), "--every",
                                     str(STEPS), "--backend", "cuda", "--out", str(out), "-v"]
                             + (["--overlap"] if ranks else []), tmp_path, extra_env=env)
        assert done.returncode == 0, done.stderr
        if ranks:
            interior = re.search(r"overlap: ([\d.]+) particles per process and step stepped",
                                 done.stderr)
            assert interior and float(interior.group(1)) > 0, done.stderr
        outs[ranks] = out
    name = f"checkpoint_{STEPS:08d}.npz"
    assert_same_bits(checkpoint_arrays(outs[0] / name), checkpoint_arrays(outs[2] / name),
                     f"{kind}: two processes on one GPU with --overlap against one")
