"""The dynamic SPH solver on the reference backend: small hydrostatic and dam-break cases,
refusals and divergence stops."""
from __future__ import annotations

import math

import numpy as np
import pytest

from particles import validation
from particles.models import sph
from particles.scene import cases


def test_hydrostatic_small():
    r = validation.validate_hydrostatic(20, backend="numpy")
    assert r["checks"]["no_particle_left_the_tank"]
    assert r["worst_layer_error_over_rho0gH"] <= 0.02
    assert r["max_speed_over_sqrt_gH"] < 0.01
    assert r["passed"]


def test_dambreak_small():
    r = validation.validate_dambreak(10, backend="numpy")
    assert [p["T"] for p in r["points"]] == [0.0, 0.381, 0.769, 1.153, 1.537, 1.935, 2.323]
    assert r["points"][0]["Z_sph"] == pytest.approx(1.0)
    assert r["worst_rel_error"] <= 0.10
    assert r["passed"]


def test_fixed_dt_above_the_limit_is_refused():
    scene = cases.hydrostatic(10)
    limit = scene.stable_dt()
    with pytest.raises(ValueError, match=r"above the stable limit") as info:
        sph.SPHSystem(scene.replace(fixed_dt=2 * limit), backend="numpy")
    assert f"{limit:.4g}" in str(info.value)
    s = sph.SPHSystem(scene.replace(fixed_dt=0.9 * limit), backend="numpy")
    assert s.step() == pytest.approx(0.9 * limit)


def test_variable_dt_respects_the_limits():
    s = sph.SPHSystem(cases.hydrostatic(10), backend="numpy")
    dt = s.step()
    sc = s.scene
    assert 0 < dt <= sc.cfl * sc.h / sc.c0 * (1 + 1e-9)
    assert dt <= sc.cfl * math.sqrt(sc.h / sc.gravity)


def test_density_out_of_range_stops_the_run():
    s = sph.SPHSystem(cases.hydrostatic(10), backend="numpy")
    s.rho[7] = 1600.0
    with pytest.raises(sph.SPHDivergence, match=r"step 1 .*particle 7 has density") as info:
        s.step()
    assert info.value.step == 1 and info.value.index == 7 and info.value.quantity == "density"
    assert "[500, 1500]" in str(info.value)


def test_non_finite_state_stops_the_run():
    s = sph.SPHSystem(cases.hydrostatic(10), backend="numpy")
    s.step()
    s.vel[12, 0] = np.nan
    with pytest.raises(sph.SPHDivergence) as info:
        s.step()
    assert info.value.step == 2 and info.value.index == 12 and info.value.quantity == "velocity"
    assert "particle 12 has velocity (nan, " in str(info.value)


def test_a_fluid_particle_at_the_sound_speed_stops_the_run():
    """A run that blows up while every density stays in range (a leapfrogged viscous
    channel did) still stops: a fluid speed above c0 is out of the model's range."""
    scene = cases.hydrostatic(10)
    s = sph.SPHSystem(scene, backend="numpy")
    fluid = np.nonzero(s.host_state()["type"] == sph.FLUID)[0]
    i = int(fluid[3])
    s.step()
    s.vel[i, :3] = (0.0, 1.1 * scene.c0, 0.0)
    with pytest.raises(sph.SPHDivergence) as info:
        s.step()
    assert info.value.step == 2 and info.value.index == i and info.value.quantity == "velocity"
    assert f"allowed up to the sound speed c0 = {scene.c0:.6g} m/s" in str(info.value)
    s = sph.SPHSystem(scene, backend="numpy")
    s.vel[i, :3] = (0.0, 0.5 * scene.c0, 0.0)  # fast, but below the bound: runs
    s.step()


def test_summation_density_mode_runs():
    scene = cases.hydrostatic(10).replace(density_mode="summation", kernel="cubic")
    s = sph.SPHSystem(scene, backend="numpy")
    for _ in range(20):
        s.step()
    st = s.host_state()
    f = st["type"] == sph.FLUID
    assert np.all(np.isfinite(st["pos"][f])) and np.all(st["rho"][f] > 900)


def test_scene_refusals():
    with pytest.raises(ValueError, match="kernel"):
        sph.SPHSystem(cases.hydrostatic(10).replace(kernel="gauss"), backend="numpy")
    with pytest.raises(ValueError, match="wall_layers"):
        sph.SPHSystem(cases.hydrostatic(10).replace(wall_layers=1), backend="numpy")
    with pytest.raises(ValueError, match="resolution"):
        cases.hydrostatic(2)


def test_hydrostatic_masses_follow_eq_3_6():
    s = cases.thesis_tank()
    depth = np.array([0.778 - 0.0002222])
    assert sph.hydrostatic_mass(depth, s)[0] == pytest.approx((2 / 9) ** 3 * 1000.762, abs=2e-3)


def test_cli_refuses_a_fixed_dt_above_the_limit(capsys):
    from particles import cli
    rc = cli.main(["validate", "hydrostatic", "--backend", "numpy", "--resolution", "10",
                   "--dt", "0.01"])
    err = capsys.readouterr().err
    assert rc == 2
    limit = cases.hydrostatic(10).stable_dt()
    assert "above the stable limit" in err and f"{limit:.4g}" in err


def test_memory_that_would_not_fit_is_refused(monkeypatch):
    import particles.grid as system
    monkeypatch.setattr(system, "available_memory", lambda backend: (1000, "host memory"))
    with pytest.raises(MemoryError, match="B per particle"):
        sph.SPHSystem(cases.hydrostatic(10), backend="numpy")


def _floor_row(xs) -> np.ndarray:
    pos = np.zeros((len(xs), 4), dtype=np.float32)
    pos[:, 0] = xs
    return pos


def test_surge_front_walks_the_connected_fluid_and_ignores_droplets():
    dx = 0.1
    column = [0.05, 0.15, 0.25, 0.35]
    assert validation.surge_front(_floor_row(column), dx) == pytest.approx(0.40)
    # a droplet two bins ahead of the tongue is not the front
    assert validation.surge_front(_floor_row(column + [0.65]), dx) == pytest.approx(0.40)
    # a column that has left the wall at x = 0 still has its front
    assert validation.surge_front(_floor_row([0.25, 0.35, 0.45]), dx) == pytest.approx(0.50)
    assert validation.surge_front(_floor_row([-0.1]), dx) == 0.0


def test_a_front_of_a_least_thickness_leaves_a_thin_film_out():
    """A block 0.3 m high to x = 0.4 with a one-particle film on to x = 0.8: the front is
    the film's end, and with min_thickness 0.2 m the block's."""
    dx = 0.1
    block = [(x, y) for x in (0.05, 0.15, 0.25, 0.35) for y in (0.05, 0.15, 0.25)]
    film = [(x, 0.05) for x in (0.45, 0.55, 0.65, 0.75)]
    pos = np.zeros((len(block) + len(film), 4), dtype=np.float32)
    pos[:, :2] = block + film
    assert validation.surge_front(pos, dx) == pytest.approx(0.80)
    assert validation.surge_front(pos, dx, min_thickness=0.2) == pytest.approx(0.40)
    assert validation.surge_front(pos, dx, min_thickness=0.1) == pytest.approx(0.80)
    assert validation.surge_front(pos, dx, min_thickness=0.5) == 0.0
