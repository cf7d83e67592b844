"""Speed tooling on the CPU: the bytes model, the clocks, per-kernel timing, the speed options."""
import re

import numpy as np
import pytest

from particles import ParticleSystem, perf
from particles.cli import main


def test_dem_bytes_model_counts_each_array_once_per_step():
    n, cells = 16384, 64 ** 3
    model = perf.dem_bytes(n, cells, 18, occupied=1000)
    assert model["integrateD"] == 64 * n
    assert model["calcHashD"] == 24 * n
    # 18 key bits: 3 passes of 6-bit digits; 64 tiles of 256 keys (one per thread)
    assert model["sort"] == 3 * (20 * n + 4 * 4 * 64 * 64)
    assert model["reorderDataAndFindCellStartD"] == 72 * n + 4 * cells + 8 * 1000
    assert model["collideD"] == 52 * n + 4 * 27 * 1000 + 4 * 1000
    fused = perf.dem_bytes(n, cells, 18, occupied=1000, fused=True)
    assert "integrateD" not in fused and "calcHashD" not in fused
    assert fused["integrateAndHashD"] == 72 * n  # one read of pos fewer than the pair
    assert sum(fused.values()) == sum(model.values()) - 16 * n


def test_sort_bytes_follow_the_passes_and_the_kind():
    assert perf.radix_passes(18) == 3 and perf.radix_passes(24) == 3 and perf.radix_passes(8) == 1
    assert perf.sort_bytes(1, 18) == 0
    assert perf.sort_bytes(4096, 8) == 20 * 4096 + 4 * 4 * 256 * 16  # 16 tiles of 256 keys
    assert perf.sort_bytes(1000, 18, "cupy") == 116 * 1000
    with pytest.raises(ValueError, match="sort kind"):
        perf.sort_bytes(10, 18, "bogus")


def test_collide_cell_reads_never_exceed_the_grid():
    dense = perf.dem_bytes(2 ** 21, 2 ** 21, 21, occupied=2 ** 21)
    assert dense["collideD"] == 52 * 2 ** 21 + 4 * 2 ** 21 + 4 * 2 ** 21


def test_sph_bytes_model_has_two_evaluations_and_one_integration():
    nf, nw, cells = 1000, 100, 4096
    model = perf.sph_bytes(nf, nw, cells, 12, dim=2, occupied=400)
    n = nf + nw
    assert model["calcHashD"] == 2 * 24 * n
    assert model["reorderSPHD"] == 2 * 32 * n and "eosD" not in model  # the EOS fused in
    assert model["collideSPHD"] == 2 * (72 * n + 4 * 9 * 400 + 4 * 400)
    assert model["wallPressureD"] == 2 * (4 * n + 40 * nw + 4 * 9 * 400 + 4 * 400)
    assert model["sphPredictorD"] == 96 * nf + 76 * nw
    assert model["sphCorrectorD"] == 4 * n + 96 * nf
    assert "Densidad_updateD" not in model
    assert "wallPressureD" not in perf.sph_bytes(nf, 0, cells, 12, walls=False)
    assert "Densidad_updateD" in perf.sph_bytes(nf, nw, cells, 12, summation=True)


def test_floor_and_rows():
    assert perf.floor_ms(3e9, 3e12) == pytest.approx(1.0)
    rows = perf.kernel_rows({"collideD": 2.0, "extra": 1.0}, {"integrateD": 1000,
                                                            "collideD": 3_000_000}, 3e12)
    assert [r[0] for r in rows] == ["integrateD", "collideD", "extra"]
    name, ms, nbytes, fl, ratio = rows[1]
    assert (ms, nbytes) == (2.0, 3_000_000) and fl == pytest.approx(1e-3)
    assert ratio == pytest.approx(2000.0)
    assert rows[0][1] != rows[0][1]  # not measured: NaN


class FakeClock(perf.Clock):
    """Marks are step counts; each step 'takes' 2 ms."""

    def __init__(self):
        self.cuda = False
        self.t = 0.0

    def mark(self):
        return self.t

    def elapsed_ms(self, a, b):
        return 1e3 * (b - a)


def test_time_steps_takes_marks_either_side_and_stops_at_max_steps():
    clock = FakeClock()
    calls = []

    def step():
        calls.append(1)
        clock.t += 0.002
    times = perf.time_steps(step, clock, warmup=3, max_steps=25, seconds=100, batch=10)
    assert len(times) == 25 and len(calls) == 28
    assert perf.median(times) == pytest.approx(2.0)


def test_time_steps_stops_on_the_time_budget_after_min_steps():
    times = perf.time_steps(lambda: None, perf.Clock("numpy"), warmup=0, max_steps=10 ** 9,
                            seconds=0.0, min_steps=7, batch=7)
    assert len(times) == 7


def test_kernel_recorder_times_every_step_function_and_restores_the_backend():
    ps = ParticleSystem(512, 16, backend="numpy", particle_radius=1 / 16,
                        fuse_integrate_hash=False)
    ps.reset("grid")
    ps.update(0.5)
    backend = ps.backend
    kernels, done = perf.time_kernels(ps, perf.Clock("numpy"), steps=3)
    assert ps.backend is backend and done == 3
    assert set(kernels) == {"integrateD", "calcHashD", "sort", "reorderDataAndFindCellStartD",
                            "collideD"}
    assert all(ms >= 0 for ms in kernels.values())


def test_array_bytes_counts_what_a_system_holds():
    ps = ParticleSystem(1000, 16, backend="numpy", particle_radius=1 / 16)
    # pos, vel, sorted pos, sorted vel (16 B each), hash, index (4 B), cellStart, cellEnd
    assert perf.array_bytes(ps) == 1000 * (4 * 16 + 2 * 4) + 16 ** 3 * 8


def test_copy_bandwidth_on_the_host():
    bw = perf.copy_bandwidth("numpy", 2 ** 20, repeats=3)
    assert bw["bandwidth"] > 0 and bw["bytes_copied"] == 2 ** 20 and "numpy" in bw["method"]


def test_bench_kernels_keeps_the_sample_line_first(capsys):
    assert main(["bench", "-n", "2048", "--grid", "32", "--radius", str(1 / 32), "-i", "2",
                 "--backend", "numpy", "--kernels", "--kernel-steps", "2", "--no-fuse"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.strip()]
    assert lines[0].startswith("Run 2048 particles")
    assert re.match(r"^particles, Throughput = \d+\.\d{4} KParticles/s", lines[1])
    assert lines[2].startswith("kernels: median of 2 instrumented steps")
    names = [ln.split()[0] for ln in lines[4:9]]
    assert names == ["integrateD", "calcHashD", "sort", "reorderDataAndFindCellStartD",
                     "collideD"]
    assert any(ln.startswith("sum of kernels") for ln in lines)
    assert lines[-1].startswith("memory: ")


def test_bench_fused_kernels_line(capsys):
    assert main(["bench", "-n", "1024", "--grid", "16", "--radius", str(1 / 16), "-i", "1",
                 "--backend", "numpy", "--kernels", "--kernel-steps", "1", "--fuse"]) == 0
    out = capsys.readouterr().out
    assert "integrateAndHashD" in out and "\ncalcHashD" not in out


def test_fused_step_on_the_reference_gives_the_same_bits():
    plain = ParticleSystem(3000, 32, backend="numpy", particle_radius=1 / 32)
    fused = ParticleSystem(3000, 32, backend="numpy", particle_radius=1 / 32,
                           fuse_integrate_hash=True)
    for s in (plain, fused):
        s.reset("grid")
        for _ in range(15):
            s.update(0.5)
    for name in ("position", "velocity"):
        np.testing.assert_array_equal(plain.get_array(name).view(np.uint32),
                                      fused.get_array(name).view(np.uint32))


def test_sort_option_is_checked():
    with pytest.raises(ValueError, match="sort must be one of"):
        ParticleSystem(10, 16, backend="numpy", sort="quick")
    assert ParticleSystem(10, 16, backend="numpy", sort="cupy").sort == "cupy"


def test_the_defaults_are_the_measured_fastest_options():
    from particles.grid import CUPY_SORT_FROM
    small = ParticleSystem(16384, 64, backend="numpy")
    assert small.fuse_integrate_hash and small.sort == "radix"
    assert CUPY_SORT_FROM == 2 ** 20
    big = ParticleSystem(CUPY_SORT_FROM, 64, backend="numpy")
    assert big.sort == "cupy"  # named; the numpy backend still sorts with NumPy


def test_the_radix_plan_sorts_only_the_key_bits_in_tiles_that_fill_the_gpu():
    from particles.backends.radix_plan import digit_plan, items_per_thread, num_tiles
    assert digit_plan(18) == [(0, 6), (6, 6), (12, 6)]
    assert digit_plan(24) == [(0, 8), (8, 8), (16, 8)]
    assert digit_plan(9) == [(0, 5), (5, 4)] and digit_plan(1) == [(0, 1)]
    # few keys: one per thread; many: up to 16, keeping at least 1024 tiles
    assert [items_per_thread(n) for n in (1, 16384, 262144, 2 ** 20, 2 ** 21, 2 ** 24)] == \
        [1, 1, 1, 4, 8, 16]
    assert num_tiles(16384, 1) == 64 and num_tiles(2 ** 24, 16) == 4096 and num_tiles(0, 4) == 1
