"""The one-sweep radix sort (kernels/onesweep.cuh, OnesweepSorter) on the GPU: against NumPy's
stable argsort and the kernels' twins (particles/backends/reference/onesweep.py) on fresh
random inputs with every output poisoned first, captured in a graph, and through a whole DEM
system against the sample's sort. The same kernels on the host: tests/emulation/."""
import numpy as np
import pytest
from helpers.allocations import assert_allocates_nothing, updates
from helpers.dem_twin import run_from_one_start

pytestmark = pytest.mark.gpu

cp = pytest.importorskip("cupy")

from particles import ParticleSystem  # noqa: E402
from particles.backends.cuda import OnesweepSorter  # noqa: E402
from particles.backends.radix_plan import ONESWEEP_DIGITS, ONESWEEP_THREADS  # noqa: E402
from particles.backends.reference.onesweep import onesweep_sort  # noqa: E402

POISON_U32 = 0xDEADBEEF


def random_keys(rng, n, key_bits):
    keys = rng.integers(0, 2 ** key_bits, n, dtype=np.uint64).astype(np.uint32)
    if n > 2:  # long runs of few keys, as sorted particles make
        keys[: n // 3] = rng.integers(0, min(64, 2 ** key_bits), n // 3, dtype=np.uint32)
    return keys


def poisoned_sorter(gpu, capacity, key_bits):
    sorter = OnesweepSorter(gpu.kernel, capacity, key_bits)
    for a in sorter.arrays():
        a.fill(POISON_U32)  # the sort must zero what it uses of its scratch itself
    return sorter


def check_sort(sorter, keys, values, key_bits):
    n = len(keys)
    out_k, out_v = sorter.sort(cp.asarray(keys), cp.asarray(values), n)
    order = np.argsort(keys, kind="stable")
    np.testing.assert_array_equal(cp.asnumpy(out_k[:n]), keys[order])
    np.testing.assert_array_equal(cp.asnumpy(out_v[:n]), values[order])
    if n <= 1 or n > 2 ** 22:  # the twins' scratch: up to 4M keys (tiles of 4096 there too)
        return
    plan = sorter.plan(n)
    twin = onesweep_sort(keys, values, plan)
    scratch = cp.asnumpy(sorter.scratch)
    passes = len(plan.passes)
    np.testing.assert_array_equal(scratch[:passes], plan.tiles)  # every tile took an id
    hist = scratch[plan.hist: plan.hist + ONESWEEP_DIGITS * passes].reshape(passes, -1)
    np.testing.assert_array_equal(hist, twin["digit_start"])
    for p, (_, bits) in enumerate(plan.passes):
        words = scratch[plan.status[p]: plan.status[p] + (plan.tiles << bits)]
        np.testing.assert_array_equal(words.reshape(plan.tiles, -1), twin["status"][p])


# one key to 2^24 (tiles of 256, 1024 and 4096 keys), around a tile, odd sizes, and a
# sorter made for more keys than it sorts (its tiles are sized for its capacity)
@pytest.mark.parametrize("n, capacity", [
    (1, 1), (2, 2), (255, 255), (256, 256), (257, 257), (65539, 65539),
    (2 ** 20 - 1, 2 ** 20 - 1), (2 ** 20 + 1, 2 ** 20 + 1), (2 ** 22, 2 ** 22),
    (2 ** 24, 2 ** 24), (5000, 2 ** 22), (300_001, 2 ** 21), (4095, 2 ** 24)])
@pytest.mark.parametrize("key_bits", [1, 3, 9, 18, 24, 32])
def test_onesweep_equals_numpy_stable_argsort_and_its_twins(gpu, rng, n, capacity, key_bits):
    sorter = poisoned_sorter(gpu, capacity, key_bits)
    keys = random_keys(rng, n, key_bits)
    check_sort(sorter, keys, rng.permutation(n).astype(np.uint32), key_bits)


def test_duplicate_heavy_keys(gpu, rng):
    n = 3 * ONESWEEP_THREADS * 16 * 1024 + 7
    sorter = poisoned_sorter(gpu, n, 18)
    for keys in (np.zeros(n, np.uint32), rng.integers(0, 3, n, dtype=np.uint32),
                 np.full(n, 2 ** 18 - 1, np.uint32),
                 (np.arange(n)[::-1] % 2 ** 18).astype(np.uint32)):
        check_sort(sorter, keys, rng.permutation(n).astype(np.uint32), 18)


def test_a_sorter_sorts_again_and_again(gpu, rng):
    """Each sort zeroes its counters and status words: later sorts of other sizes."""
    sorter = poisoned_sorter(gpu, 2 ** 21, 21)
    for n in (2 ** 21, 77, 2 ** 21 - 5, 1_000_003, 2 ** 21):
        check_sort(sorter, random_keys(rng, n, 21), rng.permutation(n).astype(np.uint32), 21)


def test_the_sort_replays_from_a_captured_graph(gpu, rng):
    n, key_bits = 1_000_003, 18
    sorter = poisoned_sorter(gpu, n, key_bits)
    keys, values = cp.empty(n, cp.uint32), cp.empty(n, cp.uint32)
    stream = cp.cuda.Stream()
    with stream:
        sorter.sort(keys, values, n)  # compiled and loaded outside the capture
        stream.begin_capture()
        out = sorter.sort(keys, values, n)
        graph = stream.end_capture()
    for _ in range(3):
        k = random_keys(rng, n, key_bits)
        v = rng.permutation(n).astype(np.uint32)
        keys.set(k)
        values.set(v)
        graph.launch(stream)
        stream.synchronize()
        order = np.argsort(k, kind="stable")
        np.testing.assert_array_equal(cp.asnumpy(out[0][:n]), k[order])
        np.testing.assert_array_equal(cp.asnumpy(out[1][:n]), v[order])


def test_the_sort_allocates_nothing(gpu, rng):
    n = 300_000
    sorter = OnesweepSorter(gpu.kernel, n, 18)
    keys = cp.asarray(random_keys(rng, n, 18))
    values = cp.arange(n, dtype=cp.uint32)
    sorter.sort(keys.copy(), values.copy(), n)
    cp.cuda.Device().synchronize()
    pool = cp.get_default_memory_pool()
    before = (pool.used_bytes(), pool.total_bytes())
    for _ in range(5):
        sorter.sort(keys, values, n)
    cp.cuda.Device().synchronize()
    assert (pool.used_bytes(), pool.total_bytes()) == before


@pytest.mark.parametrize("n, options", [
    (16384, dict(cuda_graph=False, fuse_integrate_hash=False)),
    (16384, dict(cuda_graph=True, fuse_integrate_hash=True)),
    (262144, dict(cuda_graph=True, fuse_integrate_hash=True)),
    (2 ** 22 + 1000, dict(cuda_graph=True, fuse_integrate_hash=True))])
def test_a_dem_system_keeps_the_sample_bits(n, options):
    """sort="onesweep" gives the positions and velocities of sort="radix", bit for bit."""
    systems = [ParticleSystem(n, 64 if n <= 262144 else 128, backend="cuda", sort=sort,
                              **options) for sort in ("radix", "onesweep")]
    assert systems[1].sort == "onesweep"
    run_from_one_start(systems, 30)
    for name in ("position", "velocity"):
        np.testing.assert_array_equal(systems[0].get_array(name).view(np.uint32),
                                      systems[1].get_array(name).view(np.uint32))
    assert systems[0].dump_grid() == systems[1].dump_grid()


def test_update_allocates_nothing_with_the_onesweep_sort():
    ps = ParticleSystem(262144, 64, backend="cuda", sort="onesweep")
    ps.reset("grid")
    ps.update(0.5)
    ps.update(0.5)  # the first replay after the capture
    ps.synchronize()
    assert_allocates_nothing(lambda: updates(ps), count_mallocs=False)
    assert ps.grid.capture.active and ps.grid.capture.graph.failure is None
