"""The laminar viscous term (Lo & Shao 2002, as DualSPHysics) on the reference backend:
a pair against the formula, the model flag and the scene key, and the viscous time step."""
from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.sph_states import hydrostatic_text

from particles import scene as scene_mod
from particles.backends.reference import ReferenceBackend
from particles.models import sph
from particles.scene import cases


def _pair_forces(nu: float, flag: int, r: float = 0.03):
    scene = sph.SPHScene(name="pair", dim=2, dx=0.02, wall_layers=0,
                         tank_size=(0.0, 0.0, 0.0), sound_speed=20.0, visc_alpha=0.0,
                         delta_sph=0.0, gravity=0.0, laminar_nu=nu)
    pos = np.array([[0.0, 0.0, 0.0, 1.0], [r, 0.0, 0.0, 1.0]], dtype=np.float32)
    vel = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, -0.5, 0.0, 0.0]], dtype=np.float32)
    rho = np.array([1000.0, 1000.0], dtype=np.float32)   # p = 0: only the viscous term acts
    mass = np.array([0.4, 0.4], dtype=np.float32)
    ptype = np.zeros(2, dtype=np.uint32)
    origin, cell, sides = sph.grid_for(scene, pos)
    ref = ReferenceBackend({"PARTICLES_SPH_LAMINAR": flag})
    ref.set_parameters(sph.sim_params(scene, 2, origin, cell, sides))
    nc = sides[0] * sides[1] * sides[2]
    h, idx = np.empty(2, np.uint32), np.empty(2, np.uint32)
    ref.calc_hash(h, idx, pos, 2)
    h, idx = ref.sort_particles(h, idx, 2)
    cs, ce = np.full(nc, 0xFFFFFFFF, np.uint32), np.zeros(nc, np.uint32)
    spos, svel = np.empty_like(pos), np.empty_like(vel)
    ref.reorder_data_and_find_cell_start(cs, ce, spos, svel, h, idx, pos, vel, 2, nc)
    srho, smass, stype = np.empty_like(rho), np.empty_like(mass), np.empty_like(ptype)
    spress = np.empty_like(rho)
    ref.sph_reorder(srho, smass, stype, spress, idx, rho, mass, ptype, 2)
    acc, drho = np.zeros((2, 4), np.float32), np.zeros(2, np.float32)
    ref.sph_forces(acc, drho, spos, svel, srho, ref.sph_pressure(srho), smass, stype, idx, cs, ce,
                   2)
    return scene, ref, acc


def test_a_pair_against_the_formula():
    nu, r = 1e-3, 0.03
    scene, ref, acc = _pair_forces(nu, 1, r)
    F = float(ref.sph_f(np.array([r], np.float32))[0])   # W'(r) / r < 0
    eta2 = 0.01 * scene.h ** 2
    # 4 nu r.gradW / ((rho_i+rho_j)(r^2+eta^2))
    lam = 4 * nu * F * r * r / (2000.0 * (r * r + eta2))
    dv = 1.5                                             # v_0 - v_1 along y
    np.testing.assert_allclose(acc[0, :3], [0.0, 0.4 * lam * dv, 0.0], rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(acc[1, :3], [0.0, -0.4 * lam * dv, 0.0], rtol=1e-5, atol=1e-9)
    assert acc[0, 1] < 0 < acc[1, 1]                     # it brakes the relative motion


def test_without_the_flag_there_is_no_term():
    _, _, acc = _pair_forces(1e-3, 0)
    np.testing.assert_array_equal(acc[:, :3], 0.0)


def test_laminar_viscosity_is_a_scene_key_and_a_model_flag():
    text = hydrostatic_text('laminar_viscosity = 1e-6')
    sc = scene_mod.parse_scene(text, "laminar.toml")
    assert sc.sph.laminar_nu == 1e-6
    assert sc.model_flags()["PARTICLES_SPH_LAMINAR"] == 1
    assert scene_mod.load_scene("hydrostatic").model_flags()["PARTICLES_SPH_LAMINAR"] == 0
    with pytest.raises(scene_mod.SceneError, match="laminar_viscosity"):
        scene_mod.parse_scene(text.replace("1e-6", "-1.0"), "bad.toml")
    with pytest.raises(ValueError, match="PARTICLES_SPH_LAMINAR=0 but the scene uses"):
        sph.SPHSystem(sc.sph, "numpy", defines=dict(sc.model_flags(), PARTICLES_SPH_LAMINAR=0))


def test_the_viscous_time_step_limit():
    s = cases.hydrostatic(10).replace(laminar_nu=5.0)     # a syrup: 0.125 h^2 / nu rules
    assert s.stable_dt() == pytest.approx(0.125 * s.h ** 2 / 5.0)
    system = sph.SPHSystem(s, backend="numpy")
    assert system.step() <= 0.125 * s.h ** 2 / 5.0 * (1 + 1e-12)
    assert cases.hydrostatic(10).viscous_dt() == math.inf
    # Lucy's h is its support: the limit takes half of it, as for a support of 2h
    lucy = s.replace(kernel="lucy", h_factor=2.0 * s.h_factor)
    assert lucy.support == s.support and lucy.viscous_dt() == pytest.approx(s.viscous_dt())


def test_a_lucy_poiseuille_at_the_viscous_limit_stays_near_the_exact_profile():
    """At 0.125 h^2 / nu with Lucy's own h (four times the limit) this run's profile stood
    17 times the exact one; at the limit of its support's half it is within 2 %."""
    from particles import validation
    r = validation.validate_exact("poiseuille", 16, backend="numpy", samples=2,
                                  changes={"kernel": "lucy", "h_factor": 4.0})
    assert r["errors"]["l2_steady"] < 0.02 and r["errors"]["l2_transient_max"] < 0.02
