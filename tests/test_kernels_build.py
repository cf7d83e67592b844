"""The kernels build with nvcc without a warning, SimParams has one layout, and the headers'
numbers (model flag defaults, the SPH step's clock and status layout) are the Python side's."""
import ctypes
import re
import subprocess

import pytest

from particles.backends.cuda_source import BASE_OPTIONS, KERNEL_DIR, MAIN_SOURCE, kernel_source
from particles.params import SimParams


@pytest.mark.parametrize("arch", ["sm_90", "sm_75"])
def test_kernels_compile_to_ptx_without_warnings(nvcc, tmp_path, arch):
    out = tmp_path / f"particles_{arch}.ptx"
    result = subprocess.run(
        [nvcc, "-ptx", f"-arch={arch}", *BASE_OPTIONS, "-Xcudafe", "--display_error_number",
         "-Wno-deprecated-gpu-targets", str(KERNEL_DIR / MAIN_SOURCE), "-o", str(out)],
        capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "" and result.stderr.strip() == "", \
        result.stdout + result.stderr
    ptx = out.read_text()
    for kernel in ("integrateD", "calcHashD", "reorderDataAndFindCellStartD", "collideD",
                   "radixSortHistogramD", "radixSortScanD", "radixSortScatterD",
                   "radixSortBlockD", "onesweepHistogramD", "onesweepScanD", "onesweepPass1D",
                   "onesweepPass4D", "onesweepPass16D", "onesweepReorderPass1D",
                   "onesweepReorderPass4D", "onesweepReorderPass16D", "findCellStartD",
                   "integrateAndHashD", "gatherSortedValuesD",
                   "Densidad_updateD", "wallPressureD", "collideSPHD", "sphTimeStepD",
                   "sphCheckD", "sphCheckRecordD"):
        assert f".entry {kernel}(" in ptx


def test_expanded_source_is_self_contained():
    src = kernel_source()
    assert '#include "' not in src
    assert src.count("struct SimParams {") == 1  # each header once


PROBE = r"""
#include <cstdio>
#include <cstddef>
#include "particles_kernel.cuh"
int main() {
    std::printf("%zu", sizeof(SimParams));
#define PRINT_OFFSET(name) std::printf(" %zu", offsetof(SimParams, name));
    SIMPARAMS_FIELDS(PRINT_OFFSET)
    std::printf("\n");
    return 0;
}
"""


def test_simparams_layout_agrees_with_the_header(nvcc, tmp_path):
    src = tmp_path / "probe.cu"
    src.write_text(PROBE)
    exe = tmp_path / "probe"
    subprocess.run([nvcc, "-I", str(KERNEL_DIR), str(src), "-o", str(exe)], check=True,
                   capture_output=True)
    reported = [int(v) for v in subprocess.run([str(exe)], check=True, capture_output=True,
                                               text=True).stdout.split()]
    assert reported == SimParams().layout()
    assert reported[0] == ctypes.sizeof(SimParams)
    assert len(reported) == 1 + len(SimParams._fields_)


# -- the headers' numbers against the Python side's ---------------------------------------
# a model flag's default: #ifndef PARTICLES_X / #define PARTICLES_X value / #endif
DEFAULT = re.compile(r"^#ifndef (\w+)\s*\n#define \1[ \t]+(\S+)[ \t]*\n#endif", re.MULTILINE)


def _headers(code_only: bool = False) -> dict[str, str]:
    """kernels/' files by name; ``code_only``: without their // comments."""
    return {f.name: re.sub(r"//.*", "", f.read_text()) if code_only else f.read_text()
            for f in sorted(KERNEL_DIR.glob("*.cu*"))}


def test_the_model_flag_defaults_are_the_flag_tables():
    """kernels/model_flags.cuh holds every model flag's default, and they are FLAGS'
    (particles/backends/flags.py) both ways: no flag in one and not in the other."""
    from particles.backends.flags import FLAGS
    text = (KERNEL_DIR / "model_flags.cuh").read_text()
    defaults = {name: int(value) for name, value in DEFAULT.findall(text)}
    assert defaults == {name: default for name, (default, _allowed, _doc) in FLAGS.items()}
    for name, (default, allowed, _doc) in FLAGS.items():
        assert default in allowed, name


def test_every_model_flag_default_is_in_model_flags_cuh_and_it_is_included_first():
    """No other header sets a default, every PARTICLES_* name the kernels test is a flag of
    the table (or an include guard), and the translation unit includes model_flags.cuh
    before anything else, so each header sees the flags' values whatever its order."""
    from particles.backends.flags import FLAGS
    used = set()
    for name, text in _headers(code_only=True).items():
        if name != "model_flags.cuh":
            assert not DEFAULT.findall(text), f"{name} sets a model flag default"
        used |= set(re.findall(r"\bPARTICLES_\w+", text))
    guards = {n for n in used if n.endswith("_CUH")}
    assert used - guards <= set(FLAGS), sorted(used - guards - set(FLAGS))
    unit = (KERNEL_DIR / MAIN_SOURCE).read_text()
    includes = re.findall(r'^#include "([^"]+)"', unit, re.MULTILINE)
    assert includes[0] == "model_flags.cuh", includes
    # a header that tests a flag includes the table, itself or through another header
    headers = _headers(code_only=True)
    graph = {name: re.findall(r'^#include "([^"]+)"', text, re.MULTILINE)
             for name, text in headers.items()}

    def reaches(name, seen=()):
        return name == "model_flags.cuh" or any(
            reaches(n, seen + (name,)) for n in graph.get(name, []) if n not in seen)

    for name, text in headers.items():
        if set(re.findall(r"\bPARTICLES_\w+", text)) - guards:
            assert reaches(name), f"{name} tests a model flag without including model_flags.cuh"


def test_the_sph_step_layout_is_sph_clocks():
    """kernels/sph_step.cuh's #defines of the clock and status layout equal the constants of
    particles/backends/sph_clock.py (the emulated test checks the compiled values too)."""
    from particles.backends import sph_clock
    text = (KERNEL_DIR / "sph_step.cuh").read_text()
    defined = {name: int(value.rstrip("uU"), 0) for name, value in
               re.findall(r"^#define ((?:CLOCK|STATUS|VALUE|Q)_\w+|CHECKED|NO_PARTICLE)"
                          r"[ \t]+(\w+)", text, re.MULTILINE)}
    python = {name: getattr(sph_clock, name) for name in dir(sph_clock)
              if re.fullmatch(r"(CLOCK|STATUS|VALUE|Q)_[A-Z_]+|CHECKED|NO_PARTICLE", name)}
    assert defined == python


def test_the_host_s_constants_are_the_headers_defines():
    """A constant the host sizes launches or scratch by (a block's threads, digits, items per
    thread, the status layout) and that a header #defines to a number has the header's value:
    a block of other threads than a kernel's shared arrays assume would run out of them."""
    import importlib
    import pkgutil

    import particles.backends as backends
    defines = {}
    for header in KERNEL_DIR.glob("*.cuh"):
        for name, value in re.findall(r"^#define\s+([A-Z][A-Z0-9_]+)\s+(0x[0-9A-Fa-f]+|\d+)u?\b",
                                      header.read_text(), re.M):
            defines[name] = int(value, 0)
    compared = []
    for info in pkgutil.walk_packages(backends.__path__, backends.__name__ + "."):
        if info.name.startswith("particles.backends.cuda"):
            continue  # imports cupy; its constants are read from the source below
        module = importlib.import_module(info.name)
        for name, value in vars(module).items():
            if name in defines and isinstance(value, int):
                assert value == defines[name], (info.name, name, value, defines[name])
                compared.append(name)
    cuda = KERNEL_DIR.parent / "particles" / "backends" / "cuda"
    for source in cuda.glob("*.py"):
        for name, value in re.findall(r"^([A-Z][A-Z0-9_]+) = (\d+)\b", source.read_text(), re.M):
            if name in defines:
                assert int(value) == defines[name], (source.name, name, value, defines[name])
                compared.append(name)
    for name in ("ONESWEEP_THREADS", "RADIX_THREADS", "CELL_SCAN_THREADS", "FIND_CELL_THREADS",
                 "RADIX_BLOCK_THREADS"):
        assert name in compared, name
