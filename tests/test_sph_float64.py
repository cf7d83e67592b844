"""precision = "float64": a float64 SPH state (PARTICLES_SPH_FLOAT64) on the reference
backend: the scene key, the flags, the arrays' dtype, runs against float32, checkpoints,
outputs and the memory checks. The kernels' float64 build against this twin:
tests/emulation/test_sph_emulated.py (host), tests/gpu/test_sph_gpu.py (device)."""
from __future__ import annotations

import numpy as np
import pytest
from helpers.sph_states import hydrostatic_text

from particles.models import sph
from particles.scene import SceneError, builtin_text, cases, parse_scene

FLOAT64 = {"PARTICLES_SPH_FLOAT64": 1}


def dambreak_text(*sph_lines: str) -> str:
    return builtin_text("dambreak").replace(
        'kernel = "wendland"', "\n".join(('kernel = "wendland"',) + sph_lines))


# -- the scene key and the flags ---------------------------------------------------------
def test_a_scene_file_takes_float64_and_its_flags_follow():
    scene = parse_scene(hydrostatic_text('precision = "float64"'))
    assert scene.sph.precision == "float64"
    flags = scene.model_flags()
    assert flags["PARTICLES_SPH_FLOAT64"] == 1 and flags["PARTICLES_SPH_ACCUM64"] == 0
    assert sph.model_flags(cases.hydrostatic(8))["PARTICLES_SPH_FLOAT64"] == 0
    assert sph.SPHSystem(cases.hydrostatic(8).replace(precision="float64"),
                         "numpy").flags["PARTICLES_SPH_FLOAT64"] == 1


def test_other_precisions_are_refused_with_the_allowed_list():
    with pytest.raises(SceneError, match=r"\[sph\] precision = 'float16'.*unknown precision.*"
                                         r"'float32', 'mixed', 'float64'"):
        parse_scene(hydrostatic_text('precision = "float16"'))
    with pytest.raises(ValueError, match=r"precision must be one of \('float32', 'mixed', "
                                         r"'float64'\), got 'double'"):
        sph.check_scene(cases.hydrostatic(8).replace(precision="double"))


def test_a_dem_scene_asking_for_float64_is_refused():
    text = builtin_text("default").replace('precision = "float32"', 'precision = "float64"')
    assert 'precision = "float64"' in text
    with pytest.raises(SceneError, match=r"\[dem\] precision = 'float64'.*allowed: 'float32'"):
        parse_scene(text)


def test_flags_that_disagree_with_the_precision_are_refused():
    f64 = cases.hydrostatic(8).replace(precision="float64")
    with pytest.raises(ValueError, match="PARTICLES_SPH_FLOAT64=0 but the scene's precision is "
                                         "'float64'"):
        sph.check_flags(f64, {"PARTICLES_SPH_FLOAT64": 0})
    with pytest.raises(ValueError, match="PARTICLES_SPH_FLOAT64=1 but the scene's precision is "
                                         "'float32'"):
        sph.SPHSystem(cases.hydrostatic(8), "numpy", defines=FLOAT64)


# -- the state --------------------------------------------------------------------------
def _arrays(s: sph.SPHSystem) -> dict:
    return {k: getattr(s, k) for k in ("pos", "vel", "rho", "mass", "pos_h", "vel_h", "rho_h",
                                       "acc", "acc_h", "drho", "drho_h", "sorted_pos",
                                       "sorted_vel", "sorted_rho", "sorted_mass", "sorted_press",
                                       "densidad", "kernel_sum")}


@pytest.mark.parametrize("integrator", sph.INTEGRATORS)
def test_a_float64_dam_break_runs_with_every_state_array_in_float64(integrator):
    s = sph.SPHSystem(cases.dambreak(8).replace(precision="float64", integrator=integrator),
                      "numpy")
    for _ in range(20):
        s.step()
    assert s.real is np.float64 and s.backend.real is np.float64
    assert {k: a.dtype for k, a in _arrays(s).items()} == {k: np.float64 for k in _arrays(s)}
    st = s.host_state()
    assert all(st[k].dtype == np.float64 for k in ("pos", "vel", "rho", "press"))
    assert np.isfinite(st["pos"]).all() and s.steps == 20


def test_the_float64_start_is_the_float64_lattice_and_masses_unrounded():
    scene = cases.hydrostatic(10)
    p32, p64 = (sph.build_particles(scene.replace(precision=p)) for p in ("float32", "float64"))
    assert p64.pos.dtype == p64.mass.dtype == p64.rho.dtype == np.float64
    np.testing.assert_array_equal(p64.pos.astype(np.float32), p32.pos)
    assert (p64.mass != p64.mass.astype(np.float32)).any()  # not float32 values widened


def test_float64_and_float32_runs_differ_by_float32_rounding_only():
    """The same dam break, 30 steps: the float32 state's rounding (eps 6e-8) of positions of
    ~0.1 m, carried through the steps, and nothing larger."""
    out = {}
    for precision in ("float32", "float64"):
        s = sph.SPHSystem(cases.dambreak(8).replace(precision=precision), "numpy")
        for _ in range(30):
            s.step()
        out[precision] = s.host_state()
    p32, p64 = (out[k]["pos"][:, :3].astype(np.float64) for k in ("float32", "float64"))
    dp = np.abs(p32 - p64).max()
    assert 0 < dp < 1e-6, dp  # m; positions are ~0.1 m and move ~1e-3 m in these steps
    r32, r64 = (out[k]["rho"].astype(np.float64) for k in ("float32", "float64"))
    assert 0 < np.abs(r32 / r64 - 1).max() < 1e-5


def test_float64_sums_on_a_random_state_match_float32_to_its_rounding():
    from helpers.sph_states import random_state

    from particles.backends.reference import ReferenceBackend
    out = {}
    for real in (np.float32, np.float64):
        st = random_state("wendland", 3, n=1500, seed=4, real=real)
        d, k = np.full(st["n"], np.nan, real), np.full(st["n"], np.nan, real)
        st["ref"].sph_density(d, k, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                              st["index"], st["cell_start"], st["cell_end"], st["n"])
        out[real] = d[np.argsort(st["index"])]  # by particle
    assert isinstance(st["ref"], ReferenceBackend) and st["ref"].real is np.float64
    rel = np.abs(out[np.float32].astype(np.float64) / out[np.float64] - 1)
    assert 0 < rel.max() < 1e-5


# -- checkpoints and outputs --------------------------------------------------------------
def _state(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("integrator", sph.INTEGRATORS)
def test_a_float64_restart_continues_bit_for_bit(tmp_path, integrator):
    from particles.runner import run_scene
    scene = parse_scene(dambreak_text('precision = "float64"', f'integrator = "{integrator}"'))
    straight = run_scene(scene, steps=12, out=tmp_path / "a", backend="numpy", every=4)
    first = run_scene(scene, steps=6, out=tmp_path / "b", backend="numpy", every=4)
    second = run_scene(scene, steps=12, out=tmp_path / "b", backend="numpy", every=4,
                       restart=first.checkpoint)
    a, b = _state(straight.checkpoint), _state(second.checkpoint)
    keys = ["position", "velocity", "density", "mass"] + \
        (["velocity_prev", "density_prev"] if integrator == "verlet" else [])
    for key in keys:
        assert a[key].dtype == np.float64, key
        np.testing.assert_array_equal(a[key].view(np.uint8), b[key].view(np.uint8), err_msg=key)
    assert int(a["steps"]) == int(b["steps"]) == 12


def test_a_float32_checkpoint_is_refused_by_a_float64_state(tmp_path):
    from particles.simulation import CheckpointError, Simulation
    scene = parse_scene(dambreak_text('precision = "float64"'))
    sim = Simulation(scene, "numpy")
    path = sim.save_checkpoint(tmp_path / "c.npz")
    data = _state(path)
    np.savez(path, **{**data, "position": data["position"].astype(np.float32)})
    with pytest.raises(CheckpointError, match="position is float32, this run's state is float64"):
        Simulation(scene, "numpy").load_checkpoint(path)


def test_float64_frames_and_diagnostics_are_written_in_float64(tmp_path):
    import csv

    from particles.output import read_vtu
    from particles.runner import run_scene
    scene = parse_scene(hydrostatic_text('precision = "float64"'))
    run_scene(scene, steps=4, out=tmp_path, backend="numpy", every=2)
    points, data, _ = read_vtu(tmp_path / "frame_00002.vtu")
    assert points.dtype == np.float64
    assert data["density"].dtype == np.float64 and data["mass"].dtype == np.float64
    assert np.isfinite(points).all() and data["pressure"].any()
    rows = list(csv.DictReader((tmp_path / "diagnostics.csv").open()))
    assert [int(r["step"]) for r in rows] == [0, 2, 4]
    assert 900 < float(rows[-1]["density_mean"]) < 1100


def test_the_view_of_a_float64_scene_hands_float32_to_the_renderer():
    scene = parse_scene(hydrostatic_text('precision = "float64"'))
    model = scene.create_model("numpy")
    model.step()
    assert model.positions().dtype == np.float32 and model.velocities().dtype == np.float32
    assert np.isfinite(model.field_values("pressure")[model.particles.ptype == 0]).all()


# -- memory ---------------------------------------------------------------------------------
def test_memory_checks_count_8_byte_reals(monkeypatch):
    import particles.grid as system
    from particles.scene.tables import SPH_HOST_BYTES_PER_PARTICLE, sph_host_bytes_per_particle
    assert sph.sph_bytes_per_particle(8) == 8 * 32 + 11 * 8 + 6 * 4 == 368
    assert sph.sph_bytes_per_particle(4) == sph.SPH_BYTES_PER_PARTICLE == 196
    assert sph_host_bytes_per_particle("float64") == SPH_HOST_BYTES_PER_PARTICLE + 2 * 172
    assert sph_host_bytes_per_particle("mixed") == SPH_HOST_BYTES_PER_PARTICLE
    s32 = sph.SPHSystem(cases.hydrostatic(10), "numpy")
    n, cells = s32.n, s32.num_cells
    # room for the float32 state, not for the float64 one: refused before allocating
    room = n * 196 + cells * 8 + 1000
    assert room < n * 368 + cells * 8
    monkeypatch.setattr(system, "available_memory", lambda backend: (room, "host memory"))
    sph.SPHSystem(cases.hydrostatic(10), "numpy")
    with pytest.raises(MemoryError, match=r"\(368 B per particle,"):
        sph.SPHSystem(cases.hydrostatic(10).replace(precision="float64"), "numpy")
