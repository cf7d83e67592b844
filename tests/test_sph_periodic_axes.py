"""Periodic x and y (SPHScene.periodic, PARTICLES_SPH_PERIODIC with sphPeriodX/Y) and moving
walls (PARTICLES_SPH_MOVING_WALLS) on the reference: the minimum image and the wrap on
each axis, invariance under a shift along x and y, the moving wall's mirror, the grid's
one cell for several periods, uniform flow kept exactly, and the refusals. (The kernels
against this twin: tests/gpu/test_sph_periodic_axes_gpu.py.)"""
from __future__ import annotations

import numpy as np
import pytest
from helpers.sph_states import periodic_xy_state, sorted_state

from particles.backends.reference import ReferenceBackend
from particles.models import sph


def _evaluate(ref: ReferenceBackend, st: dict) -> dict:
    """Density sums, wall pressures, then forces on poisoned outputs, in unsorted slots."""
    n, idx = st["n"], st["index"]
    dens, ksum = np.full(n, np.nan, np.float32), np.full(n, np.nan, np.float32)
    ref.sph_density(dens, ksum, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"], idx,
                    st["cell_start"], st["cell_end"], n)
    press, rho, vel = st["sorted_press"].copy(), st["sorted_rho"].copy(), st["sorted_vel"].copy()
    wall = st["sorted_type"] == sph.WALL
    press[wall] = np.nan
    rho[wall] = np.nan
    ref.sph_wall_pressure(press, rho, vel, st["sorted_pos"], st["sorted_type"],
                          st["cell_start"], st["cell_end"], n)
    acc, drho = np.full((n, 4), np.nan, np.float32), np.full(n, np.nan, np.float32)
    ref.sph_forces(acc, drho, st["sorted_pos"], vel, rho, press, st["sorted_mass"],
                   st["sorted_type"], idx, st["cell_start"], st["cell_end"], n)
    wall_vel = np.empty((n, 4), np.float32)
    wall_vel[idx] = vel
    out = {"density": dens, "kernel_sum": ksum, "acc": acc, "drho": drho,
           "wall_vel": wall_vel}
    for name, a in out.items():
        assert np.all(np.isfinite(a)), name
    return out


def test_the_reference_takes_x_and_y_to_their_minimum_images_and_wraps_them():
    ref = ReferenceBackend({"PARTICLES_SPH_PERIODIC": 1})
    ref.params.sphPeriodX, ref.params.sphPeriodY = 1.0, 0.5
    ref.params.worldOrigin.x, ref.params.worldOrigin.y = 0.0, 0.25
    d = np.array([[0.75, 0.3, 0.7], [-0.5, -0.2, -0.5], [0.2, 0.25, 3.0]], np.float32)
    out = ref.sph_rel_pos(d.copy())
    np.testing.assert_allclose(out[:, 0], [-0.25, -0.5, 0.2], atol=1e-7)  # rint(-0.5) = -0
    np.testing.assert_allclose(out[:, 1], [-0.2, -0.2, 0.25], atol=1e-7)
    np.testing.assert_array_equal(out[:, 2], d[:, 2])  # z is not periodic here
    pos = np.array([[1.25, 0.8, 9.0], [-0.25, 0.1, 9.0], [0.5, 0.25, 9.0]], np.float32)
    ref.sph_wrap(pos)
    np.testing.assert_allclose(pos, [[0.25, 0.3, 9.0], [0.75, 0.6, 9.0], [0.5, 0.25, 9.0]],
                               atol=1e-6)


@pytest.mark.parametrize("kernel,dim", [("wendland", 2), ("cubic", 3), ("lucy", 2)])
def test_a_shift_along_x_and_y_changes_nothing(kernel, dim):
    """Every particle moved by fractions of the periods (and wrapped): the same densities,
    wall velocities (moving walls), accelerations and drho/dt, to float32 round-off."""
    st = periodic_xy_state(kernel, dim, n=1200 if dim == 2 else 2500, seed=31,
                           moving_walls=True)
    ref = st["ref"]
    base = _evaluate(ref, st)
    period = np.float32(st["period"])
    for fx, fy in ((0.37, 0.81), (0.5, 0.13)):
        pos = st["pos"].copy()
        pos[:, 0] += np.float32(fx) * period
        pos[:, 1] += np.float32(fy) * period
        moved3 = pos[:, :3].copy()
        ref.sph_wrap(moved3)
        pos[:, :3] = moved3
        assert np.all((pos[:, :2] >= 0) & (pos[:, :2] <= period))
        moved = _evaluate(ref, sorted_state(ref, st["sides"], pos, st["vel"], st["rho"],
                                            st["mass"], st["ptype"]))
        np.testing.assert_allclose(moved["density"], base["density"], rtol=1e-5)
        np.testing.assert_allclose(moved["kernel_sum"], base["kernel_sum"], rtol=1e-5)
        np.testing.assert_allclose(moved["wall_vel"], base["wall_vel"], rtol=1e-4,
                                   atol=1e-5 * np.abs(base["wall_vel"]).max())
        amag = np.linalg.norm(base["acc"][:, :3], axis=1)
        err = np.linalg.norm(moved["acc"][:, :3] - base["acc"][:, :3], axis=1)
        assert np.all(err <= 1e-4 * np.maximum(amag, 1e-2 * amag.max()))
        np.testing.assert_allclose(moved["drho"], base["drho"], rtol=1e-4,
                                   atol=1e-4 * np.abs(base["drho"]).max())


def test_a_moving_wall_mirrors_the_fluid_about_its_own_velocity():
    """With PARTICLES_SPH_MOVING_WALLS a wall's viscous velocity is 2 v_w - v~ (v~ the
    fluid's kernel average, the wall at rest's mirror being -v~); without it, -v~."""
    st = periodic_xy_state("wendland", 2, n=1200, seed=37, moving_walls=True)
    at_rest = ReferenceBackend(dict(st["flags"], PARTICLES_SPH_MOVING_WALLS=0))
    at_rest.set_parameters(st["params"])
    moving = _evaluate(st["ref"], st)["wall_vel"]
    still = _evaluate(at_rest, st)["wall_vel"]
    walls = (st["ptype"] == sph.WALL) & (np.abs(still[:, :3]).sum(axis=1) > 0)
    assert walls.sum() > 100
    own = st["vel"][walls, :3]
    np.testing.assert_allclose(moving[walls, :3], 2 * own + still[walls, :3], rtol=1e-6,
                               atol=1e-6)


def test_the_grid_spans_every_period_in_one_cell_size():
    cell, sides = sph.setup.periodic_cell((1.0, 0.5, 0.0), 0.1)
    assert cell == pytest.approx(0.125) and sides == {0: 8, 1: 4}
    with pytest.raises(ValueError, match="ratio of a power of two"):
        sph.setup.periodic_cell((1.0, 0.3, 0.0), 0.05)
    with pytest.raises(ValueError, match="power of two >= 4"):
        sph.setup.periodic_cell((0.3, 0.0, 0.0), 0.1)


def _periodic_scene(**changes):
    base = dict(name="box", dim=2, dx=1.0 / 16, fluid_size=(1.0, 1.0, 0.0),
                tank_size=(0.0, 0.0, 0.0), wall_layers=0, h_factor=1.3, sound_speed=10.0,
                visc_alpha=0.0, gravity=0.0, laminar_nu=0.01, case="taylor-green",
                periodic=("x", "y"), flow_speed=0.0)
    base.update(changes)
    return sph.SPHScene(**base)


@pytest.mark.parametrize("changes,match", [
    ({"periodic": ("x", "z")}, "distinct axes"),
    ({"periodic": ("x",)}, "periodic in"),
    ({"case": "tank", "periodic": ("x",)}, "belong to the exact cases"),
    ({"fluid_size": (0.3, 0.3, 0.0)}, "at least 4"),
    ({"fluid_size": (1.01, 1.0, 0.0)}, "whole number of spacings"),
    ({"case": "poiseuille", "periodic": ("x",)}, "no-slip walls"),
    ({"case": "ring"}, "case must be one of"),
    ({"wall_speed": 1.0}, "'couette' only"),
])
def test_bad_periodic_cases_are_refused(changes, match):
    with pytest.raises(ValueError, match=match):
        sph.check_scene(_periodic_scene(**changes))


def test_uniform_flow_through_the_periodic_box_stays_uniform():
    """Every particle at one velocity across both seams for 30 steps: velocities and
    densities unchanged to the bit, every position inside the box."""
    s = sph.SPHSystem(_periodic_scene(), backend="numpy")
    vel = s.particles.vel.copy()
    vel[:, 0], vel[:, 1] = 3.0, -1.5
    s.vel[...] = vel
    before = {k: v.copy() for k, v in s.host_state().items()}
    for _ in range(30):
        s.step()
    st = s.host_state()
    assert s.time * 3.0 > 2 * s.scene.dx  # particles crossed the seams
    np.testing.assert_array_equal(st["vel"][:, :2], vel[:, :2])
    np.testing.assert_array_equal(st["rho"], before["rho"])
    shift = np.array([3.0, -1.5]) * s.time
    moved = np.mod(before["pos"][:, :2].astype(np.float64) + shift, 1.0)
    gap = np.abs(st["pos"][:, :2] - moved)
    assert np.minimum(gap, 1.0 - gap).max() < 1e-4  # carried across both seams
    assert np.all((st["pos"][:, :2] >= 0) & (st["pos"][:, :2] <= 1.0))
