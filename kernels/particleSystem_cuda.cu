// The one translation unit that cupy.RawModule compiles (particles/backends/cuda/modules.py;
// particles/backends/cuda_source.py expands the includes). The kernels keep the sample's
// names and are extern "C" so that the host finds them unmangled: integrateD, calcHashD,
// reorderDataAndFindCellStartD, collideD, integrateAndHashD (the first two fused), the
// radix sort's radixSortHistogramD, radixSortScanD, radixSortScatterD, its one-block form
// radixSortBlockD, the one-sweep sort's onesweepHistogramD, onesweepScanD and
// onesweepPass{1,4,16}D, its last pass fused with the reorder's gather
// onesweepReorderPass{1,4,16}D and the cells found after it findCellStartD (cellstart.cuh),
// and gatherSortedValuesD (cupy's sort path), the fast grid
// mode's counting sort (cellsort.cuh); with PARTICLES_SPH the SPH
// kernels of sph_kernels.cuh (one evaluation) and sph_step.cuh (the clock, the
// integrators, the checks), and with PARTICLES_SPH_NEIGHBOUR_LIST the lists' build
// (neighbour_list.cuh).
//
// The model flags and their defaults: model_flags.cuh, included first.
#include "model_flags.cuh"
#include "particles_kernel_impl.cuh"
#include "radixsort.cuh"
#include "radixsort_block.cuh"
#include "cellsort.cuh"
#include "onesweep.cuh"
#include "cellstart.cuh"
#if PARTICLES_SPH
#include "sph_kernels.cuh"
#include "sph_step.cuh"
#include "neighbour_list.cuh"
#endif

// sizeof(SimParams), then the byte offset of every field in declaration order:
// the device half of the layout test against particles/params.py.
extern "C" __global__ void reportSimParamsLayoutD(uint *out)
{
    if (threadIdx.x != 0 || blockIdx.x != 0) return;
    // offsets within a local SimParams, not within cudaParams: NVRTC 13.0's code
    // generator stops ("constant expressions are not supported") on address differences
    // inside a __constant__ variable, and 13.0-13.2 know no __builtin_offsetof
    SimParams layout;
    const char *base = (const char *)&layout;
    uint k = 0;
    out[k++] = (uint)sizeof(SimParams);
#define REPORT_OFFSET(name) out[k++] = (uint)((const char *)&layout.name - base);
    SIMPARAMS_FIELDS(REPORT_OFFSET)
#undef REPORT_OFFSET
}
