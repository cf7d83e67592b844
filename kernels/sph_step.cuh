// One SPH step's device-side control, so that a whole step is a fixed sequence of launches
// (one CUDA graph) that reads nothing back: the CFL maxima (sphMaxAccelerationD), the time
// step and the clock (sphTimeStepD), the integrators, which take their dt from the clock
// (sphPredictorD, sphCorrectorD, sphVerletD), the settling phase's damping (sphSettleD),
// density by summation (sphSummationD) and the divergence checks (sphCheckD,
// sphCheckRecordD). The host reads the clock and the record every few steps.
//
// The clock and status layouts below are particles/backends/sph_clock.py's (a test
// compares the numbers). clock (double): the time after the last step, its dt, the steps
// done, the settling factor of that step (1 outside the settling phase) and whether it was
// Verlet's corrective step. status (uint): the step of the first failure (0: none), per
// checked quantity the smallest bad particle index and how many are bad, the quantity and
// the particle reported, and whether the step's CFL maxima were not finite; statusValue
// (double): the value reported and its time.
//
// A step that goes wrong is recorded once, at its end, by sphCheckRecordD: the first bad
// particle quantity, else the maxima sphTimeStepD found not finite. Such a step has dt = 0
// and the integrators leave the state as it is, so that the record shows the state the
// failure came from.
//
// Every kernel has a NumPy twin in particles/backends/reference/sph.py.
#ifndef SPH_STEP_CUH
#define SPH_STEP_CUH

#include "sph_config.cuh"

#define CLOCK_TIME 0
#define CLOCK_DT 1
#define CLOCK_STEP 2
#define CLOCK_SETTLE 3
#define CLOCK_EULER 4
#define CLOCK_SIZE 8

// the checked quantities, in the order a step reports them; ACCELERATION is the time step's
#define Q_DENSITY 0
#define Q_POSITION 1
#define Q_VELOCITY 2
#define Q_OUTSIDE 3
#define Q_ACCELERATION 4
#define CHECKED 4  // the per-particle quantities sphCheckD looks at

#define STATUS_STEP 0
#define STATUS_FIRST 1  // + quantity: the smallest bad particle index
#define STATUS_COUNT 5  // + quantity: how many are bad
#define STATUS_QUANTITY 9
#define STATUS_PARTICLE 10
#define STATUS_PENDING 11  // 1: the step's CFL maxima were not finite, to be recorded
#define STATUS_SIZE 16
#define NO_PARTICLE 0xFFFFFFFFu
#define VALUE_TIME 3
#define VALUE_SIZE 4

// ---- the CFL time step's two maxima in one pass ---------------------------------------------
// sphMaxAccelerationD: maxBits[0] = the largest |a|^2 and maxBits[1] = the largest acc.w (the
// viscous term of the sound-speed limit) over all particles, as order-preserving bit patterns
// (sphOrderedBits), so that an integer atomicMax orders them as numbers; a NaN orders above
// every number, so a diverged run still shows. |a|^2 = (x x + y y) + z z with each product and
// sum rounded on its own (no fused multiply-add): the bits of the host-side expression
// a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1] + a[:, 2] * a[:, 2]. maxBits must be zero beforehand
// (sphTimeStepD zeroes them after reading).
// One read of acc, a warp reduction, one atomic per warp; blockDim a multiple of 32.
#if PARTICLES_SPH_FLOAT64
typedef unsigned long long realBits;
__device__ __forceinline__ realBits sphOrderedBits(real v)
{
    if (isnan(v)) return 0xffffffffffffffffull;
    realBits u = (realBits)__double_as_longlong(v);
    return (u & 0x8000000000000000ull) ? ~u : (u | 0x8000000000000000ull);
}
// the number of a pattern of sphOrderedBits (all ones: NaN)
__device__ __forceinline__ real sphFromOrderedBits(realBits u)
{
    return __longlong_as_double((long long)((u & 0x8000000000000000ull) ?
                                            (u ^ 0x8000000000000000ull) : ~u));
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
__device__ __forceinline__ real sphFromOrderedBits(realBits u)
{
    return __uint_as_float((u & 0x80000000u) ? (u ^ 0x80000000u) : ~u);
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

// ---- the time step and the clock -----------------------------------------------------------
// Python's min(a, b): b only where it is smaller, so that the bits are the host's
__device__ __forceinline__ double hostMin(double a, double b) { return b < a ? b : a; }

// sphTimeStepD, one thread: the step's dt, fixedDt where it is > 0, else
// min(cfl min(sqrt(h / sqrt(max |a|^2)), h / (c0 + max w)), viscousDt) from the maxima of
// sphMaxAccelerationD, in double in the host's order of operations (so the bits of the same
// expression in Python). Non-finite maxima give dt = 0 and, if no failure is recorded yet,
// mark the step (STATUS_PENDING) with the values (max |a|^2, max w, 0) for sphCheckRecordD.
// Then the settling factor exp(-dt / settleTau) while the time is below settleTime (1 after),
// Verlet's corrective flag on every correctiveEvery-th step (the first included), and the
// clock moved on by dt. The maxima are zeroed once read (so no memset is launched).
extern "C" __global__ void sphTimeStepD(double *clock, realBits *maxBits, uint *status,
                                        double *statusValue, double h, double c0, double cfl,
                                        double viscousDt, double fixedDt, double settleTime,
                                        double settleTau, uint correctiveEvery)
{
    if (blockIdx.x * blockDim.x + threadIdx.x != 0) return;
    const double done = clock[CLOCK_STEP];
    const double time = clock[CLOCK_TIME];
    double dt;
    if (fixedDt > 0.0) {
        dt = fixedDt;
    } else {
        const double a2 = (double)sphFromOrderedBits(maxBits[0]);
        const double w = (double)sphFromOrderedBits(maxBits[1]);
        maxBits[0] = maxBits[1] = 0;  // zero again for the next step's sphMaxAccelerationD
        if (isfinite(a2) && isfinite(w)) {
            const double inf = __longlong_as_double(0x7ff0000000000000ll);
            const double dtForce = a2 > 0.0 ? sqrt(h / sqrt(a2)) : inf;
            const double dtSound = h / (c0 + w);
            dt = hostMin(cfl * hostMin(dtForce, dtSound), viscousDt);
        } else {
            dt = 0.0;  // the step leaves the state as it is
            if (status[STATUS_STEP] == 0) {
                status[STATUS_PENDING] = 1;
                statusValue[0] = a2;
                statusValue[1] = w;
                statusValue[2] = 0.0;
            }
        }
    }
    clock[CLOCK_DT] = dt;
    clock[CLOCK_SETTLE] = time < settleTime ? exp(-dt / settleTau) : 1.0;
    const uint every = correctiveEvery > 0 ? correctiveEvery : 1u;  // 0 would divide by zero
    clock[CLOCK_EULER] = (uint)done % every == 0 ? 1.0 : 0.0;
    clock[CLOCK_TIME] = time + dt;
    clock[CLOCK_STEP] = done + 1.0;
}

// ---- symplectic integrator (predictor / corrector, as DualSPHysics) -----------
// predictor: half state from state n and its derivatives (unsorted arrays), half the
// clock's dt ahead; with dt = 0 (a failed step) the half state is state n as it is
extern "C" __global__ void sphPredictorD(real4 *posH, real4 *velH, real *rhoH,
                                         const real4 *pos, const real4 *vel, const real *rho,
                                         const real4 *acc, const real *drho, const uint *type,
                                         const double *clock, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    const real halfDt = (real)(0.5 * clock[CLOCK_DT]);
    real4 p = pos[index], v = vel[index];
    if (type[index] != SPH_FLUID || halfDt == 0.0f) {
        posH[index] = p;
        velH[index] = v;
        rhoH[index] = rho[index];
        return;
    }
    real4 a = acc[index];
    posH[index] = make_real4(sphWrapX(p.x + halfDt * v.x), sphWrapY(p.y + halfDt * v.y),
                             sphWrapZ(p.z + halfDt * v.z), p.w);
    velH[index] = make_real4(v.x + halfDt * a.x, v.y + halfDt * a.y, v.z + halfDt * a.z, v.w);
    rhoH[index] = rho[index] + halfDt * drho[index];
}

// corrector: state n+1 from state n and the derivatives at the half state, the clock's dt on
// (nothing where it is 0: a failed step)
extern "C" __global__ void sphCorrectorD(real4 *pos, real4 *vel, real *rho, const real *rhoH,
                                         const real4 *accH, const real *drhoH, const uint *type,
                                         const double *clock, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    if (type[index] != SPH_FLUID) return;
    const real dt = (real)clock[CLOCK_DT];
    if (dt == 0.0f) return;
    real4 p = pos[index], v = vel[index], a = accH[index];
    real3 vn = make_real3(v.x + dt * a.x, v.y + dt * a.y, v.z + dt * a.z);
    real hdt = 0.5f * dt;
    pos[index] = make_real4(sphWrapX(p.x + hdt * (v.x + vn.x)),
                            sphWrapY(p.y + hdt * (v.y + vn.y)),
                            sphWrapZ(p.z + hdt * (v.z + vn.z)), p.w);
    vel[index] = make_real4(vn, v.w);
    real eps = -drhoH[index] / rhoH[index] * dt;
    rho[index] = rho[index] * (2.0f - eps) / (2.0f + eps);
}

#if PARTICLES_SPH_VERLET
// ---- Verlet integrator (Monaghan 1994, as DualSPHysics) ------------------------
// From state n, its derivatives a^n, (drho/dt)^n and the previous step's v^{n-1},
// rho^{n-1} (velM1, rhoM1), in place (unsorted arrays, fluid particles only), dt the clock's:
//   r^{n+1} = r^n + dt v^n + dt^2/2 a^n
//   v^{n+1} = v^{n-1} + 2 dt a^n,      rho^{n+1} = rho^{n-1} + 2 dt (drho/dt)^n
// or, on the corrective step (the clock's euler flag, every N_s steps: sphTimeStepD),
//   v^{n+1} = v^n + dt a^n,            rho^{n+1} = rho^n + dt (drho/dt)^n,
// which couples the two leapfrog chains again. velM1, rhoM1 then hold v^n, rho^n. With
// dt = 0 (a failed step) nothing changes.
extern "C" __global__ void sphVerletD(real4 *pos, real4 *vel, real *rho, real4 *velM1,
                                      real *rhoM1, const real4 *acc, const real *drho,
                                      const uint *type, const double *clock, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    if (type[index] != SPH_FLUID) return;
    const real dt = (real)clock[CLOCK_DT];
    if (dt == 0.0f) return;
    const bool euler = clock[CLOCK_EULER] != 0.0;
    real4 p = pos[index], v = vel[index], vm = velM1[index], a = acc[index];
    real r = rho[index], rm = rhoM1[index], dr = drho[index];
    real halfDt2 = 0.5f * dt * dt;
    real twoDt = 2.0f * dt;
    pos[index] = make_real4(sphWrapX(p.x + dt * v.x + halfDt2 * a.x),
                            sphWrapY(p.y + dt * v.y + halfDt2 * a.y),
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

#if PARTICLES_SPH_SHIFTING || PARTICLES_SPH_TRANSPORT
// ---- particle shifting (Lind et al. 2012; the coefficient of Skillen et al. 2013) -----------
// sphShiftD: every fluid particle moved by dr = -A h |v| dt grad C (gradC from sphShiftGradD,
// coefH = A h), the periodic axes wrapped; velocities and densities stay as they are. With
// PARTICLES_SPH_TRANSPORT, dr = -(p_b / 2) dt^2 gradC (coefH = p_b / 2): the transport
// velocity's extra displacement dt^2 / 2 a_b (Adami et al. 2013), at any speed, so the
// stagnation points, where the lattice is strained most, are regularised too. With
// dt = 0 (a failed step) nothing moves.
extern "C" __global__ void sphShiftD(real4 *pos, const real4 *vel, const real4 *gradC,
                                     const uint *type, const double *clock, real coefH,
                                     uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    if (type[index] != SPH_FLUID) return;
    const real dt = (real)clock[CLOCK_DT];
    if (dt == 0.0f) return;
    real4 p = pos[index], g = gradC[index];
#if PARTICLES_SPH_TRANSPORT
    real s = -(coefH * dt * dt);  // vel is not read: the move is the same at any speed
#else
    real4 v = vel[index];
    real speed = sphSqrt(v.x * v.x + v.y * v.y + v.z * v.z);
    real s = -(coefH * speed * dt);
#endif
    pos[index] = make_real4(sphWrapX(p.x + s * g.x), sphWrapY(p.y + s * g.y),
                            sphWrapZ(p.z + s * g.z), p.w);
}
#endif  // PARTICLES_SPH_SHIFTING || PARTICLES_SPH_TRANSPORT

#if PARTICLES_SPH_TRANSPORT
// sphShiftVelD: a fluid particle's velocity carried to where sphShiftD moves it, by the Taylor
// series v + G dr (dr = -(coefH dt^2) gradC, as sphShiftD's; G from sphVelGradD; Lind et al.
// 2012): a shift that left the velocity as it was would carry momentum across the streamlines,
// an error that does not fall with resolution. Launched before sphShiftD; nothing with dt = 0.
extern "C" __global__ void sphShiftVelD(real4 *vel, const real4 *gradVx, const real4 *gradVy,
                                        const real4 *gradVz, const real4 *gradC,
                                        const uint *type, const double *clock, real coefH,
                                        uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    if (type[index] != SPH_FLUID) return;
    const real dt = (real)clock[CLOCK_DT];
    if (dt == 0.0f) return;
    real s = -(coefH * dt * dt);
    real4 g = gradC[index], v = vel[index];
    real3 dr = make_real3(s * g.x, s * g.y, s * g.z);
    real4 a = gradVx[index], b = gradVy[index], c = gradVz[index];
    vel[index] = make_real4(v.x + (a.x * dr.x + a.y * dr.y + a.z * dr.z),
                            v.y + (b.x * dr.x + b.y * dr.y + b.z * dr.z),
                            v.z + (c.x * dr.x + c.y * dr.y + c.z * dr.z), v.w);
}
#endif  // PARTICLES_SPH_TRANSPORT

// ---- the settling phase, density by summation -----------------------------------------------
// sphSettleD: every particle's velocity times the clock's settling factor (nothing where it
// is 1, outside the settling phase; w untouched; walls are at rest)
extern "C" __global__ void sphSettleD(real4 *vel, const double *clock, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    const double factor = clock[CLOCK_SETTLE];
    if (factor == 1.0) return;
    const real f = (real)factor;
    real4 v = vel[index];
    vel[index] = make_real4(v.x * f, v.y * f, v.z * f, v.w);
}

// sphSummationD: rho = sum_j m_j W_ij (Densidad_updateD's densidad) for the fluid; walls
// keep theirs (wallPressureD sets them)
extern "C" __global__ void sphSummationD(real *rho, const real *densidad, const uint *type,
                                         uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    if (type[index] == SPH_FLUID) rho[index] = densidad[index];
}

// ---- the divergence checks -----------------------------------------------------------------
// sphCheckD: per checked quantity, the smallest index of a particle out of range and how
// many are: a fluid density outside [rhoLo, rhoHi] (NaN included), a position or a velocity
// not finite, a fluid speed^2 above speedMax2 (the weakly compressible model's bound: a run
// that blows up without a density leaving its range still stops), a fluid particle outside
// [lo, hi) on the first `axes` axes (a periodic axis is wrapped, not checked: the host
// leaves z out, or gives the axis (-inf, inf)). Nothing once a failure is recorded.
extern "C" __global__ void sphCheckD(uint *status, const double *clock, const real4 *pos,
                                     const real4 *vel, const real *rho, const uint *type,
                                     real rhoLo, real rhoHi, real speedMax2,
                                     real loX, real loY, real loZ,
                                     real hiX, real hiY, real hiZ, uint axes, uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    if (status[STATUS_STEP] != 0) return;
    const bool fluid = type[index] == SPH_FLUID;
    const real4 p = pos[index], v = vel[index];
    const real r = rho[index];
    bool bad[CHECKED];
    bad[Q_DENSITY] = fluid && !(r >= rhoLo && r <= rhoHi);
    bad[Q_POSITION] = !(isfinite(p.x) && isfinite(p.y) && isfinite(p.z));
    // |v|^2 rounded as the twin rounds it (no fused multiply-add)
    const real v2 = sphAddRn(sphAddRn(sphMulRn(v.x, v.x), sphMulRn(v.y, v.y)), sphMulRn(v.z, v.z));
    bad[Q_VELOCITY] = !(isfinite(v.x) && isfinite(v.y) && isfinite(v.z)) ||
                      (fluid && !(v2 <= speedMax2));
    bad[Q_OUTSIDE] = fluid && ((axes > 0 && (p.x < loX || p.x >= hiX)) ||
                               (axes > 1 && (p.y < loY || p.y >= hiY)) ||
                               (axes > 2 && (p.z < loZ || p.z >= hiZ)));
    for (int q = 0; q < CHECKED; q++) {
        if (!bad[q]) continue;
        atomicMin(&status[STATUS_FIRST + q], index);
        atomicAdd(&status[STATUS_COUNT + q], 1u);
    }
}

// sphCheckRecordD, one thread: the first quantity sphCheckD found out of range becomes the
// record: the step (the clock's) and its time, the quantity, its smallest bad particle and
// that particle's value (its density; its velocity; its position, for a position not finite
// or outside); else, if sphTimeStepD marked the step, the acceleration (no particle, the
// maxima it left in statusValue). Nothing if a failure is recorded already.
extern "C" __global__ void sphCheckRecordD(uint *status, double *statusValue,
                                           const double *clock, const real4 *pos,
                                           const real4 *vel, const real *rho)
{
    if (blockIdx.x * blockDim.x + threadIdx.x != 0) return;
    if (status[STATUS_STEP] != 0) return;
    for (uint q = 0; q < CHECKED; q++) {
        if (status[STATUS_COUNT + q] == 0) continue;
        const uint i = status[STATUS_FIRST + q];
        status[STATUS_STEP] = (uint)clock[CLOCK_STEP];
        status[STATUS_QUANTITY] = q;
        status[STATUS_PARTICLE] = i;
        if (q == Q_DENSITY) {
            statusValue[0] = rho[i];
            statusValue[1] = 0.0;
            statusValue[2] = 0.0;
        } else {
            const real4 a = q == Q_VELOCITY ? vel[i] : pos[i];
            statusValue[0] = a.x;
            statusValue[1] = a.y;
            statusValue[2] = a.z;
        }
        statusValue[VALUE_TIME] = clock[CLOCK_TIME];
        return;
    }
    if (status[STATUS_PENDING]) {
        status[STATUS_STEP] = (uint)clock[CLOCK_STEP];
        status[STATUS_QUANTITY] = Q_ACCELERATION;
        status[STATUS_PARTICLE] = NO_PARTICLE;
        statusValue[VALUE_TIME] = clock[CLOCK_TIME];
    }
}

#endif  // SPH_STEP_CUH
