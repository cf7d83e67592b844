"""The 32-bit hash (PARTICLES_WIDE_HASH) on the GPU: calcHashD against the twin on fresh
random positions with the keys poisoned first, below 2^24 cells with and without the flag
and beyond them with it; a DEM run built with and without it gives the same bits; a DEM
grid of 2^25 cells on one process gives the bits of the same particles on 64^3."""
from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.gpu

cp = pytest.importorskip("cupy")

from particles.backends.cuda import CudaBackend  # noqa: E402
from particles.backends.reference import ReferenceBackend  # noqa: E402
from particles.models.dem import ParticleSystem  # noqa: E402
from particles.params import SimParams  # noqa: E402

WIDE = {"PARTICLES_WIDE_HASH": 1}


def _keys(backend, params, pos):
    backend.set_parameters(params)
    n = len(pos)
    xp = backend.xp
    h = xp.full(n, 0xFFFFFFFF, dtype=np.uint32)
    idx = xp.full(n, 0xFFFFFFFF, dtype=np.uint32)
    backend.calc_hash(h, idx, xp.asarray(pos), n)
    return cp.asnumpy(h) if xp is cp else h


@pytest.mark.parametrize("sides, wide_only", [((64, 64, 64), False), ((256, 256, 256), False),
                                              ((1, 4096, 4096), False),
                                              ((2, 4096, 8192), True)])
def test_calc_hash_is_the_twins_with_and_without_the_flag(sides, wide_only):
    rng = np.random.default_rng()  # fresh inputs every run
    n = 200_003
    params = SimParams.defaults(n, sides, 1.0 / 64.0)
    origin, cell = params.worldOrigin.as_array(), params.cellSize.as_array()
    pos = np.ones((n, 4), np.float32)
    for k in range(3):  # beyond the grid too: the hash's wrap
        pos[:, k] = origin[k] + rng.uniform(-sides[k], 2 * sides[k], n) * cell[k]
    ref = _keys(ReferenceBackend(), params, pos)
    assert np.array_equal(_keys(CudaBackend(WIDE), params, pos), ref)
    narrow = _keys(CudaBackend(), params, pos)
    # beyond 24 bits of z * sides.y the sample's __umul24 cuts the key
    assert np.array_equal(narrow, ref) != wide_only


def _dem(grid, defines=None, steps=50):
    system = ParticleSystem(32768, grid, backend="cuda", defines=defines)
    system.reset("grid")
    for _ in range(steps):
        system.update(0.5)
    return {k: system.get_array(k) for k in ("position", "velocity")}


def test_a_dem_run_built_with_the_flag_has_the_bits_of_one_built_without():
    a, b = _dem(64, WIDE), _dem(64)
    for k in a:
        assert a[k].tobytes() == b[k].tobytes(), k


def test_a_dem_grid_beyond_2_to_the_24_cells_has_the_bits_of_64_cubed():
    a, b = _dem((8192, 64, 64)), _dem(64)
    for k in a:
        assert a[k].tobytes() == b[k].tobytes(), k
