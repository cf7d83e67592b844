// Simulation parameters shared by the host (particles/params.py mirrors this
// struct as a ctypes.Structure) and the device (__constant__ cudaParams).
// Field order and types follow the CUDA Particles sample; new fields go at
// the end so the sample's prefix keeps its layout.
#ifndef PARTICLES_KERNEL_CUH
#define PARTICLES_KERNEL_CUH

#if !defined(__CUDACC_RTC__)
#include <vector_types.h>  // float3, uint3 for host compilers; NVRTC has them built in
#endif

typedef unsigned int uint;

struct SimParams {
    float3 colliderPos;
    float colliderRadius;

    float3 gravity;
    float globalDamping;
    float particleRadius;

    uint3 gridSize;
    uint numCells;
    float3 worldOrigin;
    float3 cellSize;

    uint numBodies;
    uint maxParticlesPerCell;

    float spring;
    float damping;
    float shear;
    float attraction;
    float boundaryDamping;
};

// Every field in declaration order, for the layout probes (the host program in
// tests/ and reportSimParamsLayoutD) that prove params.py agrees with this header.
#define SIMPARAMS_FIELDS(FIELD) \
    FIELD(colliderPos)          \
    FIELD(colliderRadius)       \
    FIELD(gravity)              \
    FIELD(globalDamping)        \
    FIELD(particleRadius)       \
    FIELD(gridSize)             \
    FIELD(numCells)             \
    FIELD(worldOrigin)          \
    FIELD(cellSize)             \
    FIELD(numBodies)            \
    FIELD(maxParticlesPerCell)  \
    FIELD(spring)               \
    FIELD(damping)              \
    FIELD(shear)                \
    FIELD(attraction)           \
    FIELD(boundaryDamping)

#endif  // PARTICLES_KERNEL_CUH
