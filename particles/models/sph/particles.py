"""An SPH scene's particles as built on the host: the state the system uploads."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Particles:
    pos: np.ndarray      # (N, 4) state_dtype: float32, float64 for precision "float64"
    vel: np.ndarray      # (N, 4) state_dtype
    rho: np.ndarray      # (N,) state_dtype
    mass: np.ndarray     # (N,) state_dtype
    ptype: np.ndarray    # (N,) uint32: 0 fluid, 1 wall
    layer: np.ndarray    # (N,) int32: fluid row from the top (0 = top), -1 for walls
    info: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.rho)
