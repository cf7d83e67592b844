"""Fixtures of the GPU tests: fresh random inputs on every run, and one default backend a
module (cupy imported only when a test asks for it)."""
from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng()  # fresh inputs every run


@pytest.fixture(scope="module")
def gpu():
    from particles.backends.cuda import CudaBackend
    return CudaBackend()
