// SPH configuration: what the model flags (model_flags.cuh) make of the SPH code: the
// particle types and the choices of kernel function and equation of state, the type of a
// neighbour sum (sph_acc), the math functions in the state's precision (real, real.cuh),
// and the separation of two positions on periodic axes (sphRelPos, sphWrapX/Y/Z).
// SI units; the grid's cellSize is the kernel support.
#ifndef SPH_CONFIG_CUH
#define SPH_CONFIG_CUH

#include "particles_kernel_impl.cuh"

// Particle type: 0 = fluid, 1 = wall (fixed boundary particle).
#define SPH_FLUID 0u
#define SPH_WALL 1u
#define SPH_KERNEL_LUCY 0u
#define SPH_KERNEL_CUBIC 1u
#define SPH_KERNEL_WENDLAND 2u
#define SPH_EOS_LINEAR 0u
#define SPH_EOS_TAIT 1u

// the type of a sum over neighbours (sph_acc) and its three components (sphAcc3)
#if PARTICLES_SPH_ACCUM64 || PARTICLES_SPH_FLOAT64
typedef double sph_acc;
#else
typedef float sph_acc;
#endif
struct sphAcc3 { sph_acc x, y, z; };
__device__ __forceinline__ void sphAdd(sphAcc3 &s, real3 v)
{
    s.x += (sph_acc)v.x;
    s.y += (sph_acc)v.y;
    s.z += (sph_acc)v.z;
}
// a compile-time choice folds the branch away; -1 leaves it to cudaParams
#define SPH_KERNEL_IS(k) (PARTICLES_SPH_KERNEL < 0 ? cudaParams.sphKernel == (k) \
                                                   : PARTICLES_SPH_KERNEL == (int)(k))
#define SPH_EOS_IS(e) (PARTICLES_SPH_EOS < 0 ? cudaParams.sphEos == (e) \
                                             : PARTICLES_SPH_EOS == (int)(e))

// math in the state's precision: the float calls, or their double versions; gravity (a
// float3 parameter) as a real3
#if PARTICLES_SPH_FLOAT64
#define sphSqrt sqrt
#define sphRint rint
#define sphFloor floor
#define sphPow pow
#define sphFmax fmax
#define sphFabs fabs
#define SPH_GRAVITY make_double3(cudaParams.gravity)
#else
#define sphSqrt sqrtf
#define sphRint rintf
#define sphFloor floorf
#define sphPow powf
#define sphFmax fmaxf
#define sphFabs fabsf
#define SPH_GRAVITY cudaParams.gravity
#endif

// max(a, b) where a NaN wins, as numpy's maximum (fmax would drop it): a step whose
// neighbours hold a NaN velocity reports it through the time step's viscous maximum
__device__ __forceinline__ real sphMaxNaN(real a, real b) { return (b > a || b != b) ? b : a; }

__device__ __forceinline__ real3 sphSub(real3 a, real3 b) { return a - b; }

// the separation a - b of two POSITIONS; on each periodic axis (period sphPeriodX/Y/Z > 0)
// its component is the minimum image. The cells across a seam are found by calcGridHash's
// wrap, since gridSize * cellSize = P on that axis (the host makes it so, with a side >= 4).
__device__ __forceinline__ real sphMinImage(real d, real P)
{
    return P > 0.0f ? d - P * sphRint(d / P) : d;
}

__device__ __forceinline__ real3 sphRelPos(real3 a, real3 b)
{
    real3 d = a - b;
#if PARTICLES_SPH_PERIODIC
    d.x = sphMinImage(d.x, cudaParams.sphPeriodX);
    d.y = sphMinImage(d.y, cudaParams.sphPeriodY);
    d.z = sphMinImage(d.z, cudaParams.sphPeriodZ);
#endif
    return d;
}

// a fluid particle's new coordinate v taken back into [origin, origin + P) of a periodic
// axis (period P > 0); without the flag nothing is read
#if PARTICLES_SPH_PERIODIC
__device__ __forceinline__ real sphWrap(real v, real P, real origin)
{
    if (P > 0.0f) v -= P * sphFloor((v - origin) / P);
    return v;
}
#define sphWrapX(v) sphWrap((v), cudaParams.sphPeriodX, cudaParams.worldOrigin.x)
#define sphWrapY(v) sphWrap((v), cudaParams.sphPeriodY, cudaParams.worldOrigin.y)
#define sphWrapZ(v) sphWrap((v), cudaParams.sphPeriodZ, cudaParams.worldOrigin.z)
#else
#define sphWrapX(v) (v)
#define sphWrapY(v) (v)
#define sphWrapZ(v) (v)
#endif

// the neighbour cells' reach R (PARTICLES_SPH_STENCIL): cells of the support and R = 1, or
// cells of half the support and R = 2 (fewer candidates: 125 (h)^3 against 27 (2h)^3)
// PARTICLES_SPH_NEIGHBOUR_LIST: the pair kernels walk each particle's list instead
// (forEachNeighbour<NeighbourList>, neighbours.cuh), built on cells of reach 1
#if PARTICLES_SPH_NEIGHBOUR_LIST
#if PARTICLES_SPH_STENCIL != 1
#error "PARTICLES_SPH_NEIGHBOUR_LIST builds its lists on cells of the support (stencil 1)"
#endif
#define SPH_STENCIL NeighbourList
__device__ __forceinline__ int sphZRange() { return 0; }  // the list's walk does not read it
#else
#define SPH_STENCIL PARTICLES_SPH_STENCIL

// the neighbour cells' z offsets: -R..R in 3D, 0 alone in the x-y plane of a 2D scene
__device__ __forceinline__ int sphZRange() { return cudaParams.sphDim == 3 ? SPH_STENCIL : 0; }
#endif

#endif  // SPH_CONFIG_CUH
