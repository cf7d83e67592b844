"""A backend that runs the SPH CUDA kernels compiled for the host (tests/emulation/emu_sph.cpp).

    python3 tests/emulation/emu_sph.py    # twin checks of every SPH kernel, the step's clock
                                          # and checks, collideD to the bit, short dam breaks
                                          # (each integrator) and a settling tank; then with
                                          # PARTICLES_SPH_ACCUM64=1, PARTICLES_SPH_PERIODIC=1 (a
                                          # z-periodic slab), PARTICLES_SPH_FLOAT64=1 (float64),
                                          # PARTICLES_SPH_STENCIL=2 (cells of half the support),
                                          # PARTICLES_SPH_NEIGHBOUR_LIST=1 (the skin's list)

Only for checking the kernels' logic where no GPU exists; the GPU tests are the real check.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from particles.backends.reference import ReferenceBackend  # noqa: E402
from particles.backends.sph_clock import (  # noqa: E402
    CLOCK_DT,
    CLOCK_EULER,
    CLOCK_SETTLE,
    CLOCK_SIZE,
    CLOCK_STEP,
    StepRecord,
)

SOURCE = HERE / "emu_sph.cpp"


def build(defines: dict | None = None, kernel_dir: Path | None = None) -> ctypes.CDLL:
    """The emulation library, compiled with the model flags ``defines`` as -D options, from
    ``kernel_dir`` (default: kernels/; another is a copy, named kernels, of an older tree).
    Built once per content: the library's name holds a digest of the flags, emu_sph.cpp
    and the headers, so an edited header is rebuilt and an unchanged one reused."""
    kernels = Path(kernel_dir).resolve() if kernel_dir is not None else ROOT / "kernels"
    # emu_sph.cpp includes "kernels/..." from the include path: the folder must be named kernels
    assert kernels.name == "kernels", kernels
    options = ["-O2", "-std=c++17", "-ffp-contract=off", "-shared", "-fPIC", "-w",
               f"-I{kernels.parent}",
               *[f"-D{k}={int(v)}" for k, v in sorted((defines or {}).items())]]
    digest = hashlib.sha1(" ".join(options).encode())
    for f in [SOURCE] + sorted(kernels.glob("*.cu*")):
        digest.update(f.name.encode() + f.read_bytes())
    out = Path(tempfile.gettempdir()) / f"emu_sph_{digest.hexdigest()[:16]}.so"
    if not out.exists():
        tmp = out.with_name(f"{out.stem}.{os.getpid()}.tmp.so")  # others may build it too
        subprocess.run(["g++", *options, str(SOURCE), "-o", str(tmp)], check=True)
        os.replace(tmp, out)
    return ctypes.CDLL(str(out))


def _p(a):
    return ctypes.c_void_p(a.ctypes.data) if isinstance(a, np.ndarray) else a


def _contiguous(*arrays):
    for a in arrays:
        if isinstance(a, np.ndarray):
            assert a.flags.c_contiguous, "the emulated kernels read contiguous arrays"


class EmuBackend(ReferenceBackend):
    """The reference backend with the SPH step functions (and calcHashD, the reorder and
    collideD) replaced by the emulated kernels."""

    name = "emu"

    def __init__(self, defines: dict | None = None, kernel_dir: Path | None = None):
        super().__init__(defines)
        self.lib = build(defines, kernel_dir)
        self._real = ctypes.c_double if self.real is np.float64 else ctypes.c_float

    def set_parameters(self, params):
        super().set_parameters(params)
        b = params.to_bytes()
        assert self.lib.emuParamsSize() == len(b), "SimParams size differs from the header"
        self.lib.emuSetParams(b, len(b))

    def _run(self, name, n, *args):
        """Kernel ``name`` on threads 0 .. n - 1 of one block, in order."""
        _contiguous(*args)
        f = getattr(self.lib, name)
        cargs = [_p(a) for a in args]
        for i in range(n):
            self.lib.emuSetThread(ctypes.c_uint(i))
            f(*cargs)

    # -- the grid and DEM kernels --------------------------------------------------------
    def calc_hash(self, h, idx, pos, n):
        self._run("calcHashD", n, h, idx, pos, ctypes.c_uint(n))

    def reorder_data_and_find_cell_start(self, cs, ce, spos, svel, h, idx, pos, vel, n, cells):
        cs[:cells] = 0xFFFFFFFF
        _contiguous(cs, ce, spos, svel, h, idx, pos, vel)
        f = self.lib.reorderDataAndFindCellStartD
        cargs = [_p(a) for a in (cs, ce, spos, svel, h, idx, pos, vel)] + [ctypes.c_uint(n)]
        for i in range(n):  # blocks of 256 as the cuda backend's, threads in order
            self.lib.emuSetBlockThread(ctypes.c_uint(i // 256), ctypes.c_uint(i % 256),
                                       ctypes.c_uint(256))
            f(*cargs)

    def collide(self, new_vel, sorted_pos, sorted_vel, idx, cs, ce, n, num_cells):
        self._run("collideD", n, new_vel, sorted_pos, sorted_vel, idx, cs, ce, ctypes.c_uint(n))

    def integrate_system(self, pos, vel, delta_time, n):
        self._run("integrateD", n, pos, vel, ctypes.c_float(delta_time), ctypes.c_uint(n))

    # -- SPH: one evaluation (sph_kernels.cuh) -------------------------------------------
    def sph_reorder(self, sr, sm, st, sp, idx, rho, mass, ptype, n):
        self._run("reorderSPHD", n, sr, sm, st, sp, idx, rho, mass, ptype, ctypes.c_uint(n))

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

    # -- SPH: the neighbour list (neighbour_list.cuh; the scan is the twin's: the
    # emulation runs one thread at a time, and cellsort's block scan needs a block) -------
    def sph_list_count(self, count, spos, cs, ce, radius, n):
        self._run("sphListCountD", n, count, spos, cs, ce, self._real(radius), ctypes.c_uint(n))

    def sph_list_fill(self, entries, offsets, spos, cs, ce, radius, n):
        self._run("sphListFillD", n, entries, offsets, spos, cs, ce, self._real(radius),
                  ctypes.c_uint(n))

    def sph_list_displacement(self, max_bits, pos, built, vel, ptype, half_dt, n):
        """sphListDisplacementD with one thread per block (n blocks) into ``max_bits``."""
        _contiguous(max_bits, pos, built, vel, ptype)
        self.lib.emuSetGridDim(ctypes.c_uint(max(n, 1)))
        for i in range(n):
            self.lib.emuSetBlockThread(ctypes.c_uint(i), ctypes.c_uint(0), ctypes.c_uint(1))
            self.lib.sphListDisplacementD(_p(max_bits), _p(pos), _p(built), _p(vel), _p(ptype),
                                          self._real(half_dt), ctypes.c_uint(n))
        self.lib.emuSetGridDim(ctypes.c_uint(1))

    # -- SPH: the step (sph_step.cuh) ------------------------------------------------------
    def sph_max_acceleration(self, max_bits, acc, n):
        """sphMaxAccelerationD with one thread per block (n blocks) into ``max_bits``."""
        _contiguous(max_bits, acc)
        self.lib.emuSetGridDim(ctypes.c_uint(max(n, 1)))
        for i in range(n):
            self.lib.emuSetBlockThread(ctypes.c_uint(i), ctypes.c_uint(0), ctypes.c_uint(1))
            self.lib.sphMaxAccelerationD(_p(max_bits), _p(acc), ctypes.c_uint(n))
        self.lib.emuSetGridDim(ctypes.c_uint(1))

    def sph_time_step(self, clock, max_bits, status, status_value, h, c0, cfl, viscous_dt,
                      fixed_dt, settle_time, settle_tau, corrective_every):
        d = ctypes.c_double
        self._run("sphTimeStepD", 1, clock, max_bits, status, status_value, d(h), d(c0), d(cfl),
                  d(viscous_dt), d(fixed_dt), d(settle_time), d(settle_tau),
                  ctypes.c_uint(corrective_every))

    def sph_predictor(self, ph, vh, rh, pos, vel, rho, acc, drho, pt, clock, n):
        self._run("sphPredictorD", n, ph, vh, rh, pos, vel, rho, acc, drho, pt, clock,
                  ctypes.c_uint(n))

    def sph_corrector(self, pos, vel, rho, rh, acc, drho, pt, clock, n):
        self._run("sphCorrectorD", n, pos, vel, rho, rh, acc, drho, pt, clock, ctypes.c_uint(n))

    def sph_verlet(self, pos, vel, rho, vm1, rm1, acc, drho, pt, clock, n):
        self._run("sphVerletD", n, pos, vel, rho, vm1, rm1, acc, drho, pt, clock,
                  ctypes.c_uint(n))

    def sph_settle(self, vel, clock, n):
        self._run("sphSettleD", n, vel, clock, ctypes.c_uint(n))

    def sph_summation(self, rho, densidad, ptype, n):
        self._run("sphSummationD", n, rho, densidad, ptype, ctypes.c_uint(n))

    def sph_check(self, status, clock, pos, vel, rho, ptype, rho_lo, rho_hi, speed_max2, lo, hi,
                  axes, n):
        r = self._real
        self._run("sphCheckD", n, status, clock, pos, vel, rho, ptype, r(rho_lo), r(rho_hi),
                  r(speed_max2),
                  *[r(v) for v in lo], *[r(v) for v in hi], ctypes.c_uint(axes), ctypes.c_uint(n))

    def sph_check_record(self, status, status_value, clock, pos, vel, rho):
        self._run("sphCheckRecordD", 1, status, status_value, clock, pos, vel, rho)

    def step_layout(self) -> list[int]:
        """sph_step.cuh's clock and status numbers as compiled (emuStepLayout's order)."""
        out = np.zeros(32, np.uint32)
        self.lib.emuStepLayout(_p(out))
        return [int(v) for v in out[:22]]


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
    from helpers.sph_states import random_state
    return integrators_equal(a, b, random_state(n=700, seed=9), 1.3e-3, seed=10)[0]


def check_accum64() -> float:
    """Worst relative difference of the emulated kernels built with PARTICLES_SPH_ACCUM64=1
    (and the laminar term and Verlet kernel) against the reference with the same flags
    (densities, accelerations with and without a laminar viscosity, drho/dt; Verlet to
    the bit, else 1)."""
    from helpers.sph_states import random_state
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


def step_clock(dt: float, euler: bool = False) -> np.ndarray:
    """A step's clock (sph_clock.StepRecord's) after sphTimeStepD chose ``dt``: what the
    integrators read."""
    clock = StepRecord(np).clock.copy()
    clock[CLOCK_DT] = dt
    clock[CLOCK_EULER] = 1.0 if euler else 0.0
    return clock


def integrators_equal(a: ReferenceBackend, b: ReferenceBackend, st: dict, dt: float,
                      seed: int) -> tuple[bool, int]:
    """sphPredictorD, sphCorrectorD and sphVerletD (both branches) of ``a`` and ``b`` on the
    random state ``st`` (its params set on both; derivatives drawn with ``seed``), with the
    step's dt and corrective flag from a clock, half-state outputs poisoned: equal to the bit
    (the same operations in the state's dtype, a periodic slab's z wrap included) and, with
    dt = 0 (a failed step), state n itself; and how many fluid particles the predictor
    carried across the seam (0 where z is not periodic)."""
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
        out = []
        for step_dt in (dt, 0.0):  # 0: a failed step, which leaves the state as it is
            clock = step_clock(step_dt)
            half = [np.full((n, 4), np.nan, real), np.full((n, 4), np.nan, real),
                    np.full(n, np.nan, real)]
            be.sph_predictor(*half, st["pos"], st["vel"], st["rho"], acc, drho, st["ptype"],
                             clock, n)
            full = [st["pos"].copy(), st["vel"].copy(), st["rho"].copy()]
            be.sph_corrector(*full, half[2], acc, drho, st["ptype"], clock, n)
            out += half + full
            for euler in (False, True):
                arrs = [st["pos"].copy(), st["vel"].copy(), st["rho"].copy(), vm1.copy(),
                        rm1.copy()]
                be.sph_verlet(*arrs, acc, drho, st["ptype"], step_clock(step_dt, euler), n)
                out += arrs
        outs.append(out)
    equal = all(np.array_equal(x.view(np.uint8), y.view(np.uint8)) for x, y in zip(*outs))
    # the failed step's outputs (the second half of each list) are state n itself
    unchanged = [st["pos"], st["vel"], st["rho"]] * 2 + [st["pos"], st["vel"], st["rho"], vm1,
                                                         rm1] * 2
    equal &= all(np.array_equal(x.view(np.uint8), y.view(np.uint8))
                 for x, y in zip(outs[1][len(unchanged):], unchanged))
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
    from helpers.sph_states import random_state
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
    from particles.scene import cases
    worst["slab dam break"] = emulated_run_difference(cases.dambreak(6, slab=True), emu)
    for k, v in worst.items():
        print(f"periodic slab (PARTICLES_SPH_PERIODIC=1), emulated vs twin: {k:14s} {v:.2e}"
              + (f" ({crossed} particles across the seam)" if k == "integrators" else ""))
    return worst


def emulated_run_difference(scene, emu, steps: int = 10, **options) -> float:
    """Largest position difference (m) after ``steps`` steps of ``scene`` on the reference
    and on the emulated kernels (the same SPHSystem, its backend and its grid's swapped:
    every launch of the step goes through the emulation, the hash, the reorder, the time
    step and the checks included); inf where a clock did not count ``steps`` steps.
    ``options`` go to SPHSystem (fast, stencil)."""
    from particles.models import sph
    states = []
    for backend in (None, emu):
        s = sph.SPHSystem(scene, backend="numpy", **options)
        if backend is not None:
            s._backend = s.grid.backend = backend
            backend.set_parameters(s.params)
        for _ in range(steps):
            s.step()
        if float(s.record.clock[CLOCK_STEP]) != steps:
            return float("inf")
        states.append(s.host_state()["pos"])
    return float(np.abs(states[1] - states[0]).max())


# stencil 2: cells of half the support, the 125 (25 in 2D) around, with the opt-in terms
STENCIL_FLAGS = {"PARTICLES_SPH_STENCIL": 2, **EMU_FLAGS}


def check_stencil() -> dict:
    """The emulated kernels built with PARTICLES_SPH_STENCIL=2 against the twin with the same
    flags on random states of the grid of half the support (3D and 2D, every kernel function,
    a z-periodic slab; x-y periodic with the transport shift's sphShiftGradD and sphVelGradD),
    outputs poisoned: worst relative differences as kernel_differences ("grad C", "grad v"
    for the shift's kernels) and "fast dam break": the largest position difference (m) after
    10 steps of a fast stencil-2 dam break through the emulated kernels."""
    from helpers.sph_states import periodic_xy_state, random_state
    worst = {}
    for kernel, dim, eos, no_slip, periodic in [
            ("wendland", 3, "tait", 1, False), ("cubic", 2, "linear", 0, False),
            ("lucy", 3, "linear", 1, False), ("wendland", 3, "tait", 0, True)]:
        st = random_state(kernel, dim, eos, n=1200 if dim == 3 else 800, seed=23 + dim,
                          periodic=periodic, stencil=2)
        st["params"].sphWallNoSlip = no_slip
        flags = dict(STENCIL_FLAGS, **st["flags"])
        emu, ref = EmuBackend(flags), ReferenceBackend(flags)
        ref.set_parameters(st["params"])
        emu.set_parameters(st["params"])
        for k, v in kernel_differences(ref, emu, st).items():
            worst[k] = max(worst.get(k, 0.0), v)
    st = periodic_xy_state("cubic", 3, n=1200, seed=29, moving_walls=True, stencil=2)
    flags = dict(st["flags"], PARTICLES_SPH_TRANSPORT=1)
    emu, ref = EmuBackend(flags), ReferenceBackend(flags)
    for b in (emu, ref):
        b.set_parameters(st["params"])
    n = st["n"]
    grads = [np.full((4, n, 4), np.nan, np.float32) for _ in range(2)]
    cells = (st["sorted_type"], st["index"], st["cell_start"], st["cell_end"])
    emu._run("sphShiftGradD", n, grads[0][0], st["sorted_pos"], st["sorted_mass"],
             st["sorted_rho"], *cells, ctypes.c_uint(n))
    ref.sph_shift_grad(grads[1][0], st["sorted_pos"], st["sorted_mass"], st["sorted_rho"],
                       *cells, n)
    emu._run("sphVelGradD", n, grads[0][1], grads[0][2], grads[0][3], st["sorted_pos"],
             st["sorted_vel"], st["sorted_mass"], st["sorted_rho"], *cells, ctypes.c_uint(n))
    ref.sph_vel_grad(grads[1][1:], st["sorted_pos"], st["sorted_vel"], st["sorted_mass"],
                     st["sorted_rho"], *cells, n)
    for name, rows in (("grad C", slice(0, 1)), ("grad v", slice(1, 4))):
        a, b = grads[0][rows], grads[1][rows]
        d = float(np.abs(a - b).max()) / max(float(np.abs(b).max()), 1e-30)
        worst[name] = d if np.isfinite(d) else 1.0
    # calcHashD beyond the sample's 2^24 cells (the build's 32-bit multiplies; 24-bit ones
    # would cut z * sides.y, above 2^24 here): the twin's keys
    params = random_state("wendland", 3, "tait", n=100, seed=31, stencil=2)["params"]
    sides = (2, 8192, 4096)
    params.gridSize.x, params.gridSize.y, params.gridSize.z = sides
    params.numCells = sides[0] * sides[1] * sides[2]
    emu = EmuBackend(STENCIL_FLAGS)
    ref = ReferenceBackend(STENCIL_FLAGS)
    rng = np.random.default_rng(31)
    pos = np.ones((4000, 4), np.float32)
    origin, cell = params.worldOrigin.as_array(), params.cellSize.as_array()
    for k in range(3):
        pos[:, k] = origin[k] + rng.uniform(0.0, sides[k] * cell[k], 4000)
    keys = []
    for b in (emu, ref):
        b.set_parameters(params)
        h, idx = np.full(4000, 0xFFFFFFFF, np.uint32), np.full(4000, 0xFFFFFFFF, np.uint32)
        b.calc_hash(h, idx, pos, 4000)
        keys.append(h)
    worst["wide hash"] = 0.0 if np.array_equal(*keys) and keys[1].max() >= 2 ** 25 else 1.0
    from particles.scene import cases
    worst["fast dam break"] = emulated_run_difference(
        cases.dambreak(6), EmuBackend(STENCIL_FLAGS), fast=True, stencil=2)
    for k, v in worst.items():
        print(f"stencil 2 (PARTICLES_SPH_STENCIL=2), emulated vs twin: {k:14s} {v:.2e}")
    return worst


def check_wide_hash(seed: int = 37) -> dict:
    """calcHashD built with PARTICLES_WIDE_HASH=1 against the sample's build (24-bit
    multiplies) and the twin, on fresh random positions over grids of at most 2^24 cells
    (cubes and flat ones, whose z * sides.y stays within 24 bits) with the keys poisoned
    first: the three equal ("same below 2^24"); and on a grid of 2^25 cells whose
    z * sides.y passes 24 bits: the wide build the twin's, the sample's not ("wide beyond",
    "narrow cut")."""
    from helpers.sph_states import random_state
    params = random_state("wendland", 3, "tait", n=100, seed=seed)["params"]
    narrow, wide = EmuBackend(), EmuBackend({"PARTICLES_WIDE_HASH": 1})
    ref = ReferenceBackend()
    rng = np.random.default_rng(seed)
    n = 4000
    origin, cell = params.worldOrigin.as_array(), params.cellSize.as_array()

    def keys(sides):
        params.gridSize.x, params.gridSize.y, params.gridSize.z = sides
        params.numCells = sides[0] * sides[1] * sides[2]
        pos = np.ones((n, 4), np.float32)
        for k in range(3):  # beyond the grid too: the hash's wrap
            pos[:, k] = origin[k] + rng.uniform(-sides[k], 2 * sides[k], n) * cell[k]
        out = []
        for b in (narrow, wide, ref):
            b.set_parameters(params)
            h, idx = np.full(n, 0xFFFFFFFF, np.uint32), np.full(n, 0xFFFFFFFF, np.uint32)
            b.calc_hash(h, idx, pos, n)
            out.append(h)
        return out

    same = True
    for sides in [(64, 64, 64), (256, 256, 256), (4096, 64, 64), (1, 4096, 4096),
                  (16, 1024, 1024)]:
        a, b, c = keys(sides)
        same = same and np.array_equal(a, c) and np.array_equal(b, c) and \
            int(c.max()) < sides[0] * sides[1] * sides[2]
    a, b, c = keys((2, 4096, 4096))  # z * sides.y up to 2^24 - 4096: within 24 bits
    same = same and np.array_equal(a, c) and np.array_equal(b, c)
    a, b, c = keys((2, 4096, 8192))  # z * sides.y up to 2^25: the 24-bit multiply cuts it
    return {"same below 2^24": bool(same),
            "wide beyond": bool(np.array_equal(b, c) and int(c.max()) >= 2 ** 24),
            "narrow cut": not np.array_equal(a, c)}


def check_neighbour_list() -> dict:
    """The emulated kernels built with PARTICLES_SPH_NEIGHBOUR_LIST=1 against the twin on
    random states on the grid of the list's radius (3D and 2D, a z-periodic slab, x-y
    periodic), outputs poisoned: "build" 0 where the emulated counts and slots are the twin's
    (the same order), the list-walking pair kernels as kernel_differences, "displacement" 0
    where sphListDisplacementD's maximum is the twin's bits, and "fast dam break": the
    largest position difference (m) after 10 steps of a fast dam break with the list (skin
    0.1) through the emulated kernels."""
    from helpers.sph_states import LIST, build_list, listed_state
    worst = {"build": 0.0, "displacement": 0.0}
    for periodic, dim, skin, kw in [(None, 3, 0.1, {}), (None, 2, 0.2, {"kernel": "cubic"}),
                                    ("z", 3, 0.05, {}), ("xy", 3, 0.05, {"kernel": "cubic"})]:
        _scene, radius, refs, st = listed_state(periodic, dim, skin, n=900, seed=41 + dim, **kw)
        n = st["n"]
        flags = dict(st["flags"], **EMU_FLAGS, **{LIST: 1})
        emu = EmuBackend(flags)
        emu.set_parameters(st["params"])
        want = build_list(refs["cells"], st, radius)
        got = build_list(emu, st, radius)
        if not all(np.array_equal(a, b) for a, b in zip(got, want)):
            worst["build"] = 1.0
        ref = ReferenceBackend(flags)
        ref.set_parameters(st["params"])
        listed = dict(st, cell_start=want[2], cell_end=want[1])
        for k, v in kernel_differences(ref, emu, listed).items():
            worst[k] = max(worst.get(k, 0.0), v)
        rng = np.random.default_rng(43)
        moved = st["pos"].copy()
        moved[:, :3] += rng.normal(0.0, 1e-3, size=(n, 3)).astype(np.float32)
        bits = [np.zeros(1, np.uint32) for _ in range(2)]
        for b, out in zip((emu, ref), bits):
            b.sph_list_displacement(out, moved, st["pos"], st["vel"], st["ptype"], 2.5e-4, n)
        if not np.array_equal(*bits) or bits[0][0] == 0:
            worst["displacement"] = 1.0
    from particles.scene import cases
    worst["fast dam break"] = emulated_run_difference(
        cases.dambreak(6), EmuBackend(dict(EMU_FLAGS, **{LIST: 1})), fast=True, skin=0.1)
    for k, v in worst.items():
        print(f"neighbour list (PARTICLES_SPH_NEIGHBOUR_LIST=1), emulated vs twin: {k:14s} "
              f"{v:.2e}")
    return worst


def neighbour_list_ok(worst: dict) -> bool:
    return worst["build"] == 0 and worst["displacement"] == 0 and worst["density"] < 1e-5 and \
        worst["acc"] < 1e-4 and worst["drho"] < 1e-4 and worst["wall p"] < 1e-4 and \
        worst["wall v"] < 1e-4 and worst["fast dam break"] < 1e-4


def stencil_ok(worst: dict) -> bool:
    return worst["density"] < 1e-5 and worst["acc"] < 1e-4 and worst["drho"] < 1e-4 and \
        worst["wall p"] < 1e-4 and worst["wall v"] < 1e-4 and worst["grad C"] < 1e-5 and \
        worst["grad v"] < 1e-5 and worst["fast dam break"] < 1e-4 and worst["wide hash"] == 0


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
           "sorted_type": np.full(n, 0xDEADBEEF, np.uint32),
           "sorted_press": np.full(n, np.nan, real)}
    emu.reorder_data_and_find_cell_start(cs, ce, out["sorted_pos"], out["sorted_vel"], h, idx,
                                         st["pos"], st["vel"], n, cells)
    emu.sph_reorder(out["sorted_rho"], out["sorted_mass"], out["sorted_type"],
                    out["sorted_press"], idx, st["rho"], st["mass"], st["ptype"], n)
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
    from helpers.sph_states import random_state

    from particles.models import sph
    from particles.scene import cases as scenes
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
    for scene in (scenes.dambreak(8), scenes.dambreak(6, slab=True)):
        for integrator in sph.INTEGRATORS if not scene.periodic_z else ("symplectic",):
            run = scene.replace(precision="float64", integrator=integrator)
            worst[f"{scene.name} ({integrator})"] = emulated_run_difference(run, emu)
    for k, v in worst.items():
        print(f"float64 state (PARTICLES_SPH_FLOAT64=1), emulated vs float64 twin: {k:24s} "
              f"{v:.2e}{' m' if '(' in k else ''}")
    return worst


def float64_ok(worst: dict) -> bool:
    return all(v < FLOAT64_TOLERANCE for v in worst.values()) and worst["integrators"] == 0


# -- collideD (DEM) ----------------------------------------------------------------------
def dem_state(n: int, rng, collider: bool = True, periods=None) -> dict:
    """A random DEM state of the sample's grid (64^3 cells of one diameter), crowded enough
    that many particles touch others, sorted with the reference. ``periods`` (3 floats, 2 on
    a periodic axis): the box's periodic axes (PARTICLES_DEM_PERIODIC), the particles
    crowded in slabs on both sides of each periodic face, so that many pairs touch across it."""
    from particles.params import Float3, SimParams
    params = SimParams.defaults(n, (64, 64, 64))
    params.attraction = 0.02
    if collider:
        params.colliderPos = Float3(*rng.uniform(-0.2, 0.2, 3))
        params.colliderRadius = 0.25
    pos = np.ones((n, 4), np.float32)
    pos[:, :3] = rng.uniform(-0.45, 0.45, (n, 3))
    pos[: n // 10, :3] = rng.uniform(-1.0, 1.0, (n // 10, 3))  # some in the far cells
    flags = {"PARTICLES_COLLIDER": int(collider)}
    if periods is not None:
        params.sphPeriodX, params.sphPeriodY, params.sphPeriodZ = periods
        flags["PARTICLES_DEM_PERIODIC"] = 1
        for k in range(3):
            if periods[k] > 0:  # a third of them within 4 radii of the face, either side
                rows = rng.random(n) < 1 / 3
                side = np.where(rng.random(rows.sum()) < 0.5, -1.0, 1.0)
                pos[rows, k] = side * (1.0 - rng.uniform(0.0, 4.0 / 64.0, rows.sum()))
    vel = np.zeros((n, 4), np.float32)
    vel[:, :3] = rng.normal(0.0, 0.01, (n, 3))
    ref = ReferenceBackend(flags)
    ref.set_parameters(params)
    cells = 64 ** 3
    h, idx = np.empty(n, np.uint32), np.empty(n, np.uint32)
    ref.calc_hash(h, idx, pos, n)
    h, idx = ref.sort_particles(h, idx, n)
    cs, ce = np.empty(cells, np.uint32), np.zeros(cells, np.uint32)
    spos, svel = np.empty_like(pos), np.empty_like(vel)
    ref.reorder_data_and_find_cell_start(cs, ce, spos, svel, h, idx, pos, vel, n, cells)
    return {"params": params, "n": n, "cells": cells, "vel": vel, "index": idx,
            "cell_start": cs, "cell_end": ce, "sorted_pos": spos, "sorted_vel": svel}


def collide_equal(emu: EmuBackend, ref: ReferenceBackend, st: dict) -> tuple[bool, int]:
    """collideD emulated against the reference's collide (per-cell partial sums, float32 in
    the kernel's order) on ``st``, outputs poisoned: equal to the bit, and how many
    particles felt a force."""
    out = []
    for b in (ref, emu):
        b.set_parameters(st["params"])
        new_vel = np.full((st["n"], 4), np.nan, np.float32)
        b.collide(new_vel, st["sorted_pos"], st["sorted_vel"], st["index"], st["cell_start"],
                  st["cell_end"], st["n"], st["cells"])
        out.append(new_vel)
    moved = int((out[0][:, :3] != st["vel"][:, :3]).any(axis=1).sum())
    return np.array_equal(out[0].view(np.uint32), out[1].view(np.uint32)), moved


def check_collide(seed=None) -> bool:
    """collideD (collider compiled in and left out) against the twin on fresh random DEM
    states, to the bit."""
    seed = np.random.SeedSequence(seed).entropy
    rng = np.random.default_rng(seed)
    ok = True
    for collider in (True, False):
        flags = {"PARTICLES_COLLIDER": int(collider)}
        equal, moved = collide_equal(EmuBackend(flags), ReferenceBackend(flags),
                                     dem_state(3000, rng, collider))
        print(f"collideD (PARTICLES_COLLIDER={int(collider)}) vs the twin: "
              f"{'equal to the bit' if equal else 'DIFFERENT'} ({moved} of 3000 particles "
              f"pushed; seed {seed})")
        ok &= equal
    return ok


def check_dem_periodic(seed=None) -> bool:
    """collideD and integrateD with PARTICLES_DEM_PERIODIC (every axis periodic; x and z
    periodic, y walled) against the twins on fresh random states crowded at the periodic
    faces, outputs poisoned: to the bit; the integration carries particles through the faces."""
    seed = np.random.SeedSequence(seed).entropy
    rng = np.random.default_rng(seed)
    flags = {"PARTICLES_COLLIDER": 0, "PARTICLES_DEM_PERIODIC": 1}
    emu, ref = EmuBackend(flags), ReferenceBackend(flags)
    ok = True
    for periods in ((2.0, 2.0, 2.0), (2.0, 0.0, 2.0)):
        st = dem_state(3000, rng, False, periods)
        equal, moved = collide_equal(emu, ref, st)
        out = []
        for b in (ref, emu):
            b.set_parameters(st["params"])
            pos = np.full((st["n"], 4), np.nan, np.float32)  # poisoned, then the inputs
            vel = np.full((st["n"], 4), np.nan, np.float32)
            pos[:], vel[:] = st["sorted_pos"], st["sorted_vel"] * np.float32(40.0)
            b.integrate_system(pos, vel, 0.5, st["n"])
            out.append((pos, vel))
        same = all(np.array_equal(a.view(np.uint32), c.view(np.uint32))
                   for a, c in zip(out[0], out[1]))
        wrapped = int((np.abs(out[0][0][:, :3] - st["sorted_pos"][:, :3]) > 1.0).any(axis=1).sum())
        print(f"PARTICLES_DEM_PERIODIC periods {periods}: collideD "
              f"{'equal to the bit' if equal else 'DIFFERENT'} ({moved} pushed), integrateD "
              f"{'equal to the bit' if same else 'DIFFERENT'} ({wrapped} wrapped; seed {seed})")
        ok &= equal and same and moved > 0 and wrapped > 0
    return ok


# -- the step's clock and checks (sph_step.cuh) ------------------------------------------
def _bits(*arrays) -> list[bytes]:
    return [np.ascontiguousarray(a).tobytes() for a in arrays]


def time_step_cases(rng) -> list[tuple[str, dict]]:
    """sphTimeStepD's inputs: random CFL maxima (the force, the sound-speed and the viscous
    limit each the smallest somewhere), |a| = 0, w = 0, non-finite maxima (NaN, inf, never
    written), a failure recorded before, a fixed dt, the settling phase and Verlet's
    corrective steps."""
    h, c0 = float(rng.uniform(0.005, 0.05)), float(rng.uniform(5.0, 60.0))
    base = dict(h=h, c0=c0, cfl=float(rng.uniform(0.1, 0.4)), viscous_dt=1.0, fixed_dt=0.0,
                settle_time=0.0, settle_tau=1.0, corrective_every=40,
                time=float(rng.uniform(0, 2)), done=int(rng.integers(1, 1000)), failed=0)
    cases = []
    for k in range(6):  # the force limit the smaller (|a| ~ 10 c0^2 / h), then the sound speed's
        a2 = float(rng.lognormal(np.log(100 * c0 ** 4 / h ** 2), 0.5)) if k < 3 else \
            float(rng.lognormal(np.log(9.81 ** 2), 2.0))
        cases.append((f"cfl {k}", dict(base, maxima=(a2, float(rng.uniform(0, c0))))))
    cases += [("viscous limit", dict(base, maxima=(100.0, 1.0), viscous_dt=1e-7)),
              ("a = 0", dict(base, maxima=(0.0, float(rng.uniform(0, 1))))),
              ("w = 0", dict(base, maxima=(float(rng.uniform(1, 1e4)), 0.0))),
              ("NaN |a|^2", dict(base, maxima=(np.nan, 1.0))),
              ("inf |a|^2", dict(base, maxima=(np.inf, 1.0))),
              ("inf w", dict(base, maxima=(5.0, np.inf))),
              ("NaN both", dict(base, maxima=(np.nan, np.nan))),
              ("never written", dict(base, maxima=None)),
              ("NaN, failed before", dict(base, maxima=(np.nan, 1.0), failed=7)),
              ("fixed dt", dict(base, maxima=(np.nan, np.inf),
                                fixed_dt=float(rng.uniform(1e-5, 1e-3)))),
              ("settling", dict(base, maxima=(50.0, 1.0), settle_time=base["time"] + 1.0,
                                settle_tau=float(rng.uniform(0.01, 0.1)))),
              ("settled", dict(base, maxima=(50.0, 1.0), settle_time=base["time"],
                               settle_tau=0.05)),
              ("fixed dt, settling", dict(base, maxima=(50.0, 1.0), fixed_dt=2e-4,
                                          settle_time=1e9, settle_tau=0.03))]
    for done, every in ((0, 40), (80, 40), (81, 40), (5, 1), (7, 3)):
        cases.append((f"corrective {done} % {every}", dict(base, maxima=(50.0, 1.0), done=done,
                                                           corrective_every=every)))
    return cases


def time_step_differences(emu: EmuBackend, ref: ReferenceBackend, rng) -> list[str]:
    """The time_step_cases where sphTimeStepD emulated and its twin differ in any bit of the
    clock, the status, the values or the maxima (every output slot poisoned first)."""
    from particles.backends.ordered_bits import to_ordered_bits
    from particles.backends.sph_clock import (
        STATUS_PARTICLE,
        STATUS_QUANTITY,
        STATUS_SIZE,
        STATUS_STEP,
    )
    real = emu.real
    bad = []
    for name, c in time_step_cases(rng):
        outs = []
        for b in (ref, emu):
            record = StepRecord(np)
            record.reset(c["time"], c["done"])
            record.clock[[CLOCK_DT, CLOCK_SETTLE, CLOCK_EULER, CLOCK_SIZE - 1]] = np.nan
            record.status_value[:] = np.nan
            record.status[STATUS_STEP] = c["failed"]
            record.status[[STATUS_QUANTITY, STATUS_PARTICLE, STATUS_SIZE - 1]] = 0xDEADBEEF
            bits = np.zeros(2, np.uint64 if real is np.float64 else np.uint32)
            if c["maxima"] is not None:
                bits[:] = to_ordered_bits(c["maxima"], real)
            b.sph_time_step(record.clock, bits, record.status, record.status_value, c["h"],
                            c["c0"], c["cfl"], c["viscous_dt"], c["fixed_dt"], c["settle_time"],
                            c["settle_tau"], c["corrective_every"])
            outs.append(_bits(record.buffer, bits))
        if outs[0] != outs[1]:
            bad.append(name)
    return bad


def settle_and_summation_differences(emu: EmuBackend, ref: ReferenceBackend, rng) -> list[str]:
    """sphSettleD (factors < 1, and 1: nothing) and sphSummationD against their twins on
    random states: the names of those that differ in any bit."""
    real, n = emu.real, 500
    bad = []
    for factor in (float(rng.uniform(0.5, 1.0)), float(np.exp(-rng.uniform(0, 0.1))), 1.0):
        vel = rng.normal(0, 1, (n, 4)).astype(real)
        vel[::7, :3] = np.nan  # a NaN stays NaN
        clock = StepRecord(np).clock.copy()
        clock[CLOCK_SETTLE] = factor
        out = []
        for b in (ref, emu):
            v = vel.copy()
            b.sph_settle(v, clock, n)
            out.append(_bits(v))
        if out[0] != out[1] or (factor == 1.0 and out[0] != _bits(vel)):
            bad.append(f"settle {factor}")
    ptype = (rng.uniform(size=n) < 0.3).astype(np.uint32)
    rho = rng.uniform(900, 1100, n).astype(real)
    dens = rng.uniform(900, 1100, n).astype(real)
    out = []
    for b in (ref, emu):
        r = rho.copy()
        b.sph_summation(r, dens, ptype, n)
        out.append(_bits(r))
    if out[0] != out[1] or out[0] != _bits(np.where(ptype == 0, dens, rho)):
        bad.append("summation")
    return bad


def check_state(real, rng, n: int = 600) -> dict:
    """A random state inside the box [lo, hi) and a copy with one of everything a step must
    catch: fluid densities out of range and not finite (walls' too, which are not
    checked), positions and velocities NaN or inf (fluid and walls), fluid particles
    outside on each axis, below lo or exactly on hi (walls outside too, which are not
    checked), fluid faster than the speed bound (walls too, not checked), and fluid on the
    edges that are inside: densities on the bounds, positions exactly on lo, a speed on
    the bound (|v| = 10: 6, 8, 0)."""
    lo, hi = np.array([0.0, -0.5, 0.25]), np.array([2.0, 1.5, 0.75])
    pos = np.ones((n, 4), real)
    pos[:, :3] = rng.uniform(lo, hi, (n, 3))
    vel = rng.normal(0, 1, (n, 4)).astype(real)
    rho = rng.uniform(600, 1400, n).astype(real)
    ptype = (rng.uniform(size=n) < 0.25).astype(np.uint32)
    clean = {"pos": pos, "vel": vel, "rho": rho, "ptype": ptype}
    pos, vel, rho = pos.copy(), vel.copy(), rho.copy()
    fluid = iter(rng.permutation(np.nonzero(ptype == 0)[0]))
    wall = iter(rng.permutation(np.nonzero(ptype == 1)[0]))
    for _ in range(3):
        for pick in (fluid, wall):
            rho[next(pick)] = rng.choice([100.0, 2000.0, np.nan, np.inf])
            pos[next(pick), rng.integers(3)] = rng.choice([np.nan, np.inf, -np.inf])
            vel[next(pick), rng.integers(3)] = rng.choice([np.nan, np.inf, -np.inf])
            for axis in range(3):
                pos[next(pick), axis] = lo[axis] - rng.uniform(0, 1)
                pos[next(pick), axis] = hi[axis]
            vel[next(pick), :3] = (7.0, -8.0, 0.5)  # |v| > 10
        for axis in range(3):
            pos[next(fluid), axis] = lo[axis]  # inside
    rho[next(fluid)], rho[next(fluid)] = 500.0, 1500.0  # on the bounds: inside
    vel[next(fluid), :3] = (6.0, 8.0, 0.0)  # |v|^2 = 100 exactly: inside
    return {"clean": clean, "bad": {"pos": pos, "vel": vel, "rho": rho, "ptype": ptype},
            "lo": tuple(lo.astype(real).tolist()), "hi": tuple(hi.astype(real).tolist()),
            "rho_lo": 500.0, "rho_hi": 1500.0, "speed_max2": 100.0}


def check_differences(emu: EmuBackend, ref: ReferenceBackend, rng) -> list[str]:
    """sphCheckD then sphCheckRecordD against their twins (a clean state; a state with one
    of everything wrong, with 3 and 2 checked axes, checked twice before the record; after
    sphTimeStepD marked the step's maxima as not finite, with either state; after a failure
    was recorded): the cases where the status or the values differ in any bit (values
    poisoned first but for the maxima a marked step left), or where a bad state or a
    marked step was not recorded."""
    from particles.backends.sph_clock import STATUS_PENDING, STATUS_STEP
    cs = check_state(emu.real, rng)
    bad = []
    for name, which, axes, calls, failed, pending in (
            ("clean", "clean", 3, 1, 0, 0), ("bad", "bad", 3, 1, 0, 0),
            ("bad, 2 axes", "bad", 2, 1, 0, 0), ("bad twice", "bad", 3, 2, 0, 0),
            ("marked, clean", "clean", 3, 1, 0, 1), ("marked, bad", "bad", 3, 1, 0, 1),
            ("bad, failed before", "bad", 3, 1, 4, 0)):
        st = cs[which]
        n = len(st["rho"])
        time, steps = float(rng.uniform(0, 3)), int(rng.integers(1, 500))
        maxima = (float(rng.choice([np.nan, np.inf])), float(rng.uniform(0, 1)), 0.0)
        outs = []
        for b in (ref, emu):
            record = StepRecord(np)
            record.reset(time, steps)
            record.status_value[:] = np.nan
            record.status[STATUS_STEP] = failed
            if pending:
                record.status[STATUS_PENDING] = 1
                record.status_value[:3] = maxima
            for _ in range(calls):
                b.sph_check(record.status, record.clock, st["pos"], st["vel"], st["rho"],
                            st["ptype"], cs["rho_lo"], cs["rho_hi"], cs["speed_max2"], cs["lo"],
                            cs["hi"], axes, n)
            b.sph_check_record(record.status, record.status_value, record.clock, st["pos"],
                               st["vel"], st["rho"])
            outs.append(_bits(record.buffer))
            caught = int(record.status[STATUS_STEP]) != 0
        if outs[0] != outs[1] or caught != (which == "bad" or failed != 0 or pending != 0):
            bad.append(name)
    return bad


def check_step_kernels(emu: EmuBackend, seed=None) -> dict:
    """The step's kernels of ``emu`` against the twin with ``emu``'s flags on fresh random
    inputs (``seed``: the entropy, printed): {check: [the cases that differ]}."""
    seed = np.random.SeedSequence(seed).entropy
    rng = np.random.default_rng(seed)
    ref = ReferenceBackend(emu.defines or None)
    out = {"time step": time_step_differences(emu, ref, rng),
           "settle, summation": settle_and_summation_differences(emu, ref, rng),
           "checks": check_differences(emu, ref, rng)}
    for k, v in out.items():
        print(f"{np.dtype(emu.real).name} build, emulated vs twin, {k}: "
              f"{'equal to the bit' if not v else 'DIFFERENT in ' + ', '.join(v)} (seed {seed})")
    return out


def emulated_divergence(scene, emu, poke, steps: int = 10):
    """The SPHDivergence of ``scene`` with ``poke(system, fluid indices)`` applied to its
    initial state, on the reference and on the emulated kernels: (step, particle, quantity,
    value, message) of each, None where a run did not stop within ``steps`` steps."""
    from particles.models import sph
    out = []
    for backend in (None, emu):
        s = sph.SPHSystem(scene, backend="numpy")
        if backend is not None:
            s._backend = s.grid.backend = backend
            backend.set_parameters(s.params)
        poke(s, np.nonzero(s.particles.ptype == 0)[0])
        try:
            for _ in range(steps):
                s.step()
            out.append(None)
        except sph.SPHDivergence as e:
            out.append((e.step, e.index, e.quantity, np.asarray(e.value).tobytes(), str(e)))
    return out


def emulated_runs() -> dict:
    """10-step runs through the emulated kernels against the reference: the largest position
    difference (m) for the dam break with each integrator, with density by summation
    (sphSummationD) and with a fixed dt, and a settling tank (sphSettleD); and for dam
    breaks that go wrong (a NaN velocity, so the CFL maxima too; a density out of range; a
    NaN mass, the CFL maxima alone), 0 where both stop at the same step with the same
    report, else inf."""
    from particles.models import sph
    from particles.scene import cases
    emu = EmuBackend(EMU_FLAGS)
    runs = {f"dam break ({i})": cases.dambreak(8).replace(integrator=i) for i in sph.INTEGRATORS}
    runs["dam break (summation)"] = cases.dambreak(8).replace(density_mode="summation")
    runs["dam break (fixed dt)"] = cases.dambreak(8).replace(fixed_dt=2e-4)
    runs["settling tank"] = cases.hydrostatic(8)
    out = {}
    for name, scene in runs.items():
        out[name] = emulated_run_difference(scene, emu)
        print(f"{name}, 10 steps: max position difference {out[name]:.2e} m")

    def nan_velocity(s, fluid):
        s.vel[fluid[10], 1] = np.nan

    def dense(s, fluid):
        s.rho[fluid[30]] = 3.0 * s.scene.rest_density

    def nan_mass(s, fluid):
        s.mass[fluid[40]] = np.nan

    for name, poke in (("NaN velocity", nan_velocity), ("density", dense),
                       ("NaN mass", nan_mass)):
        ref_report, emu_report = emulated_divergence(cases.dambreak(8), emu, poke)
        out[f"diverging ({name})"] = 0.0 if ref_report is not None and \
            ref_report == emu_report else float("inf")
        print(f"dam break diverging ({name}): "
              f"{'the same report' if out[f'diverging ({name})'] == 0 else 'DIFFERENT'}: "
              f"{ref_report[4] if ref_report else None}")
    return out


def check_pair_kernels() -> bool:
    """Densidad_updateD, wallPressureD and collideSPHD (each kernel function, EOS, 3D and
    2D, free-slip and no-slip walls, the laminar term) against the twins on random states,
    to the GPU tests' tolerances, and the integrators to the bit."""
    from helpers.sph_states import random_state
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
    st = random_state("wendland", 2, "tait", n=800, seed=8)
    st["params"].sphLaminarNu = 0.05
    st["params"].sphWallNoSlip = 1
    ref = ReferenceBackend({"PARTICLES_SPH_LAMINAR": 1})
    ref.set_parameters(st["params"])
    emu.set_parameters(st["params"])
    acc1, _, acc2, _ = forces_on_both(ref, emu, st)
    am = np.linalg.norm(acc1[:, :3], axis=1)
    worst["laminar"] = float((np.linalg.norm(acc2[:, :3] - acc1[:, :3], axis=1)
                              / np.maximum(am, 1e-2 * am.max())).max())
    # the integrators (Verlet's both branches): the same float32 operations, so equal to the bit
    verlet_ok = verlet_equal(ReferenceBackend(), emu)
    worst["verlet"] = 0.0 if verlet_ok else 1.0
    for k, v in worst.items():
        print(f"emulated kernel vs twin, worst relative difference: {k:8s} {v:.2e}")
    return worst["density"] < 1e-5 and worst["acc"] < 1e-4 and worst["drho"] < 1e-4 and \
        worst["laminar"] < 1e-4 and verlet_ok


def main() -> int:
    """Every check of the default build (with the opt-in terms): 0 where all pass."""
    ok = check_pair_kernels()
    ok &= check_collide()
    for flags in (EMU_FLAGS, {"PARTICLES_SPH_FLOAT64": 1}):
        ok &= not any(check_step_kernels(EmuBackend(flags)).values())
    runs = emulated_runs()
    return 0 if ok and max(runs.values()) < 1e-4 else 1


if __name__ == "__main__":
    rc = main()
    rc = rc or (0 if check_accum64() < 1e-6 else 1)
    rc = rc or (0 if periodic_ok(check_periodic()) else 1)
    rc = rc or (0 if stencil_ok(check_stencil()) else 1)
    rc = rc or (0 if neighbour_list_ok(check_neighbour_list()) else 1)
    rc = rc or (0 if all(check_wide_hash().values()) else 1)
    sys.exit(rc or (0 if float64_ok(check_float64()) else 1))
