"""Make a system library or a Python package look absent in this process, as on a machine
without it, without uninstalling anything.

``hide(libraries, modules)``: dlopen (ctypes.CDLL, which PyOpenGL, glfw and our own checks
use) fails with OSError for every library whose file name contains one of ``libraries``,
and ``import`` of each of ``modules`` fails as for a package not installed. Imported as a
pytest plugin (``-p helpers.absent``) or at the start of a child process, it hides what
$ABSENT_LIBRARIES and $ABSENT_MODULES (comma-separated) name.
"""
from __future__ import annotations

import ctypes
import os
import sys

_real_init = ctypes.CDLL.__init__


def hide(libraries=(), modules=()) -> None:
    libraries = tuple(name for name in libraries if name)
    if libraries:
        def init(self, name, *args, **kwargs):
            if name and any(part in os.path.basename(str(name)) for part in libraries):
                raise OSError(f"{name}: cannot open shared object file: No such file or "
                              f"directory")
            _real_init(self, name, *args, **kwargs)
        ctypes.CDLL.__init__ = init
    for module in modules:
        if module:
            sys.modules[module] = None  # import raises ModuleNotFoundError, find_spec: None


def _split(name: str) -> list[str]:
    return [part.strip() for part in os.environ.get(name, "").split(",") if part.strip()]


hide(_split("ABSENT_LIBRARIES"), _split("ABSENT_MODULES"))
