// The SPH kernels of one evaluation of the state: the per-particle data reordered with
// the grid (reorderSPHD), density by summation (Densidad_updateD), pressure (eosD), the
// wall particles' pressures (wallPressureD) and the forces and drho/dt (collideSPHD). The
// neighbour kernels visit the cells through forEachNeighbour (neighbours.cuh) and sum the
// pair terms of sph_physics.cuh pair by pair, in the cells' order then the particles'.
// The clock, the integrators and the checks of a step: sph_step.cuh.
//
// Every kernel has a NumPy twin in particles/backends/reference/sph.py; the GPU tests
// and the host emulator (tests/emulation/) compare them on random states.
//
// Conventions (as in the sample): inputs are in sorted (cell) order, outputs that belong
// to a particle are written to its original (unsorted) slot.
#ifndef SPH_KERNELS_CUH
#define SPH_KERNELS_CUH

#include "sph_physics.cuh"

// gather the SPH per-particle data into sorted order ("masses sorted with the positions")
extern "C" __global__ void reorderSPHD(real *sortedRho, real *sortedMass, uint *sortedType,
                                       real *sortedPress, const uint *gridParticleIndex,
                                       const real *rho, const real *mass, const uint *type,
                                       uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    uint s = gridParticleIndex[index];
    real r = rho[s];
    sortedRho[index] = r;
    sortedMass[index] = mass[s];
    sortedType[index] = type[s];
    sortedPress[index] = sphPressure(r);  // eosD's value, without a launch of its own
}

// Densidad_updateD: update density. Over the neighbour cells (27, 9 in 2D), the particle
// itself INCLUDED, the plain summation sum_j m_j W_ij and the kernel sum sum_j V_j W_ij
// (V_j = m_j / rho_j, for the Shepard normalisation rho = densidad / kernelSum), each
// added pair by pair in sph_acc, to the particle's unsorted slot.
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
    sph_acc Densidad = 0.0f;
    sph_acc sumW = 0.0f;
    forEachNeighbour<SPH_STENCIL>(gridPos, sphZRange(), cellStart, cellEnd, [&](uint j) {
        real3 pos2 = make_real3(sortedPos[j]);
        real masa2 = sortedMass[j];
        Densidad += (sph_acc)Densidad_entre_particulas(pos, pos2, masa2);
        sumW += (sph_acc)Densidad_entre_particulas(pos, pos2, masa2 / sortedRho[j]);
    });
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

// Adami, Hu & Adams (2012) pressure of the wall particles:
// p_w = (sum_f p_f W_wf + g . sum_f rho_f (r_w - r_f) W_wf) / sum_f W_wf (walls at
// rest), clamped at 0 (no suction); rho_w from the inverse EOS. With sphWallNoSlip
// the wall's velocity for the viscous term is 2 v_w - sum_f v_f W_wf / sum_f W_wf (Adami's
// no-slip mirror; v_w the wall's own tangential velocity with PARTICLES_SPH_MOVING_WALLS,
// else 0), else 0. In place on the sorted arrays, for wall particles only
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
    WallSums s = {0.0f, 0.0f, 0.0f, {0.0f, 0.0f, 0.0f}};
    forEachNeighbour<SPH_STENCIL>(gridPos, sphZRange(), cellStart, cellEnd, [&](uint j) {
        if (sortedType[j] != SPH_FLUID) return;
        real3 d = sphRelPos(pos, make_real3(sortedPos[j]));
        real r = length(d);
        if (!(r < cudaParams.sphSupport)) return;  // as the reference's pairs
        // the neighbour's other data read only inside the support
        wallPressureTerm(d, sphW(r), sortedPress[j], sortedRho[j], make_real3(sortedVel[j]), s);
    });
    real p = 0.0f;
    real3 v = make_real3(0.0f);
#if PARTICLES_SPH_MOVING_WALLS
    // the wall's own (prescribed, tangential) velocity: its vel, which the integrators
    // never change; read before this kernel overwrites the sorted copy
    const real3 vWall = make_real3(sortedVel[index]);
#endif
    if (s.w > 0.0f) {
        p = sphFmax((real)((s.p + s.g) / s.w), (real)0.0f);
        if (cudaParams.sphWallNoSlip) {
            v = make_real3((real)(s.v.x / -s.w), (real)(s.v.y / -s.w), (real)(s.v.z / -s.w));
#if PARTICLES_SPH_MOVING_WALLS
            v = vWall * 2.0f + v;  // mirrored about the wall's velocity: 2 v_w - v~ (Adami)
#endif
        }
    }
    sortedPress[index] = p;
    sortedRho[index] = sphDensityOf(p);
    sortedVel[index] = make_real4(v, 0.0f);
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
    sphAcc3 a = {0.0f, 0.0f, 0.0f};
    sph_acc d = 0.0f;
    real viscDt = 0.0f;
    forEachNeighbour<SPH_STENCIL>(gridPos, sphZRange(), cellStart, cellEnd, [&](uint j) {
        if (j == index) return;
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
                   sortedPress[j], massB, typeB, a, d, viscDt);
    });
    real3 g = SPH_GRAVITY;
    acc[originalIndex] = make_real4((real)a.x + g.x, (real)a.y + g.y, (real)a.z + g.z, viscDt);
    drho[originalIndex] = (real)d;
}

#if PARTICLES_SPH_SHIFTING || PARTICLES_SPH_TRANSPORT
// sphShiftGradD: the gradient of the particle concentration, grad C_i = sum_j V_j grad_i W_ij
// (V_j = m_j / rho_j, every neighbour but the particle itself, walls included), summed pair by
// pair in sph_acc, to the unsorted slot (w = 0); walls get zeros. Particle shifting (Lind et
// al. 2012) moves particles down this gradient (sphShiftD). With PARTICLES_SPH_TRANSPORT the
// sum is sum_j ((V_i^2 + V_j^2) / m_i) grad_i W_ij, the background-pressure term of Adami et
// al. (2013) over p_b.
extern "C" __global__ void sphShiftGradD(real4 *gradC, const real4 *sortedPos,
                                         const real *sortedMass, const real *sortedRho,
                                         const uint *sortedType, const uint *gridParticleIndex,
                                         const uint *cellStart, const uint *cellEnd,
                                         uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    uint originalIndex = gridParticleIndex[index];
    if (sortedType[index] != SPH_FLUID) {
        gradC[originalIndex] = make_real4(0.0f, 0.0f, 0.0f, 0.0f);
        return;
    }
    real3 pos = make_real3(sortedPos[index]);
    int3 gridPos = calcGridPos(pos);
#if PARTICLES_SPH_TRANSPORT
    const real massA = sortedMass[index];
    const real volA = massA / sortedRho[index];
#endif
    sphAcc3 g = {0.0f, 0.0f, 0.0f};
    forEachNeighbour<SPH_STENCIL>(gridPos, sphZRange(), cellStart, cellEnd, [&](uint j) {
        if (j == index) return;
        real3 rAB = sphRelPos(pos, make_real3(sortedPos[j]));
        real r = sphSqrt(dot(rAB, rAB));
        if (!(r < cudaParams.sphSupport)) return;  // as the reference's pairs
#if PARTICLES_SPH_TRANSPORT
        real volB = sortedMass[j] / sortedRho[j];
        sphAdd(g, rAB * (sphF(r) * ((volA * volA + volB * volB) / massA)));
#else
        sphAdd(g, rAB * (sphF(r) * (sortedMass[j] / sortedRho[j])));
#endif
    });
    gradC[originalIndex] = make_real4((real)g.x, (real)g.y, (real)g.z, 0.0f);
}
#endif  // PARTICLES_SPH_SHIFTING || PARTICLES_SPH_TRANSPORT

#if PARTICLES_SPH_TRANSPORT
// sphVelGradD: a fluid particle's velocity gradient G_i = sum_j V_j (v_j - v_i) (x) grad_i W_ij
// over its fluid neighbours (walls left out), row k the gradient of v_k (gradVx, gradVy,
// gradVz), summed pair by pair in sph_acc, to the unsorted slot (w = 0); walls get zeros.
// sphShiftVelD carries the velocity to the shifted position with it (Lind et al. 2012).
extern "C" __global__ void sphVelGradD(real4 *gradVx, real4 *gradVy, real4 *gradVz,
                                       const real4 *sortedPos, const real4 *sortedVel,
                                       const real *sortedMass, const real *sortedRho,
                                       const uint *sortedType, const uint *gridParticleIndex,
                                       const uint *cellStart, const uint *cellEnd,
                                       uint numParticles)
{
    uint index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index >= numParticles) return;
    uint originalIndex = gridParticleIndex[index];
    if (sortedType[index] != SPH_FLUID) {
        gradVx[originalIndex] = make_real4(0.0f, 0.0f, 0.0f, 0.0f);
        gradVy[originalIndex] = make_real4(0.0f, 0.0f, 0.0f, 0.0f);
        gradVz[originalIndex] = make_real4(0.0f, 0.0f, 0.0f, 0.0f);
        return;
    }
    real3 pos = make_real3(sortedPos[index]);
    real3 vel = make_real3(sortedVel[index]);
    int3 gridPos = calcGridPos(pos);
    sphAcc3 gx = {0.0f, 0.0f, 0.0f}, gy = {0.0f, 0.0f, 0.0f}, gz = {0.0f, 0.0f, 0.0f};
    forEachNeighbour<SPH_STENCIL>(gridPos, sphZRange(), cellStart, cellEnd, [&](uint j) {
        if (j == index || sortedType[j] != SPH_FLUID) return;
        real3 rAB = sphRelPos(pos, make_real3(sortedPos[j]));
        real r = sphSqrt(dot(rAB, rAB));
        if (!(r < cudaParams.sphSupport)) return;  // as the reference's pairs
        real3 gw = rAB * (sphF(r) * (sortedMass[j] / sortedRho[j]));
        real3 dv = sphSub(make_real3(sortedVel[j]), vel);
        sphAdd(gx, gw * dv.x);
        sphAdd(gy, gw * dv.y);
        sphAdd(gz, gw * dv.z);
    });
    gradVx[originalIndex] = make_real4((real)gx.x, (real)gx.y, (real)gx.z, 0.0f);
    gradVy[originalIndex] = make_real4((real)gy.x, (real)gy.y, (real)gy.z, 0.0f);
    gradVz[originalIndex] = make_real4((real)gz.x, (real)gz.y, (real)gz.z, 0.0f);
}
#endif  // PARTICLES_SPH_TRANSPORT

#endif  // SPH_KERNELS_CUH
