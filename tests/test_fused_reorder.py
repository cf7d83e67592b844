"""The reorder fused into the one-sweep sort's last pass, host side, without a GPU: which
grids fuse, the grid's fused path on the numpy backend (the twin: the sort then the
reorder's gather, findCellStartD's cells) against the unfused one, the bytes model and the
kernel labels. The kernels: tests/emulation/test_onesweep_emulated.py,
tests/gpu/test_fused_reorder_gpu.py."""
import numpy as np
import pytest
from helpers.dem_twin import run_from_one_start

from particles import ParticleSystem, perf
from particles.backends.reference import ReferenceBackend
from particles.cli import main
from particles.grid import NeighbourGrid


@pytest.mark.parametrize("sort, mode, fuse, fused", [
    ("onesweep", "exact", True, True), ("onesweep", "exact", False, False),
    ("radix", "exact", True, False), ("cupy", "exact", True, False),
    ("auto", "exact", True, False), ("radix-block", "exact", True, False),
    ("onesweep", "fast", True, False)])
def test_only_the_onesweep_sort_in_exact_mode_fuses(sort, mode, fuse, fused):
    grid = NeighbourGrid(ReferenceBackend(), 100, 16, sort=sort, mode=mode, fuse_reorder=fuse)
    assert grid.fuse_reorder is fused


def test_a_fused_grid_search_gives_the_unfused_arrays():
    """Fresh random keys and states, the fused grid against the unfused one: the sorted
    hashes, indices, pos and vel and every cell's start and end, to the bit, cells left
    empty by the second search included."""
    rng = np.random.default_rng()
    n, sides = 3000, (8, 16, 4)
    grids = [NeighbourGrid(ReferenceBackend(), n, sides, sort="onesweep", fuse_reorder=fuse)
             for fuse in (False, True)]
    cells = grids[0].num_cells
    for keys in (rng.integers(0, cells, n), rng.integers(0, 3, n), np.zeros(n, np.int64)):
        pos = rng.standard_normal((n, 4)).astype(np.float32)
        vel = rng.standard_normal((n, 4)).astype(np.float32)
        out = []
        for g in grids:
            g.hash[:] = keys.astype(np.uint32)
            g.index[:] = np.arange(n, dtype=np.uint32)
            g.sorted_pos[:] = np.nan
            g.sorted_vel[:] = np.nan
            index = g.sort_and_reorder(pos, vel)
            out.append([index.copy(), g.hash.copy(), g.sorted_pos.view(np.uint32).copy(),
                        g.sorted_vel.view(np.uint32).copy(), g.cell_start.copy(),
                        g.cell_end.copy()])
        for a, b in zip(*out):
            np.testing.assert_array_equal(a, b)
        order = np.argsort(keys, kind="stable")
        np.testing.assert_array_equal(out[1][0], order)
        np.testing.assert_array_equal(out[1][2], pos[order].view(np.uint32))


def test_a_dem_system_with_the_fused_reorder_keeps_the_bits():
    """The numpy backend runs the fused path's twin: the same state as the unfused sort and
    as the sample's radix sort after 40 steps of the random start."""
    systems = [ParticleSystem(2048, 16, backend="numpy", particle_radius=1 / 16, sort=sort,
                              fuse_reorder=fuse)
               for sort, fuse in (("radix", True), ("onesweep", False), ("onesweep", True))]
    assert [s.fuse_reorder for s in systems] == [False, False, True]
    run_from_one_start(systems, 40)
    for name in ("position", "velocity"):
        first = systems[0].get_array(name).view(np.uint32)
        for s in systems[1:]:
            np.testing.assert_array_equal(s.get_array(name).view(np.uint32), first)


def test_the_bytes_model_of_the_fused_reorder():
    """The last pass moves pos and vel (64 B a particle); findCellStartD reads the keys
    only: 4 B a particle fewer than the sort and the reorder (its second read of the sorted
    indices)."""
    n, cells, k = 16384, 64 ** 3, 1000
    plain = perf.dem_bytes(n, cells, 18, k, True, "onesweep")
    fused = perf.dem_bytes(n, cells, 18, k, True, "onesweep", fuse_reorder=True)
    assert "reorderDataAndFindCellStartD" not in fused
    assert fused["sort"] == plain["sort"] + 64 * n
    assert fused["findCellStartD"] == 4 * n + 4 * cells + 8 * k
    assert sum(fused.values()) == sum(plain.values()) - 4 * n
    # a sort that cannot fuse: the model of the unfused step
    assert perf.dem_bytes(n, cells, 18, k, True, "radix", fuse_reorder=True) == \
        perf.dem_bytes(n, cells, 18, k, True, "radix")


def test_the_instrumented_step_times_find_cell_start_in_place_of_the_reorder():
    ps = ParticleSystem(512, 16, backend="numpy", particle_radius=1 / 16, sort="onesweep")
    ps.reset("grid")
    kernels, _ = perf.time_kernels(ps, perf.Clock("numpy"), steps=2)
    assert set(kernels) == {"integrateAndHashD", "sort", "findCellStartD", "collideD"}


@pytest.mark.parametrize("flag, said", [([], True), (["--no-fuse-reorder"], False)])
def test_bench_takes_the_fused_reorder_switch(capsys, flag, said):
    assert main(["bench", "-n", "1024", "--grid", "16", "--radius", str(1 / 16), "-i", "1",
                 "--backend", "numpy", "--sort", "onesweep", *flag]) == 0
    err = capsys.readouterr().err
    assert "sort onesweep" in err and ("with the reorder fused" in err) == said


def test_bench_kernels_models_the_kernels_it_times(capsys):
    assert main(["bench", "-n", "1024", "--grid", "16", "--radius", str(1 / 16), "-i", "1",
                 "--backend", "numpy", "--sort", "onesweep", "--kernels",
                 "--kernel-steps", "1"]) == 0
    rows = [ln.split() for ln in capsys.readouterr().out.splitlines()]
    named = {r[0]: r for r in rows if r and r[0] in ("sort", "findCellStartD",
                                                      "reorderDataAndFindCellStartD")}
    assert set(named) == {"sort", "findCellStartD"}
    assert named["findCellStartD"][2] == str(perf.find_cell_start_bytes(1024, 16 ** 3, 1024))
