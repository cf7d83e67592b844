// Host emulation of the SPH kernels (kernels/sph_kernels.cuh, kernels/sph_step.cuh) and of
// the grid and DEM kernels of particles_kernel_impl.cuh (calcHashD and
// reorderDataAndFindCellStartD, which the SPH step launches, and collideD) for machines
// without a GPU: the device code compiled by g++ with minimal stand-ins for the CUDA
// built-ins, one "thread" per call (tests/emulation/emu_sph.py drives it through ctypes).
// Not a substitute for the GPU tests; a check of the kernels' logic.
#include <cmath>
#include <cstring>
#include <algorithm>

#define __CUDACC_RTC__ 1
#define __device__
#define __global__
#define __constant__
#define __forceinline__ inline
#define __shared__
#define __syncthreads()
#define __align__(n) alignas(n)

typedef unsigned int uint;
struct float3 { float x, y, z; };
struct float4 { float x, y, z, w; };
struct double3 { double x, y, z; };  // -DPARTICLES_SPH_FLOAT64=1: the double state
struct int3 { int x, y, z; };
struct uint3 { uint x, y, z; };
inline float3 make_float3(float x, float y, float z) { return {x, y, z}; }
inline float4 make_float4(float x, float y, float z, float w) { return {x, y, z, w}; }
inline double3 make_double3(double x, double y, double z) { return {x, y, z}; }
inline int3 make_int3(int x, int y, int z) { return {x, y, z}; }
// as CUDA's: the low 32 bits of the product of the operands' low 24 bits
inline uint __umul24(uint a, uint b) { return (a & 0xffffffu) * (b & 0xffffffu); }
// sphMaxAccelerationD's built-ins: one thread per block, so the warp shuffle is the value itself
typedef unsigned long long ull;
inline uint max(uint a, uint b) { return a > b ? a : b; }
inline ull max(ull a, ull b) { return a > b ? a : b; }
template <class T> inline T __shfl_xor_sync(uint, T v, int) { return v; }
// the atomics: one thread at a time, so a plain read-modify-write
template <class T> inline T atomicMax(T *a, T v) { T old = *a; if (v > old) *a = v; return old; }
inline uint atomicMin(uint *a, uint v) { uint old = *a; if (v < old) *a = v; return old; }
inline uint atomicAdd(uint *a, uint v) { uint old = *a; *a = old + v; return old; }
// collideD's loads through the read-only cache: a plain load here
template <class T> inline T __ldg(const T *p) { return *p; }
inline float __fmul_rn(float a, float b) { return a * b; }
inline float __fadd_rn(float a, float b) { return a + b; }
inline double __dmul_rn(double a, double b) { return a * b; }
inline double __dadd_rn(double a, double b) { return a + b; }
inline uint __float_as_uint(float f) { uint u; std::memcpy(&u, &f, 4); return u; }
inline float __uint_as_float(uint u) { float f; std::memcpy(&f, &u, 4); return f; }
inline long long __double_as_longlong(double d) { long long u; std::memcpy(&u, &d, 8); return u; }
inline double __longlong_as_double(long long u) { double d; std::memcpy(&d, &u, 8); return d; }
#include <math.h>

uint sharedHash[1025];
uint3 blockIdx = {0, 0, 0}, threadIdx = {0, 0, 0}, blockDim = {1, 1, 1}, gridDim = {1, 1, 1};

// from the include path (-I the repository root, or the parent of a copy of kernels/)
#include "kernels/particles_kernel_impl.cuh"
#include "kernels/sph_kernels.cuh"
#include "kernels/sph_step.cuh"
#include "kernels/neighbour_list.cuh"  // with PARTICLES_SPH_NEIGHBOUR_LIST

extern "C" void emuSetParams(const void *p, uint size) { std::memcpy(&cudaParams, p, size); }
extern "C" uint emuParamsSize() { return (uint)sizeof(SimParams); }
extern "C" void emuSetThread(uint i) { blockIdx.x = 0; blockDim.x = 1; threadIdx.x = i; }
// thread `thread` of block `block` of `dim` threads, for the kernel with shared memory
// (reorderDataAndFindCellStartD): run in order, each reads what its predecessor wrote
extern "C" void emuSetBlockThread(uint block, uint thread, uint dim)
{
    blockIdx.x = block;
    blockDim.x = dim;
    threadIdx.x = thread;
}
extern "C" void emuSetGridDim(uint blocks) { gridDim.x = blocks; }

// the clock and status layout of sph_step.cuh, for the test against sph_clock.py
extern "C" void emuStepLayout(uint *out)
{
    const uint layout[] = {CLOCK_TIME, CLOCK_DT, CLOCK_STEP, CLOCK_SETTLE, CLOCK_EULER,
                           CLOCK_SIZE, Q_DENSITY, Q_POSITION, Q_VELOCITY, Q_OUTSIDE,
                           Q_ACCELERATION, CHECKED, STATUS_STEP, STATUS_FIRST, STATUS_COUNT,
                           STATUS_QUANTITY, STATUS_PARTICLE, STATUS_PENDING, STATUS_SIZE,
                           NO_PARTICLE, VALUE_TIME, VALUE_SIZE};
    std::memcpy(out, layout, sizeof(layout));
}
