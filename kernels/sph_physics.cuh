// SPH physics: the kernel functions W and F, the equations of state, and the pair terms
// the neighbour kernels (sph_kernels.cuh) sum: the density term Densidad_entre_particulas,
// a wall particle's terms (wallPressureTerm) and collideSPH (pressure, viscosity, laminar
// term, continuity and delta-SPH diffusion). Each has its NumPy twin in
// particles/backends/reference/sph.py, which repeats the same operations in the same
// order. SI units.
#ifndef SPH_PHYSICS_CUH
#define SPH_PHYSICS_CUH

#include "sph_config.cuh"

// ---- kernel functions: W(r) and F(r) with grad_i W_ij = F(r) (r_i - r_j) -------
// q = r / h; beyond the support, and for a NaN distance (a particle at NaN or Inf), 0.
// Lucy (thesis 2.6): support h. Cubic spline, Wendland C2: support 2h.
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

// ---- density by summation (thesis section 2.4) ------------------------------
// Densidad_entre_particulas: density between particles, one pair's term m_j W(r_ij)
__device__ real Densidad_entre_particulas(real3 pos, real3 pos2, real masa2)
{
    real r = length(sphRelPos(pos, pos2));
    return sphW(r) * masa2;
}

// ---- walls: Adami, Hu & Adams (2012) -----------------------------------------
// A wall particle's sums over its fluid neighbours: sum_f W_wf, sum_f p_f W_wf,
// sum_f rho_f (g . (r_w - r_f)) W_wf and sum_f v_f W_wf (wallPressureD turns them into
// the wall's pressure, density and mirrored velocity).
struct WallSums {
    sph_acc w, p, g;
    sphAcc3 v;
};

// one fluid neighbour's terms, d = r_w - r_f inside the support and w = W(|d|), added in
// this order (the reference's)
__device__ __forceinline__ void wallPressureTerm(real3 d, real w, real pressF, real rhoF,
                                                 real3 velF, WallSums &s)
{
    s.w += (sph_acc)w;
    s.p += (sph_acc)(pressF * w);
    s.g += (sph_acc)(rhoF * dot(SPH_GRAVITY, d) * w);
    sphAdd(s.v, velF * w);
}

// ---- forces: collideSPH -----------------------------------------------------
// One pair's contribution to particle A (velB: B's velocity in the continuity
// equation, 0 for walls; viscVelB: in the viscous term): the symmetric pressure acceleration
// -m_B (P_A/rho_A^2 + P_B/rho_B^2 + Pi_AB) grad_A W (thesis 2.32, correct gradient),
// Monaghan's artificial viscosity Pi_AB, the laminar term (PARTICLES_SPH_LAMINAR), and
// to drho/dt the continuity term m_B v_AB . grad_A W plus the delta-SPH density
// diffusion (fluid pairs only, hydrostatic part removed as in Fourtakas et al. 2019).
// Beyond the support (or for a NaN distance) nothing, as the reference's pair filter.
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
    // continuity, then diffusion (the reference's order)
    drho += (sph_acc)(massB * dot(vAB, gradW));
    if (PARTICLES_SPH_DELTA && typeB == SPH_FLUID && cudaParams.deltaSPH > 0.0f) {
        real c0 = cudaParams.soundSpeed;
        real rhoH = cudaParams.restDensity * dot(SPH_GRAVITY, sphRelPos(posB, posA)) / (c0 * c0);
        real psi = 2.0f * (rhoB - rhoA - rhoH) * (-F) * r2 / (r2 + cudaParams.sphEta2);
        drho += (sph_acc)(cudaParams.deltaSPH * h * c0 * psi * (massB / rhoB));
    }
    viscDt = sphMaxNaN(viscDt, sphFabs(mu));
}

#endif  // SPH_PHYSICS_CUH
