"""``particles doctor``: one screen saying what this machine can run and what to install for
the rest (each missing piece with the command that adds it).

Every probe is guarded: a probe that fails says "not found" with its reason, never a
traceback, so the command answers on any machine (a CPU machine without cupy included).
"""
from __future__ import annotations

import ctypes
import glob
import os
import platform
import shutil
import sys
from dataclasses import dataclass

from . import __version__, deps


@dataclass
class Line:
    """One row of the report: ``ok`` True (found), False (missing: ``fix`` says how to add
    it) or None (not applicable here)."""
    name: str
    ok: bool | None
    text: str
    fix: str = ""


def _version(module: str) -> str | None:
    try:
        from importlib.metadata import version
        return version(module)
    except Exception:  # noqa: BLE001  (not installed, or installed without metadata)
        return None


def _package_line(module: str, label: str | None = None) -> Line:
    package = deps.PACKAGES[module]
    name = label or package.pip.split(">")[0].split("=")[0]
    if not deps.module_available(module):
        return Line(name, False, "not found", package.install)
    dist = {"OpenGL": "PyOpenGL", "PIL": "Pillow"}.get(module, module)
    return Line(name, True, _version(dist) or "installed")


def _driver_version() -> tuple[str | None, str]:
    """(version, how it was read) of the NVIDIA driver and the CUDA version it supports."""
    text = None
    try:
        with open("/proc/driver/nvidia/version") as fh:
            text = fh.readline().strip()
    except OSError:
        pass
    try:
        cuda = ctypes.CDLL("libcuda.so.1")
        version = ctypes.c_int()
        if cuda.cuDriverGetVersion(ctypes.byref(version)) == 0:
            major, minor = divmod(version.value // 10, 100)
            cuda_text = f"CUDA {major}.{minor}"
            driver = text.split("Kernel Module")[-1].split()[0] if text and "Kernel Module" \
                in text else None
            return f"{driver + ', ' if driver else ''}{cuda_text}", "libcuda"
    except (OSError, AttributeError):
        pass
    if text:
        return text, "/proc/driver/nvidia/version"
    return None, "no /proc/driver/nvidia/version, no libcuda.so.1"


def _nvrtc_library() -> str | None:
    """Where a libnvrtc is: the loader's path, a CUDA toolkit, or the nvidia wheel."""
    candidates = ["libnvrtc.so"]
    for pattern in ("/usr/local/cuda/lib64/libnvrtc.so*", "/usr/local/cuda-*/lib64/libnvrtc.so*"):
        candidates += sorted(glob.glob(pattern))
    for site in sys.path:
        candidates += sorted(glob.glob(os.path.join(site, "nvidia", "cu*", "lib",
                                                    "libnvrtc.so.*")))
        candidates += sorted(glob.glob(os.path.join(site, "nvidia", "cuda_nvrtc", "lib",
                                                    "libnvrtc.so.*")))
    for path in candidates:
        if "builtins" in os.path.basename(path):
            continue
        try:
            deps.load_library(path)
        except OSError:
            continue
        return path
    return None


def _nvrtc_version(path: str) -> str | None:
    try:
        lib = deps.load_library(path)
        major, minor = ctypes.c_int(), ctypes.c_int()
        if lib.nvrtcVersion(ctypes.byref(major), ctypes.byref(minor)) == 0:
            return f"{major.value}.{minor.value}"
    except (OSError, AttributeError):
        pass
    return None


def gpu_lines() -> list[Line]:
    """cupy, the CUDA driver, runtime and NVRTC, the GPU and its memory."""
    cupy_fix = deps.PACKAGES["cupy"].install
    driver, how = _driver_version()
    lines = [Line("CUDA driver", driver is not None, driver or f"not found ({how})",
                  "" if driver else "needs an NVIDIA GPU and its driver")]
    cupy_version = None
    if deps.module_available("cupy"):
        cupy_version = next((v for v in (_version(d) for d in ("cupy-cuda13x", "cupy-cuda12x",
                                                               "cupy")) if v), "installed")
    if cupy_version is None:
        lines.append(Line("cupy", False, "not found", cupy_fix))
        lines.append(Line("CUDA runtime", None, "not read (needs cupy)"))
        lines.append(Line("GPU", None, "not seen (needs cupy and an NVIDIA driver)"))
    else:
        lines.append(Line("cupy", True, cupy_version))
        try:
            import cupy as cp
            runtime = cp.cuda.runtime.runtimeGetVersion()
            lines.append(Line("CUDA runtime", True,
                              f"{runtime // 1000}.{runtime % 1000 // 10}"))
            count = cp.cuda.runtime.getDeviceCount()
            for index in range(count):
                props = cp.cuda.runtime.getDeviceProperties(index)
                name = props["name"]
                name = name.decode() if isinstance(name, bytes) else str(name)
                memory = props["totalGlobalMem"] / 2**30
                lines.append(Line(f"GPU {index}", True, f"{name}, {memory:.1f} GiB, compute "
                                  f"capability {props['major']}.{props['minor']}"))
            if count == 0:
                lines.append(Line("GPU", False, "not found (cupy sees no device)",
                                  "an NVIDIA GPU with its driver"))
        except Exception as exc:  # noqa: BLE001  (no driver, wrong wheel for the driver)
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            lines.append(Line("GPU", False, f"not usable: {reason}",
                              "the cupy wheel that matches the driver: " + cupy_fix))
    nvrtc = _nvrtc_library()
    if nvrtc is None:
        lines.append(Line("NVRTC", False, "not found (cupy compiles the kernels with it)",
                          "python3 -m pip install 'nvidia-cuda-nvrtc==13.*' (or a CUDA "
                          "toolkit)"))
    else:
        lines.append(Line("NVRTC", True, f"{_nvrtc_version(nvrtc) or '?'} ({nvrtc})"))
    return lines


def gl_lines() -> list[Line]:
    """Off-screen drawing (EGL on NVIDIA, OSMesa) and the window (glfw on a display)."""
    from .render.context import nvidia_egl_status
    lines = [_package_line("OpenGL"), _package_line("PIL"), _package_line("glfw")]
    egl = deps.find_library("egl")
    usable, reason = nvidia_egl_status()
    if egl is None:
        lines.append(Line("EGL (GPU)", False, "not found", deps.LIBRARIES["egl"].install))
    elif usable:
        lines.append(Line("EGL (GPU)", True, f"{egl}, {reason}"))
    else:
        lines.append(Line("EGL (GPU)", None, f"{egl} present, no NVIDIA EGL: {reason}"))
    osmesa = deps.find_library("osmesa")
    lines.append(Line("OSMesa", osmesa is not None, osmesa or "not found",
                      "" if osmesa else deps.LIBRARIES["osmesa"].install))
    gl = deps.find_library("gl")
    lines.append(Line("libGL (window)", gl is not None, gl or "not found",
                      "" if gl else deps.LIBRARIES["gl"].install))
    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    lines.append(Line("display", True if display else None,
                      f"{display}" if display else "none (DISPLAY unset): gui needs a "
                      "desktop or Xvfb; snapshot draws without one"))
    tools = [t for t in ("Xvfb", "xdotool") if shutil.which(t) is None]
    lines.append(Line("Xvfb, xdotool", not tools, "found" if not tools else
                      f"{', '.join(tools)} not found (the window tests)",
                      "" if not tools else "sudo apt-get install xvfb xdotool"))
    return lines


def report() -> tuple[list[tuple[str, list[Line]]], list[str]]:
    """The sections of lines, and what this machine can run."""
    import numpy
    base = [Line("particles", True, __version__),
            Line("Python", True, f"{platform.python_version()} ({sys.executable})"),
            Line("numpy", True, numpy.__version__)]
    gpu = gpu_lines()
    gl = gl_lines()
    tests = [_package_line("pytest"), _package_line("meshio"), _package_line("matplotlib")]
    found = {line.name: line.ok for line in gpu + gl}
    gpu_ok = any(line.name.startswith("GPU ") and line.ok for line in gpu)
    can = ["particles run, bench, validate on the NumPy backend"]
    if gpu_ok:
        can.append("the cuda backend (backend auto takes the GPU)")
    if found.get("PyOpenGL") and found.get("Pillow"):
        for name, label in (("EGL (GPU)", "EGL on the GPU"), ("OSMesa", "OSMesa")):
            if found.get(name):
                can.append(f"particles snapshot with {label}")
        if found.get("glfw") and found.get("libGL (window)") and found.get("display"):
            can.append("particles gui on this display")
    return [("", base), ("GPU", gpu), ("drawing", gl), ("tests", tests)], can


def format_report(sections, can) -> str:
    rows = ["particles doctor: what this machine can run, and what to install for the rest"]
    fixes = []
    for title, lines in sections:
        if title:
            rows.append(f"{title}:")
        for line in lines:
            mark = {True: "ok", False: "--", None: ".."}[line.ok]
            text = f"{line.text}: {line.fix}" if line.ok is False and line.fix else line.text
            rows.append(f"  {mark}  {line.name:<15} {text}")
            if line.ok is False and line.fix:
                fixes.append(line.fix)
    rows.append("can run: " + "; ".join(can))
    apt = [p for p in deps.APT_PACKAGES if any(p in f.split() for f in fixes)]
    pip = list(dict.fromkeys(f for f in fixes if f.startswith("python3 -m pip")))
    if apt or pip:
        rows.append("to add the rest:")
        if apt:
            rows.append(f"  sudo apt-get install {' '.join(apt)}")
        rows += [f"  {f}" for f in pip]
    return "\n".join(rows)
