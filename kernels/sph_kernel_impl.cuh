// SPH device code: the seed thesis's kernels done right, plus what a weakly
// compressible fluid needs (Wendland C2 / cubic spline, continuity density
// with delta-SPH diffusion, Monaghan viscosity, Adami wall pressures, a
// symplectic integrator, and Verlet's where a scene asks for it). SI units;
// the grid's cellSize is the kernel support.
//
// Every kernel here has a NumPy twin in particles/backends/reference.py
// (section "SPH"); tests/test_sph_gpu.py compares them on random states.
//
// Conventions (as in the sample): inputs are in sorted (cell) order, outputs
// that belong to a particle are written to its original (unsorted) slot.
// Particle type: 0 = fluid, 1 = wall (fixed boundary particle).
#ifndef SPH_KERNEL_IMPL_CUH
#define SPH_KERNEL_IMPL_CUH

#include "particles_kernel_impl.cuh"

#define SPH_FLUID 0u
#define SPH_WALL 1u
#define SPH_KERNEL_LUCY 0u
#define SPH_KERNEL_CUBIC 1u
#define SPH_KERNEL_WENDLAND 2u
#define SPH_EOS_LINEAR 0u
#define SPH_EOS_TAIT 1u

// Model flags (RawModule -D options chosen by the scene, particles/scene.py). The
// defaults keep every choice to run time (cudaParams), as without flags.
//   PARTICLES_SPH_KERNEL     -1: cudaParams.sphKernel; 0 Lucy, 1 cubic, 2 Wendland only
//   PARTICLES_SPH_EOS        -1: cudaParams.sphEos; 0 linear, 1 Tait only
//   PARTICLES_SPH_VISCOSITY  1: Monaghan's Pi_ij in collideSPH; 0: not compiled in
//   PARTICLES_SPH_DELTA      1: delta-SPH density diffusion; 0: not compiled in
//   PARTICLES_SPH_WALLS      1: wall particles (Adami pressures, wall mass and velocity);
//                            0: fluid only (wallPressureD is empty and not launched)
//   PARTICLES_SPH_ACCUM64    0: the neighbour sums (density, kernel sum, acceleration,
//                            drho/dt, wall sums) in float, one rounding per add;
//                            1: the same float pair terms, summed in double (scene
//                            precision = "mixed"); the stored state stays float
//   PARTICLES_SPH_FLOAT64    0: the state and its arithmetic in float; 1 (precision =
//                            "float64"): real = double (particles_kernel_impl.cuh), the
//                            state, every pair term and sum in double; cudaParams stays
//                            float, each parameter converted exactly where it is used
#ifndef PARTICLES_SPH_KERNEL
#define PARTICLES_SPH_KERNEL -1
#endif
#ifndef PARTICLES_SPH_EOS
#define PARTICLES_SPH_EOS -1
#endif
#ifndef PARTICLES_SPH_VISCOSITY
#define PARTICLES_SPH_VISCOSITY 1
#endif
#ifndef PARTICLES_SPH_DELTA
#define PARTICLES_SPH_DELTA 1
#endif
#ifndef PARTICLES_SPH_WALLS
#define PARTICLES_SPH_WALLS 1
#endif
//   PARTICLES_SPH_LAMINAR    0: no laminar term; 1: Lo & Shao's laminar viscosity with
//                            nu_0 = cudaParams.sphLaminarNu (scenes with laminar_viscosity > 0)
#ifndef PARTICLES_SPH_LAMINAR
#define PARTICLES_SPH_LAMINAR 0
#endif
//   PARTICLES_SPH_VERLET     0: symplectic only; 1: also sphVerletD (scenes with integrator = "verlet")
#ifndef PARTICLES_SPH_VERLET
#define PARTICLES_SPH_VERLET 0
#endif
#ifndef PARTICLES_SPH_ACCUM64
#define PARTICLES_SPH_ACCUM64 0
#endif
//   PARTICLES_SPH_PERIODIC   0: no periodic axis; 1: z is periodic with period
//                            cudaParams.sphPeriodZ when it is > 0 (the minimum image in
//                            every pair separation, the integrators wrap z into
//                            [worldOrigin.z, worldOrigin.z + P)); scenes with periodic_z
#ifndef PARTICLES_SPH_PERIODIC
#define PARTICLES_SPH_PERIODIC 0
#endif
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

// math in the state's precision: the float calls as before, or their double versions;
// gravity (a float3 parameter) as a real3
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

__device__ __forceinline__ real3 sphSub(real3 a, real3 b) { return a - b; }

// the separation a - b of two POSITIONS; in a periodic slab its z component is the
// minimum image. The cells across the seam are found by calcGridHash's wrap, since
// gridSize.z * cellSize.z = P (the host makes it so, with gridSize.z >= 4).
__device__ __forceinline__ real3 sphRelPos(real3 a, real3 b)
{
    real3 d = a - b;
#if PARTICLES_SPH_PERIODIC
    const real P = cudaParams.sphPeriodZ;
    if (P > 0.0f) d.z -= P * sphRint(d.z / P);
#endif
    return d;
}

// a fluid particle's new z taken back into the slab [worldOrigin.z, worldOrigin.z + P)
__device__ __forceinline__ real sphWrapZ(real z)
{
#if PARTICLES_SPH_PERIODIC
    const real P = cudaParams.sphPeriodZ;
    if (P > 0.0f) z -= P * sphFloor((z - cudaParams.worldOrigin.z) / P);
#endif
    return z;
}

// ---- kernel functions: W(r) and F(r) with grad_i W_ij = F(r) (r_i - r_j) -------
// q = r / h; beyond the support, and for a NaN distance (a particle at NaN or Inf), 0. Lucy (thesis 2.6): support h. Cubic spline, Wendland C2: support 2h.
__device__ real sphW(real r)
{
    const real h = cudaParams.sphH;
    const real a = cudaParams.sphKernelConst;
    const real q = r / h;
    if (SPH_KERNEL_IS(SPH_KERNEL_LUCY)) {
        if (!(q < 1.0f)) return 0.0f;  // NaN-safe: a NaN distance adds nothing
        real u = 1.0f - q;
        return a * (1.0f + 3.0f * q) * (u * u * u);
    } else if (SPH_KERNEL_IS(SPH_KERNEL_CUBIC)) {
        if (!(q < 2.0f)) return 0.0f;
        if (q < 1.0f) return a * (1.0f - 1.5f * q * q + 0.75f * q * q * q);
        real u = 2.0f - q;
        return a * 0.25f * (u * u * u);
    } else {
        if (!(q < 2.0f)) return 0.0f;
        real u = 1.0f - 0.5f * q;
        return a * (u * u) * (u * u) * (2.0f * q + 1.0f);
    }
}

// F(r) = (dW/dr) / r; the thesis's derivative (2.7) is dW/dq = -12 alpha q (1-q)^2.
__device__ real sphF(real r)
{
    const real h = cudaParams.sphH;
    const real a = cudaParams.sphKernelConst;
    const real q = r / h;
    const real h2 = h * h;
    if (SPH_KERNEL_IS(SPH_KERNEL_LUCY)) {
        if (!(q < 1.0f)) return 0.0f;  // NaN-safe: a NaN distance adds nothing
        real u = 1.0f - q;
        return -12.0f * a * (u * u) / h2;
    } else if (SPH_KERNEL_IS(SPH_KERNEL_CUBIC)) {
        if (!(q < 2.0f)) return 0.0f;
        if (q < 1.0f) return a * (-3.0f + 2.25f * q) / h2;
        real u = 2.0f - q;
        return -0.75f * a * (u * u) / (h2 * q);
    } else {
        if (!(q < 2.0f)) return 0.0f;
        real u = 1.0f - 0.5f * q;
        return -5.0f * a * (u * u * u) / h2;
    }
}

// ---- equations of state -----------------------------------------------------
// thesis (2.8): P = Cs^2 (rho - rho_0)
__device__ real eosLinear(real rho)
{
    return (real)cudaParams.soundSpeed * cudaParams.soundSpeed * (rho - cudaParams.restDensity);
}

// Tait: P = B ((rho / rho_0)^gamma - 1), B = c0^2 rho_0 / gamma
__device__ real eosTait(real rho)
{
    return cudaParams.taitB *
           (sphPow(rho / cudaParams.restDensity, (real)cudaParams.taitGamma) - 1.0f);
}

__device__ real sphPressure(real rho)
{
    return SPH_EOS_IS(SPH_EOS_TAIT) ? eosTait(rho) : eosLinear(rho);
}

// inverse equation of state: the density that has pressure p
__device__ real sphDensityOf(real p)
{
    if (SPH_EOS_IS(SPH_EOS_TAIT))
        return cudaParams.restDensity * sphPow(p / cudaParams.taitB + 1.0f,
                                               1.0f / (real)cudaParams.taitGamma);
    return cudaParams.restDensity + p / ((real)cudaParams.soundSpeed * cudaParams.soundSpeed);
}

// gather the SPH per-particle data into sorted order ("masses sorted with the positions")
extern "C" __global__ void reorderSPHD(real *sortedRho, real *sortedMass, uint *sortedType,
                                       const uint *gridParticleIndex, const real *rho,
                                       const real *mass, const uint *type, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    uint s = gridParticleIndex[index];
    sortedRho[index] = rho[s];
    sortedMass[index] = mass[s];
    sortedType[index] = type[s];
}

// ---- density by summation (thesis section 2.4) ------------------------------
// "Densidad entre particulas" = density between particles: one pair's term m_j W(r_ij)
__device__ real Densidad_entre_particulas(real3 pos, real3 pos2, real masa2)
{
    real r = length(sphRelPos(pos, pos2));
    return sphW(r) * masa2;
}

// "Densidad de la celda" = density of one cell: adds the terms of the particles of
// one neighbour cell, the particle itself INCLUDED, to the running sums (in sph_acc,
// pair by pair, so the sum's order is the cells' then the particles'); also the
// kernel sum sum_j (m_j / rho_j) W_ij used for the Shepard normalisation.
__device__ void Densidad_Cell(int3 gridPos, real3 pos, const real4 *sortedPos,
                              const real *sortedMass, const real *sortedRho,
                              const uint *cellStart, const uint *cellEnd, sph_acc &Densidad,
                              sph_acc &kernelSum)
{
    uint gridHash = calcGridHash(gridPos);
    uint startIndex = cellStart[gridHash];
    if (startIndex != 0xffffffff) {
        uint endIndex = cellEnd[gridHash];
        for (uint j = startIndex; j < endIndex; j++) {
            real3 pos2 = make_real3(sortedPos[j]);
            real masa2 = sortedMass[j];
            Densidad += (sph_acc)Densidad_entre_particulas(pos, pos2, masa2);
            kernelSum += (sph_acc)Densidad_entre_particulas(pos, pos2, masa2 / sortedRho[j]);
        }
    }
}

// "Actualizar densidad" = update density: 27 (9 in 2D) neighbour cells; writes the
// plain summation sum_j m_j W_ij and the kernel sum sum_j V_j W_ij (V_j = m_j / rho_j)
// to the particle's unsorted slot. rho = densidad / kernelSum is the Shepard-
// normalised density.
extern "C" __global__ void Densidad_updateD(real *densidad,           // output, unsorted
                                            real *kernelSum,          // output, unsorted
                                            const real4 *sortedPos, const real *sortedMass,
                                            const real *sortedRho,    // for the volumes m/rho
                                            const uint *gridParticleIndex,
                                            const uint *cellStart, const uint *cellEnd,
                                            uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    real3 pos = make_real3(sortedPos[index]);
    int3 gridPos = calcGridPos(pos);
    int zr = cudaParams.sphDim == 3 ? 1 : 0;
    sph_acc Densidad = 0.0f;
    sph_acc sumW = 0.0f;
    for (int z = -zr; z <= zr; z++)
        for (int y = -1; y <= 1; y++)
            for (int x = -1; x <= 1; x++) {
                int3 neighbourPos = gridPos + make_int3(x, y, z);
                Densidad_Cell(neighbourPos, pos, sortedPos, sortedMass, sortedRho, cellStart,
                              cellEnd, Densidad, sumW);
            }
    uint originalIndex = gridParticleIndex[index];
    densidad[originalIndex] = (real)Densidad;
    kernelSum[originalIndex] = (real)sumW;
}

// pressure from density (any order, elementwise): (2.8) or Tait
extern "C" __global__ void eosD(real *press, const real *rho, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    press[index] = sphPressure(rho[index]);
}

// ---- walls: Adami, Hu & Adams (2012) pressure of the wall particles ----------------
// p_w = (sum_f p_f W_wf + g . sum_f rho_f (r_w - r_f) W_wf) / sum_f W_wf (walls at
// rest), clamped at 0 (no suction); rho_w from the inverse EOS. With sphWallNoSlip
// the wall's velocity for the viscous term is -sum_f v_f W_wf / sum_f W_wf (Adami's
// no-slip mirror), else 0. In place on the sorted arrays, for wall particles only
// (walls read only fluid entries).
extern "C" __global__ void wallPressureD(real *sortedPress, real *sortedRho,
                                         real4 *sortedVel, const real4 *sortedPos,
                                         const uint *sortedType,
                                         const uint *cellStart, const uint *cellEnd,
                                         uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
#if !PARTICLES_SPH_WALLS
    return;  // a scene without walls: nothing to do (the host does not launch it)
#endif
    if (sortedType[index] != SPH_WALL) return;
    real3 pos = make_real3(sortedPos[index]);
    int3 gridPos = calcGridPos(pos);
    int zr = cudaParams.sphDim == 3 ? 1 : 0;
    sph_acc sumW = 0.0f, sumP = 0.0f, sumG = 0.0f;
    sphAcc3 sumV = {0.0f, 0.0f, 0.0f};
    for (int z = -zr; z <= zr; z++)
        for (int y = -1; y <= 1; y++)
            for (int x = -1; x <= 1; x++) {
                uint gridHash = calcGridHash(gridPos + make_int3(x, y, z));
                uint startIndex = cellStart[gridHash];
                if (startIndex == 0xffffffff) continue;
                uint endIndex = cellEnd[gridHash];
                for (uint j = startIndex; j < endIndex; j++) {
                    if (sortedType[j] != SPH_FLUID) continue;
                    real3 d = sphRelPos(pos, make_real3(sortedPos[j]));
                    real r = length(d);
                    if (!(r < cudaParams.sphSupport)) continue;  // as the reference's pairs
                    real w = sphW(r);
                    sumW += (sph_acc)w;
                    sumP += (sph_acc)(sortedPress[j] * w);
                    sumG += (sph_acc)(sortedRho[j] * dot(SPH_GRAVITY, d) * w);
                    sphAdd(sumV, make_real3(sortedVel[j]) * w);
                }
            }
    real p = 0.0f;
    real3 v = make_real3(0.0f);
    if (sumW > 0.0f) {
        p = sphFmax((real)((sumP + sumG) / sumW), (real)0.0f);
        if (cudaParams.sphWallNoSlip)
            v = make_real3((real)(sumV.x / -sumW), (real)(sumV.y / -sumW),
                           (real)(sumV.z / -sumW));
    }
    sortedPress[index] = p;
    sortedRho[index] = sphDensityOf(p);
    sortedVel[index] = make_real4(v, 0.0f);
}

// ---- forces: collideSPH -----------------------------------------------------
// One pair's contribution to particle A (velB: B's velocity in the continuity
// equation, 0 for walls; viscVelB: in the viscous term): the symmetric pressure acceleration
// -m_B (P_A/rho_A^2 + P_B/rho_B^2 + Pi_AB) grad_A W (thesis 2.32, correct gradient),
// Monaghan's artificial viscosity Pi_AB, the laminar term (PARTICLES_SPH_LAMINAR), and
// to drho/dt the continuity term m_B v_AB . grad_A W plus the delta-SPH density
// diffusion (fluid pairs only, hydrostatic part removed as in Fourtakas et al. 2019).
__device__ void collideSPH(real3 posA, real3 posB, real3 velA, real3 velB,
                           real3 viscVelB, real rhoA, real rhoB, real pressA, real pressB, real massB,
                           uint typeB, sphAcc3 &acc, sph_acc &drho, real &viscDt)
{
    real3 rAB = sphRelPos(posA, posB);
    real r2 = dot(rAB, rAB);
    real r = sphSqrt(r2);
    if (!(r < cudaParams.sphSupport)) return;  // NaN-safe, as the reference's pair filter
    real F = sphF(r);
    real3 gradW = rAB * F;
    real3 vAB = sphSub(velA, velB);
    real vr = dot(sphSub(velA, viscVelB), rAB);
    real h = cudaParams.sphH;
    real mu = h * vr / (r2 + cudaParams.sphEta2);  // also the time step's viscous term
#if PARTICLES_SPH_VISCOSITY
    real visc = 0.0f;
    if (vr < 0.0f)  // (real): alpha c0 in the state's precision, not rounded to float first
        visc = -(real)cudaParams.viscAlpha * cudaParams.soundSpeed * mu / (0.5f * (rhoA + rhoB));
    real term = pressA / (rhoA * rhoA) + pressB / (rhoB * rhoB) + visc;
#else
    real term = pressA / (rhoA * rhoA) + pressB / (rhoB * rhoB);
#endif
    sphAdd(acc, gradW * (-massB * term));
#if PARTICLES_SPH_LAMINAR
    // laminar viscosity (Lo & Shao 2002, as DualSPHysics): m_B 4 nu_0 (r_AB . grad_A W)
    // / ((rho_A + rho_B)(r^2 + eta^2)) v_AB, with the wall's (mirrored) viscous velocity;
    // a sum term of its own, after the pressure term (the reference's order)
    real lam = 4.0f * (real)cudaParams.sphLaminarNu * (F * r2) /
               ((rhoA + rhoB) * (r2 + cudaParams.sphEta2));
    sphAdd(acc, sphSub(velA, viscVelB) * (massB * lam));
#endif
    drho += (sph_acc)(massB * dot(vAB, gradW));
    if (PARTICLES_SPH_DELTA && typeB == SPH_FLUID && cudaParams.deltaSPH > 0.0f) {
        real c0 = cudaParams.soundSpeed;
        real rhoH = cudaParams.restDensity * dot(SPH_GRAVITY, sphRelPos(posB, posA)) / (c0 * c0);
        real psi = 2.0f * (rhoB - rhoA - rhoH) * (-F) * r2 / (r2 + cudaParams.sphEta2);
        drho += (sph_acc)(cudaParams.deltaSPH * h * c0 * psi * (massB / rhoB));
    }
    viscDt = sphFmax(viscDt, sphFabs(mu));
}

__device__ void collideSPHCell(int3 gridPos, uint index, real3 pos, real3 vel, real rho,
                               real press, const real4 *sortedPos, const real4 *sortedVel,
                               const real *sortedRho, const real *sortedPress,
                               const real *sortedMass, const uint *sortedType,
                               const uint *cellStart, const uint *cellEnd,
                               sphAcc3 &acc, sph_acc &drho, real &viscDt)
{
    uint gridHash = calcGridHash(gridPos);
    uint startIndex = cellStart[gridHash];
    if (startIndex == 0xffffffff) return;
    uint endIndex = cellEnd[gridHash];
    for (uint j = startIndex; j < endIndex; j++) {
        if (j == index) continue;
#if PARTICLES_SPH_WALLS
        uint typeB = sortedType[j];
        real3 viscVelB = make_real3(sortedVel[j]);  // walls: set by wallPressureD
        real3 velB = typeB == SPH_WALL ? make_real3(0.0f) : viscVelB;
        // a wall particle's mass is rho_w V_w (its volume V_w = m / rho_0 is fixed)
        real rhoB = sortedRho[j];
        real massB = typeB == SPH_WALL ? sortedMass[j] * (rhoB / cudaParams.restDensity)
                                       : sortedMass[j];
#else  // fluid only
        const uint typeB = SPH_FLUID;
        real3 viscVelB = make_real3(sortedVel[j]);
        real3 velB = viscVelB;
        real rhoB = sortedRho[j];
        real massB = sortedMass[j];
#endif
        collideSPH(pos, make_real3(sortedPos[j]), vel, velB, viscVelB, rho, rhoB, press,
                   sortedPress[j], massB, typeB, acc, drho, viscDt);
    }
}

// acceleration (with gravity; w = max_j |h v_ij . r_ij / (r_ij^2 + eta^2)| for the time
// step) and drho/dt of every fluid particle, to the unsorted slot; walls get zeros.
extern "C" __global__ void collideSPHD(real4 *acc, real *drho, const real4 *sortedPos,
                                       const real4 *sortedVel, const real *sortedRho,
                                       const real *sortedPress, const real *sortedMass,
                                       const uint *sortedType, const uint *gridParticleIndex,
                                       const uint *cellStart, const uint *cellEnd,
                                       uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    uint originalIndex = gridParticleIndex[index];
    if (sortedType[index] != SPH_FLUID) {
        acc[originalIndex] = make_real4(0.0f, 0.0f, 0.0f, 0.0f);
        drho[originalIndex] = 0.0f;
        return;
    }
    real3 pos = make_real3(sortedPos[index]);
    real3 vel = make_real3(sortedVel[index]);
    real rho = sortedRho[index];
    real press = sortedPress[index];
    int3 gridPos = calcGridPos(pos);
    int zr = cudaParams.sphDim == 3 ? 1 : 0;
    sphAcc3 a = {0.0f, 0.0f, 0.0f};
    sph_acc d = 0.0f;
    real viscDt = 0.0f;
    for (int z = -zr; z <= zr; z++)
        for (int y = -1; y <= 1; y++)
            for (int x = -1; x <= 1; x++)
                collideSPHCell(gridPos + make_int3(x, y, z), index, pos, vel, rho, press,
                               sortedPos, sortedVel, sortedRho, sortedPress, sortedMass,
                               sortedType, cellStart, cellEnd, a, d, viscDt);
    real3 g = SPH_GRAVITY;
    acc[originalIndex] = make_real4((real)a.x + g.x, (real)a.y + g.y, (real)a.z + g.z, viscDt);
    drho[originalIndex] = (real)d;
}

// ---- symplectic integrator (predictor / corrector, as DualSPHysics) -----------
// predictor: half state from state n and its derivatives (unsorted arrays)
extern "C" __global__ void sphPredictorD(real4 *posH, real4 *velH, real *rhoH,
                                         const real4 *pos, const real4 *vel, const real *rho,
                                         const real4 *acc, const real *drho, const uint *type,
                                         real halfDt, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    real4 p = pos[index], v = vel[index];
    if (type[index] != SPH_FLUID) {
        posH[index] = p;
        velH[index] = v;
        rhoH[index] = rho[index];
        return;
    }
    real4 a = acc[index];
    posH[index] = make_real4(p.x + halfDt * v.x, p.y + halfDt * v.y,
                             sphWrapZ(p.z + halfDt * v.z), p.w);
    velH[index] = make_real4(v.x + halfDt * a.x, v.y + halfDt * a.y, v.z + halfDt * a.z, v.w);
    rhoH[index] = rho[index] + halfDt * drho[index];
}

// corrector: state n+1 from state n and the derivatives at the half state
extern "C" __global__ void sphCorrectorD(real4 *pos, real4 *vel, real *rho, const real *rhoH,
                                         const real4 *accH, const real *drhoH, const uint *type,
                                         real dt, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    if (type[index] != SPH_FLUID) return;
    real4 p = pos[index], v = vel[index], a = accH[index];
    real3 vn = make_real3(v.x + dt * a.x, v.y + dt * a.y, v.z + dt * a.z);
    real hdt = 0.5f * dt;
    pos[index] = make_real4(p.x + hdt * (v.x + vn.x), p.y + hdt * (v.y + vn.y),
                            sphWrapZ(p.z + hdt * (v.z + vn.z)), p.w);
    vel[index] = make_real4(vn, v.w);
    real eps = -drhoH[index] / rhoH[index] * dt;
    rho[index] = rho[index] * (2.0f - eps) / (2.0f + eps);
}

#if PARTICLES_SPH_VERLET
// ---- Verlet integrator (Monaghan 1994, as DualSPHysics) ------------------------
// From state n, its derivatives a^n, (drho/dt)^n and the previous step's v^{n-1},
// rho^{n-1} (velM1, rhoM1), in place (unsorted arrays, fluid particles only):
//   r^{n+1} = r^n + dt v^n + dt^2/2 a^n
//   v^{n+1} = v^{n-1} + 2 dt a^n,      rho^{n+1} = rho^{n-1} + 2 dt (drho/dt)^n
// or, on the corrective step (euler != 0, every N_s steps; the host decides),
//   v^{n+1} = v^n + dt a^n,            rho^{n+1} = rho^n + dt (drho/dt)^n,
// which couples the two leapfrog chains again. velM1, rhoM1 then hold v^n, rho^n.
extern "C" __global__ void sphVerletD(real4 *pos, real4 *vel, real *rho, real4 *velM1,
                                      real *rhoM1, const real4 *acc, const real *drho,
                                      const uint *type, real dt, uint euler, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    if (type[index] != SPH_FLUID) return;
    real4 p = pos[index], v = vel[index], vm = velM1[index], a = acc[index];
    real r = rho[index], rm = rhoM1[index], dr = drho[index];
    real halfDt2 = 0.5f * dt * dt;
    real twoDt = 2.0f * dt;
    pos[index] = make_real4(p.x + dt * v.x + halfDt2 * a.x, p.y + dt * v.y + halfDt2 * a.y,
                            sphWrapZ(p.z + dt * v.z + halfDt2 * a.z), p.w);
    real3 vn;
    real rn;
    if (euler) {
        vn = make_real3(v.x + dt * a.x, v.y + dt * a.y, v.z + dt * a.z);
        rn = r + dt * dr;
    } else {
        vn = make_real3(vm.x + twoDt * a.x, vm.y + twoDt * a.y, vm.z + twoDt * a.z);
        rn = rm + twoDt * dr;
    }
    velM1[index] = v;
    rhoM1[index] = r;
    vel[index] = make_real4(vn, v.w);
    rho[index] = rn;
}
#endif  // PARTICLES_SPH_VERLET

// -- the CFL time step's two maxima in one pass ---------------------------------------------
// sphMaxAccelerationD: maxBits[0] = the largest |a|^2 and maxBits[1] = the largest acc.w (the
// viscous term of the sound-speed limit) over all particles, as order-preserving bit patterns
// (sphOrderedBits), so that an integer atomicMax orders them as numbers; a NaN orders above
// every number, so a diverged run still shows. |a|^2 = (x x + y y) + z z with each product and
// sum rounded on its own (no fused multiply-add): the bits of the host-side expression
// a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1] + a[:, 2] * a[:, 2]. maxBits must be zero beforehand.
// One read of acc, a warp reduction, one atomic per warp; blockDim a multiple of 32.
#if PARTICLES_SPH_FLOAT64
typedef unsigned long long realBits;
__device__ __forceinline__ realBits sphOrderedBits(real v)
{
    if (isnan(v)) return 0xffffffffffffffffull;
    realBits u = (realBits)__double_as_longlong(v);
    return (u & 0x8000000000000000ull) ? ~u : (u | 0x8000000000000000ull);
}
#define sphMulRn __dmul_rn
#define sphAddRn __dadd_rn
#else
typedef uint realBits;
__device__ __forceinline__ realBits sphOrderedBits(real v)
{
    if (isnan(v)) return 0xffffffffu;
    realBits u = __float_as_uint(v);
    return (u & 0x80000000u) ? ~u : (u | 0x80000000u);
}
#define sphMulRn __fmul_rn
#define sphAddRn __fadd_rn
#endif

extern "C" __global__ void sphMaxAccelerationD(realBits *maxBits, const real4 *acc,
                                               uint numParticles)
{
    realBits maxA2 = 0, maxW = 0;  // 0 orders below every number
    for (uint i = blockIdx.x * blockDim.x + threadIdx.x; i < numParticles;
         i += blockDim.x * gridDim.x) {
        real4 a = acc[i];
        real a2 = sphAddRn(sphAddRn(sphMulRn(a.x, a.x), sphMulRn(a.y, a.y)), sphMulRn(a.z, a.z));
        maxA2 = max(maxA2, sphOrderedBits(a2));
        maxW = max(maxW, sphOrderedBits(a.w));
    }
    for (int offset = 16; offset > 0; offset >>= 1) {
        maxA2 = max(maxA2, __shfl_xor_sync(0xffffffffu, maxA2, offset));
        maxW = max(maxW, __shfl_xor_sync(0xffffffffu, maxW, offset));
    }
    if ((threadIdx.x & 31) == 0) {
        atomicMax(&maxBits[0], maxA2);
        atomicMax(&maxBits[1], maxW);
    }
}

#endif  // SPH_KERNEL_IMPL_CUH
