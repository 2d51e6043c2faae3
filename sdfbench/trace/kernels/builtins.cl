// Inline replacements for the OpenCL builtins the tracers use in their loops, active only with
// -D SDF_INLINE_BUILTINS (clrt sets it on PoCL's CPU device).
//
// Why: the pocl-binary-distribution build (PoCL 3.0, LLVM 14) leaves select, fmin, fmax, sqrt,
// isnan, any, vload16, ... as calls into its kernel library (objdump of the cached kernels shows
// them), and every call in a loop spills all vector registers.  Written as clang builtins, plain
// operators and ternaries they compile inline, and the blob scenes' packet kernels run about three
// times as fast (SDFBENCH_INLINE_BUILTINS=0 builds the library calls, to time the two side by
// side).  Semantics follow the OpenCL spec for the values the kernels pass: fmin/fmax return the
// other operand for a NaN (llvm.minnum), isnan and comparisons give 1 for a true scalar and -1 in
// a true vector lane, select and ?: pick by the lane's most significant bit.  Other devices get
// the OpenCL builtins unchanged.
#ifndef SDF_INLINE_BUILTINS
#define SDF_INLINE inline
#else
// Helpers (the scene's generated scene_fd among them) are inlined as well: a call in a loop
// spills every vector register.
#define SDF_INLINE inline __attribute__((always_inline))
#ifdef SDF_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#endif

#define SDF_OVL static inline __attribute__((overloadable, always_inline))

// min / max / fmin / fmax / clamp / mix / fabs / floor on one type T, and with scalar S mixed in
#define SDF_MINMAX_SAME(T)                                                                   \
    SDF_OVL T sdf_min(const T a, const T b) { return __builtin_elementwise_min(a, b); }       \
    SDF_OVL T sdf_max(const T a, const T b) { return __builtin_elementwise_max(a, b); }       \
    SDF_OVL T sdf_clamp(const T x, const T lo, const T hi) { return sdf_min(sdf_max(x, lo), hi); }
#define SDF_MINMAX_MIXED(T, S)                                                               \
    SDF_OVL T sdf_min(const T a, const S b) { return __builtin_elementwise_min(a, (T)(b)); }  \
    SDF_OVL T sdf_min(const S a, const T b) { return __builtin_elementwise_min((T)(a), b); }  \
    SDF_OVL T sdf_max(const T a, const S b) { return __builtin_elementwise_max(a, (T)(b)); }  \
    SDF_OVL T sdf_max(const S a, const T b) { return __builtin_elementwise_max((T)(a), b); }  \
    SDF_OVL T sdf_clamp(const T x, const S lo, const S hi) { return sdf_min(sdf_max(x, lo), hi); }
#define SDF_FLOAT_SAME(T)                                                                    \
    SDF_MINMAX_SAME(T)                                                                       \
    SDF_OVL T sdf_fabs(const T a) { return __builtin_elementwise_abs(a); }                    \
    SDF_OVL T sdf_floor(const T a) { return __builtin_elementwise_floor(a); }                 \
    SDF_OVL T sdf_mix(const T a, const T b, const T t) { return a + (b - a) * t; }
#define SDF_FLOAT_MIXED(T, S)                                                                \
    SDF_MINMAX_MIXED(T, S)                                                                   \
    SDF_OVL T sdf_mix(const T a, const T b, const S t) { return a + (b - a) * (T)(t); }

SDF_FLOAT_SAME(float)
SDF_FLOAT_SAME(float3)
SDF_FLOAT_SAME(float8)
SDF_FLOAT_SAME(float16)
SDF_FLOAT_MIXED(float3, float)
SDF_FLOAT_MIXED(float8, float)
SDF_FLOAT_MIXED(float16, float)
SDF_MINMAX_SAME(int)
SDF_MINMAX_SAME(int3)
SDF_MINMAX_SAME(int8)
SDF_MINMAX_SAME(int16)
SDF_MINMAX_MIXED(int8, int)
SDF_MINMAX_MIXED(int16, int)
#ifdef SDF_DOUBLE
SDF_FLOAT_SAME(double)
SDF_FLOAT_SAME(double3)
SDF_FLOAT_MIXED(double3, double)
#endif

// sqrt: per lane through the scalar builtin, all lanes in one constructor so that LLVM packs
// them into one full-width vsqrtps (halves of halves came out as four xmm ones plus shuffles).
#define SDF_SQ(i) __builtin_sqrtf(a.s##i)
SDF_OVL float sdf_sqrt(const float a) { return __builtin_sqrtf(a); }
SDF_OVL float3 sdf_sqrt(const float3 a) { return (float3)(SDF_SQ(0), SDF_SQ(1), SDF_SQ(2)); }
SDF_OVL float8 sdf_sqrt(const float8 a) {
    return (float8)(SDF_SQ(0), SDF_SQ(1), SDF_SQ(2), SDF_SQ(3), SDF_SQ(4), SDF_SQ(5), SDF_SQ(6), SDF_SQ(7));
}
SDF_OVL float16 sdf_sqrt(const float16 a) {
    return (float16)(SDF_SQ(0), SDF_SQ(1), SDF_SQ(2), SDF_SQ(3), SDF_SQ(4), SDF_SQ(5), SDF_SQ(6), SDF_SQ(7),
                     SDF_SQ(8), SDF_SQ(9), SDF_SQ(a), SDF_SQ(b), SDF_SQ(c), SDF_SQ(d), SDF_SQ(e), SDF_SQ(f));
}
#ifdef SDF_DOUBLE
SDF_OVL double sdf_sqrt(const double a) { return __builtin_sqrt(a); }
#endif

// Classification and lane masks.  A NaN is the one value unequal to itself; a finite value is
// one whose magnitude is below infinity (false for NaN too).
#define SDF_CLASSIFY(T, I)                                                                  \
    SDF_OVL I sdf_isnan(const T a) { return a != a; }                                        \
    SDF_OVL I sdf_isfinite(const T a) { return sdf_fabs(a) < (T)(INFINITY); }
SDF_CLASSIFY(float, int)
SDF_CLASSIFY(float3, int3)
SDF_CLASSIFY(float8, int8)
SDF_CLASSIFY(float16, int16)
#ifdef SDF_DOUBLE
SDF_CLASSIFY(double, long)
SDF_CLASSIFY(double3, long3)
#endif
#define SDF_MASK(I)                                                                          \
    SDF_OVL int sdf_any(const I m) { return __builtin_reduce_or(m) < 0; }                    \
    SDF_OVL int sdf_all(const I m) { return __builtin_reduce_and(m) < 0; }
SDF_MASK(int3)
SDF_MASK(int8)
SDF_MASK(int16)
#define SDF_SELECT(T, I)                                                                     \
    SDF_OVL T sdf_select(const T a, const T b, const I c) { return c < 0 ? b : a; }
SDF_SELECT(float8, int8)
SDF_SELECT(float16, int16)
SDF_SELECT(int8, int8)
SDF_SELECT(int16, int16)

// vloadN / vstoreN of private and global arrays
#define SDF_VLOAD(T, N)                                                                      \
    typedef T##N __attribute__((aligned(sizeof(T)))) sdf_##T##N##_u;                         \
    SDF_OVL T##N sdf_vload##N(const size_t o, const T* p) { return *(const sdf_##T##N##_u*)(p + N * o); } \
    SDF_OVL void sdf_vstore##N(const T##N v, const size_t o, T* p) { *(sdf_##T##N##_u*)(p + N * o) = v; } \
    SDF_OVL T##N sdf_vload##N(const size_t o, __global const T* p) { return *(__global const sdf_##T##N##_u*)(p + N * o); } \
    SDF_OVL void sdf_vstore##N(const T##N v, const size_t o, __global T* p) { *(__global sdf_##T##N##_u*)(p + N * o) = v; }
SDF_VLOAD(float, 2)
SDF_VLOAD(float, 4)
SDF_VLOAD(float, 8)
SDF_VLOAD(float, 16)
SDF_VLOAD(int, 4)
SDF_VLOAD(int, 8)
SDF_VLOAD(uchar, 4)
SDF_VLOAD(int, 16)

SDF_OVL float sdf_dot(const float3 a, const float3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
#ifdef SDF_DOUBLE
SDF_OVL double sdf_dot(const double3 a, const double3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
#endif

// sin stays PoCL's library function (LLVM 14 has no inline form).  Its float16 form passes a
// 512-bit vector, which without AVX-512 changes the call's ABI, and PoCL then builds the program
// with no kernel in it (measured on an AVX2 EPYC: INVALID_KERNEL_NAME for the 16-lane displace
// scene).  float16 goes through two float8 calls: the same function per lane, the same values.
SDF_OVL float sdf_sin(const float a) { return sin(a); }
SDF_OVL float3 sdf_sin(const float3 a) { return sin(a); }
SDF_OVL float8 sdf_sin(const float8 a) { return sin(a); }
SDF_OVL float16 sdf_sin(const float16 a) { return (float16)(sin(a.lo), sin(a.hi)); }
#ifdef SDF_DOUBLE
SDF_OVL double sdf_sin(const double a) { return sin(a); }
SDF_OVL double3 sdf_sin(const double3 a) { return sin(a); }
#endif

// Conversions (OpenCL's default: round toward zero for float -> int, as a C cast)
#undef convert_int8
#define convert_int8(v) __builtin_convertvector(v, int8)
#undef convert_int16
#define convert_int16(v) __builtin_convertvector(v, int16)
#undef convert_float8
#define convert_float8(v) __builtin_convertvector(v, float8)
#undef convert_float16
#define convert_float16(v) __builtin_convertvector(v, float16)
#undef convert_short8
#define convert_short8(v) __builtin_convertvector(v, short8)
#undef convert_short16
#define convert_short16(v) __builtin_convertvector(v, short16)

// PoCL's headers define some of these names as macros already
#undef min
#define min sdf_min
#undef max
#define max sdf_max
#undef fmin
#define fmin sdf_min
#undef fmax
#define fmax sdf_max
#undef clamp
#define clamp sdf_clamp
#undef mix
#define mix sdf_mix
#undef fabs
#define fabs sdf_fabs
#undef floor
#define floor sdf_floor
#undef sqrt
#define sqrt sdf_sqrt
#undef sin
#define sin sdf_sin
#undef isnan
#define isnan sdf_isnan
#undef isfinite
#define isfinite sdf_isfinite
#undef any
#define any sdf_any
#undef all
#define all sdf_all
#undef select
#define select sdf_select
#undef dot
#define dot sdf_dot
#undef vload2
#define vload2 sdf_vload2
#undef vload4
#define vload4 sdf_vload4
#undef vstore4
#define vstore4 sdf_vstore4
#undef vload8
#define vload8 sdf_vload8
#undef vload16
#define vload16 sdf_vload16
#undef vstore8
#define vstore8 sdf_vstore8
#undef vstore16
#define vstore16 sdf_vstore16

#endif  // SDF_INLINE_BUILTINS
