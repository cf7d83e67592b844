"""SPH's stencil 2 on the GPU (PARTICLES_SPH_STENCIL=2: cells of half the support, the 125
(25 in 2D) cells around) against the NumPy twin on fresh random states, every output poisoned
first: densities, wall pressures and mirrored velocities, forces, the shift's gradients; the
validations in fast mode with stencil 2 against exact mode's errors; its step allocates
nothing."""
from __future__ import annotations

import os

import numpy as np
import pytest
from helpers import sph_twin as twin
from helpers.allocations import assert_allocates_nothing
from helpers.sph_states import periodic_xy_state, random_state

from particles.backends import cuda_status

usable, reason = cuda_status()
pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not usable, reason=f"no GPU: {reason}")]

if usable:
    import cupy as cp

    from particles.backends.cuda import CudaBackend

from particles import validation  # noqa: E402
from particles.scene import load_scene  # noqa: E402

SEED = int(os.environ.get("SPH_TEST_SEED", np.random.SeedSequence().entropy % 2 ** 31))
STATES = [("wendland 3D", random_state, {"kernel": "wendland", "dim": 3, "n": 20000}),
          ("cubic 2D", random_state, {"kernel": "cubic", "dim": 2, "n": 4000}),
          ("lucy 3D", random_state, {"kernel": "lucy", "dim": 3, "eos": "linear", "n": 8000}),
          ("z-periodic slab", random_state, {"periodic": True, "n": 8000}),
          ("x-y periodic 3D", periodic_xy_state, {"kernel": "cubic", "dim": 3, "n": 5000,
                                                  "moving_walls": True})]


@pytest.mark.parametrize("make, kw", [(m, k) for _, m, k in STATES],
                         ids=[name for name, _, _ in STATES])
def test_stencil_2_kernels_match_the_twin(make, kw):
    print(f"random state: SPH_TEST_SEED={SEED}")
    st = make(seed=SEED, stencil=2, **kw)
    flags = dict(st["flags"], PARTICLES_SPH_TRANSPORT=1)  # sphShiftGradD, sphVelGradD too
    ref, n = st["ref"], st["n"]
    assert ref.flags["PARTICLES_SPH_STENCIL"] == 2
    gpu = CudaBackend(flags)
    gpu.set_parameters(st["params"])
    d = twin.on_device(st)
    twin.assert_density_close(gpu, ref, st, d)
    p, r, v = twin.wall_pressure_on_both(gpu, ref, st, d)
    twin.assert_wall_pressure_close(d, p, r, v, vel_floor=1e-30)
    ga, gd, ra, rdr = twin.forces_on_both(gpu, ref, st, d, walls=(p, r, v))
    twin.assert_forces_close(ga, gd, ra, rdr)
    np.testing.assert_allclose(ga[:, 3], ra[:, 3], rtol=1e-4, atol=1e-5 * ra[:, 3].max())
    # the transport shift's gradients through the same loop (the twin's flags: + transport)
    from particles.backends.reference import ReferenceBackend
    tref = ReferenceBackend(flags)
    tref.set_parameters(st["params"])
    cells = (d["sorted_type"], d["index"], d["cell_start"], d["cell_end"])
    grad = twin.nan((4, n, 4))
    sorted_rho, sorted_vel = cp.asarray(st["sorted_rho"]), cp.asarray(st["sorted_vel"])
    gpu.sph_shift_grad(grad[0], d["sorted_pos"], d["sorted_mass"], sorted_rho, *cells, n)
    gpu.sph_vel_grad(grad[1:], d["sorted_pos"], sorted_vel, d["sorted_mass"], sorted_rho,
                     *cells, n)
    want = np.full((4, n, 4), np.nan, np.float32)
    hcells = (st["sorted_type"], st["index"], st["cell_start"], st["cell_end"])
    tref.sph_shift_grad(want[0], st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                        *hcells, n)
    tref.sph_vel_grad(want[1:], st["sorted_pos"], st["sorted_vel"], st["sorted_mass"],
                      st["sorted_rho"], *hcells, n)
    got = cp.asnumpy(grad)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5 * np.abs(want).max())


@pytest.mark.parametrize("run, resolution, key", [
    (validation.validate_hydrostatic, 20, "worst_layer_error_Pa"),
    (validation.validate_dambreak, 20, "worst_rel_error")], ids=["hydrostatic", "dambreak"])
def test_sph_validation_errors_with_stencil_2_within_1pct_of_exact(run, resolution, key):
    exact = run(resolution, backend="cuda")
    fast = run(resolution, backend="cuda", fast=True, stencil=2)
    print(key, exact[key], fast[key])
    assert fast["stencil"] == 2 and fast["passed"] == exact["passed"]
    assert abs(fast[key] - exact[key]) <= 0.01 * exact[key]


def test_the_sph_step_with_stencil_2_allocates_nothing():
    system = load_scene("dambreak").with_grid_mode("fast").create_model("cuda", stencil=2)
    assert system.flags["PARTICLES_SPH_STENCIL"] == 2
    system.advance(3)
    system.synchronize()
    assert_allocates_nothing(lambda: (system.advance(20), system.synchronize()))
