// Device code of the uniform-grid particle system (the CUDA Particles sample):
// integrate, grid hashing, reorder/cell start, and DEM collisions; plus
// integrateAndHashD, integrate and hash fused into one pass. The model flags it reads
// (PARTICLES_COLLIDER, PARTICLES_SPH_FLOAT64, PARTICLES_DEM_PERIODIC) and their defaults:
// model_flags.cuh.
#ifndef PARTICLES_KERNEL_IMPL_CUH
#define PARTICLES_KERNEL_IMPL_CUH

#include "model_flags.cuh"
#include "particles_kernel.cuh"
#include "vector_math.cuh"
#include "real.cuh"

// simulation parameters in constant memory (uploaded with RawModule.get_global)
__constant__ SimParams cudaParams;

#if PARTICLES_DEM_PERIODIC
// One axis of the box: periodic (period P = 2 > 0, the box [-1, 1) with origin -1): the
// coordinate wrapped into [origin, origin + P); else the sample's walls at -1 + r, 1 - r.
__device__ __forceinline__ void demWallOrWrap(float &p, float &v, float P, float origin, float r)
{
    if (P > 0.0f) {
        p -= P * floorf((p - origin) / P);
        return;
    }
    if (p > 1.0f - r) { p = 1.0f - r; v *= cudaParams.boundaryDamping; }
    if (p < -1.0f + r) { p = -1.0f + r; v *= cudaParams.boundaryDamping; }
}

// b's image nearest a on a periodic axis (period P > 0): b itself when |b - a| < P / 2
__device__ __forceinline__ float demImage(float b, float a, float P)
{
    return P > 0.0f ? b - P * rintf((b - a) / P) : b;
}
#endif

// Explicit Euler step with the box walls at [-1 + r, 1 - r] on each axis.
__device__ void integrate(float4 &posData, float4 &velData, float deltaTime)
{
    float3 pos = make_float3(posData);
    float3 vel = make_float3(velData);

    vel += cudaParams.gravity * deltaTime;
    vel *= cudaParams.globalDamping;

    pos += vel * deltaTime;

    const float r = cudaParams.particleRadius;
#if PARTICLES_DEM_PERIODIC
    // a periodic axis wraps into [-1, 1); the others bounce as below (the axes are
    // independent, so the order of the walls does not change a bit)
    demWallOrWrap(pos.x, vel.x, cudaParams.sphPeriodX, cudaParams.worldOrigin.x, r);
    demWallOrWrap(pos.y, vel.y, cudaParams.sphPeriodY, cudaParams.worldOrigin.y, r);
    demWallOrWrap(pos.z, vel.z, cudaParams.sphPeriodZ, cudaParams.worldOrigin.z, r);
#else
    if (pos.x > 1.0f - r) { pos.x = 1.0f - r; vel.x *= cudaParams.boundaryDamping; }
    if (pos.x < -1.0f + r) { pos.x = -1.0f + r; vel.x *= cudaParams.boundaryDamping; }
    if (pos.y > 1.0f - r) { pos.y = 1.0f - r; vel.y *= cudaParams.boundaryDamping; }
    if (pos.z > 1.0f - r) { pos.z = 1.0f - r; vel.z *= cudaParams.boundaryDamping; }
    if (pos.z < -1.0f + r) { pos.z = -1.0f + r; vel.z *= cudaParams.boundaryDamping; }
    if (pos.y < -1.0f + r) { pos.y = -1.0f + r; vel.y *= cudaParams.boundaryDamping; }
#endif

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

// calcGridPos, calcGridHash and the neighbour loop, which read cudaParams
#include "neighbours.cuh"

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
// followed by calc_hash (particles/backends/reference/dem.py).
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
// (dist == 0) have no direction and give no force. velB() gives B's velocity: it is
// called only for a pair that overlaps, so that collideCell loads a neighbour's
// velocity only then (the arithmetic and its order are the same either way)
template <class VelB>
__device__ __forceinline__ float3 collideSpheresWith(float3 posA, float3 posB, float3 velA,
                                                     VelB velB, float radiusA, float radiusB,
                                                     float attraction)
{
    float3 relPos = posB - posA;
    float dist = length(relPos);
    float collideDist = radiusA + radiusB;

    float3 force = make_float3(0.0f);
    if (dist < collideDist && dist > 0.0f) {
        float3 norm = relPos / dist;
        float3 relVel = velB() - velA;
        float3 tanVel = relVel - (dot(relVel, norm) * norm);

        force = -cudaParams.spring * (collideDist - dist) * norm;  // spring
        force += cudaParams.damping * relVel;                       // dashpot
        force += cudaParams.shear * tanVel;                         // tangential shear
        force += attraction * relPos;                               // attraction
    }
    return force;
}

// the sample's collideSpheres, B's velocity given
__device__ float3 collideSpheres(float3 posA, float3 posB, float3 velA, float3 velB,
                                 float radiusA, float radiusB, float attraction)
{
    return collideSpheresWith(posA, posB, velA, [&] { return velB; }, radiusA, radiusB,
                              attraction);
}

// collide a particle against all other particles of one cell (sorted indices [start, end)).
// The sorted arrays are read-only for the whole of collideD (written by the reorder
// before it): __ldg takes the read-only cache path, and a neighbour's velocity is loaded
// only where it overlaps (most candidates of the 27 cells do not)
__device__ float3 collideCell(uint start, uint end, uint index, float3 pos, float3 vel,
                              const float4 *__restrict__ oldPos,
                              const float4 *__restrict__ oldVel)
{
    float3 force = make_float3(0.0f);
    for (uint j = start; j < end; j++) {
        if (j != index) {
            float3 pos2 = make_float3(__ldg(&oldPos[j]));
#if PARTICLES_DEM_PERIODIC
            // a neighbour across a periodic face (its cell found by the hash's wrap) at
            // its image next to pos
            pos2.x = demImage(pos2.x, pos.x, cudaParams.sphPeriodX);
            pos2.y = demImage(pos2.y, pos.y, cudaParams.sphPeriodY);
            pos2.z = demImage(pos2.z, pos.z, cudaParams.sphPeriodZ);
#endif
            force += collideSpheresWith(pos, pos2, vel,
                                        [&] { return make_float3(__ldg(&oldVel[j])); },
                                        cudaParams.particleRadius, cudaParams.particleRadius,
                                        cudaParams.attraction);
        }
    }
    return force;
}

// The inputs are read-only here (const __restrict__: no output aliases them), the cell
// ranges read through the read-only cache (forEachNeighbourCell<1, true>)
extern "C" __global__ void collideD(float4 *__restrict__ newVel,  // output: unsorted velocities
                         const float4 *__restrict__ oldPos,           // input: sorted positions
                         const float4 *__restrict__ oldVel,           // input: sorted velocities
                         const uint *__restrict__ gridParticleIndex,  // input: sorted indices
                         const uint *__restrict__ cellStart, const uint *__restrict__ cellEnd,
                         uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;

    float3 pos = make_float3(__ldg(&oldPos[index]));
    float3 vel = make_float3(__ldg(&oldVel[index]));
    int3 gridPos = calcGridPos(pos);

    // each of the 27 cells' forces summed on its own, then added to the total: the
    // sample's order of additions, which the reference's collide repeats
    float3 force = make_float3(0.0f);
    forEachNeighbourCell<1, true>(gridPos, 1, cellStart, cellEnd, [&](uint start, uint end) {
        force += collideCell(start, end, index, pos, vel, oldPos, oldVel);
    });

#if PARTICLES_COLLIDER
    // collide with the cursor sphere (at rest, no attraction)
    float3 collider = cudaParams.colliderPos;
#if PARTICLES_DEM_PERIODIC
    // the sphere repeats with the box: its image nearest pos, as a neighbour's
    collider.x = demImage(collider.x, pos.x, cudaParams.sphPeriodX);
    collider.y = demImage(collider.y, pos.y, cudaParams.sphPeriodY);
    collider.z = demImage(collider.z, pos.z, cudaParams.sphPeriodZ);
#endif
    force += collideSpheres(pos, collider, vel, make_float3(0.0f),
                            cudaParams.particleRadius, cudaParams.colliderRadius, 0.0f);
#endif

    // write new velocity back to the original unsorted location
    uint originalIndex = __ldg(&gridParticleIndex[index]);
    newVel[originalIndex] = make_float4(vel + force, 0.0f);
}

#endif  // PARTICLES_KERNEL_IMPL_CUH
