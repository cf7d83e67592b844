"""The SPH solver at the edges (on both backends where a test reads ``backend``; larger
tanks on the GPU): time steps around the stable limit, speeds far above the sound speed,
positions outside the world, particles on cell faces and in one cell, large float32
coordinates, grids and cells that cannot work, a long settled run. The GPU's own cases
(against the reference, a 100 000-step run) are in tests/gpu/test_extremes_gpu.py."""
from __future__ import annotations

import numpy as np
import pytest
from helpers.extreme_cases import (
    brute_density,
    fluid_index,
    lattice_state,
    run_at_dt_multiple,
    run_with_state,
    settled_tank,
)

from particles.models import sph
from particles.scene import cases

# (tank resolution, steps) per backend: the GPU runs a larger tank for longer
SIZES = {"numpy": (6, 120), "cuda": (10, 400)}


@pytest.mark.parametrize("multiple", [0.5, 1.0])
def test_below_and_at_the_stable_step_the_tank_holds(backend, multiple):
    resolution, steps = SIZES[backend]
    verdict, speed = run_at_dt_multiple(backend, multiple, steps=steps, resolution=resolution)
    assert verdict == "stable" and speed < 0.1


@pytest.mark.parametrize("multiple", [2.0, 10.0])
def test_above_the_stable_step_a_run_stops_clearly_or_stays_finite(backend, multiple):
    resolution, steps = SIZES[backend]
    verdict, what = run_at_dt_multiple(backend, multiple, steps=steps, resolution=resolution)
    if multiple >= 10:
        assert verdict == "stopped"
    if verdict == "stopped":
        assert what.step >= 1 and what.index >= 0 and what.quantity
        assert f"step {what.step}" in str(what) and f"particle {what.index}" in str(what)


def test_a_fixed_step_above_the_limit_is_refused_up_front():
    scene = cases.hydrostatic(6)
    with pytest.raises(ValueError, match="above the stable limit") as info:
        sph.SPHSystem(scene.replace(fixed_dt=2 * scene.stable_dt()), "numpy")
    assert "allow_unstable_dt = true" in str(info.value)  # how a stability study runs it
    with pytest.raises(ValueError, match="allow_unstable_dt must be true or false"):
        sph.SPHSystem(scene.replace(allow_unstable_dt=1), "numpy")


def test_taylor_green_past_its_limit_runs_or_stops_with_step_particle_and_quantity():
    """The exact case's extremes: twice the stable dt still runs near its error (the CFL's
    0.2 keeps a margin), ten times stops at once with the record."""
    from particles import validation
    limit = validation.exact_scene("taylor-green", 16).stable_dt()

    def at(factor):
        return validation.validate_exact(
            "taylor-green", 16, backend="numpy", samples=1,
            changes={"fixed_dt": factor * limit, "allow_unstable_dt": True, "t_end": 0.25})
    assert at(2.0)["errors"]["l2_velocity"] < 0.1
    with pytest.raises(sph.SPHDivergence) as info, np.errstate(all="ignore"):
        at(10.0)  # the reference's overflow on the way is what the check then stops
    stop = info.value
    assert stop.step >= 1 and stop.index >= 0 and stop.quantity
    assert f"step {stop.step}" in str(stop) and f"particle {stop.index}" in str(stop)


@pytest.mark.parametrize("how", ["one", "all"])
def test_speeds_of_1000_sound_speeds_stop_clearly_or_stay_finite(backend, how):
    def change(system):
        c = 1000.0 * system.scene.c0
        fluid = system.particles.ptype == sph.FLUID
        rows = [fluid_index(system)] if how == "one" else np.nonzero(fluid)[0]
        rows = system.backend.xp.asarray(np.asarray(rows, dtype=np.int64))
        system.vel[rows, 0] = c
        system.vel[rows, 1] = -c
    stop = run_with_state(backend, change, steps=40, resolution=SIZES[backend][0])
    if how == "all":
        assert stop is not None
    if stop is not None:
        assert stop.quantity in ("density", "position", "velocity",
                                 "position (outside the domain)", "acceleration")
        assert f"step {stop.step}" in str(stop)


@pytest.mark.parametrize("where", [(1e30, 0.5, 0.0), (-1e30, -1e30, 0.0), (-3e38, -3e38, 0.0),
                                   (np.nan, 0.5, 0.0), (np.inf, -np.inf, 0.0),
                                   (50.0, 50.0, 0.0)])
def test_a_particle_outside_the_world_stops_the_run_with_its_index(backend, where):
    k = []

    def change(system):
        i = fluid_index(system, 3)
        k.append(i)
        system.pos[i, :3] = system.backend.xp.asarray(np.array(where, dtype=np.float32))
    stop = run_with_state(backend, change, steps=3, resolution=SIZES[backend][0])
    assert stop is not None and stop.index == k[0] and stop.step == 1
    assert stop.quantity.startswith("position") or stop.quantity == "density"


@pytest.mark.parametrize("kind", ["faces", "one cell"])
def test_neighbours_on_cell_faces_and_in_one_cell_are_all_found(kind):
    st = lattice_state(kind, n_side=8, dim=3)
    n = st["n"]
    dens, ksum = np.empty(n, np.float32), np.empty(n, np.float32)
    st["ref"].sph_density(dens, ksum, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                          st["index"], st["cell_start"], st["cell_end"], n)
    np.testing.assert_allclose(dens, brute_density(st), rtol=2e-5)
    acc, drho = np.empty((n, 4), np.float32), np.empty(n, np.float32)
    st["ref"].sph_forces(acc, drho, st["sorted_pos"], st["sorted_vel"], st["sorted_rho"],
                         st["sorted_press"], st["sorted_mass"], st["sorted_type"], st["index"],
                         st["cell_start"], st["cell_end"], n)
    assert np.isfinite(acc).all() and np.isfinite(drho).all()


def test_faces_state_really_sits_on_faces():
    st = lattice_state("faces", n_side=8, dim=3)
    rel = (st["pos"][:, :3].astype(np.float64) - st["origin"]) / st["cell"]
    on_face = np.isclose(rel, np.round(rel), atol=1e-6).any(axis=1)
    assert on_face.mean() > 0.8


@pytest.mark.parametrize("offset, rtol", [(100.0, 2e-3), (1e4, None)])
def test_large_float32_coordinates(offset, rtol):
    """Moved far from the origin, float32 differences of positions lose digits: at 100 m the
    density is still within 0.2 %; at 10 km it is only finite (documented, not fixed)."""
    here, far = lattice_state("random", 0.0, dim=2), lattice_state("random", offset, dim=2)
    out = []
    for st in (here, far):
        n = st["n"]
        d, k = np.empty(n, np.float32), np.empty(n, np.float32)
        st["ref"].sph_density(d, k, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                              st["index"], st["cell_start"], st["cell_end"], n)
        out.append(d)
    assert np.isfinite(out[1]).all()
    if rtol:
        np.testing.assert_allclose(out[1], out[0], rtol=rtol)


def test_grid_sides_and_cells_smaller_than_the_support_are_refused():
    scene = cases.hydrostatic(6)
    with pytest.raises(ValueError, match=r"cell size must be at least the kernel support "
                                         r"0\.5 m .*got 0\.25"):
        sph.sim_params(scene, 10, (0.0, 0.0, 0.0), 0.5 * scene.support, (16, 16, 1))
    with pytest.raises(ValueError, match=r"grid side y must be a power of two .* got 12"):
        sph.sim_params(scene, 10, (0.0, 0.0, 0.0), scene.support, (16, 12, 1))


def test_a_settled_small_tank_keeps_its_mass_and_density():
    r = settled_tank("numpy", 4, 800)
    assert r["finite"] and r["outside"] == 0
    assert r["mass_after"] == r["mass_before"]
    assert abs(r["density_drift"]) < 1e-3
    assert r["energy_growth_over_MgH"] < 0.01
