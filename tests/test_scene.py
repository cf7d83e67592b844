"""Scene files: built-ins load, bad files give one clear line naming the key and exit 2."""
import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from particles.cli import main
from particles.scene import SceneError, builtin_names, load_scene, parse_scene

GOOD = """
[scene]
name = "mine"
model = "dem"
[domain]
grid_size = 32
particle_radius = 0.03125
[time]
dt = 0.5
steps = 10
[[block]]
type = "box"
min = [-0.5, -0.5, -0.5]
max = [0.5, 0.5, 0.5]
spacing = 0.0625
"""


def more_than_memory(sph: bool = False) -> int:
    """A particle count this machine's free host memory cannot hold (skip where it could)."""
    from particles.backends import host_memory
    from particles.scene.tables import (
        HOST_BYTES_PER_PARTICLE,
        MAX_PARTICLES,
        SPH_HOST_BYTES_PER_PARTICLE,
    )
    per = SPH_HOST_BYTES_PER_PARTICLE if sph else HOST_BYTES_PER_PARTICLE
    count = host_memory() // per + 1_000_000
    if count > MAX_PARTICLES:
        pytest.skip("this machine's memory holds the largest particle count indices allow")
    return int(count)


def write(tmp_path, text, name="scene.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_builtin_scenes_are_listed_one_line_each(capsys):
    assert {"default", "random", "sphere-drop"} <= set(builtin_names())
    assert main(["scenes"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == len(builtin_names())
    assert any(line.startswith("default ") and "16384 particles" in line for line in lines)


def test_the_default_scene_is_the_samples_start():
    from particles import ParticleSystem
    scene = load_scene("default")
    assert (scene.num_particles, scene.grid_size, scene.timestep) == (16384, (64, 64, 64), 0.5)
    assert scene.model_flags() == {"PARTICLES_COLLIDER": 1, "PARTICLES_SPH": 0}
    ours = scene.create_model("numpy")
    sample = ParticleSystem(16384, 64, backend="numpy")
    sample.reset("grid")
    np.testing.assert_array_equal(ours.get_array("position"), sample.get_array("position"))
    assert ours.params.to_bytes() == sample.params.to_bytes()


def test_a_scene_without_collider_leaves_its_term_out():
    scene = load_scene("sphere-drop")
    assert scene.model_flags() == {"PARTICLES_COLLIDER": 0, "PARTICLES_SPH": 0}
    system = scene.create_model("numpy")
    assert "-DPARTICLES_COLLIDER=0" in system.model_options


def test_a_box_block_from_a_file(tmp_path):
    scene = load_scene(write(tmp_path, GOOD))
    assert scene.num_particles == 16 ** 3
    pos = scene.create_model("numpy").get_array("position")
    assert pos[:, :3].min() > -0.5 and pos[:, :3].max() < 0.5


BAD = {
    "missing key": (GOOD.replace("dt = 0.5\n", ""), ["[time] dt", "missing", "allowed"]),
    "wrong type": (GOOD.replace("dt = 0.5", 'dt = "half"'),
                   ["[time] dt = 'half'", "must be a number", "allowed"]),
    "unknown physics": (GOOD + '[dem]\nintegrator = "verlet"\n',
                        ["[dem] integrator = 'verlet'", "unknown integrator", "'euler'"]),
    "unknown model": (GOOD.replace('model = "dem"', 'model = "mpm"'),
                      ["[scene] model = 'mpm'", "unknown model", "'dem', 'sph'"]),
    "negative spacing": (GOOD.replace("spacing = 0.0625", "spacing = -0.1"),
                         ["[[block]] 1 spacing = -0.1", "out of range", "> 0"]),
    "outside the domain": (GOOD.replace("max = [0.5, 0.5, 0.5]", "max = [1.5, 0.5, 0.5]"),
                           ["[[block]] 1 max = [1.5, 0.5, 0.5]", "outside the domain",
                            "[-1, 1]"]),
    "grid not a power of two": (GOOD.replace("grid_size = 32", "grid_size = 48"),
                                ["[domain] grid_size = 48", "not a power of two",
                                 "a power of two"]),
    "unknown key": (GOOD.replace("dt = 0.5", "dt = 0.5\nsteps_ = 3"),
                    ["[time] steps_ = 3", "unknown key", "allowed: dt"]),
    "not toml": ("[scene\nname=", ["not valid TOML"]),
    "unknown table": (GOOD + "[dme]\nspring = 1.0\n", ["[dme]: unknown table", "[dem]"]),
}


def _too_many():
    count = more_than_memory()
    text = GOOD.replace('type = "box"', f'type = "grid"\ncount = {count}').replace(
        "min = [-0.5, -0.5, -0.5]\nmax = [0.5, 0.5, 0.5]\nspacing = 0.0625\n", "")
    return text, [f"[[block]] 1 count = {count}", f"{count} particles need",
                  "GiB of host memory", "allowed: at most"]


@pytest.mark.parametrize("case", sorted(BAD) + ["too many particles"])
def test_bad_scene_files_name_the_key_and_exit_2(tmp_path, capsys, case):
    text, words = BAD[case] if case in BAD else _too_many()
    path = write(tmp_path, text)
    with pytest.raises(SceneError):
        load_scene(path)
    assert main(["run", str(path), "--backend", "numpy", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("particles run: error: "), err
    for word in words:
        assert word in err, (word, err)
    assert not (tmp_path / "o").exists()  # refused before anything was written


def test_a_bad_file_from_the_shell_is_one_line_and_status_2(tmp_path):
    path = write(tmp_path, GOOD.replace("grid_size = 32", "grid_size = [32, 32, 12]"))
    result = subprocess.run([sys.executable, "-m", "particles", "run", str(path)],
                            capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "12 is not a power of two" in result.stderr


def test_an_unknown_scene_name_lists_the_builtins(capsys):
    assert main(["run", "nosuch", "--backend", "numpy"]) == 2
    err = capsys.readouterr().err
    assert "'nosuch'" in err and "default" in err


def test_a_sphere_overwrites_slots_and_must_fit(tmp_path):
    text = GOOD + '[[block]]\ntype = "sphere"\nstart = 0\ncentre = [0.0, 0.8, 0.0]\nr = 4\n'
    with pytest.raises(SceneError, match=r"\[\[block\]\] 2 centre .* outside the domain"):
        parse_scene(text, "x.toml")
    ok = parse_scene(text.replace("0.8, 0.0]", "0.5, 0.0]"), "x.toml")
    assert ok.num_particles == 16 ** 3 and ok.blocks[1].start == 0


def test_overrides_for_the_view_commands():
    scene = load_scene("default").with_overrides(num_particles=1000, grid_size=32)
    assert scene.num_particles == 1000 and scene.grid_size == (32, 32, 32)
    assert scene.fingerprint != load_scene("default").fingerprint
    with pytest.raises(SceneError, match="power of two"):
        load_scene("default").with_overrides(grid_size=24)
    with pytest.raises(SceneError, match=r"one grid or\s+random block"):
        load_scene("sphere-drop").with_overrides(num_particles=10)


SPH = """
[scene]
name = "tank"
model = "sph"
[domain]
dim = 2
[time]
end_time = 0.1
[[block]]
type = "box"
size = [0.5, 0.5]
spacing = 0.05
[walls]
layers = 3
tank = [1.0, 1.0]
[sph]
kernel = "wendland"
density = "continuity"
eos = "tait"
viscosity = "monaghan"
visc_alpha = 0.05
"""

SPH_BAD = {
    "unknown kernel": (SPH.replace('"wendland"', '"gauss"'),
                       ["[sph] kernel = 'gauss'", "unknown SPH kernel", "'lucy', 'cubic', "
                                                                        "'wendland'"]),
    "unknown density method": (SPH.replace('"continuity"', '"riemann"'),
                               ["[sph] density = 'riemann'", "'summation', 'continuity'"]),
    "block wider than the tank": (SPH.replace("size = [0.5, 0.5]", "size = [1.5, 0.5]"),
                                  ["[[block]] 1 size = [1.5, 0.5]", "outside the domain"]),
    "negative spacing": (SPH.replace("spacing = 0.05", "spacing = -0.05"),
                         ["[[block]] 1 spacing = -0.05", "> 0"]),
    "viscosity without alpha": (SPH.replace("visc_alpha = 0.05", "visc_alpha = 0.0"),
                                ["[sph] visc_alpha = 0.0", "needs alpha > 0"]),
    "a 2D size in 3D": (SPH.replace("dim = 2", "dim = 3"),
                        ["[[block]] 1 size = [0.5, 0.5]", "must be 3 numbers, got 2 entries"]),
    "a size not of numbers": (SPH.replace("size = [0.5, 0.5]", 'size = [0.5, "a"]'),
                              ["must be 2 numbers, got an entry not a number"]),
}


def _sph_too_fine():
    dx = 0.5 / more_than_memory(sph=True) ** 0.5  # (0.5 / dx)^2 fluid particles alone
    return SPH.replace("spacing = 0.05", f"spacing = {dx!r}"), \
        [f"[[block]] 1 spacing = {dx:g}", "GiB of host memory", "allowed: at most"]


@pytest.mark.parametrize("case", sorted(SPH_BAD) + ["too fine for memory"])
def test_bad_sph_scene_files(tmp_path, capsys, case):
    text, words = SPH_BAD[case] if case in SPH_BAD else _sph_too_fine()
    path = write(tmp_path, text)
    assert main(["run", str(path), "--backend", "numpy", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    for word in words:
        assert word in err, (word, err)


def test_the_case_functions_at_the_files_resolution_are_the_files():
    from particles.models import sph
    from particles.scene import cases
    for name, built in (("thesis-tank", cases.thesis_tank()),
                        ("hydrostatic", cases.hydrostatic(20)),
                        ("dambreak", cases.dambreak(20)),
                        ("dambreak-slab", cases.dambreak(20, slab=True))):
        scene = load_scene(name)
        assert scene.sph == built, name
        assert scene.num_particles == sph.build_particles(built).n


def _factory(case, resolution=20, size=None, slab=False):
    """The oracle: the case functions' formulas as they were before the scene files became
    their source, frozen here."""
    from particles.models.sph import SPHScene
    if case == "thesis-tank":
        dx = 2.0 / (10 - 1)
        return SPHScene(name="thesis-tank", dim=3, dx=dx, fluid_size=(10 * dx,) * 3,
                        tank_size=(0.0,) * 3, wall_layers=0, kernel="lucy", h_factor=2.0,
                        eos="linear", density_mode="summation", rest_density=1000.0,
                        sound_speed=100.0, gravity=9.8, specific_weight=9800.0, visc_alpha=0.0,
                        delta_sph=0.0, centre=(0.0,) * 3, t_end=0.0, static=True)
    if case == "hydrostatic":
        H = 1.0 if size is None else size
        s = SPHScene(name="hydrostatic", dim=2, dx=H / resolution, h_factor=1.5,
                     fluid_size=(H, H, 0.0), tank_size=(H, 1.2 * H, 0.0), visc_alpha=0.05,
                     t_end=3.0 * math.sqrt(H / 9.8))
        return s.replace(settle_time=2.0 * math.sqrt(H / 9.8), settle_tau=H / s.c0)
    L = 0.146 if size is None else size
    return SPHScene(name="dambreak-slab" if slab else "dambreak", dim=3 if slab else 2,
                    periodic_z=slab, dx=L / resolution, fluid_size=(L, 2.0 * L, 0.0),
                    tank_size=(4.0 * L, 2.5 * L, 0.0), coef_sound=10.0 * math.sqrt(2.0),
                    visc_alpha=0.1, laminar_nu=1.0e-6, wall_no_slip=True,
                    t_end=2.6 / math.sqrt(2.0 * 9.8 / L))


# the resolutions the repository uses (tests, scripts, validation, studies) and more
RESOLUTIONS = (4, 5, 6, 7, 8, 10, 12, 16, 20, 25, 30, 40, 60, 80, 100, 160, 707, 1000, 2000)


@pytest.mark.parametrize("resolution", RESOLUTIONS)
def test_the_case_functions_build_the_factories_scenes(resolution):
    """Built from the scene files, every field is what the former factories computed, to
    the bit (floats compared with ==), for the heights and lengths in use (the defaults,
    the dam break study's L = 1 m) and others."""
    from particles.scene import cases
    assert cases.thesis_tank() == _factory("thesis-tank")
    for height in (None, 1.0, 0.5, 2.0):
        args = () if height is None else (height,)
        assert cases.hydrostatic(resolution, *args) == \
            _factory("hydrostatic", resolution, height), height
    for length in (None, 0.146, 1.0, 0.5):
        for slab in (False, True):
            assert cases.dambreak(resolution, length, slab) == \
                _factory("dambreak", resolution, length, slab), (length, slab)
        assert cases.dambreak_slab(resolution, length) == \
            _factory("dambreak", resolution, length, slab=True)
    assert (cases.hydrostatic(), cases.dambreak(), cases.dambreak_slab()) == \
        (_factory("hydrostatic"), _factory("dambreak"), _factory("dambreak", slab=True))


def test_the_scene_files_derived_numbers_follow_their_formulas():
    """The numbers a file gives as the result of the formula in its comment, to the bit."""
    for name in ("dambreak", "dambreak-slab"):
        s = load_scene(name).sph
        L, g = s.fluid_size[0], s.gravity
        assert s.t_end == 2.6 / math.sqrt(2 * g / L), name          # end_time
        assert s.dx == L / 20, name                                  # spacing
        assert s.h_factor == math.sqrt(2), name
        assert s.coef_sound == 10 * math.sqrt(2), name              # c0 = 10 sqrt(2 g H)
        assert (s.fluid_size[1], s.tank_size[:2]) == (2 * L, (4 * L, 2.5 * L)), name
    s = load_scene("hydrostatic").sph
    H, g = s.fluid_height, s.gravity
    assert s.t_end == 3 * math.sqrt(H / g)
    assert s.settle_time == 2 * math.sqrt(H / g)
    assert s.settle_tau == H / s.c0
    s = load_scene("thesis-tank").sph
    assert s.dx == 2 / (10 - 1)                                      # eq. 3.1
    assert s.fluid_size == (10 * s.dx,) * 3


def test_the_scene_files_choices_are_the_models():
    """A file's SPH choices allow the model's tables, in their order (the viscosity and
    the walls are spellings of the file alone)."""
    from particles.models import sph
    for line, choices in (('kernel = "wendland"', sph.KERNELS),
                          ('density = "continuity"', sph.DENSITY_MODES),
                          ('eos = "tait"', sph.EOSES)):
        key = line.split(" = ")[0]
        with pytest.raises(SceneError) as info:
            parse_scene(SPH.replace(line, f'{key} = "x"'), "x.toml")
        assert str(info.value).endswith("allowed: " + ", ".join(repr(c) for c in choices))
    for key, choices in (("integrator", sph.INTEGRATORS), ("precision", sph.PRECISIONS)):
        with pytest.raises(SceneError) as info:
            parse_scene(SPH + f'{key} = "x"\n', "x.toml")
        assert "allowed: " + ", ".join(repr(c) for c in choices) in str(info.value)


def test_an_sph_file_runs(tmp_path):
    scene = load_scene(write(tmp_path, SPH))
    assert scene.model_flags()["PARTICLES_SPH_WALLS"] == 1
    system = scene.create_model("numpy")
    assert system.n == scene.num_particles
    system.step()


def test_a_fixed_dt_past_the_limit_runs_only_when_the_file_asks():
    limit = parse_scene(SPH, "x.toml").sph.stable_dt()
    fast = SPH.replace("end_time = 0.1", f"end_time = 0.1\ndt = {3 * limit!r}")
    with pytest.raises(SceneError) as info:
        parse_scene(fast, "x.toml")
    assert "above the stable limit" in str(info.value) and "allow_unstable_dt" in str(info.value)
    scene = parse_scene(fast.replace("end_time = 0.1", "end_time = 0.1\nallow_unstable_dt = true"),
                        "x.toml").sph
    assert scene.allow_unstable_dt and scene.fixed_dt == pytest.approx(3 * limit)
    with pytest.raises(SceneError, match="allow_unstable_dt"):
        parse_scene(fast.replace("end_time = 0.1", 'end_time = 0.1\nallow_unstable_dt = "yes"'),
                    "x.toml")


def test_the_random_scene_is_the_samples_key_2_at_the_start():
    from particles import ParticleSystem
    sample = ParticleSystem(16384, 64, backend="numpy")
    sample.reset("grid")    # the program's start
    sample.reset("random")  # key 2
    ours = load_scene("random").create_model("numpy")
    np.testing.assert_array_equal(ours.get_array("position"), sample.get_array("position"))


def test_the_readme_lists_the_scenes_as_the_command_does(capsys):
    """The README's `$ particles scenes` block is the command's output, scene for scene."""
    from pathlib import Path
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = readme.split("$ particles scenes\n", 1)[1].split("```", 1)[0]
    assert main(["scenes"]) == 0
    assert block == capsys.readouterr().out
