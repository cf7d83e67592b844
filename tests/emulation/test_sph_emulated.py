"""The SPH CUDA kernels and collideD compiled for the host (tests/emulation/emu_sph.cpp)
against their NumPy twins: a check of the device code's logic that runs without a GPU
(needs g++). The checks themselves live in emu_sph.py, which also runs them standalone."""
from __future__ import annotations

import numpy as np
import pytest
from helpers.emulation import NEEDS_GXX, emu_sph

pytestmark = NEEDS_GXX


def test_emulated_pair_kernels_match_the_twins(capsys):
    """Densidad_updateD, wallPressureD, collideSPHD (every kernel function, EOS, 2D and 3D,
    the laminar term) to the GPU tests' tolerances; the integrators to the bit."""
    assert emu_sph().check_pair_kernels(), capsys.readouterr().out


def test_emulated_collide_equals_the_twin_to_the_bit(capsys):
    """collideD through the one neighbour loop, on fresh crowded DEM states, with and without
    the collider term: the reference's per-cell partial sums, bit for bit."""
    assert emu_sph().check_collide(), capsys.readouterr().out


@pytest.mark.parametrize("flags", [{"PARTICLES_SPH_LAMINAR": 1, "PARTICLES_SPH_VERLET": 1},
                                   {"PARTICLES_SPH_FLOAT64": 1}], ids=["float32", "float64"])
def test_emulated_step_kernels_equal_the_twins(flags, capsys):
    """sphTimeStepD (CFL limits, non-finite maxima, a fixed dt, settling, corrective steps),
    sphSettleD, sphSummationD, sphCheckD and sphCheckRecordD on fresh random inputs, every
    output poisoned first: each equal to its twin to the bit."""
    mod = emu_sph()
    found = mod.check_step_kernels(mod.EmuBackend(flags))
    assert not any(found.values()), capsys.readouterr().out


def test_emulated_runs_match_the_reference(capsys):
    """10 steps of SPHSystem with every launch emulated (the dam break with each integrator,
    by summation and with a fixed dt; a settling tank) against the reference: positions
    within 1e-4 m, the clocks at 10 steps; dam breaks that go wrong (a NaN velocity, a
    density out of range, a NaN mass) stop at the same step with the same report."""
    runs = emu_sph().emulated_runs()
    assert max(runs.values()) < 1e-4, capsys.readouterr().out


def test_the_step_layout_is_sph_clocks():
    """kernels/sph_step.cuh's clock and status numbers, as compiled, are sph_clock.py's."""
    from particles.backends import sph_clock as c
    emu = emu_sph().EmuBackend()
    assert emu.step_layout() == [
        c.CLOCK_TIME, c.CLOCK_DT, c.CLOCK_STEP, c.CLOCK_SETTLE, c.CLOCK_EULER, c.CLOCK_SIZE,
        c.Q_DENSITY, c.Q_POSITION, c.Q_VELOCITY, c.Q_OUTSIDE, c.Q_ACCELERATION, c.CHECKED,
        c.STATUS_STEP, c.STATUS_FIRST, c.STATUS_COUNT, c.STATUS_QUANTITY, c.STATUS_PARTICLE,
        c.STATUS_PENDING, c.STATUS_SIZE, c.NO_PARTICLE, c.VALUE_TIME, c.VALUE_SIZE]


def test_emulated_kernels_with_float64_sums_match_the_twin():
    assert emu_sph().check_accum64() < 1e-6


def test_emulated_periodic_kernels_match_the_twin(capsys):
    """PARTICLES_SPH_PERIODIC=1 on random slabs straddling the seam, outputs poisoned: the
    pair sums to the tolerances of the GPU tests, the integrators (z wrap) to the bit."""
    mod = emu_sph()
    worst = mod.check_periodic()
    assert mod.periodic_ok(worst), capsys.readouterr().out
    assert worst["integrators"] == 0.0


def test_emulated_stencil_2_kernels_match_the_twin(capsys):
    """PARTICLES_SPH_STENCIL=2 (cells of half the support, 125 around) on random states (3D,
    2D, a z-periodic slab, x-y periodic with the transport shift), outputs poisoned: the pair
    sums to the tolerances of the GPU tests, and a 10-step fast dam break within 1e-4 m."""
    mod = emu_sph()
    worst = mod.check_stencil()
    assert mod.stencil_ok(worst), capsys.readouterr().out


def test_emulated_neighbour_list_kernels_match_the_twin(capsys):
    """PARTICLES_SPH_NEIGHBOUR_LIST=1 on random states (3D, 2D, a z-periodic slab, x-y
    periodic), outputs poisoned: the list's counts and slots the twin's in
    the same order, the list-walking pair sums to the tolerances of the GPU tests, the
    largest displacement to the bit, and a 10-step fast dam break with the list within 1e-4 m."""
    mod = emu_sph()
    worst = mod.check_neighbour_list()
    assert mod.neighbour_list_ok(worst), capsys.readouterr().out


def test_emulated_float64_kernels_match_the_float64_twin(capsys):
    """PARTICLES_SPH_FLOAT64=1 on float64 random states (plain and slabs), outputs poisoned:
    every SPH kernel within FLOAT64_TOLERANCE (1e-12 relative; the same double operations,
    so in practice equal but for pow's last bit), the integrators to the bit, and 10-step
    float64 dam breaks (each integrator, and the slab) within 1e-12 m."""
    mod = emu_sph()
    worst = mod.check_float64()
    assert mod.float64_ok(worst), capsys.readouterr().out
    assert worst["integrators"] == 0.0 and mod.FLOAT64_TOLERANCE == 1e-12


@pytest.mark.parametrize("real", [np.float32, np.float64], ids=["float32", "float64"])
def test_emulated_cfl_maxima_equal_the_twin(real):
    """sphMaxAccelerationD compiled for the host against the reference's maxima: random
    accelerations with negative components, the largest |a|^2 and acc.w found exactly, and a
    NaN anywhere reported as NaN (a diverged run must still stop)."""
    from particles.backends.ordered_bits import from_ordered_bits
    from particles.backends.reference import ReferenceBackend
    flags = {"PARTICLES_SPH_FLOAT64": 1} if real is np.float64 else {}
    emu, ref = emu_sph().EmuBackend(flags), ReferenceBackend(flags)
    bits_type = np.uint64 if real is np.float64 else np.uint32

    def maxima(backend, acc):
        bits = np.zeros(2, bits_type)  # zeroed by the host, as SPHSystem does
        backend.sph_max_acceleration(bits, acc, len(acc))
        return bits

    rng = np.random.default_rng()
    acc = rng.normal(0.0, 50.0, (2000, 4)).astype(real)
    acc[:, 3] = np.abs(acc[:, 3])
    np.testing.assert_array_equal(maxima(emu, acc), maxima(ref, acc))
    a2, w = from_ordered_bits(maxima(ref, acc), real)
    a = acc.astype(np.float64)
    assert a2 == pytest.approx(float(np.max((a[:, :3] ** 2).sum(axis=1))), rel=1e-6)
    assert w == acc[:, 3].max()
    acc[777, 1] = np.nan
    a2, w = from_ordered_bits(maxima(emu, acc), real)
    assert np.isnan(a2) and w == from_ordered_bits(maxima(ref, acc), real)[1]
