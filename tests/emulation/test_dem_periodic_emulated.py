"""collideD and integrateD built with PARTICLES_DEM_PERIODIC, compiled for the host
(tests/emulation/emu_sph.cpp), against their NumPy twins to the bit (needs g++)."""
from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(shutil.which("g++") is None, reason="needs g++")


def _emu_sph():
    path = Path(__file__).resolve().parent / "emu_sph.py"
    spec = importlib.util.spec_from_file_location("emu_sph", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_emulated_periodic_dem_kernels_equal_the_twins(capsys):
    """Pairs across the periodic faces and particles carried through them: both kernels
    equal to the twins to the bit, with some pushed and some wrapped."""
    assert _emu_sph().check_dem_periodic(), capsys.readouterr().out
