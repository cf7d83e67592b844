"""Periodic x and y and moving walls on the GPU against the NumPy twins (fresh random
states, every output poisoned first): densities, wall pressures and mirrored velocities,
forces, the integrators' wrap on x and y, and a short Taylor-Green run on both backends."""
from __future__ import annotations

import os

import numpy as np
import pytest

from particles.backends import cuda_status

usable, reason = cuda_status()
pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not usable, reason=f"no GPU: {reason}")]

if usable:
    import cupy as cp

    from particles.backends.cuda import CudaBackend

from helpers import sph_twin as twin  # noqa: E402
from helpers.sph_states import periodic_xy_state  # noqa: E402

from particles.backends.sph_clock import CLOCK_DT, CLOCK_EULER, StepRecord  # noqa: E402

_nan, _up = twin.nan, twin.upload
SEED = int(os.environ.get("SPH_TEST_SEED", np.random.SeedSequence().entropy % 2 ** 31))


def _state(kernel, dim, moving, offset):
    print(f"random periodic state: SPH_TEST_SEED={SEED} (offset {offset})")
    st = periodic_xy_state(kernel, dim, n=1500 if dim == 2 else 5000, seed=SEED + offset,
                           moving_walls=moving)
    return st, CudaBackend(st["flags"])


def _clock(dt, euler=False):
    clock = StepRecord(np).clock.copy()
    clock[CLOCK_DT], clock[CLOCK_EULER] = dt, float(euler)
    return clock


@pytest.mark.parametrize("kernel,dim", [("wendland", 2), ("cubic", 3), ("lucy", 2)])
@pytest.mark.parametrize("moving", [False, True])
def test_periodic_xy_kernels_match_the_twin(kernel, dim, moving):
    st, gpu = _state(kernel, dim, moving, 3 * dim + int(moving))
    ref = st["ref"]
    gpu.set_parameters(st["params"])
    d = twin.on_device(st)
    twin.assert_density_close(gpu, ref, st, d)
    p, r, v = twin.wall_pressure_on_both(gpu, ref, st, d)
    twin.assert_wall_pressure_close(d, p, r, v)
    twin.assert_forces_close(*twin.forces_on_both(gpu, ref, st, d, walls=(p, r, v)))

def test_the_integrators_wrap_x_and_y():
    st, gpu = _state("wendland", 2, False, 40)
    ref, n, dt = st["ref"], st["n"], 0.05
    gpu.set_parameters(st["params"])
    rng = np.random.default_rng(SEED + 41)
    acc = rng.normal(size=(n, 4)).astype(np.float32)
    drho = rng.normal(size=n).astype(np.float32)
    ph, vh, rh = cp.full((n, 4), np.nan, np.float32), cp.full((n, 4), np.nan, np.float32), _nan(n)
    gpu.sph_predictor(ph, vh, rh, _up(st["pos"]), _up(st["vel"]), _up(st["rho"]), _up(acc),
                      _up(drho), _up(st["ptype"]), _up(_clock(dt)), n)
    rph = np.full((n, 4), np.nan, np.float32)
    rvh, rrh = rph.copy(), np.full(n, np.nan, np.float32)
    ref.sph_predictor(rph, rvh, rrh, st["pos"], st["vel"], st["rho"], acc, drho, st["ptype"],
                      _clock(dt), n)
    np.testing.assert_allclose(cp.asnumpy(ph), rph, rtol=1e-6, atol=1e-7)
    fluid = st["ptype"] == 0
    unwrapped = st["pos"][fluid, :2] + np.float32(0.5 * dt) * st["vel"][fluid, :2]
    period = np.float32(st["period"])
    assert (((unwrapped < 0) | (unwrapped >= period)).sum(axis=0) > 0).all()  # both seams
    assert np.all((rph[:, :2] >= 0) & (rph[:, :2] <= period))
    pos, vel, rho = st["pos"].copy(), st["vel"].copy(), st["rho"].copy()
    gp, gv, gr = _up(pos), _up(vel), _up(rho)
    gpu.sph_corrector(gp, gv, gr, rh, _up(acc), _up(drho), _up(st["ptype"]), _up(_clock(dt)),
                      n)
    ref.sph_corrector(pos, vel, rho, rrh, acc, drho, st["ptype"], _clock(dt), n)
    np.testing.assert_allclose(cp.asnumpy(gp), pos, rtol=1e-6, atol=1e-7)


def test_taylor_green_short_run_matches_the_reference():
    """Twenty steps of the Taylor-Green scene on both backends stay close."""
    from particles.models import sph
    from particles.scene import cases
    out = {}
    for b in ("numpy", "cuda"):
        s = sph.SPHSystem(cases.taylor_green(16), backend=b)
        for _ in range(20):
            s.step()
        out[b] = s.host_state()
    np.testing.assert_allclose(out["cuda"]["pos"], out["numpy"]["pos"], atol=1e-5)
    np.testing.assert_allclose(out["cuda"]["vel"], out["numpy"]["vel"], atol=1e-4)


@pytest.mark.parametrize("shift", ["PARTICLES_SPH_SHIFTING", "PARTICLES_SPH_TRANSPORT"])
@pytest.mark.parametrize("kernel,dim", [("wendland", 2), ("cubic", 3)])
def test_particle_shifting_kernels_match_the_twin(kernel, dim, shift):
    """sphShiftGradD and sphShiftD (PARTICLES_SPH_SHIFTING, or the transport velocity's
    background-pressure form, PARTICLES_SPH_TRANSPORT) on poisoned outputs."""
    from particles.backends.reference import ReferenceBackend
    st, _ = _state(kernel, dim, False, 50 + dim)
    flags = dict(st["flags"], **{shift: 1})
    gpu, ref, n = CudaBackend(flags), ReferenceBackend(flags), st["n"]
    gpu.set_parameters(st["params"])
    ref.set_parameters(st["params"])
    d = twin.on_device(st)
    grad = cp.full((n, 4), np.nan, np.float32)
    gpu.sph_shift_grad(grad, d["sorted_pos"], d["sorted_mass"], d["sorted_rho"],
                       d["sorted_type"], d["index"], d["cell_start"], d["cell_end"], n)
    rgrad = np.full((n, 4), np.nan, np.float32)
    ref.sph_shift_grad(rgrad, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                       st["sorted_type"], st["index"], st["cell_start"], st["cell_end"], n)
    g = cp.asnumpy(grad)
    assert np.all(np.isfinite(g))
    scale = np.abs(rgrad[:, :3]).max()
    np.testing.assert_allclose(g, rgrad, rtol=1e-4, atol=1e-5 * scale)
    # the transport form's p_b / 2: a largest move of a tenth of h
    coef = 0.05 if shift == "PARTICLES_SPH_SHIFTING" else float(np.float32(
        0.1 * st["params"].sphH / (0.01 ** 2 * np.abs(rgrad[:, :3]).max())))
    pos = st["pos"].copy()
    gp = _up(pos)
    gpu.sph_shift(gp, _up(st["vel"]), _up(rgrad), _up(st["ptype"]), _up(_clock(0.01)), coef, n)
    ref.sph_shift(pos, st["vel"], rgrad, st["ptype"], _clock(0.01), coef, n)
    np.testing.assert_allclose(cp.asnumpy(gp), pos, rtol=1e-6, atol=1e-6)
    assert np.abs(pos - st["pos"]).max() > 0  # something moved
    if shift != "PARTICLES_SPH_TRANSPORT":
        return
    # the velocity gradient (sphVelGradD) and the velocity carried along (sphShiftVelD)
    gv = cp.full((3, n, 4), np.nan, np.float32)
    gpu.sph_vel_grad(gv, d["sorted_pos"], d["sorted_vel"], d["sorted_mass"], d["sorted_rho"],
                     d["sorted_type"], d["index"], d["cell_start"], d["cell_end"], n)
    rgv = np.full((3, n, 4), np.nan, np.float32)
    ref.sph_vel_grad(rgv, st["sorted_pos"], st["sorted_vel"], st["sorted_mass"],
                     st["sorted_rho"], st["sorted_type"], st["index"], st["cell_start"],
                     st["cell_end"], n)
    g = cp.asnumpy(gv)
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g, rgv, rtol=1e-4, atol=1e-5 * np.abs(rgv).max())
    vel = st["vel"].copy()
    gvel = _up(vel)
    gvel_nan = gvel.copy()
    gvel_nan[cp.asarray(st["ptype"] != 0)] = np.nan  # walls must be left as they are: poisoned
    gpu.sph_shift_vel(gvel_nan, _up(rgv), _up(rgrad), _up(st["ptype"]), _up(_clock(0.01)),
                      coef, n)
    ref.sph_shift_vel(vel, rgv, rgrad, st["ptype"], _clock(0.01), coef, n)
    out = cp.asnumpy(gvel_nan)
    fluid = st["ptype"] == 0
    np.testing.assert_allclose(out[fluid], vel[fluid], rtol=1e-6, atol=1e-6)
    assert np.all(np.isnan(out[~fluid]))
    assert np.abs(vel - st["vel"]).max() > 0  # the velocities were carried
