"""The NumPy reference backend: the oracle every GPU kernel is tested against.

Each function mirrors one kernel of kernels/particles_kernel_impl.cuh with the
same conventions: the hash wraps each grid coordinate with ``& (side - 1)``,
the sort is stable, an empty cell has ``cellStart = 0xffffffff``, and collide
writes each particle's new velocity to its original (unsorted) slot with w = 0.
The arithmetic is float32, one operation at a time in the kernels' order, so
that with the module compiled ``--fmad=false`` the GPU and this backend agree
to the bit; with PARTICLES_SPH_FLOAT64 the SPH functions (and the hash of their
positions) do the same operations in float64 (``self.real``).
"""
from __future__ import annotations

import numpy as np

from ...params import SimParams
from .. import host_memory
from ..cuda_source import BASE_OPTIONS
from ..flags import options as flag_options
from ..flags import real_dtype, resolve
from .dem import DEMReference
from .grid import EMPTY_CELL, GridReference
from .sph import SPHReference

__all__ = ["ReferenceBackend", "EMPTY_CELL"]


class ReferenceBackend(GridReference, DEMReference, SPHReference):
    """Step functions on host arrays; the kernels' constant memory is ``self.params``."""

    name = "numpy"
    xp = np

    def __init__(self, defines: dict[str, object] | None = None) -> None:
        self.params = SimParams()
        self.defines = dict(defines or {})
        self.options = BASE_OPTIONS + flag_options(self.defines)  # as the cuda module's
        self.flags = resolve(self.defines)
        # the SPH state's dtype: the kernels' real (float64 with PARTICLES_SPH_FLOAT64)
        self.real = real_dtype(self.flags)

    # -- memory ---------------------------------------------------------------
    def empty(self, shape, dtype) -> np.ndarray:
        return np.empty(shape, dtype=dtype)

    def to_host(self, array) -> np.ndarray:
        return np.array(array, copy=True)

    def copy_from_host(self, dst: np.ndarray, src: np.ndarray, start: int = 0) -> None:
        dst[start:start + len(src)] = src

    def synchronize(self) -> None:
        pass

    def describe(self) -> str:
        return "numpy (CPU reference)"

    def available_memory(self) -> tuple[int, str]:
        return host_memory(), "host memory"

    def prepare_sort(self, capacity: int, key_bits: int, kind: str = "radix") -> None:
        """The numpy backend sorts with NumPy's stable sort whatever the policy names."""

    def sort_arrays(self) -> list:
        return []

    def new_step_graph(self):
        """(None, ""): steps run as they are called; there are no graphs on the host."""
        return None, ""

    # -- the sample's C wrappers ---------------------------------------------
    def set_parameters(self, params: SimParams) -> None:
        self.params = params.copy()

