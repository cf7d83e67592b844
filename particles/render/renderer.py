"""ParticleRenderer (the sample's render_particles.cpp) and SceneRenderer (its display()).

``ParticleRenderer`` owns the two vertex buffers the sample's ParticleSystem
creates, positions and colours (float4 each), and draws them as one-pixel
points or as point sprites shaded like spheres. ``SceneRenderer`` draws a whole
frame: clear, the white wire cube of side 2 (or the scene's own box: an SPH
tank), the red collider sphere, then the particles. The position buffer is what
the CUDA interop shares (``position_vbo``); the NumPy backend fills it with
``upload_positions``.

Import this module only after choosing a platform (``context``): it imports
OpenGL.GL.
"""
from __future__ import annotations

import ctypes
import math

import numpy as np
from OpenGL import GL

from . import shaders
from .camera import FOV_DEGREES, point_scale, scale, translation
from .looks import LOOKS, Look, check_mode, get_look, particle_colors

CUBE_COLOR = (1.0, 1.0, 1.0, 1.0)
COLLIDER_COLOR = (1.0, 0.0, 0.0, 1.0)
SPHERE_SLICES, SPHERE_STACKS = 20, 10  # glutSolidSphere(r, 20, 10)


def wire_cube_lines(side: float = 2.0) -> np.ndarray:
    """glutWireCube(side): the 12 edges as 24 line vertices, (24, 3) float32."""
    h = side / 2.0
    return wire_box_lines((-h, -h, -h), (h, h, h))


def wire_box_lines(lo, hi) -> np.ndarray:
    """The 12 edges of the box [lo, hi] as 24 line vertices, (24, 3) float32 (a flat box,
    lo = hi on one axis, draws its rectangle twice)."""
    corners = np.array([(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])], dtype=np.float32)
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8)
             if bin(a ^ b).count("1") == 1]  # corners that differ in one coordinate
    return corners[np.array(edges).reshape(-1)]


def solid_sphere_triangles(slices: int = SPHERE_SLICES, stacks: int = SPHERE_STACKS) -> np.ndarray:
    """A unit sphere as glutSolidSphere tessellates it, (k, 3) float32 triangle vertices."""
    def point(i, j):
        theta = math.pi * i / stacks  # from the +z pole
        phi = 2.0 * math.pi * j / slices
        return (math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta))
    triangles = []
    for i in range(stacks):
        for j in range(slices):
            a, b = point(i, j), point(i, j + 1)
            c, d = point(i + 1, j), point(i + 1, j + 1)
            triangles += [a, c, b, b, c, d]
    return np.array(triangles, dtype=np.float32)


def _uniform_matrix(program: int, name: str, matrix: np.ndarray) -> None:
    # numpy matrices act on column vectors; GL wants them transposed (column-major)
    GL.glUniformMatrix4fv(GL.glGetUniformLocation(program, name), 1, GL.GL_TRUE,
                          np.ascontiguousarray(matrix, dtype=np.float32))


def _enable_point_sprites() -> None:
    """Programmable point size; in a compatibility context also GL_POINT_SPRITE for
    gl_PointCoord."""
    GL.glEnable(GL.GL_PROGRAM_POINT_SIZE)
    try:
        GL.glEnable(GL.GL_POINT_SPRITE)
    except GL.GLError:  # a core context: sprites are always on
        pass


class ParticleRenderer:
    """The particles' two vertex buffers and the two display modes of the sample."""

    def __init__(self, num_particles: int, particle_radius: float, look: Look = LOOKS["sample"]):
        self.num_particles = int(num_particles)
        self.particle_radius = float(particle_radius)
        self.window_height = 480
        self.fov = FOV_DEGREES
        self._programs = {
            "spheres": shaders.compile_program(shaders.PARTICLE_VERTEX, shaders.SPHERE_FRAGMENT,
                                               "sphere sprites"),
            "points": shaders.compile_program(shaders.POINT_VERTEX, shaders.POINT_FRAGMENT,
                                              "points"),
        }
        nbytes = self.num_particles * 16
        self.position_vbo, self.color_vbo = (int(b) for b in GL.glGenBuffers(2))
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.position_vbo)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, nbytes, None, GL.GL_DYNAMIC_DRAW)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.color_vbo)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, nbytes, None, GL.GL_STATIC_DRAW)
        self.set_look(look)

        self._vao = GL.glGenVertexArrays(1)
        GL.glBindVertexArray(self._vao)
        for location, vbo in ((0, self.position_vbo), (1, self.color_vbo)):
            GL.glBindBuffer(GL.GL_ARRAY_BUFFER, vbo)
            GL.glEnableVertexAttribArray(location)
            GL.glVertexAttribPointer(location, 4, GL.GL_FLOAT, GL.GL_FALSE, 0, ctypes.c_void_p(0))
        GL.glBindVertexArray(0)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)

    @property
    def position_nbytes(self) -> int:
        return self.num_particles * 16

    def set_look(self, look: Look) -> None:
        """Fill the colour buffer (as the sample's ParticleSystem does once at start)."""
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.color_vbo)
        GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, self.num_particles * 16,
                           particle_colors(self.num_particles, look))
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)

    def set_colors(self, colors: np.ndarray) -> None:
        """Replace the colour buffer with (N, 4) float32 colours (colour by a field)."""
        self._write_per_particle(self.color_vbo, "colors", colors)

    def set_window_size(self, width: int, height: int) -> None:
        self.window_height = int(height)

    def set_fov(self, degrees: float) -> None:
        self.fov = float(degrees)

    def set_particle_radius(self, radius: float) -> None:
        self.particle_radius = float(radius)

    @property
    def point_scale(self) -> float:
        return point_scale(self.window_height, self.fov)

    def upload_positions(self, positions: np.ndarray) -> None:
        """Copy (N, 4) float32 host positions into the position buffer (glBufferSubData)."""
        self._write_per_particle(self.position_vbo, "positions", positions)

    def _write_per_particle(self, vbo: int, name: str, values: np.ndarray) -> None:
        """Replace a buffer of one float4 per particle with (N, 4) host values."""
        values = np.ascontiguousarray(values, dtype=np.float32)
        if values.shape != (self.num_particles, 4):
            raise ValueError(f"{name} must have shape ({self.num_particles}, 4), "
                             f"got {values.shape}")
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, vbo)
        GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, values.nbytes, values)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)

    def display(self, mode: str, modelview: np.ndarray, projection: np.ndarray) -> None:
        program = self._programs[check_mode(mode)]
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthMask(GL.GL_TRUE)
        _enable_point_sprites()
        GL.glUseProgram(program)
        _uniform_matrix(program, "modelview", modelview)
        _uniform_matrix(program, "projection", projection)
        if mode == "spheres":
            GL.glUniform1f(GL.glGetUniformLocation(program, "pointScale"), self.point_scale)
            GL.glUniform1f(GL.glGetUniformLocation(program, "pointRadius"), self.particle_radius)
        GL.glBindVertexArray(self._vao)
        GL.glDrawArrays(GL.GL_POINTS, 0, self.num_particles)
        GL.glBindVertexArray(0)
        GL.glUseProgram(0)

    def delete(self) -> None:
        GL.glDeleteVertexArrays(1, [self._vao])
        GL.glDeleteBuffers(2, [self.position_vbo, self.color_vbo])
        for program in self._programs.values():
            GL.glDeleteProgram(program)


class _Mesh:
    """A static vertex buffer of vec3 positions drawn with the flat program."""

    def __init__(self, vertices: np.ndarray, primitive: int):
        self.count = len(vertices)
        self.primitive = primitive
        self.vao = GL.glGenVertexArrays(1)
        self.vbo = GL.glGenBuffers(1)
        GL.glBindVertexArray(self.vao)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.vbo)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, vertices.nbytes, vertices, GL.GL_STATIC_DRAW)
        GL.glEnableVertexAttribArray(0)
        GL.glVertexAttribPointer(0, 3, GL.GL_FLOAT, GL.GL_FALSE, 0, ctypes.c_void_p(0))
        GL.glBindVertexArray(0)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)

    def draw(self) -> None:
        GL.glBindVertexArray(self.vao)
        GL.glDrawArrays(self.primitive, 0, self.count)
        GL.glBindVertexArray(0)

    def delete(self) -> None:
        GL.glDeleteVertexArrays(1, [self.vao])
        GL.glDeleteBuffers(1, [self.vbo])


class SceneRenderer:
    """One frame as the sample's display(): clear, wire cube, collider, particles.

    ``box``: (lo, hi) corners of the wire box in view coordinates (``ViewFit.box``: the
    scene's domain or tank); None is the sample's cube of side 2."""

    def __init__(self, num_particles: int, particle_radius: float, look: str = "sample",
                 box=None):
        self.look = get_look(look)
        self.particles = ParticleRenderer(num_particles, particle_radius, self.look)
        self._flat = shaders.compile_program(shaders.FLAT_VERTEX, shaders.FLAT_FRAGMENT, "flat")
        self._cube = _Mesh(wire_cube_lines(2.0) if box is None else wire_box_lines(*box),
                           GL.GL_LINES)
        self._sphere = _Mesh(solid_sphere_triangles(), GL.GL_TRIANGLES)
        self.width, self.height = 640, 480

    def set_look(self, look: str) -> None:
        self.look = get_look(look)
        self.particles.set_look(self.look)

    def set_window_size(self, width: int, height: int) -> None:
        """The sample's reshape(): viewport, and the point scale that follows the height."""
        self.width, self.height = int(width), int(height)
        GL.glViewport(0, 0, self.width, self.height)
        self.particles.set_window_size(self.width, self.height)
        self.particles.set_fov(FOV_DEGREES)

    def _flat_draw(self, mesh: _Mesh, mvp: np.ndarray, color) -> None:
        GL.glUseProgram(self._flat)
        _uniform_matrix(self._flat, "modelviewProjection", mvp)
        GL.glUniform4f(GL.glGetUniformLocation(self._flat, "color"), *color)
        mesh.draw()
        GL.glUseProgram(0)

    def draw_with(self, modelview: np.ndarray, projection: np.ndarray, collider,
                  mode: str = "spheres", **options) -> None:
        """draw() with a model's collider (.position, .radius), or None for a scene
        without one."""
        self.draw(modelview, projection,
                  collider.position if collider else np.zeros(3, np.float32),
                  collider.radius if collider else 0.0, mode,
                  show_collider=collider is not None, **options)

    def draw(self, modelview: np.ndarray, projection: np.ndarray, collider_pos,
             collider_radius: float, mode: str = "spheres", show_particles: bool = True,
             wireframe: bool = False, show_cube: bool = True, show_collider: bool = True) -> None:
        GL.glClearColor(*self.look.clear_color, 1.0)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
        GL.glEnable(GL.GL_DEPTH_TEST)
        view_projection = projection @ modelview
        if show_cube:
            self._flat_draw(self._cube, view_projection, CUBE_COLOR)
        if show_collider:
            model = translation(*np.asarray(collider_pos, dtype=np.float32)[:3]) @ \
                scale(float(collider_radius))
            if wireframe:  # 'w': the collider as a wire sphere
                GL.glPolygonMode(GL.GL_FRONT_AND_BACK, GL.GL_LINE)
            self._flat_draw(self._sphere, view_projection @ model, COLLIDER_COLOR)
            GL.glPolygonMode(GL.GL_FRONT_AND_BACK, GL.GL_FILL)
        if show_particles:
            self.particles.display(mode, modelview, projection)

    def delete(self) -> None:
        self.particles.delete()
        self._cube.delete()
        self._sphere.delete()
        GL.glDeleteProgram(self._flat)
