"""A decomposed DEM step with its exchange overlapped keeps the one-process bits.

``mpiexec -n 2`` and ``-n 3 particles run --overlap`` of a DEM scene spread over the
whole box (so that each process has an interior further than the halo can reach from
its faces) and a block thrown across the slabs (so that particles migrate), against the
same run on one process and the decomposed run without overlap: the final checkpoints
byte for byte, the diagnostics line for line, and a real share of each step computed
while the halo was in flight. The dam break refuses --overlap (its time step is a
reduction over every process in the middle of its step); the face distances the split
rests on; the exchange's cost split that ``particles bench`` prints.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from particles.decomposition import Slabs
from tests.helpers.mpi import (
    assert_same_bits,
    checkpoint_arrays,
    mpiexec_or_skip,
    run_particles,
    small_scene_files,
)

STEPS = 100


def _spread_scene(folder: Path) -> Path:
    path = folder / "spread.toml"
    path.write_text('[scene]\nname = "spread"\nmodel = "dem"\n[domain]\n'
                    'units = "dimensionless"\ngrid_size = 32\nparticle_radius = 0.03125\n'
                    '[time]\ndt = 0.5\nsteps = 10\n'
                    '[[block]]\ntype = "random"\ncount = 1200\n'
                    '[[block]]\ntype = "box"\nstart = 1200\ncount = 300\n'
                    'min = [-0.9, -0.9, -0.9]\nmax = [0.2, 0.5, 0.1]\n'
                    'velocity = [0.01, 0.0, 0.0]\n')
    return path


@pytest.fixture(scope="module")
def spread(tmp_path_factory):
    mpiexec_or_skip()
    folder = tmp_path_factory.mktemp("overlap")
    scene = _spread_scene(folder)
    out = folder / "one"
    done = run_particles(0, ["run", str(scene), "--steps", str(STEPS), "--every", "50",
                             "--backend", "numpy", "--out", str(out)], folder)
    assert done.returncode == 0, done.stderr
    return folder, scene, out


@pytest.mark.parametrize("ranks,overlap", [(2, True), (2, False), (3, True)])
def test_overlapped_step_has_the_one_process_bits(spread, ranks, overlap):
    folder, scene, one = spread
    out = folder / f"{ranks}_{overlap}"
    done = run_particles(ranks, ["run", str(scene), "--steps", str(STEPS), "--every", "50",
                                 "--backend", "numpy", "--out", str(out), "-v"]
                         + (["--overlap"] if overlap else []), folder)
    assert done.returncode == 0, done.stderr
    name = f"checkpoint_{STEPS:08d}.npz"
    assert_same_bits(checkpoint_arrays(one / name), checkpoint_arrays(out / name),
                     f"DEM on {ranks} processes, overlap {overlap}")
    assert (one / "diagnostics.csv").read_text() == (out / "diagnostics.csv").read_text()
    moves = re.search(r"decomposition: (\d+) particle moves", done.stderr)
    assert moves and int(moves.group(1)) > 0, done.stderr  # migration did happen
    interior = re.search(r"overlap: ([\d.]+) particles per process and step stepped while "
                         r"the halo travelled", done.stderr)
    if not overlap:
        assert interior is None, done.stderr
        return
    assert "overlap: the interior stepped while the halo travels" in done.stderr
    # a real interior: about a third of the 1500 particles' shares went ahead of the halo
    assert interior and float(interior.group(1)) > 1500 / ranks / 5, done.stderr


def test_the_dam_break_refuses_overlap(tmp_path):
    mpiexec_or_skip()
    scene = small_scene_files(tmp_path)["sph"]
    done = run_particles(2, ["run", str(scene), "--steps", "2", "--backend", "numpy",
                             "--out", str(tmp_path / "out"), "--overlap"], tmp_path)
    assert done.returncode == 2, done.stderr
    lines = [ln for ln in done.stderr.splitlines() if "error" in ln]
    assert len(lines) == 1, done.stderr
    assert "--overlap" in lines[0] and "SPH" in lines[0] and "allowed: --overlap with DEM" \
        in lines[0], done.stderr


def test_bench_prints_the_exchange_split(tmp_path):
    mpiexec_or_skip()
    done = run_particles(2, ["bench", "-n", "1024", "--grid", "32", "--radius", "0.03125",
                             "-i", "3", "--backend", "numpy", "--overlap"], tmp_path)
    assert done.returncode == 0, done.stderr
    line = re.search(r"exchange: ([\d.]+) ms of [\d.]+ ms per step .*; pack ([\d.]+), "
                     r"transfer ([\d.]+), wait ([\d.]+), unpack ([\d.]+) ms", done.stdout)
    assert line, done.stdout
    total, *parts = (float(v) for v in line.groups())
    assert parts[0] > 0 and parts[3] > 0  # packing and merging always take some time
    # each part is its slowest process's, the total the slowest process's sum of them
    assert sum(parts) >= total - 0.003


def test_face_distance_counts_to_the_nearest_other_slab():
    slabs = Slabs((-1.0, -1.0, -1.0), (0.125,) * 3, (16, 4, 4), (False, False, False), 3, 2)
    slabs.bounds = np.array([0, 5, 11, 16])
    cells = np.arange(16)
    # slab 0 borders slab 1 only (cell 4 is its face cell); slab 1 both; outside: 0
    assert slabs.face_distance(np, cells, 0).tolist() == [5, 4, 3, 2, 1] + [0] * 11
    assert slabs.face_distance(np, cells, 1).tolist() == [0] * 5 + [1, 2, 3, 3, 2, 1] + [0] * 5
    periodic = Slabs((-1.0, -1.0, -1.0), (0.125,) * 3, (16, 4, 4), (True, True, True), 2, 2)
    periodic.bounds = np.array([0, 8, 16])
    # across the seam cell 0 is a face cell too
    assert periodic.face_distance(np, cells, 0).tolist() == [1, 2, 3, 4, 4, 3, 2, 1] + [0] * 8
