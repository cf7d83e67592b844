"""The SPH CUDA kernels compiled for the host (scripts/emu_sph.cpp) against their NumPy twins:
a check of the device code's logic that runs without a GPU (needs g++)."""
from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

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

