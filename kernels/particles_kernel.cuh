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

    // ---- SPH (SI units; used only by the SPH headers, sph_*.cuh) ----
    uint sphDim;           // 2 (x-y plane, z = 0) or 3
    uint sphKernel;        // 0 Lucy quartic (thesis), 1 cubic spline, 2 Wendland C2
    uint sphEos;           // 0 linear (thesis 2.8), 1 Tait
    float sphH;            // smoothing length h (m)
    float sphSupport;      // kernel support radius: h (Lucy) or 2h (m)
    float sphKernelConst;  // alpha_d, the kernel's normalisation constant
    float restDensity;     // rho_0 (kg/m^3)
    float soundSpeed;      // c0 = Cs (m/s)
    float taitGamma;       // gamma of Tait's equation
    float taitB;           // B = c0^2 rho_0 / gamma (Pa)
    float viscAlpha;       // Monaghan artificial viscosity alpha
    float deltaSPH;        // density diffusion coefficient delta
    float sphEta2;         // eta^2 = 0.01 h^2, regularises 1/r^2
    uint sphWallNoSlip;    // 1: walls mirror the fluid velocity in the viscous term (no-slip)
    float sphLaminarNu;    // kinematic viscosity nu_0 of the laminar term (m^2/s), 0: none
    float sphPeriodZ;      // period of z (m) for a periodic slab, 0: not periodic
    float sphPeriodX;      // period of x (m), 0: not periodic (PARTICLES_SPH_PERIODIC)
    float sphPeriodY;      // period of y (m), 0: not periodic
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
    FIELD(boundaryDamping)      \
    FIELD(sphDim)               \
    FIELD(sphKernel)            \
    FIELD(sphEos)               \
    FIELD(sphH)                 \
    FIELD(sphSupport)           \
    FIELD(sphKernelConst)       \
    FIELD(restDensity)          \
    FIELD(soundSpeed)           \
    FIELD(taitGamma)            \
    FIELD(taitB)                \
    FIELD(viscAlpha)            \
    FIELD(deltaSPH)             \
    FIELD(sphEta2)              \
    FIELD(sphWallNoSlip)        \
    FIELD(sphLaminarNu)         \
    FIELD(sphPeriodZ)           \
    FIELD(sphPeriodX)           \
    FIELD(sphPeriodY)

#endif  // PARTICLES_KERNEL_CUH
