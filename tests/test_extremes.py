"""The DEM system at the edges of its inputs, on the NumPy reference (issue 6's CPU half)."""
import numpy as np
import pytest

from particles import ParticleSystem

F = np.float32


def run(ps, steps=5, dt=0.5):
    for _ in range(steps):
        ps.update(dt)
    pos, vel = ps.get_array("position"), ps.get_array("velocity")
    assert np.isfinite(pos).all() and np.isfinite(vel).all()
    r = ps.get_particle_radius()
    assert (np.abs(pos[:, :3]) <= F(1.0) - F(r)).all()  # the walls hold every particle
    return pos, vel


@pytest.mark.parametrize("n", [1, 2, 17])
def test_tiny_counts_and_a_count_that_is_not_a_cube(n):
    ps = ParticleSystem(n, 64, backend="numpy")
    ps.reset("grid")
    pos, _ = run(ps)
    assert pos.shape == (n, 4)


def test_zero_particles_is_refused_with_the_allowed_range():
    with pytest.raises(ValueError, match=r"num_particles must be in \[1, "):
        ParticleSystem(0, 64, backend="numpy")


def test_every_particle_in_one_cell_and_on_one_point():
    ps = ParticleSystem(300, 64, backend="numpy")
    ps.set_array("position", np.tile([0.01, 0.01, 0.01, 1.0], (300, 1)).astype(F))
    ps.update(0.0)
    assert ps.dump_grid() == 300
    run(ps, steps=3)  # coincident centres give no force: no NaN


def test_particles_exactly_on_cell_faces_and_on_the_walls():
    r = 1.0 / 64.0
    faces = np.arange(-1 + 2 * r, 1, 8 * r)  # every fourth cell face, exactly representable
    walls = [-1 + r, 1 - r]
    pts = [(x, y, z, 1.0) for x in faces[::3] for y in walls for z in faces[::5]]
    ps = ParticleSystem(len(pts), 64, backend="numpy")
    ps.set_array("position", np.array(pts, dtype=F))
    run(ps, steps=3)


def test_positions_outside_the_world_are_clamped_not_lost():
    ps = ParticleSystem(4, 64, backend="numpy")
    far = np.array([[5, 0, 0, 1], [-7, 3, 0, 1], [0, 0, 1e30, 1], [-1e30, -1e30, 2, 1]], dtype=F)
    ps.set_array("position", far)
    pos, _ = run(ps, steps=1)
    assert (np.abs(pos[:, :3]) <= 1).all()


def test_large_speeds_stay_finite_and_inside():
    ps = ParticleSystem(512, 64, backend="numpy")
    ps.reset("random")
    ps.set_array("velocity", np.tile([1e3, -1e3, 1e3, 0], (512, 1)).astype(F))
    run(ps, steps=3)


@pytest.mark.parametrize("side", [3, 48, 100])
def test_grid_sides_that_are_not_powers_of_two_are_refused(side):
    with pytest.raises(ValueError, match="power of two"):
        ParticleSystem(8, side, backend="numpy")
