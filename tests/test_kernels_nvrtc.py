"""The kernels compile with NVRTC (what cupy.RawModule uses) with the options cupy passes.

nvcc adds implicit headers that NVRTC lacks, so the nvcc build of test_kernels_build.py
does not prove the RawModule build. This drives libnvrtc through ctypes with the source
``kernel_source()`` expands and the options cupy 13/14 send (``BASE_OPTIONS``, the model
flags, then cupy's own ``-ftz=true``, ``--device-as-default-execution-space`` and
``-arch``), for every built-in scene's flag set and the opt-in flags, and checks each
compiles without a warning and holds the kernels the backend looks up. Skipped where no
libnvrtc is found (PARTICLES_NVRTC=/path/to/libnvrtc.so.N names one).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
import re
import shutil
import subprocess
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from helpers.nvrtc import CUPY_OPTIONS, flag_sets, needs_nvrtc, nvrtc_compile

from particles.backends.cuda_source import BASE_OPTIONS, kernel_source
from particles.backends.cuda_source import KERNEL_DIR as KERNEL_DIR_NOW
from particles.backends.flags import FLAGS
from particles.backends.flags import options as flag_options
from particles.params import SimParams

DEM_KERNELS = ("integrateD", "calcHashD", "reorderDataAndFindCellStartD", "collideD",
               "integrateAndHashD", "radixSortHistogramD", "radixSortScanD",
               "radixSortScatterD", "onesweepHistogramD", "onesweepScanD", "onesweepPass1D",
               "onesweepPass4D", "onesweepPass16D", "onesweepReorderPass1D",
               "onesweepReorderPass4D", "onesweepReorderPass16D", "findCellStartD",
               "gatherSortedValuesD", "reportSimParamsLayoutD")
SPH_KERNELS = ("reorderSPHD", "Densidad_updateD", "eosD", "wallPressureD", "collideSPHD",
               "sphPredictorD", "sphCorrectorD", "sphMaxAccelerationD", "sphTimeStepD",
               "sphSettleD", "sphSummationD", "sphCheckD", "sphCheckRecordD")


pytestmark = needs_nvrtc


@pytest.mark.parametrize("defines", flag_sets(), ids=lambda d: "none" if not d else
                         ",".join(f"{k[10:]}={v}" for k, v in sorted(d.items())))
def test_the_rawmodule_source_compiles_with_nvrtc_as_cupy_calls_it(defines):
    options = BASE_OPTIONS + flag_options(defines) + CUPY_OPTIONS + ("-arch=compute_90",)
    rc, log, ptx = nvrtc_compile(kernel_source(), options)
    assert rc == 0, log
    assert log.strip() == "", log
    # on an sm_90 card cupy asks NVRTC for machine code, which runs its code generator and
    # ptxas too: NVRTC 13.0's code generator refuses some code its PTX step accepts
    rc, log, _ = nvrtc_compile(kernel_source(), options[:-1] + ("-arch=sm_90",))
    assert rc == 0 and log.strip() == "", log
    wanted = DEM_KERNELS + (SPH_KERNELS if (defines or {}).get("PARTICLES_SPH", 1) else ())
    if (defines or {}).get("PARTICLES_SPH_VERLET"):
        wanted += ("sphVerletD",)
    for kernel in wanted:
        assert f".entry {kernel}(" in ptx, kernel
    # the __constant__ symbol get_global finds, unmangled, as large as the ctypes mirror
    assert f".const .align 4 .b8 cudaParams[{ctypes.sizeof(SimParams)}];" in ptx


def _entry(ptx: str, name: str) -> str:
    """One kernel's PTX, from its .entry to its closing brace (not the next kernel's name)."""
    start = ptx.index(f".entry {name}(")
    nxt = ptx.find(".entry ", start + 1)
    body = ptx[start:nxt if nxt > 0 else None]
    return body[:body.rindex("}") + 1]


def test_the_periodic_code_is_compiled_only_with_its_flag():
    """sphPeriodZ is read (the minimum image, the z wrap) only with PARTICLES_SPH_PERIODIC=1;
    with 0 the kernels are those without the flag, to the character."""
    period = f"[cudaParams+{SimParams.sphPeriodZ.offset}]"
    ptx = {}
    for name, defines in (("none", None), ("off", {"PARTICLES_SPH_PERIODIC": 0}),
                          ("on", {"PARTICLES_SPH_PERIODIC": 1})):
        options = BASE_OPTIONS + flag_options(defines) + CUPY_OPTIONS + ("-arch=compute_90",)
        rc, log, ptx[name] = nvrtc_compile(kernel_source(), options)
        assert rc == 0, log
    assert ptx["off"] == ptx["none"]
    assert period not in ptx["none"]
    for kernel in ("Densidad_updateD", "wallPressureD", "collideSPHD", "sphPredictorD",
                   "sphCorrectorD"):
        assert period in _entry(ptx["on"], kernel), kernel
    for kernel in ("eosD", "reorderSPHD", "collideD", "integrateD"):
        assert _entry(ptx["on"], kernel) == _entry(ptx["none"], kernel), kernel


# -- the float64 state (PARTICLES_SPH_FLOAT64) ---------------------------------------------
# The last commit before it: what every float build's kernels are still compiled to, but for
# those changed on purpose since, none of them for the float64 state.
PRE_FLOAT64 = "ceafe7b83c5b238eba946d59bee0a8bcb05d7ac4"
ROOT = Path(__file__).resolve().parents[1]
# the radix sort's tile size became a launch argument; the integrators read dt from the
# step's clock (sph_step.cuh), and leave the state as it is on a failed step (dt = 0);
# reorderSPHD writes the pressures too (eosD's, one launch fewer); collideSPHD's viscous
# maximum keeps a NaN (as the twin's numpy maximum), so that a step reports it
CHANGED_SINCE_PRE_FLOAT64 = {"radixSortHistogramD", "radixSortScatterD", "sphPredictorD",
                             "reportSimParamsLayoutD",  # SimParams grew (the periods)
                             "sphCorrectorD", "sphVerletD", "reorderSPHD", "collideSPHD"}
# kernels changed on purpose after every pin of this file (PRE_FLOAT64, PRE_STENCIL,
# PRE_WIDE_HASH): collideD's loads (read-only paths, the neighbour's velocity loaded only
# where the pair overlaps; the same arithmetic in the same order: its bits,
# tests/emulation to the bit). The other kernels of each build are still the pinned PTX to
# the byte, and kernels added since may follow them. sphCheckD: it checks the fluid's speed
# too (below SPEED_LIMIT_MACH c0; tests/emulation against the twin).
CHANGED_SINCE_PINS = {"collideD", "sphCheckD"}
# the pair kernels now visit the cells through the one neighbour loop (neighbours.cuh): the
# same instructions, scheduled otherwise (their bits: tests/emulation, collideD's to the bit)
NEIGHBOUR_LOOP_KERNELS = {"collideD", "Densidad_updateD", "wallPressureD", "collideSPHD"}
# instructions whose type is f32 / f64 (not register names like %f64)
F32_OP = re.compile(r"^\s+([a-z][\w.]*\.f32\b[\w.]*)", re.MULTILINE)
F64_OP = re.compile(r"^\s+([a-z][\w.]*\.f64\b[\w.]*)", re.MULTILINE)
# what a float64 SPH kernel may still do in f32: load a float parameter, convert it exactly to
# double, compare it with a constant (P > 0, delta > 0); and, in sphTimeStepD, libdevice's
# exp, which tests its argument's range on the high word taken as a float
F32_IN_FLOAT64 = re.compile(r"^(ld\.const\.f32|cvt(\.ftz)?\.f64\.f32|setp\.\w+(\.ftz)?\.f32)$")
F32_IN_EXP = re.compile(r"^(abs(\.ftz)?\.f32|setp\.\w+(\.ftz)?\.f32)$")
SPH_STEP_KERNELS = SPH_KERNELS + ("calcHashD", "reorderDataAndFindCellStartD")


def _pre_float64_kernels(tmp_path) -> Path:
    """kernels/ of PRE_FLOAT64 written to a folder (skip where git or the commit is missing),
    its translation unit's layout probe replaced by today's (which NVRTC 13 compiles)."""
    out = _kernels_at(PRE_FLOAT64, tmp_path)
    probe = "// sizeof(SimParams), then the byte offset"
    unit = (out / "particleSystem_cuda.cu").read_text()
    today = (ROOT / "kernels" / "particleSystem_cuda.cu").read_text()
    (out / "particleSystem_cuda.cu").write_text(unit[:unit.index(probe)] +
                                                today[today.index(probe):])
    return out


def _floatflag_sets():
    """Flag sets that existed before the float64 state: the built-in scenes', the opt-in and
    periodic builds of flag_sets, and every flag at each of its other values alone (the
    DEM-only module, PARTICLES_SPH=0, among them)."""
    from particles.models.sph import OPT_IN_FLAGS
    # changed on purpose since: the periodic build's minimum image and wrap on x and y too,
    # and the moving walls' and DEM's periodic axes' flags are new
    since = ("PARTICLES_SPH_FLOAT64", "PARTICLES_SPH_PERIODIC", "PARTICLES_SPH_MOVING_WALLS",
             "PARTICLES_DEM_PERIODIC", "PARTICLES_SPH_STENCIL", "PARTICLES_WIDE_HASH",
             "PARTICLES_SPH_NEIGHBOUR_LIST")
    sets = [s for s in flag_sets() if not any((s or {}).get(k) for k in since)]
    sets.append({k: 1 for k in OPT_IN_FLAGS if k not in since})
    for name, (default, allowed, _what) in FLAGS.items():
        if name not in since:
            sets += [{name: v} for v in allowed if v != default and {name: v} not in sets]
    return sets


def _ptx(kernel_dir, defines) -> str:
    options = BASE_OPTIONS + flag_options(defines) + CUPY_OPTIONS + ("-arch=compute_90",)
    rc, log, ptx = nvrtc_compile(kernel_source(kernel_dir=Path(kernel_dir)), options)
    assert rc == 0, log
    return ptx


def _instructions(entry: str) -> Counter:
    """How many of each instruction a kernel's PTX holds (its order and registers aside)."""
    return Counter(line.split()[0] for line in entry.splitlines()
                   if line.startswith("\t") and line.split() and line.split()[0][0].isalpha())


def test_the_float_builds_kernels_are_the_ptx_of_before_the_float64_state(tmp_path):
    """With PARTICLES_SPH_FLOAT64 at 0 (left out or given) every flag set compiles each of
    PRE_FLOAT64's kernels to its PTX of then, to the byte (real, real3, real4, make_real*, the
    sph* math names and the (real) casts are float, float3, float4, the float calls and no-ops
    there): the grid's, the sort's scan and gather, eosD, in the DEM-only module
    and in every SPH build. The pair kernels compile to the same instructions as
    PRE_FLOAT64's written-out loops, only scheduled otherwise; the kernels changed on purpose
    since are left out. The module's globals of then are all still there.
    (When the kernels change on purpose later, this test has done its job: move the pin.)"""
    before_dir = _pre_float64_kernels(tmp_path)
    sets = _floatflag_sets()
    assert {"PARTICLES_SPH": 0} in sets
    jobs = []
    for defines in sets:
        jobs += [(before_dir, defines), (KERNEL_DIR_NOW, defines),
                 (KERNEL_DIR_NOW, dict(defines or {}, PARTICLES_SPH_FLOAT64=0))]
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:  # NVRTC releases the GIL
        ptx = list(pool.map(lambda job: _ptx(*job), jobs))
    for k, defines in enumerate(sets):
        before, now, given = ptx[3 * k:3 * k + 3]
        assert now == given, f"flags {defines} + PARTICLES_SPH_FLOAT64=0: the PTX changed"
        # cudaParams has grown since (new SimParams fields at its end): its size aside
        assert set(_globals(before)) <= set(_globals(now)), f"flags {defines}: the module's globals"
        kernels = set(_entries(before)) - CHANGED_SINCE_PRE_FLOAT64  # added ones may follow
        assert {"integrateD", "calcHashD", "reorderDataAndFindCellStartD", "radixSortScanD",
                "collideD"} <= kernels
        kernels -= CHANGED_SINCE_PINS
        for kernel in kernels:
            then, today = _entry(before, kernel), _entry(now, kernel)
            if kernel in NEIGHBOUR_LOOP_KERNELS:
                assert _instructions(today) == _instructions(then), \
                    f"flags {defines}: {kernel}'s instructions changed"
            else:
                assert _numbered(today) == _numbered(then), \
                    f"flags {defines}: the float build's PTX of {kernel} changed"


def _globals(ptx: str) -> list[str]:
    """The module's global declarations, cudaParams's size left out."""
    return [re.sub(r"cudaParams\[\d+\]", "cudaParams[]", line)
            for line in _preamble(ptx).splitlines()]


def _entries(ptx: str) -> list[str]:
    return re.findall(r"\.entry (\w+)\(", ptx)


def _numbered(entry: str) -> str:
    """A kernel's PTX without its place in the module (labels carry the kernel's number)."""
    return re.sub(r"(\$L__BB|__local_depot)\d+", r"\1#", entry)


def _preamble(ptx: str) -> str:
    """The PTX before its first kernel: version, target, the __constant__ and global arrays."""
    return ptx[:ptx.index(".entry ")].rsplit("\n", 2)[0]


def _ops(ptx: str, kernel: str, pattern) -> set:
    return set(pattern.findall(_entry(ptx, kernel)))


@pytest.mark.parametrize("defines", [
    {"PARTICLES_SPH_FLOAT64": 1},
    {"PARTICLES_SPH_FLOAT64": 1, "PARTICLES_SPH_LAMINAR": 1, "PARTICLES_SPH_VERLET": 1,
     "PARTICLES_SPH_PERIODIC": 1}], ids=["float64", "float64+opt-in"])
def test_the_float64_build_does_the_sph_arithmetic_in_double(defines):
    """Every kernel the SPH step launches: no f32 arithmetic, no rounding to float; float
    parameters are only loaded, converted to double exactly and compared with constants."""
    ptx = _ptx(KERNEL_DIR_NOW, defines)
    verlet = ("sphVerletD",) if defines.get("PARTICLES_SPH_VERLET") else ()
    for kernel in SPH_STEP_KERNELS + verlet:
        allowed = F32_IN_EXP if kernel == "sphTimeStepD" else F32_IN_FLOAT64
        f32 = {op for op in _ops(ptx, kernel, F32_OP) if not allowed.match(op)}
        assert not f32, f"{kernel}: float operations in the float64 build: {sorted(f32)}"
        assert not any(".f32.f64" in op for op in _ops(ptx, kernel, F64_OP)), kernel
    for kernel in ("Densidad_updateD", "collideSPHD", "wallPressureD", "sphPredictorD"):
        assert {"add.rn.f64", "mul.rn.f64"} & _ops(ptx, kernel, F64_OP), kernel
    # the DEM kernels of the same module stay float
    assert not _ops(ptx, "collideD", F64_OP) and not _ops(ptx, "integrateD", F64_OP)


# the float build's only double arithmetic: the step's clock (sph_step.cuh), which is double
# so that dt has the host's bits. sphTimeStepD computes in double; sphCheckRecordD writes the
# double record; the clock's readers load it, compare it, round dt to float (the predictor
# halves it first, in double as the host did)
CLOCK_READERS_F64 = re.compile(r"^(ld\.global\.f64|cvt\.rn(\.ftz)?\.f32\.f64|setp\.\w+\.f64)$")
DOUBLE_CLOCK_KERNELS = {"sphTimeStepD", "sphCheckRecordD"}
CLOCK_READERS = {"sphPredictorD", "sphCorrectorD", "sphVerletD", "sphSettleD"}


def test_the_float_build_has_no_double_arithmetic_but_the_clocks():
    """Without PARTICLES_SPH_FLOAT64 (and PARTICLES_SPH_ACCUM64) no kernel computes in f64 but
    sphTimeStepD and sphCheckRecordD; the integrators and sphSettleD only read the clock."""
    ptx = _ptx(KERNEL_DIR_NOW, {"PARTICLES_SPH_LAMINAR": 1, "PARTICLES_SPH_VERLET": 1,
                                "PARTICLES_SPH_PERIODIC": 1})
    doubles = {k for k in _entries(ptx) if F64_OP.findall(_entry(ptx, k))}
    assert doubles <= DOUBLE_CLOCK_KERNELS | CLOCK_READERS, sorted(doubles)
    assert "sphTimeStepD" in doubles
    for kernel in CLOCK_READERS:
        ops = {op for op in _ops(ptx, kernel, F64_OP) if not CLOCK_READERS_F64.match(op)}
        assert ops <= ({"mul.rn.f64"} if kernel == "sphPredictorD" else set()), (kernel, ops)


def test_the_model_flag_benchs_pre_sph_baseline_compiles(tmp_path):
    """scripts/bench_model_flags.py compares with the kernels of a commit before SPH; their
    layout probe took offsets inside the __constant__ cudaParams, which NVRTC 13.0 (the
    device's) cannot compile. The script's rewrite of that probe makes them compile."""
    if shutil.which("git") is None:
        pytest.skip("no git")
    script = ROOT / "scripts" / "bench_model_flags.py"
    source = script.read_text()
    ref = re.search(r'"--baseline-ref", default="(\w+)"', source).group(1)
    probe = subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", ref],
                           capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"commit {ref} is not in this checkout")
    # the two functions alone: the script imports cupy at the top
    namespace = {"subprocess": subprocess, "Path": Path, "ROOT": ROOT}
    start, end = source.index("def kernel_dir_at"), source.index("class Timer")
    exec(compile(source[start:end], str(script), "exec"), namespace)
    kernel_dir = namespace["kernel_dir_at"](ref, tmp_path / "kernels")
    options = BASE_OPTIONS + CUPY_OPTIONS + ("-arch=sm_90",)
    rc, log, ptx = nvrtc_compile(kernel_source(kernel_dir=kernel_dir), options)
    assert rc == 0, log
    # the unfused step the script times on every build (it has no integrateAndHashD)
    for kernel in ("integrateD", "calcHashD", "reorderDataAndFindCellStartD", "collideD"):
        assert _entry(ptx, kernel), kernel
    start, end = source.index("def dem_system"), source.index("def time_dem")
    exec(compile(source[start:end], str(script), "exec"), namespace)
    from particles.scene import load_scene
    assert not namespace["dem_system"](_NumpyScene(load_scene("default"))).fuse_integrate_hash


class _NumpyScene:
    """A scene whose systems are built on the reference backend (no GPU in CI)."""

    def __init__(self, scene):
        self.scene = scene

    def create_model(self, backend, **options):
        return self.scene.create_model("numpy", **options)


# -- the stencil of reach 2 (PARTICLES_SPH_STENCIL) ------------------------------------------
# the last commit before it: every build without the flag (or with it at 1) is its PTX
PRE_STENCIL = "4df31b1179171358d5f17ea8910a74973d3adc33"
STENCIL_KERNELS = {"Densidad_updateD", "wallPressureD", "collideSPHD", "sphShiftGradD",
                   "sphVelGradD"}
# the kernels that hash a cell (calcGridHash: 32-bit multiplies in the stencil-2 build)
HASH_KERNELS = {"calcHashD", "integrateAndHashD", "collideD"}


def _kernels_at(commit: str, tmp_path) -> Path:
    """kernels/ of ``commit`` written to a folder (skip where git or the commit is missing)."""
    if shutil.which("git") is None:
        pytest.skip("no git to read the kernels of an older commit")
    names = subprocess.run(["git", "-C", str(ROOT), "ls-tree", "--name-only", commit,
                            "kernels/"], capture_output=True, text=True)
    if names.returncode != 0:
        pytest.skip(f"commit {commit[:7]} is not in this checkout: {names.stderr.strip()}")
    out = tmp_path / "kernels"
    out.mkdir()
    for name in names.stdout.split():
        text = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:{name}"],
                              check=True, capture_output=True, text=True).stdout
        (out / Path(name).name).write_text(text)
    return out


_LOCAL_STATIC = re.compile(r"_ZZ\w+")


def _local_names(entry: str) -> str:
    """A kernel's PTX with each function-local static (a __shared__ array: _ZZ<function>E<n>
    <name>) called by its own name: the onesweep passes' body became a template of what
    moves with each pair, which renames their shared arrays and nothing else."""
    def plain(m):
        mangled = m.group(0)
        for k in range(len(mangled) - 1, 2, -1):
            digits = re.match(r"E(\d+)", mangled[k:])
            if digits and len(mangled) - k - len(digits.group(0)) == int(digits.group(1)):
                return "_ZZ" + mangled[k + len(digits.group(0)):]
        return mangled
    return _LOCAL_STATIC.sub(plain, entry)


def _assert_pinned(before: str, now: str, what) -> None:
    """Today's build is the pinned one: the same globals, and each pinned kernel's PTX to the
    byte (its shared arrays by their own names, _local_names) but for CHANGED_SINCE_PINS
    (present still); kernels added since may follow."""
    # the globals of then are all still there (the new kernels' shared arrays beside them)
    assert Counter(_local_names(_preamble(before)).splitlines()) <= \
        Counter(_local_names(_preamble(now)).splitlines()), f"flags {what}: the module's globals"
    kernels = set(_entries(before))
    assert kernels <= set(_entries(now)), f"flags {what}: kernels went missing"
    # the changed kernels are there still: collideD in every build, sphCheckD in SPH's
    assert "collideD" in kernels and ("sphCheckD" in kernels) == ("collideSPHD" in kernels)
    for kernel in sorted(kernels - CHANGED_SINCE_PINS):
        then, today = (_local_names(_numbered(_entry(ptx, kernel))) for ptx in (before, now))
        assert today == then, f"flags {what}: the PTX of {kernel} changed"


def _ptx_before_and_now(before_dir, sets, flag, off, on) -> list[tuple[str, str, str, str]]:
    """For each flag set: the PTX of the kernels at ``before_dir``, of today's, and of
    today's with ``flag`` given as ``off`` and as ``on``; compiled in parallel."""
    jobs = []
    for defines in sets:
        jobs += [(before_dir, defines), (KERNEL_DIR_NOW, defines),
                 (KERNEL_DIR_NOW, dict(defines or {}, **{flag: off})),
                 (KERNEL_DIR_NOW, dict(defines or {}, **{flag: on}))]
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        ptx = list(pool.map(lambda job: _ptx(*job), jobs))
    return [tuple(ptx[4 * k:4 * k + 4]) for k in range(len(sets))]


def test_builds_without_stencil_2_are_the_ptx_of_before_it_and_stencil_2_changes_the_loops(
        tmp_path):
    """The default build, a dam break's, and every opt-in term's: the same PTX as before the
    flag (_assert_pinned), left out or given as 1 (to the byte). With 2 only the kernels that
    walk the neighbour cells (their loops reach two cells) or hash a cell (in 32 bits)
    change, the sorts, the reorders and the step's kernels not."""
    from particles.models import sph
    from particles.models.sph import OPT_IN_FLAGS
    from particles.scene import cases
    before_dir = _kernels_at(PRE_STENCIL, tmp_path)
    sets = [None, sph.model_flags(cases.dambreak(8)), {name: 1 for name in OPT_IN_FLAGS}]
    for defines, (before, now, one, two) in zip(
            sets, _ptx_before_and_now(before_dir, sets, "PARTICLES_SPH_STENCIL", 1, 2)):
        _assert_pinned(before, now, defines)
        assert one == now, f"flags {defines} + PARTICLES_SPH_STENCIL=1: the PTX changed"
        kernels = set(_entries(now))
        assert set(_entries(two)) == kernels
        looped = kernels & (STENCIL_KERNELS | HASH_KERNELS)
        assert {"Densidad_updateD", "wallPressureD", "collideSPHD", "calcHashD"} <= looped
        for kernel in kernels:
            same = _numbered(_entry(two, kernel)) == _numbered(_entry(now, kernel))
            assert same != (kernel in looped), f"flags {defines}: {kernel}"


# -- the 32-bit hash (PARTICLES_WIDE_HASH) ---------------------------------------------------
# the last commit before it: every build without the flag (or with it at 0) is its PTX
PRE_WIDE_HASH = "ed0da9fea17468b38c7e7e93026f6ed9bf6d142c"


def test_builds_without_the_wide_hash_are_the_ptx_of_before_it_and_with_it_the_hashing_kernels(
        tmp_path):
    """The default build, the DEM-only one, a dam break's, every opt-in term's and the
    stencil-2 build: the same PTX as before the flag (_assert_pinned), left out or given as 0
    (to the byte).
    With 1 exactly the kernels that hash a cell (calcHashD, integrateAndHashD and every
    neighbour loop) change; the stencil-2 build, which hashes in 32 bits already, not at all."""
    from particles.models import sph
    from particles.models.sph import OPT_IN_FLAGS
    from particles.scene import cases, load_scene
    before_dir = _kernels_at(PRE_WIDE_HASH, tmp_path)
    stencil = dict({name: 1 for name in OPT_IN_FLAGS if name != "PARTICLES_SPH_FLOAT64"},
                   PARTICLES_SPH_STENCIL=2)
    sets = [None, load_scene("default").model_flags(), sph.model_flags(cases.dambreak(8)),
            {name: 1 for name in OPT_IN_FLAGS}, stencil]
    for defines, (before, now, zero, wide) in zip(
            sets, _ptx_before_and_now(before_dir, sets, "PARTICLES_WIDE_HASH", 0, 1)):
        _assert_pinned(before, now, defines)
        assert zero == now, f"flags {defines} + PARTICLES_WIDE_HASH=0: the PTX changed"
        if defines is stencil:
            assert wide == now, "stencil 2 + PARTICLES_WIDE_HASH=1: the PTX changed"
            continue
        kernels = set(_entries(now))
        assert set(_entries(wide)) == kernels
        hashing = kernels & (STENCIL_KERNELS | HASH_KERNELS)
        assert {"calcHashD", "integrateAndHashD", "collideD"} <= hashing
        for kernel in kernels:
            same = _numbered(_entry(wide, kernel)) == _numbered(_entry(now, kernel))
            assert same != (kernel in hashing), f"flags {defines}: {kernel}"


# -- the neighbour list with a skin (PARTICLES_SPH_NEIGHBOUR_LIST) ----------------------------
# the last commit before it: every build without the flag (or with it at 0) is its PTX
PRE_NEIGHBOUR_LIST = "304f427b07876f81cb033af058e9858766cf571b"
LIST_KERNELS = {"sphListCountD", "sphListOffsetsD", "sphListFillD", "sphListDisplacementD"}


def test_builds_without_the_neighbour_list_are_the_ptx_of_before_it_and_with_it_the_pair_loops(
        tmp_path):
    """The default build, the DEM-only one, a dam break's, every opt-in term's and the
    stencil-2 build: the same PTX as before the flag (_assert_pinned), left out or given as 0
    (to the byte). With 1 exactly the SPH kernels that walk the neighbours change (they walk
    the list) and the list's build is added; the DEM-only module not at all."""
    from particles.models import sph
    from particles.models.sph import OPT_IN_FLAGS
    from particles.scene import cases, load_scene
    before_dir = _kernels_at(PRE_NEIGHBOUR_LIST, tmp_path)
    dem = load_scene("default").model_flags()
    stencil = dict({name: 1 for name in OPT_IN_FLAGS if name != "PARTICLES_SPH_FLOAT64"},
                   PARTICLES_SPH_STENCIL=2)
    sets = [None, dem, sph.model_flags(cases.dambreak(8)), {name: 1 for name in OPT_IN_FLAGS}]
    for defines, (before, now, off, on) in zip(
            sets, _ptx_before_and_now(before_dir, sets, "PARTICLES_SPH_NEIGHBOUR_LIST", 0, 1)):
        _assert_pinned(before, now, defines)
        assert off == now, f"flags {defines} + PARTICLES_SPH_NEIGHBOUR_LIST=0: the PTX changed"
        if defines is dem:
            assert on == now, "the DEM-only module + PARTICLES_SPH_NEIGHBOUR_LIST=1 changed"
            continue
        kernels = set(_entries(now))
        assert set(_entries(on)) == kernels | LIST_KERNELS and not kernels & LIST_KERNELS
        walking = kernels & STENCIL_KERNELS
        assert {"Densidad_updateD", "wallPressureD", "collideSPHD"} <= walking
        for kernel in kernels:
            same = _numbered(_entry(on, kernel)) == _numbered(_entry(now, kernel))
            assert same != (kernel in walking), f"flags {defines}: {kernel}"
    # the stencil-2 build is pinned too; the list is built on cells of the support only
    (before, now), = [(_ptx(before_dir, stencil), _ptx(KERNEL_DIR_NOW, stencil))]
    _assert_pinned(before, now, stencil)
    options = BASE_OPTIONS + flag_options(dict(stencil, PARTICLES_SPH_NEIGHBOUR_LIST=1)) + \
        CUPY_OPTIONS + ("-arch=compute_90",)
    rc, log, _ptx_text = nvrtc_compile(kernel_source(), options)
    assert rc != 0 and "builds its lists on cells of the support" in log
