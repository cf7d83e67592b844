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

from helpers import sph_twin as twin  # noqa: E402
from helpers.sph_states import random_state as _random_state  # noqa: E402

from particles.backends.sph_clock import CLOCK_DT, CLOCK_EULER, StepRecord  # noqa: E402

_nan, _up = twin.nan, twin.upload
_forces_on_both, _assert_forces_close = twin.forces_on_both, twin.assert_forces_close

# fresh random states on every run; SPH_TEST_SEED=... repeats one (failures print it)
SEED = int(os.environ.get("SPH_TEST_SEED", np.random.SeedSequence().entropy % 2 ** 31))


def random_state(*args, seed: int = 0, **kwargs):
    print(f"random SPH state: SPH_TEST_SEED={SEED} (offset {seed})")
    return _random_state(*args, seed=SEED + seed, **kwargs)

CASES = [("lucy", 3, "linear"), ("cubic", 3, "tait"), ("wendland", 3, "tait"),
         ("wendland", 2, "tait"), ("cubic", 2, "linear")]


def _clock(dt: float, euler: bool = False) -> np.ndarray:
    """A step's clock (backends/sph_clock.py) holding ``dt`` and the corrective flag."""
    clock = StepRecord(np).clock.copy()
    clock[CLOCK_DT], clock[CLOCK_EULER] = dt, float(euler)
    return clock


def _setup(gpu, st):
    gpu.set_parameters(st["params"])
    return {k: _up(st[k]) for k in ("index", "cell_start", "cell_end", "sorted_pos", "sorted_vel",
                                    "sorted_rho", "sorted_mass", "sorted_type", "sorted_press",
                                    "rho", "mass", "ptype", "pos", "vel")}


def test_simparams_layout_on_the_device(gpu):
    from particles.params import SimParams
    assert gpu.simparams_layout() == SimParams().layout()


def _assert_reorder_sph(gpu, st, d):
    """reorderSPHD on poisoned outputs (the state's dtype): the twin's sorted copies and the
    pressures of the sorted densities (as test_eos: pow's last bits differ on the device)."""
    n, real = st["n"], st["rho"].dtype
    r, m, t = _nan(n, real), _nan(n, real), cp.full(n, 0xDEADBEEF, dtype=cp.uint32)
    p = _nan(n, real)
    gpu.sph_reorder(r, m, t, p, d["index"], d["rho"], d["mass"], d["ptype"], n)
    np.testing.assert_array_equal(cp.asnumpy(r), st["sorted_rho"])
    np.testing.assert_array_equal(cp.asnumpy(m), st["sorted_mass"])
    np.testing.assert_array_equal(cp.asnumpy(t), st["sorted_type"])
    np.testing.assert_allclose(cp.asnumpy(p), st["sorted_press"], rtol=1e-5,
                               atol=1e-5 * float(np.abs(st["sorted_press"]).max()))


@pytest.mark.parametrize("seed", [11, 12])
def test_reorder_sph(gpu, seed):
    st = random_state(seed=seed, n=5000)
    _assert_reorder_sph(gpu, st, _setup(gpu, st))


def _assert_density_close(gpu, ref, st, d, rtol=1e-5):
    """Densidad_updateD on poisoned outputs against its twin, whose densities are finite."""
    rd, _ = twin.assert_density_close(gpu, ref, st, d, rtol=rtol)
    assert np.all(np.isfinite(rd))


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
                      _up(_clock(2e-3)), n)
    rph, rvh, rrh = (np.full((n, 4), np.nan, np.float32), np.full((n, 4), np.nan, np.float32),
                     np.full(n, np.nan, np.float32))
    ref.sph_predictor(rph, rvh, rrh, st["pos"], st["vel"], st["rho"], acc, drho, st["ptype"],
                      _clock(2e-3), n)
    np.testing.assert_allclose(cp.asnumpy(ph), rph, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(cp.asnumpy(vh), rvh, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(cp.asnumpy(rh), rrh, rtol=1e-6)
    pos, vel, rho = st["pos"].copy(), st["vel"].copy(), st["rho"].copy()
    gp, gv, gr = _up(pos), _up(vel), _up(rho)
    gpu.sph_corrector(gp, gv, gr, rh, _up(acc), _up(drho), d["ptype"], _up(_clock(2e-3)), n)
    ref.sph_corrector(pos, vel, rho, rrh, acc, drho, st["ptype"], _clock(2e-3), n)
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
    gpu_verlet.sph_verlet(*dev, _up(acc), _up(drho), _up(st["ptype"]), _up(_clock(1.3e-3, euler)),
                          n)
    ref.sph_verlet(*host, acc, drho, st["ptype"], _clock(1.3e-3, euler), n)
    for g, h in zip(dev, host):
        g = cp.asnumpy(g)
        assert np.all(np.isfinite(g[fluid]))
        np.testing.assert_allclose(g, h, rtol=1e-6, atol=1e-7)
    # the kernel writes every fluid entry: poisoned outputs come back finite and equal
    poisoned = [_up(a) for a in (st["pos"], st["vel"], st["rho"], vel_m1, rho_m1)]
    poisoned[3][cp.asarray(fluid)] = np.nan  # v^{n-1} is read only by the two-step update
    poisoned[4][cp.asarray(fluid)] = np.nan
    gpu_verlet.sph_verlet(*poisoned, _up(acc), _up(drho), _up(st["ptype"]),
                          _up(_clock(1.3e-3, True)), n)
    for k in (3, 4):  # after a corrective step they hold v^n, rho^n
        np.testing.assert_array_equal(cp.asnumpy(poisoned[k])[fluid],
                                      (st["vel"], st["rho"])[k - 3][fluid])


def test_verlet_short_runs_match_the_reference():
    """A few Verlet steps of the dam break on both backends stay close (the corrective
    step included)."""
    from particles.models import sph
    from particles.scene import cases
    out = {}
    for b in ("numpy", "cuda"):
        s = sph.SPHSystem(cases.dambreak(10).replace(integrator="verlet"), backend=b)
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
    twin.assert_wall_pressure_close(d, p, r, v)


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
                               _up(acc), _up(drho), _up(st["ptype"]), _up(_clock(dt)), n)
    rph, rvh, rrh = (np.full((n, 4), np.nan, np.float32), np.full((n, 4), np.nan, np.float32),
                     np.full(n, np.nan, np.float32))
    ref.sph_predictor(rph, rvh, rrh, st["pos"], st["vel"], st["rho"], acc, drho, st["ptype"],
                      _clock(dt), n)
    np.testing.assert_allclose(cp.asnumpy(ph), rph, rtol=1e-6, atol=1e-7)
    period = st["params"].sphPeriodZ
    fluid = st["ptype"] == 0
    unwrapped = st["pos"][fluid, 2] + np.float32(0.5 * dt) * st["vel"][fluid, 2]
    assert ((unwrapped < 0) | (unwrapped >= period)).sum() > 0  # some crossed the seam
    assert np.all((rph[:, 2] >= 0) & (rph[:, 2] <= period))
    pos, vel, rho = st["pos"].copy(), st["vel"].copy(), st["rho"].copy()
    gp, gv, gr = _up(pos), _up(vel), _up(rho)
    gpu_periodic.sph_corrector(gp, gv, gr, rh, _up(acc), _up(drho), _up(st["ptype"]),
                               _up(_clock(dt)), n)
    ref.sph_corrector(pos, vel, rho, rrh, acc, drho, st["ptype"], _clock(dt), n)
    np.testing.assert_allclose(cp.asnumpy(gp), pos, rtol=1e-6, atol=1e-7)
    vm1 = rng.normal(size=(n, 4)).astype(np.float32)
    rm1 = rng.uniform(950.0, 1050.0, n).astype(np.float32)
    for euler in (False, True):
        host = [st["pos"].copy(), st["vel"].copy(), st["rho"].copy(), vm1.copy(), rm1.copy()]
        dev = [_up(a) for a in host]
        gpu_periodic.sph_verlet(*dev, _up(acc), _up(drho), _up(st["ptype"]),
                                _up(_clock(dt, euler)), n)
        ref.sph_verlet(*host, acc, drho, st["ptype"], _clock(dt, euler), n)
        for g, h in zip(dev, host):
            np.testing.assert_allclose(cp.asnumpy(g), h, rtol=1e-6, atol=1e-7)


def test_periodic_slab_short_run_matches_the_reference():
    """A few steps of the slab dam break on both backends stay close."""
    from particles.models import sph
    from particles.scene import cases
    out = {}
    for b in ("numpy", "cuda"):
        s = sph.SPHSystem(cases.dambreak(6, slab=True), backend=b)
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
    from particles.models import sph
    from particles.scene import cases
    out = {}
    for b in ("numpy", "cuda"):
        s = sph.SPHSystem(cases.dambreak(10), backend=b)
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
                        _up(drho), _up(st["ptype"]), _up(_clock(dt)), n)
    rph, rvh, rrh = np.full((n, 4), np.nan), np.full((n, 4), np.nan), np.full(n, np.nan)
    ref.sph_predictor(rph, rvh, rrh, st["pos"], st["vel"], st["rho"], acc, drho, st["ptype"],
                      _clock(dt), n)
    for g, h in ((ph, rph), (vh, rvh), (rh, rrh)):
        np.testing.assert_array_equal(cp.asnumpy(g), h)
    host = [st["pos"].copy(), st["vel"].copy(), st["rho"].copy()]
    dev = [_up(a) for a in host]
    gpu64.sph_corrector(*dev, rh, _up(acc), _up(drho), _up(st["ptype"]), _up(_clock(dt)), n)
    ref.sph_corrector(*host, rrh, acc, drho, st["ptype"], _clock(dt), n)
    for g, h in zip(dev, host):
        np.testing.assert_array_equal(cp.asnumpy(g), h)
    for euler in (False, True):
        host = [st["pos"].copy(), st["vel"].copy(), st["rho"].copy(), vm1.copy(), rm1.copy()]
        dev = [_up(a) for a in host]
        gpu64.sph_verlet(*dev, _up(acc), _up(drho), _up(st["ptype"]), _up(_clock(dt, euler)), n)
        ref.sph_verlet(*host, acc, drho, st["ptype"], _clock(dt, euler), n)
        for g, h in zip(dev, host):
            np.testing.assert_array_equal(cp.asnumpy(g), h)


@pytest.mark.parametrize("integrator", ["symplectic", "verlet"])
def test_float64_short_runs_match_the_reference(integrator):
    """20 steps of a float64 dam break on both backends: the same double arithmetic but for
    pow's last bits, so 1e-11 m apart at most (float32 runs: 1e-4 m)."""
    from particles.models import sph
    from particles.scene import cases
    out = {}
    for b in ("numpy", "cuda"):
        s = sph.SPHSystem(cases.dambreak(10).replace(precision="float64", integrator=integrator),
                          backend=b)
        assert s.pos.dtype == s.sorted_pos.dtype == s.acc.dtype == np.float64
        for _ in range(20):
            s.step()
        out[b] = s.host_state()
    assert out["cuda"]["pos"].dtype == np.float64
    np.testing.assert_allclose(out["cuda"]["pos"], out["numpy"]["pos"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(out["cuda"]["rho"], out["numpy"]["rho"], rtol=1e-12)



def _bits_dtype(real):
    return np.uint64 if real is np.float64 else np.uint32


def _backends(real):
    from particles.backends.reference import ReferenceBackend
    flags = {"PARTICLES_SPH_FLOAT64": 1} if real is np.float64 else {}
    return CudaBackend(flags), ReferenceBackend(flags)


REALS = pytest.mark.parametrize("real", [np.float32, np.float64], ids=["float32", "float64"])


@REALS
@pytest.mark.parametrize("n", [1, 31, 1000, 1_000_003])
def test_cfl_maxima_kernel_equals_the_twin(real, n):
    """sphMaxAccelerationD against the reference's maxima on fresh random accelerations: the
    same bit patterns; a NaN reported as NaN."""
    from particles.backends.ordered_bits import from_ordered_bits
    gpu, ref = _backends(real)
    rng = np.random.default_rng(SEED + n)
    acc = rng.normal(0.0, 50.0, (n, 4)).astype(real)
    acc[:, 3] = np.abs(acc[:, 3])
    for poison_nan in (False, True):
        if poison_nan:
            acc[n // 2, 2] = np.nan
        bits, host = cp.zeros(2, _bits_dtype(real)), np.zeros(2, _bits_dtype(real))
        gpu.sph_max_acceleration(bits, _up(acc), n)
        ref.sph_max_acceleration(host, acc, n)
        np.testing.assert_array_equal(cp.asnumpy(bits), host)
        a2, w = from_ordered_bits(host, real)
        assert bool(np.isnan(a2)) == poison_nan and np.isfinite(w)


# (max |a|^2, max visc, fixed dt, time, settle time, steps done, N_s)
TIME_STEP_CASES = [(4.0e4, 0.3, 0.0, 0.0, 0.0, 0, 40), (0.0, 0.0, 0.0, 0.5, 0.0, 7, 40),
                   (1.0e9, 12.0, 0.0, 0.1, 0.2, 39, 40), (3.0, 0.01, 2.5e-5, 0.05, 0.1, 80, 40),
                   (np.nan, 0.3, 0.0, 0.0, 0.0, 3, 30), (np.inf, 0.3, 0.0, 1.0, 0.0, 3, 30),
                   (2.0, np.nan, 0.0, 1.0, 0.0, 5, 7)]


@REALS
@pytest.mark.parametrize("case", TIME_STEP_CASES)
def test_time_step_kernel_equals_the_twin(real, case):
    """sphTimeStepD against its twin: the clock (dt, time, steps, settling factor,
    corrective flag) and what a non-finite maximum leaves in the record, to the bit."""
    from particles.backends.ordered_bits import to_ordered_bits
    a2, w, fixed, time, settle, done, every = case
    gpu, ref = _backends(real)
    args = (0.0103, 23.9, 0.2, 0.125 * 0.0103 ** 2 / 1e-6, fixed, settle, 0.03, every)
    bits = to_ordered_bits([a2, w], real)
    records = []
    for backend, xp in ((gpu, cp), (ref, np)):
        r = StepRecord(xp)
        r.reset(time, done, 1.0)
        backend.sph_time_step(r.clock, xp.asarray(bits), r.status, r.status_value, *args)
        records.append(r)
    _assert_records_equal(cp.asnumpy(records[0].buffer), records[1].buffer)


def _assert_records_equal(device: np.ndarray, host: np.ndarray, msg: str = "") -> None:
    """Two step records equal: the clock to the bit but for the settling factor (CUDA's
    double exp is within an ulp of the host's), the status to the bit, the values with NaN
    as NaN (its payload may differ)."""
    from particles.backends.sph_clock import CLOCK_SETTLE, split
    (gc, gv, gs), (hc, hv, hs) = split(device), split(host)
    keep = np.arange(len(gc)) != CLOCK_SETTLE
    np.testing.assert_array_equal(gc[keep].view(np.uint64), hc[keep].view(np.uint64), msg)
    np.testing.assert_allclose(gc[CLOCK_SETTLE], hc[CLOCK_SETTLE], rtol=4e-16, err_msg=msg)
    np.testing.assert_array_equal(gs, hs, msg)
    np.testing.assert_array_equal(gv, hv, msg)


@REALS
def test_check_kernels_equal_the_twins(real):
    """sphCheckD and sphCheckRecordD on states with bad densities, positions, velocities or
    particles outside the grid, all at once, and none: the same record, to the bit."""
    gpu, ref = _backends(real)
    rng = np.random.default_rng(SEED + 7)
    n = 20_000
    pos = rng.uniform(0.0, 1.0, (n, 4)).astype(real)
    vel = rng.normal(size=(n, 4)).astype(real)
    rho = rng.uniform(900.0, 1100.0, n).astype(real)
    ptype = (rng.uniform(size=n) < 0.2).astype(np.uint32)
    lo, hi = (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)
    for bad in range(7):
        p, v, r = pos.copy(), vel.copy(), rho.copy()
        if bad == 1:
            r[rng.integers(0, n, 5)] = 2000.0
        elif bad == 2:
            p[rng.integers(0, n, 3), 1] = np.inf
        elif bad == 3:
            v[rng.integers(0, n, 3), 2] = np.nan
        elif bad == 4:
            p[rng.integers(0, n, 4), 0] = 1.5
        elif bad == 5:  # all at once: the density is reported first
            r[n - 1], p[n - 2, 0], v[n - 3, 0] = 10.0, np.nan, np.nan
        elif bad == 6:  # faster than the bound (|v| = 10), fluid and walls alike
            v[rng.integers(0, n, 6), :3] = (6.0, 8.0, 0.5)
        records = []
        for backend, xp in ((gpu, cp), (ref, np)):
            rec = StepRecord(xp)
            rec.reset(0.25, 12, 1e-3)
            args = [xp.asarray(a) for a in (p, v, r, ptype)]
            backend.sph_check(rec.status, rec.clock, *args, 500.0, 1500.0, 100.0, lo, hi, 2, n)
            backend.sph_check_record(rec.status, rec.status_value, rec.clock, *args[:3])
            records.append(rec)
        _assert_records_equal(cp.asnumpy(records[0].buffer), records[1].buffer, f"case {bad}")


def test_settle_and_summation_kernels_equal_the_twins():
    """sphSettleD (in and out of a settling phase) and sphSummationD on random states: the
    twins' bits (walls keep their densities)."""
    gpu, ref = _backends(np.float32)
    rng = np.random.default_rng(SEED + 8)
    n = 30_001
    vel = rng.normal(size=(n, 4)).astype(np.float32)
    for factor in (1.0, 0.987):
        clock = _clock(1e-4)
        clock[3] = factor  # CLOCK_SETTLE
        g, h = _up(vel), vel.copy()
        gpu.sph_settle(g, _up(clock), n)
        ref.sph_settle(h, clock, n)
        np.testing.assert_array_equal(cp.asnumpy(g), h)
    rho = rng.uniform(990.0, 1010.0, n).astype(np.float32)
    dens = rng.uniform(990.0, 1010.0, n).astype(np.float32)
    ptype = (rng.uniform(size=n) < 0.3).astype(np.uint32)
    g, h = _up(rho), rho.copy()
    gpu.sph_summation(g, _up(dens), _up(ptype), n)
    ref.sph_summation(h, dens, ptype, n)
    np.testing.assert_array_equal(cp.asnumpy(g), h)


@pytest.mark.parametrize("integrator", ["symplectic", "verlet"])
def test_a_captured_step_gives_the_bits_of_launches(integrator):
    """The SPH step as one CUDA graph and launched kernel by kernel: the same states, dts
    and clock to the bit after 45 steps."""
    from particles.models import sph
    from particles.scene import cases
    scene = cases.dambreak(12).replace(integrator=integrator)
    runs = [sph.SPHSystem(scene, backend="cuda", cuda_graph=g) for g in (True, False)]
    assert runs[0].grid.capture.active and not runs[1].grid.capture.active
    dts = []
    for s in runs:
        s.advance(40)
        dts.append([s.step() for _ in range(5)])
    assert dts[0] == dts[1]
    for name in ("pos", "vel", "rho"):
        a, b = (cp.asnumpy(getattr(s, name)) for s in runs)
        np.testing.assert_array_equal(a.view(np.uint8), b.view(np.uint8), err_msg=name)
    assert runs[0].time == runs[1].time and runs[0].steps == 45


def test_a_diverging_captured_run_names_the_step_particle_and_value():
    """A NaN velocity put into a graph-replayed run: SPHDivergence at the step it was found,
    with the particle and the value, at the next read of the record."""
    from particles.models import sph
    from particles.scene import cases
    s = sph.SPHSystem(cases.hydrostatic(10), backend="cuda")
    s.advance(20)
    s.vel[12, 0] = np.nan
    with pytest.raises(sph.SPHDivergence) as info:
        s.advance(20)
    assert info.value.step == 21 and info.value.index == 12
    assert info.value.quantity == "velocity"
    assert "particle 12 has velocity (nan, " in str(info.value)
