// Stable LSD radix sort of (hash, index) pairs in one block, for small sorts
// (at most RADIX_BLOCK_MAX_KEYS keys): one launch instead of radixsort.cuh's three per
// digit, for sorts so small that the launches, not the keys, take the time. Thread t owns
// the keys [t * items, (t + 1) * items); per 4-bit digit:
//   1. count its keys' digits into its own column of counts[digit][thread];
//   2. exclusive scan of counts in (digit, thread) order: each key's slot, stable since
//      a thread's keys are contiguous and in order;
//   3. scatter its keys and values to the other buffer.
// The two buffers ping-pong in global memory (L2 holds them at this size); the host
// (BlockRadixSorter in particles/backends/cuda/sorters.py) knows from the pass count which holds
// the result. Only shuffles and barriers: tests/emulation/emu_block.cpp runs it on the host.
#ifndef RADIXSORT_BLOCK_CUH
#define RADIXSORT_BLOCK_CUH

#include "warp_scan.cuh"

#define RADIX_BLOCK_THREADS 1024
#define RADIX_BLOCK_WARPS (RADIX_BLOCK_THREADS / 32)
#define RADIX_BLOCK_DIGIT_BITS 4
#define RADIX_BLOCK_DIGITS (1 << RADIX_BLOCK_DIGIT_BITS)
#define RADIX_BLOCK_MAX_KEYS 16384  // so that every count fits an unsigned short

// Exclusive prefix sum over the RADIX_BLOCK_THREADS threads' values.
__device__ uint radixBlockExclusiveScan(uint value)
{
    __shared__ uint warpSums[RADIX_BLOCK_WARPS];
    const uint lane = threadIdx.x & 31, warp = threadIdx.x >> 5;
    uint inclusive = warpInclusiveScan(value, lane, 32);
    if (lane == 31) warpSums[warp] = inclusive;
    __syncthreads();
    if (warp == 0)  // RADIX_BLOCK_WARPS == 32: one per lane; inclusive warp totals
        warpSums[lane] = warpInclusiveScan(warpSums[lane], lane, 32);
    __syncthreads();
    uint warpBase = warp > 0 ? warpSums[warp - 1] : 0;
    __syncthreads();  // warpSums is reused by the next pass
    return warpBase + inclusive - value;
}

// keys/values: the input, and the result after an even number of passes;
// altKeys/altValues: the other buffer (the result after an odd number).
// Launch: one block of RADIX_BLOCK_THREADS threads; numKeys <= RADIX_BLOCK_MAX_KEYS.
extern "C" __global__ void radixSortBlockD(uint *keys, uint *values, uint *altKeys,
                                           uint *altValues, uint numKeys, uint keyBits)
{
    __shared__ unsigned short counts[RADIX_BLOCK_DIGITS * RADIX_BLOCK_THREADS];
    const uint t = threadIdx.x;
    const uint items = (numKeys + RADIX_BLOCK_THREADS - 1) / RADIX_BLOCK_THREADS;
    const uint begin = min(t * items, numKeys), end = min(begin + items, numKeys);
    uint *srcKeys = keys, *srcValues = values, *dstKeys = altKeys, *dstValues = altValues;
    for (uint shift = 0; shift < keyBits; shift += RADIX_BLOCK_DIGIT_BITS) {
        // 1. this thread's digit counts, in its own column
        for (uint d = 0; d < RADIX_BLOCK_DIGITS; d++) counts[d * RADIX_BLOCK_THREADS + t] = 0;
        for (uint i = begin; i < end; i++)
            counts[((srcKeys[i] >> shift) & (RADIX_BLOCK_DIGITS - 1)) * RADIX_BLOCK_THREADS + t]++;
        __syncthreads();
        // 2. exclusive scan in (digit, thread) order; thread t scans entries
        //    [t * DIGITS, (t + 1) * DIGITS) of the flattened counts
        uint sum = 0;
        for (uint k = 0; k < RADIX_BLOCK_DIGITS; k++) sum += counts[t * RADIX_BLOCK_DIGITS + k];
        uint slot = radixBlockExclusiveScan(sum);
        for (uint k = 0; k < RADIX_BLOCK_DIGITS; k++) {
            uint c = counts[t * RADIX_BLOCK_DIGITS + k];
            counts[t * RADIX_BLOCK_DIGITS + k] = (unsigned short)slot;
            slot += c;
        }
        __syncthreads();
        // 3. scatter, in key order within the thread
        for (uint i = begin; i < end; i++) {
            uint key = srcKeys[i];
            uint c = ((key >> shift) & (RADIX_BLOCK_DIGITS - 1)) * RADIX_BLOCK_THREADS + t;
            uint to = counts[c];
            counts[c] = (unsigned short)(to + 1);
            dstKeys[to] = key;
            dstValues[to] = srcValues[i];
        }
        __syncthreads();  // the scatter's writes are the next pass's input
        uint *k = srcKeys, *v = srcValues;
        srcKeys = dstKeys; srcValues = dstValues;
        dstKeys = k; dstValues = v;
    }
}

#endif  // RADIXSORT_BLOCK_CUH
