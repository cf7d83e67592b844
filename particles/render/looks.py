"""What a frame looks like, without OpenGL: display modes, looks, the colour ramp.

Kept apart from renderer.py (which imports OpenGL.GL) so that arguments can be
checked before an OpenGL platform is chosen.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DISPLAY_MODES = ("points", "spheres")  # the sample's PARTICLE_POINTS, PARTICLE_SPHERES

# The sample's colorRamp: red, orange, yellow, green, cyan, blue, magenta.
RAMP_COLORS = np.array([
    (1.0, 0.0, 0.0), (1.0, 0.5, 0.0), (1.0, 1.0, 0.0), (0.0, 1.0, 0.0),
    (0.0, 1.0, 1.0), (0.0, 0.0, 1.0), (1.0, 0.0, 1.0)], dtype=np.float32)


@dataclass(frozen=True)
class Look:
    """Colours of a frame: the clear colour and, if set, one colour for every particle."""
    name: str
    clear_color: tuple[float, float, float]
    particle_color: tuple[float, float, float] | None  # None: the sample's colour ramp


LOOKS = {
    "sample": Look("sample", (0.25, 0.25, 0.25), None),
    # the thesis's figures: cream background, all particles blue
    "thesis": Look("thesis", (1.0, 1.0, 0.8), (0.0, 0.0, 1.0)),
}


def get_look(name: str) -> Look:
    if not isinstance(name, str) or name not in LOOKS:
        raise ValueError(f"look must be one of {tuple(LOOKS)}; got {name!r}")
    return LOOKS[name]


def check_mode(mode: str) -> str:
    if not isinstance(mode, str) or mode not in DISPLAY_MODES:
        raise ValueError(f"display mode must be one of {DISPLAY_MODES}; got {mode!r}")
    return mode


def color_ramp(t) -> np.ndarray:
    """The sample's colorRamp for t in [0, 1): linear between the seven colours, (k, 3)."""
    t = np.asarray(t, dtype=np.float32) * np.float32(len(RAMP_COLORS) - 1)
    i = np.minimum(t.astype(np.int64), len(RAMP_COLORS) - 2)
    u = (t - np.floor(t))[..., None]
    return RAMP_COLORS[i] + u * (RAMP_COLORS[i + 1] - RAMP_COLORS[i])


def particle_colors(num_particles: int, look: Look) -> np.ndarray:
    """The colour buffer, (N, 4) float32: colorRamp(i / N) per particle, or the look's colour."""
    colors = np.ones((num_particles, 4), dtype=np.float32)
    if look.particle_color is None:
        colors[:, :3] = color_ramp(np.arange(num_particles, dtype=np.float32)
                                   / np.float32(num_particles))
    else:
        colors[:, :3] = look.particle_color
    return colors
