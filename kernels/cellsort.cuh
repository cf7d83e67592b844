// The fast grid mode's neighbour search: a counting sort into cells that yields the cell
// ranges directly (Hoetzlein, "Fast Fixed-Radius Nearest Neighbors", GTC 2014), in place
// of the radix sort and reorderDataAndFindCellStartD of the exact mode:
//   countCellsD      particles per cell (atomicAdd), each particle's rank in its cell
//   scanCellsD       one block per tile of cells: exclusive scan of the counts in the tile
//   scanCellTotalsD  one block: exclusive scan of the tiles' totals, in place
//   cellRangesD      cellStart = scan (0xffffffff for an empty cell), cellEnd = scan + count
//   scatterCellsD    each particle to its slot, pos, vel and its id moved with it
// The order within a cell is the atomics' (it may differ from run to run); the ranges are
// those of the stable sort. The pair kernels read the ranges as they read the exact mode's.
// The host side: particles/backends/cuda/launches.py (cell_sort), the plan's constants in
// particles/backends/cellsort_plan.py; the twin: particles/backends/reference/grid.py.
#ifndef CELLSORT_CUH
#define CELLSORT_CUH

#include "real.cuh"

#define CELL_SCAN_THREADS 256                                // threads of the scan kernels
#define CELL_SCAN_ITEMS 8                                    // cells per thread
#define CELL_SCAN_TILE (CELL_SCAN_THREADS * CELL_SCAN_ITEMS)  // cells per block of scanCellsD
#define CELL_EMPTY 0xffffffffu

// Exclusive prefix sum over the block's CELL_SCAN_THREADS values through shared memory
// (Kogge-Stone); also returns the total. Every thread of the block must call it.
__device__ uint cellBlockScan(uint value, uint &total)
{
    __shared__ uint sums[CELL_SCAN_THREADS];
    const uint t = threadIdx.x;
    sums[t] = value;
    __syncthreads();
    for (uint offset = 1; offset < CELL_SCAN_THREADS; offset <<= 1) {
        uint add = t >= offset ? sums[t - offset] : 0;
        __syncthreads();
        sums[t] += add;
        __syncthreads();
    }
    total = sums[CELL_SCAN_THREADS - 1];
    uint out = sums[t] - value;
    __syncthreads();  // sums may be written again by the next call
    return out;
}

// cellCount must be zero beforehand; the atomic's old value is the particle's slot in its cell
extern "C" __global__ void countCellsD(uint *cellCount,               // output: per cell
                                       uint *cellRank,                // output: per particle
                                       const uint *gridParticleHash,  // input: unsorted
                                       uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    cellRank[index] = atomicAdd(&cellCount[gridParticleHash[index]], 1u);
}

// block b: the exclusive scan of cells b * CELL_SCAN_TILE .. (b + 1) * CELL_SCAN_TILE - 1
// into cellStart (relative to the tile), the tile's total into tileTotals[b]
extern "C" __global__ void scanCellsD(uint *cellStart, uint *tileTotals, const uint *cellCount,
                                      uint numCells)
{
    const uint first = blockIdx.x * CELL_SCAN_TILE + threadIdx.x * CELL_SCAN_ITEMS;
    uint counts[CELL_SCAN_ITEMS];
    uint sum = 0;
    for (uint k = 0; k < CELL_SCAN_ITEMS; k++) {
        counts[k] = first + k < numCells ? cellCount[first + k] : 0;
        sum += counts[k];
    }
    uint total;
    uint running = cellBlockScan(sum, total);
    for (uint k = 0; k < CELL_SCAN_ITEMS; k++) {
        if (first + k < numCells) cellStart[first + k] = running;
        running += counts[k];
    }
    if (threadIdx.x == 0) tileTotals[blockIdx.x] = total;
}

// one block: tileTotals becomes its exclusive scan, CELL_SCAN_TILE tiles at a time
extern "C" __global__ void scanCellTotalsD(uint *tileTotals, uint numTiles)
{
    uint carry = 0;
    for (uint base = 0; base < numTiles; base += CELL_SCAN_TILE) {
        const uint first = base + threadIdx.x * CELL_SCAN_ITEMS;
        uint values[CELL_SCAN_ITEMS];
        uint sum = 0;
        for (uint k = 0; k < CELL_SCAN_ITEMS; k++) {
            values[k] = first + k < numTiles ? tileTotals[first + k] : 0;
            sum += values[k];
        }
        uint total;
        uint running = carry + cellBlockScan(sum, total);
        for (uint k = 0; k < CELL_SCAN_ITEMS; k++) {
            if (first + k < numTiles) tileTotals[first + k] = running;
            running += values[k];
        }
        carry += total;
    }
}

// the ranges the pair kernels read: an empty cell's start is CELL_EMPTY, its end its scan
extern "C" __global__ void cellRangesD(uint *cellStart, uint *cellEnd, const uint *cellCount,
                                       const uint *tileTotals, uint numCells)
{
    uint cell = blockIdx.x * blockDim.x + threadIdx.x;
    if (cell >= numCells) return;
    uint start = cellStart[cell] + tileTotals[cell / CELL_SCAN_TILE];
    uint count = cellCount[cell];
    cellEnd[cell] = start + count;
    cellStart[cell] = count > 0 ? start : CELL_EMPTY;
}

// each particle to slot cellStart[its cell] + its rank: pos and vel in cell order, the slot's
// old index (gridParticleIndex, as the exact mode's sorted indices) and its global id
extern "C" __global__ void scatterCellsD(real4 *sortedPos,             // output
                                         real4 *sortedVel,             // output
                                         uint *gridParticleIndex,      // output: per slot
                                         uint *sortedId,               // output: per slot
                                         const uint *cellStart,
                                         const uint *cellRank,
                                         const uint *gridParticleHash,
                                         const real4 *oldPos,
                                         const real4 *oldVel,
                                         const uint *oldId,
                                         uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    uint slot = cellStart[gridParticleHash[index]] + cellRank[index];
    sortedPos[slot] = oldPos[index];
    sortedVel[slot] = oldVel[index];
    gridParticleIndex[slot] = index;
    sortedId[slot] = oldId[index];
}

#endif  // CELLSORT_CUH
