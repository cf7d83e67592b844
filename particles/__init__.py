"""A Python port of NVIDIA's CUDA Particles sample, with SPH fluids.

The kernels stay CUDA C++ (kernels/), loaded with cupy.RawModule; a NumPy
backend runs the same steps everywhere and is the oracle for the GPU.
"""
from .models.dem import ParticleSystem
from .params import SimParams

__all__ = ["ParticleSystem", "SimParams"]
__version__ = "0.1.0"
