"""collideD and integrateD built with PARTICLES_DEM_PERIODIC, compiled for the host
(tests/emulation/emu_sph.cpp), against their NumPy twins to the bit (needs g++)."""
from __future__ import annotations

from helpers.emulation import NEEDS_GXX, emu_sph

pytestmark = NEEDS_GXX


def test_emulated_periodic_dem_kernels_equal_the_twins(capsys):
    """Pairs across the periodic faces and particles carried through them: both kernels
    equal to the twins to the bit, with some pushed and some wrapped."""
    assert emu_sph().check_dem_periodic(), capsys.readouterr().out
