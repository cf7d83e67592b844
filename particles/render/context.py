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

from ..deps import MissingDependency, missing_library_message, require_library, require_modules

PLATFORM_ENV = "PARTICLES_GL"
OFFSCREEN_PLATFORMS = ("auto", "osmesa", "egl")
MAX_SIZE = 16384  # larger than any GL implementation here renders into


EGL_VENDOR_DIRS = ("/etc/glvnd/egl_vendor.d", "/usr/share/glvnd/egl_vendor.d",
                   "/usr/local/share/glvnd/egl_vendor.d")  # libglvnd's default search
UNSEARCHED_EGL_VENDOR_DIRS = ("/usr/local/nvidia/share/glvnd/egl_vendor.d",)


def nvidia_egl_status() -> tuple[bool, str]:
    """(usable, reason): whether EGL can render on an NVIDIA GPU here, and why not."""
    if not (os.path.exists("/dev/nvidiactl") or os.path.exists("/proc/driver/nvidia/version")):
        return False, "no NVIDIA driver (/dev/nvidiactl)"
    try:
        ctypes.CDLL("libEGL_nvidia.so.0")
    except OSError:
        return False, ("no libEGL_nvidia.so.0: the driver's EGL library is missing (in a "
                       "container, NVIDIA_DRIVER_CAPABILITIES must include graphics)")
    if os.environ.get("__EGL_VENDOR_LIBRARY_FILENAMES") or \
            os.environ.get("__EGL_VENDOR_LIBRARY_DIRS"):
        return True, "EGL vendor set by environment"
    # libglvnd's libEGL finds vendors through these JSON files
    for folder in EGL_VENDOR_DIRS:
        if os.path.isdir(folder) and any("nvidia" in name.lower() for name in os.listdir(folder)):
            return True, f"NVIDIA EGL vendor file in {folder}"
    for folder in UNSEARCHED_EGL_VENDOR_DIRS:  # where some GPU containers put the driver's file
        path = os.path.join(folder, "10_nvidia.json")
        if os.path.exists(path):
            return False, (f"glvnd does not look in {folder}: export "
                           f"__EGL_VENDOR_LIBRARY_FILENAMES={path}")
    return False, ("libEGL_nvidia.so.0 is present but glvnd has no vendor file for it: write "
                   '{"file_format_version": "1.0.0", "ICD": {"library_path": '
                   '"libEGL_nvidia.so.0"}} to /usr/share/glvnd/egl_vendor.d/10_nvidia.json')


def nvidia_egl_available() -> bool:
    """An NVIDIA driver with its EGL vendor library, so EGL renders on the GPU."""
    return nvidia_egl_status()[0]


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
    """Make PyOpenGL use ``platform`` ('osmesa', 'egl' or 'glx'); call before importing
    OpenGL.GL."""
    current = active_platform()
    if current is not None:
        if current != platform:
            raise RuntimeError(
                f"OpenGL is already bound to the {current!r} platform in this process; "
                f"{platform!r} was asked for. "
                f"Choose the platform before anything imports OpenGL.GL "
                f"(set {PLATFORM_ENV} or PYOPENGL_PLATFORM, or draw in a separate process)")
        return
    os.environ["PYOPENGL_PLATFORM"] = platform


def require_offscreen(platform: str) -> None:
    """MissingDependency (one line: what to install) unless ``platform`` can draw here."""
    require_modules("OpenGL")
    if platform == "osmesa":
        require_library("osmesa", "on an NVIDIA GPU, --gl egl")
    else:
        require_library("egl", "draw with Mesa: --gl osmesa")


def require_window() -> None:
    """MissingDependency unless glfw, PyOpenGL and (for GLX) libGL are here."""
    require_modules("glfw", "OpenGL")
    if window_platform() == "glx":
        require_library("gl")
    else:
        require_library("egl")


def check_size(width, height) -> tuple[int, int]:
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise TypeError(f"image {name} must be an integer, "
                            f"got {type(value).__name__} {value!r}")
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
        require_offscreen(self.platform)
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
        from OpenGL.error import NullFunctionError
        try:
            self._osmesa_context = osmesa.OSMesaCreateContextAttribs(attribs, None)
        except NullFunctionError:  # PyOpenGL bound to a GL without OSMesa's entry points
            raise MissingDependency(missing_library_message("osmesa")) from None
        if not self._osmesa_context:
            raise RuntimeError("OSMesa could not create an OpenGL 3.3 compatibility context "
                               "(is libosmesa6 installed, and Mesa 17 or later?)")
        # OSMesa needs a colour buffer of its own even though we draw into an FBO
        self._osmesa_buffer = arrays.GLubyteArray.zeros((self.height, self.width, 4))
        if not osmesa.OSMesaMakeCurrent(self._osmesa_context, self._osmesa_buffer,
                                        GL.GL_UNSIGNED_BYTE, self.width, self.height):
            raise RuntimeError("OSMesaMakeCurrent failed")

    def _create_egl(self) -> None:
        # Raw ctypes on libEGL: PyOpenGL's EGL extension wrappers query the default
        # display first, which fails on a machine without a window system.
        egl = _Egl()
        display = egl.device_display() or egl.lib.eglGetDisplay(None)
        major, minor = ctypes.c_int(), ctypes.c_int()
        if not display or not egl.lib.eglInitialize(display, ctypes.byref(major),
                                                    ctypes.byref(minor)):
            raise RuntimeError("EGL could not open a display (no EGL device; is the GPU's EGL "
                               "driver installed? PARTICLES_GL=osmesa draws in software)")
        self._egl, self._egl_display = egl, display
        if not egl.lib.eglBindAPI(_Egl.OPENGL_API):
            raise RuntimeError("this EGL cannot create desktop OpenGL contexts")
        config_attribs = _Egl.attribs(
            _Egl.RED_SIZE, 8, _Egl.GREEN_SIZE, 8, _Egl.BLUE_SIZE, 8, _Egl.DEPTH_SIZE, 24,
            _Egl.RENDERABLE_TYPE, _Egl.OPENGL_BIT, _Egl.SURFACE_TYPE, _Egl.PBUFFER_BIT)
        config, count = ctypes.c_void_p(), ctypes.c_int()
        if not egl.lib.eglChooseConfig(display, config_attribs, ctypes.byref(config), 1,
                                       ctypes.byref(count)) or count.value < 1:
            raise RuntimeError("EGL has no RGB8 + depth24 pbuffer config for desktop OpenGL")
        context_attribs = _Egl.attribs(
            _Egl.CONTEXT_MAJOR_VERSION, 3, _Egl.CONTEXT_MINOR_VERSION, 3,
            _Egl.CONTEXT_OPENGL_PROFILE_MASK, _Egl.CONTEXT_OPENGL_COMPATIBILITY_PROFILE_BIT)
        self._egl_context = egl.lib.eglCreateContext(display, config, None, context_attribs)
        if not self._egl_context:
            raise RuntimeError("EGL could not create an OpenGL 3.3 compatibility context")
        # a 1x1 pbuffer only to make the context current; drawing goes to our FBO
        surface_attribs = _Egl.attribs(_Egl.WIDTH, 1, _Egl.HEIGHT, 1)
        self._egl_surface = egl.lib.eglCreatePbufferSurface(display, config, surface_attribs)
        if not self._egl_surface or not egl.lib.eglMakeCurrent(
                display, self._egl_surface, self._egl_surface, self._egl_context):
            raise RuntimeError("EGL could not make the off-screen context current")

    # -- framebuffer -------------------------------------------------------------
    def _create_framebuffer(self) -> None:
        from OpenGL import GL
        self._color_rb, self._depth_rb = GL.glGenRenderbuffers(2)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._color_rb)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_RGBA8, self.width, self.height)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._depth_rb)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT24, self.width,
                                 self.height)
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
            lib = self._egl.lib
            lib.eglMakeCurrent(self._egl_display, None, None, None)
            lib.eglDestroySurface(self._egl_display, self._egl_surface)
            lib.eglDestroyContext(self._egl_display, self._egl_context)
            lib.eglTerminate(self._egl_display)

    def __enter__(self) -> OffscreenContext:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Egl:
    """The few EGL 1.5 calls an off-screen context needs, through ctypes."""
    # enums of egl.h / eglext.h
    NONE = 0x3038
    EXTENSIONS = 0x3055
    RED_SIZE, GREEN_SIZE, BLUE_SIZE, DEPTH_SIZE = 0x3024, 0x3023, 0x3022, 0x3025
    SURFACE_TYPE, PBUFFER_BIT = 0x3033, 0x0001
    RENDERABLE_TYPE, OPENGL_BIT = 0x3040, 0x0008
    OPENGL_API = 0x30A2
    WIDTH, HEIGHT = 0x3057, 0x3056
    CONTEXT_MAJOR_VERSION, CONTEXT_MINOR_VERSION = 0x3098, 0x30FB
    CONTEXT_OPENGL_PROFILE_MASK, CONTEXT_OPENGL_COMPATIBILITY_PROFILE_BIT = 0x30FD, 0x0002
    PLATFORM_DEVICE_EXT = 0x313F
    CUDA_DEVICE_NV = 0x323A

    def __init__(self):
        lib = ctypes.CDLL(require_library("egl", "draw with Mesa: --gl osmesa"))
        vp, i32 = ctypes.c_void_p, ctypes.c_int
        for name, restype, argtypes in (
                ("eglGetProcAddress", vp, [ctypes.c_char_p]),
                ("eglGetDisplay", vp, [vp]),
                ("eglInitialize", ctypes.c_uint, [vp, ctypes.POINTER(i32), ctypes.POINTER(i32)]),
                ("eglBindAPI", ctypes.c_uint, [ctypes.c_uint]),
                ("eglChooseConfig", ctypes.c_uint, [vp, ctypes.POINTER(i32), ctypes.POINTER(vp),
                                                    i32, ctypes.POINTER(i32)]),
                ("eglCreateContext", vp, [vp, vp, vp, ctypes.POINTER(i32)]),
                ("eglCreatePbufferSurface", vp, [vp, vp, ctypes.POINTER(i32)]),
                ("eglMakeCurrent", ctypes.c_uint, [vp, vp, vp, vp]),
                ("eglDestroySurface", ctypes.c_uint, [vp, vp]),
                ("eglDestroyContext", ctypes.c_uint, [vp, vp]),
                ("eglTerminate", ctypes.c_uint, [vp])):
            function = getattr(lib, name)
            function.restype, function.argtypes = restype, argtypes
        self.lib = lib

    @classmethod
    def attribs(cls, *pairs: int):
        return (ctypes.c_int * (len(pairs) + 1))(*pairs, cls.NONE)

    def _extension(self, name: str, restype, *argtypes):
        address = self.lib.eglGetProcAddress(name.encode())
        return ctypes.CFUNCTYPE(restype, *argtypes)(address) if address else None

    def device_display(self):
        """A display on an EGL device, preferring the GPU that CUDA calls device 0."""
        vp = ctypes.c_void_p
        query_devices = self._extension("eglQueryDevicesEXT", ctypes.c_uint, ctypes.c_int,
                                        ctypes.POINTER(vp), ctypes.POINTER(ctypes.c_int))
        query_string = self._extension("eglQueryDeviceStringEXT", ctypes.c_char_p, vp,
                                       ctypes.c_int)
        query_attrib = self._extension("eglQueryDeviceAttribEXT", ctypes.c_uint, vp,
                                       ctypes.c_int, ctypes.POINTER(ctypes.c_ssize_t))
        platform_display = self._extension("eglGetPlatformDisplayEXT", vp, ctypes.c_uint, vp,
                                           ctypes.POINTER(ctypes.c_int))
        if not (query_devices and query_string and platform_display):
            return None
        devices, count = (vp * 16)(), ctypes.c_int()
        if not query_devices(16, devices, ctypes.byref(count)):
            return None

        def rank(device) -> int:
            if b"EGL_NV_device_cuda" not in (query_string(device, self.EXTENSIONS) or b""):
                return 2  # Mesa's software device and others: last choice
            ordinal = ctypes.c_ssize_t(-1)
            if query_attrib and query_attrib(device, self.CUDA_DEVICE_NV, ctypes.byref(ordinal)) \
                    and ordinal.value == 0:
                return 0
            return 1

        for device in sorted(devices[:count.value], key=rank):
            display = platform_display(self.PLATFORM_DEVICE_EXT, device, None)
            if display:
                return display
        return None


class WindowContext:
    """A glfw window with an OpenGL compatibility context (the desktop program's)."""

    def __init__(self, width: int, height: int, title: str):
        self.width, self.height = check_size(width, height)
        require_window()
        select_platform(window_platform())
        try:
            import glfw
        except ImportError as exc:  # the package is there (require_window) but its library not
            raise MissingDependency(f"glfw's library did not load ({exc}): reinstall the glfw "
                                    f"wheel (python3 -m pip install --force-reinstall glfw), "
                                    f"which bundles it, or sudo apt-get install libglfw3") \
                from None
        self._glfw = glfw
        glfw.ERROR_REPORTING = "ignore"  # failures become our own one-line errors below
        if not glfw.init():
            raise RuntimeError(f"glfw could not initialise ({self._last_error()}); set DISPLAY "
                               f"or run under Xvfb; `particles snapshot` draws without a display")
        glfw.window_hint(glfw.DEPTH_BITS, 24)
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_COMPAT_PROFILE)
        self.window = glfw.create_window(self.width, self.height, title, None, None)
        if not self.window:
            reason = self._last_error()
            glfw.terminate()
            raise RuntimeError(f"glfw could not open a window with an OpenGL 3.3 "
                               f"compatibility context ({reason})")
        glfw.make_context_current(self.window)
        glfw.swap_interval(0)  # as the sample: no v-sync, so fps measures the work

    def _last_error(self) -> str:
        code, description = self._glfw.get_error()
        if not code:
            return "no reason given"
        return description.decode(errors="replace") if isinstance(description, bytes) \
            else str(description)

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
