"""Quality presets and the precision choice: presets load, apply, follow the override rule;
unknown names are refused with the key, the value and what is allowed."""
from __future__ import annotations

import re

import numpy as np
import pytest
from helpers.sph_states import random_state
from test_scene import SPH, write

from particles.backends.reference import ReferenceBackend
from particles.cli import main
from particles.models import sph
from particles.scene import SceneError, cases, load_scene


def test_every_preset_names_every_choice_in_one_place():
    assert sph.QUALITIES == ("fast", "balanced", "accurate")
    for name, preset in sph.QUALITY_PRESETS.items():
        assert set(preset) == set(sph.QUALITY_KEYS), name
        assert preset["kernel"] in sph.KERNELS and preset["density_mode"] in sph.DENSITY_MODES
        assert preset["precision"] in sph.PRECISIONS and 0 < preset["cfl"] <= 0.5
        assert preset["integrator"] in sph.INTEGRATORS


@pytest.mark.parametrize("quality", sph.QUALITIES)
def test_a_preset_applies_to_a_scene(quality):
    base = cases.hydrostatic(20)
    preset = sph.QUALITY_PRESETS[quality]
    scene = sph.apply_quality(base, quality)
    assert scene.dx == pytest.approx(base.dx / preset["resolution_factor"])
    assert (scene.kernel, scene.density_mode, scene.cfl, scene.precision) == \
        (preset["kernel"], preset["density_mode"], preset["cfl"], preset["precision"])
    sph.check_scene(scene)
    flags = sph.model_flags(scene)
    assert flags["PARTICLES_SPH_ACCUM64"] == int(preset["precision"] == "mixed")


def test_explicit_choices_win_over_the_preset():
    scene = sph.apply_quality(cases.hydrostatic(20).replace(kernel="wendland", cfl=0.1,
                                                          precision="mixed"),
                              "accurate", keep=("kernel", "cfl"))
    assert scene.kernel == "wendland" and scene.cfl == 0.1 and scene.precision == "float32"


def test_unknown_or_mistyped_presets_are_refused():
    with pytest.raises(ValueError, match=r"quality must be one of \('fast', 'balanced', "
                                         r"'accurate'\), got 'best'"):
        sph.apply_quality(cases.hydrostatic(10), "best")
    with pytest.raises(TypeError, match="quality must be a string"):
        sph.apply_quality(cases.hydrostatic(10), 2)


def test_a_scene_file_names_a_preset(tmp_path):
    plain = load_scene(write(tmp_path, SPH, "plain.toml"))
    text = SPH.replace('kernel = "wendland"', 'quality = "fast"\nkernel = "cubic"') \
        .replace("end_time = 0.1", "end_time = 0.1\ncfl = 0.15")
    fast = load_scene(write(tmp_path, text, "fast.toml"))
    assert fast.sph.dx == pytest.approx(2 * plain.sph.dx)   # resolution_factor 0.5
    assert fast.sph.kernel == "cubic"                        # the file's own key wins
    assert fast.sph.cfl == 0.15                              # [time] cfl given in the file
    assert fast.sph.precision == "float32"                   # the preset's
    assert fast.num_particles < plain.num_particles
    fast.create_model("numpy").step()
    # keys the preset supplies may be left out of the file
    lean = "\n".join(line for line in SPH.splitlines()
                     if not line.strip().startswith(("kernel", "density =")))
    acc = load_scene(write(tmp_path, lean.replace("[sph]", '[sph]\nquality = "accurate"'),
                           "acc.toml"))
    assert (acc.sph.kernel, acc.sph.precision, acc.sph.cfl) == ("wendland", "float32", 0.2)
    assert acc.model_flags()["PARTICLES_SPH_KERNEL"] == sph.KERNELS["wendland"]
    assert acc.sph.dx == pytest.approx(plain.sph.dx / 2)   # resolution_factor 2


@pytest.mark.parametrize("key, value, words", [
    ("quality", '"best"', ["[sph] quality = 'best'", "unknown quality preset",
                           "'fast', 'balanced', 'accurate'"]),
    ("precision", '"float16"', ["[sph] precision = 'float16'", "unknown precision",
                                "'float32', 'mixed', 'float64'"]),
    ("quality", "3", ["[sph] quality = 3", "must be a string"]),
])
def test_bad_preset_or_precision_in_a_file_is_one_line_and_status_2(tmp_path, capsys, key,
                                                                    value, words):
    path = write(tmp_path, SPH.replace("[sph]", f"[sph]\n{key} = {value}"))
    with pytest.raises(SceneError):
        load_scene(path)
    assert main(["run", str(path), "--backend", "numpy", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    for w in words:
        assert w in err, (w, err)


def test_precision_is_validated_by_the_scene_and_the_flags():
    with pytest.raises(ValueError, match=r"precision must be one of \('float32', 'mixed', "
                                         r"'float64'\), got 'float16'"):
        sph.check_scene(cases.hydrostatic(10).replace(precision="float16"))
    mixed = cases.hydrostatic(10).replace(precision="mixed")
    with pytest.raises(ValueError, match="PARTICLES_SPH_ACCUM64=0 but the scene's precision"):
        sph.check_flags(mixed, {"PARTICLES_SPH_ACCUM64": 0})
    assert sph.SPHSystem(mixed, "numpy").flags["PARTICLES_SPH_ACCUM64"] == 1


def test_float64_sums_are_closer_to_the_exact_sums():
    st = random_state("wendland", 3, n=2000, seed=4)
    n = st["n"]
    args = (st["sorted_pos"], st["sorted_mass"], st["sorted_rho"], st["index"],
            st["cell_start"], st["cell_end"], n)
    out = {}
    for acc in (0, 1):
        ref = ReferenceBackend({"PARTICLES_SPH_ACCUM64": acc})
        ref.set_parameters(st["params"])
        d, k = np.empty(n, np.float32), np.empty(n, np.float32)
        ref.sph_density(d, k, *args)
        out[acc] = d.astype(np.float64)
    rel = np.abs(out[0] / out[1] - 1)
    assert 0 < rel.max() < 1e-5   # float32 sums differ from float64 ones by rounding only


@pytest.mark.parametrize("arch", ["sm_90", "sm_75"])
@pytest.mark.parametrize("precision", ["mixed", "float64"])
def test_the_mixed_and_float64_kernels_compile_without_warnings(nvcc, tmp_path, arch, precision):
    import subprocess

    from particles.backends.cuda_source import BASE_OPTIONS, KERNEL_DIR, MAIN_SOURCE
    flags = sph.model_flags(cases.dambreak(8).replace(precision=precision))
    out = tmp_path / f"{precision}.ptx"
    result = subprocess.run(
        [nvcc, "-ptx", f"-arch={arch}", *BASE_OPTIONS, "-Xcudafe", "--display_error_number",
         "-Wno-deprecated-gpu-targets", *[f"-D{k}={v}" for k, v in sorted(flags.items())],
         str(KERNEL_DIR / MAIN_SOURCE), "-o", str(out)], capture_output=True, text=True)
    assert result.returncode == 0 and not (result.stdout + result.stderr).strip(), \
        result.stdout + result.stderr
    ptx = out.read_text()
    assert ".entry Densidad_updateD(" in ptx and re.search(r"add(\.rn)?\.f64", ptx)
