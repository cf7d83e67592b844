"""One compiled RawModule per option set, cached for the process (and on disk by cupy)."""
from __future__ import annotations

from pathlib import Path

import cupy as cp

from ..cuda_source import BASE_OPTIONS, kernel_source
from ..flags import options as flag_options

_modules: dict[tuple, cp.RawModule] = {}


def load_module(defines: dict[str, object] | None = None, kernel_dir=None) -> cp.RawModule:
    """One compiled module per option set, cached for the process (and on disk by cupy).

    ``kernel_dir``: compile the sources of another folder (benchmarks compare
    with an older version of kernels/); None is this package's.
    """
    options = BASE_OPTIONS + flag_options(defines)
    key = (cp.cuda.Device().id, options, str(kernel_dir))
    module = _modules.get(key)
    if module is None:
        source = kernel_source() if kernel_dir is None else \
            kernel_source(kernel_dir=Path(kernel_dir))
        module = cp.RawModule(code=source, options=options, name_expressions=None)
        module.compile()
        _modules[key] = module
    return module


def gpu_available() -> tuple[bool, str]:
    """(usable, why not / which device)."""
    try:
        count = cp.cuda.runtime.getDeviceCount()
    except Exception as exc:  # no driver, no device
        return False, f"no CUDA device ({exc.__class__.__name__}: {exc})"
    if count < 1:
        return False, "no CUDA device"
    return True, device_name()


def device_name() -> str:
    props = cp.cuda.runtime.getDeviceProperties(cp.cuda.Device().id)
    name = props["name"]
    return name.decode() if isinstance(name, bytes) else str(name)


def blocks_for(n: int, block: int) -> tuple[int, int]:
    """(blocks, threads) of a launch of one thread per item, ``block`` threads at most."""
    threads = min(block, n)
    return (n + threads - 1) // threads, threads
