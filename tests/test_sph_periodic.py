"""The periodic slab (SPHScene.periodic_z, PARTICLES_SPH_PERIODIC) on the reference: the
minimum image and the z wrap, invariance under a shift along z, a pair across the seam,
the slab dam break against the 2D scene, and the refusals. (The kernels against this
twin: tests/emulation/test_sph_emulated.py without a GPU, tests/gpu/test_sph_gpu.py with one.)"""
from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.sph_states import random_state, sorted_state

from particles import validation
from particles.backends.reference import ReferenceBackend
from particles.models import sph
from particles.scene import SceneError, builtin_text, cases, parse_scene

PERIODIC = {"PARTICLES_SPH_PERIODIC": 1}


def _wrap_z(ref: ReferenceBackend, z: np.ndarray) -> np.ndarray:
    """z through the twin's wrap (sph_wrap on positions whose x and y are 0)."""
    pos = np.zeros((len(z), 3), z.dtype)
    pos[:, 2] = z
    ref.sph_wrap(pos)
    return pos[:, 2]


def _evaluate(ref: ReferenceBackend, st: dict) -> dict:
    """One evaluation as SPHSystem does it (density sums, wall pressures, then forces),
    on poisoned outputs; every result in the particles' unsorted slots."""
    n, idx = st["n"], st["index"]
    dens, ksum = np.full(n, np.nan, np.float32), np.full(n, np.nan, np.float32)
    ref.sph_density(dens, ksum, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"], idx,
                    st["cell_start"], st["cell_end"], n)
    press, rho, vel = st["sorted_press"].copy(), st["sorted_rho"].copy(), st["sorted_vel"].copy()
    wall = st["sorted_type"] == sph.WALL
    for a in (press, rho, vel):
        a[wall] = np.nan
    ref.sph_wall_pressure(press, rho, vel, st["sorted_pos"], st["sorted_type"],
                          st["cell_start"], st["cell_end"], n)
    acc, drho = np.full((n, 4), np.nan, np.float32), np.full(n, np.nan, np.float32)
    ref.sph_forces(acc, drho, st["sorted_pos"], vel, rho, press, st["sorted_mass"],
                   st["sorted_type"], idx, st["cell_start"], st["cell_end"], n)
    wall_press = np.empty(n, np.float32)
    wall_press[idx] = press
    out = {"density": dens, "kernel_sum": ksum, "wall_press": wall_press, "acc": acc,
           "drho": drho}
    for name, a in out.items():
        assert np.all(np.isfinite(a)), name
    return out


def test_the_reference_takes_z_to_its_minimum_image_and_wraps_it():
    ref = ReferenceBackend(PERIODIC)
    ref.params.sphPeriodZ = 0.75
    ref.params.worldOrigin.z = 0.25
    d = np.array([[0.1, 0.2, 0.7], [0.0, 0.0, -0.5], [0.0, 0.0, 0.2]], np.float32)
    np.testing.assert_allclose(ref.sph_rel_pos(d.copy())[:, 2], [-0.05, 0.25, 0.2], atol=1e-7)
    np.testing.assert_array_equal(ref.sph_rel_pos(d.copy())[:, :2], d[:, :2])
    z = np.array([1.1, 0.1, 0.25, 0.999, 1.0], np.float32)
    np.testing.assert_allclose(_wrap_z(ref, z), [0.35, 0.85, 0.25, 0.999, 0.25], atol=1e-6)
    # without the flag the kernels have no periodic code: sphPeriodZ is not read
    plain = ReferenceBackend()
    plain.params.sphPeriodZ = 0.75
    np.testing.assert_array_equal(plain.sph_rel_pos(d.copy()), d)
    np.testing.assert_array_equal(_wrap_z(plain, z), z)


@pytest.mark.parametrize("kernel", ["wendland", "cubic", "lucy"])
def test_a_shift_along_z_changes_nothing(kernel):
    """Every particle moved by a fraction of the period (and wrapped): the same densities,
    wall pressures, accelerations and drho/dt, to float32 round-off (the sums' order and
    the positions' last bits change)."""
    st = random_state(kernel, 3, "tait", n=1500, seed=23, periodic=True)
    ref = ReferenceBackend(dict(PERIODIC, PARTICLES_SPH_LAMINAR=1))
    st["params"].sphWallNoSlip = 1
    st["params"].sphLaminarNu = 0.05
    ref.set_parameters(st["params"])
    period = np.float32(st["params"].sphPeriodZ)
    base = _evaluate(ref, st)
    for fraction in (0.37, 0.81):
        pos = st["pos"].copy()
        pos[:, 2] = _wrap_z(ref, pos[:, 2] + np.float32(fraction) * period)
        assert np.all((pos[:, 2] >= 0) & (pos[:, 2] <= period))
        moved = _evaluate(ref, sorted_state(ref, st["sides"], pos, st["vel"], st["rho"],
                                            st["mass"], st["ptype"]))
        np.testing.assert_allclose(moved["density"], base["density"], rtol=1e-5)
        np.testing.assert_allclose(moved["kernel_sum"], base["kernel_sum"], rtol=1e-5)
        scale = np.abs(base["wall_press"]).max()
        np.testing.assert_allclose(moved["wall_press"], base["wall_press"], rtol=1e-4,
                                   atol=1e-5 * scale)
        amag = np.linalg.norm(base["acc"][:, :3], axis=1)
        err = np.linalg.norm(moved["acc"][:, :3] - base["acc"][:, :3], axis=1)
        assert np.all(err <= 1e-4 * np.maximum(amag, 1e-2 * amag.max()))
        np.testing.assert_allclose(moved["drho"], base["drho"], rtol=1e-4,
                                   atol=1e-4 * np.abs(base["drho"]).max())


def _three_particles(z_of):
    """Two fluid particles and a wall particle within one support of each other (every
    coordinate a binary fraction, so every difference is exact), z = z_of(offsets)."""
    scene = sph.SPHScene(name="pair", dim=3, periodic_z=True, dx=0.0625,
                         h_factor=1.5, sound_speed=30.0, visc_alpha=0.05, delta_sph=0.1,
                         laminar_nu=1e-3, wall_layers=0, tank_size=(0.0, 0.0, 0.0))
    assert scene.period_z == 0.75 and scene.support == 0.1875
    pos = np.ones((3, 4), np.float32)
    pos[:, 0] = [0.5, 0.53125, 0.5]
    pos[:, 1] = [0.5, 0.46875, 0.4375]
    pos[:, 2] = z_of(np.array([-0.0625, 0.03125, 0.0625]), scene.period_z)
    vel = np.zeros((3, 4), np.float32)
    vel[:, :3] = [[0.25, -0.5, 0.75], [-0.125, 0.5, -0.25], [0.0, 0.0, 0.0]]
    rho = np.array([1000.0, 1012.0, 1000.0], np.float32)
    mass = np.full(3, 1000.0 * scene.dx ** 3, np.float32)
    ptype = np.array([sph.FLUID, sph.FLUID, sph.WALL], np.uint32)
    origin, cell, sides = sph.grid_for(scene, pos)
    params = sph.sim_params(scene, 3, origin, cell, sides)
    params.sphWallNoSlip = 1
    ref = ReferenceBackend(dict(PERIODIC, PARTICLES_SPH_LAMINAR=1))
    ref.set_parameters(params)
    return ref, sorted_state(ref, sides, pos, vel, rho, mass, ptype)


def test_particles_across_the_seam_interact_exactly_as_in_the_middle():
    ref, seam = _three_particles(lambda offsets, period: np.mod(offsets, period))
    _, middle = _three_particles(lambda offsets, period: 0.5 * period + offsets)
    assert seam["sorted_pos"][:, 2].min() < 0.1 and seam["sorted_pos"][:, 2].max() > 0.6
    across, inside = _evaluate(ref, seam), _evaluate(ref, middle)
    for name in across:
        np.testing.assert_array_equal(across[name].view(np.uint32), inside[name].view(np.uint32),
                                      err_msg=name)
    # the pair interacts: more than the particle's own term, and a force
    assert across["density"][0] > 1.05 * ref.sph_w(np.zeros(1))[0] * seam["mass"][0]
    assert np.linalg.norm(across["acc"][0, :3] - ref.params.gravity.as_array()) > 1.0
    # without the flag the same state sees no neighbour across the seam
    plain = ReferenceBackend({"PARTICLES_SPH_LAMINAR": 1})
    plain.set_parameters(ref.params)
    assert _evaluate(plain, seam)["density"][0] < across["density"][0]


def test_the_slab_is_built_without_z_walls_on_a_grid_of_one_period():
    scene = cases.dambreak(6, slab=True)
    two_d = sph.build_particles(cases.dambreak(6))
    parts = sph.build_particles(scene)
    nz, period = scene.period_layers, scene.period_z
    assert nz == 12 and period == pytest.approx(12 * scene.dx)
    assert period >= 4 * scene.support
    assert parts.info["num_fluid"] == two_d.info["num_fluid"] * nz
    assert parts.info["num_wall"] == two_d.info["num_wall"] * nz
    z = parts.pos[:, 2]
    assert np.all((z > 0) & (z < period))
    np.testing.assert_allclose(np.unique(z), (np.arange(nz) + 0.5) * scene.dx, rtol=1e-6)
    # each x-y point of the 2D scene's fluid and walls is there on every layer
    for kind in (sph.FLUID, sph.WALL):
        xy = np.unique(np.round(parts.pos[parts.ptype == kind, :2] / scene.dx, 3), axis=0)
        xy2 = np.unique(np.round(two_d.pos[two_d.ptype == kind, :2] / scene.dx, 3), axis=0)
        np.testing.assert_array_equal(xy, xy2)
    np.testing.assert_allclose(parts.mass[parts.ptype == sph.WALL], 1000.0 * scene.dx ** 3,
                               rtol=1e-6)
    s = sph.SPHSystem(scene, "numpy")
    assert s.sides[2] == 4 and s.origin[2] == 0.0
    assert s.cell == pytest.approx(period / 4) and s.cell >= scene.support
    assert s.params.sphPeriodZ == np.float32(period)
    assert s.params.sphKernelConst == pytest.approx(sph.kernel_constant("wendland", 3, scene.h))
    assert s.flags["PARTICLES_SPH_PERIODIC"] == 1
    assert sph.model_flags(cases.dambreak(6))["PARTICLES_SPH_PERIODIC"] == 0


def test_a_2d_run_is_unchanged_with_the_periodic_code_compiled_in():
    """sphPeriodZ = 0 outside a slab: the flag's code does nothing, to the bit."""
    scene = cases.dambreak(8)
    runs = []
    for defines in (None, dict(sph.model_flags(scene), PARTICLES_SPH_PERIODIC=1)):
        s = sph.SPHSystem(scene, "numpy", defines=defines)
        for _ in range(5):
            s.step()
        runs.append(s.host_state())
    for key in ("pos", "vel", "rho"):
        np.testing.assert_array_equal(runs[0][key].view(np.uint32), runs[1][key].view(np.uint32))


def test_the_slab_dam_break_front_follows_the_2d_one():
    """L/dx = 6 to T = 1 (Verlet, one evaluation per step, to keep the test short): the
    slab's surge front within 2 % of the 2D scene's, z velocities below 1e-3 of the
    largest speed (nothing breaks the symmetry along z but round-off)."""
    T_end, runs = 1.0, {}
    for slab in (False, True):
        scene = cases.dambreak(6, slab=slab)
        tscale = math.sqrt(2.0 * scene.gravity / scene.fluid_size[0])
        runs[slab] = validation.validate_dambreak(
            6, backend="numpy", slab=slab, snapshots=(T_end,),
            changes={"integrator": "verlet", "t_end": T_end / tscale})
    flat, slab = runs[False], runs[True]
    assert flat["geometry"] == "2d"
    assert slab["geometry"] == "periodic slab, 12 layers, period 0.292 m"
    assert slab["num_fluid"] == 12 * flat["num_fluid"]
    T = np.array([p["T"] for p in flat["series"]])
    assert T[-1] >= T_end
    for t in (0.381, 0.769, T_end):
        z_flat = np.interp(t, T, [p["Z"] for p in flat["series"]])
        z_slab = np.interp(t, [p["T"] for p in slab["series"]], [p["Z"] for p in slab["series"]])
        assert abs(z_slab / z_flat - 1) < 0.02, (t, z_slab, z_flat)
    assert slab["series"][-1]["Z"] > 1.25  # the front has moved
    vel = slab["snapshots"][-1]["vel"][:, :3]
    assert np.abs(vel[:, 2]).max() < 1e-3 * np.linalg.norm(vel, axis=1).max()


# -- refusals ------------------------------------------------------------------------
BAD_SCENES = {
    "2D": (lambda s: s.replace(dim=2), ["periodic_z needs dim = 3", "allowed: dim 3"]),
    "z walls": (lambda s: s.replace(tank_size=(0.584, 0.365, 0.05)),
                ["tank has z walls", "allowed: tank z = 0"]),
    "fluid z": (lambda s: s.replace(fluid_size=(0.146, 0.292, 0.05)),
                ["fluid fills the period", "allowed: fluid z = 0"]),
    "centre": (lambda s: s.replace(centre=(0.1, 0.1, 0.1)), ["centre", "allowed: no centre"]),
    "not a bool": (lambda s: s.replace(periodic_z=1), ["periodic_z must be true or false"]),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENES))
def test_bad_slab_scenes_are_refused(case):
    change, words = BAD_SCENES[case]
    with pytest.raises(ValueError) as info:
        sph.SPHSystem(change(cases.dambreak(6, slab=True)), "numpy")
    for word in words:
        assert word in str(info.value), (word, str(info.value))


def test_bad_slab_arguments_are_refused():
    with pytest.raises(TypeError, match="slab must be True or False"):
        cases.dambreak(6, slab="yes")
    scene = cases.dambreak(6, slab=True)
    parts = sph.build_particles(scene)
    origin, cell, sides = sph.grid_for(scene, parts.pos)
    with pytest.raises(ValueError, match=r"grid side z >= 4 .* got side z 2"):
        sph.sim_params(scene, parts.n, origin, 2 * cell, (sides[0], sides[1], 2))
    with pytest.raises(ValueError, match="PARTICLES_SPH_PERIODIC=0 but the scene uses"):
        sph.SPHSystem(scene, "numpy", defines=dict(sph.model_flags(scene),
                                                   PARTICLES_SPH_PERIODIC=0))


@pytest.mark.parametrize("old,new,words", [
    ("dim = 3", "dim = 2", ["[sph] periodic_z = true", "needs [domain] dim = 3, got 2"]),
    ("size = [0.146, 0.292]", "size = [0.146, 0.292, 0.02]",
     ["[[block]] 1 size", "2 lengths > 0 in m (x, y"]),
    ("tank = [0.584, 0.365]", "tank = [0.584, 0.365, 0.02]", ["[walls] tank", "2 lengths"]),
    ("periodic_z = true", "periodic_z = 1", ["[sph] periodic_z = 1", "true or false"]),
])
def test_bad_slab_scene_files_are_refused(old, new, words):
    text = builtin_text("dambreak-slab")
    assert old in text
    with pytest.raises(SceneError) as info:
        parse_scene(text.replace(old, new), "slab.toml")
    for word in words:
        assert word in str(info.value), (word, str(info.value))


def test_validate_slab_applies_to_the_dam_break_only(capsys, monkeypatch):
    from particles import cli
    assert cli.main(["validate", "hydrostatic", "--slab", "--backend", "numpy"]) == 2
    assert "--slab applies to validate dambreak" in capsys.readouterr().err
    seen = {}

    def fake(resolution, **kwargs):
        seen.update(kwargs, resolution=resolution)
        return {"backend": "numpy", "resolution": resolution, "geometry": "periodic slab",
                "num_fluid": 1, "num_particles": 2, "steps": 0, "points": [],
                "checks": {"ok": True}, "passed": True}
    monkeypatch.setattr(validation, "validate_dambreak", fake)
    assert cli.main(["validate", "dambreak", "--slab", "--resolution", "6", "--quiet"]) == 0
    assert seen["slab"] is True and seen["resolution"] == 6
    assert "dam break (periodic slab)" in capsys.readouterr().out
