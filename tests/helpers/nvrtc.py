"""libnvrtc driven through ctypes with the options cupy passes: what cupy.RawModule compiles,
without cupy or a GPU (tests/test_kernels_nvrtc.py, tests/test_kernel_launches.py)."""
from __future__ import annotations

import ctypes
import ctypes.util
import glob
import os
import re
import sys

import pytest

from particles.backends.cuda_source import BASE_OPTIONS, kernel_source
from particles.backends.flags import options as flag_options

CUPY_OPTIONS = ("-ftz=true", "--device-as-default-execution-space")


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
            # 13.0 finds its builtins library only on the loader's path: load it first
            for builtins in sorted(glob.glob(os.path.join(os.path.dirname(path),
                                                          "libnvrtc-builtins.so.*"))):
                ctypes.CDLL(builtins, mode=ctypes.RTLD_GLOBAL)
            return ctypes.CDLL(path)
        except OSError:
            continue
    return None


NVRTC = _find_nvrtc()
needs_nvrtc = pytest.mark.skipif(
    NVRTC is None, reason="no libnvrtc here: python3 -m pip install -e '.[nvrtc]' (or "
    "PARTICLES_NVRTC=/path/to/libnvrtc.so.N)")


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


def flag_sets():
    """The flag sets the kernels are built with: the default, every built-in scene's, every
    opt-in flag at once, and the periodic, float64, stencil-2 and neighbour-list builds."""
    from particles.models.sph import OPT_IN_FLAGS
    from particles.scene import list_scenes
    sets = [None]
    for scene in list_scenes():
        flags = scene.model_flags()
        if flags not in sets:
            sets.append(flags)
    sets.append({name: 1 for name in OPT_IN_FLAGS})
    sets.append({"PARTICLES_SPH_PERIODIC": 1})  # the periodic slab alone
    from particles.models import sph
    from particles.scene import cases
    sets.append(dict(sph.model_flags(cases.dambreak(8)), PARTICLES_SPH_FLOAT64=1))  # float64
    # the fast mode's cells of half the support, with every opt-in term
    sets.append(dict({name: 1 for name in OPT_IN_FLAGS if name != "PARTICLES_SPH_FLOAT64"},
                     PARTICLES_SPH_STENCIL=2))
    # the fast mode's neighbour list with a skin, with every opt-in term (float64 included)
    sets.append(dict({name: 1 for name in OPT_IN_FLAGS}, PARTICLES_SPH_NEIGHBOUR_LIST=1))
    return sets


def module_ptx(defines, arch: str = "compute_90") -> str:
    """The PTX of the RawModule source under the model flags ``defines``, as cupy builds it."""
    options = BASE_OPTIONS + flag_options(defines) + CUPY_OPTIONS + (f"-arch={arch}",)
    rc, log, ptx = nvrtc_compile(kernel_source(), options)
    if rc != 0:
        raise AssertionError(log)
    return ptx


def entry_parameters(ptx: str) -> dict[str, list[str]]:
    """Each kernel's parameter types in order, as PTX declares them: ".u64" for a pointer,
    ".u32" (unsigned int), ".s32" (int), ".f32", ".f64"."""
    return {name: re.findall(r"\.param\s+(\.[a-z]\d+)", params)
            for name, params in re.findall(r"\.entry\s+(\w+)\s*\((.*?)\)\s*\n", ptx, re.S)}
