// Small float3/float4/int3 (and double3/dvec4) operators used by the kernels. Each operator does
// exactly one IEEE operation per component, in the order written, so that the
// NumPy reference (particles/backends/reference/) can repeat the arithmetic
// bit for bit (the module is compiled with --fmad=false).
#ifndef VECTOR_MATH_CUH
#define VECTOR_MATH_CUH

#define VM_INLINE __device__ __forceinline__

VM_INLINE float3 make_float3(float s) { return make_float3(s, s, s); }
VM_INLINE float3 make_float3(float4 a) { return make_float3(a.x, a.y, a.z); }
VM_INLINE float4 make_float4(float3 a, float w) { return make_float4(a.x, a.y, a.z, w); }

VM_INLINE float3 operator+(float3 a, float3 b) { return make_float3(a.x + b.x, a.y + b.y, a.z + b.z); }
VM_INLINE float3 operator-(float3 a, float3 b) { return make_float3(a.x - b.x, a.y - b.y, a.z - b.z); }
VM_INLINE float3 operator*(float3 a, float s) { return make_float3(a.x * s, a.y * s, a.z * s); }
VM_INLINE float3 operator*(float s, float3 a) { return make_float3(s * a.x, s * a.y, s * a.z); }
VM_INLINE float3 operator*(float3 a, float3 b) { return make_float3(a.x * b.x, a.y * b.y, a.z * b.z); }
// Division per component (not a multiply by the reciprocal), as the sample's helper does.
VM_INLINE float3 operator/(float3 a, float s) { return make_float3(a.x / s, a.y / s, a.z / s); }

VM_INLINE void operator+=(float3 &a, float3 b) { a = a + b; }
VM_INLINE void operator*=(float3 &a, float s) { a = a * s; }

VM_INLINE int3 operator+(int3 a, int3 b) { return make_int3(a.x + b.x, a.y + b.y, a.z + b.z); }

VM_INLINE float dot(float3 a, float3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
VM_INLINE float length(float3 v) { return sqrtf(dot(v, v)); }

// The same for double3 and dvec4, the SPH state of PARTICLES_SPH_FLOAT64. dvec4 is our own
// double4: CUDA 13 deprecates double4 for double4_16a, which CUDA 12 lacks; 16-byte aligned
// like both, so an (N, 4) float64 array is read as by double4.
struct __align__(16) dvec4 { double x, y, z, w; };
VM_INLINE dvec4 make_dvec4(double x, double y, double z, double w) { dvec4 v = {x, y, z, w}; return v; }
VM_INLINE dvec4 make_dvec4(double3 a, double w) { return make_dvec4(a.x, a.y, a.z, w); }
VM_INLINE double3 make_double3(double s) { return make_double3(s, s, s); }
VM_INLINE double3 make_double3(dvec4 a) { return make_double3(a.x, a.y, a.z); }
VM_INLINE double3 make_double3(float3 a) { return make_double3(a.x, a.y, a.z); }

VM_INLINE double3 operator+(double3 a, double3 b) { return make_double3(a.x + b.x, a.y + b.y, a.z + b.z); }
VM_INLINE double3 operator-(double3 a, double3 b) { return make_double3(a.x - b.x, a.y - b.y, a.z - b.z); }
VM_INLINE double3 operator*(double3 a, double s) { return make_double3(a.x * s, a.y * s, a.z * s); }
VM_INLINE double3 operator*(double s, double3 a) { return make_double3(s * a.x, s * a.y, s * a.z); }
VM_INLINE double3 operator*(double3 a, double3 b) { return make_double3(a.x * b.x, a.y * b.y, a.z * b.z); }
VM_INLINE double3 operator/(double3 a, double s) { return make_double3(a.x / s, a.y / s, a.z / s); }

VM_INLINE void operator+=(double3 &a, double3 b) { a = a + b; }
VM_INLINE void operator*=(double3 &a, double s) { a = a * s; }

VM_INLINE double dot(double3 a, double3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
VM_INLINE double length(double3 v) { return sqrt(dot(v, v)); }

#endif  // VECTOR_MATH_CUH
