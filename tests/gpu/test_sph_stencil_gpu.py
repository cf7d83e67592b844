"""SPH's stencil 2 on the GPU (PARTICLES_SPH_STENCIL=2: cells of half the support, the 125
(25 in 2D) cells around) against the NumPy twin on fresh random states, every output poisoned
first: densities, wall pressures and mirrored velocities, forces, the shift's gradients; the
validations in fast mode with stencil 2 against exact mode's errors; its step allocates
nothing."""
from __future__ import annotations

import os

import numpy as np
import pytest
from helpers.sph_states import periodic_xy_state, random_state

from particles.backends import cuda_status

usable, reason = cuda_status()
pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not usable, reason=f"no GPU: {reason}")]

if usable:
    import cupy as cp
    from cupy.cuda import memory_hook

    from particles.backends.cuda import CudaBackend

from particles import validation  # noqa: E402
from particles.scene import load_scene  # noqa: E402

SEED = int(os.environ.get("SPH_TEST_SEED", np.random.SeedSequence().entropy % 2 ** 31))
KEYS = ("index", "cell_start", "cell_end", "sorted_pos", "sorted_vel", "sorted_rho",
        "sorted_mass", "sorted_type", "sorted_press")


def _nan(shape):
    return cp.full(shape, np.nan, dtype=np.float32)


STATES = [("wendland 3D", random_state, {"kernel": "wendland", "dim": 3, "n": 20000}),
          ("cubic 2D", random_state, {"kernel": "cubic", "dim": 2, "n": 4000}),
          ("lucy 3D", random_state, {"kernel": "lucy", "dim": 3, "eos": "linear", "n": 8000}),
          ("z-periodic slab", random_state, {"periodic": True, "n": 8000}),
          ("x-y periodic 3D", periodic_xy_state, {"kernel": "cubic", "dim": 3, "n": 5000,
                                                  "moving_walls": True})]


@pytest.mark.parametrize("make, kw", [(m, k) for _, m, k in STATES],
                         ids=[name for name, _, _ in STATES])
def test_stencil_2_kernels_match_the_twin(make, kw):
    print(f"random state: SPH_TEST_SEED={SEED}")
    st = make(seed=SEED, stencil=2, **kw)
    flags = dict(st["flags"], PARTICLES_SPH_TRANSPORT=1)  # sphShiftGradD, sphVelGradD too
    ref, n = st["ref"], st["n"]
    assert ref.flags["PARTICLES_SPH_STENCIL"] == 2
    gpu = CudaBackend(flags)
    gpu.set_parameters(st["params"])
    d = {k: cp.asarray(np.ascontiguousarray(st[k])) for k in KEYS}
    dens, ksum = _nan(n), _nan(n)
    gpu.sph_density(dens, ksum, d["sorted_pos"], d["sorted_mass"], d["sorted_rho"], d["index"],
                    d["cell_start"], d["cell_end"], n)
    rd, rk = np.full(n, np.nan, np.float32), np.full(n, np.nan, np.float32)
    ref.sph_density(rd, rk, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"], st["index"],
                    st["cell_start"], st["cell_end"], n)
    np.testing.assert_allclose(cp.asnumpy(dens), rd, rtol=1e-5)
    np.testing.assert_allclose(cp.asnumpy(ksum), rk, rtol=1e-5)
    wall = st["sorted_type"] == 1
    d["sorted_press"][cp.asarray(wall)] = np.nan
    d["sorted_rho"][cp.asarray(wall)] = np.nan
    gpu.sph_wall_pressure(d["sorted_press"], d["sorted_rho"], d["sorted_vel"], d["sorted_pos"],
                          d["sorted_type"], d["cell_start"], d["cell_end"], n)
    p, r, v = st["sorted_press"].copy(), st["sorted_rho"].copy(), st["sorted_vel"].copy()
    p[wall] = np.nan
    r[wall] = np.nan
    ref.sph_wall_pressure(p, r, v, st["sorted_pos"], st["sorted_type"], st["cell_start"],
                          st["cell_end"], n)
    np.testing.assert_allclose(cp.asnumpy(d["sorted_press"]), p, rtol=1e-4,
                               atol=1e-5 * np.abs(p).max())
    np.testing.assert_allclose(cp.asnumpy(d["sorted_rho"]), r, rtol=1e-5)
    np.testing.assert_allclose(cp.asnumpy(d["sorted_vel"]), v, rtol=1e-4,
                               atol=1e-5 * max(np.abs(v).max(), 1e-30))
    acc, drho = _nan((n, 4)), _nan(n)
    gpu.sph_forces(acc, drho, d["sorted_pos"], d["sorted_vel"], d["sorted_rho"],
                   d["sorted_press"], d["sorted_mass"], d["sorted_type"], d["index"],
                   d["cell_start"], d["cell_end"], n)
    ra, rdr = np.full((n, 4), np.nan, np.float32), np.full(n, np.nan, np.float32)
    ref.sph_forces(ra, rdr, st["sorted_pos"], v, r, p, st["sorted_mass"], st["sorted_type"],
                   st["index"], st["cell_start"], st["cell_end"], n)
    ga, gd = cp.asnumpy(acc), cp.asnumpy(drho)
    assert np.all(np.isfinite(ga)) and np.all(np.isfinite(gd))
    amag = np.linalg.norm(ra[:, :3], axis=1)
    err = np.linalg.norm(ga[:, :3] - ra[:, :3], axis=1)
    assert np.all(err <= 1e-4 * np.maximum(amag, 1e-2 * amag.max())), err.max()
    np.testing.assert_allclose(gd, rdr, rtol=1e-4, atol=1e-4 * np.abs(rdr).max())
    np.testing.assert_allclose(ga[:, 3], ra[:, 3], rtol=1e-4, atol=1e-5 * ra[:, 3].max())
    # the transport shift's gradients through the same loop (the twin's flags: + transport)
    from particles.backends.reference import ReferenceBackend
    tref = ReferenceBackend(flags)
    tref.set_parameters(st["params"])
    cells = (d["sorted_type"], d["index"], d["cell_start"], d["cell_end"])
    grad = _nan((4, n, 4))
    sorted_rho, sorted_vel = cp.asarray(st["sorted_rho"]), cp.asarray(st["sorted_vel"])
    gpu.sph_shift_grad(grad[0], d["sorted_pos"], d["sorted_mass"], sorted_rho, *cells, n)
    gpu.sph_vel_grad(grad[1:], d["sorted_pos"], sorted_vel, d["sorted_mass"], sorted_rho,
                     *cells, n)
    want = np.full((4, n, 4), np.nan, np.float32)
    hcells = (st["sorted_type"], st["index"], st["cell_start"], st["cell_end"])
    tref.sph_shift_grad(want[0], st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                        *hcells, n)
    tref.sph_vel_grad(want[1:], st["sorted_pos"], st["sorted_vel"], st["sorted_mass"],
                      st["sorted_rho"], *hcells, n)
    got = cp.asnumpy(grad)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5 * np.abs(want).max())


@pytest.mark.parametrize("run, resolution, key", [
    (validation.validate_hydrostatic, 20, "worst_layer_error_Pa"),
    (validation.validate_dambreak, 20, "worst_rel_error")], ids=["hydrostatic", "dambreak"])
def test_sph_validation_errors_with_stencil_2_within_1pct_of_exact(run, resolution, key):
    exact = run(resolution, backend="cuda")
    fast = run(resolution, backend="cuda", fast=True, stencil=2)
    print(key, exact[key], fast[key])
    assert fast["stencil"] == 2 and fast["passed"] == exact["passed"]
    assert abs(fast[key] - exact[key]) <= 0.01 * exact[key]


class _CountMallocs(memory_hook.MemoryHook if usable else object):
    name = "CountMallocs"

    def __init__(self):
        self.calls = 0

    def malloc_preprocess(self, **kwargs):
        self.calls += 1


def test_the_sph_step_with_stencil_2_allocates_nothing():
    system = load_scene("dambreak").with_grid_mode("fast").create_model("cuda", stencil=2)
    assert system.flags["PARTICLES_SPH_STENCIL"] == 2
    system.advance(3)
    system.synchronize()
    pool = cp.get_default_memory_pool()
    used, total = pool.used_bytes(), pool.total_bytes()
    with _CountMallocs() as hook:
        system.advance(20)
        system.synchronize()
    assert hook.calls == 0
    assert (pool.used_bytes(), pool.total_bytes()) == (used, total)
