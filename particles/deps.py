"""What the program needs beyond numpy, and the one line that says how to add what is missing.

Every command that needs a system library or an optional Python package asks here first,
so that a missing one stops it with ``MissingDependency``: one line naming the library or
package and the Debian or pip package that brings it (the command line's exit status 2),
never a traceback from deep inside PyOpenGL or glfw. ``particles doctor`` and the tests'
skip lines read the same tables.
"""
from __future__ import annotations

import ctypes
import importlib.util
from dataclasses import dataclass


class MissingDependency(RuntimeError):
    """A library or package is not installed; the message is one line saying what brings it."""


@dataclass(frozen=True)
class Library:
    """A shared library loaded with dlopen, and the Debian package that ships it."""
    name: str                 # as users see it, e.g. libOSMesa
    what: str                 # what it does for us
    sonames: tuple[str, ...]  # tried in order
    apt: str                  # the Debian/Ubuntu package

    @property
    def install(self) -> str:
        return f"sudo apt-get install {self.apt}"


@dataclass(frozen=True)
class Package:
    """An optional Python package (an import name), and what pip installs for it."""
    module: str
    pip: str                  # the requirement, as pyproject.toml bounds it
    extra: str                # the extra of pyproject.toml that holds it
    what: str

    @property
    def install(self) -> str:
        if self.extra.startswith("cuda"):
            return "python3 -m pip install 'cupy-cuda12x>=13' (CUDA 12 driver) or " \
                   "'cupy-cuda13x>=13' (CUDA 13)"
        return f"python3 -m pip install '{self.pip}' (or the extra: pip install -e " \
               f"'.[{self.extra}]')"


LIBRARIES = {
    "osmesa": Library("libOSMesa", "Mesa's software OpenGL, for drawing off screen without a GPU",
                      ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"), "libosmesa6"),
    "egl": Library("libEGL", "EGL, for drawing off screen on a GPU", ("libEGL.so.1", "libEGL.so"),
                   "libegl1"),
    "gl": Library("libGL", "OpenGL for a window (GLX)", ("libGL.so.1", "libGL.so"), "libgl1"),
}

PACKAGES = {p.module: p for p in (
    Package("OpenGL", "PyOpenGL>=3.1.7", "gl", "OpenGL from Python (drawing)"),
    Package("glfw", "glfw>=2.7", "gl", "the desktop program's window"),
    Package("PIL", "Pillow>=10", "gl", "PNG files"),
    Package("meshio", "meshio>=5", "dev", "reading VTK frames back (tests)"),
    Package("matplotlib", "matplotlib>=3.5", "dev", "validation plots"),
    Package("pytest", "pytest>=7", "dev", "the test suite"),
    Package("cupy", "cupy-cuda12x>=13", "cuda12", "the GPU backend"),
    Package("mpi4py", "mpi4py>=4.0,<5", "mpi", "runs over several MPI processes"),
)}

# the system packages of everything above and the window tests (Xvfb, xdotool, Mesa's DRI
# drivers for GLX under Xvfb), as one line for the README and doctor
APT_PACKAGES = ("libosmesa6", "libegl1", "libgl1", "libgl1-mesa-dri", "xvfb", "xdotool")
APT_LINE = "sudo apt-get install " + " ".join(APT_PACKAGES)


def load_library(soname: str):
    """dlopen ``soname`` (ctypes.CDLL); OSError when it is not there."""
    return ctypes.CDLL(soname)


def find_library(key: str) -> str | None:
    """The soname of LIBRARIES[key] that loads here, or None."""
    for soname in LIBRARIES[key].sonames:
        try:
            load_library(soname)
        except OSError:
            continue
        return soname
    return None


def missing_library_message(key: str, alternative: str = "") -> str:
    lib = LIBRARIES[key]
    return (f"{lib.name} ({lib.what}) is not installed: {lib.install}"
            f"{f'; or {alternative}' if alternative else ''}")


def require_library(key: str, alternative: str = "") -> str:
    """The soname of LIBRARIES[key], or MissingDependency naming its package."""
    found = find_library(key)
    if found is None:
        raise MissingDependency(missing_library_message(key, alternative))
    return found


def module_available(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def missing_module_message(module: str) -> str:
    top = module.split(".")[0]
    package = PACKAGES.get(top)
    if package is None:
        return f"the Python module {top} is not installed: python3 -m pip install {top}"
    return f"the Python package {package.pip.split('>')[0].split('=')[0]} ({package.what}) " \
           f"is not installed: {package.install}"


def require_modules(*modules: str) -> None:
    """MissingDependency for the first of ``modules`` that is not installed."""
    for module in modules:
        if not module_available(module):
            raise MissingDependency(missing_module_message(module))


def import_error_message(exc: ImportError) -> str:
    """One line for an ImportError: the package to install when we know it."""
    name = getattr(exc, "name", None)
    if name and name.split(".")[0] in PACKAGES:
        return missing_module_message(name)
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__
