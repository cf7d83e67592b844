"""The shape of our radix sorts (kernels/radixsort.cuh, radixsort_block.cuh, onesweep.cuh):
digits per pass, keys per tile, the one-sweep sort's launches and scratch.

Plain Python, so that the bytes model (particles/perf.py) and the CUDA backend
plan the same sort.
"""
from __future__ import annotations

from dataclasses import dataclass

# must match radixsort.cuh
RADIX_THREADS = 256
RADIX_MAX_ITEMS = 16
RADIX_MAX_DIGIT_BITS = 8
# tiles wanted at least, where the keys allow: several blocks on each multiprocessor
RADIX_TARGET_TILES = 1024


def digit_plan(key_bits: int) -> list[tuple[int, int]]:
    """(shift, digit bits) of each pass: as few passes as 8-bit digits allow, evenly split."""
    key_bits = max(1, int(key_bits))
    passes = -(-key_bits // RADIX_MAX_DIGIT_BITS)
    width = -(-key_bits // passes)
    return [(p * width, min(width, key_bits - p * width)) for p in range(passes)]


def items_per_thread(num_keys: int) -> int:
    """Keys per thread per tile: the most (a power of two, at most RADIX_MAX_ITEMS) that
    still leaves RADIX_TARGET_TILES tiles; 1 for few keys (16384 keys: 64 tiles of 256)."""
    items = 1
    while (items * 2 <= RADIX_MAX_ITEMS
           and num_keys // (RADIX_THREADS * items * 2) >= RADIX_TARGET_TILES):
        items *= 2
    return items


def num_tiles(num_keys: int, items: int) -> int:
    return max(1, -(-int(num_keys) // (RADIX_THREADS * items)))


# must match radixsort_block.cuh: the one-block sort of small key counts
RADIX_BLOCK_THREADS = 1024
RADIX_BLOCK_DIGIT_BITS = 4
RADIX_BLOCK_MAX_KEYS = 16384


def block_passes(key_bits: int) -> int:
    """Passes of radixSortBlockD: 4-bit digits over the key bits in use."""
    return -(-max(0, int(key_bits)) // RADIX_BLOCK_DIGIT_BITS)


# must match onesweep.cuh: the one-sweep sort (one histogram pass, one kernel per digit)
ONESWEEP_THREADS = 256
ONESWEEP_DIGITS = 256
ONESWEEP_ITEMS = (1, 4, 16)  # keys per thread of the pass kernels onesweepPass{1,4,16}D
ONESWEEP_MAX_KEYS = 2 ** 30 - 1  # the status words' counts are 30 bits
ONESWEEP_AGGREGATE = 0x40000000
ONESWEEP_PREFIX = 0x80000000
# the sorts whose last pass can also write pos and vel in sorted order (onesweepReorderPass<I>D)
FUSED_REORDER_SORTS = ("onesweep",)
# the histogram's blocks: 16 keys per thread or more, at most this many blocks
ONESWEEP_HIST_ITEMS = 16
ONESWEEP_HIST_BLOCKS = 1024


def onesweep_items(num_keys: int) -> int:
    """Keys per thread of the one-sweep passes: the most of ONESWEEP_ITEMS that still
    leaves RADIX_TARGET_TILES tiles, else the fewest (1M keys: 1024 tiles of 1024)."""
    fits = [i for i in ONESWEEP_ITEMS
            if num_keys // (ONESWEEP_THREADS * i) >= RADIX_TARGET_TILES]
    return max(fits) if fits else ONESWEEP_ITEMS[0]


@dataclass(frozen=True)
class OnesweepPlan:
    """One one-sweep sort of ``n`` keys: its launches and its scratch (uint32 words).

    Scratch layout: the passes' tile counters at [0, passes), the histograms (then digit
    starts) of pass p at hist + 256 p, the status words of pass p (``digits`` per tile)
    at status[p]; all of it, ``zero_words``, zeroed before each sort.
    """

    n: int
    key_bits: int
    items: int
    passes: tuple[tuple[int, int], ...]  # (shift, digit bits) of each pass
    tiles: int
    hist_blocks: int
    hist: int
    status: tuple[int, ...]
    zero_words: int

    @property
    def digit_bits(self) -> int:
        """The digit width of every pass but perhaps the last (which may have fewer)."""
        return self.passes[0][1]


def onesweep_plan(n: int, key_bits: int, items: int) -> OnesweepPlan:
    if items not in ONESWEEP_ITEMS:
        raise ValueError(f"items must be one of {ONESWEEP_ITEMS}, got {items!r}")
    passes = tuple(digit_plan(key_bits))
    tiles = max(1, -(-int(n) // (ONESWEEP_THREADS * items)))
    hist_blocks = max(1, min(ONESWEEP_HIST_BLOCKS,
                             -(-int(n) // (ONESWEEP_THREADS * ONESWEEP_HIST_ITEMS))))
    hist = ONESWEEP_DIGITS  # after the counters (at most 4), aligned
    status, at = [], hist + len(passes) * ONESWEEP_DIGITS
    for _, bits in passes:
        status.append(at)
        at += tiles << bits
    return OnesweepPlan(int(n), max(1, int(key_bits)), items, passes, tiles, hist_blocks,
                        hist, tuple(status), at)
