"""The SPH CUDA kernels compiled for the host (scripts/emu_sph.cpp) against their NumPy twins:
a check of the device code's logic that runs without a GPU (needs g++)."""
from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.skipif(shutil.which("g++") is None, reason="needs g++")


def _emu_sph():
    path = Path(__file__).resolve().parents[1] / "scripts" / "emu_sph.py"
    spec = importlib.util.spec_from_file_location("emu_sph", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_emulated_kernels_match_the_twins(capsys):
    assert _emu_sph().main() == 0, capsys.readouterr().out


def test_emulated_kernels_with_float64_sums_match_the_twin():
    assert _emu_sph().check_accum64() < 1e-6


def test_emulated_periodic_kernels_match_the_twin(capsys):
    """PARTICLES_SPH_PERIODIC=1 on random slabs straddling the seam, outputs poisoned: the
    pair sums to the tolerances of the GPU tests, the integrators (z wrap) to the bit."""
    mod = _emu_sph()
    worst = mod.check_periodic()
    assert mod.periodic_ok(worst), capsys.readouterr().out
    assert worst["integrators"] == 0.0


def test_emulated_float64_kernels_match_the_float64_twin(capsys):
    """PARTICLES_SPH_FLOAT64=1 on float64 random states (plain and slabs), outputs poisoned:
    every SPH kernel within FLOAT64_TOLERANCE (1e-12 relative; the same double operations,
    so in practice equal but for pow's last bit), the integrators to the bit, and 10-step
    float64 dam breaks (each integrator, and the slab) within 1e-12 m."""
    mod = _emu_sph()
    worst = mod.check_float64()
    assert mod.float64_ok(worst), capsys.readouterr().out
    assert worst["integrators"] == 0.0 and mod.FLOAT64_TOLERANCE == 1e-12



@pytest.mark.parametrize("real", [np.float32, np.float64], ids=["float32", "float64"])
def test_emulated_cfl_maxima_equal_the_twin(real):
    """sphMaxAccelerationD compiled for the host against the reference's maxima: random
    accelerations with negative components, the largest |a|^2 and acc.w found exactly, and a
    NaN anywhere reported as NaN (a diverged run must still stop)."""
    from particles.backends.reference import ReferenceBackend
    flags = {"PARTICLES_SPH_FLOAT64": 1} if real is np.float64 else {}
    emu, ref = _emu_sph().EmuBackend(flags), ReferenceBackend(flags)
    rng = np.random.default_rng(3)
    acc = rng.normal(0.0, 50.0, (2000, 4)).astype(real)
    acc[:, 3] = np.abs(acc[:, 3])
    assert emu.sph_max_acceleration(acc, 2000) == ref.sph_max_acceleration(acc, 2000)
    a = acc.astype(np.float64)
    assert ref.sph_max_acceleration(acc, 2000)[0] == pytest.approx(
        float(np.max((a[:, :3] ** 2).sum(axis=1))), rel=1e-6)
    acc[777, 1] = np.nan
    a2, w = emu.sph_max_acceleration(acc, 2000)
    assert np.isnan(a2) and w == ref.sph_max_acceleration(acc, 2000)[1]


def test_the_collide_studys_lazy_copy_gives_the_same_bits(tmp_path):
    """scripts/collide_study.py's lazy collideSPHD (a neighbour's other arrays read only
    inside the support) against kernels/', both compiled for the host, on random states
    (2D and 3D, walls, the periodic slab), outputs poisoned: equal to the bit."""
    import importlib.util
    from sph_states import random_state
    path = Path(__file__).resolve().parents[1] / "scripts" / "collide_study.py"
    spec = importlib.util.spec_from_file_location("collide_study", path)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    kernel_dir = study.lazy_copy(tmp_path / "kernels")
    emu = _emu_sph()
    for flags, states in ((emu.EMU_FLAGS, [dict(kernel="wendland", dim=3, seed=3),
                                           dict(kernel="cubic", dim=2, eos="linear", seed=4)]),
                          (emu.PERIODIC_FLAGS, [dict(periodic=True, seed=5)])):
        plain, lazy = emu.EmuBackend(flags), emu.EmuBackend(flags, kernel_dir)
        for kw in states:
            st = random_state(n=900, **kw)
            st["params"].sphWallNoSlip = 1
            st["params"].sphLaminarNu = 0.05
            for backend in (plain, lazy):
                backend.set_parameters(st["params"])
            acc1, d1, acc2, d2 = emu.forces_on_both(plain, lazy, st)
            assert np.isfinite(acc1).all() and np.isfinite(d1).all(), kw
            assert (acc1.view(np.uint32) == acc2.view(np.uint32)).all(), kw
            assert (d1.view(np.uint32) == d2.view(np.uint32)).all(), kw
