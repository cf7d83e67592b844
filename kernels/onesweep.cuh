// One-sweep stable LSD radix sort of (hash, index) pairs over only the key bits in use
// (Adinets & Merrill, "Onesweep: A Faster Least Significant Digit Radix Sort for GPUs",
// 2022). Where radixsort.cuh launches three kernels per digit and scatters each key
// straight to global memory, this one reads the keys once for all digit histograms and
// then runs ONE kernel per digit:
//   onesweepHistogramD  every pass's digit counts at once -> hist[pass][digit]
//   onesweepScanD       one block per pass: hist[pass] -> exclusive prefix (digit starts)
//   onesweepPass<I>D    per digit pass, one block per tile of ONESWEEP_THREADS * I keys:
//                       rank the tile's keys in shared memory, find the tile's global
//                       offset of each digit by decoupled look-back, write the tile in
//                       digit order (runs of one digit go to consecutive slots)
// Decoupled look-back: each tile publishes, per digit, a status word (a flag and a count):
// its own count (ONESWEEP_AGGREGATE), then the count of its digit in all tiles up to and
// including itself (ONESWEEP_PREFIX). A tile sums its predecessors' words backwards until it
// meets a prefix. Tiles take their index from an atomic counter, not blockIdx, so every
// predecessor a tile waits for has already started: no deadlock whatever the block order.
// The host (OnesweepSorter in particles/backends/cuda/sorters.py, the plan in
// particles/backends/radix_plan.py) zeroes the counters, histograms and status words
// (one memset) before the histogram, and ping-pongs between two buffers.
// onesweepReorderPass<I>D: the last digit pass fused with reorderDataAndFindCellStartD's
// gather: as it writes each (key, index) to its sorted slot it also copies the particle's
// pos and vel there (sortedPos[slot] = oldPos[index]), so that no separate pass reads the
// sorted indices again; findCellStartD (cellstart.cuh) then finds the cells from the keys.
// Only shuffles, barriers and atomics: tests/emulation/emu_onesweep.cpp runs it on the host.
#ifndef ONESWEEP_CUH
#define ONESWEEP_CUH

#include "real.cuh"
#include "warp_scan.cuh"

#define ONESWEEP_THREADS 256                     // threads per block, all kernels
#define ONESWEEP_WARPS (ONESWEEP_THREADS / 32)
#define ONESWEEP_DIGITS 256                      // 8-bit digits at most: one per thread
#define ONESWEEP_MAX_PASSES 4                    // 32 key bits
#define ONESWEEP_MAX_KEYS 0x3fffffffu            // counts fit the status word's 30 bits
#define ONESWEEP_AGGREGATE 0x40000000u           // status: this tile's count
#define ONESWEEP_PREFIX 0x80000000u              // status: the count up to this tile, inclusive
#define ONESWEEP_FLAGS 0xc0000000u
#define ONESWEEP_COUNT 0x3fffffffu

// what a tile does while a predecessor's status is not yet published (a host emulation
// yields its thread here)
#if !defined(ONESWEEP_WAIT)
#define ONESWEEP_WAIT() ((void)0)
#endif

// Exclusive prefix sum over the block (ONESWEEP_THREADS values); also returns the total.
__device__ uint onesweepExclusiveScan(uint value, uint &total)
{
    __shared__ uint warpSums[ONESWEEP_WARPS];
    const uint lane = threadIdx.x & 31, warp = threadIdx.x >> 5;
    uint inclusive = warpInclusiveScan(value, lane, 32);
    if (lane == 31) warpSums[warp] = inclusive;
    __syncthreads();
    if (warp == 0) {
        uint s = warpInclusiveScan(lane < ONESWEEP_WARPS ? warpSums[lane] : 0, lane,
                                   ONESWEEP_WARPS);
        if (lane < ONESWEEP_WARPS) warpSums[lane] = s;  // inclusive warp totals
    }
    __syncthreads();
    uint warpBase = warp > 0 ? warpSums[warp - 1] : 0;
    total = warpSums[ONESWEEP_WARPS - 1];
    __syncthreads();  // warpSums may be reused by the next call
    return warpBase + inclusive - value;
}

// The digit of pass `pass` (digits of `digitBits` bits, the last pass's fewer: the key
// bits in use are `keyBits`).
__device__ __forceinline__ uint onesweepDigit(uint key, uint pass, uint digitBits, uint keyBits)
{
    const uint shift = pass * digitBits;
    const uint bits = min(digitBits, keyBits - shift);
    return (key >> shift) & ((1u << bits) - 1u);
}

// hist[pass * ONESWEEP_DIGITS + digit] += the keys' counts (hist zeroed by the host).
// Any number of blocks: each strides over the keys.
extern "C" __global__ void onesweepHistogramD(uint *hist, const uint *keys, uint numKeys,
                                              uint numPasses, uint digitBits, uint keyBits)
{
    __shared__ uint counts[ONESWEEP_MAX_PASSES * ONESWEEP_DIGITS];
    const uint lane = threadIdx.x & 31;
    const uint lower = (1u << lane) - 1u;  // the lanes below this one
    for (uint k = threadIdx.x; k < ONESWEEP_MAX_PASSES * ONESWEEP_DIGITS; k += ONESWEEP_THREADS)
        counts[k] = 0;
    __syncthreads();
    // the loop's bounds are the block's, so that every lane takes part in each match
    for (uint base = blockIdx.x * ONESWEEP_THREADS; base < numKeys;
         base += gridDim.x * ONESWEEP_THREADS) {
        const uint i = base + threadIdx.x;
        const bool valid = i < numKeys;
        const uint key = valid ? keys[i] : 0;
        for (uint pass = 0; pass < numPasses; pass++) {
            // out-of-range threads take a digit no key has, so they match nobody
            uint digit = valid ? onesweepDigit(key, pass, digitBits, keyBits) : ONESWEEP_DIGITS;
            // one shared atomic per distinct digit in the warp: sorted-ish keys share digits
            uint peers = __match_any_sync(0xffffffffu, digit);
            if (valid && (peers & lower) == 0)
                atomicAdd(&counts[pass * ONESWEEP_DIGITS + digit], __popc(peers));
        }
    }
    __syncthreads();
    for (uint k = threadIdx.x; k < numPasses * ONESWEEP_DIGITS; k += ONESWEEP_THREADS)
        if (counts[k]) atomicAdd(&hist[k], counts[k]);
}

// Block `pass`: hist[pass][digit] -> the first output slot of the digit in that pass.
extern "C" __global__ void onesweepScanD(uint *hist)
{
    uint *row = hist + blockIdx.x * ONESWEEP_DIGITS;
    uint total;
    uint start = onesweepExclusiveScan(row[threadIdx.x], total);
    row[threadIdx.x] = start;
}

// One digit pass over keysIn/valuesIn (numKeys) into keysOut/valuesOut. digitStart: this
// pass's row of onesweepScanD; status: this pass's words, numDigits per tile, zeroed;
// tileCounter: this pass's, zeroed; moved(slot, value) is called for every pair written
// (the fused reorder's gather; nothing for a plain pass). Launch: one block of
// ONESWEEP_THREADS per tile.
template <uint ITEMS, class Moved>
__device__ void onesweepPass(uint *keysOut, uint *valuesOut, const uint *keysIn,
                             const uint *valuesIn, uint numKeys, const uint *digitStart,
                             uint *status, uint *tileCounter, uint shift, uint numDigits,
                             Moved moved)
{
    const uint TILE = ONESWEEP_THREADS * ITEMS;
    __shared__ uint tileKeys[TILE];      // the tile in digit order
    __shared__ uint tileValues[TILE];
    __shared__ uint warpCounts[ONESWEEP_WARPS][ONESWEEP_DIGITS];  // then: earlier warps' counts
    __shared__ uint digitFirst[ONESWEEP_DIGITS];  // the digit's first slot within the tile
    __shared__ uint digitOut[ONESWEEP_DIGITS];    // global slot of tile slot 0 of the digit
    __shared__ uint tileShared;
    const uint lane = threadIdx.x & 31, warp = threadIdx.x >> 5, d = threadIdx.x;
    const uint lower = (1u << lane) - 1u;

    if (threadIdx.x == 0) tileShared = atomicAdd(tileCounter, 1u);
    for (uint k = threadIdx.x; k < ONESWEEP_WARPS * ONESWEEP_DIGITS; k += ONESWEEP_THREADS)
        warpCounts[k / ONESWEEP_DIGITS][k % ONESWEEP_DIGITS] = 0;
    __syncthreads();
    const uint tile = tileShared;
    const uint tileStart = tile * TILE;

    // 1. load: warp w holds keys [w * 32 * ITEMS, (w + 1) * 32 * ITEMS) of the tile,
    //    item k of lane l is key w * 32 * ITEMS + 32 k + l (coalesced; input order is
    //    (warp, item, lane)), and rank each among the equal digits before it in its warp
    // digit[k]: the digit (ONESWEEP_DIGITS for no key) in the high half, the key's rank
    // among the equal digits before it in its warp in the low (fewer registers: < 2^16)
    uint key[ITEMS], value[ITEMS], digit[ITEMS];
    const uint warpStart = tileStart + warp * 32 * ITEMS;
#pragma unroll
    for (uint k = 0; k < ITEMS; k++) {
        const uint i = warpStart + k * 32 + lane;
        const bool valid = i < numKeys;
        key[k] = valid ? keysIn[i] : 0;
        value[k] = valid ? valuesIn[i] : 0;
        digit[k] = valid ? (key[k] >> shift) & (numDigits - 1) : ONESWEEP_DIGITS;
    }
#pragma unroll
    for (uint k = 0; k < ITEMS; k++) {
        const uint dk = digit[k];
        const bool valid = dk < ONESWEEP_DIGITS;
        uint peers = __match_any_sync(0xffffffffu, dk);
        uint before = valid ? warpCounts[warp][dk] : 0;
        __syncwarp();  // every lane has read the count before its leader moves it on
        if (valid && (peers & lower) == 0) warpCounts[warp][dk] = before + __popc(peers);
        __syncwarp();
        digit[k] = dk << 16 | (before + __popc(peers & lower));
    }
    __syncthreads();

    // 2. per digit (thread d): the tile's count, and the warps' counts made exclusive
    uint count = 0;
    if (d < numDigits) {
        for (uint w = 0; w < ONESWEEP_WARPS; w++) {
            uint c = warpCounts[w][d];
            warpCounts[w][d] = count;
            count += c;
        }
        // published at once, so that later tiles' look-back can pass over this one
        volatile uint *mine = status + tile * numDigits + d;
        *mine = (tile == 0 ? ONESWEEP_PREFIX : ONESWEEP_AGGREGATE) | count;
    }
    uint tileCount;
    const uint first = onesweepExclusiveScan(count, tileCount);  // digit order in the tile

    // 3. decoupled look-back: the digit's keys in the tiles before this one
    if (d < numDigits) {
        uint earlier = 0;
        if (tile > 0) {
            const volatile uint *words = status + d;
            for (uint t = tile - 1;; t--) {
                uint word = words[t * numDigits];
                while ((word & ONESWEEP_FLAGS) == 0) {
                    ONESWEEP_WAIT();
                    word = words[t * numDigits];
                }
                earlier += word & ONESWEEP_COUNT;
                if (word & ONESWEEP_PREFIX) break;  // tile 0 always ends the walk
            }
            volatile uint *mine = status + tile * numDigits + d;
            *mine = ONESWEEP_PREFIX | (earlier + count);
        }
        digitFirst[d] = first;
        digitOut[d] = digitStart[d] + earlier - first;  // modulo 2^32: a slot once added
    }
    __syncthreads();

    // 4. each key to its slot in digit order in shared memory (stable: earlier warps,
    //    then earlier items of the warp, then lower lanes)
#pragma unroll
    for (uint k = 0; k < ITEMS; k++) {
        const uint dk = digit[k] >> 16;
        if (dk < ONESWEEP_DIGITS) {
            const uint slot = digitFirst[dk] + warpCounts[warp][dk] + (digit[k] & 0xffffu);
            tileKeys[slot] = key[k];
            tileValues[slot] = value[k];
        }
    }
    __syncthreads();

    // 5. the tile in digit order to global memory: consecutive threads, consecutive slots
    for (uint s = threadIdx.x; s < tileCount; s += ONESWEEP_THREADS) {
        const uint k = tileKeys[s];
        const uint out = digitOut[(k >> shift) & (numDigits - 1)] + s;
        keysOut[out] = k;
        const uint v = tileValues[s];
        valuesOut[out] = v;
        moved(out, v);
    }
}

// The pair's payload moved with it: a[out] = aIn[v] and b[out] = bIn[v] (pos and vel in the
// fused reorder; any element type, so that the host emulation can run it).
template <class T>
struct OnesweepGather {
    T *a, *b;
    const T *aIn, *bIn;
    __device__ __forceinline__ void operator()(uint out, uint v) const
    {
        a[out] = aIn[v];
        b[out] = bIn[v];
    }
};

struct OnesweepNothingMoved {
    __device__ __forceinline__ void operator()(uint, uint) const {}
};

// The passes of 1, 4 and 16 keys per thread (tiles of 256, 1024 and 4096 keys): the host
// picks by the key count (radix_plan.onesweep_items). At most 128 registers, so that two
// blocks share a multiprocessor while one waits in its look-back.
#define ONESWEEP_PASS_KERNEL(I)                                                              \
    extern "C" __global__ void __launch_bounds__(ONESWEEP_THREADS, 2) onesweepPass##I##D(    \
        uint *keysOut, uint *valuesOut, const uint *keysIn, const uint *valuesIn,            \
        uint numKeys, const uint *digitStart, uint *status, uint *tileCounter, uint shift,   \
        uint numDigits)                                                                      \
    {                                                                                        \
        onesweepPass<I>(keysOut, valuesOut, keysIn, valuesIn, numKeys, digitStart, status,   \
                        tileCounter, shift, numDigits, OnesweepNothingMoved());              \
    }
ONESWEEP_PASS_KERNEL(1)
ONESWEEP_PASS_KERNEL(4)
ONESWEEP_PASS_KERNEL(16)
#undef ONESWEEP_PASS_KERNEL

// The last pass with the reorder's gather (the sort's last digit: keysOut/valuesOut are the
// sorted hashes and indices), sortedPos/sortedVel as reorderDataAndFindCellStartD writes
// them: the same bits, the state read once and written once as there.
#define ONESWEEP_REORDER_PASS_KERNEL(I)                                                      \
    extern "C" __global__ void __launch_bounds__(ONESWEEP_THREADS, 2)                        \
        onesweepReorderPass##I##D(uint *keysOut, uint *valuesOut, real4 *sortedPos,          \
                                  real4 *sortedVel, const uint *keysIn, const uint *valuesIn,\
                                  const real4 *oldPos, const real4 *oldVel, uint numKeys,    \
                                  const uint *digitStart, uint *status, uint *tileCounter,   \
                                  uint shift, uint numDigits)                                \
    {                                                                                        \
        onesweepPass<I>(keysOut, valuesOut, keysIn, valuesIn, numKeys, digitStart, status,   \
                        tileCounter, shift, numDigits,                                       \
                        OnesweepGather<real4>{sortedPos, sortedVel, oldPos, oldVel});        \
    }
ONESWEEP_REORDER_PASS_KERNEL(1)
ONESWEEP_REORDER_PASS_KERNEL(4)
ONESWEEP_REORDER_PASS_KERNEL(16)
#undef ONESWEEP_REORDER_PASS_KERNEL

#endif  // ONESWEEP_CUH
