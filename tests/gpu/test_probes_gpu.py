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
    """Lobovsky's dam break at H/dx 60: in the column at rest the probes read rho g depth;
    stepped on the GPU to T = 1 (the water on its way), the probes in the collapsing column,
    in the tongue on the floor and on the far wall read what the reference reads on the
    copied state, to the bit."""
    scene = cases.dambreak_lobovsky(60)
    gpu = SPHSystem(scene, backend="cuda")
    H = scene.fluid_height
    column = [(0.05, y, 0.0) for y in (0.02, 0.1)]
    weight = scene.rest_density * scene.gravity
    np.testing.assert_allclose(probe_pressures(gpu, column),
                               [weight * (H - y) for _, y, _ in column], rtol=0.03)
    gpu.run(1.0 / np.sqrt(scene.gravity / H))
    ref = SPHSystem(scene, backend="numpy")
    ref.load(gpu.state())
    points = column + [(0.6, 0.01, 0.0), (0.7, 0.005, 0.0)] + [p for _, p in scene.probes]
    got, want = probe_pressures(gpu, points), probe_pressures(ref, points)
    np.testing.assert_array_equal(got, want)
    assert (got[:len(column)] > 0).all(), "the column is wet"
    assert gpu.probe_values() == ref.probe_values()
