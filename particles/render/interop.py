"""The position buffer shared by OpenGL and CUDA, as the sample's particleSystem_cuda.cu does.

On the GPU the renderer's position VBO is registered with CUDA once; around
each ``update()`` it is mapped, wrapped as a cupy (N, 4) float32 array that
the ParticleSystem steps in place (``bind_position_buffer``), and unmapped
before drawing: no copy at all. Everywhere else positions are copied to the
buffer with glBufferSubData after the step.

cupy does not wrap the CUDA graphics-interop calls (cupy issue 5711), so the
driver API's cuGraphicsGLRegisterBuffer / cuGraphicsMapResources /
cuGraphicsResourceGetMappedPointer / cuGraphicsUnmapResources are called
through ctypes on libcuda, in the primary context that cupy's runtime uses.
"""
from __future__ import annotations

import ctypes
from contextlib import contextmanager

import numpy as np

INTEROP_CHOICES = ("auto", "on", "off")
CU_GRAPHICS_REGISTER_FLAGS_NONE = 0


def _libcuda():
    try:
        return ctypes.CDLL("libcuda.so.1")
    except OSError as exc:
        raise RuntimeError(f"CUDA-OpenGL interop needs the NVIDIA driver's libcuda.so.1: {exc}") \
            from None


def gl_is_nvidia() -> bool:
    """Whether the current OpenGL context runs on an NVIDIA GPU (which CUDA can share)."""
    from OpenGL import GL
    vendor = (GL.glGetString(GL.GL_VENDOR) or b"").decode(errors="replace")
    return "NVIDIA" in vendor.upper()


class CudaGLBuffer:
    """An OpenGL buffer object registered with CUDA; ``map()`` returns it as a cupy array."""

    def __init__(self, gl_buffer: int, shape: tuple[int, ...], dtype=np.float32):
        import cupy as cp
        self._cp = cp
        self._cu = _libcuda()
        self.shape, self.dtype = tuple(shape), np.dtype(dtype)
        self.nbytes = int(np.prod(self.shape)) * self.dtype.itemsize
        cp.cuda.runtime.memGetInfo()  # makes cupy's (primary) context current on this thread
        self._resource = ctypes.c_void_p()
        self._check(self._cu.cuGraphicsGLRegisterBuffer(
            ctypes.byref(self._resource), ctypes.c_uint(gl_buffer),
            ctypes.c_uint(CU_GRAPHICS_REGISTER_FLAGS_NONE)), "cuGraphicsGLRegisterBuffer")
        self._array = None
        self._address = None
        self.mapped_now = False

    def _check(self, status: int, call: str) -> None:
        if status != 0:
            name = ctypes.c_char_p()
            self._cu.cuGetErrorName(status, ctypes.byref(name))
            raise RuntimeError(f"{call} failed: {(name.value or b'?').decode()} ({status}); "
                               f"CUDA and the OpenGL context must be on the same NVIDIA GPU")

    def _stream(self) -> ctypes.c_void_p:
        return ctypes.c_void_p(self._cp.cuda.get_current_stream().ptr)

    def map(self):
        """Map for CUDA (ordered on cupy's current stream); the array is valid until ``unmap``."""
        self._check(self._cu.cuGraphicsMapResources(1, ctypes.byref(self._resource),
                                                    self._stream()), "cuGraphicsMapResources")
        self.mapped_now = True
        address, size = ctypes.c_uint64(), ctypes.c_size_t()
        self._check(self._cu.cuGraphicsResourceGetMappedPointer_v2(
            ctypes.byref(address), ctypes.byref(size), self._resource),
            "cuGraphicsResourceGetMappedPointer")
        if size.value < self.nbytes:
            raise RuntimeError(f"mapped OpenGL buffer has {size.value} bytes, {self.nbytes} needed")
        if address.value != self._address:  # wrap once; the address rarely moves between maps
            cp = self._cp
            memory = cp.cuda.UnownedMemory(address.value, size.value, owner=self)
            self._array = cp.ndarray(self.shape, self.dtype, cp.cuda.MemoryPointer(memory, 0))
            self._address = address.value
        return self._array

    def unmap(self) -> None:
        self._check(self._cu.cuGraphicsUnmapResources(1, ctypes.byref(self._resource),
                                                      self._stream()), "cuGraphicsUnmapResources")
        self.mapped_now = False

    def close(self) -> None:
        if self._resource:
            if self.mapped_now:
                self.unmap()
            self._check(self._cu.cuGraphicsUnregisterResource(self._resource),
                        "cuGraphicsUnregisterResource")
            self._resource = ctypes.c_void_p()


def check_interop(choice: str) -> str:
    if not isinstance(choice, str) or choice not in INTEROP_CHOICES:
        raise ValueError(f"interop must be one of {INTEROP_CHOICES}; got {choice!r}")
    return choice


class PositionLink:
    """Gets a model's positions into a ParticleRenderer's buffer, each frame.

    ``mode`` is "interop" (cuda backend and an NVIDIA OpenGL context: the
    system steps inside the mapped buffer) or "copy" (glBufferSubData of a
    host copy; the NumPy backend's way). Wrap everything that touches the
    positions (update, reset, add_sphere, dumps) in ``with link.simulation():``
    and draw outside it.
    """

    def __init__(self, system, particle_renderer, interop: str = "auto", fit=None):
        check_interop(interop)
        self.system = system
        self.renderer = particle_renderer
        self.fit = fit
        shareable = system.supports_interop and (fit is None or fit.identity)
        possible = shareable and system.backend_name == "cuda" and gl_is_nvidia()
        if interop == "on" and not possible:
            why = ("the positions are drawn through a host copy (a scene fitted into the "
                   "view)" if not shareable
                   else "the backend is numpy" if system.backend_name != "cuda"
                   else "the OpenGL context is not on an NVIDIA GPU")
            raise RuntimeError(f"interop 'on' is not possible here: {why}")
        self.mode = "interop" if possible and interop != "off" else "copy"
        self._buffer = None
        if self.mode == "interop":
            self._buffer = CudaGLBuffer(particle_renderer.position_vbo,
                                        (system.num_particles, 4), np.float32)
            self._bound_array = None
        else:
            particle_renderer.upload_positions(self._positions())

    @contextmanager
    def simulation(self):
        """Positions are the system's to change inside; the renderer's to draw after."""
        if self.mode == "interop":
            array = self._buffer.map()
            try:
                if self._bound_array is None:
                    self.system.bind_position_buffer(array)  # first time: positions move in
                elif array is not self._bound_array:
                    self.system.bind_position_buffer(array, copy=False)  # same storage, new address
                self._bound_array = array
                yield
            finally:
                self._buffer.unmap()
        else:
            yield
            self.renderer.upload_positions(self._positions())

    def _positions(self) -> np.ndarray:
        pos = self.system.positions()
        return pos if self.fit is None else self.fit.apply(pos)

    def close(self) -> None:
        if self._buffer is not None:
            self._buffer.close()
            self._buffer = None
