"""The sorts behind sort_particles: stable sorts of (uint32 key, uint32 value) pairs.

RadixSorter (ours, over the key bits in use), BlockRadixSorter (ours in one block for
small sorts), OnesweepSorter (ours, one kernel per digit with decoupled look-back) and
CupySorter (cupy's Thrust sort). Each allocates its scratch once, so
that ``sort`` allocates nothing and can be captured in a graph.
"""
from __future__ import annotations

from collections.abc import Callable

import cupy as cp
import numpy as np

from ..radix_plan import (
    ONESWEEP_DIGITS,
    ONESWEEP_MAX_KEYS,
    ONESWEEP_THREADS,
    RADIX_BLOCK_MAX_KEYS,
    RADIX_BLOCK_THREADS,
    RADIX_THREADS,
    block_passes,
    digit_plan,
    items_per_thread,
    num_tiles,
    onesweep_items,
    onesweep_plan,
)
from .modules import blocks_for


class RadixSorter:
    """Stable LSD radix sort of (uint32 key, uint32 value) pairs over ``key_bits`` bits.

    Scratch (the second key/value buffers and the digit counts) is allocated
    once here, so ``sort`` allocates nothing and can be captured in a graph.
    """

    graph_safe = True
    path = "radix"

    def __init__(self, kernel: Callable[[str], object], capacity: int, key_bits: int):
        self.kernel = kernel  # the module's kernel of a name
        self.capacity = int(capacity)
        self.key_bits = int(key_bits)
        self.plan = digit_plan(key_bits)
        # tiles sized for the capacity; fewer keys make fewer tiles of the same size
        self.items = items_per_thread(self.capacity)
        max_tiles = num_tiles(self.capacity, self.items)
        max_digits = 1 << max(bits for _, bits in self.plan)
        self.alt_keys = cp.empty(self.capacity, dtype=cp.uint32)
        self.alt_values = cp.empty(self.capacity, dtype=cp.uint32)
        self.counts = cp.empty(max_digits * max_tiles, dtype=cp.uint32)
        self.digit_totals = cp.empty(max_digits, dtype=cp.uint32)

    def arrays(self) -> list:
        return [self.alt_keys, self.alt_values, self.counts, self.digit_totals]

    def sort(self, keys, values, n: int):
        """Sorts keys[:n] with values[:n]; returns the (keys, values) arrays holding the result."""
        if n > self.capacity:
            raise ValueError(f"sort of {n} keys exceeds the sorter's capacity {self.capacity}")
        if n <= 1:
            return keys, values
        hist, scan, scatter = (self.kernel("radixSortHistogramD"), self.kernel("radixSortScanD"),
                               self.kernel("radixSortScatterD"))
        tiles, items = num_tiles(n, self.items), np.uint32(self.items)
        src = (keys, values)
        dst = (self.alt_keys, self.alt_values)
        for shift, bits in self.plan:
            digits = 1 << bits
            hist((tiles,), (RADIX_THREADS,), (self.counts, src[0], np.uint32(n), np.uint32(shift),
                                              np.uint32(digits), items))
            scan((digits,), (RADIX_THREADS,), (self.counts, self.digit_totals, np.uint32(tiles)))
            scatter((tiles,), (RADIX_THREADS,), (dst[0], dst[1], src[0], src[1], np.uint32(n),
                                                 self.counts, self.digit_totals, np.uint32(shift),
                                                 np.uint32(digits), items))
            src, dst = dst, src
        return src


class _ScratchAllocator:
    """Thrust's temporary storage as pieces of one buffer allocated ahead, in request order.

    Used as cupy's allocator around one sort call: each request gets the next
    256-byte-aligned piece, so the same sort always gets the same addresses
    (a captured graph may replay it) and nothing is allocated. A request that
    does not fit (only before ``reserve``) comes from cupy's pool and sets
    ``overflow``; ``reserve`` then sizes the buffer for what was asked.
    """

    ALIGN = 256

    def __init__(self):
        self.buffer = None
        self.offset = 0
        self.requested = 0
        self.overflow = False

    def begin(self) -> None:
        self.offset = self.requested = 0
        self.overflow = False

    def reserve(self) -> None:
        if self.buffer is None or self.buffer.size < self.requested:
            self.buffer = cp.empty(max(self.requested, self.ALIGN), dtype=cp.uint8)

    @property
    def nbytes(self) -> int:
        return 0 if self.buffer is None else int(self.buffer.size)

    def __call__(self, size: int):
        aligned = -(-int(size) // self.ALIGN) * self.ALIGN
        self.requested += aligned
        if self.buffer is not None and self.offset + aligned <= self.buffer.size:
            ptr = self.buffer.data + self.offset
            self.offset += aligned
            return ptr
        self.overflow = True
        return cp.get_default_memory_pool().malloc(int(size))


class CupySorter:
    """The same stable sort of (key, value) pairs through cupy's own sort (Thrust/CUB).

    cupy's Thrust argsort sorts the keys in place and writes the permutation
    (64-bit) into a buffer of ours; gatherSortedValuesD then puts the values
    in that order. Thrust sorts all 32 key bits (it cannot be told that only
    ``key_bits`` are in use). Its temporary storage is sized once here, by a
    sort of ``capacity`` keys, and handed out from one buffer
    (``_ScratchAllocator``), so ``sort`` allocates nothing and can be captured.

    cupy.cuda.thrust is cupy's internal binding; where it is missing or has
    another signature, the public ``cupy.argsort`` is used instead, which
    allocates its result every call: then ``graph_safe`` is False and a
    system falls back to launching each kernel.
    """

    def __init__(self, kernel: Callable[[str], object], capacity: int, key_bits: int):
        self.kernel = kernel  # the module's kernel of a name
        self.capacity = int(capacity)
        self.key_bits = int(key_bits)
        self.alt_values = cp.empty(self.capacity, dtype=cp.uint32)
        self.order = cp.empty(self.capacity, dtype=cp.uint64)
        self.scratch = _ScratchAllocator()
        self.path = "cupy.cuda.thrust.argsort"
        self.graph_safe = True
        try:
            from cupy.cuda import thrust
            self._thrust = thrust
            keys = cp.zeros(self.capacity, dtype=cp.uint32)
            self._thrust_argsort(keys, self.capacity)  # sizes the scratch buffer
            self.scratch.reserve()
            self.scratch.begin()
            self._thrust_argsort(keys, self.capacity)
            if self.scratch.overflow:
                raise RuntimeError("Thrust asked for more scratch on the second sort")
        except (ImportError, AttributeError, TypeError, NotImplementedError, RuntimeError) as exc:
            self._thrust = None
            self.path = f"cupy.argsort (allocates; cupy.cuda.thrust: {exc.__class__.__name__})"
            self.graph_safe = False

    @property
    def scratch_bytes(self) -> int:
        return self.scratch.nbytes

    def arrays(self) -> list:
        return [a for a in (self.alt_values, self.order, self.scratch.buffer) if a is not None]

    def _thrust_argsort(self, keys, n: int) -> None:
        self.scratch.begin()
        with cp.cuda.using_allocator(self.scratch):
            self._thrust.argsort(np.dtype(np.uint32), self.order.data.ptr, keys.data.ptr, 0, [n])

    def sort(self, keys, values, n: int):
        """Sorts keys[:n] in place with values[:n]; returns the (keys, values) with the result."""
        if n > self.capacity:
            raise ValueError(f"sort of {n} keys exceeds the sorter's capacity {self.capacity}")
        if n <= 1:
            return keys, values
        if self._thrust is not None:
            self._thrust_argsort(keys, n)
            order = self.order
        else:
            order = cp.argsort(keys[:n])
            keys[:n] = keys[:n][order]
        blocks, threads = blocks_for(n, 256)
        self.kernel("gatherSortedValuesD")(
            (blocks,), (threads,), (self.alt_values, values, order, np.uint32(n)))
        return keys, self.alt_values


class BlockRadixSorter(RadixSorter):
    """RadixSorter whose sorts of at most RADIX_BLOCK_MAX_KEYS keys run in one block
    (radixSortBlockD: 4-bit digits, one launch instead of three per digit); larger sorts
    as RadixSorter's. Opt-in (sort="radix-block") until it is timed on a GPU."""

    def sort(self, keys, values, n: int):
        if not 1 < n <= min(self.capacity, RADIX_BLOCK_MAX_KEYS):  # the tiled sort's cases
            return super().sort(keys, values, n)
        self.kernel("radixSortBlockD")(
            (1,), (RADIX_BLOCK_THREADS,), (keys, values, self.alt_keys, self.alt_values,
                                           np.uint32(n), np.uint32(self.key_bits)))
        odd = block_passes(self.key_bits) % 2
        return (self.alt_keys, self.alt_values) if odd else (keys, values)


class OnesweepSorter:
    """Stable LSD radix sort of (uint32 key, uint32 value) pairs over ``key_bits`` bits,
    one sweep (kernels/onesweep.cuh): one memset of the scratch, one histogram of every
    digit, one scan, then one kernel per digit that ranks a tile in shared memory, finds
    its place by decoupled look-back and writes the tile in digit order. Opt-in
    (sort="onesweep") until it is timed on a GPU. ``sort(..., reorder=...)`` fuses the
    reorder's gather into the last pass (``fuses_reorder``): onesweepReorderPass<I>D
    writes pos and vel in sorted order beside the pairs.

    Scratch (the second key/value buffers; tile counters, histograms and status words
    in one buffer) is allocated once here, so ``sort`` allocates nothing and can be
    captured in a graph (the memset is a node of it).
    """

    graph_safe = True
    path = "onesweep"
    fuses_reorder = True

    def __init__(self, kernel: Callable[[str], object], capacity: int, key_bits: int):
        self.kernel = kernel  # the module's kernel of a name
        self.capacity = int(capacity)
        self.key_bits = int(key_bits)
        if self.capacity > ONESWEEP_MAX_KEYS:
            raise ValueError(f"sort 'onesweep' holds at most {ONESWEEP_MAX_KEYS} keys (its "
                             f"status words count in 30 bits), got {self.capacity}; use "
                             f"sort 'radix' or 'cupy'")
        # tiles sized for the capacity; fewer keys make fewer tiles of the same size
        self.items = onesweep_items(self.capacity)
        self.pass_kernel = f"onesweepPass{self.items}D"
        self.reorder_kernel = f"onesweepReorderPass{self.items}D"
        self.alt_keys = cp.empty(self.capacity, dtype=cp.uint32)
        self.alt_values = cp.empty(self.capacity, dtype=cp.uint32)
        words = onesweep_plan(self.capacity, self.key_bits, self.items).zero_words
        self.scratch = cp.empty(words, dtype=cp.uint32)
        self._plans: dict[int, object] = {}

    def arrays(self) -> list:
        return [self.alt_keys, self.alt_values, self.scratch]

    def plan(self, n: int):
        plan = self._plans.get(n)
        if plan is None:
            plan = self._plans[n] = onesweep_plan(n, self.key_bits, self.items)
        return plan

    def sort(self, keys, values, n: int, reorder=None):
        """Sorts keys[:n] with values[:n]; returns the (keys, values) arrays holding the result.
        ``reorder``: (sorted_pos, sorted_vel, old_pos, old_vel): the last pass also writes
        sorted_pos[i] = old_pos[value], sorted_vel likewise, at each pair's sorted slot i (as
        reorderDataAndFindCellStartD would after the sort), one key included."""
        if n > self.capacity:
            raise ValueError(f"sort of {n} keys exceeds the sorter's capacity {self.capacity}")
        if n <= 1 and reorder is None:
            return keys, values
        plan = self.plan(n)
        scratch = self.scratch
        cp.cuda.runtime.memsetAsync(scratch.data.ptr, 0, 4 * plan.zero_words,
                                    cp.cuda.get_current_stream().ptr)
        hist = scratch[plan.hist:]
        self.kernel("onesweepHistogramD")(
            (plan.hist_blocks,), (ONESWEEP_THREADS,),
            (hist, keys, np.uint32(n), np.uint32(len(plan.passes)), np.uint32(plan.digit_bits),
             np.uint32(plan.key_bits)))
        self.kernel("onesweepScanD")((len(plan.passes),), (ONESWEEP_THREADS,), (hist,))
        step = self.kernel(self.pass_kernel)
        src = (keys, values)
        dst = (self.alt_keys, self.alt_values)
        last = len(plan.passes) - 1
        for p, (shift, bits) in enumerate(plan.passes):
            tail = (np.uint32(n), hist[ONESWEEP_DIGITS * p:], scratch[plan.status[p]:],
                    scratch[p:], np.uint32(shift), np.uint32(1 << bits))
            if p == last and reorder is not None:
                sorted_pos, sorted_vel, old_pos, old_vel = reorder
                self.kernel(self.reorder_kernel)(
                    (plan.tiles,), (ONESWEEP_THREADS,),
                    (dst[0], dst[1], sorted_pos, sorted_vel, src[0], src[1], old_pos, old_vel)
                    + tail)
            else:
                step((plan.tiles,), (ONESWEEP_THREADS,), (dst[0], dst[1], src[0], src[1]) + tail)
            src, dst = dst, src
        return src


SORTERS = {"radix": RadixSorter, "radix-block": BlockRadixSorter, "onesweep": OnesweepSorter,
           "cupy": CupySorter}
