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
import glob
import os
import sys

import pytest

from particles.backends.cuda_source import BASE_OPTIONS, kernel_source
from particles.backends.flags import options as flag_options
from particles.params import SimParams

CUPY_OPTIONS = ("-ftz=true", "--device-as-default-execution-space")
DEM_KERNELS = ("integrateD", "calcHashD", "reorderDataAndFindCellStartD", "collideD",
               "integrateAndHashD", "radixSortHistogramD", "radixSortScanD",
               "radixSortScatterD", "gatherSortedValuesD", "reportSimParamsLayoutD")
SPH_KERNELS = ("reorderSPHD", "Densidad_updateD", "eosD", "wallPressureD", "collideSPHD",
               "sphPredictorD", "sphCorrectorD")


def _find_nvrtc():
    candidates = [os.environ.get("PARTICLES_NVRTC", "")]
    name = ctypes.util.find_library("nvrtc")
    if name:
        candidates.append(name)
    for pattern in ("/usr/local/cuda/lib64/libnvrtc.so*", "/usr/local/cuda-*/lib64/libnvrtc.so*",
                    "/usr/lib/x86_64-linux-gnu/libnvrtc.so*"):
        candidates += sorted(glob.glob(pattern))
    # the nvidia-cuda-nvrtc wheel of the dev extra: site-packages/nvidia/cu13/lib
    for site in sys.path:
        candidates += sorted(glob.glob(os.path.join(site, "nvidia", "cu*", "lib", "libnvrtc.so.*")))
        candidates += sorted(glob.glob(os.path.join(site, "nvidia", "cuda_nvrtc", "lib",
                                                    "libnvrtc.so.*")))
    for path in candidates:
        if not path:
            continue
        try:
            return ctypes.CDLL(path)
        except OSError:
            continue
    return None


NVRTC = _find_nvrtc()
pytestmark = pytest.mark.skipif(NVRTC is None, reason="no libnvrtc here (PARTICLES_NVRTC=...)")


def nvrtc_compile(source: str, options) -> tuple[int, str, str]:
    lib = NVRTC
    prog = ctypes.c_void_p()
    assert lib.nvrtcCreateProgram(ctypes.byref(prog), source.encode(), b"particles.cu", 0,
                                  None, None) == 0
    try:
        opts = (ctypes.c_char_p * len(options))(*[o.encode() for o in options])
        rc = lib.nvrtcCompileProgram(prog, len(options), opts)
        size = ctypes.c_size_t()
        lib.nvrtcGetProgramLogSize(prog, ctypes.byref(size))
        log = ctypes.create_string_buffer(size.value + 1)
        lib.nvrtcGetProgramLog(prog, log)
        ptx = ""
        if rc == 0:
            lib.nvrtcGetPTXSize(prog, ctypes.byref(size))
            buf = ctypes.create_string_buffer(size.value + 1)
            lib.nvrtcGetPTX(prog, buf)
            ptx = buf.value.decode()
        return rc, log.value.decode(errors="replace"), ptx
    finally:
        lib.nvrtcDestroyProgram(ctypes.byref(prog))


def _flag_sets():
    from particles.scene import list_scenes
    from particles.sph import OPT_IN_FLAGS
    sets = [None]
    for scene in list_scenes():
        flags = scene.model_flags()
        if flags not in sets:
            sets.append(flags)
    sets.append({name: 1 for name in OPT_IN_FLAGS})
    sets.append({"PARTICLES_SPH_PERIODIC": 1})  # the periodic slab alone
    return sets


@pytest.mark.parametrize("defines", _flag_sets(), ids=lambda d: "none" if not d else
                         ",".join(f"{k[10:]}={v}" for k, v in sorted(d.items())))
def test_the_rawmodule_source_compiles_with_nvrtc_as_cupy_calls_it(defines):
    options = BASE_OPTIONS + flag_options(defines) + CUPY_OPTIONS + ("-arch=compute_90",)
    rc, log, ptx = nvrtc_compile(kernel_source(), options)
    assert rc == 0, log
    assert log.strip() == "", log
    wanted = DEM_KERNELS + (SPH_KERNELS if (defines or {}).get("PARTICLES_SPH", 1) else ())
    if (defines or {}).get("PARTICLES_SPH_VERLET"):
        wanted += ("sphVerletD",)
    for kernel in wanted:
        assert f".entry {kernel}(" in ptx, kernel
    # the __constant__ symbol get_global finds, unmangled, as large as the ctypes mirror
    assert f".const .align 4 .b8 cudaParams[{ctypes.sizeof(SimParams)}];" in ptx


def _entry(ptx: str, name: str) -> str:
    start = ptx.index(f".entry {name}(")
    nxt = ptx.find(".entry ", start + 1)
    return ptx[start:nxt if nxt > 0 else None]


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
