"""The Verlet integrator (Monaghan's, as DualSPHysics) on the reference backend: one step
against a hand-computed update, the corrective-step schedule, the scene key and model flag,
and a hydrostatic tank that stays at rest."""
from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.sph_states import hydrostatic_text

from particles import scene as scene_mod
from particles import validation
from particles.backends.reference import ReferenceBackend
from particles.backends.sph_clock import CLOCK_DT, CLOCK_EULER, StepRecord
from particles.models import sph
from particles.scene import cases


def _state():
    pos = np.array([[0.1, 0.2, 0.0, 1.0], [0.3, -0.4, 0.5, 1.0], [1.0, 1.0, 1.0, 1.0]],
                   dtype=np.float32)
    vel = np.array([[1.0, -2.0, 0.5, 0.0], [0.0, 0.25, -1.0, 0.0], [0.0, 0.0, 0.0, 0.0]],
                   dtype=np.float32)
    vel_m1 = np.array([[0.5, -1.0, 0.0, 0.0], [0.5, 0.5, -0.5, 0.0], [9.0, 9.0, 9.0, 0.0]],
                      dtype=np.float32)
    acc = np.array([[2.0, -9.8, 0.0, 0.0], [-4.0, 1.0, 3.0, 0.0], [7.0, 7.0, 7.0, 0.0]],
                   dtype=np.float32)
    rho = np.array([1001.0, 999.0, 1000.0], dtype=np.float32)
    rho_m1 = np.array([1000.5, 999.5, 1234.0], dtype=np.float32)
    drho = np.array([10.0, -20.0, 5.0], dtype=np.float32)
    ptype = np.array([sph.FLUID, sph.FLUID, sph.WALL], dtype=np.uint32)
    return pos, vel, rho, vel_m1, rho_m1, acc, drho, ptype


@pytest.mark.parametrize("euler", [False, True])
def test_a_verlet_step_against_the_hand_computed_update(euler):
    pos, vel, rho, vel_m1, rho_m1, acc, drho, ptype = _state()
    p0, v0, r0, vm0, rm0 = (a.astype(np.float64) for a in (pos, vel, rho, vel_m1, rho_m1))
    dt = 1e-3
    clock = StepRecord(np).clock
    clock[CLOCK_DT], clock[CLOCK_EULER] = dt, float(euler)
    ReferenceBackend().sph_verlet(pos, vel, rho, vel_m1, rho_m1, acc, drho, ptype, clock, 3)
    a, d = acc.astype(np.float64), drho.astype(np.float64)
    f = slice(0, 2)  # the fluid particles; the wall (index 2) is left alone
    np.testing.assert_allclose(pos[f, :3], p0[f, :3] + dt * v0[f, :3] + 0.5 * dt ** 2 * a[f, :3],
                               rtol=1e-6, atol=1e-7)
    if euler:   # the corrective step: v^{n+1} = v^n + dt a^n, rho^{n+1} = rho^n + dt drho^n
        v_new, r_new = v0[f, :3] + dt * a[f, :3], r0[f] + dt * d[f]
    else:       # v^{n+1} = v^{n-1} + 2 dt a^n, rho^{n+1} = rho^{n-1} + 2 dt drho^n
        v_new, r_new = vm0[f, :3] + 2 * dt * a[f, :3], rm0[f] + 2 * dt * d[f]
    np.testing.assert_allclose(vel[f, :3], v_new, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(rho[f], r_new, rtol=1e-7)
    np.testing.assert_array_equal(vel_m1[f], v0[f].astype(np.float32))  # v^n kept for the next
    np.testing.assert_array_equal(rho_m1[f], r0[f].astype(np.float32))
    pw, vw, rw, vmw, rmw, *_ = _state()
    for got, before in ((pos, pw), (vel, vw), (rho, rw), (vel_m1, vmw), (rho_m1, rmw)):
        np.testing.assert_array_equal(got[2], before[2])


def test_the_integrator_names():
    assert sph.INTEGRATORS == ("symplectic", "verlet")
    assert sph.SPHScene(name="x").integrator == "symplectic"  # the default
    with pytest.raises(ValueError, match="integrator must be one of"):
        sph.SPHSystem(cases.hydrostatic(10).replace(integrator="euler"), backend="numpy")


@pytest.mark.parametrize("verlet_steps, every", [(None, 30), (40, 40), (7, 7)])
def test_the_corrective_step_comes_first_and_every_n_s_steps(monkeypatch, verlet_steps, every):
    # the default N_s at delta 0.1, CFL 0.2 is 30: delta CFL N_s <= 0.6 (docs/SPH.md)
    scene = cases.hydrostatic(8).replace(integrator="verlet", verlet_steps=verlet_steps)
    assert scene.corrective_every == every
    s = sph.SPHSystem(scene, backend="numpy")
    seen = []
    real = s.backend.sph_verlet

    def spy(*args):
        seen.append(bool(args[8][CLOCK_EULER]))  # the clock sphTimeStepD just set
        real(*args)

    monkeypatch.setattr(s.backend, "sph_verlet", spy)
    for _ in range(every + 2):
        s.step()
    assert seen == [True] + [False] * (every - 1) + [True, False]


def test_the_default_n_s_follows_delta_and_cfl():
    base = cases.dambreak(10).replace(integrator="verlet")
    assert base.corrective_every == 30
    assert base.replace(cfl=0.4).corrective_every == 15
    assert base.replace(delta_sph=0.05).corrective_every == 40      # capped at DualSPHysics's
    assert base.replace(delta_sph=0.0).corrective_every == 40       # no diffusion term
    assert base.replace(density_mode="summation").corrective_every == 40
    with pytest.raises(ValueError, match="verlet_steps must be a whole number >= 1"):
        sph.SPHSystem(base.replace(verlet_steps=0), backend="numpy")


@pytest.mark.parametrize("cfl", [0.3, 0.5])
def test_verlet_runs_the_whole_dam_break_up_to_the_largest_cfl(cfl):
    """With the default N_s (20 at CFL 0.3, 12 at 0.5, the largest CFL allowed) the dam
    break runs to its end (T = 2.6)."""
    scene = cases.dambreak(10).replace(integrator="verlet", cfl=cfl)
    s = sph.SPHSystem(scene, backend="numpy")
    s.run(scene.t_end)
    assert s.time >= scene.t_end and scene.corrective_every == {0.3: 20, 0.5: 12}[cfl]


def test_verlet_at_cfl_0_25_runs_with_the_default_n_s_and_diverges_with_40():
    """Leapfrog grows the delta-SPH diffusion between corrective steps: at CFL 0.25 the
    dam break runs through with the default N_s (24) and stops, with the step and the
    particle, at N_s = 40 (delta CFL N_s = 1.0)."""
    scene = cases.dambreak(10).replace(integrator="verlet", cfl=0.25)
    t_run = 1.6 / math.sqrt(2 * 9.8 / scene.fluid_size[0])  # T = 1.6; N_s = 40 stops at T ~ 1.3
    assert scene.corrective_every == 24
    s = sph.SPHSystem(scene, backend="numpy")
    s.run(t_run)
    assert s.time >= t_run
    s40 = sph.SPHSystem(scene.replace(verlet_steps=40), backend="numpy")
    with pytest.raises(sph.SPHDivergence, match="density") as stop:
        s40.run(t_run)
    assert stop.value.step > 0 and stop.value.index >= 0


def test_verlet_is_a_scene_key_and_a_model_flag():
    text = hydrostatic_text('integrator = "verlet"')
    sc = scene_mod.parse_scene(text, "verlet.toml")
    assert sc.sph.integrator == "verlet"
    assert sc.model_flags()["PARTICLES_SPH_VERLET"] == 1
    assert scene_mod.load_scene("hydrostatic").model_flags()["PARTICLES_SPH_VERLET"] == 0
    with pytest.raises(scene_mod.SceneError,
                       match="integrator .* allowed: 'symplectic', 'verlet'"):
        scene_mod.parse_scene(text.replace('"verlet"', '"leapfrog"'), "bad.toml")
    with pytest.raises(ValueError, match="PARTICLES_SPH_VERLET=0 but the scene uses"):
        sph.SPHSystem(sc.sph, "numpy", defines=dict(sc.model_flags(), PARTICLES_SPH_VERLET=0))
    steps = scene_mod.parse_scene(text.replace('integrator = "verlet"',
                                               'integrator = "verlet"\nverlet_steps = 20'),
                                  "n.toml")
    assert steps.sph.verlet_steps == 20 and steps.sph.corrective_every == 20
    with pytest.raises(scene_mod.SceneError, match="verlet_steps"):
        scene_mod.parse_scene(text.replace('integrator = "verlet"',
                                           'integrator = "verlet"\nverlet_steps = 0'), "bad.toml")


def test_hydrostatic_tank_stays_at_rest_with_verlet():
    r = validation.validate_hydrostatic(10, backend="numpy", changes={"integrator": "verlet"})
    assert r["integrator"] == "verlet"
    assert r["checks"]["no_particle_left_the_tank"]
    assert r["worst_layer_error_over_rho0gH"] <= 0.02
    assert r["max_speed_over_sqrt_gH"] < 0.01


def test_a_verlet_run_restarts_bit_for_bit(tmp_path):
    from particles.runner import run_scene
    text = scene_mod.builtin_text("dambreak").replace(
        'kernel = "wendland"', 'kernel = "wendland"\nintegrator = "verlet"')
    sc = scene_mod.parse_scene(text, "dambreak-verlet.toml")
    straight = run_scene(sc, steps=12, out=tmp_path / "a", backend="numpy", every=4)
    first = run_scene(sc, steps=6, out=tmp_path / "b", backend="numpy", every=3)
    second = run_scene(sc, steps=12, out=tmp_path / "b", backend="numpy", every=4,
                       restart=first.checkpoint)
    with np.load(straight.checkpoint) as a, np.load(second.checkpoint) as b:
        for key in ("position", "velocity", "density", "velocity_prev", "density_prev"):
            np.testing.assert_array_equal(a[key].view(np.uint8), b[key].view(np.uint8),
                                          err_msg=key)


def test_verlet_takes_a_smaller_laminar_step_and_corrects_more_often():
    """Leapfrog grows the laminar term's diffusion too: Verlet takes 0.32 of the limit
    0.125 h^2 / nu and N_s with nu dt / h^2 N_s <= 0.2 (5 at that limit); a flow without
    a binding viscous limit keeps its N_s."""
    channel = cases.SCENES["poiseuille"](16)
    verlet = channel.replace(integrator="verlet")
    assert verlet.viscous_dt() == pytest.approx(0.32 * channel.viscous_dt())
    assert verlet.stable_dt() == verlet.viscous_dt() and verlet.corrective_every == 5
    assert cases.dambreak(10).replace(integrator="verlet").corrective_every == 30
    assert cases.dambreak(10).replace(integrator="verlet").viscous_dt() > 1.0


def test_a_verlet_poiseuille_runs_at_its_limit_and_diverges_at_the_symplectic_one(monkeypatch):
    """At 16 across Verlet reaches the steady profile at its own limit; at the symplectic
    scheme's (0.125 h^2 / nu), with N_s = 30, it stops with the step and the particle."""
    r = validation.validate_exact("poiseuille", 16, backend="numpy", samples=2,
                                  changes={"integrator": "verlet"})
    assert r["errors"]["l2_steady"] < 0.02 and r["errors"]["l2_transient_max"] < 0.02
    from particles.models.sph import scene as sph_scene
    monkeypatch.setattr(sph_scene, "VERLET_LAMINAR_FRACTION", 1.0)
    with pytest.raises(sph.SPHDivergence) as stop:
        validation.validate_exact("poiseuille", 16, backend="numpy", samples=2,
                                  changes={"integrator": "verlet", "verlet_steps": 30})
    assert stop.value.step > 0 and stop.value.index >= 0
