"""What the tests of tests/emulation/ share: the skip without g++ and loading emu_sph.py (the
host build of the kernels and its checks) by its path, as it also runs standalone."""
from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

NEEDS_GXX = pytest.mark.skipif(shutil.which("g++") is None, reason="needs g++")
EMU_SPH = Path(__file__).resolve().parents[1] / "emulation" / "emu_sph.py"


def emu_sph():
    """tests/emulation/emu_sph.py, loaded afresh."""
    spec = importlib.util.spec_from_file_location("emu_sph", EMU_SPH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
