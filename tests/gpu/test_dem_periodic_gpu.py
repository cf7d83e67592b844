"""DEM's periodic axes (PARTICLES_DEM_PERIODIC) on the GPU against the NumPy twins, on fresh
random states crowded at the periodic faces, outputs poisoned first."""
import numpy as np
import pytest
from helpers.dem_twin import assert_collide_matches, sorted_dem_state

pytestmark = pytest.mark.gpu

cp = pytest.importorskip("cupy")

from particles.backends.cuda import CudaBackend  # noqa: E402
from particles.backends.reference import ReferenceBackend  # noqa: E402
from particles.params import Float3, SimParams  # noqa: E402
from particles.scene import parse_scene  # noqa: E402

FLAGS = {"PARTICLES_COLLIDER": 0, "PARTICLES_SPH": 0, "PARTICLES_DEM_PERIODIC": 1}
NUM_CELLS = 64 ** 3
PERIODS = [(2.0, 2.0, 2.0), (2.0, 0.0, 2.0), (0.0, 2.0, 0.0)]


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
    assert_collide_matches(gpu, ref, sorted_dem_state(ref, pos, vel, NUM_CELLS), NUM_CELLS)


@pytest.mark.parametrize("periods", PERIODS)
def test_the_collider_across_the_faces_agrees_with_the_twin(rng, periods):
    """The collider built in, its centre near a periodic face: its image reaches the
    particles crowded at the opposite face, as in the twin."""
    n = 100_000
    flags = dict(FLAGS, PARTICLES_COLLIDER=1)
    p = SimParams.defaults(n, (64, 64, 64))
    p.sphPeriodX, p.sphPeriodY, p.sphPeriodZ = periods
    p.spring, p.damping, p.shear = rng.uniform(0.2, 1), rng.uniform(0, 0.1), rng.uniform(0, 0.1)
    face = [-1.0 + 0.02 if P > 0 else 0.0 for P in periods]
    p.colliderPos, p.colliderRadius = Float3(*face), 0.3
    ref, gpu = ReferenceBackend(flags), CudaBackend(flags)
    ref.set_parameters(p)
    gpu.set_parameters(p)
    pos, vel = _state(rng, n, periods)
    assert_collide_matches(gpu, ref, sorted_dem_state(ref, pos, vel, NUM_CELLS), NUM_CELLS)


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
