"""Backends: the same step functions on the GPU (cuda) and on the CPU (numpy).

``make_backend("auto")`` takes "cuda" where cupy imports and a device answers,
otherwise "numpy"; cupy is imported only when the cuda backend is asked for.
"""
from __future__ import annotations

import os
import sys

BACKENDS = ("auto", "cuda", "numpy")


class OnBackend:
    """A system that runs on one backend (``self._backend``, from make_backend)."""

    _backend: object

    @property
    def backend(self):
        return self._backend

    @property
    def backend_name(self) -> str:
        return self._backend.name


def host_memory() -> int:
    """Bytes of host memory free now (sys.maxsize where the system cannot tell)."""
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return sys.maxsize


def cuda_status() -> tuple[bool, str]:
    """(usable, reason): whether the cuda backend can run here, and why not."""
    try:
        from . import cuda
    except ImportError as exc:
        return False, str(exc)
    return cuda.gpu_available()


def make_backend(name: str = "auto", defines: dict[str, object] | None = None):
    """Return (backend, note): note says which backend was taken and why.

    ``defines`` are the model flags (backends/flags.py): the cuda backend
    compiles its module with them as -D options, the numpy one follows them.
    """
    from .flags import resolve
    resolve(defines)  # refuse unknown flags and values before anything is built
    if not isinstance(name, str):
        raise TypeError(f"backend must be a string, one of {BACKENDS}; got {type(name).__name__}")
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}; got {name!r}")
    if name in ("auto", "cuda"):
        usable, reason = cuda_status()
        if usable:
            from .cuda import CudaBackend
            backend = CudaBackend(defines)
            return backend, f"backend: {backend.describe()}"
        if name == "cuda":
            raise RuntimeError(f"backend 'cuda' is not usable here: {reason}")
        note = f"backend: numpy (CPU reference; cuda not usable: {reason})"
    else:
        note = "backend: numpy (CPU reference)"
    from .reference import ReferenceBackend
    return ReferenceBackend(defines), note
