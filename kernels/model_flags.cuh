// Model flags: the RawModule -D options that decide which terms the kernels contain. A
// scene chooses them (Scene.model_flags, particles/scene/scene.py); the table FLAGS in
// particles/backends/flags.py holds the same names and defaults (a test compares the
// two), and the NumPy reference reads that table, so both backends leave out the same
// terms. Every default lives here and only here; with no -D option at all the module
// keeps every choice to run time (cudaParams), as the sample's code does.
#ifndef MODEL_FLAGS_CUH
#define MODEL_FLAGS_CUH

// PARTICLES_COLLIDER  1: collideD adds the collider sphere's force; 0: the term is not compiled in
#ifndef PARTICLES_COLLIDER
#define PARTICLES_COLLIDER 1
#endif

// PARTICLES_SPH  1: the SPH kernels are in the module (sph_kernels.cuh, sph_step.cuh);
//                0 (DEM scenes): left out, so the module holds the sample's code only
#ifndef PARTICLES_SPH
#define PARTICLES_SPH 1
#endif

// PARTICLES_SPH_KERNEL  -1: cudaParams.sphKernel; 0 Lucy, 1 cubic spline, 2 Wendland C2 only
#ifndef PARTICLES_SPH_KERNEL
#define PARTICLES_SPH_KERNEL -1
#endif

// PARTICLES_SPH_EOS  -1: cudaParams.sphEos; 0 linear, 1 Tait only
#ifndef PARTICLES_SPH_EOS
#define PARTICLES_SPH_EOS -1
#endif

// PARTICLES_SPH_VISCOSITY  1: Monaghan's Pi_ij in collideSPH; 0: not compiled in
#ifndef PARTICLES_SPH_VISCOSITY
#define PARTICLES_SPH_VISCOSITY 1
#endif

// PARTICLES_SPH_DELTA  1: delta-SPH density diffusion in collideSPH; 0: not compiled in
#ifndef PARTICLES_SPH_DELTA
#define PARTICLES_SPH_DELTA 1
#endif

// PARTICLES_SPH_WALLS  1: wall particles (Adami pressures, wall mass and velocity);
//                      0: fluid only (wallPressureD is empty and not launched)
#ifndef PARTICLES_SPH_WALLS
#define PARTICLES_SPH_WALLS 1
#endif

// PARTICLES_SPH_LAMINAR  0: no laminar term; 1: Lo & Shao's laminar viscosity with
//                        nu_0 = cudaParams.sphLaminarNu (scenes with laminar_viscosity > 0)
#ifndef PARTICLES_SPH_LAMINAR
#define PARTICLES_SPH_LAMINAR 0
#endif

// PARTICLES_SPH_VERLET  0: the symplectic integrator only; 1: also sphVerletD (scenes
//                       with integrator = "verlet")
#ifndef PARTICLES_SPH_VERLET
#define PARTICLES_SPH_VERLET 0
#endif

// PARTICLES_SPH_ACCUM64  0: the neighbour sums (density, kernel sum, acceleration,
//                        drho/dt, wall sums) in float, one rounding per add; 1: the same
//                        float pair terms summed in double (precision = "mixed"); the
//                        stored state stays float
#ifndef PARTICLES_SPH_ACCUM64
#define PARTICLES_SPH_ACCUM64 0
#endif

// PARTICLES_SPH_FLOAT64  0: the SPH state and its arithmetic in float; 1 (precision =
//                        "float64"): real = double (real.cuh): the state, every pair term
//                        and sum in double, and calcHashD and reorderDataAndFindCellStartD,
//                        which the SPH step launches, on double positions. cudaParams stays
//                        float, each parameter converted exactly where it is used; the DEM
//                        kernels stay float.
#ifndef PARTICLES_SPH_FLOAT64
#define PARTICLES_SPH_FLOAT64 0
#endif

// PARTICLES_SPH_PERIODIC  0: no periodic axis; 1: each axis whose period
//                         cudaParams.sphPeriodX/Y/Z is > 0 is periodic (the minimum image in
//                         every pair separation, the integrators wrap it into
//                         [worldOrigin, worldOrigin + P)); scenes with periodic axes
#ifndef PARTICLES_SPH_PERIODIC
#define PARTICLES_SPH_PERIODIC 0
#endif

// PARTICLES_SPH_MOVING_WALLS  0: walls at rest; 1: a wall particle's velocity (in its vel,
//                             which the integrators leave as it is) is its own tangential
//                             velocity, and the no-slip mirror is 2 v_w - v~ (scenes with a
//                             moving wall: Couette flow)
#ifndef PARTICLES_SPH_MOVING_WALLS
#define PARTICLES_SPH_MOVING_WALLS 0
#endif

// PARTICLES_SPH_SHIFTING  0: no particle shifting; 1: sphShiftGradD and sphShiftD are in the
//                        module: each step moves a fluid particle by -A h |v| dt grad C
//                        (Lind et al. 2012, Skillen et al. 2013's coefficient), C the
//                        particle concentration (scenes with shifting > 0: Taylor-Green)
#ifndef PARTICLES_SPH_SHIFTING
#define PARTICLES_SPH_SHIFTING 0
#endif

// PARTICLES_SPH_TRANSPORT  0: none; 1: sphShiftGradD and sphShiftD are in the module in the
//                         form of the transport velocity's background pressure (Adami, Hu &
//                         Adams 2013): each step moves a fluid particle by dt^2 / 2 times
//                         -(p_b / m_i) sum_j (V_i^2 + V_j^2) grad_i W_ij, whatever its speed,
//                         its velocity carried along (sphVelGradD, sphShiftVelD: Lind et al.
//                         2012) (scenes with transport_pressure > 0: Taylor-Green)
#ifndef PARTICLES_SPH_TRANSPORT
#define PARTICLES_SPH_TRANSPORT 0
#endif

// PARTICLES_SPH_STENCIL  1: the SPH pair kernels visit the 27 cells (9 in 2D) around a
//                        particle's, cells of the kernel support; 2: the 125 (25 in 2D) cells
//                        two around, the grid's cells of half the support (the fast grid
//                        mode's option stencil = 2: other cells, another visiting order)
#ifndef PARTICLES_SPH_STENCIL
#define PARTICLES_SPH_STENCIL 1
#endif

// PARTICLES_SPH_NEIGHBOUR_LIST  0: the SPH pair kernels walk the cells; 1: each particle's
//                              list of candidate slots (within the support and a skin,
//                              built in the cells' walking order: neighbour_list.cuh), kept
//                              over several steps (the fast grid mode's skin option)
#ifndef PARTICLES_SPH_NEIGHBOUR_LIST
#define PARTICLES_SPH_NEIGHBOUR_LIST 0
#endif

// PARTICLES_DEM_PERIODIC  0: the DEM box has walls on every axis (the sample's); 1: each
//                         axis whose period cudaParams.sphPeriodX/Y/Z is > 0 (2: the box
//                         [-1, 1)) is periodic: integrateD wraps it instead of bouncing,
//                         collideD takes a neighbour's image next to the particle (DEM
//                         scenes with [domain] periodic)
#ifndef PARTICLES_DEM_PERIODIC
#define PARTICLES_DEM_PERIODIC 0
#endif

// PARTICLES_WIDE_HASH  0: calcGridHash multiplies with __umul24, as the sample does (grids
//                      of at most 2^24 cells); 1: in 32 bits, the same keys there and
//                      grids up to 2^31 cells (set wherever one process's grid, or a
//                      decomposed run's domain, holds more than 2^24)
#ifndef PARTICLES_WIDE_HASH
#define PARTICLES_WIDE_HASH 0
#endif

#endif  // MODEL_FLAGS_CUH
