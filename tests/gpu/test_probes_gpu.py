"""The pressure probes on the GPU (models/sph/probes.py: the candidates found on the device,
the sums on the host) against the same probes of the NumPy reference on the same state."""
import numpy as np
import pytest

pytestmark = pytest.mark.gpu

cp = pytest.importorskip("cupy")

from particles.models.sph import SPHSystem  # noqa: E402
from particles.models.sph.probes import probe_pressures  # noqa: E402
from particles.scene import cases  # noqa: E402


def test_the_probes_on_the_gpu_are_the_references_on_the_same_state():
    """Lobovsky's dam break at H/dx 60 stepped on the GPU past the impact (T = 3.2): the probes
    on the wall and in the water read what the reference reads on the copied state, to the
    bit, and the wall is wet by then."""
    scene = cases.dambreak_lobovsky(60)
    gpu = SPHSystem(scene, backend="cuda")
    H = scene.fluid_height
    column = [(0.05, y, 0.0) for y in (0.02, 0.1)]
    at_rest = probe_pressures(gpu, column)
    weight = scene.rest_density * scene.gravity
    np.testing.assert_allclose(at_rest, [weight * (H - y) for _, y, _ in column], rtol=0.03)
    gpu.run(3.2 / np.sqrt(scene.gravity / H))
    ref = SPHSystem(scene, backend="numpy")
    ref.load(gpu.state())
    points = [p for _, p in scene.probes] + column
    got, want = probe_pressures(gpu, points), probe_pressures(ref, points)
    np.testing.assert_array_equal(got, want)
    assert got[0] > 0.1 * weight * H, "the water has reached P1"
    assert gpu.probe_values() == ref.probe_values()
