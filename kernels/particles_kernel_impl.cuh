// Device code of the uniform-grid particle system (the CUDA Particles sample):
// integrate, grid hashing, reorder/cell start, and DEM collisions; plus
// integrateAndHashD, integrate and hash fused into one pass.
//
// Model flags (RawModule -D options chosen by the scene, particles/scene.py):
//   PARTICLES_COLLIDER  1 (default): collideD adds the collider sphere's force;
//                       0: the term is not compiled in.
//   PARTICLES_SPH_FLOAT64  0 (default): real = float; 1 (SPH scenes of precision
//                       "float64"): real = double, so calcHashD and
//                       reorderDataAndFindCellStartD, which the SPH step launches, read and
//                       write double positions (the DEM kernels stay float)
#ifndef PARTICLES_KERNEL_IMPL_CUH
#define PARTICLES_KERNEL_IMPL_CUH

#ifndef PARTICLES_COLLIDER
#define PARTICLES_COLLIDER 1
#endif
#ifndef PARTICLES_SPH_FLOAT64
#define PARTICLES_SPH_FLOAT64 0
#endif

#include "particles_kernel.cuh"
#include "vector_math.cuh"

// the SPH state's scalar and vectors (SimParams stays float: parameters are float constants)
#if PARTICLES_SPH_FLOAT64
typedef double real;
typedef double3 real3;
typedef dvec4 real4;
#define make_real3 make_double3
#define make_real4 make_dvec4
#else
typedef float real;
typedef float3 real3;
typedef float4 real4;
#define make_real3 make_float3
#define make_real4 make_float4
#endif

// simulation parameters in constant memory (uploaded with RawModule.get_global)
__constant__ SimParams cudaParams;

// Explicit Euler step with the box walls at [-1 + r, 1 - r] on each axis.
__device__ void integrate(float4 &posData, float4 &velData, float deltaTime)
{
    float3 pos = make_float3(posData);
    float3 vel = make_float3(velData);

    vel += cudaParams.gravity * deltaTime;
    vel *= cudaParams.globalDamping;

    pos += vel * deltaTime;

    const float r = cudaParams.particleRadius;
    if (pos.x > 1.0f - r) { pos.x = 1.0f - r; vel.x *= cudaParams.boundaryDamping; }
    if (pos.x < -1.0f + r) { pos.x = -1.0f + r; vel.x *= cudaParams.boundaryDamping; }
    if (pos.y > 1.0f - r) { pos.y = 1.0f - r; vel.y *= cudaParams.boundaryDamping; }
    if (pos.z > 1.0f - r) { pos.z = 1.0f - r; vel.z *= cudaParams.boundaryDamping; }
    if (pos.z < -1.0f + r) { pos.z = -1.0f + r; vel.z *= cudaParams.boundaryDamping; }
    if (pos.y < -1.0f + r) { pos.y = -1.0f + r; vel.y *= cudaParams.boundaryDamping; }

    posData = make_float4(pos, posData.w);
    velData = make_float4(vel, velData.w);
}

// integrate particle `index` in place; returns its new position
__device__ float4 integrateStored(float4 *pos, float4 *vel, uint index, float deltaTime)
{
    float4 p = pos[index];
    float4 v = vel[index];
    integrate(p, v, deltaTime);
    pos[index] = p;
    vel[index] = v;
    return p;
}

extern "C" __global__ void integrateD(float4 *pos, float4 *vel, float deltaTime, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;

    integrateStored(pos, vel, index, deltaTime);
}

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

// calculate address in grid from position; wraps, so grid sides are powers of two
__device__ uint calcGridHash(int3 gridPos)
{
    uint x = (uint)gridPos.x & (cudaParams.gridSize.x - 1);
    uint y = (uint)gridPos.y & (cudaParams.gridSize.y - 1);
    uint z = (uint)gridPos.z & (cudaParams.gridSize.z - 1);
    return __umul24(__umul24(z, cudaParams.gridSize.y), cudaParams.gridSize.x) +
           __umul24(y, cudaParams.gridSize.x) + x;
}

// calculate grid hash value for each particle
extern "C" __global__ void calcHashD(uint *gridParticleHash,   // output
                          uint *gridParticleIndex,  // output
                          const real4 *pos,         // input: positions
                          uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;

    real4 p = pos[index];
    int3 gridPos = calcGridPos(make_real3(p));
    gridParticleHash[index] = calcGridHash(gridPos);
    gridParticleIndex[index] = index;
}

// integrateD then calcHashD in one pass (the same arithmetic, so the same bits):
// the new position is hashed from registers instead of being read back, which
// saves a read of pos and a launch. Its reference twin is integrate_system
// followed by calc_hash (particles/backends/reference.py).
extern "C" __global__ void integrateAndHashD(float4 *pos, float4 *vel,
                                             uint *gridParticleHash,   // output
                                             uint *gridParticleIndex,  // output
                                             float deltaTime, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;

    float4 p = integrateStored(pos, vel, index, deltaTime);
    gridParticleHash[index] = calcGridHash(calcGridPos(make_float3(p)));
    gridParticleIndex[index] = index;
}

// rearrange particle data into sorted order, and find the start of each cell
// in the sorted hash array (cellStart must be 0xffffffff beforehand)
extern "C" __global__ void reorderDataAndFindCellStartD(uint *cellStart,                // output
                                             uint *cellEnd,                  // output
                                             real4 *sortedPos,               // output
                                             real4 *sortedVel,               // output
                                             const uint *gridParticleHash,   // input: sorted hashes
                                             const uint *gridParticleIndex,  // input: sorted indices
                                             const real4 *oldPos,            // input: unsorted
                                             const real4 *oldVel,            // input: unsorted
                                             uint numParticles)
{
    extern __shared__ uint sharedHash[];  // blockDim.x + 1 elements
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    uint hash = 0;

    if (index < numParticles) {
        hash = gridParticleHash[index];
        // the neighbour's hash from shared memory instead of a second global load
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

        uint sortedIndex = gridParticleIndex[index];
        sortedPos[index] = oldPos[sortedIndex];
        sortedVel[index] = oldVel[sortedIndex];
    }
}

// collide two spheres using the DEM spring-dashpot model; coincident centres
// (dist == 0) have no direction and give no force
__device__ float3 collideSpheres(float3 posA, float3 posB, float3 velA, float3 velB,
                                 float radiusA, float radiusB, float attraction)
{
    float3 relPos = posB - posA;
    float dist = length(relPos);
    float collideDist = radiusA + radiusB;

    float3 force = make_float3(0.0f);
    if (dist < collideDist && dist > 0.0f) {
        float3 norm = relPos / dist;
        float3 relVel = velB - velA;
        float3 tanVel = relVel - (dot(relVel, norm) * norm);

        force = -cudaParams.spring * (collideDist - dist) * norm;  // spring
        force += cudaParams.damping * relVel;                       // dashpot
        force += cudaParams.shear * tanVel;                         // tangential shear
        force += attraction * relPos;                               // attraction
    }
    return force;
}

// collide a particle against all other particles in a given cell
__device__ float3 collideCell(int3 gridPos, uint index, float3 pos, float3 vel,
                              const float4 *oldPos, const float4 *oldVel,
                              const uint *cellStart, const uint *cellEnd)
{
    uint gridHash = calcGridHash(gridPos);
    uint startIndex = cellStart[gridHash];

    float3 force = make_float3(0.0f);
    if (startIndex != 0xffffffff) {  // cell is not empty
        uint endIndex = cellEnd[gridHash];
        for (uint j = startIndex; j < endIndex; j++) {
            if (j != index) {
                float3 pos2 = make_float3(oldPos[j]);
                float3 vel2 = make_float3(oldVel[j]);
                force += collideSpheres(pos, pos2, vel, vel2, cudaParams.particleRadius,
                                        cudaParams.particleRadius, cudaParams.attraction);
            }
        }
    }
    return force;
}

extern "C" __global__ void collideD(float4 *newVel,                 // output: unsorted velocities
                         const float4 *oldPos,           // input: sorted positions
                         const float4 *oldVel,           // input: sorted velocities
                         const uint *gridParticleIndex,  // input: sorted particle indices
                         const uint *cellStart, const uint *cellEnd, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;

    float3 pos = make_float3(oldPos[index]);
    float3 vel = make_float3(oldVel[index]);
    int3 gridPos = calcGridPos(pos);

    float3 force = make_float3(0.0f);
    for (int z = -1; z <= 1; z++) {
        for (int y = -1; y <= 1; y++) {
            for (int x = -1; x <= 1; x++) {
                int3 neighbourPos = gridPos + make_int3(x, y, z);
                force += collideCell(neighbourPos, index, pos, vel, oldPos, oldVel, cellStart, cellEnd);
            }
        }
    }

#if PARTICLES_COLLIDER
    // collide with the cursor sphere (at rest, no attraction)
    force += collideSpheres(pos, cudaParams.colliderPos, vel, make_float3(0.0f),
                            cudaParams.particleRadius, cudaParams.colliderRadius, 0.0f);
#endif

    // write new velocity back to the original unsorted location
    uint originalIndex = gridParticleIndex[index];
    newVel[originalIndex] = make_float4(vel + force, 0.0f);
}

#endif  // PARTICLES_KERNEL_IMPL_CUH
