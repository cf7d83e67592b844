"""SPH's neighbour list with a skin on the GPU (PARTICLES_SPH_NEIGHBOUR_LIST) against the NumPy
twin on fresh random states, every output poisoned first: the list's build (counts, offsets,
slots: the same entries in the same order), the pair kernels walking it (densities, wall
pressures and mirrored velocities, forces, the shift's gradient), the largest displacement;
the validations with the list against the fast mode's errors without it; the step, rebuilds
included, allocates nothing."""
from __future__ import annotations

import os

import numpy as np
import pytest
from helpers import sph_twin as twin
from helpers.allocations import assert_allocates_nothing
from helpers.sph_states import LIST, build_list, listed_state

from particles.backends import cuda_status

usable, reason = cuda_status()
pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not usable, reason=f"no GPU: {reason}")]

if usable:
    import cupy as cp

    from particles.backends.cuda import CudaBackend

from particles import validation  # noqa: E402
from particles.backends.cellsort_plan import cell_scan_tiles  # noqa: E402
from particles.backends.ordered_bits import to_ordered_bits  # noqa: E402
from particles.scene import load_scene  # noqa: E402

SEED = int(os.environ.get("SPH_TEST_SEED", np.random.SeedSequence().entropy % 2 ** 31))
POISON = 0xDEADBEEF
# (periodic, dim, skin, n, random_state's or periodic_xy_state's options); the largest
# spans several scan tiles of counts (CELL_SCAN_TILE = 2048)
STATES = [("wendland 3D", (None, 3, 0.1, 20000, {})),
          ("cubic 2D", (None, 2, 0.2, 6000, {"kernel": "cubic"})),
          ("lucy 3D", (None, 3, 0.1, 8000, {"kernel": "lucy", "eos": "linear"})),
          ("z-periodic slab", ("z", 3, 0.05, 8000, {})),
          ("x-y periodic 3D", ("xy", 3, 0.05, 5000, {"kernel": "cubic", "moving_walls": True}))]


def _state(args):
    periodic, dim, skin, n, kw = args
    print(f"random state: SPH_TEST_SEED={SEED}")
    return listed_state(periodic, dim, skin, n=n, seed=SEED, **kw)


@pytest.mark.parametrize("args", [a for _, a in STATES], ids=[name for name, _ in STATES])
def test_the_list_build_matches_the_twin(args):
    _scene, radius, refs, st = _state(args)
    n = st["n"]
    count, offsets, entries = build_list(refs["cells"], st, radius)
    total = int(offsets[n])
    gpu = CudaBackend(dict(st["flags"], **{LIST: 1}))
    gpu.set_parameters(st["params"])
    d = twin.on_device(st)
    g_count = cp.full(n + 1, POISON, cp.uint32)
    g_count[n] = 0
    g_offsets = cp.full(n + 1, POISON, cp.uint32)
    tiles = cp.full(cell_scan_tiles(n + 1), POISON, cp.uint32)
    g_list = cp.full(total + 7, POISON, cp.uint32)
    gpu.sph_list_count(g_count, d["sorted_pos"], d["cell_start"], d["cell_end"], radius, n)
    gpu.sph_list_offsets(g_offsets, g_count, tiles, n)
    gpu.sph_list_fill(g_list, g_offsets, d["sorted_pos"], d["cell_start"], d["cell_end"],
                      radius, n)
    np.testing.assert_array_equal(cp.asnumpy(g_count), count)
    np.testing.assert_array_equal(cp.asnumpy(g_offsets), offsets)
    got = cp.asnumpy(g_list)
    np.testing.assert_array_equal(got[:total], entries[:total])  # the same order
    assert np.all(got[total:] == POISON)


@pytest.mark.parametrize("args", [a for _, a in STATES], ids=[name for name, _ in STATES])
def test_the_pair_kernels_walking_the_list_match_the_twin(args):
    _scene, radius, refs, st = _state(args)
    ref, n = refs["listed"], st["n"]
    _count, offsets, entries = build_list(refs["cells"], st, radius)
    listed = dict(st, cell_start=entries, cell_end=offsets)  # the list in the ranges' place
    gpu = CudaBackend(dict(st["flags"], **{LIST: 1}))
    gpu.set_parameters(st["params"])
    d = twin.on_device(listed)
    twin.assert_density_close(gpu, ref, listed, d)
    p, r, v = twin.wall_pressure_on_both(gpu, ref, listed, d)
    twin.assert_wall_pressure_close(d, p, r, v, vel_floor=1e-30)
    ga, gd, ra, rdr = twin.forces_on_both(gpu, ref, listed, d, walls=(p, r, v))
    twin.assert_forces_close(ga, gd, ra, rdr)
    grad = twin.nan((n, 4))
    gpu.sph_shift_grad(grad, d["sorted_pos"], d["sorted_mass"], d["sorted_rho"],
                       d["sorted_type"], d["index"], d["cell_start"], d["cell_end"], n)
    want = np.full((n, 4), np.nan, np.float32)
    ref.sph_shift_grad(want, st["sorted_pos"], st["sorted_mass"], r, st["sorted_type"],
                       st["index"], entries, offsets, n)
    got = cp.asnumpy(grad)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5 * np.abs(want).max())


@pytest.mark.parametrize("periodic", [None, "z"])
def test_the_largest_displacement_matches_the_twin(periodic):
    _scene, _radius, refs, st = _state((periodic, 3, 0.05, 30000, {}))
    ref, n = refs["listed"], st["n"]
    rng = np.random.default_rng(SEED)
    built = st["pos"].copy()
    pos = built.copy()
    pos[:, :3] += rng.normal(0.0, 1e-3, size=(n, 3)).astype(np.float32)
    vel = st["vel"]
    gpu = CudaBackend(dict(st["flags"], **{LIST: 1}))
    gpu.set_parameters(st["params"])
    for case in ("moved", "nan"):
        if case == "nan":
            pos[n // 2, 1] = np.nan
        want = np.zeros(1, np.uint32)
        ref.sph_list_displacement(want, pos, built, vel, st["ptype"], 2.5e-4, n)
        got = cp.zeros(1, cp.uint32)
        gpu.sph_list_displacement(got, cp.asarray(pos), cp.asarray(built), cp.asarray(vel),
                                  cp.asarray(st["ptype"]), 2.5e-4, n)
        np.testing.assert_array_equal(cp.asnumpy(got), want)
        if case == "nan":
            assert want[0] == to_ordered_bits([np.nan], np.float32)[0]
        else:
            assert want[0] > to_ordered_bits([1e-3], np.float32)[0]


@pytest.mark.parametrize("run, resolution, key", [
    (validation.validate_hydrostatic, 20, "worst_layer_error_Pa"),
    (validation.validate_dambreak, 20, "worst_rel_error")], ids=["hydrostatic", "dambreak"])
def test_sph_validation_errors_with_the_list_within_1pct_of_the_fast_mode(run, resolution, key):
    fast = run(resolution, backend="cuda", fast=True)
    listed = run(resolution, backend="cuda", fast=True, skin=0.1)
    print(key, fast[key], listed[key])
    assert listed["skin"] == 0.1 and listed["passed"] == fast["passed"]
    assert abs(listed[key] - fast[key]) <= 0.01 * fast[key]


def test_the_sph_step_with_the_list_allocates_nothing_rebuilds_included():
    system = load_scene("dambreak").with_grid_mode("fast").with_skin(0.1).create_model("cuda")
    assert system.flags[LIST] == 1 and system.list_builds == 1
    system.advance(3)
    system.synchronize()
    builds = system.list_builds
    assert_allocates_nothing(lambda: (system.advance(400), system.synchronize()))
    assert system.list_builds > builds and system.list_regrows == 0
