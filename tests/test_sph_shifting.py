"""Particle shifting (SPHScene.shifting, PARTICLES_SPH_SHIFTING) on the reference: the
concentration gradient against a direct sum over every pair, the shift and its wrap, a
perfect lattice left in place, and the scene key. (The kernels against this twin:
tests/gpu/test_sph_periodic_axes_gpu.py.)"""
from __future__ import annotations

import re

import numpy as np
import pytest
from helpers.sph_states import periodic_xy_state

from particles import validation
from particles.backends.reference import ReferenceBackend
from particles.backends.sph_clock import CLOCK_DT, StepRecord
from particles.models import sph
from particles.scene import SceneError, builtin_text, parse_scene


def _flagged_ref(st, flag: str):
    ref = ReferenceBackend(dict(st["flags"], **{flag: 1}))
    ref.set_parameters(st["params"])
    return ref


def _shifting_ref(st):
    return _flagged_ref(st, "PARTICLES_SPH_SHIFTING")


def _transport_ref(st):
    return _flagged_ref(st, "PARTICLES_SPH_TRANSPORT")


def _shift_gradient(ref, st):
    """sphShiftGradD's twin on the state, into a NaN-poisoned array."""
    n = st["n"]
    grad = np.full((n, 4), np.nan, np.float32)
    ref.sph_shift_grad(grad, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                       st["sorted_type"], st["index"], st["cell_start"], st["cell_end"], n)
    return grad


def _pair_geometry(ref, st):
    """(d_ij by the minimum image (n, n, 2), F(r_ij) with r = inf on the diagonal), float64."""
    pos = st["pos"][:, :2].astype(np.float64)
    d = pos[:, None, :] - pos[None, :, :]
    d -= st["period"] * np.rint(d / st["period"])
    r = np.hypot(d[..., 0], d[..., 1])
    np.fill_diagonal(r, np.inf)
    return d, ref.sph_f(r.astype(np.float32).ravel()).reshape(r.shape).astype(np.float64)


def test_the_concentration_gradient_is_the_sum_over_every_pair():
    st = periodic_xy_state("wendland", 2, n=600, seed=11)
    ref = _shifting_ref(st)
    grad = _shift_gradient(ref, st)
    d, F = _pair_geometry(ref, st)
    vol = (st["mass"] / st["rho"]).astype(np.float64)
    direct = np.einsum("ij,ijk->ik", F * vol[None, :], d)
    fluid = st["ptype"] == 0
    scale = np.abs(direct[fluid]).max()
    np.testing.assert_allclose(grad[fluid, :2], direct[fluid], atol=2e-5 * scale)
    assert not grad[~fluid].any()


def test_the_shift_moves_fluid_down_the_gradient_and_wraps():
    st = periodic_xy_state("wendland", 2, n=400, seed=12)
    ref, n = _shifting_ref(st), st["n"]
    rng = np.random.default_rng(13)
    grad = np.zeros((n, 4), np.float32)
    grad[:, :2] = rng.normal(size=(n, 2)) * 50.0
    clock = StepRecord(np).clock.copy()
    clock[CLOCK_DT] = 0.01
    pos = st["pos"].copy()
    ref.sph_shift(pos, st["vel"], grad, st["ptype"], clock, 0.02, n)
    fluid = st["ptype"] == 0
    speed = np.linalg.norm(st["vel"][:, :3].astype(np.float64), axis=1)
    want = st["pos"][:, :2] - (0.02 * speed * 0.01)[:, None] * grad[:, :2]
    want = np.mod(want, st["period"])
    np.testing.assert_allclose(pos[fluid, :2], want[fluid], atol=1e-5)
    np.testing.assert_array_equal(pos[~fluid], st["pos"][~fluid])
    clock[CLOCK_DT] = 0.0
    again = st["pos"].copy()
    ref.sph_shift(again, st["vel"], grad, st["ptype"], clock, 0.02, n)
    np.testing.assert_array_equal(again, st["pos"])  # a failed step moves nothing


def test_a_perfect_lattice_in_uniform_flow_is_not_shifted():
    scene = sph.SPHScene(name="box", dim=2, dx=1.0 / 16, fluid_size=(1.0, 1.0, 0.0),
                         tank_size=(0.0, 0.0, 0.0), wall_layers=0, h_factor=1.3,
                         sound_speed=10.0, visc_alpha=0.0, gravity=0.0, laminar_nu=0.01,
                         case="taylor-green", periodic=("x", "y"), flow_speed=0.0,
                         shifting=2.0)
    s = sph.SPHSystem(scene, backend="numpy")
    assert s.flags["PARTICLES_SPH_SHIFTING"] == 1
    vel = s.particles.vel.copy()
    vel[:, 0] = 2.0
    s.vel[...] = vel
    start = s.host_state()["pos"][:, 0].astype(np.float64)  # a copy (host_state's)
    for _ in range(10):
        s.step()
    x = s.host_state()["pos"][:, 0].astype(np.float64)
    moved = np.mod(start + 2.0 * s.time, 1.0)
    gap = np.abs(x - moved)
    assert np.minimum(gap, 1.0 - gap).max() < 1e-4


def test_the_scene_key():
    text = re.sub(r"(?m)^transport_pressure.*$", "", builtin_text("taylor-green"))
    text = text.replace('kernel = "wendland"', 'kernel = "wendland"\nshifting = 2.0')
    assert parse_scene(text).sph.shifting == 2.0
    with pytest.raises(SceneError, match="shifting"):
        parse_scene(text.replace("shifting = 2.0", "shifting = -1.0"))


def test_the_transport_gradient_is_adamis_sum_over_every_pair():
    """PARTICLES_SPH_TRANSPORT: sum_j ((V_i^2 + V_j^2) / m_i) grad_i W_ij, by a direct sum."""
    st = periodic_xy_state("wendland", 2, n=600, seed=21)
    ref = _transport_ref(st)
    grad = _shift_gradient(ref, st)
    d, F = _pair_geometry(ref, st)
    m = st["mass"].astype(np.float64)
    vol = m / st["rho"].astype(np.float64)
    weight = (vol[:, None] ** 2 + vol[None, :] ** 2) / m[:, None]
    direct = np.einsum("ij,ijk->ik", F * weight, d)
    fluid = st["ptype"] == 0
    scale = np.abs(direct[fluid]).max()
    np.testing.assert_allclose(grad[fluid, :2], direct[fluid], atol=2e-5 * scale)
    assert not grad[~fluid].any()


def test_the_transport_shift_is_dt2_pb_over_2_at_any_speed():
    st = periodic_xy_state("wendland", 2, n=400, seed=22)
    ref, n = _transport_ref(st), st["n"]
    rng = np.random.default_rng(23)
    grad = np.zeros((n, 4), np.float32)
    grad[:, :2] = rng.normal(size=(n, 2)) * 1e-6
    clock = StepRecord(np).clock.copy()
    clock[CLOCK_DT] = 0.01
    vel = st["vel"].copy()
    vel[::2] = 0.0  # particles at rest move as far: the shift does not read the speed
    pos = st["pos"].copy()
    ref.sph_shift(pos, vel, grad, st["ptype"], clock, 5e4, n)
    fluid = st["ptype"] == 0
    want = np.mod(st["pos"][:, :2] - 5e4 * 0.01 ** 2 * grad[:, :2], st["period"])
    np.testing.assert_allclose(pos[fluid, :2], want[fluid], atol=1e-5)
    assert np.abs(pos[fluid, :2] - st["pos"][fluid, :2]).max() > 1e-4
    np.testing.assert_array_equal(pos[~fluid], st["pos"][~fluid])


def test_the_velocity_gradient_is_the_sum_over_fluid_pairs_and_exact_for_linear_flow():
    st = periodic_xy_state("wendland", 2, n=600, seed=24)
    ref, n = _transport_ref(st), st["n"]
    gv = np.full((3, n, 4), np.nan, np.float32)
    ref.sph_vel_grad(gv, st["sorted_pos"], st["sorted_vel"], st["sorted_mass"],
                     st["sorted_rho"], st["sorted_type"], st["index"], st["cell_start"],
                     st["cell_end"], n)
    pos = st["pos"][:, :2].astype(np.float64)
    vel = st["vel"][:, :3].astype(np.float64)
    d = pos[:, None, :] - pos[None, :, :]
    d -= st["period"] * np.rint(d / st["period"])
    r = np.hypot(d[..., 0], d[..., 1])
    np.fill_diagonal(r, np.inf)
    fluid = st["ptype"] == 0
    F = ref.sph_f(r.astype(np.float32).ravel()).reshape(r.shape).astype(np.float64)
    F[:, ~fluid] = 0.0  # walls are left out
    vol = (st["mass"] / st["rho"]).astype(np.float64)
    dv = vel[None, :, :] - vel[:, None, :]
    direct = np.einsum("ij,ijk,ijl->kil", F * vol[None, :], dv, d)  # [k, i, l]: dv_k / dx_l
    scale = np.abs(direct[:, fluid]).max()
    np.testing.assert_allclose(gv[:, fluid, :2], direct[:, fluid], atol=2e-5 * scale)
    assert not gv[:, ~fluid].any()
    # a shear u = y on a square lattice, away from the seam: du/dy = 1 times the lattice's
    # own sum -sum_j V_j y_ij^2 F (0.974 for Wendland at h = 1.3 dx), the rest 0
    scene = sph.SPHScene(name="box", dim=2, dx=1.0 / 16, fluid_size=(1.0, 1.0, 0.0),
                         tank_size=(0.0, 0.0, 0.0), wall_layers=0, h_factor=1.3,
                         sound_speed=10.0, visc_alpha=0.0, gravity=0.0, laminar_nu=0.01,
                         case="taylor-green", periodic=("x", "y"), flow_speed=0.0,
                         transport_pressure=1e5)
    s = sph.SPHSystem(scene, backend="numpy")
    vel = s.particles.vel.copy()
    vel[:, 0] = s.particles.pos[:, 1]
    s.vel[...] = vel
    s.neighbours(s.pos, s.vel, s.rho)
    s._shift_gradient()
    y = s.particles.pos[:, 1]
    inner = (y > 0.25) & (y < 0.75)
    np.testing.assert_allclose(s.grad_v[0][inner, 1], 0.974, rtol=1e-3)
    assert np.abs(s.grad_v[0][inner, 0]).max() < 1e-3
    assert np.abs(s.grad_v[1][inner, :3]).max() < 1e-3


def test_the_velocity_is_carried_by_the_taylor_series_of_the_shift():
    st = periodic_xy_state("wendland", 2, n=400, seed=25)
    ref, n = _transport_ref(st), st["n"]
    rng = np.random.default_rng(26)
    grad = np.zeros((n, 4), np.float32)
    grad[:, :2] = rng.normal(size=(n, 2)) * 1e-6
    gv = np.zeros((3, n, 4), np.float32)
    gv[:, :, :3] = rng.normal(size=(3, n, 3))
    clock = StepRecord(np).clock.copy()
    clock[CLOCK_DT] = 0.01
    vel = st["vel"].copy()
    ref.sph_shift_vel(vel, gv, grad, st["ptype"], clock, 5e4, n)
    dr = -5e4 * 0.01 ** 2 * grad[:, :3].astype(np.float64)
    want = st["vel"][:, :3] + np.einsum("kil,il->ik", gv[:, :, :3].astype(np.float64), dr)
    fluid = st["ptype"] == 0
    np.testing.assert_allclose(vel[fluid, :3], want[fluid], rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(vel[~fluid], st["vel"][~fluid])
    np.testing.assert_array_equal(vel[:, 3], st["vel"][:, 3])
    clock[CLOCK_DT] = 0.0
    again = st["vel"].copy()
    ref.sph_shift_vel(again, gv, grad, st["ptype"], clock, 5e4, n)
    np.testing.assert_array_equal(again, st["vel"])


def test_the_transport_shift_keeps_taylor_green_near_its_solution():
    """On the lattice of h = 1.3 dx the plain scheme's error grows about e^{37 t}
    (docs/SPH.md); with the background-pressure shift it stays bounded (16 per side, the
    plain run off without the shift)."""
    plain = validation.validate_exact("taylor-green", 16, backend="numpy", samples=1,
                                      changes={"t_end": 0.15, "transport_pressure": 0.0,
                                               "h_factor": 1.3})
    shifted = validation.validate_exact("taylor-green", 16, backend="numpy", samples=1,
                                        changes={"t_end": 0.15, "transport_pressure": 1.2e6,
                                                 "h_factor": 1.3})
    assert plain["errors"]["l2_velocity"] > 0.25
    assert shifted["errors"]["l2_velocity"] < 0.08
    assert shifted["errors"]["max_speed_decay"] < 0.05


def test_the_transport_scene_key_and_its_flag():
    text = re.sub(r"(?m)^transport_pressure.*$", "", builtin_text("taylor-green"))
    key = "transport_pressure = 2.0e6"
    scene = parse_scene(text.replace('kernel = "wendland"', f'kernel = "wendland"\n{key}'))
    assert scene.sph.transport_pressure == 2e6
    assert sph.model_flags(scene.sph)["PARTICLES_SPH_TRANSPORT"] == 1
    assert sph.model_flags(scene.sph.replace(transport_pressure=0.0))[
        "PARTICLES_SPH_TRANSPORT"] == 0
    with pytest.raises(SceneError, match="transport_pressure"):
        parse_scene(text.replace('kernel = "wendland"',
                                 'kernel = "wendland"\ntransport_pressure = -1.0'))
    with pytest.raises(SceneError, match="one of them"):
        parse_scene(text.replace('kernel = "wendland"',
                                 f'kernel = "wendland"\n{key}\nshifting = 2.0'))
