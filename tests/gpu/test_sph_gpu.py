"""SPH kernels on the GPU against their NumPy twins, on fresh random states, with every
output poisoned (NaN / 0xDEADBEEF) before the launch."""
from __future__ import annotations

import os

import numpy as np
import pytest

from particles.backends import cuda_status

usable, reason = cuda_status()
pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not usable, reason=f"no GPU: {reason}")]

if usable:
    import cupy as cp
    from particles.backends.cuda import CudaBackend

from sph_states import random_state as _random_state  # noqa: E402

# fresh random states on every run; SPH_TEST_SEED=... repeats one (failures print it)
SEED = int(os.environ.get("SPH_TEST_SEED", np.random.SeedSequence().entropy % 2 ** 31))


def random_state(*args, seed: int = 0, **kwargs):
    print(f"random SPH state: SPH_TEST_SEED={SEED} (offset {seed})")
    return _random_state(*args, seed=SEED + seed, **kwargs)

CASES = [("lucy", 3, "linear"), ("cubic", 3, "tait"), ("wendland", 3, "tait"),
         ("wendland", 2, "tait"), ("cubic", 2, "linear")]


@pytest.fixture(scope="module")
def gpu():
    return CudaBackend()


def _nan(shape, dtype=np.float32):
    return cp.full(shape, np.nan, dtype=dtype)


def _up(a):
    return cp.asarray(np.ascontiguousarray(a))


def _setup(gpu, st):
    gpu.set_parameters(st["params"])
    return {k: _up(st[k]) for k in ("index", "cell_start", "cell_end", "sorted_pos", "sorted_vel",
                                    "sorted_rho", "sorted_mass", "sorted_type", "sorted_press",
                                    "rho", "mass", "ptype", "pos", "vel")}


def test_simparams_layout_on_the_device(gpu):
    from particles.params import SimParams
    assert gpu.simparams_layout() == SimParams().layout()


def _assert_reorder_sph(gpu, st, d):
    """reorderSPHD on poisoned outputs (the state's dtype): the twin's sorted copies."""
    n, real = st["n"], st["rho"].dtype
    r, m, t = _nan(n, real), _nan(n, real), cp.full(n, 0xDEADBEEF, dtype=cp.uint32)
    gpu.sph_reorder(r, m, t, d["index"], d["rho"], d["mass"], d["ptype"], n)
    np.testing.assert_array_equal(cp.asnumpy(r), st["sorted_rho"])
    np.testing.assert_array_equal(cp.asnumpy(m), st["sorted_mass"])
    np.testing.assert_array_equal(cp.asnumpy(t), st["sorted_type"])


@pytest.mark.parametrize("seed", [11, 12])
def test_reorder_sph(gpu, seed):
    st = random_state(seed=seed, n=5000)
    _assert_reorder_sph(gpu, st, _setup(gpu, st))


def _assert_density_close(gpu, ref, st, d, rtol=1e-5):
    """Densidad_updateD on poisoned outputs (the state's dtype) against its twin."""
    n, real = st["n"], st["rho"].dtype
    dens, ksum = _nan(n, real), _nan(n, real)
    gpu.sph_density(dens, ksum, d["sorted_pos"], d["sorted_mass"], d["sorted_rho"], d["index"],
                    d["cell_start"], d["cell_end"], n)
    rd, rk = np.full(n, np.nan, real), np.full(n, np.nan, real)
    ref.sph_density(rd, rk, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"], st["index"],
                    st["cell_start"], st["cell_end"], n)
    assert np.all(np.isfinite(rd))
    np.testing.assert_allclose(cp.asnumpy(dens), rd, rtol=rtol)
    np.testing.assert_allclose(cp.asnumpy(ksum), rk, rtol=rtol)


@pytest.mark.parametrize("kernel,dim,eos", CASES)
def test_densidad_update(gpu, kernel, dim, eos):
    st = random_state(kernel, dim, eos, n=6000 if dim == 3 else 1500, seed=21 + dim)
    _assert_density_close(gpu, st["ref"], st, _setup(gpu, st))


@pytest.mark.parametrize("eos", ["linear", "tait"])
def test_eos(gpu, eos):
    st = random_state(eos=eos, n=4000, seed=31)
    d = _setup(gpu, st)
    n = st["n"]
    out = _nan(n)
    gpu.sph_eos(out, d["sorted_rho"], n)
    expect = st["ref"].sph_pressure(st["sorted_rho"])
    np.testing.assert_allclose(cp.asnumpy(out), expect, rtol=1e-5,
                               atol=1e-5 * np.abs(expect).max())


@pytest.mark.parametrize("kernel,dim,eos", CASES)
@pytest.mark.parametrize("no_slip", [0, 1])
def test_wall_pressure(gpu, kernel, dim, eos, no_slip):
    st = random_state(kernel, dim, eos, n=5000 if dim == 3 else 1500, seed=41 + no_slip)
    st["params"].sphWallNoSlip = no_slip
    st["ref"].set_parameters(st["params"])
    d = _setup(gpu, st)
    n, ref = st["n"], st["ref"]
    wall = st["sorted_type"] == 1
    # poison the wall entries (the kernel writes exactly those)
    for key in ("sorted_press", "sorted_rho"):
        d[key][cp.asarray(wall)] = np.nan
    d["sorted_vel"][cp.asarray(wall)] = np.nan
    gpu.sph_wall_pressure(d["sorted_press"], d["sorted_rho"], d["sorted_vel"], d["sorted_pos"],
                          d["sorted_type"], d["cell_start"], d["cell_end"], n)
    p, r, v = st["sorted_press"].copy(), st["sorted_rho"].copy(), st["sorted_vel"].copy()
    ref.sph_wall_pressure(p, r, v, st["sorted_pos"], st["sorted_type"], st["cell_start"],
                          st["cell_end"], n)
    scale = np.abs(p).max()
    np.testing.assert_allclose(cp.asnumpy(d["sorted_press"]), p, rtol=1e-4, atol=1e-5 * scale)
    np.testing.assert_allclose(cp.asnumpy(d["sorted_rho"]), r, rtol=1e-5)
    np.testing.assert_allclose(cp.asnumpy(d["sorted_vel"]), v, rtol=1e-4,
                               atol=1e-5 * np.abs(v).max())


def _forces_on_both(gpu, ref, st, d):
    """collideSPHD on poisoned outputs (the state's dtype) and its twin on the same sorted
    state; both finite."""
    n, real = st["n"], st["rho"].dtype
    acc, drho = _nan((n, 4), real), _nan(n, real)
    gpu.sph_forces(acc, drho, d["sorted_pos"], d["sorted_vel"], d["sorted_rho"],
                   d["sorted_press"], d["sorted_mass"], d["sorted_type"], d["index"],
                   d["cell_start"], d["cell_end"], n)
    ra, rd = np.full((n, 4), np.nan, real), np.full(n, np.nan, real)
    ref.sph_forces(ra, rd, st["sorted_pos"], st["sorted_vel"], st["sorted_rho"],
                   st["sorted_press"], st["sorted_mass"], st["sorted_type"], st["index"],
                   st["cell_start"], st["cell_end"], n)
    ga, gd = cp.asnumpy(acc), cp.asnumpy(drho)
    assert np.all(np.isfinite(ga)) and np.all(np.isfinite(gd))
    return ga, gd, ra, rd


def _assert_forces_close(ga, gd, ra, rd, tol=1e-4):
    # tol relative, per particle, against the size of its acceleration (or 1e-2 of the largest)
    amag = np.linalg.norm(ra[:, :3], axis=1)
    err = np.linalg.norm(ga[:, :3] - ra[:, :3], axis=1)
    assert np.all(err <= tol * np.maximum(amag, 1e-2 * amag.max())), err.max()
    np.testing.assert_allclose(gd, rd, rtol=tol, atol=tol * np.abs(rd).max())


@pytest.mark.parametrize("kernel,dim,eos", CASES)
def test_collide_sph(gpu, kernel, dim, eos):
    st = random_state(kernel, dim, eos, n=6000 if dim == 3 else 1500, seed=51 + dim)
    d = _setup(gpu, st)
    ga, gd, ra, rd = _forces_on_both(gpu, st["ref"], st, d)
    _assert_forces_close(ga, gd, ra, rd)
    np.testing.assert_allclose(ga[:, 3], ra[:, 3], rtol=1e-4, atol=1e-6 * ra[:, 3].max())


@pytest.mark.parametrize("kernel,dim,eos", CASES[2:4])
@pytest.mark.parametrize("no_slip", [0, 1])
def test_collide_sph_laminar(kernel, dim, eos, no_slip):
    """collideSPHD with the laminar term (compiled only when asked) against its twin; nu_0
    large enough that the term is a sizeable part of the accelerations."""
    from particles.backends.reference import ReferenceBackend
    flags = {"PARTICLES_SPH_LAMINAR": 1}
    gpu = CudaBackend(flags)
    st = random_state(kernel, dim, eos, n=6000 if dim == 3 else 1500, seed=55 + dim + no_slip)
    st["params"].sphLaminarNu = 0.05
    st["params"].sphWallNoSlip = no_slip
    ref = ReferenceBackend(flags)
    ref.set_parameters(st["params"])
    d = _setup(gpu, st)
    ga, gd, ra, rd = _forces_on_both(gpu, ref, st, d)
    _assert_forces_close(ga, gd, ra, rd)


def test_predictor_corrector(gpu):
    st = random_state(n=5000, seed=61)
    d = _setup(gpu, st)
    n, ref = st["n"], st["ref"]
    rng = np.random.default_rng(62)
    acc = rng.normal(size=(n, 4)).astype(np.float32)
    drho = rng.normal(size=n).astype(np.float32)
    ph, vh, rh = _nan((n, 4)), _nan((n, 4)), _nan(n)
    gpu.sph_predictor(ph, vh, rh, d["pos"], d["vel"], d["rho"], _up(acc), _up(drho), d["ptype"],
                      1e-3, n)
    rph, rvh, rrh = (np.full((n, 4), np.nan, np.float32), np.full((n, 4), np.nan, np.float32),
                     np.full(n, np.nan, np.float32))
    ref.sph_predictor(rph, rvh, rrh, st["pos"], st["vel"], st["rho"], acc, drho, st["ptype"],
                      1e-3, n)
    np.testing.assert_allclose(cp.asnumpy(ph), rph, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(cp.asnumpy(vh), rvh, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(cp.asnumpy(rh), rrh, rtol=1e-6)
    pos, vel, rho = st["pos"].copy(), st["vel"].copy(), st["rho"].copy()
    gp, gv, gr = _up(pos), _up(vel), _up(rho)
    gpu.sph_corrector(gp, gv, gr, rh, _up(acc), _up(drho), d["ptype"], 2e-3, n)
    ref.sph_corrector(pos, vel, rho, rrh, acc, drho, st["ptype"], 2e-3, n)
    np.testing.assert_allclose(cp.asnumpy(gp), pos, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(cp.asnumpy(gv), vel, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(cp.asnumpy(gr), rho, rtol=1e-6)


@pytest.fixture(scope="module")
def gpu_verlet():
    return CudaBackend({"PARTICLES_SPH_VERLET": 1})  # sphVerletD is compiled only when asked


@pytest.mark.parametrize("euler", [False, True])
def test_verlet(gpu_verlet, euler):
    st = random_state(n=5000, seed=63 + int(euler))
    gpu_verlet.set_parameters(st["params"])
    n, ref = st["n"], st["ref"]
    rng = np.random.default_rng(64)
    acc = rng.normal(size=(n, 4)).astype(np.float32)
    drho = rng.normal(size=n).astype(np.float32)
    vel_m1 = rng.normal(size=(n, 4)).astype(np.float32)
    rho_m1 = rng.uniform(950.0, 1050.0, n).astype(np.float32)
    fluid = st["ptype"] == 0
    host = [st["pos"].copy(), st["vel"].copy(), st["rho"].copy(), vel_m1.copy(), rho_m1.copy()]
    dev = [_up(a) for a in host]
    # in place: the fluid entries are overwritten; walls must stay as they were
    gpu_verlet.sph_verlet(*dev, _up(acc), _up(drho), _up(st["ptype"]), 1.3e-3, euler, n)
    ref.sph_verlet(*host, acc, drho, st["ptype"], 1.3e-3, euler, n)
    for g, h in zip(dev, host):
        g = cp.asnumpy(g)
        assert np.all(np.isfinite(g[fluid]))
        np.testing.assert_allclose(g, h, rtol=1e-6, atol=1e-7)
    # the kernel writes every fluid entry: poisoned outputs come back finite and equal
    poisoned = [_up(a) for a in (st["pos"], st["vel"], st["rho"], vel_m1, rho_m1)]
    poisoned[3][cp.asarray(fluid)] = np.nan  # v^{n-1} is read only by the two-step update
    poisoned[4][cp.asarray(fluid)] = np.nan
    gpu_verlet.sph_verlet(*poisoned, _up(acc), _up(drho), _up(st["ptype"]), 1.3e-3, True, n)
    for k in (3, 4):  # after a corrective step they hold v^n, rho^n
        np.testing.assert_array_equal(cp.asnumpy(poisoned[k])[fluid],
                                      (st["vel"], st["rho"])[k - 3][fluid])


def test_verlet_short_runs_match_the_reference():
    """A few Verlet steps of the dam break on both backends stay close (the corrective
    step included)."""
    from particles import sph
    out = {}
    for b in ("numpy", "cuda"):
        s = sph.SPHSystem(sph.dambreak(10).replace(integrator="verlet"), backend=b)
        for _ in range(45):
            s.step()
        out[b] = s.host_state()
    np.testing.assert_allclose(out["cuda"]["pos"], out["numpy"]["pos"], atol=1e-4)
    np.testing.assert_allclose(out["cuda"]["rho"], out["numpy"]["rho"], rtol=1e-4)


# the periodic slab's build (PARTICLES_SPH_PERIODIC) with the other opt-in terms
PERIODIC = {"PARTICLES_SPH_PERIODIC": 1, "PARTICLES_SPH_LAMINAR": 1, "PARTICLES_SPH_VERLET": 1}


@pytest.fixture(scope="module")
def gpu_periodic():
    return CudaBackend(PERIODIC)


def _periodic_state(kernel, eos, seed, no_slip=1, nu=0.05):
    """A random slab whose z fills the period (about half the neighbours across the seam),
    with its twin built with the same flags."""
    from particles.backends.reference import ReferenceBackend
    st = random_state(kernel, 3, eos, n=6000, seed=seed, periodic=True)
    st["params"].sphWallNoSlip = no_slip
    st["params"].sphLaminarNu = nu
    ref = ReferenceBackend(PERIODIC)
    ref.set_parameters(st["params"])
    return st, ref


@pytest.mark.parametrize("kernel,eos", [("wendland", "tait"), ("cubic", "linear"),
                                        ("lucy", "linear")])
def test_periodic_density_and_wall_pressure(gpu_periodic, kernel, eos):
    st, ref = _periodic_state(kernel, eos, seed=71)
    d = _setup(gpu_periodic, st)
    n = st["n"]
    _assert_density_close(gpu_periodic, ref, st, d)
    wall = cp.asarray(st["sorted_type"] == 1)
    for key in ("sorted_press", "sorted_rho", "sorted_vel"):
        d[key][wall] = np.nan
    gpu_periodic.sph_wall_pressure(d["sorted_press"], d["sorted_rho"], d["sorted_vel"],
                                   d["sorted_pos"], d["sorted_type"], d["cell_start"],
                                   d["cell_end"], n)
    p, r, v = st["sorted_press"].copy(), st["sorted_rho"].copy(), st["sorted_vel"].copy()
    ref.sph_wall_pressure(p, r, v, st["sorted_pos"], st["sorted_type"], st["cell_start"],
                          st["cell_end"], n)
    np.testing.assert_allclose(cp.asnumpy(d["sorted_press"]), p, rtol=1e-4,
                               atol=1e-5 * np.abs(p).max())
    np.testing.assert_allclose(cp.asnumpy(d["sorted_rho"]), r, rtol=1e-5)
    np.testing.assert_allclose(cp.asnumpy(d["sorted_vel"]), v, rtol=1e-4,
                               atol=1e-5 * np.abs(v).max())


@pytest.mark.parametrize("kernel,eos", [("wendland", "tait"), ("cubic", "linear")])
@pytest.mark.parametrize("no_slip", [0, 1])
def test_periodic_collide_sph(gpu_periodic, kernel, eos, no_slip):
    st, ref = _periodic_state(kernel, eos, seed=73 + no_slip, no_slip=no_slip)
    d = _setup(gpu_periodic, st)
    ga, gd, ra, rd = _forces_on_both(gpu_periodic, ref, st, d)
    _assert_forces_close(ga, gd, ra, rd)
    np.testing.assert_allclose(ga[:, 3], ra[:, 3], rtol=1e-4, atol=1e-6 * ra[:, 3].max())


def test_periodic_integrators_wrap_z(gpu_periodic):
    """sphPredictorD, sphCorrectorD, sphVerletD with a step that carries particles across
    the seam: the twin's z wrap, poisoned half-state outputs written."""
    st, ref = _periodic_state("wendland", "tait", seed=75)
    gpu_periodic.set_parameters(st["params"])
    n, dt = st["n"], 0.05
    rng = np.random.default_rng(76)
    acc = rng.normal(size=(n, 4)).astype(np.float32)
    drho = rng.normal(size=n).astype(np.float32)
    ph, vh, rh = _nan((n, 4)), _nan((n, 4)), _nan(n)
    gpu_periodic.sph_predictor(ph, vh, rh, _up(st["pos"]), _up(st["vel"]), _up(st["rho"]),
                               _up(acc), _up(drho), _up(st["ptype"]), 0.5 * dt, n)
    rph, rvh, rrh = (np.full((n, 4), np.nan, np.float32), np.full((n, 4), np.nan, np.float32),
                     np.full(n, np.nan, np.float32))
    ref.sph_predictor(rph, rvh, rrh, st["pos"], st["vel"], st["rho"], acc, drho, st["ptype"],
                      0.5 * dt, n)
    np.testing.assert_allclose(cp.asnumpy(ph), rph, rtol=1e-6, atol=1e-7)
    period = st["params"].sphPeriodZ
    fluid = st["ptype"] == 0
    unwrapped = st["pos"][fluid, 2] + np.float32(0.5 * dt) * st["vel"][fluid, 2]
    assert ((unwrapped < 0) | (unwrapped >= period)).sum() > 0  # some crossed the seam
    assert np.all((rph[:, 2] >= 0) & (rph[:, 2] <= period))
    pos, vel, rho = st["pos"].copy(), st["vel"].copy(), st["rho"].copy()
    gp, gv, gr = _up(pos), _up(vel), _up(rho)
    gpu_periodic.sph_corrector(gp, gv, gr, rh, _up(acc), _up(drho), _up(st["ptype"]), dt, n)
    ref.sph_corrector(pos, vel, rho, rrh, acc, drho, st["ptype"], dt, n)
    np.testing.assert_allclose(cp.asnumpy(gp), pos, rtol=1e-6, atol=1e-7)
    vm1 = rng.normal(size=(n, 4)).astype(np.float32)
    rm1 = rng.uniform(950.0, 1050.0, n).astype(np.float32)
    for euler in (False, True):
        host = [st["pos"].copy(), st["vel"].copy(), st["rho"].copy(), vm1.copy(), rm1.copy()]
        dev = [_up(a) for a in host]
        gpu_periodic.sph_verlet(*dev, _up(acc), _up(drho), _up(st["ptype"]), dt, euler, n)
        ref.sph_verlet(*host, acc, drho, st["ptype"], dt, euler, n)
        for g, h in zip(dev, host):
            np.testing.assert_allclose(cp.asnumpy(g), h, rtol=1e-6, atol=1e-7)


def test_periodic_slab_short_run_matches_the_reference():
    """A few steps of the slab dam break on both backends stay close."""
    from particles import sph
    out = {}
    for b in ("numpy", "cuda"):
        s = sph.SPHSystem(sph.dambreak(6, slab=True), backend=b)
        for _ in range(10):
            s.step()
        out[b] = s.host_state()
    np.testing.assert_allclose(out["cuda"]["pos"], out["numpy"]["pos"], atol=1e-4)
    np.testing.assert_allclose(out["cuda"]["rho"], out["numpy"]["rho"], rtol=1e-4)


def test_thesis_on_the_gpu():
    from particles import validation
    r = validation.validate_thesis("cuda")
    assert r["passed"], r["checks"]
    assert abs(r["levels"][3]["density"] - 1000.762) <= 0.02


def test_short_runs_match_the_reference():
    """A few steps of the dam break on both backends stay close (chaos grows later)."""
    from particles import sph
    out = {}
    for b in ("numpy", "cuda"):
        s = sph.SPHSystem(sph.dambreak(10), backend=b)
        for _ in range(20):
            s.step()
        out[b] = s.host_state()
    np.testing.assert_allclose(out["cuda"]["pos"], out["numpy"]["pos"], atol=1e-4)
    np.testing.assert_allclose(out["cuda"]["rho"], out["numpy"]["rho"], rtol=1e-4)


# -- the float64 state (PARTICLES_SPH_FLOAT64) ------------------------------------------------
# Float64 kernels against the float64 twin: the same IEEE double operations in the same order
# (--fmad=false keeps them unfused), so they differ only where CUDA's pow (2 ulp) differs from
# the C library's; 1e-12 relative leaves room for the cancellation in a sum of ~50 pair terms
# of either sign, per particle against 1e-2 of the largest (condition number up to ~1e3).
F64 = {"PARTICLES_SPH_FLOAT64": 1, "PARTICLES_SPH_LAMINAR": 1, "PARTICLES_SPH_VERLET": 1,
       "PARTICLES_SPH_PERIODIC": 1}  # every opt-in term: laminar needs nu_0 > 0, periodic P > 0
TOL64 = 1e-12


@pytest.fixture(scope="module")
def gpu64():
    return CudaBackend(F64)


def _state64(kernel="wendland", dim=3, eos="tait", n=4000, seed=0, periodic=False,
             no_slip=1, nu=0.0):
    """A fresh random float64 state and its float64 twin (the same flags as gpu64)."""
    from particles.backends.reference import ReferenceBackend
    st = random_state(kernel, dim, eos, n=n, seed=seed, periodic=periodic, real=np.float64)
    st["params"].sphWallNoSlip = no_slip
    st["params"].sphLaminarNu = nu
    ref = ReferenceBackend(F64)
    ref.set_parameters(st["params"])
    return st, ref


def test_float64_arrays_are_required(gpu64):
    st, _ref = _state64(n=500, seed=80)
    d = _setup(gpu64, st)
    n = st["n"]
    with pytest.raises(TypeError, match="takes float64 arrays"):
        gpu64.sph_eos(_nan(n), d["sorted_rho"], n)
    with pytest.raises(TypeError, match="takes float32 arrays"):
        CudaBackend().sph_eos(_nan(n, np.float64), d["sorted_rho"], n)


def test_float64_hash_reorder_and_reorder_sph(gpu64):
    """calcHashD, reorderDataAndFindCellStartD (cupy's sort between) and reorderSPHD of
    float64 positions: the twin's hashes, cells and sorted copies, to the bit."""
    st, ref = _state64(n=6000, seed=81)
    d = _setup(gpu64, st)
    n, cells = st["n"], st["num_cells"]
    h, idx = cp.full(n, 0xDEADBEEF, cp.uint32), cp.full(n, 0xDEADBEEF, cp.uint32)
    gpu64.calc_hash(h, idx, d["pos"], n)
    rh, ridx = np.empty(n, np.uint32), np.empty(n, np.uint32)
    ref.calc_hash(rh, ridx, st["pos"], n)
    np.testing.assert_array_equal(cp.asnumpy(h), rh)
    gpu64.prepare_sort(n, max(1, (cells - 1).bit_length()))
    h, idx = gpu64.sort_particles(h, idx, n)
    cs, ce = cp.full(cells, 0xDEADBEEF, cp.uint32), cp.full(cells, 0xDEADBEEF, cp.uint32)
    sp, sv = _nan((n, 4), np.float64), _nan((n, 4), np.float64)
    gpu64.reorder_data_and_find_cell_start(cs, ce, sp, sv, h, idx, d["pos"], d["vel"], n, cells)
    np.testing.assert_array_equal(cp.asnumpy(idx), st["index"])
    np.testing.assert_array_equal(cp.asnumpy(cs), st["cell_start"])
    occupied = st["cell_start"] != 0xFFFFFFFF
    np.testing.assert_array_equal(cp.asnumpy(ce)[occupied], st["cell_end"][occupied])
    np.testing.assert_array_equal(cp.asnumpy(sp), st["sorted_pos"])
    np.testing.assert_array_equal(cp.asnumpy(sv), st["sorted_vel"])
    _assert_reorder_sph(gpu64, st, d)


@pytest.mark.parametrize("kernel,dim,eos", CASES)
def test_float64_densidad_update_and_eos(gpu64, kernel, dim, eos):
    st, ref = _state64(kernel, dim, eos, n=6000 if dim == 3 else 1500, seed=82 + dim)
    d = _setup(gpu64, st)
    n = st["n"]
    _assert_density_close(gpu64, ref, st, d, rtol=TOL64)
    press = _nan(n, np.float64)
    gpu64.sph_eos(press, d["sorted_rho"], n)
    expect = st["sorted_press"]
    np.testing.assert_allclose(cp.asnumpy(press), expect, rtol=TOL64,
                               atol=TOL64 * np.abs(expect).max())


@pytest.mark.parametrize("kernel,dim,eos", CASES)
@pytest.mark.parametrize("no_slip", [0, 1])
def test_float64_wall_pressure(gpu64, kernel, dim, eos, no_slip):
    st, ref = _state64(kernel, dim, eos, n=5000 if dim == 3 else 1500, seed=84 + no_slip,
                       no_slip=no_slip)
    d = _setup(gpu64, st)
    n = st["n"]
    wall = cp.asarray(st["sorted_type"] == 1)
    for key in ("sorted_press", "sorted_rho", "sorted_vel"):
        d[key][wall] = np.nan
    gpu64.sph_wall_pressure(d["sorted_press"], d["sorted_rho"], d["sorted_vel"], d["sorted_pos"],
                            d["sorted_type"], d["cell_start"], d["cell_end"], n)
    p, r, v = st["sorted_press"].copy(), st["sorted_rho"].copy(), st["sorted_vel"].copy()
    ref.sph_wall_pressure(p, r, v, st["sorted_pos"], st["sorted_type"], st["cell_start"],
                          st["cell_end"], n)
    np.testing.assert_allclose(cp.asnumpy(d["sorted_press"]), p, rtol=TOL64,
                               atol=TOL64 * np.abs(p).max())
    np.testing.assert_allclose(cp.asnumpy(d["sorted_rho"]), r, rtol=TOL64)
    np.testing.assert_allclose(cp.asnumpy(d["sorted_vel"]), v, rtol=TOL64,
                               atol=TOL64 * max(np.abs(v).max(), 1e-30))


@pytest.mark.parametrize("kernel,dim,eos", CASES)
@pytest.mark.parametrize("nu", [0.0, 0.05])
def test_float64_collide_sph(gpu64, kernel, dim, eos, nu):
    st, ref = _state64(kernel, dim, eos, n=6000 if dim == 3 else 1500, seed=86 + dim, nu=nu)
    d = _setup(gpu64, st)
    ga, gd, ra, rd = _forces_on_both(gpu64, ref, st, d)
    _assert_forces_close(ga, gd, ra, rd, tol=TOL64)
    np.testing.assert_allclose(ga[:, 3], ra[:, 3], rtol=TOL64, atol=TOL64 * ra[:, 3].max())


@pytest.mark.parametrize("kernel,eos", [("wendland", "tait"), ("cubic", "linear")])
def test_float64_periodic_slab_sums(gpu64, kernel, eos):
    """Density, wall pressure and forces of a float64 slab straddling the seam."""
    st, ref = _state64(kernel, 3, eos, n=6000, seed=88, periodic=True, nu=0.05)
    d = _setup(gpu64, st)
    _assert_density_close(gpu64, ref, st, d, rtol=TOL64)
    ga, gd, ra, rd = _forces_on_both(gpu64, ref, st, d)
    _assert_forces_close(ga, gd, ra, rd, tol=TOL64)


@pytest.mark.parametrize("periodic", [False, True])
def test_float64_integrators(gpu64, periodic):
    """sphPredictorD, sphCorrectorD and sphVerletD (both branches) on a float64 state (a slab:
    with a step that carries particles across the seam), half-state outputs poisoned: the
    twin's values to the bit (the same double operations), walls left as they were."""
    st, ref = _state64(n=5000, seed=90 + periodic, periodic=periodic)
    gpu64.set_parameters(st["params"])
    n, dt = st["n"], 0.05 if periodic else 1.3e-3
    rng = np.random.default_rng(SEED + 92)
    acc, drho = rng.normal(size=(n, 4)), rng.normal(size=n)
    vm1, rm1 = rng.normal(size=(n, 4)), rng.uniform(950.0, 1050.0, n)
    ph, vh, rh = _nan((n, 4), np.float64), _nan((n, 4), np.float64), _nan(n, np.float64)
    gpu64.sph_predictor(ph, vh, rh, _up(st["pos"]), _up(st["vel"]), _up(st["rho"]), _up(acc),
                        _up(drho), _up(st["ptype"]), 0.5 * dt, n)
    rph, rvh, rrh = np.full((n, 4), np.nan), np.full((n, 4), np.nan), np.full(n, np.nan)
    ref.sph_predictor(rph, rvh, rrh, st["pos"], st["vel"], st["rho"], acc, drho, st["ptype"],
                      0.5 * dt, n)
    for g, h in ((ph, rph), (vh, rvh), (rh, rrh)):
        np.testing.assert_array_equal(cp.asnumpy(g), h)
    host = [st["pos"].copy(), st["vel"].copy(), st["rho"].copy()]
    dev = [_up(a) for a in host]
    gpu64.sph_corrector(*dev, rh, _up(acc), _up(drho), _up(st["ptype"]), dt, n)
    ref.sph_corrector(*host, rrh, acc, drho, st["ptype"], dt, n)
    for g, h in zip(dev, host):
        np.testing.assert_array_equal(cp.asnumpy(g), h)
    for euler in (False, True):
        host = [st["pos"].copy(), st["vel"].copy(), st["rho"].copy(), vm1.copy(), rm1.copy()]
        dev = [_up(a) for a in host]
        gpu64.sph_verlet(*dev, _up(acc), _up(drho), _up(st["ptype"]), dt, euler, n)
        ref.sph_verlet(*host, acc, drho, st["ptype"], dt, euler, n)
        for g, h in zip(dev, host):
            np.testing.assert_array_equal(cp.asnumpy(g), h)


@pytest.mark.parametrize("integrator", ["symplectic", "verlet"])
def test_float64_short_runs_match_the_reference(integrator):
    """20 steps of a float64 dam break on both backends: the same double arithmetic but for
    pow's last bits, so 1e-11 m apart at most (float32 runs: 1e-4 m)."""
    from particles import sph
    out = {}
    for b in ("numpy", "cuda"):
        s = sph.SPHSystem(sph.dambreak(10).replace(precision="float64", integrator=integrator),
                          backend=b)
        assert s.pos.dtype == s.sorted_pos.dtype == s.acc.dtype == np.float64
        for _ in range(20):
            s.step()
        out[b] = s.host_state()
    assert out["cuda"]["pos"].dtype == np.float64
    np.testing.assert_allclose(out["cuda"]["pos"], out["numpy"]["pos"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(out["cuda"]["rho"], out["numpy"]["rho"], rtol=1e-12)


@pytest.mark.parametrize("real", [np.float32, np.float64], ids=["float32", "float64"])
@pytest.mark.parametrize("n", [1, 31, 1000, 1_000_003])
def test_cfl_maxima_kernel_equals_the_twin(real, n):
    """sphMaxAccelerationD against the reference's maxima on fresh random accelerations (the
    maxima buffer poisoned first: the call must zero it), and a NaN reported as NaN."""
    from particles.backends.reference import ReferenceBackend
    flags = {"PARTICLES_SPH_FLOAT64": 1} if real is np.float64 else {}
    gpu, ref = CudaBackend(flags), ReferenceBackend(flags)
    rng = np.random.default_rng(SEED + n)
    acc = rng.normal(0.0, 50.0, (n, 4)).astype(real)
    acc[:, 3] = np.abs(acc[:, 3])
    gpu._max_bits = cp.full(2, 0xDEADBEEF, np.uint64 if real is np.float64 else np.uint32)
    assert gpu.sph_max_acceleration(_up(acc), n) == ref.sph_max_acceleration(acc, n)
    acc[n // 2, 2] = np.nan
    a2, w = gpu.sph_max_acceleration(_up(acc), n)
    assert np.isnan(a2) and w == ref.sph_max_acceleration(acc, n)[1]


def test_cfl_maxima_by_kernel_give_the_same_run():
    """A dam break with its time step's maxima from sphMaxAccelerationD and from cupy's
    array expressions: the same time steps and states, to the bit."""
    from particles import sph
    runs = [sph.SPHSystem(sph.dambreak(10), backend="cuda", cfl_maxima=m)
            for m in sph.CFL_MAXIMA]
    dts = [[s.step() for _ in range(30)] for s in runs]
    assert dts[0] == dts[1]
    for name in ("pos", "vel", "rho"):
        a, b = (cp.asnumpy(getattr(s, name)) for s in runs)
        np.testing.assert_array_equal(a.view(np.uint32 if a.dtype == np.float32 else np.uint64),
                                      b.view(np.uint32 if b.dtype == np.float32 else np.uint64))
