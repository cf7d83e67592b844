"""A decomposed DEM step with its exchange overlapped keeps the one-process bits.

``mpiexec -n 2`` and ``-n 3 particles run --overlap`` of a DEM scene spread over the
whole box (so that each process has an interior further than the halo can reach from
its faces) and a block thrown across the slabs (so that particles migrate), against the
same run on one process and the decomposed run without overlap: the final checkpoints
byte for byte, the diagnostics line for line, and a real share of each step computed
while the halo was in flight. The dam break refuses --overlap (its time step is a
reduction over every process in the middle of its step); the face distances the split
rests on; the exchange's cost split that ``particles bench`` prints. Then the step keyed
for a CUDA graph per process (tests/helpers/mpi_graph.py): the rows padded to a fixed
count with stand-ins no particle reads keep the bits and the key, so the step is
captured a few times in a run instead of at every change of count.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from particles.decomposition import Slabs
from tests.helpers.mpi import (
    ROOT,
    assert_same_bits,
    checkpoint_arrays,
    environment,
    mpiexec_or_skip,
    run_particles,
    small_scene_files,
)

STEPS = 100


def _spread_scene(folder: Path, grid: int = 32, speed: float = 0.01) -> Path:
    """1200 particles at random over the box and a block of 300 thrown along x."""
    path = folder / f"spread_{grid}.toml"
    path.write_text('[scene]\nname = "spread"\nmodel = "dem"\n[domain]\n'
                    f'units = "dimensionless"\ngrid_size = {grid}\n'
                    f'particle_radius = {1.0 / grid!r}\n'
                    '[time]\ndt = 0.5\nsteps = 10\n'
                    '[[block]]\ntype = "random"\ncount = 1200\n'
                    '[[block]]\ntype = "box"\nstart = 1200\ncount = 300\n'
                    'min = [-0.9, -0.9, -0.9]\nmax = [0.2, 0.5, 0.1]\n'
                    f'velocity = [{speed!r}, 0.0, 0.0]\n')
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


def run_graph_helper(folder: Path, ranks: int, steps: int, backend: str, pad: bool | None,
                     overlap: bool, extra_env: dict | None = None,
                     grid: int = 64) -> tuple[list, bool]:
    """tests/helpers/mpi_graph.py under mpiexec (``pad`` None: where graphs run) on the
    spread scene, its block thrown at a third of a cell per step: (each process's
    report, same bits)."""
    scene = _spread_scene(folder, grid=grid, speed=0.04 / (grid // 32))
    done = subprocess.run([mpiexec_or_skip(), "-n", str(ranks), sys.executable,
                           str(ROOT / "tests" / "helpers" / "mpi_graph.py"), str(scene),
                           str(steps), backend, "auto" if pad is None else str(int(pad)),
                           str(int(overlap))],
                          cwd=folder, env=environment(extra_env), capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    lines = [json.loads(line) for line in done.stdout.splitlines() if line.strip()]
    return sorted(lines[:-1], key=lambda r: r["rank"]), lines[-1]["same_bits"]


@pytest.mark.parametrize("ranks,overlap,grid", [(2, False, 64), (3, True, 128)])
def test_a_padded_step_keeps_its_key_and_the_bits(tmp_path, ranks, overlap, grid):
    """Every process finds a free key (three slabs of 64 cells leave the middle one
    none: 128), keeps the bits and captures a few times, where the same run unpadded
    changes its key with every new count."""
    steps = 60
    padded, same = run_graph_helper(tmp_path, ranks, steps, "numpy", True, overlap,
                                    grid=grid)
    assert same
    for r in padded:
        assert r["padded"] and r["column"] is not None and r["padded_steps"] == steps, r
        # captured at the start, when the capacity grew and when the slabs moved (every
        # 20 steps at most), not at each new count
        assert r["captures"] <= 2 + 2 * (steps // 20), r
    if overlap:
        return
    plain, same = run_graph_helper(tmp_path, ranks, steps, "numpy", False, overlap,
                                   grid=grid)
    assert same
    assert max(r["captures"] for r in plain) > 3 * max(r["captures"] for r in padded), plain


def test_the_padding_column_is_a_key_no_particle_of_the_step_reads():
    slabs = Slabs((-1.0, -1.0, -1.0), (1 / 32,) * 3, (64, 64, 64), (False,) * 3, 3, 4)
    slabs.bounds = np.array([0, 21, 42, 64])
    for rank in range(3):
        # the slab and its 4-cell halo within the grid, then a move, the rounding and a
        # stencil each side, wrapped into the window
        lo = max(0, int(slabs.bounds[rank]) - 4) - 3
        hi = min(64, int(slabs.bounds[rank + 1]) + 4) + 3
        for window in (32, 64):
            read = {c % window for c in range(lo, hi)}
            for margin in (0, 1):
                column = slabs.padding_column(rank, window, margin)
                free = {(column + d) % window for d in range(-margin, margin + 1)} \
                    if column is not None else set()
                assert not free & read, (rank, window, margin)
                if column is None:  # only where no free run of keys is that long
                    assert all({(c + d) % window for d in range(-margin, margin + 1)} & read
                               for c in range(window)), (rank, window, margin)
    # slab 0 reads the keys 61..63 and 0..27 of 64, 29..31 and 0..27 of 32: the column
    # furthest from it with free keys
    assert slabs.padding_column(0, 64, 0) == 60 and slabs.padding_column(0, 64, 1) == 59
    assert slabs.padding_column(0, 32, 0) == 60 and slabs.padding_column(0, 32, 1) is None
