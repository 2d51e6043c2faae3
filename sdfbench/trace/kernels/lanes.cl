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

// The blob cull of the packet form's f and gradient (codegen's CLWriter.blob_fgrad): the box of
// the lanes' points, and which blobs' supports reach it.  A blob whose support misses the box adds
// exactly nothing to any lane's f or gradient, so the sum over the blobs the box lists, in their
// order, is the sum over all of them bit for bit.

// lane_minL, lane_maxL: the least and the greatest of v over the lanes whose mask m is set (+inf
// and -inf where none is; fmin and fmax pass over a NaN lane)
#if LANES == 16
#define LANES_TO8(op, w) op((w).lo, (w).hi)
#else
#define LANES_TO8(op, w) (w)
#endif
#define LANE_REDUCE(name, op, none)                                                          \
    SDF_INLINE float name(const intL m, const floatL v) {                                    \
        const float8 a = LANES_TO8(op, select((floatL)(none), v, m));                         \
        return op(op(op(a.s0, a.s1), op(a.s2, a.s3)), op(op(a.s4, a.s5), op(a.s6, a.s7)));    \
    }
LANE_REDUCE(lane_minL, fmin, INFINITY)
LANE_REDUCE(lane_maxL, fmax, -INFINITY)

#define BLOB_CHUNK 32  // blobs of one cull mask (codegen's BLOB_CHUNK)

// Bit j set where blob j of a chunk may reach the box [lo, hi]: s holds the chunk's 32 centres' x,
// then their y, z and the squared radius of the test (the support's, grown by a margin that float
// rounding cannot cross).  A NaN in the box lists every blob; padding has a radius^2 of -1.
SDF_INLINE uint blob_box_bits(__global const float* s, const int n, const float lx, const float ly, const float lz,
                              const float hx, const float hy, const float hz) {
    uint bits = 0;
    for (int c = 0; c < min(BLOB_CHUNK, n) / 8; ++c) {  // n: the blobs from this chunk's first; by 8 (padding)
        const float8 cx = vload8(c, s), cy = vload8(c, s + BLOB_CHUNK), cz = vload8(c, s + 2 * BLOB_CHUNK);
        const float8 gx = fmax(fmax(lx - cx, cx - hx), 0.0f), gy = fmax(fmax(ly - cy, cy - hy), 0.0f),
                     gz = fmax(fmax(lz - cz, cz - hz), 0.0f);
        const int8 near = ~(gx * gx + gy * gy + gz * gz >= vload8(c, s + 3 * BLOB_CHUNK)) & (int8)(1, 2, 4, 8, 16, 32, 64, 128);
        const int4 b4 = near.lo | near.hi;
        const int2 b2 = b4.lo | b4.hi;
        bits |= (uint)(b2.x | b2.y) << (8 * c);
    }
    return bits;
}

// The number of the lowest set bit of b (b != 0)
SDF_INLINE int lowest_bit(const uint b) {
#ifdef SDF_INLINE_BUILTINS
    return __builtin_ctz(b);
#else
    return 31 - (int)clz(b & (0u - b));
#endif
}
