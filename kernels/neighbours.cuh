// The uniform grid on the device: a position's cell (calcGridPos), a cell's hash
// (calcGridHash), and the one neighbour loop that every pair kernel uses (collideD,
// Densidad_updateD, wallPressureD, collideSPHD), so that they all visit the same cells in
// the same order as their NumPy twins (particles/backends/reference/grid.py,
// neighbour_cells). Reads cudaParams: particles_kernel_impl.cuh includes it after the
// declaration.
#ifndef NEIGHBOURS_CUH
#define NEIGHBOURS_CUH

#include "model_flags.cuh"
#include "vector_math.cuh"

// calculate position in uniform grid (float -> int saturates, NaN gives 0)
__device__ int3 calcGridPos(float3 p)
{
    int3 gridPos;
    gridPos.x = (int)floorf((p.x - cudaParams.worldOrigin.x) / cudaParams.cellSize.x);
    gridPos.y = (int)floorf((p.y - cudaParams.worldOrigin.y) / cudaParams.cellSize.y);
    gridPos.z = (int)floorf((p.z - cudaParams.worldOrigin.z) / cudaParams.cellSize.z);
    return gridPos;
}

#if PARTICLES_SPH_FLOAT64
// the same in double for a double state (origin and cell size converted exactly)
__device__ int3 calcGridPos(double3 p)
{
    int3 gridPos;
    gridPos.x = (int)floor((p.x - cudaParams.worldOrigin.x) / cudaParams.cellSize.x);
    gridPos.y = (int)floor((p.y - cudaParams.worldOrigin.y) / cudaParams.cellSize.y);
    gridPos.z = (int)floor((p.z - cudaParams.worldOrigin.z) / cudaParams.cellSize.z);
    return gridPos;
}
#endif

// calculate address in grid from position; wraps, so grid sides are powers of two. The
// sample's 24-bit multiplies hold 2^24 cells; a grid of more (PARTICLES_WIDE_HASH, set for
// it; SPH's cells of half the support, PARTICLES_SPH_STENCIL = 2) multiplies in 32 bits:
// the same keys below 2^24 cells
__device__ uint calcGridHash(int3 gridPos)
{
    uint x = (uint)gridPos.x & (cudaParams.gridSize.x - 1);
    uint y = (uint)gridPos.y & (cudaParams.gridSize.y - 1);
    uint z = (uint)gridPos.z & (cudaParams.gridSize.z - 1);
#if PARTICLES_WIDE_HASH || PARTICLES_SPH_STENCIL > 1
    return (z * cudaParams.gridSize.y + y) * cudaParams.gridSize.x + x;
#else
    return __umul24(__umul24(z, cudaParams.gridSize.y), cudaParams.gridSize.x) +
           __umul24(y, cudaParams.gridSize.x) + x;
#endif
}

// The neighbour cells of the cell gridPos: gridPos + (x, y, z) with z outer from -zRange
// to zRange, then y, then x, each from -R to R (R = 1: 27 cells, 9 with zRange = 0, a 2D
// scene; R = 2, SPH's cells of half the support: 125 cells, 25 in 2D).
// Each cell is found through calcGridHash's wrap, so a periodic z (gridSize.z cells of
// one period) reaches the cells across the seam. Empty cells (cellStart = 0xffffffff) are
// skipped; for each other one cell(start, end) is called with its sorted indices
// [start, end). A caller that sums per cell (collideD) does it in `cell`; skipping an
// empty cell drops only an addition of +0, which leaves a sum started at +0 unchanged.
// READ_ONLY: the ranges loaded through the read-only cache (__ldg), for a kernel in which
// nothing writes them (collideD); the same values either way.
template <int R = 1, bool READ_ONLY = false, class Cell>
__device__ __forceinline__ void forEachNeighbourCell(int3 gridPos, int zRange,
                                                     const uint *cellStart, const uint *cellEnd,
                                                     Cell cell)
{
    for (int z = -zRange; z <= zRange; z++) {
        for (int y = -R; y <= R; y++) {
            for (int x = -R; x <= R; x++) {
                uint gridHash = calcGridHash(gridPos + make_int3(x, y, z));
                uint startIndex = READ_ONLY ? __ldg(&cellStart[gridHash]) : cellStart[gridHash];
                if (startIndex == 0xffffffff) continue;  // cell is empty
                cell(startIndex, READ_ONLY ? __ldg(&cellEnd[gridHash]) : cellEnd[gridHash]);
            }
        }
    }
}

// pair(j) for every particle j of the neighbour cells, in the cells' order, then the
// particles' within a cell; the particle itself is among them (callers that must, skip it).
template <int R = 1, class Pair>
__device__ __forceinline__ void forEachNeighbour(int3 gridPos, int zRange,
                                                 const uint *cellStart, const uint *cellEnd,
                                                 Pair pair)
{
    forEachNeighbourCell<R>(gridPos, zRange, cellStart, cellEnd, [&](uint start, uint end) {
        for (uint j = start; j < end; j++) pair(j);
    });
}

#if PARTICLES_SPH_NEIGHBOUR_LIST
// The list variant, chosen at compile time by a type as the template argument (SPH_STENCIL
// is NeighbourList under PARTICLES_SPH_NEIGHBOUR_LIST), so the pair kernels' bodies stay as
// they are: pair(j) for each slot of the particle's list, in the order it was built
// (neighbour_list.cuh: the cells' walking order, candidates beyond the support and a skin
// left out). (list, offsets) come in the place of (cellStart, cellEnd): the particle's
// slots are list[offsets[i]] .. list[offsets[i + 1] - 1]; gridPos and zRange are not read.
// The calling kernel's thread is the particle's slot i, as in every SPH pair kernel.
struct NeighbourList {};

template <class List, class Pair>
__device__ __forceinline__ void forEachNeighbour(int3, int, const uint *list,
                                                 const uint *offsets, Pair pair)
{
    const uint i = blockIdx.x * blockDim.x + threadIdx.x;
    const uint end = offsets[i + 1];
    for (uint k = offsets[i]; k < end; k++) pair(list[k]);
}
#endif

#endif  // NEIGHBOURS_CUH
