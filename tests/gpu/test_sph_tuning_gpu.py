"""Settings changed while an SPH scene runs, on the GPU with its captured step: the new
SimParams must reach the replayed graph and a new time step must recapture it, so that the
run stays with the NumPy reference retuned the same way."""
from __future__ import annotations

import numpy as np
import pytest

from particles.backends import cuda_status

usable, reason = cuda_status()
pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not usable, reason=f"no GPU: {reason}")]


def test_retuned_runs_match_the_reference():
    from particles.models.sph import SPHSystem
    from particles.scene import load_scene
    scene = load_scene("dambreak").sph.replace(dx=0.146 / 10)
    out = {}
    for backend in ("numpy", "cuda"):
        system = SPHSystem(scene, backend=backend)
        system.advance(10)  # the graph captured and replayed
        system.retune(gravity=15.0)  # constants only: the same graph replayed
        system.advance(10)
        note = system.retune(cfl=0.1, fixed_dt=10.0)  # the step's scalars: recaptured
        assert note is not None and "stable limit" in note
        system.advance(10)
        system.retune(fixed_dt=None, visc_alpha=0.3, delta_sph=0.05)
        system.advance(10)
        out[backend] = (system.host_state(), system.time, system.last_dt)
    (gpu, t_gpu, dt_gpu), (ref, t_ref, dt_ref) = out["cuda"], out["numpy"]
    assert t_gpu == pytest.approx(t_ref, rel=1e-5)
    assert dt_gpu == pytest.approx(dt_ref, rel=1e-4)
    np.testing.assert_allclose(gpu["pos"], ref["pos"], atol=1e-4)
    np.testing.assert_allclose(gpu["rho"], ref["rho"], rtol=1e-4)
