"""Comparing two renderings that may differ at a few edge pixels.

Two OpenGL implementations (Mesa's llvmpipe, NVIDIA) rasterise the same
frame with small differences on the rims of point sprites and on lines. The
tolerance used by the golden-image and EGL-vs-OSMesa tests:

- a pixel counts as different when one channel differs by more than
  PIXEL_TOLERANCE (out of 255);
- at most MAX_DIFFERENT_FRACTION of all pixels may be different;
- the mean absolute difference over all channels must stay under MAX_MEAN_DIFFERENCE.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PIXEL_TOLERANCE = 24
MAX_DIFFERENT_FRACTION = 0.01
MAX_MEAN_DIFFERENCE = 1.0


@dataclass
class Difference:
    different_fraction: float
    mean_difference: float
    max_difference: int

    @property
    def within_tolerance(self) -> bool:
        return (self.different_fraction <= MAX_DIFFERENT_FRACTION
                and self.mean_difference <= MAX_MEAN_DIFFERENCE)

    def __str__(self) -> str:
        return (f"{100 * self.different_fraction:.3f} % of pixels differ by more than "
                f"{PIXEL_TOLERANCE} (allowed {100 * MAX_DIFFERENT_FRACTION:.1f} %), mean "
                f"difference {self.mean_difference:.3f} (allowed {MAX_MEAN_DIFFERENCE}), "
                f"largest {self.max_difference}")


def compare(a: np.ndarray, b: np.ndarray) -> Difference:
    if a.shape != b.shape:
        raise ValueError(f"images differ in shape: {a.shape} and {b.shape}")
    diff = np.abs(a.astype(np.int16) - b.astype(np.int16))
    return Difference(float((diff.max(axis=2) > PIXEL_TOLERANCE).mean()), float(diff.mean()),
                      int(diff.max()))
