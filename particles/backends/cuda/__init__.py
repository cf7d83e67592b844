"""The CUDA backend: the kernels of kernels/ loaded with cupy.RawModule.

This package is the only one that imports cupy. It mirrors the sample's
particleSystem_cuda.cu: ``set_parameters`` (cudaMemcpyToSymbol through
``RawModule.get_global``), ``integrate_system``, ``calc_hash``,
``sort_particles``, ``reorder_data_and_find_cell_start`` and ``collide``, each
a kernel launch on the current stream that neither allocates nor waits.

modules   compiling and caching the RawModule per option set
sorters   the sorts behind sort_particles (ours, ours in one block, ours in one sweep, cupy's)
graph     a step captured once as a CUDA graph and replayed
launches  CudaBackend: one method per kernel
"""
from __future__ import annotations

try:
    import cupy  # noqa: F401
except ImportError as exc:  # pragma: no cover - exercised on machines without cupy
    raise ImportError("the cuda backend needs cupy: pip install 'particles[cuda12]' "
                      "or 'particles[cuda13]'") from exc

from .graph import StepGraph
from .launches import CudaBackend
from .modules import device_name, gpu_available, load_module
from .sorters import SORTERS, BlockRadixSorter, CupySorter, OnesweepSorter, RadixSorter

__all__ = ["CudaBackend", "StepGraph", "load_module", "gpu_available", "device_name",
           "SORTERS", "RadixSorter", "BlockRadixSorter", "OnesweepSorter", "CupySorter"]
