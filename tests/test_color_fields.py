"""Colour by a field: a field the scene does not have is refused, naming those it has, before
any step is taken or any window opened (snapshot, gui)."""
from __future__ import annotations

import pytest

from particles.cli import main
from particles.models.dem import ParticleSystem
from particles.models.sph import SPHSystem
from particles.scene import load_scene


@pytest.fixture
def no_steps(monkeypatch):
    """A refusal must come before the steps: stepping fails the test."""
    def stepped(*_args, **_kwargs):
        raise AssertionError("the scene was stepped before the colour field was checked")
    monkeypatch.setattr(ParticleSystem, "advance", stepped)
    monkeypatch.setattr(SPHSystem, "advance", stepped)


@pytest.mark.parametrize("command", ["snapshot", "gui"])
@pytest.mark.parametrize("scene, field, has", [
    ("default", "pressure", "index, speed"),
    ("default", "density", "index, speed"),
    ("dambreak", "index", "speed, density, pressure"),
])
def test_a_field_the_scene_lacks_is_refused(tmp_path, capsys, no_steps, command, scene, field,
                                            has):
    out = tmp_path / "shot.png"
    argv = [command, scene, "--color", field, "--backend", "numpy"]
    argv += ["--out", str(out), "--steps", "1000"] if command == "snapshot" else \
        ["--max-frames", "1"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    model = load_scene(scene).model.upper()
    assert f"scene '{scene}' ({model}) has no field '{field}' to colour by; it has {has}" in err
    assert not out.exists()


def test_the_scenes_fields_are_its_models():
    for name in ("default", "dambreak", "hydrostatic"):
        scene = load_scene(name)
        assert scene.color_fields == tuple(scene.create_model("numpy").color_fields)
        for field in scene.color_fields:
            assert scene.check_color_field(field) == field


def test_the_desktop_program_refuses_a_field_its_model_lacks():
    """ParticlesApp.set_color_field (keys, --color) checks the running model's fields."""
    from particles.render.looks import check_model_color
    system = load_scene("default").with_overrides(num_particles=64).create_model("numpy")
    assert check_model_color(system, "speed") == "speed"
    with pytest.raises(ValueError, match=r"DEM scene has no field 'pressure' .* index, speed"):
        check_model_color(system, "pressure")
