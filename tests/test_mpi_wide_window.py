"""A decomposed run whose process's window of the grid holds more than 2^24 cells (the
model hashes in 32 bits), and what stops every process when one fails alone.

A window beyond 2^24 cells once stalled a decomposed step: a process whose count outgrew
its grid rebuilt it with the 24-bit hash's limit, raised alone in the hand-over to its
model, and its peers waited in the step's next collective call for ever. Here: a dam
break two processes step with a window of 2^25 cells, with the one-process bits; a
failure injected on one process in the step's own work (tests/helpers/mpi_fail.py) stops
both with its line, DEM and SPH (inside SPH's step, before its reduction, too); one
outside any agreement stops the run after the lone
failure's grace, its line first. Under mpiexec on the numpy backend; skips when mpi4py
or mpiexec is missing (the DEM window beyond 2^24: tests/test_mpi_shares.py).
"""
from __future__ import annotations

import json

import pytest

from particles.grid import MAX_GRID_CELLS
from tests.helpers.mpi import (
    ROOT,
    assert_same_bits,
    checkpoint_arrays,
    run_particles,
    small_scene_files,
)

STATE = ("position", "velocity", "density", "mass", "ptype", "steps", "time", "last_dt")


def test_a_dam_break_whose_window_holds_2_to_the_25_cells_steps_on_two_processes(tmp_path):
    """The tall tank's grid holds 2^25 cells (8 x 2^22 in 2D); cut along y, the second
    process's window is all of it and both own part of the column. 20 steps give the bits
    of the short tank on one process (the same keys: y * nx + x)."""
    script = [str(ROOT / "tests" / "helpers" / "tall_dambreak.py")]
    two = run_particles(2, [str(tmp_path / "tall.npz"), "20", "tall"], tmp_path,
                        python_args=script, timeout=120)
    assert two.returncode == 0, two.stderr
    report = json.loads(two.stdout.strip().splitlines()[-1])
    assert max(report["windows"]) > MAX_GRID_CELLS and min(report["owned"]) > 0, report
    one = run_particles(0, [str(tmp_path / "short.npz"), "20"], tmp_path, python_args=script)
    assert one.returncode == 0, one.stderr
    a, b = checkpoint_arrays(tmp_path / "short.npz"), checkpoint_arrays(tmp_path / "tall.npz")
    assert_same_bits({k: a[k] for k in STATE}, {k: b[k] for k in STATE}, "tall on 2")


def _failed_run(tmp_path, kind: str, where: str):
    """A 2-process run of the small ``kind`` scene whose process 1 fails at ``where``
    (tests/helpers/mpi_fail.py): exit 2 and exactly one error line, that failure's; the
    run and the line."""
    scene = small_scene_files(tmp_path)[kind]
    done = run_particles(2, [where, "1", "run", str(scene), "--steps", "6", "--backend",
                             "numpy", "--out", str(tmp_path / "out")], tmp_path,
                         python_args=[str(ROOT / "tests" / "helpers" / "mpi_fail.py")],
                         timeout=60)
    assert done.returncode == 2, (done.returncode, done.stderr)
    errors = [line for line in done.stderr.splitlines() if "error" in line]
    assert errors == [f"particles run: error: process 1: ValueError: a failure injected in "
                      f"{where} on process 1"], done.stderr
    return done, errors[0]


@pytest.mark.parametrize("kind", ["dem", "sph"])
def test_a_failure_in_one_process_step_stops_every_process_with_its_line(tmp_path, kind):
    """Process 1 fails handing its rows to the model at the third step (the stalled wide
    window's place): the step's agreement tells process 0, both stop, one line, exit 2.
    SPH's step reduces its dt over every process in its middle: the failure is agreed on
    before the model's step, else process 0 would wait in that reduction."""
    done, line = _failed_run(tmp_path, kind, "hand-over")
    assert done.stderr.rstrip().endswith(line), done.stderr


def test_a_failure_inside_the_sph_step_before_its_reduction_stops_every_process(tmp_path):
    """Process 1 fails in SPH's step before its dt is reduced over every process, where
    process 0 waits: the failed process makes that reduction with a neutral value, both
    meet at the step's agreement and stop with the one line, exit 2, no abort."""
    done, line = _failed_run(tmp_path, "sph", "model-step")
    assert done.stderr.rstrip().endswith(line) and "MPI_Abort" not in done.stderr, done.stderr


def test_a_failure_outside_any_agreement_stops_the_run_after_the_grace(tmp_path):
    """Process 1 fails between two steps, where no agreement is (its peer waits in the
    step's exchange): after the grace (cut to 2 s) it says its line and stops every
    process (MPI_Abort, whose own line follows), exit 2."""
    done, line = _failed_run(tmp_path, "dem", "alone")
    assert "MPI_Abort" in done.stderr.split(line)[1], done.stderr
