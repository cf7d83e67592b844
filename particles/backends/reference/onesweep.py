"""The one-sweep radix sort's twins (kernels/onesweep.cuh), kernel by kernel, in NumPy.

Each returns what its kernel leaves in memory, scratch included: the histograms, the
digit starts, each pass's keys and values and its final status words (every tile's
ONESWEEP_PREFIX | the count of its digit in the tiles up to it). The emulated and GPU tests
compare the kernels' scratch with these, and their sorted output with NumPy's stable
argsort; the numpy backend itself sorts with np.argsort(kind="stable").
"""
from __future__ import annotations

import numpy as np

from ..radix_plan import ONESWEEP_DIGITS, ONESWEEP_PREFIX, ONESWEEP_THREADS, OnesweepPlan


def _digits(keys: np.ndarray, shift: int, bits: int) -> np.ndarray:
    return (keys.astype(np.uint32) >> np.uint32(shift)) & np.uint32((1 << bits) - 1)


def onesweep_histogram(keys: np.ndarray, plan: OnesweepPlan) -> np.ndarray:
    """onesweepHistogramD: (passes, ONESWEEP_DIGITS) digit counts of keys[:n]."""
    k = keys[: plan.n]
    return np.stack([np.bincount(_digits(k, shift, bits), minlength=ONESWEEP_DIGITS)
                     for shift, bits in plan.passes]).astype(np.uint32)


def onesweep_scan(hist: np.ndarray) -> np.ndarray:
    """onesweepScanD: each pass's row made an exclusive prefix sum (the digit starts)."""
    inclusive = np.cumsum(hist.astype(np.int64), axis=1)
    return (inclusive - hist).astype(np.uint32)


def onesweep_pass(keys: np.ndarray, values: np.ndarray, digit_start: np.ndarray, shift: int,
                  bits: int, plan: OnesweepPlan):
    """One onesweepPass<items>D: (keys out, values out, status words (tiles, 2^bits))."""
    k, v = keys[: plan.n], values[: plan.n]
    d = _digits(k, shift, bits).astype(np.int64)
    order = np.argsort(d, kind="stable")
    sorted_digits = d[order]
    # a key's slot: its digit's start, plus the keys of that digit before it
    within = np.arange(plan.n) - np.searchsorted(sorted_digits, sorted_digits, "left")
    slot = digit_start.astype(np.int64)[sorted_digits] + within
    keys_out = np.empty_like(k)
    values_out = np.empty_like(v)
    keys_out[slot], values_out[slot] = k[order], v[order]
    digits = 1 << bits
    tile_of = np.arange(plan.n) // (ONESWEEP_THREADS * plan.items)
    counts = np.bincount(tile_of * digits + d, minlength=plan.tiles * digits)
    counts = counts.reshape(plan.tiles, digits)
    status = (np.cumsum(counts, axis=0) | ONESWEEP_PREFIX).astype(np.uint32)
    return keys_out, values_out, status


def onesweep_sort(keys: np.ndarray, values: np.ndarray, plan: OnesweepPlan) -> dict:
    """The whole sort as the kernels run it: {"hist", "digit_start", "keys", "values",
    "status"} (status: one array per pass)."""
    hist = onesweep_histogram(keys, plan)
    start = onesweep_scan(hist)
    k, v, status = keys[: plan.n], values[: plan.n], []
    for p, (shift, bits) in enumerate(plan.passes):
        k, v, s = onesweep_pass(k, v, start[p], shift, bits, plan)
        status.append(s)
    return {"hist": hist, "digit_start": start, "keys": k, "values": v, "status": status}
