"""Periodic axes for DEM ([domain] periodic, PARTICLES_DEM_PERIODIC) on the NumPy reference:
a pair across a periodic face collides as the same pair side by side, particles wrap
instead of bouncing, a gas in a box periodic on every axis keeps its count and momentum,
and with no axis periodic the flag changes no bit."""
from __future__ import annotations

import numpy as np
import pytest

from particles.models.dem import ParticleSystem
from particles.scene import SceneError, parse_scene

F = np.float32
R = 1.0 / 64.0
GAS = """
[scene]
name = "gas"
model = "dem"
[domain]
grid_size = 64
periodic = ["x", "y", "z"]
[time]
dt = 0.5
steps = 40
[[block]]
type = "random"
count = 3000
[dem]
gravity = [0.0, 0.0, 0.0]
[collider]
enabled = false
"""


def _pair(periodic, a, b, va=(0, 0, 0), vb=(0, 0, 0)):
    """Two particles at a and b (velocities va, vb), one step of dt = 0 with no gravity
    (positions stay, the collision alone changes the velocities); the new velocities."""
    s = ParticleSystem(2, 64, backend="numpy", periodic=periodic, cuda_graph=False)
    s.set_gravity((0.0, 0.0, 0.0))
    s.set_collider_radius(0.0)
    s.set_array("position", np.array([[*a, 1.0], [*b, 1.0]], F))
    s.set_array("velocity", np.array([[*va, 0.0], [*vb, 0.0]], F))
    s.update(0.0)
    return s.get_array("velocity")[:, :3]


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_a_pair_across_a_periodic_face_collides_as_if_adjacent(axis):
    gap = 1.0 / 256.0  # dyadic: the image 1 + gap and the distances are exact
    a, b = np.zeros(3), np.zeros(3)
    a[axis], b[axis] = 1.0 - gap, -1.0 + gap       # 2 gap apart through the face
    va, vb = (0.001, -0.002, 0.003), (-0.003, 0.001, 0.002)
    across = _pair(("x", "y", "z")[axis:axis + 1], a, b, va, vb)
    a2, b2 = np.zeros(3), np.zeros(3)
    a2[axis], b2[axis] = -gap, gap                  # the same pair in the middle of the box
    adjacent = _pair(("x", "y", "z")[axis:axis + 1], a2, b2, va, vb)
    np.testing.assert_array_equal(across, adjacent)
    assert np.abs(across - np.array([va, vb], F)).max() > 1e-4  # they did push each other
    # without the axis they are 2 - 2 gap apart: each moves as it would alone (walls only)
    far = np.full(3, 0.5)
    walled = _pair((), a, b, va, vb)
    alone = [_pair((), a, far, va)[0], _pair((), far, b, (0, 0, 0), vb)[1]]
    np.testing.assert_array_equal(walled, np.array(alone))


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_the_collider_pushes_across_a_periodic_face(axis):
    """The sphere repeats with the box: a particle near one face feels the collider sitting
    near the opposite face as the same sphere one period over; with walls, nothing."""
    def pushed(periodic, centre_on_axis):
        s = ParticleSystem(1, 64, backend="numpy", periodic=periodic, cuda_graph=False)
        s.set_gravity((0.0, 0.0, 0.0))
        centre = np.zeros(3)
        centre[axis] = centre_on_axis
        s.set_collider_radius(0.1)
        s.set_collider_pos(centre)
        pos = np.zeros((1, 4), F)
        pos[0, 3], pos[0, axis] = 1.0, 1.0 - 2 * R   # 0.081 from the sphere's image
        s.set_array("position", pos)
        s.update(0.0)
        return s.get_array("velocity")[0, :3]
    name = ("x", "y", "z")[axis:axis + 1]
    across = pushed(name, -0.95)
    assert across[axis] < -1e-3                     # pushed away from the image at 1.05
    np.testing.assert_allclose(across, pushed((), 1.05), rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(pushed((), -0.95), np.zeros(3, F))


def test_a_particle_leaving_a_periodic_face_comes_in_at_the_other():
    s = ParticleSystem(1, 64, backend="numpy", periodic=("x",), cuda_graph=False)
    s.set_gravity((0.0, 0.0, 0.0))
    s.set_collider_radius(0.0)
    s.set_array("position", np.array([[0.99, 0.99, 0.0, 1.0]], F))
    s.set_array("velocity", np.array([[0.02, 0.02, 0.0, 0.0]], F))
    s.update(1.0)
    p, v = s.get_array("position")[0], s.get_array("velocity")[0]
    assert p[0] == pytest.approx(-0.99, abs=1e-6) and v[0] == F(0.02)   # x wrapped
    assert p[1] == F(1.0 - R) and v[1] == F(0.02) * F(-0.5)            # y still a wall


def test_a_gas_periodic_on_every_axis_keeps_its_count_and_momentum():
    scene = parse_scene(GAS)
    s = scene.create_model("numpy", cuda_graph=False)
    rng = np.random.default_rng(7)
    vel = np.zeros((scene.num_particles, 4), F)
    vel[:, :3] = rng.normal(0.0, 0.01, (scene.num_particles, 3))
    s.set_array("velocity", vel)
    p0 = s.get_array("velocity")[:, :3].astype(np.float64).sum(axis=0)
    travelled = np.zeros(3)
    for _ in range(scene.steps):
        before = s.get_array("position")[:, :3].astype(np.float64)
        s.step()
        after = s.get_array("position")[:, :3].astype(np.float64)
        travelled = np.maximum(travelled, np.abs(after - before).max(axis=0))
    pos = s.get_array("position")[:, :3]
    assert np.isfinite(pos).all() and (pos >= -1.0).all() and (pos <= 1.0).all()
    assert s.lost(pos) == 0 and len(pos) == scene.num_particles
    assert (travelled > 1.5).all()  # some particle wrapped on each axis
    p1 = s.get_array("velocity")[:, :3].astype(np.float64).sum(axis=0)
    np.testing.assert_allclose(p1, p0, atol=1e-5 * np.abs(vel[:, :3]).sum())


def test_the_flag_without_a_periodic_axis_changes_no_bit():
    scene = parse_scene(GAS.replace('periodic = ["x", "y", "z"]', "").replace(
        "gravity = [0.0, 0.0, 0.0]", "gravity = [0.0, -0.0003, 0.0]"))
    plain = scene.create_model("numpy", cuda_graph=False)
    flagged = ParticleSystem(scene.num_particles, 64, backend="numpy", cuda_graph=False,
                             defines={**scene.model_flags(), "PARTICLES_DEM_PERIODIC": 1})
    flagged.set_gravity((0.0, -0.0003, 0.0))
    flagged.set_collider_radius(0.0)
    flagged.set_array("position", plain.get_array("position"))
    flagged.set_array("velocity", plain.get_array("velocity"))
    for _ in range(10):
        plain.step()
        flagged.step()
    for name in ("position", "velocity"):
        np.testing.assert_array_equal(plain.get_array(name), flagged.get_array(name))


@pytest.mark.parametrize("change, words", [
    ('periodic = ["x", "y", "z"]', ["periodic", "grid side x", "1 / N"]),
    ('periodic = ["x", "x"]', ["periodic", "distinct axes"]),
    ('periodic = ["w"]', ["periodic", "distinct axes"]),
])
def test_bad_periodic_keys_are_refused_in_one_line(change, words):
    text = GAS.replace("grid_size = 64", "grid_size = 32").replace(
        'periodic = ["x", "y", "z"]', change)
    with pytest.raises(SceneError) as err:
        parse_scene(text)
    assert "\n" not in str(err.value)
    for w in words:
        assert w in str(err.value), (w, str(err.value))


def test_a_periodic_scene_builds_with_its_flag():
    scene = parse_scene(GAS)
    assert scene.model_flags()["PARTICLES_DEM_PERIODIC"] == 1
    model = scene.create_model("numpy")
    assert model.periodic_axes == (True, True, True)
    assert (model.params.sphPeriodX, model.params.sphPeriodY, model.params.sphPeriodZ) == \
        (2.0, 2.0, 2.0)
    with pytest.raises(ValueError, match="PARTICLES_DEM_PERIODIC"):
        ParticleSystem(4, 64, backend="numpy", periodic=("x",),
                       defines={"PARTICLES_DEM_PERIODIC": 0})
