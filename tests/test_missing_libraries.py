"""A missing library or package is one line naming it and the package that brings it, exit
status 2, in every command that needs it; the drawing tests skip with that line. Absence is
simulated (helpers/absent.py: dlopen and import fail as on a machine without them)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"


def child(code: str, libraries: str = "", modules: str = "", timeout: float = 120, **env):
    """Run ``code`` in a fresh Python where ``libraries`` and ``modules`` look absent."""
    env = dict(os.environ, **env, ABSENT_LIBRARIES=libraries, ABSENT_MODULES=modules,
               PYTHONPATH=os.pathsep.join([str(ROOT), str(TESTS),
                                           os.environ.get("PYTHONPATH", "")]))
    env.pop("PARTICLES_GL", None)
    return subprocess.run([sys.executable, "-c", "import helpers.absent\n" + code],
                          capture_output=True, text=True, env=env, timeout=timeout, cwd=ROOT)


def command(argv: list[str], **options):
    return child(f"import sys\nfrom particles.cli import main\nsys.exit(main({argv!r}))",
                 **options)


def one_line(result) -> str:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    return lines[0]


def test_snapshot_without_osmesa(tmp_path):
    line = one_line(command(["snapshot", "default", "--gl", "osmesa", "--backend", "numpy",
                             "--out", str(tmp_path / "a.png")], libraries="OSMesa"))
    assert line.startswith("particles snapshot: error: libOSMesa")
    assert "sudo apt-get install libosmesa6" in line
    assert not (tmp_path / "a.png").exists()


def test_snapshot_without_egl(tmp_path):
    line = one_line(command(["snapshot", "default", "--gl", "egl", "--backend", "numpy",
                             "--out", str(tmp_path / "a.png")], libraries="libEGL"))
    assert "libEGL" in line and "sudo apt-get install libegl1" in line and "--gl osmesa" in line


@pytest.mark.parametrize("module, package", [("OpenGL", "PyOpenGL"), ("PIL", "Pillow")])
def test_snapshot_without_a_python_package(tmp_path, module, package):
    line = one_line(command(["snapshot", "default", "--backend", "numpy", "--out",
                             str(tmp_path / "a.png")], modules=module))
    assert f"the Python package {package}" in line and "python3 -m pip install" in line
    assert "'.[gl]'" in line


@pytest.mark.parametrize("absent, expect", [
    ({"modules": "glfw"}, "the Python package glfw"),
    ({"modules": "OpenGL"}, "the Python package PyOpenGL"),
    ({"libraries": "libGL.so"}, "sudo apt-get install libgl1"),
])
def test_gui_without_its_libraries(absent, expect):
    # DISPLAY set: the window platform is GLX, which needs libGL (no X server is reached:
    # the check comes first)
    line = one_line(command(["gui", "default", "--backend", "numpy", "--max-frames", "1"],
                            DISPLAY=":0", **absent))
    assert line.startswith("particles gui: error: ") and expect in line


def test_the_drawing_tests_skip_with_the_line_when_osmesa_is_missing():
    env = dict(os.environ, ABSENT_LIBRARIES="OSMesa", PARTICLES_GL="osmesa",
               PYTHONPATH=os.pathsep.join([str(ROOT), str(TESTS),
                                           os.environ.get("PYTHONPATH", "")]))
    result = subprocess.run([sys.executable, "-m", "pytest", "-p", "helpers.absent", "-q",
                             "-rs", "-p", "no:cacheprovider", "tests/test_render.py"],
                            capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    out = result.stdout + result.stderr
    assert result.returncode in (0, 5), out  # all skipped (5: nothing collected to run)
    assert "failed" not in out and "error" not in out.lower(), out
    assert "skipped" in out and "sudo apt-get install libosmesa6" in out, out


def test_the_library_check_finds_what_is_installed_and_not_what_is_hidden(monkeypatch):
    from particles import deps
    def load(soname):
        if "OSMesa" in soname:
            raise OSError(soname)
        return object()
    monkeypatch.setattr(deps, "load_library", load)
    assert deps.find_library("osmesa") is None and deps.find_library("egl") == "libEGL.so.1"
    with pytest.raises(deps.MissingDependency, match="libOSMesa .* is not installed: sudo "
                                                     "apt-get install libosmesa6"):
        deps.require_library("osmesa")


def test_the_apt_line_holds_every_librarys_package():
    from particles import deps
    for lib in deps.LIBRARIES.values():
        assert lib.apt in deps.APT_PACKAGES
    readme = (ROOT / "README.md").read_text()
    assert deps.APT_LINE in readme
    ci = (ROOT / ".ci" / "run").read_text()
    assert all(pkg in ci for pkg in deps.APT_PACKAGES)


def test_validate_plot_without_matplotlib():
    line = one_line(command(["validate", "thesis", "--backend", "numpy", "--plot", "x.png"],
                            modules="matplotlib"))
    assert line == ("particles validate: error: the Python package matplotlib (validation "
                    "plots) is not installed: python3 -m pip install 'matplotlib>=3.5' (or the "
                    "extra: pip install -e '.[dev]')")


def test_the_pip_lines_are_pyprojects():
    """Each optional package's install line carries the bound its pyproject.toml extra has."""
    tomllib = pytest.importorskip("tomllib")
    from particles import deps
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    for package in deps.PACKAGES.values():
        assert package.pip in extras[package.extra], (package, extras[package.extra])
