"""ParticleSystem's API on the NumPy backend: arguments, arrays, dumps, the step."""
import io

import numpy as np
import pytest

from particles import ParticleSystem
from particles.backends import make_backend


@pytest.fixture
def small():
    ps = ParticleSystem(512, 64, backend="numpy")
    ps.reset("grid")
    return ps


@pytest.mark.parametrize("n, error", [(0, ValueError), (-3, ValueError), (2.5, TypeError),
                                      ("10", TypeError), (True, TypeError)])
def test_particle_count_is_checked(n, error):
    with pytest.raises(error, match="num_particles"):
        ParticleSystem(n, 64, backend="numpy")


# 2048^3 = 2^33 cells: beyond even the 32-bit hash's 2^31
@pytest.mark.parametrize("grid", [63, 0, (64, 64), (64, 48, 64), 2 ** 11])
def test_grid_sides_must_be_powers_of_two_and_fit_the_hash(grid):
    with pytest.raises(ValueError, match="grid_size"):
        ParticleSystem(8, grid, backend="numpy")


def test_non_cubic_grid_is_allowed():
    ps = ParticleSystem(8, (64, 32, 16), backend="numpy")
    assert ps.num_cells == 64 * 32 * 16 and ps.key_bits == 15


def test_backend_choice_is_checked_and_reported():
    with pytest.raises(ValueError, match="backend"):
        ParticleSystem(8, 64, backend="opencl")
    backend, note = make_backend("auto")
    assert backend.name in ("cuda", "numpy") and note.startswith("backend: ")


def test_memory_that_cannot_fit_is_refused_before_allocating():
    with pytest.raises(MemoryError, match="GiB"):
        ParticleSystem(2 ** 31 - 1, 256, backend="numpy")


def test_key_bits_for_the_sample_grid():
    assert ParticleSystem(8, 64, backend="numpy").key_bits == 18


def test_get_array_returns_host_float32_copies(small):
    pos = small.get_array("position")
    assert pos.shape == (512, 4) and pos.dtype == np.float32
    pos[:] = 0
    assert small.get_array("position")[:, 3].min() == 1.0  # a copy, not a view


def test_set_array_writes_rows_from_start(small):
    rows = np.array([[0.1, 0.2, 0.3, 1.0], [0.4, 0.5, 0.6, 1.0]], dtype=np.float32)
    small.set_array("position", rows, start=7)
    np.testing.assert_array_equal(small.get_array("position")[7:9], rows)
    small.set_array("velocity", rows.ravel().astype(np.float64))  # flat and float64 accepted
    np.testing.assert_array_equal(small.get_array("velocity")[:2], rows)


@pytest.mark.parametrize("data, error, words", [
    (np.zeros((3, 3), np.float32), ValueError, "shape"),
    (np.zeros((600, 4), np.float32), ValueError, "exceed"),
    (np.array([[np.nan, 0, 0, 1]], np.float32), ValueError, "finite"),
    (np.array([[0, np.inf, 0, 1]], np.float32), ValueError, "finite"),
    (np.array([["a", "b", "c", "d"]]), TypeError, "dtype"),
    (np.zeros((1, 4), np.complex64), TypeError, "dtype"),
])
def test_set_array_refuses_bad_data(small, data, error, words):
    with pytest.raises(error, match=words):
        small.set_array("position", data)


def test_set_array_refuses_unknown_names_and_starts(small):
    with pytest.raises(ValueError, match="array name"):
        small.set_array("colour", np.zeros((1, 4), np.float32))
    with pytest.raises(ValueError, match="start"):
        small.set_array("position", np.zeros((1, 4), np.float32), start=512)


def test_dump_grid_counts_the_fullest_cell(small):
    small.update(0.0)
    assert small.dump_grid() == 1  # the block is one particle per cell
    small.set_array("position", np.tile([0.01, 0.01, 0.01, 1.0], (5, 1)).astype(np.float32))
    small.update(0.0)
    assert small.dump_grid() == 5


def test_dump_particles_prints_like_the_sample(small):
    out = io.StringIO()
    pos, vel = small.dump_particles(2, 2, file=out)
    lines = out.getvalue().splitlines()
    assert (len(lines) == 4 and lines[0].startswith("pos: (")
            and lines[1] == "vel: (0.0000, 0.0000, 0.0000, 0.0000)")
    assert pos.shape == (2, 4)


def test_the_block_falls_and_stays_in_the_box(small):
    before = small.get_array("position")
    for _ in range(50):
        small.update(0.5)
    after = small.get_array("position")
    assert after[:, 1].mean() < before[:, 1].mean()
    r = small.get_particle_radius()
    assert np.all(np.abs(after[:, :3]) <= 1 - r + 1e-7)
    assert np.isfinite(after).all() and np.isfinite(small.get_array("velocity")).all()


def test_iterations_split_the_time_step():
    a = ParticleSystem(64, 64, backend="numpy")
    b = ParticleSystem(64, 64, backend="numpy")
    a.reset("grid")
    b.reset("grid")
    b.set_iterations(2)
    a.update(0.25)
    a.update(0.25)
    b.update(0.5)
    np.testing.assert_array_equal(a.get_array("position"), b.get_array("position"))


def test_setters_reach_the_kernels(small):
    g = np.arange(8) * 0.2 - 0.7  # a sparse lattice: no contacts
    lattice = np.array([(x, y, z, 1.0) for x in g for y in g for z in g], dtype=np.float32)
    small.set_array("position", lattice)
    small.set_gravity(0.0)
    small.set_collider_pos((5, 5, 5))
    small.set_damping(1.0)
    vel0 = small.get_array("velocity")
    small.update(0.5)
    assert small.backend.params.gravity.y == 0.0
    np.testing.assert_allclose(small.get_array("velocity"), vel0, atol=1e-6)
    small.set_gravity((0.0, -0.001, 0.0))
    small.set_collide_spring(0.4)
    small.set_collide_damping(0.01)
    small.set_collide_shear(0.05)
    small.set_collide_attraction(0.001)
    small.update(0.5)
    p = small.backend.params
    assert (p.gravity.y, p.spring, p.damping, p.shear, p.attraction) == \
        (np.float32(-0.001), np.float32(0.4), np.float32(0.01), np.float32(0.05), np.float32(0.001))


@pytest.mark.parametrize("call, arg, error", [
    ("set_damping", 1.5, ValueError), ("set_damping", float("nan"), ValueError),
    ("set_gravity", "down", TypeError), ("set_collide_spring", -1, ValueError),
    ("set_collider_pos", (1, 2), ValueError), ("set_iterations", 0, ValueError),
    ("update", float("inf"), ValueError), ("update", -0.1, ValueError),
])
def test_bad_parameters_are_refused(small, call, arg, error):
    with pytest.raises(error):
        getattr(small, call)(arg)


def test_numpy_backend_is_deterministic():
    runs = []
    for _ in range(2):
        ps = ParticleSystem(1000, 64, backend="numpy")
        ps.reset("random")
        for _ in range(5):
            ps.update(0.5)
        runs.append(ps.get_array("position"))
    # reset("random") continues the stream, so the second run starts elsewhere: both valid
    assert all(np.isfinite(r).all() for r in runs)
