"""A Python port of NVIDIA's CUDA Particles sample, with SPH fluids.

The kernels stay CUDA C++ (kernels/), loaded with cupy.RawModule; a NumPy
backend runs the same steps everywhere and is the oracle for the GPU.
"""
__all__ = ["ParticleSystem", "SimParams"]
__version__ = "0.1.0"


def __getattr__(name: str):
    # imported on first use, so that the command starts (and a Ctrl-C while it loads numpy
    # is answered) inside its own error handling
    if name == "ParticleSystem":
        from .models.dem import ParticleSystem
        return ParticleSystem
    if name == "SimParams":
        from .params import SimParams
        return SimParams
    raise AttributeError(f"module 'particles' has no attribute {name!r}")
