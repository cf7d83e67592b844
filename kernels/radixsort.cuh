// Stable least-significant-digit radix sort of (hash, index) pairs over only
// the key bits the grid uses. One pass per digit of up to 8 bits, three
// kernels per pass:
//   radixSortHistogramD  one block per tile: digit counts -> counts[digit][tile]
//   radixSortScanD       one block per digit: exclusive scan of its row over tiles
//   radixSortScatterD    one block per tile: stable rank of each key, scatter
// A tile is RADIX_THREADS * itemsPerThread keys. The host side
// (particles/backends/cuda/sorters.py, RadixSorter) picks the digit width and the items per
// thread (few for few keys, so that small sorts still fill the GPU with tiles) and
// ping-pongs between two buffers.
#ifndef RADIXSORT_CUH
#define RADIXSORT_CUH

#include "warp_scan.cuh"

#define RADIX_THREADS 256                      // threads per block, all kernels
#define RADIX_WARPS (RADIX_THREADS / 32)
#define RADIX_MAX_ITEMS 16                     // keys per thread per tile, at most
#define RADIX_MAX_DIGITS 256                   // 8-bit digits at most

__device__ __forceinline__ uint laneMaskLt()
{
    uint mask;
    asm("mov.u32 %0, %%lanemask_lt;" : "=r"(mask));
    return mask;
}

// Exclusive prefix sum over the block (RADIX_THREADS values); also returns the total.
__device__ uint blockExclusiveScan(uint value, uint &total)
{
    __shared__ uint warpSums[RADIX_WARPS];
    const uint lane = threadIdx.x & 31, warp = threadIdx.x >> 5;

    uint inclusive = warpInclusiveScan(value, lane, 32);
    if (lane == 31) warpSums[warp] = inclusive;
    __syncthreads();
    if (warp == 0) {
        uint s = warpInclusiveScan(lane < RADIX_WARPS ? warpSums[lane] : 0, lane, RADIX_WARPS);
        if (lane < RADIX_WARPS) warpSums[lane] = s;  // inclusive warp totals
    }
    __syncthreads();
    uint warpBase = warp > 0 ? warpSums[warp - 1] : 0;
    total = warpSums[RADIX_WARPS - 1];
    __syncthreads();  // warpSums may be reused by the next call
    return warpBase + inclusive - value;
}

extern "C" __global__ void radixSortHistogramD(uint *counts, const uint *keys, uint numKeys,
                                    uint shift, uint numDigits, uint itemsPerThread)
{
    __shared__ uint histogram[RADIX_MAX_DIGITS];
    const uint tile = blockIdx.x, numTiles = gridDim.x;
    for (uint d = threadIdx.x; d < numDigits; d += RADIX_THREADS) histogram[d] = 0;
    __syncthreads();

    const uint tileStart = tile * RADIX_THREADS * itemsPerThread;
    for (uint item = 0; item < itemsPerThread; item++) {
        uint i = tileStart + item * RADIX_THREADS + threadIdx.x;
        // out-of-range threads take a digit no key has, so they match nobody
        uint digit = i < numKeys ? (keys[i] >> shift) & (numDigits - 1) : RADIX_MAX_DIGITS;
        // one shared atomic per distinct digit in the warp: sorted-ish keys share digits
        uint peers = __match_any_sync(0xffffffffu, digit);
        if (digit != RADIX_MAX_DIGITS && (peers & laneMaskLt()) == 0)
            atomicAdd(&histogram[digit], __popc(peers));
    }
    __syncthreads();
    for (uint d = threadIdx.x; d < numDigits; d += RADIX_THREADS)
        counts[d * numTiles + tile] = histogram[d];
}

// Exclusive scan of counts[digit][0 .. numTiles) in place; digitTotals[digit] = row sum.
extern "C" __global__ void radixSortScanD(uint *counts, uint *digitTotals, uint numTiles)
{
    uint *row = counts + blockIdx.x * numTiles;
    const uint perThread = (numTiles + RADIX_THREADS - 1) / RADIX_THREADS;
    const uint begin = min(threadIdx.x * perThread, numTiles);
    const uint end = min(begin + perThread, numTiles);

    uint sum = 0;
    for (uint t = begin; t < end; t++) sum += row[t];
    uint total;
    uint running = blockExclusiveScan(sum, total);
    for (uint t = begin; t < end; t++) {
        uint c = row[t];
        row[t] = running;
        running += c;
    }
    if (threadIdx.x == 0) digitTotals[blockIdx.x] = total;
}

extern "C" __global__ void radixSortScatterD(uint *keysOut, uint *valuesOut,
                                  const uint *keysIn, const uint *valuesIn, uint numKeys,
                                  const uint *counts, const uint *digitTotals,
                                  uint shift, uint numDigits, uint itemsPerThread)
{
    __shared__ uint digitOffset[RADIX_MAX_DIGITS];       // next output slot of each digit
    __shared__ uint warpDigitBase[RADIX_WARPS][RADIX_MAX_DIGITS];
    const uint tile = blockIdx.x, numTiles = gridDim.x;
    const uint warp = threadIdx.x >> 5;

    // digit d of this tile starts after all smaller digits and after the
    // same digit in earlier tiles
    {
        uint d = threadIdx.x;
        uint totalOfDigit = d < numDigits ? digitTotals[d] : 0;
        uint total;
        uint smallerDigits = blockExclusiveScan(totalOfDigit, total);
        if (d < numDigits) digitOffset[d] = smallerDigits + counts[d * numTiles + tile];
    }

    const uint tileStart = tile * RADIX_THREADS * itemsPerThread;
    const uint digitBits = __ffs(numDigits) - 1;  // numDigits is a power of two
    for (uint item = 0; item < itemsPerThread; item++) {
        __syncthreads();  // previous round's reads of warpDigitBase are done
        // only the digits in use: each warp's row from 0 to numDigits
        for (uint k = threadIdx.x; k < (RADIX_WARPS << digitBits); k += RADIX_THREADS)
            warpDigitBase[k >> digitBits][k & (numDigits - 1)] = 0;
        __syncthreads();

        // keys of this round in input order: warp-major, then lane
        uint i = tileStart + item * RADIX_THREADS + threadIdx.x;
        bool valid = i < numKeys;
        uint key = valid ? keysIn[i] : 0;
        uint digit = valid ? (key >> shift) & (numDigits - 1) : RADIX_MAX_DIGITS;
        uint peers = __match_any_sync(0xffffffffu, digit);
        uint rankInWarp = __popc(peers & laneMaskLt());
        if (valid && rankInWarp == 0) warpDigitBase[warp][digit] = __popc(peers);
        __syncthreads();

        // per digit: exclusive scan of the warp counts, continuing from earlier rounds
        for (uint d = threadIdx.x; d < numDigits; d += RADIX_THREADS) {
            uint running = digitOffset[d];
            for (uint w = 0; w < RADIX_WARPS; w++) {
                uint c = warpDigitBase[w][d];
                warpDigitBase[w][d] = running;
                running += c;
            }
            digitOffset[d] = running;
        }
        __syncthreads();

        if (valid) {
            uint slot = warpDigitBase[warp][digit] + rankInWarp;
            keysOut[slot] = key;
            valuesOut[slot] = valuesIn[i];
        }
    }
}

// The other sort path (particles/backends/cuda/sorters.py, CupySorter): cupy's Thrust
// stable sort leaves the keys sorted in place and the permutation `order`
// (64-bit, as cupy's argsort writes it); this gathers the values into the
// sorted order: valuesOut[i] = valuesIn[order[i]].
extern "C" __global__ void gatherSortedValuesD(uint *valuesOut, const uint *valuesIn,
                                    const unsigned long long *order, uint numKeys)
{
    uint i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= numKeys) return;
    valuesOut[i] = valuesIn[order[i]];
}

#endif  // RADIXSORT_CUH
