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

import re

import pytest

from tests.helpers.mpi import assert_same_bits, mpiexec_or_skip, one_and_two_on_one_gpu
from tests.test_mpi_overlap import _spread_scene

pytestmark = pytest.mark.gpu
STEPS = 200


@pytest.mark.parametrize("kind", ["spread", "default"])
def test_overlap_on_one_gpu_has_the_one_process_bits(tmp_path, kind):
    mpiexec_or_skip()
    pytest.importorskip("cupy")
    scene = "default" if kind == "default" else str(_spread_scene(tmp_path))

    def check_two(stderr):
        interior = re.search(r"overlap: ([\d.]+) particles per process and step stepped",
                             stderr)
        assert interior and float(interior.group(1)) > 0, stderr
    one, two = one_and_two_on_one_gpu(tmp_path, scene, STEPS, extra=["-v"],
                                      two_extra=["--overlap"], check_two=check_two)
    assert_same_bits(one, two, f"{kind}: two processes on one GPU with --overlap against one")
