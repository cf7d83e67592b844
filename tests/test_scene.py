"""Scene files: built-ins load, bad files give one clear line naming the key and exit 2."""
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
    assert scene.model_flags() == {"PARTICLES_COLLIDER": 1}
    ours = scene.create_system("numpy")
    sample = ParticleSystem(16384, 64, backend="numpy")
    sample.reset("grid")
    np.testing.assert_array_equal(ours.get_array("position"), sample.get_array("position"))
    assert ours.params.to_bytes() == sample.params.to_bytes()


def test_a_scene_without_collider_leaves_its_term_out():
    scene = load_scene("sphere-drop")
    assert scene.model_flags() == {"PARTICLES_COLLIDER": 0}
    system = scene.create_system("numpy")
    assert "-DPARTICLES_COLLIDER=0" in system.model_options


def test_a_box_block_from_a_file(tmp_path):
    scene = load_scene(write(tmp_path, GOOD))
    assert scene.num_particles == 16 ** 3
    pos = scene.create_system("numpy").get_array("position")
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
    "too many particles": (GOOD.replace('type = "box"', 'type = "grid"\ncount = 2000000000')
                           .replace("min = [-0.5, -0.5, -0.5]\nmax = [0.5, 0.5, 0.5]\n"
                                    "spacing = 0.0625\n", ""),
                           ["[[block]] 1 count = 2000000000", "2000000000 particles need", "GiB of host memory",
                            "allowed: at most"]),
    "unknown key": (GOOD.replace("dt = 0.5", "dt = 0.5\nsteps_ = 3"),
                    ["[time] steps_ = 3", "unknown key", "allowed: dt"]),
    "not toml": ("[scene\nname=", ["not valid TOML"]),
    "unknown table": (GOOD + "[dme]\nspring = 1.0\n", ["[dme]: unknown table", "[dem]"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scene_files_name_the_key_and_exit_2(tmp_path, capsys, case):
    text, words = BAD[case]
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
    with pytest.raises(SceneError, match="one grid or random block"):
        load_scene("sphere-drop").with_overrides(num_particles=10)
