"""Shared fixtures. GPU tests are marked ``gpu`` and skip cleanly without a usable GPU."""
from __future__ import annotations

import functools
import os
import shutil

import pytest


def pytest_configure(config):
    """PARTICLES_CUPY_POOL=0: every cupy allocation straight from cudaMalloc, so that
    compute-sanitizer sees each array's own bounds (inside the pool's blocks an
    out-of-bounds access can land in another array and go unseen). scripts/sanitizer.sh."""
    if os.environ.get("PARTICLES_CUPY_POOL", "1") == "0":
        try:
            import cupy
        except ImportError:
            return
        cupy.cuda.set_allocator(None)
        cupy.cuda.set_pinned_memory_allocator(None)


@functools.lru_cache(maxsize=1)
def _cuda_status() -> tuple[bool, str]:
    from particles.backends import cuda_status
    return cuda_status()


def pytest_collection_modifyitems(config, items):
    usable, reason = _cuda_status()
    if usable:
        return
    skip = pytest.mark.skip(reason=f"needs a CUDA GPU with cupy: {reason}")
    for item in items:
        if "gpu" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def nvcc() -> str:
    path = shutil.which("nvcc")
    if path is None:
        pytest.skip("nvcc (the CUDA compiler) is not installed")
    return path


@pytest.fixture(params=["numpy", pytest.param("cuda", marks=pytest.mark.gpu)])
def backend(request) -> str:
    """A test written once for both backends: the NumPy reference everywhere, the GPU where
    there is one (the cuda case is marked ``gpu`` and skips cleanly without it)."""
    return request.param
