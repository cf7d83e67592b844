"""Order-preserving bit patterns of floats (sphOrderedBits in the kernels) and back.

An integer atomicMax over these patterns orders the numbers they stand for, which is
how sphMaxAccelerationD finds its maxima; both backends decode them here.
"""
from __future__ import annotations

import numpy as np


def from_ordered_bits(bits: np.ndarray, real) -> np.ndarray:
    """The numbers of sphOrderedBits' patterns (kernels/sph_step.cuh: negatives
    flipped, positives with the sign bit set, NaN all ones), as ``real``."""
    bits = np.asarray(bits, dtype=np.uint64 if real is np.float64 else np.uint32)
    sign = bits.dtype.type(1) << bits.dtype.type(8 * bits.dtype.itemsize - 1)
    return np.where(bits & sign, bits ^ sign, ~bits).astype(bits.dtype).view(real)


def to_ordered_bits(values, real) -> np.ndarray:
    """sphOrderedBits of ``values`` (as ``real``): patterns whose unsigned order is the
    numbers' order, NaN above every number."""
    v = np.asarray(values, dtype=real)
    utype = np.uint64 if real is np.float64 else np.uint32
    u = v.view(utype)
    sign = utype(1) << utype(8 * np.dtype(utype).itemsize - 1)
    out = np.where(u & sign, ~u, u | sign).astype(utype)
    return np.where(np.isnan(v), ~utype(0), out).astype(utype)
