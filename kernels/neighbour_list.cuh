// SPH's neighbour list with a skin (PARTICLES_SPH_NEIGHBOUR_LIST, the fast grid mode's
// option skin): each particle's candidates, the slots of its 27 cells (9 in 2D; cells of at
// least the support and the skin) closer than radius = support (1 + skin), itself included,
// in the cells' walking order (forEachNeighbourCell: z, y, x, then a cell's slots), so that
// the pair kernels walking the list (forEachNeighbour<NeighbourList>) add their terms in the
// cell walk's order, less the candidates between the support and the radius, which they
// skip. Built in three passes, count + scan + fill:
//   sphListCountD         the candidates of each particle
//   scanCellsD, scanCellTotalsD (cellsort.cuh) over numParticles + 1 counts, then
//   sphListOffsetsD       the exclusive scan made whole: offsets[i], offsets[numParticles]
//                         the total (which the host reads to size the list)
//   sphListFillD          each particle's slots from offsets[i] on
// and kept while no fluid particle may have moved more than half the skin since
// (sphListDisplacementD: the largest |x - x_built| + dt_max / 2 |v|, the half step's reach
// included). The host side: SPHSystem (particles/models/sph/system.py), the launches in
// particles/backends/cuda/launches.py; the twins in particles/backends/reference/sph.py.
#ifndef NEIGHBOUR_LIST_CUH
#define NEIGHBOUR_LIST_CUH

#include "sph_step.cuh"
#include "cellsort.cuh"

#if PARTICLES_SPH_NEIGHBOUR_LIST
// whether b is a candidate of a: |a - b| (the minimum image on periodic axes) < radius, the
// length rounded as the pair kernels' (sqrt of (x x + y y) + z z)
__device__ __forceinline__ bool sphListed(real3 a, real3 b, real radius)
{
    real3 d = sphRelPos(a, b);
    return sphSqrt(dot(d, d)) < radius;
}

__device__ __forceinline__ int sphListZRange() { return cudaParams.sphDim == 3 ? 1 : 0; }

// listCount[numParticles] must stay 0 (the scan's last entry becomes the total)
extern "C" __global__ void sphListCountD(uint *listCount, const real4 *sortedPos,
                                         const uint *cellStart, const uint *cellEnd,
                                         real radius, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    real3 pos = make_real3(sortedPos[index]);
    int3 gridPos = calcGridPos(pos);
    uint count = 0;
    forEachNeighbour<1>(gridPos, sphListZRange(), cellStart, cellEnd, [&](uint j) {
        if (sphListed(pos, make_real3(sortedPos[j]), radius)) count++;
    });
    listCount[index] = count;
}

// offsets: scanCellsD's per-tile exclusive scan of numOffsets counts; tileTotals: the tiles'
// bases (scanCellTotalsD)
extern "C" __global__ void sphListOffsetsD(uint *offsets, const uint *tileTotals,
                                           uint numOffsets)
{
    uint k = blockIdx.x * blockDim.x + threadIdx.x;
    if (k >= numOffsets) return;
    offsets[k] += tileTotals[k / CELL_SCAN_TILE];
}

// the same walk as sphListCountD, each candidate's slot written (the host has checked that
// offsets[numParticles] fits the list)
extern "C" __global__ void sphListFillD(uint *list, const uint *offsets, const real4 *sortedPos,
                                        const uint *cellStart, const uint *cellEnd,
                                        real radius, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    real3 pos = make_real3(sortedPos[index]);
    int3 gridPos = calcGridPos(pos);
    uint k = offsets[index];
    forEachNeighbour<1>(gridPos, sphListZRange(), cellStart, cellEnd, [&](uint j) {
        if (sphListed(pos, make_real3(sortedPos[j]), radius)) list[k++] = j;
    });
}

// maxBits[0] = the largest |x - x_built| + halfDt |v| over the fluid particles (the
// minimum image on periodic axes: a wrapped particle has not moved a period), as
// sphOrderedBits (a NaN orders above every number); maxBits zero beforehand. halfDt: half
// the longest step, so that the half state's positions, x + dt / 2 v, are within it too.
// One read per particle, a warp reduction, one atomic per warp; blockDim a multiple of 32.
extern "C" __global__ void sphListDisplacementD(realBits *maxBits, const real4 *pos,
                                                const real4 *posBuilt, const real4 *vel,
                                                const uint *type, real halfDt,
                                                uint numParticles)
{
    realBits most = 0;  // 0 orders below every number
    for (uint i = blockIdx.x * blockDim.x + threadIdx.x; i < numParticles;
         i += blockDim.x * gridDim.x) {
        if (type[i] != SPH_FLUID) continue;
        real3 d = sphRelPos(make_real3(pos[i]), make_real3(posBuilt[i]));
        real3 v = make_real3(vel[i]);
        real moved = sphSqrt(dot(d, d)) + halfDt * sphSqrt(dot(v, v));
        most = max(most, sphOrderedBits(moved));
    }
    for (int offset = 16; offset > 0; offset >>= 1)
        most = max(most, __shfl_xor_sync(0xffffffffu, most, offset));
    if ((threadIdx.x & 31) == 0) atomicMax(&maxBits[0], most);
}
#endif  // PARTICLES_SPH_NEIGHBOUR_LIST

#endif  // NEIGHBOUR_LIST_CUH
