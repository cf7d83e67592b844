"""The edges on the GPU, against the reference: particle counts 1, 2, 17 and 2^24, one cell,
cell faces and walls, positions outside the world (run under compute-sanitizer by
scripts/sanitizer.sh), SPH neighbours on faces and large coordinates, more particles than
the card's memory, and 100 000 steps of a settled tank. The cases written once for both
backends (SPH steps around the stable limit, 1000 sound speeds, particles outside the
world) are in tests/test_extremes.py and tests/test_extremes_sph.py."""
from __future__ import annotations

import numpy as np
import pytest

from particles.backends import cuda_status

usable, reason = cuda_status()
pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not usable, reason=f"no GPU: {reason}")]

if usable:
    import cupy as cp

    from particles.backends.cuda import CudaBackend

from helpers.extreme_cases import brute_density, lattice_state, settled_tank  # noqa: E402

from particles import ParticleSystem

F = np.float32


def _both(n, grid=64, steps=5, setup=None, radius=1.0 / 64.0):
    """The same DEM start on the GPU and the reference; positions after ``steps``."""
    out = []
    for backend in ("cuda", "numpy"):
        ps = ParticleSystem(n, grid, backend=backend, particle_radius=radius)
        if setup is None:
            ps.reset("grid")
        else:
            setup(ps)
        for _ in range(steps):
            ps.update(0.5)
        pos = ps.get_array("position")
        assert np.isfinite(pos).all() and np.isfinite(ps.get_array("velocity")).all()
        assert (np.abs(pos[:, :3]) <= F(1.0) - F(radius)).all()
        out.append(pos)
    return out


@pytest.mark.parametrize("n", [1, 2, 17])
def test_tiny_counts_on_the_gpu_match_the_reference(n):
    gpu, ref = _both(n)
    np.testing.assert_allclose(gpu, ref, atol=1e-6)


def test_2_pow_24_particles_on_the_gpu():
    n, radius = 2 ** 24, 1.0 / 256.0
    ps = ParticleSystem(n, 256, backend="cuda", particle_radius=radius)
    rng = np.random.default_rng(0)
    pos = np.ones((n, 4), F)
    pos[:, :3] = rng.uniform(-1 + radius, 1 - radius, (n, 3)).astype(F)
    ps.set_array("position", pos)
    for _ in range(3):
        ps.update(0.5)
    ps.synchronize()
    out = ps.get_array("position")
    assert out.shape == (n, 4) and np.isfinite(out).all()
    assert (np.abs(out[:, :3]) <= F(1.0) - F(radius)).all()


def test_every_particle_in_one_cell_on_the_gpu():
    def setup(ps):
        ps.set_array("position", np.tile([0.01, 0.01, 0.01, 1.0], (2000, 1)).astype(F))
    gpu, ref = _both(2000, steps=3, setup=setup)
    np.testing.assert_allclose(gpu, ref, atol=1e-6)


def test_particles_on_cell_faces_and_walls_on_the_gpu():
    r = 1.0 / 64.0
    faces = np.arange(-1 + 2 * r, 1, 8 * r)
    walls = [-1 + r, 1 - r]
    pts = np.array([(x, y, z, 1.0) for x in faces[::3] for y in walls for z in faces[::5]], F)
    gpu, ref = _both(len(pts), steps=3, setup=lambda ps: ps.set_array("position", pts))
    np.testing.assert_allclose(gpu, ref, atol=1e-6)


def test_positions_outside_the_world_on_the_gpu():
    far = np.array([[5, 0, 0, 1], [-7, 3, 0, 1], [0, 0, 1e30, 1], [-1e30, -1e30, 2, 1],
                    [3e38, -3e38, 3e38, 1]], F)
    gpu, ref = _both(len(far), steps=2, setup=lambda ps: ps.set_array("position", far))
    np.testing.assert_allclose(gpu, ref, atol=1e-6)


def test_more_particles_than_the_card_holds_is_refused_before_allocating():
    pool = cp.get_default_memory_pool()
    before = pool.used_bytes()
    free, _total = cp.cuda.runtime.memGetInfo()
    n = int(min(2 ** 31 - 1, 2 * free // 80))
    with pytest.raises(MemoryError, match=r"GiB of GPU memory"):
        ParticleSystem(n, 64, backend="cuda")
    assert pool.used_bytes() == before


# -- SPH ------------------------------------------------------------------------------
def _gpu_density(st):
    gpu = CudaBackend()
    gpu.set_parameters(st["params"])
    up = lambda a: cp.asarray(np.ascontiguousarray(a))  # noqa: E731
    n = st["n"]
    d, k = cp.full(n, np.nan, cp.float32), cp.full(n, np.nan, cp.float32)
    gpu.sph_density(d, k, up(st["sorted_pos"]), up(st["sorted_mass"]), up(st["sorted_rho"]),
                    up(st["index"]), up(st["cell_start"]), up(st["cell_end"]), n)
    acc, drho = cp.full((n, 4), np.nan, cp.float32), cp.full(n, np.nan, cp.float32)
    gpu.sph_forces(acc, drho, up(st["sorted_pos"]), up(st["sorted_vel"]), up(st["sorted_rho"]),
                   up(st["sorted_press"]), up(st["sorted_mass"]), up(st["sorted_type"]),
                   up(st["index"]), up(st["cell_start"]), up(st["cell_end"]), n)
    return cp.asnumpy(d), cp.asnumpy(acc), cp.asnumpy(drho)


@pytest.mark.parametrize("kind", ["faces", "one cell"])
def test_sph_neighbours_on_faces_and_in_one_cell_on_the_gpu(kind):
    st = lattice_state(kind, n_side=12, dim=3)
    d, acc, drho = _gpu_density(st)
    np.testing.assert_allclose(d, brute_density(st), rtol=2e-5)
    assert np.isfinite(acc).all() and np.isfinite(drho).all()


@pytest.mark.parametrize("offset", [100.0, 1e4])
def test_sph_large_coordinates_on_the_gpu_match_the_reference(offset):
    st = lattice_state("random", offset, dim=2)
    d, _acc, _drho = _gpu_density(st)
    n = st["n"]
    rd, rk = np.empty(n, F), np.empty(n, F)
    st["ref"].sph_density(rd, rk, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                          st["index"], st["cell_start"], st["cell_end"], n)
    assert np.isfinite(d).all()
    np.testing.assert_allclose(d, rd, rtol=1e-5)


def test_100k_steps_of_a_settled_tank_on_the_gpu():
    r = settled_tank("cuda", 10, 100_000)
    print({k: v for k, v in r.items() if k != "energy"})
    assert r["finite"] and r["outside"] == 0, r
    assert r["mass_after"] == r["mass_before"]
    assert abs(r["density_drift"]) < 1e-3, r["density_drift"]
    assert r["energy_growth_over_MgH"] < 0.01, r["energy_growth_over_MgH"]


# -- precision -----------------------------------------------------------------------------
# precision: its flags, the state's dtype and the largest difference allowed (float64: the same
# double operations as the twin, tests/gpu/test_sph_gpu.py's TOL64)
PRECISIONS = {"float32": ({}, F, 1e-6, 1e-5),
              "mixed": ({"PARTICLES_SPH_ACCUM64": 1}, F, 1e-6, 1e-5),
              "float64": ({"PARTICLES_SPH_FLOAT64": 1}, np.float64, 1e-12, 1e-12)}


@pytest.mark.parametrize("precision", list(PRECISIONS))
def test_sph_sums_match_the_reference_with_the_same_precision_flag(precision):
    """Densities and accelerations of the kernels built for each scene precision against the
    twin with the same flags (float32 sums in the kernels' order / float64 sums / a float64
    state), outputs poisoned."""
    from helpers.sph_states import random_state

    from particles.backends.reference import ReferenceBackend
    flags, real, dens_tol, acc_tol = PRECISIONS[precision]
    st = random_state("wendland", 3, n=4000, seed=21, real=real)
    n = st["n"]
    gpu, ref = CudaBackend(flags), ReferenceBackend(flags)
    gpu.set_parameters(st["params"])
    ref.set_parameters(st["params"])
    up = lambda a: cp.asarray(np.ascontiguousarray(a))  # noqa: E731
    d, k = cp.full(n, np.nan, real), cp.full(n, np.nan, real)
    gpu.sph_density(d, k, up(st["sorted_pos"]), up(st["sorted_mass"]), up(st["sorted_rho"]),
                    up(st["index"]), up(st["cell_start"]), up(st["cell_end"]), n)
    rd, rk = np.empty(n, real), np.empty(n, real)
    ref.sph_density(rd, rk, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"], st["index"],
                    st["cell_start"], st["cell_end"], n)
    dens_diff = float(np.max(np.abs(cp.asnumpy(d) / rd - 1)))
    keys = ("sorted_pos", "sorted_vel", "sorted_rho", "sorted_press", "sorted_mass",
            "sorted_type", "index", "cell_start", "cell_end")
    acc, drho = cp.full((n, 4), np.nan, real), cp.full(n, np.nan, real)
    gpu.sph_forces(acc, drho, *[up(st[key]) for key in keys], n)
    racc, rdrho = np.empty((n, 4), real), np.empty(n, real)
    ref.sph_forces(racc, rdrho, *[st[key] for key in keys], n)
    a, ra = cp.asnumpy(acc)[:, :3], racc[:, :3]
    am = np.linalg.norm(ra, axis=1)
    acc_diff = float((np.linalg.norm(a - ra, axis=1) / np.maximum(am, 1e-2 * am.max())).max())
    print(f"{precision}: density {dens_diff:.2e}, acceleration {acc_diff:.2e}")
    assert dens_diff < dens_tol and acc_diff < acc_tol
