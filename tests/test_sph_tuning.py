"""SPH settings changed while a scene runs (the desktop program's sliders): SPHSystem's
``parameters()`` and ``retune``, on the NumPy backend with a small dam break."""
from __future__ import annotations

import math

import numpy as np
import pytest

from particles.models.sph import SPHScene, SPHSystem
from particles.models.sph.flags import model_flags
from particles.scene import load_scene


def small_dambreak(**changes) -> SPHScene:
    """The built-in dam break at a coarse spacing: about 300 particles."""
    return load_scene("dambreak").sph.replace(dx=0.146 / 6, **changes)


@pytest.fixture
def system():
    return SPHSystem(small_dambreak(), backend="numpy")


def values(model) -> dict:
    return {name: entry[0] for name, entry in model.parameters().items()}


def test_the_panel_holds_the_scenes_sph_settings(system):
    scene = system.scene
    assert values(system) == {
        "CFL number": 0.2, "fixed dt": 0.0, "viscosity alpha": 0.1, "delta-SPH": 0.1,
        "gravity": 9.8, "sound-speed coef": pytest.approx(10 * math.sqrt(2))}
    for name, (value, low, high, step, _setter) in system.parameters().items():
        assert low <= value <= high and 0 < step < high - low, name
    # the fixed step's range reaches past the stable limit at CFL 0.2: the limit is checked
    top = system.parameters()["fixed dt"][2]
    assert top > scene.stable_dt()
    assert system.parameter_units["gravity"] == "m/s^2"


def test_a_summation_scene_has_no_delta_sph():
    scene = load_scene("thesis-tank").sph
    names = set(SPHSystem(scene, backend="numpy").parameters())
    assert "delta-SPH" not in names
    assert "sound speed" in names and "sound-speed coef" not in names  # c0 = 100 m/s given


def test_gravity_acts_on_the_running_model(system):
    other = SPHSystem(small_dambreak(), backend="numpy")
    for model in (system, other):
        model.advance(2)
    setter = system.parameters()["gravity"][4]
    assert setter(12.0) is None
    assert system.params.gravity.y == pytest.approx(-12.0)
    assert system._backend.params.gravity.y == pytest.approx(-12.0)  # uploaded to the backend
    # c0 = coef sqrt(g H) follows the gravity (DualSPHysics's coefsound), and so does Tait's B
    assert system.params.soundSpeed == pytest.approx(other.params.soundSpeed * math.sqrt(12 / 9.8),
                                                     rel=1e-6)
    assert system.params.taitB > other.params.taitB
    for model in (system, other):
        model.advance(1)
    fluid = system.particles.ptype == 0
    vy_tuned = system.velocities()[fluid, 1]
    vy_plain = other.velocities()[fluid, 1]
    assert vy_tuned.mean() < vy_plain.mean()  # falls faster


def test_viscosity_delta_and_sound_speed_reach_simparams(system):
    p = system.parameters()
    p["viscosity alpha"][4](0.3)
    p["delta-SPH"][4](0.05)
    c0 = system.scene.c0
    p["sound-speed coef"][4](20.0)
    assert system.params.viscAlpha == pytest.approx(0.3)
    assert system.params.deltaSPH == pytest.approx(0.05)
    assert system.params.soundSpeed == pytest.approx(c0 * 20.0 / (10 * math.sqrt(2)), rel=1e-6)
    assert values(system)["viscosity alpha"] == 0.3
    # the faster sound speed shortens the CFL step
    system.advance(1)
    assert system.last_dt == pytest.approx(0.2 * system.scene.h / system.scene.c0, rel=1e-5)


def test_the_cfl_number_sets_the_step(system):
    system.parameters()["CFL number"][4](0.1)
    assert system.max_dt() == pytest.approx(0.1 * system.scene.h / system.scene.c0)
    system.advance(1)
    assert system.last_dt == pytest.approx(0.1 * system.scene.h / system.scene.c0, rel=1e-5)


def test_a_fixed_dt_above_the_stable_limit_is_clamped_with_a_note(system):
    setter = system.parameters()["fixed dt"][4]
    limit = system.scene.stable_dt()
    assert setter(0.5 * limit) is None
    system.advance(1)
    assert system.last_dt == pytest.approx(0.5 * limit, rel=1e-6)
    note = setter(3.0 * limit)
    assert note is not None and "above the stable limit" in note and f"{limit:.4g}" in note
    assert values(system)["fixed dt"] == pytest.approx(limit)
    system.advance(1)
    assert system.last_dt == pytest.approx(limit, rel=1e-6)
    # a stronger gravity lowers the limit below the fixed step: clamped again
    note = system.parameters()["sound-speed coef"][4](2 * 10 * math.sqrt(2))
    assert note is not None and values(system)["fixed dt"] == pytest.approx(limit / 2)
    # a scene that allows a step past the limit keeps the step it is given
    assert system.retune(allow_unstable_dt=True, fixed_dt=3.0 * limit) is None
    assert values(system)["fixed dt"] == pytest.approx(3.0 * limit)
    # 0: back to the CFL step
    assert system.parameters()["fixed dt"][4](0.0) is None
    assert system.scene.fixed_dt is None


def test_a_term_compiled_out_is_refused_and_nothing_changes():
    scene = small_dambreak(visc_alpha=0.0)
    # as a scene file builds it: the kernels hold only the terms the scene uses
    system = SPHSystem(scene, backend="numpy", defines=model_flags(scene))
    assert not system.flags["PARTICLES_SPH_VISCOSITY"]
    before = system.scene
    with pytest.raises(ValueError, match="visc_alpha must stay 0: this scene's kernels"):
        system.parameters()["viscosity alpha"][4](0.2)
    assert system.scene == before and system.params.viscAlpha == 0.0


def test_colour_ranges_follow_the_scene(system):
    scene = system.scene
    low, high = system.field_range("density")
    assert low < scene.rest_density < high
    low, high = system.field_range("pressure")
    assert low < 0 < scene.rest_density * scene.gravity * scene.fluid_height < high
    assert system.field_range("speed")[0] == 0.0
    with pytest.raises(ValueError, match="colour field must be one of"):
        system.field_range("index")
    np.testing.assert_equal(system.positions()[:, 3], 1.0)
