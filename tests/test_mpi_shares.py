"""What a decomposed run checks once before it steps: each process's memory for its share
of the whole scene, and each process's window of the grid within the cells its hash
holds (2^24; 2^31 where the domain's cells made it hash in 32 bits), so that a domain of
more is cut over enough processes.

The geometry and the arithmetic on their own, then under mpiexec on the numpy backend:
a small card faked (tests/helpers/small_card.py) refused in one line naming the process
and its need; a DEM domain of 2^25 cells (32-bit hash) run on one, two (a window of all
2^25 cells) and three processes with the bits of the same particles on a 64^3 grid.
Skips when mpi4py or mpiexec is missing.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from particles.decomposition import (
    Slabs,
    balanced_bounds,
    provisional_window,
    widest_slab,
    window_side,
)
from particles.distributed import memory_shortfall, share_need
from particles.grid import MAX_GRID_CELLS, MAX_WIDE_GRID_CELLS
from tests.helpers.mpi import (
    ROOT,
    assert_one_error_line,
    assert_same_bits,
    checkpoint_arrays,
    run_particles,
)

WIDE = (8192, 64, 64)  # 2^25 cells: twice what one process may hash


# -- the windows ------------------------------------------------------------------------

def test_a_slab_is_as_wide_as_its_window_allows():
    assert window_side(1) == 8 and window_side(4) == 8 and window_side(5) == 16
    assert widest_slab((64, 64, 64), 0, False, 4) == 64  # the whole grid fits the hash
    # 64 x 64 across: windows of at most 4096 cells along x, less the halo and margins
    assert widest_slab(WIDE, 0, False, 4) == 4096 - 4 - 2 * 4
    with pytest.raises(ValueError, match="periodic along x"):
        widest_slab(WIDE, 0, True, 4)
    with pytest.raises(ValueError, match="cross-section of at most"):
        widest_slab((16, 4096, 4096), 0, False, 4)


def test_the_slabs_of_a_domain_beyond_the_hash_keep_every_window_within_it():
    with pytest.raises(ValueError, match="allowed: at least 3 processes"):
        Slabs(np.zeros(3), np.ones(3), WIDE, (False,) * 3, 2, depth=4)
    # the 32-bit hash (a model on a domain beyond 2^24 cells is built with it) holds any
    # window of it: two slabs, each as wide as the balance makes it
    wide = Slabs(np.zeros(3), np.ones(3), WIDE, (False,) * 3, 2, depth=4,
                 limit=MAX_WIDE_GRID_CELLS)
    assert wide.widest == WIDE[0] and wide.window(0) == (8192, 64, 64)
    with pytest.raises(ValueError, match=r"2\^31, the 32-bit hash's"):
        widest_slab((2 ** 16, 2 ** 8, 2 ** 8), 0, True, 4, MAX_WIDE_GRID_CELLS)
    slabs = Slabs(np.zeros(3), np.ones(3), WIDE, (False,) * 3, 3, depth=4)
    counts = np.zeros(WIDE[0], dtype=np.int64)
    counts[:64] = 10  # every particle in the first 64 cells: the balance alone would
    slabs.rebalance(counts)  # leave the last slab 8100 cells wide
    widths = np.diff(slabs.bounds)
    assert widths.max() <= slabs.widest and widths.sum() == WIDE[0]
    for r in range(3):
        window = slabs.window(r)
        assert window[1:] == WIDE[1:] and int(np.prod(window)) <= MAX_GRID_CELLS, window
    # where the hash holds the whole grid, the balance is the one by counts alone
    small = Slabs(np.zeros(3), np.ones(3), (64, 8, 8), (False,) * 3, 3, depth=4)
    small.rebalance(counts[:64])
    assert small.bounds.tolist() == balanced_bounds(counts[:64], 3).tolist()
    assert small.window(0) == (32, 8, 8)  # 22 cells and the halo: a 32-cell window


def test_balanced_bounds_cut_a_sparse_end_by_cells():
    counts = np.array([5, 5, 5, 5] + [0] * 12)
    assert balanced_bounds(counts, 2).tolist() == [0, 2, 16]
    assert balanced_bounds(counts, 2, widest=8).tolist() == [0, 8, 16]
    assert balanced_bounds(counts, 4, widest=4).tolist() == [0, 4, 8, 12, 16]
    with pytest.raises(ValueError, match="cannot cover"):
        balanced_bounds(counts, 3, widest=5)


def test_a_model_is_first_built_on_a_window_one_cell_wide_where_the_domain_is_too_big():
    assert provisional_window((64, 64, 64), (False,) * 3) == (64, 64, 64)
    assert provisional_window(WIDE, (False,) * 3) == (1, 64, 64)
    from particles.models.dem import ParticleSystem
    one = ParticleSystem(8, WIDE, backend="numpy")  # one process: the whole grid, 32 bits
    assert one.grid.sides == WIDE and one.grid.max_cells == MAX_WIDE_GRID_CELLS
    del one
    system = ParticleSystem(8, WIDE, backend="numpy", grid_window=True)
    assert system.domain_sides == WIDE and system.grid.sides == (1, 64, 64)
    assert system.grid.max_cells == MAX_WIDE_GRID_CELLS  # its windows may be as wide
    assert system.grid_geometry()[2] == WIDE


# -- memory -----------------------------------------------------------------------------

def test_a_share_needs_its_slab_and_its_halo_at_the_grown_capacity():
    slabs = Slabs(np.zeros(3), np.ones(3), (32, 4, 4), (False,) * 3, 2, depth=2)
    counts = np.arange(32, dtype=np.int64)
    need, local, cells = share_need(slabs, counts, 0, 100, 10)
    assert local == int(counts[:18].sum())  # cells 0..15 and two of halo
    assert cells == 32 * 16  # 18 cells and the margins: the whole axis's 32
    assert need == (local + local // 4) * (100 + 2 * 10) + cells * 8
    periodic = Slabs(np.zeros(3), np.ones(3), (32, 4, 4), (True,) * 3, 2, depth=2)
    _, wrapped, _ = share_need(periodic, counts, 0, 100, 10)
    assert wrapped == int(counts[:18].sum() + counts[30:].sum())  # across the seam


def test_the_needs_of_processes_on_one_memory_are_summed():
    gpu = lambda k: (("node", f"gpu{k}"), 1000, "GPU memory")  # noqa: E731
    needs = [(600, 10, 8), (600, 12, 8), (300, 5, 8)]
    assert memory_shortfall(needs, [gpu(0), gpu(1), gpu(2)]) is None
    line = memory_shortfall(needs, [gpu(0), gpu(0), gpu(1)])
    assert line.startswith("process 0 on node needs 0.6 KiB of GPU memory")
    assert "with process 1 on the same memory, 1.2 KiB in all" in line
    assert "only 1000" not in line and "allowed: more processes" in line
    line = memory_shortfall([(10, 1, 1), (5000, 9, 8)], [gpu(0), gpu(1)])
    assert line.startswith("process 1 on node needs 4.9 KiB") and "9 particles" in line


def _dem_scene(folder, grid):
    """The sample's random start of 343 particles, radius 1/64, on a grid of ``grid``."""
    from particles.scene.loader import builtin_text
    text = builtin_text("default")
    for old, new in (("count = 16384", "count = 343"), ("grid_size = 64",
                                                         f"grid_size = {list(grid)}")):
        assert old in text
        text = text.replace(old, new)
    path = folder / f"dem_{grid[0]}.toml"
    path.write_text(text)
    return path


def test_a_small_card_is_refused_naming_the_process_and_its_need(tmp_path):
    scene = _dem_scene(tmp_path, (16, 16, 16))
    cmd = [str(ROOT / "tests" / "helpers" / "small_card.py")]
    big = run_particles(2, ["run", str(scene), "--steps", "2", "--backend", "numpy", "--out",
                            str(tmp_path / "big")], tmp_path, python_args=cmd + ["1000000000"])
    assert big.returncode == 0, big.stderr
    done = run_particles(2, ["run", str(scene), "--steps", "2", "--backend", "numpy", "--out",
                             str(tmp_path / "small")], tmp_path,
                         python_args=cmd + ["100000"])
    assert_one_error_line(done, "process 0 on ", "of GPU memory for its share of the scene",
                          "with process 1 on the same memory", "KiB are free",
                          "allowed: more processes")
    assert not (tmp_path / "small").exists() or not list((tmp_path / "small").glob("*.npz"))


def test_a_domain_beyond_the_24_bit_hash_runs_on_one_two_or_three_processes(tmp_path):
    """2^25 cells: the model hashes in 32 bits, so one process runs it, and decomposed,
    a process's window may hold more than 2^24 cells: on two, the particles (in the first
    64 cells along x, the box) fill a few cells of the first slab and the second's window
    is the whole 2^25; each run gets the bits of the same run on a 64^3 grid."""
    wide, narrow = _dem_scene(tmp_path, WIDE), _dem_scene(tmp_path, (64, 64, 64))
    common = ["--steps", "20", "--every", "20", "--backend", "numpy"]
    one = run_particles(0, ["run", str(wide), *common, "--out", str(tmp_path / "w1")], tmp_path)
    assert one.returncode == 0, one.stderr
    for ranks in (2, 3):
        run = run_particles(ranks, ["run", str(wide), *common, "--out",
                                    str(tmp_path / f"w{ranks}"), "-v"], tmp_path, timeout=120)
        assert run.returncode == 0, run.stderr
        bounds = [line for line in run.stderr.splitlines() if "; bounds [" in line]
        assert len(bounds) == 1, run.stderr
        cut = Slabs(np.zeros(3), np.ones(3), WIDE, (False,) * 3, ranks, depth=4,
                    limit=MAX_WIDE_GRID_CELLS)
        cut.bounds = np.array(json.loads(bounds[0].split("; bounds ")[1].split(";")[0]))
        windows = [int(np.prod(cut.window(r))) for r in range(ranks)]
        assert max(windows) > MAX_GRID_CELLS, (ranks, windows)
    base = run_particles(0, ["run", str(narrow), *common, "--out", str(tmp_path / "n1")],
                         tmp_path)
    assert base.returncode == 0, base.stderr
    name = "checkpoint_00000020.npz"
    a = checkpoint_arrays(tmp_path / "n1" / name)
    state = [k for k in a if k not in ("params", "fingerprint", "scene_text")]
    assert {"position", "velocity"} <= set(state)
    for run in ("w1", "w2", "w3"):
        b = checkpoint_arrays(tmp_path / run / name)
        assert_same_bits({k: a[k] for k in state}, {k: b[k] for k in state}, f"wide, {run}")
