// findCellStartD: the cell half of reorderDataAndFindCellStartD, for a sort whose last pass
// has already written pos and vel in sorted order (onesweepReorderPass<I>D, onesweep.cuh).
// It reads only the sorted keys; the host (particles/backends/cuda/launches.py,
// find_cell_start) sets cellStart to 0xffffffff first, as for the reorder. The twin:
// find_cell_ranges (particles/backends/reference/grid.py).
#ifndef CELLSTART_CUH
#define CELLSTART_CUH

#define FIND_CELL_THREADS 256  // threads per block (the host launches this many)

// the start and end of each cell in the sorted hashes: the reorder's own code, with a
// block of a fixed size (its neighbour's hash from shared memory instead of a second load)
extern "C" __global__ void __launch_bounds__(FIND_CELL_THREADS)
    findCellStartD(uint *cellStart,               // output
                   uint *cellEnd,                 // output
                   const uint *gridParticleHash,  // input: sorted hashes
                   uint numParticles)
{
    __shared__ uint sharedHash[FIND_CELL_THREADS + 1];
    uint index = blockIdx.x * FIND_CELL_THREADS + threadIdx.x;
    uint hash = 0;

    if (index < numParticles) {
        hash = gridParticleHash[index];
        sharedHash[threadIdx.x + 1] = hash;
        if (index > 0 && threadIdx.x == 0) sharedHash[0] = gridParticleHash[index - 1];
    }
    __syncthreads();

    if (index < numParticles) {
        if (index == 0 || hash != sharedHash[threadIdx.x]) {
            cellStart[hash] = index;
            if (index > 0) cellEnd[sharedHash[threadIdx.x]] = index;
        }
        if (index == numParticles - 1) cellEnd[hash] = index + 1;
    }
}

#endif  // CELLSTART_CUH
