// The one translation unit that cupy.RawModule compiles (particles/backends/cuda.py).
// The kernels keep the sample's names and are extern "C" so that the host finds
// them unmangled: integrateD, calcHashD, reorderDataAndFindCellStartD, collideD,
// and the radix sort's radixSortHistogramD, radixSortScanD, radixSortScatterD.
#include "particles_kernel_impl.cuh"
#include "radixsort.cuh"
#include "sph_kernel_impl.cuh"

// sizeof(SimParams), then the byte offset of every field in declaration order:
// the device half of the layout test against particles/params.py.
extern "C" __global__ void reportSimParamsLayoutD(uint *out)
{
    if (threadIdx.x != 0 || blockIdx.x != 0) return;
    const char *base = (const char *)&cudaParams;
    uint k = 0;
    out[k++] = (uint)sizeof(SimParams);
#define REPORT_OFFSET(name) out[k++] = (uint)((const char *)&cudaParams.name - base);
    SIMPARAMS_FIELDS(REPORT_OFFSET)
#undef REPORT_OFFSET
}
