"""NeighbourGrid.rebuilt: a regrown or re-windowed grid keeps every setting of the old one."""
import numpy as np
import pytest

from particles import ParticleSystem
from particles.backends.reference import ReferenceBackend
from particles.grid import MAX_WIDE_GRID_CELLS, NeighbourGrid


def _grid(**settings):
    return NeighbourGrid(ReferenceBackend(), 100, (8, 8, 8), **settings)


@pytest.mark.parametrize("settings", [
    dict(sort="onesweep", fuse_reorder=True, graph=False),
    dict(sort="radix", fuse_reorder=False, real=np.float64, model_bytes=96),
    dict(mode="fast", max_cells=MAX_WIDE_GRID_CELLS, what="scene 'x': "),
])
def test_a_rebuilt_grid_keeps_the_settings_and_takes_the_new_size(settings):
    grid = _grid(**settings)
    grown = grid.rebuilt(300, capacity=450)
    windowed = grid.rebuilt(sides=(4, 8, 16))
    for new in (grown, windowed):
        assert (new.mode, new.sort, new.fuse_reorder, new.max_cells, new.real) == \
            (grid.mode, grid.sort, grid.fuse_reorder, grid.max_cells, grid.real)
        assert new.bytes_per_particle == grid.bytes_per_particle
    assert (grown.num_particles, grown.capacity, grown.sides) == (300, 450, (8, 8, 8))
    assert (windowed.num_particles, windowed.capacity, windowed.sides) == (100, 100, (4, 8, 16))


def test_a_rebuilt_grid_takes_an_override_and_refuses_an_unknown_setting():
    grid = _grid(sort="onesweep")
    assert not grid.rebuilt(fuse_reorder=False).fuse_reorder
    with pytest.raises(TypeError, match="not \\['colour'\\]"):
        grid.rebuilt(colour="red")


def test_a_dem_system_regrown_by_new_arrays_keeps_its_fused_sort():
    system = ParticleSystem(64, backend="numpy", sort="onesweep", fuse_reorder=True,
                            cuda_graph=False)
    system.reset("random")
    arrays = system.particle_arrays()
    more = {k: np.concatenate([np.asarray(v)] * 3) for k, v in arrays.items()}
    system.set_particle_arrays(more)
    assert system.grid.num_particles == 192 and system.grid.capacity >= 192
    assert (system.grid.sort, system.grid.fuse_reorder) == ("onesweep", True)
