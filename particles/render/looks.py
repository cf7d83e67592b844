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


# -- colour by a field (key c in the desktop program, --color in snapshots) -----------
# "index" is the sample's ramp over the particle index; the others colour each
# particle by a value, blue (low) to red (high) along the same ramp.
COLOR_FIELDS = ("index", "speed", "density", "pressure")
_BLUE_END = 5.0 / 6.0  # RAMP_COLORS[5] is blue: t in [0, 5/6] runs red .. blue


def check_color_field(name: str) -> str:
    if not isinstance(name, str) or name not in COLOR_FIELDS:
        raise ValueError(f"colour field must be one of {COLOR_FIELDS}; got {name!r}")
    return name


def check_model_color(model, name: str) -> str:
    """``name`` if ``model`` can be coloured by it, else a ValueError naming those it can."""
    check_color_field(name)
    if name not in model.color_fields:
        raise ValueError(f"this {model.kind.upper()} scene has no field {name!r} to colour by; "
                         f"it has {', '.join(model.color_fields)}")
    return name


def value_range(values: np.ndarray) -> tuple[float, float]:
    """(low, high) of the finite values; a constant field gets a small symmetric span."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return 0.0, 1.0
    lo, hi = float(v.min()), float(v.max())
    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
        pad = max(abs(hi) * 1e-3, 1e-9)
        lo, hi = lo - pad, hi + pad
    return lo, hi


def scale_colors(t) -> np.ndarray:
    """Colours (k, 3) of t in [0, 1]: 0 blue, 1 red, through cyan, green, yellow, orange."""
    t = np.clip(np.asarray(t, dtype=np.float32), 0.0, 1.0)
    return color_ramp((np.float32(1.0) - t) * np.float32(_BLUE_END))


NO_VALUE_COLOR = (0.6, 0.6, 0.6)  # particles without a value (SPH walls): grey


def field_colors(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The colour buffer (N, 4) float32 for ``values`` scaled over [lo, hi]; NaN is grey."""
    raw = np.asarray(values, dtype=np.float64)
    v = np.nan_to_num(raw, nan=lo, posinf=hi, neginf=lo)
    colors = np.ones((len(v), 4), dtype=np.float32)
    colors[:, :3] = scale_colors((v - lo) / (hi - lo))
    colors[np.isnan(raw), :3] = NO_VALUE_COLOR
    return colors


def color_fields(model) -> tuple[str, ...]:
    """The colourings key c cycles through: the model's."""
    return tuple(model.color_fields)


def field_values(model, name: str) -> np.ndarray:
    """One value per particle for colouring: speed, density or pressure (NaN: grey)."""
    return model.field_values(name)


def field_unit(model, name: str) -> str:
    return model.field_units.get(name, "")


class ViewFit:
    """World coordinates into the sample's view box [-1, 1]^3: the model's extent fitted
    and centred (the identity for DEM, whose world is that box). ``box``: the model's
    box (its domain or tank, drawn as the wire box) in view coordinates."""

    def __init__(self, model):
        lo, hi = (np.asarray(v, dtype=np.float64) for v in model.extent())
        self.centre = 0.5 * (lo + hi)
        self.scale = 2.0 / max(float((hi - lo).max()), 1e-12)
        self.identity = bool(np.all(self.centre == 0.0) and self.scale == 1.0)
        self.box = tuple(tuple(float(c) for c in self.point(corner)) for corner in model.box())

    def point(self, xyz) -> np.ndarray:
        """One world point (3,) in view coordinates."""
        return (np.asarray(xyz, dtype=np.float64)[:3] - self.centre) * self.scale

    def apply(self, positions: np.ndarray) -> np.ndarray:
        """(N, 4) float32 positions in view coordinates."""
        if self.identity:
            return positions
        out = np.ones((len(positions), 4), dtype=np.float32)
        out[:, :3] = (positions[:, :3].astype(np.float64) - self.centre) * self.scale
        return out

    def length(self, value: float) -> float:
        return float(value) * self.scale
