// The SPH state's precision: real = float, or double with PARTICLES_SPH_FLOAT64, and its
// vectors. calcHashD and reorderDataAndFindCellStartD read positions of this type because
// the SPH step launches them; the DEM kernels keep float. SimParams stays float: each
// parameter is converted exactly where it is used.
#ifndef REAL_CUH
#define REAL_CUH

#include "model_flags.cuh"
#include "vector_math.cuh"

#if PARTICLES_SPH_FLOAT64
typedef double real;
typedef double3 real3;
typedef dvec4 real4;
#define make_real3 make_double3
#define make_real4 make_dvec4
#else
typedef float real;
typedef float3 real3;
typedef float4 real4;
#define make_real3 make_float3
#define make_real4 make_float4
#endif

#endif  // REAL_CUH
