"""The one-sweep sort's last pass fused with the reorder (onesweepReorderPass<I>D) and the
cells found after it (findCellStartD) on the GPU: against their twin, the stable sort then
reorderDataAndFindCellStartD's arrays (the reference backend), and against the unfused
kernels, on fresh random inputs with every output poisoned first; a DEM system with and
without the fusion, bit for bit. The same kernels on the host: tests/emulation/."""
import numpy as np
import pytest
from helpers.dem_twin import run_from_one_start

pytestmark = pytest.mark.gpu

cp = pytest.importorskip("cupy")

from particles import ParticleSystem  # noqa: E402
from particles.backends.cuda import CudaBackend, OnesweepSorter  # noqa: E402
from particles.backends.radix_plan import ONESWEEP_THREADS, onesweep_items  # noqa: E402
from particles.backends.reference import ReferenceBackend  # noqa: E402

POISON_U32 = 0xFFFFFFFF
POISON_CELL = 0xDEADBEEF  # not the empty cell's 0xffffffff: the fill before the kernel shows


def random_keys(rng, n, key_bits):
    keys = rng.integers(0, 2 ** key_bits, n, dtype=np.uint64).astype(np.uint32)
    if n > 2:  # long runs of few keys, as sorted particles make
        keys[: n // 3] = rng.integers(0, min(64, 2 ** key_bits), n // 3, dtype=np.uint32)
    return keys


def poisoned(backend, capacity, key_bits):
    backend.sorter = OnesweepSorter(backend.kernel, capacity, key_bits)
    for a in backend.sorter.arrays():
        a.fill(POISON_U32)
    return backend.sorter


def search(backend, xp, keys, pos, vel, num_cells, fused):
    """hash and index as calcHashD leaves them, every output poisoned; the sort and the
    reorder fused (sort_particles(reorder=...), find_cell_start) or not."""
    n = len(keys)
    h, idx = xp.asarray(keys.copy()), xp.arange(n, dtype=np.uint32)
    old_pos, old_vel = xp.asarray(pos), xp.asarray(vel)
    sorted_pos = xp.full(pos.shape, np.nan, pos.dtype)
    sorted_vel = xp.full(vel.shape, np.nan, vel.dtype)
    cell_start = xp.full(num_cells, POISON_CELL, np.uint32)
    cell_end = xp.full(num_cells, POISON_CELL, np.uint32)
    if fused:
        h, idx = backend.sort_particles(h, idx, n, reorder=(sorted_pos, sorted_vel, old_pos,
                                                            old_vel))
        backend.find_cell_start(cell_start, cell_end, h, n, num_cells)
    else:
        h, idx = backend.sort_particles(h, idx, n)
        backend.reorder_data_and_find_cell_start(cell_start, cell_end, sorted_pos, sorted_vel,
                                                 h, idx, old_pos, old_vel, n, num_cells)
    as_host = cp.asnumpy if xp is cp else np.asarray
    out = [as_host(a[:n]) for a in (h, idx, sorted_pos, sorted_vel)]
    return out + [as_host(cell_start), as_host(cell_end)]


def check(gpu, rng, keys, key_bits, capacity=None, real=np.float32):
    n = len(keys)
    poisoned(gpu, capacity or n, key_bits)
    pos = rng.standard_normal((n, 4)).astype(real)
    vel = rng.standard_normal((n, 4)).astype(real)
    cells = 1 << key_bits
    fused = search(gpu, cp, keys, pos, vel, cells, fused=True)
    twin = search(ReferenceBackend(), np, keys, pos, vel, cells, fused=False)
    unfused = search(gpu, cp, keys, pos, vel, cells, fused=False)
    names = ("hashes", "indices", "sorted_pos", "sorted_vel", "cell_start", "cell_end")
    for name, a, b, c in zip(names, fused, twin, unfused):
        bits = np.uint64 if a.dtype == np.float64 else np.uint32
        np.testing.assert_array_equal(a.view(bits), b.view(bits), err_msg=f"{name}: the twin")
        np.testing.assert_array_equal(a.view(bits), c.view(bits), err_msg=f"{name}: unfused")


# one key to 2^22 (tiles of 256, 1024 and 4096 keys), around a tile, odd sizes, and sorters
# made for more keys than they sort
@pytest.mark.parametrize("n, capacity", [
    (1, 1), (2, 2), (255, 255), (256, 256), (257, 257), (3 * 1024 + 77, 3 * 1024 + 77),
    (65539, 65539), (2 ** 20 + 1, 2 ** 20 + 1), (2 ** 22 - 3, 2 ** 22 - 3), (5000, 2 ** 22),
    (300_001, 2 ** 21)])
@pytest.mark.parametrize("key_bits", [1, 9, 18, 24])
def test_the_fused_pass_and_find_cell_start_equal_the_twin(gpu, rng, n, capacity, key_bits):
    check(gpu, rng, random_keys(rng, n, key_bits), key_bits, capacity)


def test_the_sizes_cover_every_pass_kernel():
    assert {onesweep_items(c) for c in (1, 2 ** 20 + 1, 2 ** 22 - 3, 2 ** 22)} == {1, 4, 16}


def test_duplicate_heavy_keys(gpu, rng):
    """One key, three keys, the largest key: cells that span many tiles."""
    n = 3 * ONESWEEP_THREADS * 16 * 64 + 7
    for keys in (np.zeros(n, np.uint32), rng.integers(0, 3, n, dtype=np.uint32),
                 np.full(n, 2 ** 18 - 1, np.uint32),
                 (np.arange(n)[::-1] % 2 ** 18).astype(np.uint32)):
        check(gpu, rng, keys, 18)


def test_the_float64_build_moves_double_state(rng):
    """With PARTICLES_SPH_FLOAT64 real4 is four doubles: the fused pass moves 32 bytes."""
    backend = CudaBackend({"PARTICLES_SPH_FLOAT64": 1})
    for n in (1, 4099, 300_001):
        check(backend, rng, random_keys(rng, n, 12), 12, real=np.float64)


@pytest.mark.parametrize("n, grid, options", [
    (16384, 64, dict(cuda_graph=False, fuse_integrate_hash=False)),
    (16384, 64, dict(cuda_graph=True, fuse_integrate_hash=True)),
    (262144, 64, dict(cuda_graph=True, fuse_integrate_hash=True))])
def test_a_dem_system_with_and_without_the_fusion_keeps_the_bits(n, grid, options):
    """300 steps of the sample's random start, sort "onesweep" with fuse_reorder on and off:
    the same positions, velocities and cells, bit for bit."""
    systems = [ParticleSystem(n, grid, backend="cuda", sort="onesweep", fuse_reorder=fuse,
                              **options) for fuse in (False, True)]
    assert [s.fuse_reorder for s in systems] == [False, True]
    run_from_one_start(systems, 300)
    for name in ("position", "velocity"):
        a, b = (s.get_array(name) for s in systems)
        assert np.isfinite(a).all()
        np.testing.assert_array_equal(a.view(np.uint32), b.view(np.uint32))
    assert systems[0].dump_grid() == systems[1].dump_grid()
