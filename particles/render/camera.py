"""The sample's viewer: translate, then rotate about x, then y; 10 % inertia.

Matrices are 4 x 4 numpy float32 arrays acting on column vectors (p' = M p),
the same transforms the sample builds with glTranslatef/glRotatef and
gluPerspective; they go to the shaders as uniforms.
"""
from __future__ import annotations

import math

import numpy as np

FOV_DEGREES = 60.0
NEAR = 0.1
FAR = 100.0
INERTIA = 0.1  # each frame the view moves this fraction of the way to its target
START_TRANSLATION = (0.0, 0.0, -3.0)


def translation(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4, dtype=np.float32)
    m[:3, 3] = (x, y, z)
    return m


def rotation(degrees: float, axis: str) -> np.ndarray:
    """glRotatef(degrees, axis) for axis 'x', 'y' or 'z'."""
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    m = np.eye(4, dtype=np.float32)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def perspective(fov_degrees: float, aspect: float, near: float, far: float) -> np.ndarray:
    """gluPerspective."""
    f = 1.0 / math.tan(math.radians(fov_degrees) / 2.0)
    m = np.zeros((4, 4), dtype=np.float32)
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def scale(s: float) -> np.ndarray:
    return np.diag(np.array([s, s, s, 1.0], dtype=np.float32))


class Camera:
    """Target translation and rotation (degrees), and the lagging values that are drawn."""

    def __init__(self, translation=START_TRANSLATION, rotation=(0.0, 0.0, 0.0)):
        self.translation = np.array(translation, dtype=np.float32)
        self.rotation = np.array(rotation, dtype=np.float32)
        self.translation_lag = self.translation.copy()
        self.rotation_lag = self.rotation.copy()

    def follow(self) -> None:
        """One frame of inertia, as the sample's display(): lag += (target - lag) * 0.1."""
        self.translation_lag += (self.translation - self.translation_lag) * np.float32(INERTIA)
        self.rotation_lag += (self.rotation - self.rotation_lag) * np.float32(INERTIA)

    def modelview(self) -> np.ndarray:
        t = self.translation_lag
        return (translation(*t) @ rotation(float(self.rotation_lag[0]), "x")
                @ rotation(float(self.rotation_lag[1]), "y"))

    @staticmethod
    def projection(width: int, height: int) -> np.ndarray:
        return perspective(FOV_DEGREES, width / max(height, 1), NEAR, FAR)


def eye_to_world_vector(v, modelview: np.ndarray) -> np.ndarray:
    """The sample's ixform: a direction from eye space to world space (R^T v)."""
    return modelview[:3, :3].T @ np.asarray(v, dtype=np.float32)[:3]


def eye_to_world_point(p, modelview: np.ndarray) -> np.ndarray:
    """The sample's ixformPoint: a point from eye space to world space (R^T (p - t))."""
    return modelview[:3, :3].T @ (np.asarray(p, dtype=np.float32)[:3] - modelview[:3, 3])


def point_scale(window_height: int, fov_degrees: float = FOV_DEGREES) -> float:
    """Pixels per world unit at eye distance 1: height / tan(fov / 2), the sample's pointScale."""
    return window_height / math.tan(math.radians(fov_degrees) * 0.5)
