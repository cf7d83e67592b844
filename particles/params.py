"""SimParams, the simulation constants, mirrored from kernels/particles_kernel.cuh.

The same bytes are uploaded to the kernels' ``__constant__ SimParams cudaParams``
(the sample's ``cudaMemcpyToSymbol``) and read by the NumPy reference, so the
field order, types and sizes here must match the header exactly; the tests
compare this layout with a host program built by nvcc and with a kernel that
reports ``sizeof`` and ``offsetof`` on the GPU.
"""
from __future__ import annotations

import ctypes

import numpy as np


class Float3(ctypes.Structure):
    """CUDA float3: 12 bytes, 4-byte aligned."""

    _fields_ = [("x", ctypes.c_float), ("y", ctypes.c_float), ("z", ctypes.c_float)]

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z], dtype=np.float32)


class Uint3(ctypes.Structure):
    """CUDA uint3: 12 bytes, 4-byte aligned."""

    _fields_ = [("x", ctypes.c_uint32), ("y", ctypes.c_uint32), ("z", ctypes.c_uint32)]

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z], dtype=np.uint32)


class SimParams(ctypes.Structure):
    """The sample's SimParams, field for field (see particles_kernel.cuh)."""

    _fields_ = [
        ("colliderPos", Float3),
        ("colliderRadius", ctypes.c_float),
        ("gravity", Float3),
        ("globalDamping", ctypes.c_float),
        ("particleRadius", ctypes.c_float),
        ("gridSize", Uint3),
        ("numCells", ctypes.c_uint32),
        ("worldOrigin", Float3),
        ("cellSize", Float3),
        ("numBodies", ctypes.c_uint32),
        ("maxParticlesPerCell", ctypes.c_uint32),
        ("spring", ctypes.c_float),
        ("damping", ctypes.c_float),
        ("shear", ctypes.c_float),
        ("attraction", ctypes.c_float),
        ("boundaryDamping", ctypes.c_float),
        # ---- SPH (SI units), see particles/sph.py ----
        ("sphDim", ctypes.c_uint32),
        ("sphKernel", ctypes.c_uint32),
        ("sphEos", ctypes.c_uint32),
        ("sphH", ctypes.c_float),
        ("sphSupport", ctypes.c_float),
        ("sphKernelConst", ctypes.c_float),
        ("restDensity", ctypes.c_float),
        ("soundSpeed", ctypes.c_float),
        ("taitGamma", ctypes.c_float),
        ("taitB", ctypes.c_float),
        ("viscAlpha", ctypes.c_float),
        ("deltaSPH", ctypes.c_float),
        ("sphEta2", ctypes.c_float),
        ("sphWallNoSlip", ctypes.c_uint32),
        ("sphLaminarNu", ctypes.c_float),
        ("sphPeriodZ", ctypes.c_float),
        ("sphPeriodX", ctypes.c_float),
        ("sphPeriodY", ctypes.c_float),
    ]

    @classmethod
    def defaults(cls, num_particles: int, grid_size: tuple[int, int, int],
                 particle_radius: float = 1.0 / 64.0) -> SimParams:
        """The values the sample's ParticleSystem constructor sets."""
        p = cls()
        p.gridSize = Uint3(*grid_size)
        p.numCells = grid_size[0] * grid_size[1] * grid_size[2]
        p.numBodies = num_particles
        p.particleRadius = particle_radius
        p.colliderPos = Float3(-1.2, -0.8, 0.8)
        p.colliderRadius = 0.2
        p.worldOrigin = Float3(-1.0, -1.0, -1.0)
        cell = np.float32(particle_radius) * np.float32(2.0)  # cell size = one diameter
        p.cellSize = Float3(cell, cell, cell)
        p.spring = 0.5
        p.damping = 0.02
        p.shear = 0.1
        p.attraction = 0.0
        p.boundaryDamping = -0.5
        p.gravity = Float3(0.0, -0.0003, 0.0)
        p.globalDamping = 1.0
        return p

    def copy(self) -> SimParams:
        other = SimParams()
        ctypes.memmove(ctypes.byref(other), ctypes.byref(self), ctypes.sizeof(self))
        return other

    def to_bytes(self) -> bytes:
        return ctypes.string_at(ctypes.addressof(self), ctypes.sizeof(self))

    def layout(self) -> list[int]:
        """sizeof, then each field's offset: what the probes report."""
        return [ctypes.sizeof(SimParams)] + [getattr(SimParams, name).offset
                                              for name, _ in SimParams._fields_]

    def __repr__(self) -> str:
        parts = []
        for name, ftype in self._fields_:
            value = getattr(self, name)
            if ftype in (Float3, Uint3):
                value = tuple(value.as_array().tolist())
            parts.append(f"{name}={value!r}")
        return "SimParams(" + ", ".join(parts) + ")"


def params_bytes(params: SimParams) -> np.ndarray:
    return np.frombuffer(params.to_bytes(), dtype=np.uint8).copy()


def params_from_bytes(data: np.ndarray) -> SimParams:
    p = SimParams()  # zeros: a field added since the checkpoint reads 0, its "off" value
    raw = np.ascontiguousarray(data, dtype=np.uint8).tobytes()
    # checkpoints written before the periods (sphPeriodZ, then sphPeriodX and sphPeriodY)
    sizes = (ctypes.sizeof(SimParams), SimParams.sphPeriodX.offset, SimParams.sphPeriodZ.offset)
    if len(raw) not in sizes:
        raise ValueError(f"checkpoint SimParams has {len(raw)} bytes; this build reads "
                         f"{sizes[0]} (or {sizes[1]}, written before sphPeriodX, or "
                         f"{sizes[2]}, before sphPeriodZ)")
    ctypes.memmove(ctypes.addressof(p), raw, len(raw))
    return p
