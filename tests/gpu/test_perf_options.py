"""The speed options keep the results: the fused integrate+hash kernel, cupy's sort, graphs."""
import numpy as np
import pytest

pytestmark = pytest.mark.gpu

cp = pytest.importorskip("cupy")

from particles import ParticleSystem  # noqa: E402
from particles.backends.cuda import CudaBackend, CupySorter  # noqa: E402
from particles.backends.reference import ReferenceBackend  # noqa: E402
from particles.params import Float3, SimParams  # noqa: E402

POISON_U32 = 0xDEADBEEF


def random_params(rng, n, sides=(64, 64, 64)):
    p = SimParams.defaults(n, sides)
    p.gravity = Float3(*rng.uniform(-1e-3, 1e-3, 3))
    p.globalDamping = rng.uniform(0.9, 1.0)
    p.boundaryDamping = rng.uniform(-1.0, 0.0)
    return p


def random_state(rng, n):
    pos = rng.uniform(-1.1, 1.1, (n, 4)).astype(np.float32)
    pos[:n // 10, :3] = rng.uniform(-3, 3, (n // 10, 3))  # outside the world: the hash wraps
    vel = rng.normal(0, 0.05, (n, 4)).astype(np.float32)
    return pos, vel


@pytest.mark.parametrize("n", [1, 255, 100_003])
def test_integrate_and_hash_is_bit_identical_to_the_unfused_pair(rng, n):
    params = random_params(rng, n)
    gpu, ref = CudaBackend(), ReferenceBackend()
    gpu.set_parameters(params)
    ref.set_parameters(params)
    pos, vel = random_state(rng, n)
    dt = float(rng.uniform(0.1, 1.0))
    # fused, outputs poisoned
    fpos, fvel = cp.asarray(pos), cp.asarray(vel)
    fh, fi = cp.full(n, POISON_U32, cp.uint32), cp.full(n, POISON_U32, cp.uint32)
    gpu.integrate_and_hash(fpos, fvel, fh, fi, dt, n)
    # the unfused pair on the GPU
    upos, uvel = cp.asarray(pos), cp.asarray(vel)
    uh, ui = cp.full(n, POISON_U32, cp.uint32), cp.full(n, POISON_U32, cp.uint32)
    gpu.integrate_system(upos, uvel, dt, n)
    gpu.calc_hash(uh, ui, upos, n)
    # and the reference twin
    rpos, rvel = pos.copy(), vel.copy()
    rh, ri = np.empty(n, np.uint32), np.empty(n, np.uint32)
    ref.integrate_and_hash(rpos, rvel, rh, ri, dt, n)
    for got in ((fpos, fvel, fh, fi), (upos, uvel, uh, ui)):
        gp, gv, gh, gi = (cp.asnumpy(a) for a in got)
        np.testing.assert_array_equal(gp.view(np.uint32), rpos.view(np.uint32))
        np.testing.assert_array_equal(gv.view(np.uint32), rvel.view(np.uint32))
        np.testing.assert_array_equal(gh, rh)
        np.testing.assert_array_equal(gi, ri)


@pytest.mark.parametrize("n", [1, 2, 1000, 65537, 2 ** 20])
@pytest.mark.parametrize("key_bits", [18, 24])
def test_cupy_sort_equals_numpy_stable_argsort(rng, n, key_bits):
    gpu = CudaBackend()
    keys = rng.integers(0, 2 ** key_bits, n, dtype=np.uint32)
    if n > 1000:  # long runs of equal keys, as sorted particles make
        keys[: n // 3] = rng.integers(0, 64, n // 3, dtype=np.uint32)
    values = rng.permutation(n).astype(np.uint32)
    sorter = CupySorter(gpu.kernel, n, key_bits)
    sorter.alt_values.fill(POISON_U32)
    sorter.order.fill(POISON_U32)
    out_k, out_v = sorter.sort(cp.asarray(keys), cp.asarray(values), n)
    order = np.argsort(keys, kind="stable")
    np.testing.assert_array_equal(cp.asnumpy(out_k), keys[order])
    np.testing.assert_array_equal(cp.asnumpy(out_v), values[order])


def test_cupy_sort_allocates_nothing_after_it_is_prepared(rng):
    n = 300_000
    sorter = CupySorter(CudaBackend().kernel, n, 18)
    if not sorter.graph_safe:
        pytest.skip(f"cupy.cuda.thrust is not usable here: {sorter.path}")
    keys = cp.asarray(rng.integers(0, 2 ** 18, n, dtype=np.uint32))
    values = cp.arange(n, dtype=cp.uint32)
    sorter.sort(keys.copy(), values, n)
    cp.cuda.Device().synchronize()
    pool = cp.get_default_memory_pool()
    before = (pool.used_bytes(), pool.total_bytes())
    for _ in range(5):
        sorter.sort(keys, values, n)
        assert not sorter.scratch.overflow
    cp.cuda.Device().synchronize()
    assert (pool.used_bytes(), pool.total_bytes()) == before


PLAIN = dict(cuda_graph=False, fuse_integrate_hash=False, sort="radix")  # the sample's sequence
# each option alone and together; None: the constructor's defaults (the measured fastest)
VARIANTS = [None, dict(cuda_graph=True), dict(fuse_integrate_hash=True), dict(sort="cupy"),
            dict(cuda_graph=True, fuse_integrate_hash=True),
            dict(cuda_graph=True, fuse_integrate_hash=True, sort="cupy"), dict(sort="radix-block"),
            dict(cuda_graph=True, fuse_integrate_hash=True, sort="radix-block"),
            dict(sort="onesweep"), dict(cuda_graph=True, fuse_integrate_hash=True, sort="onesweep")]


@pytest.mark.parametrize("options", VARIANTS,
                         ids=lambda o: "defaults" if o is None else
                         "+".join(f"{k}={v}" for k, v in sorted(o.items())))
def test_each_speed_option_gives_the_same_bits_as_the_plain_step(options):
    plain = ParticleSystem(16384, 64, backend="cuda", **PLAIN)
    fast = ParticleSystem(16384, 64, backend="cuda", **({} if options is None else
                                                         dict(PLAIN, **options)))
    for s in (plain, fast):
        s.reset("grid")
        for _ in range(20):
            s.update(0.5)
        s.set_collide_spring(0.4)  # a parameter change reaches a replayed graph too
        for _ in range(5):
            s.update(0.25)
    for name in ("position", "velocity"):
        np.testing.assert_array_equal(plain.get_array(name).view(np.uint32),
                                      fast.get_array(name).view(np.uint32))
    assert plain.dump_grid() == fast.dump_grid()
    if options is None or options.get("cuda_graph"):  # really captured and replayed
        assert fast.grid.capture.active and fast.grid.capture.graph.failure is None
        assert fast.grid.capture.graph.graph is not None


def test_the_kernel_report_runs_on_the_gpu():
    from particles import perf
    ps = ParticleSystem(16384, 64, backend="cuda", fuse_integrate_hash=True)
    ps.reset("grid")
    ps.update(0.5)
    report = perf.dem_kernel_report(ps, step_ms=1.0, steps=3,
                                    bandwidth=perf.copy_bandwidth("cuda", 2 ** 26, repeats=3))
    assert set(report["kernels_ms"]) == {"integrateAndHashD", "sort",
                                         "reorderDataAndFindCellStartD", "collideD"}
    assert all(ms > 0 for ms in report["kernels_ms"].values())
    assert report["bandwidth"]["bandwidth"] > 1e10
    assert "integrateAndHashD" in perf.format_kernel_report(report)
