"""Model flags: a scene's choices are -D options; unused terms are not in the kernels."""
import re
import subprocess

import numpy as np
import pytest

from particles import ParticleSystem
from particles.backends import make_backend
from particles.backends.cuda_source import BASE_OPTIONS, KERNEL_DIR, MAIN_SOURCE
from particles.backends.flags import options, resolve


def _ptx(nvcc, tmp_path, defines):
    out = tmp_path / ("k" + "".join(options(defines)).replace("-DPARTICLES", "").replace("=", "")
                      + ".ptx")
    result = subprocess.run([nvcc, "-ptx", "-arch=sm_90", *BASE_OPTIONS, *options(defines),
                             "-Wno-deprecated-gpu-targets", str(KERNEL_DIR / MAIN_SOURCE),
                             "-o", str(out)], capture_output=True, text=True)
    assert result.returncode == 0 and not result.stderr.strip(), result.stderr
    return out.read_text()


def _entry(ptx: str, name: str) -> str:
    start = ptx.index(f".entry {name}(")
    nxt = ptx.find(".entry ", start + 1)
    return ptx[start:nxt if nxt > 0 else None]


def test_the_collider_term_is_compiled_only_when_the_scene_has_one(nvcc, tmp_path):
    # colliderRadius lives at byte 12 of SimParams: only the collider term reads it
    with_collider = _entry(_ptx(nvcc, tmp_path, {"PARTICLES_COLLIDER": 1}), "collideD")
    without = _entry(_ptx(nvcc, tmp_path, {"PARTICLES_COLLIDER": 0}), "collideD")
    default = _entry(_ptx(nvcc, tmp_path, {}), "collideD")
    assert re.search(r"\[cudaParams\+12\]", with_collider)
    assert not re.search(r"\[cudaParams\+12\]", without)
    assert default == with_collider  # no flags: today's kernel


def test_flags_are_checked():
    assert resolve(None)["PARTICLES_COLLIDER"] == 1 and resolve(None)["PARTICLES_SPH"] == 1
    with pytest.raises(ValueError, match="PARTICLES_COLLIDER must be one of"):
        resolve({"PARTICLES_COLLIDER": 2})
    with pytest.raises(ValueError, match="unknown model flag"):
        make_backend("numpy", {"PARTICLES_GHOST": 1})


def _run(defines, collider_pos, steps=3):
    s = ParticleSystem(4096, 32, backend="numpy", particle_radius=1 / 32, defines=defines)
    s.reset("grid")
    s.set_collider_pos(collider_pos)
    for _ in range(steps):
        s.update(0.5)
    return s.get_array("position"), s.get_array("velocity")


def test_reference_follows_the_collider_flag():
    # the collider sits inside the block: with the term it pushes, without it does nothing
    inside = (-0.6, -0.8, -0.6)
    far = (5.0, 5.0, 5.0)
    on = _run({"PARTICLES_COLLIDER": 1}, inside)
    off = _run({"PARTICLES_COLLIDER": 0}, inside)
    away = _run(None, far)
    assert not np.array_equal(on[1], off[1])
    np.testing.assert_array_equal(off[0], away[0])
    np.testing.assert_array_equal(off[1], away[1])


def test_the_default_flags_are_todays_kernels_bit_for_bit():
    a = _run(None, (-0.6, -0.8, -0.6))
    b = _run({"PARTICLES_COLLIDER": 1}, (-0.6, -0.8, -0.6))
    np.testing.assert_array_equal(a[0].view(np.uint32), b[0].view(np.uint32))
    np.testing.assert_array_equal(a[1].view(np.uint32), b[1].view(np.uint32))


def test_the_system_reports_its_options():
    s = ParticleSystem(64, 16, backend="numpy", defines={"PARTICLES_COLLIDER": 0})
    assert s.model_options == BASE_OPTIONS + ("-DPARTICLES_COLLIDER=0",)


# -- SPH ---------------------------------------------------------------------------------
def test_sph_flags_leave_out_what_a_scene_does_not_use(nvcc, tmp_path):
    from particles.params import SimParams
    from particles.scene import load_scene
    visc = f"[cudaParams+{SimParams.viscAlpha.offset}]"
    delta = f"[cudaParams+{SimParams.deltaSPH.offset}]"
    full = _ptx(nvcc, tmp_path, {})
    thesis = _ptx(nvcc, tmp_path, load_scene("thesis-tank").model_flags())
    dem = _ptx(nvcc, tmp_path, load_scene("default").model_flags())
    assert visc in _entry(full, "collideSPHD") and delta in _entry(full, "collideSPHD")
    assert visc not in _entry(thesis, "collideSPHD") and delta not in _entry(thesis, "collideSPHD")
    # no walls: wallPressureD is empty; Lucy and the linear EOS only
    assert "ld.global" not in _entry(thesis, "wallPressureD")
    assert f"[cudaParams+{SimParams.sphKernel.offset}]" not in thesis
    assert f"[cudaParams+{SimParams.sphEos.offset}]" not in thesis
    assert ".entry collideSPHD(" not in dem and ".entry collideD(" in dem  # DEM: no SPH code
    # the Verlet kernel only where a scene asks for it (integrator = "verlet")
    verlet = _ptx(nvcc, tmp_path, {"PARTICLES_SPH_VERLET": 1})
    assert ".entry sphVerletD(" not in full and ".entry sphVerletD(" in verlet
    assert _entry(verlet, "collideSPHD") == _entry(full, "collideSPHD")
    # the laminar term (it alone reads sphLaminarNu) only where a scene has a viscosity
    nu = f"[cudaParams+{SimParams.sphLaminarNu.offset}]"
    laminar = _ptx(nvcc, tmp_path, {"PARTICLES_SPH_LAMINAR": 1})
    assert nu in _entry(laminar, "collideSPHD") and nu not in full


@pytest.mark.parametrize("name", ["thesis-tank", "dambreak"])
def test_sph_scene_flags_give_the_runtime_choices_results_bit_for_bit(name):
    from particles.models.sph import SPHSystem
    from particles.scene import load_scene
    scene = load_scene(name)
    plain = SPHSystem(scene.sph, "numpy")
    flagged = SPHSystem(scene.sph, "numpy", defines=scene.model_flags())
    for s in (plain, flagged):
        for _ in range(3):
            s.step()
    for a, b in ((plain.pos, flagged.pos), (plain.vel, flagged.vel), (plain.rho, flagged.rho)):
        np.testing.assert_array_equal(a.view(np.uint32), b.view(np.uint32))


def test_flags_that_would_drop_a_term_the_scene_uses_are_refused():
    from particles.models.sph import SPHSystem
    from particles.scene import load_scene
    scene = load_scene("dambreak")
    with pytest.raises(ValueError, match="PARTICLES_SPH_VISCOSITY=0 but the scene uses"):
        SPHSystem(scene.sph, "numpy", defines=dict(scene.model_flags(),
                                                   PARTICLES_SPH_VISCOSITY=0))
    with pytest.raises(ValueError, match="PARTICLES_SPH_KERNEL=0 but the scene needs 2"):
        SPHSystem(scene.sph, "numpy", defines={"PARTICLES_SPH_KERNEL": 0})
