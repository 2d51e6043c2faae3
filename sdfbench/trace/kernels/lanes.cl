// Lane types and helpers of the packet form (LANES = 8 or 16, set with -D LANES=N), pasted
// before the scene's generated scene_fd_packet: what its emitted code calls beside the builtins.

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define floatL CAT(float, LANES)
#define intL CAT(int, LANES)
// Builtin names spelled out: a name pasted by CAT escapes builtins.cl's macros (measured)
#if LANES == 16
#define vstoreL vstore16
#define vloadL vload16
#define convert_intL convert_int16
#define convert_floatL convert_float16
#elif LANES == 8
#define vstoreL vstore8
#define vloadL vload8
#define convert_intL convert_int8
#define convert_floatL convert_float8
#else
#error "LANES must be 8 or 16"
#endif

// v of the first lane whose mask m is set (the blob cell loop: one distinct cell at a time).
// On PoCL by subscript, without private arrays: their stack slots, one set per inlined call,
// overflowed PoCL's work-group stack at 640x512 and crashed it.
SDF_INLINE int pick_firstL(const intL m, const intL v) {
#ifdef SDF_INLINE_BUILTINS
    for (int j = 0; j < LANES; ++j) if (m[j]) return v[j];
    return v[0];
#else
    int a[LANES], b[LANES];
    vstoreL(m, 0, a);
    vstoreL(v, 0, b);
    for (int j = 0; j < LANES; ++j) if (a[j]) return b[j];
    return b[0];
#endif
}

// A mesh node's sampled distance, lane by lane through the scalar lookup (common.cl).
SDF_INLINE floatL grid_trilinearL(__global const real* g, const int nx, const int ny, const int nz,
                                  const real ox, const real oy, const real oz, const real h,
                                  const floatL x, const floatL y, const floatL z) {
#ifdef SDF_INLINE_BUILTINS
    floatL r;
    for (int j = 0; j < LANES; ++j) r[j] = grid_trilinear(g, nx, ny, nz, ox, oy, oz, h, x[j], y[j], z[j]);
    return r;
#else
    float a[LANES], b[LANES], c[LANES], r[LANES];
    vstoreL(x, 0, a);
    vstoreL(y, 0, b);
    vstoreL(z, 0, c);
    for (int j = 0; j < LANES; ++j) r[j] = grid_trilinear(g, nx, ny, nz, ox, oy, oz, h, a[j], b[j], c[j]);
    return vloadL(0, r);
#endif
}
