"""A backend that runs the SPH CUDA kernels compiled for the host (scripts/emu_sph.cpp).

    python3 scripts/emu_sph.py            # twin checks of every SPH kernel + short dam breaks
                                          # (each integrator), then with PARTICLES_SPH_ACCUM64=1,
                                          # then with PARTICLES_SPH_PERIODIC=1 (a z-periodic slab),
                                          # then with PARTICLES_SPH_FLOAT64=1 (a float64 state)

Only for checking the kernels' logic where no GPU exists; the GPU tests are the real check.
"""
from __future__ import annotations

import ctypes
import hashlib
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from particles.backends.reference import ReferenceBackend  # noqa: E402


def build(defines: dict | None = None, kernel_dir: Path | None = None) -> ctypes.CDLL:
    """The emulation library, compiled with the model flags ``defines`` as -D options, from
    ``kernel_dir`` (default: kernels/; another is a copy, as scripts/collide_study.py's)."""
    tag = "_".join(f"{k}{v}" for k, v in sorted((defines or {}).items()))
    if kernel_dir is not None:
        tag += "_" + hashlib.sha1(str(Path(kernel_dir).resolve()).encode()).hexdigest()[:10]
    out = Path(tempfile.gettempdir()) / f"emu_sph{('_' + tag) if tag else ''}.so"
    include = Path(kernel_dir).resolve().parent if kernel_dir is not None else ROOT
    # emu_sph.cpp includes "kernels/..." from the include path: kernel_dir must be named kernels
    assert kernel_dir is None or Path(kernel_dir).name == "kernels", kernel_dir
    subprocess.run(["g++", "-O2", "-std=c++17", "-ffp-contract=off", "-shared", "-fPIC", "-w",
                    f"-I{include}", *[f"-D{k}={int(v)}" for k, v in sorted((defines or {}).items())],
                    str(ROOT / "scripts" / "emu_sph.cpp"), "-o", str(out)], check=True)
    return ctypes.CDLL(str(out))


def _p(a):
    return ctypes.c_void_p(a.ctypes.data) if isinstance(a, np.ndarray) else a


class EmuBackend(ReferenceBackend):
    """The reference backend with the SPH step functions replaced by the emulated kernels."""

    name = "emu"

    def __init__(self, defines: dict | None = None, kernel_dir: Path | None = None):
        super().__init__(defines)
        self.lib = build(defines, kernel_dir)
        self._dt = ctypes.c_double if self.real is np.float64 else ctypes.c_float  # real dt

    def set_parameters(self, params):
        super().set_parameters(params)
        b = params.to_bytes()
        assert self.lib.emuParamsSize() == len(b), "SimParams size differs from the header"
        self.lib.emuSetParams(b, len(b))

    def _run(self, name, n, *args):
        f = getattr(self.lib, name)
        cargs = [_p(a) if isinstance(a, np.ndarray) else a for a in args]
        for i in range(n):
            self.lib.emuSetThread(ctypes.c_uint(i))
            f(*cargs)

    def calc_hash(self, h, idx, pos, n):
        self._run("calcHashD", n, h, idx, pos, ctypes.c_uint(n))

    def reorder_data_and_find_cell_start(self, cs, ce, spos, svel, h, idx, pos, vel, n, cells):
        cs[:cells] = 0xFFFFFFFF
        f = self.lib.reorderDataAndFindCellStartD
        cargs = [_p(a) for a in (cs, ce, spos, svel, h, idx, pos, vel)] + [ctypes.c_uint(n)]
        for i in range(n):  # blocks of 256 as the cuda backend's, threads in order
            self.lib.emuSetBlockThread(ctypes.c_uint(i // 256), ctypes.c_uint(i % 256),
                                       ctypes.c_uint(256))
            f(*cargs)

    def sph_max_acceleration(self, acc, n):
        """sphMaxAccelerationD with one thread per block (n blocks), from zeroed maxima."""
        from particles.backends.reference import from_ordered_bits
        bits = np.zeros(2, np.uint64 if self.real is np.float64 else np.uint32)
        self.lib.emuSetGridDim(ctypes.c_uint(n))
        for i in range(n):
            self.lib.emuSetBlockThread(ctypes.c_uint(i), ctypes.c_uint(0), ctypes.c_uint(1))
            self.lib.sphMaxAccelerationD(_p(bits), _p(acc), ctypes.c_uint(n))
        self.lib.emuSetGridDim(ctypes.c_uint(1))
        a2, w = from_ordered_bits(bits, self.real)
        return float(a2), float(w)

    def sph_reorder(self, sr, sm, st, idx, rho, mass, ptype, n):
        self._run("reorderSPHD", n, sr, sm, st, idx, rho, mass, ptype, ctypes.c_uint(n))

    def sph_density(self, dens, ksum, spos, smass, srho, idx, cs, ce, n):
        self._run("Densidad_updateD", n, dens, ksum, spos, smass, srho, idx, cs, ce,
                  ctypes.c_uint(n))

    def sph_eos(self, press, rho, n):
        self._run("eosD", n, press, rho, ctypes.c_uint(n))

    def sph_wall_pressure(self, sp, sr, sv, spos, st, cs, ce, n):
        self._run("wallPressureD", n, sp, sr, sv, spos, st, cs, ce, ctypes.c_uint(n))

    def sph_forces(self, acc, drho, spos, svel, srho, spress, smass, st, idx, cs, ce, n):
        self._run("collideSPHD", n, acc, drho, spos, svel, srho, spress, smass, st, idx, cs, ce,
                  ctypes.c_uint(n))

    def sph_predictor(self, ph, vh, rh, pos, vel, rho, acc, drho, pt, half_dt, n):
        self._run("sphPredictorD", n, ph, vh, rh, pos, vel, rho, acc, drho, pt,
                  self._dt(half_dt), ctypes.c_uint(n))

    def sph_corrector(self, pos, vel, rho, rh, acc, drho, pt, dt, n):
        self._run("sphCorrectorD", n, pos, vel, rho, rh, acc, drho, pt, self._dt(dt),
                  ctypes.c_uint(n))

    def sph_verlet(self, pos, vel, rho, vm1, rm1, acc, drho, pt, dt, euler, n):
        self._run("sphVerletD", n, pos, vel, rho, vm1, rm1, acc, drho, pt, self._dt(dt),
                  ctypes.c_uint(1 if euler else 0), ctypes.c_uint(n))


# the opt-in model flags the emulation is built with by main(): the laminar term (with
# nu_0 = 0 it adds nothing) and the Verlet kernel
EMU_FLAGS = {"PARTICLES_SPH_LAMINAR": 1, "PARTICLES_SPH_VERLET": 1}


def forces_on_both(a, b, st):
    """sph_forces of two backends on the same sorted state, outputs poisoned first."""
    n, real = st["n"], st["sorted_pos"].dtype
    out = []
    for backend in (a, b):
        acc, drho = np.full((n, 4), np.nan, real), np.full(n, np.nan, real)
        backend.sph_forces(acc, drho, st["sorted_pos"], st["sorted_vel"], st["sorted_rho"],
                           st["sorted_press"], st["sorted_mass"], st["sorted_type"], st["index"],
                           st["cell_start"], st["cell_end"], n)
        out += [acc, drho]
    return tuple(out)


def verlet_equal(a: ReferenceBackend, b: ReferenceBackend) -> bool:
    """sphVerletD (both branches), sphPredictorD and sphCorrectorD of ``a`` and ``b`` on a
    random state: the same float32 operations, so equal to the bit."""
    from sph_states import random_state
    return integrators_equal(a, b, random_state(n=700, seed=9), 1.3e-3, seed=10)[0]


def check_accum64() -> float:
    """Worst relative difference of the emulated kernels built with PARTICLES_SPH_ACCUM64=1
    (and the laminar term and Verlet kernel) against the reference with the same flags
    (densities, accelerations with and without a laminar viscosity, drho/dt; Verlet to
    the bit, else 1)."""
    from sph_states import random_state
    flags = {"PARTICLES_SPH_ACCUM64": 1, **EMU_FLAGS}
    emu = EmuBackend(flags)
    worst = 0.0
    for kernel, dim, eos, nu in [("wendland", 2, "tait", 0.0), ("cubic", 3, "linear", 0.0),
                                 ("wendland", 2, "tait", 0.05)]:
        st = random_state(kernel, dim, eos, n=600, seed=3)
        if nu > 0:
            st["params"].sphLaminarNu = nu
            st["params"].sphWallNoSlip = 1
        ref = ReferenceBackend(flags)
        ref.set_parameters(st["params"])
        emu.set_parameters(st["params"])
        n = st["n"]
        out = [np.full(n, np.nan, np.float32) for _ in range(4)]
        for b, (d, k) in ((ref, out[:2]), (emu, out[2:])):
            b.sph_density(d, k, st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                          st["index"], st["cell_start"], st["cell_end"], n)
        worst = max(worst, np.max(np.abs(out[2] / out[0] - 1)), np.max(np.abs(out[3] / out[1] - 1)))
        args = (st["sorted_pos"], st["sorted_vel"], st["sorted_rho"], st["sorted_press"],
                st["sorted_mass"], st["sorted_type"], st["index"], st["cell_start"],
                st["cell_end"], n)
        acc = [np.full((n, 4), np.nan, np.float32) for _ in range(2)]
        dr = [np.full(n, np.nan, np.float32) for _ in range(2)]
        ref.sph_forces(acc[0], dr[0], *args)
        emu.sph_forces(acc[1], dr[1], *args)
        am = np.linalg.norm(acc[0][:, :3], axis=1)
        e = np.linalg.norm(acc[1][:, :3] - acc[0][:, :3], axis=1) / np.maximum(am, 1e-2 * am.max())
        worst = max(worst, e.max(), np.max(np.abs(dr[1] - dr[0])) / np.abs(dr[0]).max())
    if not verlet_equal(ReferenceBackend(flags), emu):
        worst = 1.0
    print(f"emulated kernels with PARTICLES_SPH_ACCUM64=1 (+ laminar, Verlet) vs the twin: "
          f"worst {worst:.2e}")
    return float(worst)


def kernel_differences(ref: ReferenceBackend, emu: EmuBackend, st: dict) -> dict:
    """Worst relative differences of Densidad_updateD, wallPressureD and collideSPHD
    against their twins on one sorted state (``st``'s params set on both), every output
    poisoned first (the wall entries, which wallPressureD writes in place)."""
    n, real = st["n"], st["sorted_pos"].dtype
    out = {}
    a = [np.full(n, np.nan, real) for _ in range(4)]
    ref.sph_density(a[0], a[1], st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                    st["index"], st["cell_start"], st["cell_end"], n)
    emu.sph_density(a[2], a[3], st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                    st["index"], st["cell_start"], st["cell_end"], n)
    out["density"] = max(np.max(np.abs(a[2] / a[0] - 1)), np.max(np.abs(a[3] / a[1] - 1)))
    wall = st["sorted_type"] == 1
    p1, r1, v1 = st["sorted_press"].copy(), st["sorted_rho"].copy(), st["sorted_vel"].copy()
    for arr in (p1, r1, v1):
        arr[wall] = np.nan
    p2, r2, v2 = p1.copy(), r1.copy(), v1.copy()
    ref.sph_wall_pressure(p1, r1, v1, st["sorted_pos"], st["sorted_type"],
                          st["cell_start"], st["cell_end"], n)
    emu.sph_wall_pressure(p2, r2, v2, st["sorted_pos"], st["sorted_type"],
                          st["cell_start"], st["cell_end"], n)
    out["wall p"] = np.max(np.abs(p2 - p1)) / np.abs(p1).max()
    out["wall v"] = np.max(np.abs(v2 - v1)) / max(np.abs(v1).max(), 1e-30)
    acc1, d1, acc2, d2 = forces_on_both(ref, emu, st)
    am = np.linalg.norm(acc1[:, :3], axis=1)
    out["acc"] = (np.linalg.norm(acc2[:, :3] - acc1[:, :3], axis=1)
                  / np.maximum(am, 1e-2 * am.max())).max()
    out["drho"] = np.max(np.abs(d2 - d1)) / np.abs(d1).max()
    out["viscdt"] = np.max(np.abs(acc2[:, 3] - acc1[:, 3])) / acc1[:, 3].max()
    # a NaN left anywhere (an output not written) makes the difference NaN: count it as 1
    return {k: float(v) if np.isfinite(v) else 1.0 for k, v in out.items()}


# the periodic slab's build: PARTICLES_SPH_PERIODIC with the opt-in terms above
PERIODIC_FLAGS = {"PARTICLES_SPH_PERIODIC": 1, **EMU_FLAGS}


def integrators_equal(a: ReferenceBackend, b: ReferenceBackend, st: dict, dt: float,
                      seed: int) -> tuple[bool, int]:
    """sphPredictorD, sphCorrectorD and sphVerletD (both branches) of ``a`` and ``b`` on the
    random state ``st`` (its params set on both; derivatives drawn with ``seed``), half-state
    outputs poisoned: equal to the bit (the same operations in the state's dtype, a periodic
    slab's z wrap included), and how many fluid particles the predictor carried across the
    seam (0 where z is not periodic)."""
    a.set_parameters(st["params"])
    b.set_parameters(st["params"])
    rng = np.random.default_rng(seed)
    n, real = st["n"], st["pos"].dtype
    acc = rng.normal(size=(n, 4)).astype(real)
    drho = rng.normal(size=n).astype(real)
    vm1 = rng.normal(size=(n, 4)).astype(real)
    rm1 = rng.uniform(990, 1010, n).astype(real)
    outs = []
    for be in (a, b):
        half = [np.full((n, 4), np.nan, real), np.full((n, 4), np.nan, real),
                np.full(n, np.nan, real)]
        be.sph_predictor(*half, st["pos"], st["vel"], st["rho"], acc, drho, st["ptype"],
                         0.5 * dt, n)
        full = [st["pos"].copy(), st["vel"].copy(), st["rho"].copy()]
        be.sph_corrector(*full, half[2], acc, drho, st["ptype"], dt, n)
        verlet = []
        for euler in (False, True):
            arrs = [st["pos"].copy(), st["vel"].copy(), st["rho"].copy(), vm1.copy(), rm1.copy()]
            be.sph_verlet(*arrs, acc, drho, st["ptype"], dt, euler, n)
            verlet += arrs
        outs.append(half + full + verlet)
    equal = all(np.array_equal(x.view(np.uint8), y.view(np.uint8)) for x, y in zip(*outs))
    period = st["params"].sphPeriodZ
    if not period:
        return equal, 0
    fluid = st["ptype"] == 0
    unwrapped = st["pos"][fluid, 2] + real.type(0.5 * dt) * st["vel"][fluid, 2]
    return equal, int(((unwrapped < 0) | (unwrapped >= period)).sum())


def check_periodic() -> dict:
    """The emulated kernels built with PARTICLES_SPH_PERIODIC=1 (and the laminar term and
    Verlet) against the twin with the same flags on random slabs whose z fills the period
    (about half the neighbours across the seam), outputs poisoned: worst relative
    differences ("integrators": 0 when equal to the bit and some particle crossed, else 1;
    "slab dam break": the largest position difference after 10 steps, m)."""
    from sph_states import random_state
    emu = EmuBackend(PERIODIC_FLAGS)
    ref = ReferenceBackend(PERIODIC_FLAGS)
    worst = {}
    for kernel, eos, no_slip, nu in [("wendland", "tait", 1, 0.05), ("cubic", "linear", 0, 0.0),
                                     ("lucy", "linear", 1, 0.0)]:
        st = random_state(kernel, 3, eos, n=1500, seed=17, periodic=True)
        st["params"].sphWallNoSlip = no_slip
        st["params"].sphLaminarNu = nu
        ref.set_parameters(st["params"])
        emu.set_parameters(st["params"])
        for k, v in kernel_differences(ref, emu, st).items():
            worst[k] = max(worst.get(k, 0), v)
    equal, crossed = integrators_equal(ref, emu, random_state(n=700, seed=19, periodic=True),
                                       0.05, seed=20)
    worst["integrators"] = 0.0 if equal and crossed > 0 else 1.0
    # a short slab dam break through the emulated kernels against the reference
    from particles import sph
    worst["slab dam break"] = emulated_run_difference(sph.dambreak(6, slab=True), emu)
    for k, v in worst.items():
        print(f"periodic slab (PARTICLES_SPH_PERIODIC=1), emulated vs twin: {k:14s} {v:.2e}"
              + (f" ({crossed} particles across the seam)" if k == "integrators" else ""))
    return worst


def emulated_run_difference(scene, emu, steps: int = 10) -> float:
    """Largest position difference (m) after ``steps`` steps of ``scene`` on the reference
    and on the emulated kernels (the same system, its backend swapped)."""
    from particles import sph
    states = []
    for backend in (None, emu):
        s = sph.SPHSystem(scene, backend="numpy")
        if backend is not None:
            s._backend = backend
            backend.set_parameters(s.params)
        for _ in range(steps):
            s.step()
        states.append(s.host_state()["pos"])
    return float(np.abs(states[1] - states[0]).max())


def periodic_ok(worst: dict) -> bool:
    return worst["density"] < 1e-5 and worst["acc"] < 1e-4 and worst["drho"] < 1e-4 and \
        worst["wall p"] < 1e-4 and worst["integrators"] == 0 and worst["slab dam break"] < 1e-4


def neighbours_equal(emu: EmuBackend, st: dict) -> bool:
    """calcHashD, (the twin's sort,) reorderDataAndFindCellStartD and reorderSPHD emulated on
    the unsorted arrays of ``st``, outputs poisoned: the twin's hashes, cells and sorted
    copies (``st``'s), to the bit."""
    n, cells, real = st["n"], st["num_cells"], st["pos"].dtype
    h, idx = np.full(n, 0xDEADBEEF, np.uint32), np.full(n, 0xDEADBEEF, np.uint32)
    emu.calc_hash(h, idx, st["pos"], n)
    h, idx = emu.sort_particles(h, idx, n)
    cs, ce = np.full(cells, 0xDEADBEEF, np.uint32), np.full(cells, 0xDEADBEEF, np.uint32)
    out = {"sorted_pos": np.full((n, 4), np.nan, real), "sorted_vel": np.full((n, 4), np.nan, real),
           "sorted_rho": np.full(n, np.nan, real), "sorted_mass": np.full(n, np.nan, real),
           "sorted_type": np.full(n, 0xDEADBEEF, np.uint32)}
    emu.reorder_data_and_find_cell_start(cs, ce, out["sorted_pos"], out["sorted_vel"], h, idx,
                                         st["pos"], st["vel"], n, cells)
    emu.sph_reorder(out["sorted_rho"], out["sorted_mass"], out["sorted_type"], idx, st["rho"],
                    st["mass"], st["ptype"], n)
    used = st["cell_start"] != 0xFFFFFFFF
    return np.array_equal(idx, st["index"]) and np.array_equal(cs, st["cell_start"]) and \
        np.array_equal(ce[used], st["cell_end"][used]) and \
        all(np.array_equal(v, st[k]) for k, v in out.items())


# the float64 build: PARTICLES_SPH_FLOAT64 with every opt-in term (the periodic code only acts
# where sphPeriodZ > 0, so one build serves the plain states and the slabs)
FLOAT64_FLAGS = {"PARTICLES_SPH_FLOAT64": 1, **PERIODIC_FLAGS}
# float64 against its float64 twin: the same IEEE double operations in the same order (pow
# from the same C library), so equal but for the order-free rounding of a few ulps; 1e-12
# relative (about 4500 ulps) still leaves room for the cancellation in a particle's sum of
# ~50 pair terms of either sign, measured against 1e-2 of the largest (a condition number
# up to ~1e3); float32's checks allow 1e-5 to 1e-4.
FLOAT64_TOLERANCE = 1e-12


def check_float64() -> dict:
    """The emulated kernels built with PARTICLES_SPH_FLOAT64=1 (and every opt-in term)
    against the float64 twin, on float64 random states (plain, and slabs across the seam),
    every output poisoned: worst relative differences of eosD and the sums as
    kernel_differences; "hash, cells, reorder" (neighbours_equal) and "integrators"
    (sphPredictorD, sphCorrectorD, sphVerletD): 0 when equal to the bit, else 1;
    "<scene> (<integrator>)": the largest position difference (m) after 10 steps of a
    float64 dam break through the emulated kernels."""
    from sph_states import random_state
    from particles import sph
    emu = EmuBackend(FLOAT64_FLAGS)
    ref = ReferenceBackend(FLOAT64_FLAGS)
    worst = {}
    cases = [(k, d, e, slip, 0.0, False) for k, d, e in [
        ("lucy", 3, "linear"), ("cubic", 3, "tait"), ("wendland", 3, "tait"),
        ("wendland", 2, "tait"), ("cubic", 2, "linear")] for slip in (0, 1)]
    cases += [("wendland", 2, "tait", 1, 0.05, False), ("wendland", 3, "tait", 1, 0.05, True),
              ("cubic", 3, "linear", 0, 0.0, True)]
    equal = True
    for c, (kernel, dim, eos, slip, nu, periodic) in enumerate(cases):
        st = random_state(kernel, dim, eos, n=1200 if dim == 3 else 800, seed=30 + c,
                          periodic=periodic, real=np.float64)
        st["params"].sphWallNoSlip = slip
        st["params"].sphLaminarNu = nu
        ref.set_parameters(st["params"])
        emu.set_parameters(st["params"])
        diffs = kernel_differences(ref, emu, st)
        n = st["n"]
        press = np.full(n, np.nan)
        emu.sph_eos(press, st["sorted_rho"], n)
        diffs["eos"] = float(np.max(np.abs(press - st["sorted_press"])) /
                             np.abs(st["sorted_press"]).max())
        diffs["hash, cells, reorder"] = 0.0 if neighbours_equal(emu, st) else 1.0
        for k, v in diffs.items():
            worst[k] = max(worst.get(k, 0), v)
        equal &= integrators_equal(ref, emu, st, 0.05 if periodic else 1.3e-3, seed=40 + c)[0]
    worst["integrators"] = 0.0 if equal else 1.0
    for scene in (sph.dambreak(8), sph.dambreak(6, slab=True)):
        for integrator in sph.INTEGRATORS if not scene.periodic_z else ("symplectic",):
            run = scene.replace(precision="float64", integrator=integrator)
            worst[f"{scene.name} ({integrator})"] = emulated_run_difference(run, emu)
    for k, v in worst.items():
        print(f"float64 state (PARTICLES_SPH_FLOAT64=1), emulated vs float64 twin: {k:24s} "
              f"{v:.2e}{' m' if '(' in k else ''}")
    return worst


def float64_ok(worst: dict) -> bool:
    return all(v < FLOAT64_TOLERANCE for v in worst.values()) and worst["integrators"] == 0


def main() -> int:
    from sph_states import random_state
    emu = EmuBackend(EMU_FLAGS)
    worst = {}
    for kernel, dim, eos in [("lucy", 3, "linear"), ("cubic", 3, "tait"), ("wendland", 3, "tait"),
                             ("wendland", 2, "tait"), ("cubic", 2, "linear")]:
        for no_slip in (0, 1):
            st = random_state(kernel, dim, eos, n=1500 if dim == 3 else 800, seed=5 + dim)
            st["params"].sphWallNoSlip = no_slip
            ref = st["ref"]
            ref.set_parameters(st["params"])
            emu.set_parameters(st["params"])
            for k, v in kernel_differences(ref, emu, st).items():
                worst[k] = max(worst.get(k, 0), v)
    # the laminar term (compiled in above; with nu_0 = 0 it adds nothing to the checks above)
    from particles.backends.reference import ReferenceBackend as _Ref
    st = random_state("wendland", 2, "tait", n=800, seed=8)
    st["params"].sphLaminarNu = 0.05
    st["params"].sphWallNoSlip = 1
    ref = _Ref({"PARTICLES_SPH_LAMINAR": 1})
    ref.set_parameters(st["params"])
    emu.set_parameters(st["params"])
    acc1, _, acc2, _ = forces_on_both(ref, emu, st)
    am = np.linalg.norm(acc1[:, :3], axis=1)
    worst["laminar"] = float((np.linalg.norm(acc2[:, :3] - acc1[:, :3], axis=1)
                              / np.maximum(am, 1e-2 * am.max())).max())
    # Verlet (both branches): the same float32 operations, so equal to the bit
    verlet_ok = verlet_equal(ReferenceBackend(), emu)
    worst["verlet"] = 0.0 if verlet_ok else 1.0
    for k, v in worst.items():
        print(f"emulated kernel vs twin, worst relative difference: {k:8s} {v:.2e}")
    ok = worst["density"] < 1e-5 and worst["acc"] < 1e-4 and worst["drho"] < 1e-4 and \
        worst["laminar"] < 1e-4 and verlet_ok
    # a short dam break through the emulated kernels against the reference, each integrator
    from particles import sph
    dp = 0.0
    for integrator in sph.INTEGRATORS:
        d = emulated_run_difference(sph.dambreak(8).replace(integrator=integrator), emu)
        print(f"dam break ({integrator}), 10 steps: max position difference {d:.2e} m")
        dp = max(dp, d)
    return 0 if ok and dp < 1e-4 else 1

if __name__ == "__main__":
    rc = main()
    rc = rc or (0 if check_accum64() < 1e-6 else 1)
    rc = rc or (0 if periodic_ok(check_periodic()) else 1)
    sys.exit(rc or (0 if float64_ok(check_float64()) else 1))
