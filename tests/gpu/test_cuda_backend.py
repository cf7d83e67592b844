"""Every CUDA kernel against the NumPy reference on fresh random inputs, outputs poisoned first."""
import numpy as np
import pytest
from helpers.allocations import assert_allocates_nothing, updates
from helpers.dem_twin import assert_collide_matches, sorted_dem_state

pytestmark = pytest.mark.gpu

cp = pytest.importorskip("cupy")

from particles import ParticleSystem  # noqa: E402
from particles.backends.cuda import CudaBackend, RadixSorter  # noqa: E402
from particles.backends.reference import EMPTY_CELL, ReferenceBackend  # noqa: E402
from particles.params import Float3, SimParams  # noqa: E402

POISON_U32 = 0xDEADBEEF
NUM_CELLS = 64 ** 3


def random_params(rng, n):
    p = SimParams.defaults(n, (64, 64, 64))
    p.gravity = Float3(*rng.uniform(-1e-3, 1e-3, 3))
    p.globalDamping = rng.uniform(0.9, 1.0)
    p.boundaryDamping = rng.uniform(-1.0, 0.0)
    p.spring, p.damping, p.shear, p.attraction = rng.uniform(0, 1), rng.uniform(0, 0.1), \
        rng.uniform(0, 0.1), rng.uniform(0, 0.01)
    p.colliderPos = Float3(*rng.uniform(-0.5, 0.5, 3))
    return p


def both(rng, n):
    params = random_params(rng, n)
    ref, gpu = ReferenceBackend(), CudaBackend()
    ref.set_parameters(params)
    gpu.set_parameters(params)
    return ref, gpu


def poisoned(shape, dtype):
    if np.dtype(dtype) == np.float32:
        return cp.full(shape, np.nan, dtype=np.float32)
    return cp.full(shape, POISON_U32, dtype=dtype)


def test_simparams_layout_reported_by_the_gpu_equals_ctypes(gpu):
    assert gpu.simparams_layout() == SimParams().layout()


def test_integrate_is_bit_identical(rng):
    n = 100_003
    ref, gpu = both(rng, n)
    pos = rng.uniform(-1.1, 1.1, (n, 4)).astype(np.float32)
    vel = rng.normal(0, 0.05, (n, 4)).astype(np.float32)
    dpos, dvel = cp.asarray(pos), cp.asarray(vel)
    gpu.integrate_system(dpos, dvel, 0.5, n)
    ref.integrate_system(pos, vel, 0.5, n)
    np.testing.assert_array_equal(cp.asnumpy(dpos).view(np.uint32), pos.view(np.uint32))
    np.testing.assert_array_equal(cp.asnumpy(dvel).view(np.uint32), vel.view(np.uint32))


def test_calc_hash_is_bit_identical_inside_and_outside_the_world(rng):
    n = 200_001
    ref, gpu = both(rng, n)
    pos = rng.uniform(-3, 3, (n, 4)).astype(np.float32)
    pos[:10, 0] = [1e30, -1e30, np.nan, np.inf, -np.inf, -1, 1, -0.96875, 0, -0.0]
    h, i = poisoned(n, np.uint32), poisoned(n, np.uint32)
    gpu.calc_hash(h, i, cp.asarray(pos), n)
    rh, ri = np.empty(n, np.uint32), np.empty(n, np.uint32)
    ref.calc_hash(rh, ri, pos, n)
    np.testing.assert_array_equal(cp.asnumpy(h), rh)
    np.testing.assert_array_equal(cp.asnumpy(i), ri)


# n from one key to 2^24 (1 to 16 keys per thread per tile), digits of 3 to 8 bits, and a
# sorter made for more keys than it sorts (its tiles are sized for its capacity)
@pytest.mark.parametrize("n, capacity", [(1, 1), (2, 2), (1000, 1000), (65537, 65537),
                                         (2 ** 20, 2 ** 20), (2 ** 24, 2 ** 24),
                                         (5000, 2 ** 22), (300_001, 2 ** 21)])
@pytest.mark.parametrize("key_bits", [3, 9, 18, 24])
def test_radix_sort_equals_numpy_stable_argsort(gpu, rng, n, capacity, key_bits):
    keys = rng.integers(0, 2 ** key_bits, n, dtype=np.uint32)
    if n > 1000:  # long runs of equal keys, as sorted particles make
        keys[: n // 3] = rng.integers(0, min(64, 2 ** key_bits), n // 3, dtype=np.uint32)
    values = rng.permutation(n).astype(np.uint32)
    sorter = RadixSorter(gpu.kernel, capacity, key_bits)
    sorter.alt_keys.fill(POISON_U32)
    sorter.alt_values.fill(POISON_U32)
    dk, dv = cp.asarray(keys), cp.asarray(values)
    out_k, out_v = sorter.sort(dk, dv, n)
    order = np.argsort(keys, kind="stable")
    # the result may lie in the sorter's own buffers, which hold ``capacity`` keys
    np.testing.assert_array_equal(cp.asnumpy(out_k[:n]), keys[order])
    np.testing.assert_array_equal(cp.asnumpy(out_v[:n]), values[order])


@pytest.mark.parametrize("n", [2, 1000, 1025, 16383, 16384, 16385])
@pytest.mark.parametrize("key_bits", [4, 18, 21])
def test_block_radix_sort_equals_numpy_stable_argsort(gpu, rng, n, key_bits):
    """radixSortBlockD (one block, n <= 16384; 16385 takes the tiled sort), outputs poisoned."""
    from particles.backends.cuda import BlockRadixSorter
    keys = rng.integers(0, 2 ** key_bits, n, dtype=np.uint32)
    keys[: n // 3] = rng.integers(0, min(16, 2 ** key_bits), n // 3, dtype=np.uint32)
    values = rng.permutation(n).astype(np.uint32)
    sorter = BlockRadixSorter(gpu.kernel, 2 ** 15, key_bits)
    sorter.alt_keys.fill(POISON_U32)
    sorter.alt_values.fill(POISON_U32)
    out_k, out_v = sorter.sort(cp.asarray(keys), cp.asarray(values), n)
    order = np.argsort(keys, kind="stable")
    np.testing.assert_array_equal(cp.asnumpy(out_k[:n]), keys[order])
    np.testing.assert_array_equal(cp.asnumpy(out_v[:n]), values[order])


def grid_state(rng, n, spread=1.0):
    pos = np.empty((n, 4), np.float32)
    pos[:, :3] = rng.uniform(-spread, spread, (n, 3))
    pos[:, 3] = rng.uniform(0, 1, n)
    vel = rng.normal(0, 0.01, (n, 4)).astype(np.float32)
    return pos, vel


def test_reorder_and_cell_start_are_bit_identical(rng):
    n = 300_000
    ref, gpu = both(rng, n)
    pos, vel = grid_state(rng, n)
    h, i = np.empty(n, np.uint32), np.empty(n, np.uint32)
    ref.calc_hash(h, i, pos, n)
    ref.sort_particles(h, i, n)
    outs = [poisoned(NUM_CELLS, np.uint32), poisoned(NUM_CELLS, np.uint32),
            poisoned((n, 4), np.float32), poisoned((n, 4), np.float32)]
    gpu.reorder_data_and_find_cell_start(*outs, cp.asarray(h), cp.asarray(i), cp.asarray(pos),
                                         cp.asarray(vel), n, NUM_CELLS)
    start, end = np.empty(NUM_CELLS, np.uint32), np.empty(NUM_CELLS, np.uint32)
    spos, svel = np.empty_like(pos), np.empty_like(vel)
    ref.reorder_data_and_find_cell_start(start, end, spos, svel, h, i, pos, vel, n, NUM_CELLS)
    gstart, gend, gspos, gsvel = (cp.asnumpy(a) for a in outs)
    np.testing.assert_array_equal(gstart, start)
    occupied = start != EMPTY_CELL
    assert occupied.sum() > 1000
    np.testing.assert_array_equal(gend[occupied], end[occupied])
    np.testing.assert_array_equal(gspos.view(np.uint32), spos.view(np.uint32))
    np.testing.assert_array_equal(gsvel.view(np.uint32), svel.view(np.uint32))


# 60 000 in [-0.6, 0.6]^3: dense, many contacts; in [-1.05, 1.05]^3 some particles lie
# outside the world and on its faces (the hash wraps there)
@pytest.mark.parametrize("n, spread", [(60_000, 0.6), (300_000, 1.05)])
def test_collide_velocities_agree_within_1e6_relative(rng, n, spread):
    ref, gpu = both(rng, n)
    state = sorted_dem_state(ref, *grid_state(rng, n, spread=spread), NUM_CELLS)
    assert_collide_matches(gpu, ref, state, NUM_CELLS)


@pytest.mark.parametrize("steps", [1, 10, 100])
def test_default_scene_matches_the_reference(steps):
    systems = [ParticleSystem(16384, 64, backend=b) for b in ("cuda", "numpy")]
    for s in systems:
        s.reset("grid")
        for _ in range(steps):
            s.update(0.5)
    for name in ("position", "velocity"):
        gpu_arr, ref_arr = (s.get_array(name) for s in systems)
        assert np.abs(gpu_arr - ref_arr).max() <= 1e-5, name


@pytest.mark.parametrize("options", [
    {"cuda_graph": False, "fuse_integrate_hash": False, "sort": "radix"}, {},
    {"cuda_graph": True, "fuse_integrate_hash": True, "sort": "cupy"}],
    ids=["plain", "defaults", "graph-fused-cupysort"])
def test_update_allocates_nothing(options):
    ps = ParticleSystem(16384, 64, backend="cuda", **options)
    ps.reset("grid")
    ps.update(0.5)
    ps.update(0.5)  # with a graph: the first replay after the capture
    ps.synchronize()
    assert_allocates_nothing(lambda: updates(ps), count_mallocs=False)


def test_auto_takes_the_gpu():
    ps = ParticleSystem(8, 64)
    assert ps.backend_name == "cuda" and "cuda" in ps.backend_note


def test_dump_grid_on_the_gpu_matches_the_reference():
    systems = [ParticleSystem(16384, 64, backend=b) for b in ("cuda", "numpy")]
    for s in systems:
        s.reset("grid")
        for _ in range(30):
            s.update(0.5)
    assert systems[0].dump_grid() == systems[1].dump_grid()


# a graph-replayed step against launching each kernel: tests/gpu/test_perf_options.py
