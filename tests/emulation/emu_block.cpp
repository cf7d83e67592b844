// Host emulation of the one-block radix sort (kernels/radixsort_block.cuh), for machines
// without a GPU: every CUDA thread of the block is a std::thread, __syncthreads a
// std::barrier over the block, a warp shuffle an exchange through per-warp slots between
// two barriers of the warp. Not a substitute for the GPU test; a check of the kernel's
// logic (its barriers included). tests/emulation/test_radix_block_emulated.py drives it.
#include <algorithm>
#include <barrier>
#include <thread>
#include <vector>

#define __device__
#define __forceinline__ inline
#define __global__
#define __shared__ static  // one copy for the block's threads
typedef unsigned int uint;
struct uint3 { uint x, y, z; };
static thread_local uint3 threadIdx;
using std::min;

static std::barrier<> *blockBarrier;
static std::vector<std::barrier<> *> warpBarriers;
static uint warpSlots[32][32];

inline void __syncthreads() { blockBarrier->arrive_and_wait(); }

inline uint __shfl_up_sync(uint, uint value, int offset)
{
    const uint lane = threadIdx.x & 31, warp = threadIdx.x >> 5;
    warpSlots[warp][lane] = value;
    warpBarriers[warp]->arrive_and_wait();
    uint out = lane >= (uint)offset ? warpSlots[warp][lane - offset] : value;
    warpBarriers[warp]->arrive_and_wait();  // the slots are written again by the next shuffle
    return out;
}

#include "kernels/radixsort_block.cuh"

// One launch of radixSortBlockD: one block of RADIX_BLOCK_THREADS threads.
extern "C" void emuRadixSortBlock(uint *keys, uint *values, uint *altKeys, uint *altValues,
                                  uint numKeys, uint keyBits)
{
    std::barrier<> block(RADIX_BLOCK_THREADS);
    blockBarrier = &block;
    warpBarriers.clear();
    for (int w = 0; w < RADIX_BLOCK_WARPS; w++) warpBarriers.push_back(new std::barrier<>(32));
    std::vector<std::thread> threads;
    for (uint t = 0; t < RADIX_BLOCK_THREADS; t++)
        threads.emplace_back([=] {
            threadIdx = {t, 0, 0};
            radixSortBlockD(keys, values, altKeys, altValues, numKeys, keyBits);
        });
    for (auto &th : threads) th.join();
    for (auto *b : warpBarriers) delete b;
    warpBarriers.clear();
}

extern "C" uint emuRadixBlockMaxKeys() { return RADIX_BLOCK_MAX_KEYS; }
extern "C" uint emuRadixBlockDigitBits() { return RADIX_BLOCK_DIGIT_BITS; }
