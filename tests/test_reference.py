"""The NumPy reference functions on hand-made cases (the oracle must be right first)."""
import numpy as np
import pytest

from particles.backends.reference import EMPTY_CELL, ReferenceBackend
from particles.params import Float3, SimParams

F = np.float32
R = 1.0 / 64.0          # the sample's particle radius
CELL = 2 * R            # cell size = one diameter


@pytest.fixture
def ref():
    b = ReferenceBackend()
    b.set_parameters(SimParams.defaults(16, (64, 64, 64)))
    return b


def hash_of(ref, *points):
    pos = np.array([[x, y, z, 1.0] for x, y, z in points], dtype=F)
    h = np.empty(len(points), dtype=np.uint32)
    i = np.empty(len(points), dtype=np.uint32)
    ref.calc_hash(h, i, pos, len(points))
    np.testing.assert_array_equal(i, np.arange(len(points)))
    return h.tolist()


def cell(x, y, z):
    return z * 64 * 64 + y * 64 + x


# -- calcHash ------------------------------------------------------------------

def test_hash_of_cell_corners_and_interiors(ref):
    assert hash_of(ref, (-1, -1, -1), (-1 + 0.5 * CELL, -1 + 1.5 * CELL, -1 + 2.5 * CELL)) == \
        [cell(0, 0, 0), cell(0, 1, 2)]


def test_a_point_on_a_cell_face_belongs_to_the_upper_cell(ref):
    face = -1 + CELL  # exactly representable: -0.96875
    assert hash_of(ref, (face, -1, -1), (-1, face, -1), (-1, -1, face), (0.0, 0.0, 0.0)) == \
        [cell(1, 0, 0), cell(0, 1, 0), cell(0, 0, 1), cell(32, 32, 32)]


def test_negative_grid_coordinates_wrap_to_the_far_side(ref):
    assert hash_of(ref, (-1.01, -1, -1), (-1, -1 - 3 * CELL + 1e-4, -1)) == \
        [cell(63, 0, 0), cell(0, 61, 0)]


def test_the_grid_wraps_at_its_far_edge(ref):
    assert hash_of(ref, (1.0, -1, -1), (1.0 - 1e-6, 1.0 + CELL, -1)) == \
        [cell(0, 0, 0), cell(63, 1, 0)]


def test_far_and_non_finite_positions_saturate_like_cuda(ref):
    # CUDA's float -> int conversion saturates and maps NaN to 0; the mask then wraps
    h = hash_of(ref, (1e30, -1, -1), (-1e30, -1, -1), (np.nan, -1, -1))
    assert h == [cell(63, 0, 0), cell(0, 0, 0), cell(0, 0, 0)]


# -- reorderDataAndFindCellStart -----------------------------------------------

def reorder(ref, hashes, num_cells=16):
    n = len(hashes)
    hashes = np.array(hashes, dtype=np.uint32)
    index = np.arange(n, dtype=np.uint32)[::-1].copy()
    pos = np.arange(4 * n, dtype=F).reshape(n, 4)
    vel = -pos
    start = np.full(num_cells, 123, dtype=np.uint32)
    end = np.full(num_cells, 456, dtype=np.uint32)
    spos = np.full((n, 4), np.nan, dtype=F)
    svel = np.full((n, 4), np.nan, dtype=F)
    ref.reorder_data_and_find_cell_start(start, end, spos, svel, hashes, index, pos, vel, n,
                                         num_cells)
    np.testing.assert_array_equal(spos, pos[index])
    np.testing.assert_array_equal(svel, vel[index])
    return start, end


def test_cell_start_and_end_of_a_known_sorted_list(ref):
    start, end = reorder(ref, [2, 2, 5, 5, 5, 9])
    for c, (s, e) in {2: (0, 2), 5: (2, 5), 9: (5, 6)}.items():
        assert (start[c], end[c]) == (s, e)
    empty = [c for c in range(16) if c not in (2, 5, 9)]
    assert (start[empty] == EMPTY_CELL).all()


def test_every_cell_empty_but_one_that_holds_every_particle(ref):
    start, end = reorder(ref, [7] * 1000)
    assert (start[7], end[7]) == (0, 1000)
    assert (np.delete(start, 7) == EMPTY_CELL).all()


def test_one_particle_per_cell_including_the_first_and_last_cells(ref):
    start, end = reorder(ref, [0, 3, 15])
    assert [(start[c], end[c]) for c in (0, 3, 15)] == [(0, 1), (1, 2), (2, 3)]


# -- integrate -------------------------------------------------------------------

@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("side", [+1, -1])
def test_integrate_clamps_on_every_face_and_reverses_half_the_speed(ref, axis, side):
    params = SimParams.defaults(1, (64, 64, 64))
    params.gravity = Float3(0, 0, 0)
    ref.set_parameters(params)
    pos = np.zeros((1, 4), dtype=F)
    vel = np.zeros((1, 4), dtype=F)
    pos[0, axis] = side * 0.99
    vel[0, axis] = side * 0.1
    pos[0, 3], vel[0, 3] = 7.0, 3.0  # w is carried through
    ref.integrate_system(pos, vel, 1.0, 1)
    assert pos[0, axis] == F(side) * (F(1.0) - F(R))
    assert vel[0, axis] == F(side * 0.1) * F(-0.5)
    others = [k for k in range(3) if k != axis]
    assert (pos[0, others] == 0).all() and (vel[0, others] == 0).all()
    assert (pos[0, 3], vel[0, 3]) == (7.0, 3.0)


def test_integrate_in_free_flight_is_explicit_euler_with_gravity_and_damping(ref):
    params = SimParams.defaults(1, (64, 64, 64))
    params.globalDamping = 0.5
    ref.set_parameters(params)
    pos = np.array([[0.1, 0.2, 0.3, 1]], dtype=F)
    vel = np.array([[0.01, 0.0, -0.02, 0]], dtype=F)
    ref.integrate_system(pos, vel, 0.5, 1)
    v = ((np.array([0.01, 0.0, -0.02], dtype=F) + np.array([0, -0.0003, 0], dtype=F) * F(0.5))
         * F(0.5))
    np.testing.assert_array_equal(vel[0, :3], v)
    np.testing.assert_array_equal(pos[0, :3], np.array([0.1, 0.2, 0.3], dtype=F) + v * F(0.5))


# -- collideSpheres ----------------------------------------------------------------

def spheres(ref, pos_b, vel_b, attraction=0.0, pos_a=(0, 0, 0), vel_a=(0, 0, 0)):
    f = ref.collide_spheres(np.array(pos_a, F), np.array(pos_b, F), np.array(vel_a, F),
                            np.array(vel_b, F), F(R), F(R), F(attraction))
    return f.astype(np.float64)


def test_spheres_apart_or_exactly_touching_feel_nothing(ref):
    assert (spheres(ref, (0.05, 0, 0), (1, 1, 1)) == 0).all()
    assert (spheres(ref, (2 * R, 0, 0), (1, 1, 1)) == 0).all()  # dist == collideDist: no force


def test_overlapping_spheres_spring_apart(ref):
    f = spheres(ref, (0.03, 0, 0), (0, 0, 0))
    np.testing.assert_allclose(f, [-0.5 * (2 * R - 0.03), 0, 0], rtol=1e-6)


def test_dashpot_shear_and_attraction_by_hand(ref):
    # B overlaps A along +x and moves with (0.1, 0.2, 0): normal part 0.1, tangential (0, 0.2, 0)
    f = spheres(ref, (0.03, 0, 0), (0.1, 0.2, 0.0), attraction=0.05)
    spring = -0.5 * (2 * R - 0.03)
    expected = [spring + 0.02 * 0.1 + 0.1 * 0.0 + 0.05 * 0.03,
                0.02 * 0.2 + 0.1 * 0.2,
                0.0]
    np.testing.assert_allclose(f, expected, rtol=1e-6, atol=1e-9)


def test_the_force_on_a_diagonal_contact_is_along_the_line_of_centres(ref):
    d = 0.02 / np.sqrt(3)
    f = spheres(ref, (d, d, d), (0, 0, 0))
    mag = 0.5 * (2 * R - 0.02)
    np.testing.assert_allclose(f, [-mag / np.sqrt(3)] * 3, rtol=1e-5)


def test_coincident_centres_give_no_force_instead_of_nan(ref):
    assert (spheres(ref, (0, 0, 0), (1, 0, 0)) == 0).all()


# -- collide over the grid ------------------------------------------------------------

def test_collide_pairs_two_particles_and_writes_unsorted_slots(ref):
    params = SimParams.defaults(3, (64, 64, 64))
    params.colliderPos = Float3(5, 5, 5)  # out of the way
    ref.set_parameters(params)
    # particle 0 and 2 overlap across a cell face; particle 1 is far away
    pos = np.array([[0.0, 0.0, 0.0, 1], [0.5, 0.5, 0.5, 1], [0.02, 0.0, 0.0, 1]], dtype=F)
    vel = np.zeros((3, 4), dtype=F)
    h = np.empty(3, np.uint32)
    i = np.empty(3, np.uint32)
    ref.calc_hash(h, i, pos, 3)
    h, i = ref.sort_particles(h, i, 3)
    start, end = np.empty(64 ** 3, np.uint32), np.empty(64 ** 3, np.uint32)
    spos, svel = np.empty_like(pos), np.empty_like(vel)
    ref.reorder_data_and_find_cell_start(start, end, spos, svel, h, i, pos, vel, 3, 64 ** 3)
    new_vel = np.full((3, 4), np.nan, dtype=F)
    ref.collide(new_vel, spos, svel, i, start, end, 3, 64 ** 3)
    push = 0.5 * (2 * R - 0.02)
    np.testing.assert_allclose(new_vel[0], [-push, 0, 0, 0], rtol=1e-5)
    np.testing.assert_allclose(new_vel[2], [push, 0, 0, 0], rtol=1e-5)
    assert (new_vel[1] == 0).all()


def test_the_collider_pushes_a_particle_out(ref):
    params = SimParams.defaults(1, (64, 64, 64))
    ref.set_parameters(params)  # collider at (-1.2, -0.8, 0.8), radius 0.2
    pos = np.array([[-1.2 + 0.2, -0.8, 0.8, 1]], dtype=F)  # overlaps by one radius
    vel = np.zeros((1, 4), dtype=F)
    spos, svel = pos.copy(), vel.copy()
    start = np.full(64 ** 3, EMPTY_CELL, np.uint32)
    end = np.zeros(64 ** 3, np.uint32)
    out = np.empty_like(vel)
    ref.collide(out, spos, svel, np.array([0], np.uint32), start, end, 1, 64 ** 3)
    assert out[0, 0] > 0 and abs(out[0, 1]) < 1e-6 and out[0, 3] == 0
    np.testing.assert_allclose(out[0, 0], 0.5 * R, rtol=1e-4)


def test_sort_is_stable(ref):
    keys = np.array([3, 1, 3, 0, 1, 3], dtype=np.uint32)
    vals = np.arange(6, dtype=np.uint32)
    k, v = ref.sort_particles(keys, vals, 6)
    assert k.tolist() == [0, 1, 1, 3, 3, 3] and v.tolist() == [3, 1, 4, 0, 2, 5]
