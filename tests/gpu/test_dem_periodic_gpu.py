"""DEM's periodic axes (PARTICLES_DEM_PERIODIC) on the GPU against the NumPy twins, on fresh
random states crowded at the periodic faces, outputs poisoned first."""
import numpy as np
import pytest

pytestmark = pytest.mark.gpu

cp = pytest.importorskip("cupy")

from particles.backends.cuda import CudaBackend  # noqa: E402
from particles.backends.reference import ReferenceBackend  # noqa: E402
from particles.params import Float3, SimParams  # noqa: E402
from particles.scene import parse_scene  # noqa: E402

FLAGS = {"PARTICLES_COLLIDER": 0, "PARTICLES_SPH": 0, "PARTICLES_DEM_PERIODIC": 1}
NUM_CELLS = 64 ** 3
PERIODS = [(2.0, 2.0, 2.0), (2.0, 0.0, 2.0), (0.0, 2.0, 0.0)]


@pytest.fixture
def rng():
    return np.random.default_rng()  # fresh inputs every run


def _both(rng, n, periods):
    p = SimParams.defaults(n, (64, 64, 64))
    p.gravity = Float3(*rng.uniform(-1e-3, 1e-3, 3))
    p.boundaryDamping = rng.uniform(-1.0, 0.0)
    p.spring, p.damping, p.shear, p.attraction = rng.uniform(0, 1), rng.uniform(0, 0.1), \
        rng.uniform(0, 0.1), rng.uniform(0, 0.01)
    p.sphPeriodX, p.sphPeriodY, p.sphPeriodZ = periods
    ref, gpu = ReferenceBackend(FLAGS), CudaBackend(FLAGS)
    ref.set_parameters(p)
    gpu.set_parameters(p)
    return ref, gpu


def _state(rng, n, periods):
    """Positions in the box, a third of them within 4 radii of each periodic face."""
    pos = np.ones((n, 4), np.float32)
    pos[:, :3] = rng.uniform(-1.0, 1.0, (n, 3))
    for k in range(3):
        if periods[k] > 0:
            rows = rng.random(n) < 1 / 3
            side = np.where(rng.random(rows.sum()) < 0.5, -1.0, 1.0)
            pos[rows, k] = side * (1.0 - rng.uniform(0.0, 4.0 / 64.0, rows.sum()))
    vel = np.zeros((n, 4), np.float32)
    vel[:, :3] = rng.normal(0.0, 0.05, (n, 3))
    return pos, vel


@pytest.mark.parametrize("periods", PERIODS)
def test_integrate_and_hash_wrap_bit_for_bit(rng, periods):
    n = 200_003
    ref, gpu = _both(rng, n, periods)
    pos, vel = _state(rng, n, periods)
    dpos, dvel = cp.asarray(pos), cp.asarray(vel)
    h, i = cp.full(n, 0xDEADBEEF, cp.uint32), cp.full(n, 0xDEADBEEF, cp.uint32)
    gpu.integrate_and_hash(dpos, dvel, h, i, 0.5, n)
    rh, ri = np.empty(n, np.uint32), np.empty(n, np.uint32)
    ref.integrate_and_hash(pos, vel, rh, ri, 0.5, n)
    np.testing.assert_array_equal(cp.asnumpy(dpos).view(np.uint32), pos.view(np.uint32))
    np.testing.assert_array_equal(cp.asnumpy(dvel).view(np.uint32), vel.view(np.uint32))
    np.testing.assert_array_equal(cp.asnumpy(h), rh)
    np.testing.assert_array_equal(cp.asnumpy(i), ri)
    for k in range(3):
        if periods[k] > 0:
            assert (pos[:, k] >= -1.0).all() and (pos[:, k] <= 1.0).all()


@pytest.mark.parametrize("periods", PERIODS)
def test_collide_across_the_faces_agrees_with_the_twin(rng, periods):
    n = 100_000
    ref, gpu = _both(rng, n, periods)
    pos, vel = _state(rng, n, periods)
    h, i = np.empty(n, np.uint32), np.empty(n, np.uint32)
    ref.calc_hash(h, i, pos, n)
    ref.sort_particles(h, i, n)
    start, end = np.empty(NUM_CELLS, np.uint32), np.empty(NUM_CELLS, np.uint32)
    spos, svel = np.empty_like(pos), np.empty_like(vel)
    ref.reorder_data_and_find_cell_start(start, end, spos, svel, h, i, pos, vel, n, NUM_CELLS)
    new_vel = cp.full((n, 4), np.nan, np.float32)
    gpu.collide(new_vel, cp.asarray(spos), cp.asarray(svel), cp.asarray(i), cp.asarray(start),
                cp.asarray(end), n, NUM_CELLS)
    expected = np.full((n, 4), np.nan, np.float32)
    ref.collide(expected, spos, svel, i, start, end, n, NUM_CELLS)
    got = cp.asnumpy(new_vel)
    assert np.isfinite(got).all()
    changed = np.abs(expected[:, :3] - svel[np.argsort(i)][:, :3]).max(axis=1) > 0
    assert changed.sum() > 1000, "the random state must have contacts"
    assert np.abs(got - expected).max() <= 1e-6 * np.abs(expected).max()


def test_a_periodic_gas_runs_as_on_the_reference():
    scene = parse_scene("""
[scene]
name = "gas"
model = "dem"
[domain]
grid_size = 64
periodic = ["x", "z"]
[time]
dt = 0.5
steps = 20
[[block]]
type = "random"
count = 20000
velocity = [0.02, 0.0, -0.01]
[collider]
enabled = false
""")
    systems = [scene.create_model(b) for b in ("cuda", "numpy")]
    for s in systems:
        for _ in range(scene.steps):
            s.step()
    for name in ("position", "velocity"):
        gpu_arr, ref_arr = (s.get_array(name) for s in systems)
        assert np.abs(gpu_arr - ref_arr).max() <= 1e-5, name
