// Host emulation of the fast grid mode's counting sort (kernels/cellsort.cuh), for machines
// without a GPU: each block's threads are std::threads (so the atomics of countCellsD race
// as on the device), __syncthreads a std::barrier over the block, atomicAdd a real atomic.
// Not a substitute for the GPU test; a check of the kernels' logic (barriers, the tiles'
// carries). tests/emulation/test_cellsort_emulated.py drives it.
#include <algorithm>
#include <barrier>
#include <cstring>
#include <functional>
#include <thread>
#include <vector>

#define __device__
#define __forceinline__ inline
#define __global__
#define __shared__ static  // one copy for the block's threads (blocks run one at a time)
typedef unsigned int uint;
struct uint3 { uint x, y, z; };
static thread_local uint3 threadIdx, blockIdx;
static uint3 blockDim, gridDim;
using std::min;

// real.cuh's types, without CUDA's vector headers (its include guard is taken)
#define REAL_CUH
struct float4 { float x, y, z, w; };
typedef float4 real4;

static std::barrier<> *blockBarrier;
inline void __syncthreads() { blockBarrier->arrive_and_wait(); }
inline uint atomicAdd(uint *address, uint value)
{
    return __atomic_fetch_add(address, value, __ATOMIC_RELAXED);
}

#include "kernels/cellsort.cuh"

// one launch: the blocks one after another, each block's threads at once
static void launch(uint blocks, uint threads, const std::function<void()> &kernel)
{
    blockDim = {threads, 1, 1};
    gridDim = {blocks, 1, 1};
    for (uint b = 0; b < blocks; b++) {
        std::barrier<> barrier(threads);
        blockBarrier = &barrier;
        std::vector<std::thread> pool;
        for (uint t = 0; t < threads; t++)
            pool.emplace_back([&, b, t] {
                blockIdx = {b, 0, 0};
                threadIdx = {t, 0, 0};
                kernel();
            });
        for (auto &th : pool) th.join();
    }
}

static uint blocksFor(uint n, uint block) { return (n + block - 1) / block; }

// the CUDA backend's cell_sort (particles/backends/cuda/launches.py), launch by launch
extern "C" void emuCellSort(uint *cellStart, uint *cellEnd, real4 *sortedPos, real4 *sortedVel,
                            uint *gridParticleIndex, uint *sortedId, uint *cellCount,
                            uint *cellRank, uint *tileTotals, const uint *hash,
                            const real4 *oldPos, const real4 *oldVel, const uint *oldId,
                            uint numParticles, uint numCells)
{
    std::memset(cellCount, 0, sizeof(uint) * numCells);
    const uint block = 256;
    launch(blocksFor(numParticles, block), block,
           [&] { countCellsD(cellCount, cellRank, hash, numParticles); });
    const uint tiles = std::max(1u, blocksFor(numCells, CELL_SCAN_TILE));
    launch(tiles, CELL_SCAN_THREADS, [&] { scanCellsD(cellStart, tileTotals, cellCount, numCells); });
    launch(1, CELL_SCAN_THREADS, [&] { scanCellTotalsD(tileTotals, tiles); });
    launch(blocksFor(numCells, block), block,
           [&] { cellRangesD(cellStart, cellEnd, cellCount, tileTotals, numCells); });
    launch(blocksFor(numParticles, block), block,
           [&] { scatterCellsD(sortedPos, sortedVel, gridParticleIndex, sortedId, cellStart,
                               cellRank, hash, oldPos, oldVel, oldId, numParticles); });
}

// scanCellTotalsD alone: more tiles than one pass of the block holds
extern "C" void emuScanTotals(uint *tileTotals, uint numTiles)
{
    launch(1, CELL_SCAN_THREADS, [&] { scanCellTotalsD(tileTotals, numTiles); });
}

extern "C" uint emuCellScanTile() { return CELL_SCAN_TILE; }
extern "C" uint emuCellScanThreads() { return CELL_SCAN_THREADS; }
