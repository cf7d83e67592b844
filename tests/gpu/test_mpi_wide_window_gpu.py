"""tests/test_mpi_wide_window.py and the wide DEM domain of tests/test_mpi_shares.py on the
GPU: two processes sharing the first GPU, one of them hashing a window of 2^25 cells in
the 32-bit build (DEM's step padded and replayed as a CUDA graph, SPH's launched), with
the bits of one process on a grid within 2^24 cells."""
from __future__ import annotations

import json

import pytest

from tests.helpers.mpi import (
    ROOT,
    assert_same_bits,
    checkpoint_arrays,
    cuda_run_args,
    final_checkpoint,
    first_gpu_env,
    run_particles,
)
from tests.test_mpi_shares import WIDE, _dem_scene
from tests.test_mpi_wide_window import STATE

pytestmark = pytest.mark.gpu
STEPS = 40


def test_a_dem_window_of_2_to_the_25_cells_on_the_gpu_has_the_64_cubed_bits(tmp_path):
    wide, narrow = _dem_scene(tmp_path, WIDE), _dem_scene(tmp_path, (64, 64, 64))
    two = run_particles(2, cuda_run_args(str(wide), STEPS, tmp_path / "w2", "-v"), tmp_path,
                        extra_env=first_gpu_env(), timeout=300)
    assert two.returncode == 0, two.stderr
    assert "-DPARTICLES_WIDE_HASH=1" in two.stderr and "bounds [0, " in two.stderr, two.stderr
    one = run_particles(0, cuda_run_args(str(narrow), STEPS, tmp_path / "n1"), tmp_path,
                        extra_env=first_gpu_env(), timeout=300)
    assert one.returncode == 0, one.stderr
    a, b = final_checkpoint(tmp_path / "n1", STEPS), final_checkpoint(tmp_path / "w2", STEPS)
    assert_same_bits({k: a[k] for k in ("position", "velocity")},
                     {k: b[k] for k in ("position", "velocity")}, "wide DEM on 2, GPU")


def test_a_dam_break_window_of_2_to_the_25_cells_on_the_gpu_has_the_short_tanks_bits(tmp_path):
    script = [str(ROOT / "tests" / "helpers" / "tall_dambreak.py")]
    two = run_particles(2, [str(tmp_path / "tall.npz"), "20", "tall", "cuda"], tmp_path,
                        python_args=script, extra_env=first_gpu_env(), timeout=300)
    assert two.returncode == 0, two.stderr
    report = json.loads(two.stdout.strip().splitlines()[-1])
    assert max(report["windows"]) > 2 ** 24 and min(report["owned"]) > 0, report
    one = run_particles(0, [str(tmp_path / "short.npz"), "20", "cuda"], tmp_path,
                        python_args=script, extra_env=first_gpu_env(), timeout=300)
    assert one.returncode == 0, one.stderr
    a, b = checkpoint_arrays(tmp_path / "short.npz"), checkpoint_arrays(tmp_path / "tall.npz")
    assert_same_bits({k: a[k] for k in STATE}, {k: b[k] for k in STATE}, "tall on 2, GPU")
