"""Scenes on the GPU: model flags against the reference, built-in scenes run, restart."""
import csv

import numpy as np
import pytest

pytestmark = pytest.mark.gpu

cp = pytest.importorskip("cupy")

from particles import ParticleSystem  # noqa: E402
from particles.backends.cuda import CudaBackend, load_module  # noqa: E402
from particles.output import read_vtu  # noqa: E402
from particles.runner import run_scene  # noqa: E402
from particles.scene import builtin_names, load_scene  # noqa: E402


def test_one_module_per_option_set_cached():
    a = load_module({"PARTICLES_COLLIDER": 0})
    b = load_module({"PARTICLES_COLLIDER": 0})
    c = load_module({"PARTICLES_COLLIDER": 1})
    assert a is b and a is not c
    assert CudaBackend({"PARTICLES_COLLIDER": 0}).options[-1] == "-DPARTICLES_COLLIDER=0"


@pytest.mark.parametrize("collider", [0, 1])
def test_the_collider_flag_on_the_gpu_matches_the_reference(collider):
    systems = [ParticleSystem(16384, 64, backend=b, defines={"PARTICLES_COLLIDER": collider})
               for b in ("cuda", "numpy")]
    for s in systems:
        s.reset("grid")
        s.set_collider_pos((-0.6, -0.8, -0.6))  # inside the block: the term matters
        for _ in range(10):
            s.update(0.5)
    for name in ("position", "velocity"):
        gpu_arr, ref_arr = (s.get_array(name) for s in systems)
        assert np.abs(gpu_arr - ref_arr).max() <= 1e-5, name


def test_the_default_scene_flags_build_todays_kernels_bit_for_bit():
    plain = ParticleSystem(16384, 64, backend="cuda")  # no flags: the module as before scenes
    plain.reset("grid")
    scene = load_scene("default").create_model("cuda")
    for s in (plain, scene):
        for _ in range(100):
            s.update(0.5)
    for name in ("position", "velocity"):
        np.testing.assert_array_equal(plain.get_array(name).view(np.uint32),
                                      scene.get_array(name).view(np.uint32))


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_scene_runs_on_the_gpu(tmp_path, name):
    scene = load_scene(name)
    result = run_scene(scene, steps=10, every=5, out=tmp_path, backend="cuda")
    assert result.status == 0 and result.frames == 3
    points, _, _ = read_vtu(sorted(tmp_path.glob("frame_*.vtu"))[-1])
    assert points.shape == (scene.num_particles, 3) and np.isfinite(points).all()
    rows = list(csv.DictReader((tmp_path / "diagnostics.csv").open()))
    assert int(rows[-1]["particles_lost"]) == 0


@pytest.mark.parametrize("name", builtin_names())
def test_restart_on_the_gpu_is_bit_for_bit(tmp_path, name):
    scene = load_scene(name)
    straight = run_scene(scene, steps=20, out=tmp_path / "a", backend="cuda")
    first = run_scene(scene, steps=10, out=tmp_path / "b", backend="cuda")
    again = run_scene(scene, steps=20, out=tmp_path / "b", backend="cuda",
                      restart=first.checkpoint)
    with np.load(straight.checkpoint) as a, np.load(again.checkpoint) as b:
        for key in a.files:
            if a[key].dtype.kind in "fiu":
                np.testing.assert_array_equal(a[key], b[key], err_msg=key)


# -- SPH model flags on the GPU ------------------------------------------------------------
@pytest.mark.parametrize("name", ["thesis-tank", "dambreak"])
def test_sph_scene_flags_on_the_gpu_are_the_runtime_choices_bit_for_bit(name):
    from particles.models.sph import SPHSystem
    scene = load_scene(name)
    plain = SPHSystem(scene.sph, "cuda")                        # every choice at run time
    flagged = SPHSystem(scene.sph, "cuda", defines=scene.model_flags())
    for s in (plain, flagged):
        for _ in range(20):
            s.step()
    for a, b in ((plain.pos, flagged.pos), (plain.vel, flagged.vel), (plain.rho, flagged.rho)):
        np.testing.assert_array_equal(cp.asnumpy(a).view(np.uint32),
                                      cp.asnumpy(b).view(np.uint32))


@pytest.mark.parametrize("name", ["thesis-tank", "dambreak"])
def test_sph_scene_flags_on_the_gpu_match_the_reference_with_the_same_flags(name):
    from particles.models.sph import SPHSystem
    scene = load_scene(name)
    systems = [SPHSystem(scene.sph, b, defines=scene.model_flags()) for b in ("cuda", "numpy")]
    for s in systems:
        for _ in range(5):
            s.step()
    gpu, ref = (s.host_state() for s in systems)  # tolerances of tests/gpu/test_sph_gpu.py
    np.testing.assert_allclose(gpu["pos"], ref["pos"], atol=1e-4)
    np.testing.assert_allclose(gpu["rho"], ref["rho"], rtol=1e-4)
