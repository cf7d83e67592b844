"""The 32-bit hash (PARTICLES_WIDE_HASH): set by the models wherever one process's grid holds
more than 2^24 cells, the same keys and bits below, refused in one line beyond 2^31.

The grids here are the smallest beyond 2^24 (2^25 cells: cellStart and cellEnd 256 MB)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from particles.grid import (
    MAX_GRID_CELLS,
    MAX_WIDE_GRID_CELLS,
    WIDE_HASH,
    check_grid_size,
    hash_cells,
    hash_defines,
)

WIDE = (8192, 64, 64)  # 2^25 cells, the particles in the first 64 along x (the box)


def test_the_flag_is_added_only_beyond_the_24_bit_hash():
    assert hash_defines(None, (256, 256, 256)) is None  # 2^24: the build stays the sample's
    given = {"PARTICLES_COLLIDER": 0}
    assert hash_defines(given, (64, 64, 64)) is given
    assert hash_defines(given, WIDE) == {"PARTICLES_COLLIDER": 0, WIDE_HASH: 1}
    assert hash_cells(hash_defines(None, WIDE)) == MAX_WIDE_GRID_CELLS
    assert hash_cells(None) == MAX_GRID_CELLS
    assert hash_cells({"PARTICLES_SPH_STENCIL": 2}) == MAX_WIDE_GRID_CELLS
    with pytest.raises(ValueError, match=r"needs the model flag PARTICLES_WIDE_HASH = 1"):
        hash_defines({WIDE_HASH: 0}, WIDE, "DEM: ")
    with pytest.raises(ValueError, match=r"at most 16777216 \(2\^24.*without PARTICLES_WIDE"):
        check_grid_size(WIDE, MAX_GRID_CELLS)
    with pytest.raises(ValueError, match=r"has 4294967296 cells; at most 2147483648 \(2\^31"):
        check_grid_size((4096, 1024, 1024), MAX_WIDE_GRID_CELLS)


def _dem(grid, steps, defines=None):
    from particles.models.dem import ParticleSystem
    system = ParticleSystem(343, grid, backend="numpy", defines=defines)
    system.reset("grid")  # srand(1973): every system starts alike
    for _ in range(steps):
        system.update(0.5)
    return system


def test_a_dem_grid_beyond_2_to_the_24_cells_runs_on_one_process_with_the_bits_of_64_cubed():
    """One process hashes 2^25 cells in the 32-bit build: the sample's grid start on it
    gives, after 20 steps, the bits of the same run on a 64^3 grid (the cells' order is the
    same: z, then y, then x)."""
    wide, narrow = _dem(WIDE, 20), _dem((64, 64, 64), 20)
    assert wide.grid.sides == WIDE and wide.grid.max_cells == MAX_WIDE_GRID_CELLS
    assert wide._backend.flags[WIDE_HASH] == 1 and narrow._backend.flags[WIDE_HASH] == 0
    for name in ("position", "velocity"):
        assert wide.get_array(name).tobytes() == narrow.get_array(name).tobytes(), name
    with pytest.raises(ValueError, match="needs the model flag PARTICLES_WIDE_HASH = 1"):
        _dem(WIDE, 0, {WIDE_HASH: 0})


def test_a_grid_within_2_to_the_24_cells_gives_the_same_bits_built_wide():
    wide, narrow = _dem((64, 64, 64), 20, {WIDE_HASH: 1}), _dem((64, 64, 64), 20)
    assert wide._backend.flags[WIDE_HASH] == 1
    for name in ("position", "velocity"):
        assert wide.get_array(name).tobytes() == narrow.get_array(name).tobytes(), name


def _dambreak(tank_height_supports: float | None):
    """A small 2D dam break without walls (wall particles along a tank 2^21 supports high
    would be millions); the tank's height alone stretches the grid in y."""
    from particles.models import sph
    from particles.scene import cases
    base = cases.dambreak(4)
    height = base.tank_size[1] if tank_height_supports is None else \
        tank_height_supports * base.support
    scene = dataclasses.replace(base, wall_layers=0, tank_size=(base.tank_size[0], height, 0.0))
    system = sph.SPHSystem(scene, backend="numpy")
    for _ in range(5):
        system.step()
    return system


def test_a_dam_break_grid_beyond_2_to_the_24_cells_runs_on_one_process():
    tall, short = _dambreak(2.0 ** 21), _dambreak(None)
    cells = int(np.prod(tall.grid.sides))
    assert MAX_GRID_CELLS < cells <= 2 * MAX_GRID_CELLS, tall.grid.sides
    assert tall.flags[WIDE_HASH] == 1 and short.flags[WIDE_HASH] == 0
    assert tall.grid.sides[0] == short.grid.sides[0]  # the same keys: y * nx + x
    a, b = tall.state(), short.state()
    for name in ("position", "velocity", "density"):
        assert np.isfinite(a[name]).all(), name
        assert a[name].tobytes() == b[name].tobytes(), name


def test_the_emulated_hash_is_the_same_with_and_without_the_flag_and_the_twins_beyond():
    import shutil
    if shutil.which("g++") is None:
        pytest.skip("needs g++")
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parent / "emulation" / "emu_sph.py"
    spec = importlib.util.spec_from_file_location("emu_sph", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    found = mod.check_wide_hash()
    assert all(found.values()), found
