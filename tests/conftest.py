"""Shared fixtures. GPU tests are marked ``gpu`` and skip cleanly without a usable GPU."""
from __future__ import annotations

import functools
import shutil

import pytest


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
