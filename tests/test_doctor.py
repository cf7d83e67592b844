"""`particles doctor` on this machine: every line present, and what is missing (simulated by
hiding a library or package) named with the command that adds it."""
from __future__ import annotations

import sys

import pytest

from particles import deps
from particles.cli import main

NAMES = ("Python", "numpy", "CUDA driver", "cupy", "CUDA runtime", "GPU", "NVRTC", "PyOpenGL",
         "Pillow", "glfw", "EGL (GPU)", "OSMesa", "libGL (window)", "display")


def doctor(capsys) -> dict[str, str]:
    assert main(["doctor"]) == 0
    out = capsys.readouterr().out
    assert len(out.splitlines()) <= 40  # one screen
    rows = {}
    for line in out.splitlines():
        if line.startswith("  ") and line[2:4] in ("ok", "--", ".."):
            rows[line[6:21].strip()] = line[2:4] + " " + line[22:]
    rows["can run"] = next(x for x in out.splitlines() if x.startswith("can run: "))
    rows["rest"] = out.split("to add the rest:")[-1] if "to add the rest:" in out else ""
    return rows


def hide_libraries(monkeypatch, *parts):
    real = deps.load_library

    def load(soname):
        if any(p in soname for p in parts):
            raise OSError(f"{soname}: cannot open shared object file")
        return real(soname)
    monkeypatch.setattr(deps, "load_library", load)


def test_every_line_is_there(capsys):
    rows = doctor(capsys)
    for name in NAMES:
        assert any(key.startswith(name) for key in rows), (name, rows)
    assert rows["numpy"].startswith("ok ")
    assert "on the NumPy backend" in rows["can run"]


def test_without_cupy_the_gpu_lines_say_what_to_install(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "cupy", None)
    rows = doctor(capsys)
    assert rows["cupy"] == "-- not found: python3 -m pip install 'cupy-cuda12x>=13' (CUDA 12 " \
                           "driver) or 'cupy-cuda13x>=13' (CUDA 13)"
    assert rows["CUDA runtime"].startswith(".. ") and "needs cupy" in rows["CUDA runtime"]
    assert rows["GPU"].startswith(".. ") and "needs cupy" in rows["GPU"]
    assert "cupy-cuda12x" in rows["rest"]
    assert "cuda backend" not in rows["can run"]


def test_osmesa_missing_and_present(capsys, monkeypatch):
    present = deps.find_library("osmesa")
    if present:
        assert doctor(capsys)["OSMesa"] == f"ok {present}"
    hide_libraries(monkeypatch, "OSMesa")
    rows = doctor(capsys)
    assert rows["OSMesa"] == "-- not found: sudo apt-get install libosmesa6"
    assert "sudo apt-get install libosmesa6" in rows["rest"]
    assert "OSMesa" not in rows["can run"]


def test_egl_libgl_and_nvrtc_missing(capsys, monkeypatch):
    hide_libraries(monkeypatch, "libEGL", "libGL.so", "nvrtc")
    rows = doctor(capsys)
    assert rows["EGL (GPU)"] == "-- not found: sudo apt-get install libegl1"
    assert rows["libGL (window)"] == "-- not found: sudo apt-get install libgl1"
    assert rows["NVRTC"].startswith("-- not found") and "nvidia-cuda-nvrtc" in rows["NVRTC"]
    assert "libegl1" in rows["rest"] and "libgl1" in rows["rest"]


@pytest.mark.parametrize("module, name, pip", [("OpenGL", "PyOpenGL", "PyOpenGL>=3.1.7"),
                                              ("glfw", "glfw", "glfw>=2.7"),
                                              ("PIL", "Pillow", "Pillow>=10")])
def test_a_python_package_missing(capsys, monkeypatch, module, name, pip):
    monkeypatch.setitem(sys.modules, module, None)
    rows = doctor(capsys)
    assert rows[name].startswith(f"-- not found: python3 -m pip install '{pip}'")
    assert "snapshot" not in rows["can run"] or module == "glfw"


def test_the_display(capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert "gui needs a desktop or Xvfb" in doctor(capsys)["display"]
    monkeypatch.setenv("DISPLAY", ":7")
    assert doctor(capsys)["display"] == "ok :7"
