"""Where drawing happens: a glfw window, or an off-screen OSMesa or EGL context.

PyOpenGL binds itself to one window-system platform (GLX, EGL or OSMesa) when
``OpenGL.GL`` is first imported, reading ``PYOPENGL_PLATFORM``. The choice is
therefore made here, before any OpenGL import:

- off screen, ``auto`` takes EGL where an NVIDIA GPU with its EGL driver is
  present (the GPU renders, and CUDA can share its buffers) and OSMesa
  (Mesa's software renderer) everywhere else; ``PARTICLES_GL=osmesa|egl``
  or the ``platform`` argument forces one;
- a window uses glfw with GLX on X11 (EGL on a Wayland-only session).

Both off-screen contexts draw into a framebuffer object of their own, so the
pixels read back do not depend on what the platform's default surface offers.
"""
from __future__ import annotations

import ctypes
import os
import sys

import numpy as np

PLATFORM_ENV = "PARTICLES_GL"
OFFSCREEN_PLATFORMS = ("auto", "osmesa", "egl")
MAX_SIZE = 16384  # larger than any GL implementation here renders into


def nvidia_egl_available() -> bool:
    """An NVIDIA driver with its EGL vendor library, so EGL renders on the GPU."""
    if not (os.path.exists("/dev/nvidiactl") or os.path.exists("/proc/driver/nvidia/version")):
        return False
    try:
        ctypes.CDLL("libEGL_nvidia.so.0")
    except OSError:
        return False
    return True


def choose_offscreen_platform(requested: str | None = None) -> str:
    """'osmesa' or 'egl' for ``requested`` ('auto', 'osmesa', 'egl'; default $PARTICLES_GL)."""
    source = "platform"
    if requested is None:
        requested, source = os.environ.get(PLATFORM_ENV) or "auto", PLATFORM_ENV
    if requested not in OFFSCREEN_PLATFORMS:
        raise ValueError(f"{source} must be one of {OFFSCREEN_PLATFORMS}; got {requested!r}")
    if requested == "auto":
        return "egl" if nvidia_egl_available() else "osmesa"
    return requested


def window_platform() -> str:
    """PyOpenGL's platform for a glfw window: GLX on X11, EGL on Wayland alone."""
    if os.environ.get("WAYLAND_DISPLAY") and not os.environ.get("DISPLAY"):
        return "egl"
    return "glx"


def active_platform() -> str | None:
    """The platform PyOpenGL has bound itself to, or None before OpenGL.GL is imported."""
    module = sys.modules.get("OpenGL.platform")
    platform = getattr(module, "PLATFORM", None) if module else None
    if platform is None:
        return None
    name = type(platform).__name__.lower()  # e.g. OSMesaPlatform, EGLPlatform, GLXPlatform
    for known in ("osmesa", "egl", "glx"):
        if name.startswith(known):
            return known
    return name


def select_platform(platform: str) -> None:
    """Make PyOpenGL use ``platform`` ('osmesa', 'egl' or 'glx'); call before importing OpenGL.GL."""
    current = active_platform()
    if current is not None:
        if current != platform:
            raise RuntimeError(
                f"OpenGL is already bound to the {current!r} platform in this process; {platform!r} "
                f"was asked for. Choose the platform before anything imports OpenGL.GL "
                f"(set {PLATFORM_ENV} or PYOPENGL_PLATFORM, or draw in a separate process)")
        return
    os.environ["PYOPENGL_PLATFORM"] = platform


def check_size(width, height) -> tuple[int, int]:
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise TypeError(f"image {name} must be an integer, got {type(value).__name__} {value!r}")
        if not 1 <= value <= MAX_SIZE:
            raise ValueError(f"image {name} must be in [1, {MAX_SIZE}], got {value}")
    return int(width), int(height)


class OffscreenContext:
    """An OpenGL compatibility context (3.3 or later) drawing into a width x height image.

    Use as a context manager or call ``close()``. ``read_pixels()`` returns
    the image as (height, width, 3) uint8, top row first, like a PNG.
    """

    def __init__(self, width: int, height: int, platform: str | None = None):
        self.width, self.height = check_size(width, height)
        self.platform = choose_offscreen_platform(platform)
        select_platform(self.platform)
        self._closed = False
        if self.platform == "osmesa":
            self._create_osmesa()
        else:
            self._create_egl()
        self._create_framebuffer()

    # -- platforms -------------------------------------------------------------
    def _create_osmesa(self) -> None:
        from OpenGL import GL, arrays, osmesa
        attribs = arrays.GLintArray.asArray([
            osmesa.OSMESA_FORMAT, osmesa.OSMESA_RGBA,
            osmesa.OSMESA_DEPTH_BITS, 24,
            osmesa.OSMESA_PROFILE, osmesa.OSMESA_COMPAT_PROFILE,
            osmesa.OSMESA_CONTEXT_MAJOR_VERSION, 3,
            osmesa.OSMESA_CONTEXT_MINOR_VERSION, 3,
            0])
        self._osmesa_context = osmesa.OSMesaCreateContextAttribs(attribs, None)
        if not self._osmesa_context:
            raise RuntimeError("OSMesa could not create an OpenGL 3.3 compatibility context "
                               "(is libosmesa6 installed, and Mesa 17 or later?)")
        # OSMesa needs a colour buffer of its own even though we draw into an FBO
        self._osmesa_buffer = arrays.GLubyteArray.zeros((self.height, self.width, 4))
        if not osmesa.OSMesaMakeCurrent(self._osmesa_context, self._osmesa_buffer,
                                        GL.GL_UNSIGNED_BYTE, self.width, self.height):
            raise RuntimeError("OSMesaMakeCurrent failed")

    def _create_egl(self) -> None:
        from OpenGL import EGL
        display = self._egl_device_display() or EGL.eglGetDisplay(EGL.EGL_DEFAULT_DISPLAY)
        major, minor = EGL.EGLint(), EGL.EGLint()
        if not display or not EGL.eglInitialize(display, ctypes.pointer(major), ctypes.pointer(minor)):
            raise RuntimeError("EGL could not open a display (no EGL device; is the GPU's EGL "
                               "driver installed? PARTICLES_GL=osmesa draws in software)")
        self._egl_display = display
        if not EGL.eglBindAPI(EGL.EGL_OPENGL_API):
            raise RuntimeError("this EGL cannot create desktop OpenGL contexts")
        config_attribs = (EGL.EGLint * 13)(
            EGL.EGL_RED_SIZE, 8, EGL.EGL_GREEN_SIZE, 8, EGL.EGL_BLUE_SIZE, 8,
            EGL.EGL_DEPTH_SIZE, 24, EGL.EGL_RENDERABLE_TYPE, EGL.EGL_OPENGL_BIT,
            EGL.EGL_SURFACE_TYPE, EGL.EGL_PBUFFER_BIT, EGL.EGL_NONE)
        config = EGL.EGLConfig()
        count = EGL.EGLint()
        if not EGL.eglChooseConfig(display, config_attribs, ctypes.pointer(config), 1,
                                   ctypes.pointer(count)) or count.value < 1:
            raise RuntimeError("EGL has no RGB8 + depth24 pbuffer config for desktop OpenGL")
        context_attribs = (EGL.EGLint * 7)(
            EGL.EGL_CONTEXT_MAJOR_VERSION, 3, EGL.EGL_CONTEXT_MINOR_VERSION, 3,
            EGL.EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL.EGL_CONTEXT_OPENGL_COMPATIBILITY_PROFILE_BIT,
            EGL.EGL_NONE)
        self._egl_context = EGL.eglCreateContext(display, config, EGL.EGL_NO_CONTEXT,
                                                 context_attribs)
        if not self._egl_context:
            raise RuntimeError("EGL could not create an OpenGL 3.3 compatibility context")
        # a 1x1 pbuffer only to make the context current; drawing goes to our FBO
        surface_attribs = (EGL.EGLint * 5)(EGL.EGL_WIDTH, 1, EGL.EGL_HEIGHT, 1, EGL.EGL_NONE)
        self._egl_surface = EGL.eglCreatePbufferSurface(display, config, surface_attribs)
        if not self._egl_surface or not EGL.eglMakeCurrent(display, self._egl_surface,
                                                           self._egl_surface, self._egl_context):
            raise RuntimeError("EGL could not make the off-screen context current")

    @staticmethod
    def _egl_device_display():
        """A display on an EGL device, preferring the GPU that CUDA calls device 0."""
        from OpenGL import EGL
        try:
            from OpenGL.raw.EGL.EXT.device_base import (eglQueryDeviceAttribEXT,
                                                        eglQueryDevicesEXT,
                                                        eglQueryDeviceStringEXT)
            from OpenGL.raw.EGL.EXT.platform_base import eglGetPlatformDisplayEXT
            from OpenGL.raw.EGL.EXT.platform_device import EGL_PLATFORM_DEVICE_EXT
            from OpenGL.raw.EGL.NV.device_cuda import EGL_CUDA_DEVICE_NV
            devices = (EGL.EGLDeviceEXT * 16)()
            count = EGL.EGLint()
            if not eglQueryDevicesEXT(16, devices, ctypes.pointer(count)):
                return None
        except Exception:  # no device enumeration in this EGL: fall back to the default display
            return None

        def rank(device) -> int:
            extensions = eglQueryDeviceStringEXT(device, EGL.EGL_EXTENSIONS) or b""
            if b"EGL_NV_device_cuda" not in extensions:
                return 2  # Mesa's software device and others: last choice
            ordinal = (EGL.EGLAttrib * 1)()
            if eglQueryDeviceAttribEXT(device, EGL_CUDA_DEVICE_NV, ordinal) and ordinal[0] == 0:
                return 0
            return 1

        ordered = sorted(devices[:count.value], key=rank)
        for device in ordered:
            display = eglGetPlatformDisplayEXT(EGL_PLATFORM_DEVICE_EXT, device, None)
            if display:
                return display
        return None

    # -- framebuffer -------------------------------------------------------------
    def _create_framebuffer(self) -> None:
        from OpenGL import GL
        self._color_rb, self._depth_rb = GL.glGenRenderbuffers(2)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._color_rb)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_RGBA8, self.width, self.height)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._depth_rb)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT24, self.width, self.height)
        self._fbo = GL.glGenFramebuffers(1)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._fbo)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0,
                                     GL.GL_RENDERBUFFER, self._color_rb)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT,
                                     GL.GL_RENDERBUFFER, self._depth_rb)
        status = GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER)
        if status != GL.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError(f"off-screen framebuffer incomplete (status 0x{int(status):x})")
        GL.glViewport(0, 0, self.width, self.height)

    def describe(self) -> str:
        from OpenGL import GL
        renderer = GL.glGetString(GL.GL_RENDERER).decode(errors="replace")
        version = GL.glGetString(GL.GL_VERSION).decode(errors="replace")
        return f"{self.platform}: {renderer}, OpenGL {version}"

    def read_pixels(self) -> np.ndarray:
        """The framebuffer as (height, width, 3) uint8, top row first."""
        from OpenGL import GL
        GL.glFinish()
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
        data = GL.glReadPixels(0, 0, self.width, self.height, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
        image = np.frombuffer(data, dtype=np.uint8).reshape(self.height, self.width, 3)
        return np.ascontiguousarray(image[::-1])  # GL's rows start at the bottom

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        from OpenGL import GL
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
        GL.glDeleteFramebuffers(1, [self._fbo])
        GL.glDeleteRenderbuffers(2, [self._color_rb, self._depth_rb])
        if self.platform == "osmesa":
            from OpenGL import osmesa
            osmesa.OSMesaDestroyContext(self._osmesa_context)
        else:
            from OpenGL import EGL
            EGL.eglMakeCurrent(self._egl_display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE,
                               EGL.EGL_NO_CONTEXT)
            EGL.eglDestroySurface(self._egl_display, self._egl_surface)
            EGL.eglDestroyContext(self._egl_display, self._egl_context)
            EGL.eglTerminate(self._egl_display)

    def __enter__(self) -> "OffscreenContext":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class WindowContext:
    """A glfw window with an OpenGL compatibility context (the desktop program's)."""

    def __init__(self, width: int, height: int, title: str):
        self.width, self.height = check_size(width, height)
        select_platform(window_platform())
        import glfw
        self._glfw = glfw
        if not glfw.init():
            raise RuntimeError("glfw could not initialise: no display? (set DISPLAY, or run "
                               "under Xvfb; `particles snapshot` draws without one)")
        glfw.window_hint(glfw.DEPTH_BITS, 24)
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_COMPAT_PROFILE)
        self.window = glfw.create_window(self.width, self.height, title, None, None)
        if not self.window:
            glfw.terminate()
            raise RuntimeError("glfw could not open a window with an OpenGL 3.3 "
                               "compatibility context")
        glfw.make_context_current(self.window)
        glfw.swap_interval(0)  # as the sample: no v-sync, so fps measures the work

    def framebuffer_size(self) -> tuple[int, int]:
        return self._glfw.get_framebuffer_size(self.window)

    def read_pixels(self) -> np.ndarray:
        """The back buffer as (height, width, 3) uint8, top row first."""
        from OpenGL import GL
        width, height = self.framebuffer_size()
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
        data = GL.glReadPixels(0, 0, width, height, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
        return np.ascontiguousarray(np.frombuffer(data, np.uint8).reshape(height, width, 3)[::-1])

    def close(self) -> None:
        if self.window is not None:
            self._glfw.destroy_window(self.window)
            self.window = None
            self._glfw.terminate()
