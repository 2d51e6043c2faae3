// Distance transforms on an occupancy grid (nx, ny, nz), index i = (ix * ny + iy) * nz + iz
// (C order of a numpy (nx, ny, nz) array).  Each voxel carries the integer vector to its
// nearest feature voxel; 'far' is encoded as a large vector.  The feature set is chosen by
// the caller: inside voxels for the outside distance, outside voxels for the inside one.

#define FAR 16000  // 3 * FAR^2 must fit an int: far voxels must compare as far

SDF_INLINE int idx3(const int x, const int y, const int z, const int ny, const int nz) {
    return (x * ny + y) * nz + z;
}

SDF_INLINE int len2(const short4 v) { return (int)v.x * v.x + (int)v.y * v.y + (int)v.z * v.z; }

// Every kernel here runs on Runtime.nd_range's padded range: the first axis' work-items past
// its extent return.

// Features get vector 0, everything else FAR.
__kernel void dt_init(__global const uchar* inside, const int feature_value, const int n, __global short4* v) {
    const int i = get_global_id(0);
    if (i >= n) return;
    v[i] = inside[i] == feature_value ? (short4)(0, 0, 0, 0) : (short4)(FAR, FAR, FAR, 0);
}

// The method's simplified window (the "paper" variant): a forward raster pass taking the
// neighbours at -x, -y, -z, then a backward pass taking +x, +y, +z.  Raster order makes
// voxel (x, y, z) depend on the plane x + y + z - 1 only, so each wavefront plane x + y + z = k
// is one launch, parallel over (x, y).
__kernel void dt_paper_plane(__global short4* v, const int nx, const int ny, const int nz,
                             const int k, const int dir) {
    const int x = get_global_id(0), y = get_global_id(1);
    if (x >= nx || y >= ny) return;
    const int z = k - x - y;
    if (z < 0 || z >= nz) return;
    const int i = idx3(x, y, z, ny, nz);
    short4 cur = v[i];
    int best = len2(cur);
    for (int j = 0; j < 3; ++j) {  // the neighbour one step back along axis j
        const int sx = j == 0 ? dir : 0, sy = j == 1 ? dir : 0, sz = j == 2 ? dir : 0;
        const int px = x - sx, py = y - sy, pz = z - sz;
        if (px < 0 || py < 0 || pz < 0 || px >= nx || py >= ny || pz >= nz) continue;
        const short4 pv = v[idx3(px, py, pz, ny, nz)];
        if (pv.x >= FAR) continue;
        const short4 cand = pv - (short4)(sx, sy, sz, 0);
        const int c2 = len2(cand);
        if (c2 < best) { best = c2; cur = cand; }
    }
    v[i] = cur;
}

// Signed result: outside voxels hold +|v_out| h, inside voxels -|v_in| h.
__kernel void dt_signed(__global const uchar* inside, __global const short4* vout,
                        __global const short4* vin, const float h, const int n, __global float* dist) {
    const int i = get_global_id(0);
    if (i >= n) return;
    dist[i] = inside[i] ? -sqrt((float)len2(vin[i])) * h : sqrt((float)len2(vout[i])) * h;
}

// ---- The full transform: one field for both classes, structure of arrays, 16 lanes ----------
//
// Each voxel carries the integer vector to the nearest voxel of the *other* class: components in
// three short arrays (one per grid axis), the class (0 outside, 1 inside) in a char array.  A
// raster pass along one axis takes slice s from slice s - dir, whose 3 x 3 neighbours are final in
// this pass: a neighbour q of the voxel's own class offers q's feature (q's vector minus the step
// from q to here), a q of the other class is itself a feature.  The passes +-x, +-z, +-y in turn
// carry every feature across the volume.
//
// Why this layout: PoCL runs a work-item's code as written, so the kernel does its own SIMD.
// A work-item takes 16 voxels that are consecutive in memory (the "lane" axis, never the pass
// axis) and the 3 x 3 window is 9 unaligned 16-wide loads from the previous slice.  The volume is
// padded by one voxel on every side (and the lane axis up to a multiple of 16) with voxels of class
// PADC, which are never a feature and never change, so the kernel needs no bounds checks.  The x
// and z passes run in layout (x, z, y) with lanes along y, the y pass in layout (x, y, z) with
// lanes along z, one transpose away.  The order x, z, then y puts the other transposes where they
// are cheap: the occupancy (one byte a voxel) is read transposed as it loads, and the result is
// written in the grid's own layout (the order x, y, z put a transpose of all seven bytes on the
// result; `python benchmarks/transform.py --breakdown` times each stage).  Loads and stores go
// through typedefs of alignment 1 and 2: PoCL leaves vload16/select as calls, which halve the
// speed (measured).

#define W 16
#define PADC 2
typedef short16 __attribute__((aligned(2))) short16_u;
typedef char16 __attribute__((aligned(1))) char16_u;
#define LOAD_S(p) (*(__global const short16_u*)(p))
#define LOAD_C(p) (*(__global const char16_u*)(p))

// |v|^2 of 16 voxels, a mask over those squares back to 16 short lanes (lane_mask), and a mask of
// 16 chars to 16 short lanes (char_mask16).  On PoCL with AVX2,
// vpunpck{l,h}wd interleaves two components within each 128-bit half and vpmaddwd squares and
// adds each pair: 4 shuffles and 4 multiply-adds where sign-extending every component and vpmulld
// take 9 conversions and 6 multiplies.  The squares then come in unpack order (lanes 0-3, 8-11 in
// the first int8, 4-7, 12-15 in the second); packssdw, in-lane too, restores the lane order of a
// mask.  Only comparisons between such squares are made, so the order is never seen.
#if defined(SDF_INLINE_BUILTINS) && defined(__AVX2__)
#define UNPACK_LO(a, b) __builtin_shufflevector(a, b, 0, 16, 1, 17, 2, 18, 3, 19, 8, 24, 9, 25, 10, 26, 11, 27)
#define UNPACK_HI(a, b) __builtin_shufflevector(a, b, 4, 20, 5, 21, 6, 22, 7, 23, 12, 28, 13, 29, 14, 30, 15, 31)
#define MADD(a) __builtin_ia32_pmaddwd256(a, a)
SDF_INLINE int16 len2_16(const short16 a, const short16 b, const short16 c) {
    const short16 z = (short16)(0);
    const short16 ablo = UNPACK_LO(a, b), abhi = UNPACK_HI(a, b), clo = UNPACK_LO(c, z), chi = UNPACK_HI(c, z);
    return (int16)(MADD(ablo) + MADD(clo), MADD(abhi) + MADD(chi));
}
SDF_INLINE short16 lane_mask(const int16 m) { return __builtin_ia32_packssdw256(m.lo, m.hi); }
SDF_INLINE short16 char_mask16(const char16 m) { return convert_short16(m); }
#else
// Conversions in 8-lane halves: PoCL's library takes 16-lane vectors in a 512-bit register, an ABI
// that AVX2 builds break (the results come back wrong), so this form runs there too and the tests
// compare it with the one above (SDFBENCH_INLINE_BUILTINS=0).
SDF_INLINE int16 widen16(const short16 a) { return (int16)(convert_int8(a.lo), convert_int8(a.hi)); }
SDF_INLINE int16 len2_16(const short16 a, const short16 b, const short16 c) {
    const int16 x = widen16(a), y = widen16(b), z = widen16(c);
    return x * x + y * y + z * z;
}
SDF_INLINE short16 lane_mask(const int16 m) { return (short16)(convert_short8(m.lo), convert_short8(m.hi)); }
SDF_INLINE short16 char_mask16(const char16 m) { return (short16)(convert_short8(m.lo), convert_short8(m.hi)); }
#endif

// One slice s of a pass in direction dir.  vp, vr, vl: the vector components along the pass axis,
// the row axis and the lane axis; sa, sr: strides of slice and row (lane stride 1), padded
// coordinates.  Global size (groups = lanes / 16, rows).  A neighbour q is a feature when its class is the
// other one of 0 and 1 (class xor mine is 1; PADC, 2, never is); lanes of PADC voxels (the lane
// axis' tail) are left as they were.
__kernel void dt_pass(__global short* vp, __global short* vr, __global short* vl, __global const char* cls,
                      const int sa, const int sr, const int s, const int dir, const int groups) {
    if (get_global_id(0) >= groups) return;
    const int i = s * sa + (get_global_id(1) + 1) * sr + 1 + get_global_id(0) * W;
    const char16 me = LOAD_C(cls + i);
    const short16 p0 = LOAD_S(vp + i), r0 = LOAD_S(vr + i), l0 = LOAD_S(vl + i);
    short16 cp = p0, cr = r0, cl = l0;
    int16 best = len2_16(cp, cr, cl);
    const int prev = i - dir * sa;
#ifdef SDF_INLINE_BUILTINS
    {   // the next launch's voxels: a CPU's next-line prefetch helps the passes that walk up in
        // memory, not those that walk down (without it the -z and -y passes are the slow ones:
        // `python benchmarks/transform.py --breakdown`)
        const int next = i + dir * sa;
        __builtin_prefetch(vp + next); __builtin_prefetch(vr + next); __builtin_prefetch(vl + next);
        __builtin_prefetch(cls + next);
    }
#endif
#pragma unroll
    for (int d1 = -1; d1 <= 1; ++d1) {
#pragma unroll
        for (int d2 = -1; d2 <= 1; ++d2) {
            // step = here - q = (dir, -d1, -d2); candidate = (q's vector or 0) - step
            const int j = prev + d1 * sr + d2;
            const short16 feature = char_mask16((LOAD_C(cls + j) ^ me) == (char16)(1));
            const short16 qp = (feature ? (short16)0 : LOAD_S(vp + j)) - (short16)(dir);
            const short16 qr = (feature ? (short16)0 : LOAD_S(vr + j)) + (short16)(d1);
            const short16 ql = (feature ? (short16)0 : LOAD_S(vl + j)) + (short16)(d2);
            const int16 c2 = len2_16(qp, qr, ql);
            const int16 better = c2 < best;
            best = better ? c2 : best;
            const short16 take = lane_mask(better);
            cp = take ? qp : cp;
            cr = take ? qr : cr;
            cl = take ? ql : cl;
        }
    }
    const short16 pad = char_mask16(me == (char16)(PADC));
    *(__global short16_u*)(vp + i) = pad ? p0 : cp;
    *(__global short16_u*)(vr + i) = pad ? r0 : cr;
    *(__global short16_u*)(vl + i) = pad ? l0 : cl;
}

SDF_INLINE int pad_index(const int a, const int b, const int c, const int n1, const int m2) {
    return (a * (n1 + 2) + b) * m2 + c;
}

// occupancy (nx, ny, nz) -> the padded layout (x, z, y): dims (nx + 2, nz + 2, k2), every voxel far.
// Global size (nz + 2, nx + 2): one padded row (a, b) = (x + 1, z + 1) per work-item, its lanes in
// loops (a work-item per voxel cost PoCL 3 ns each at 256^3).
__kernel void dt_load(__global const uchar* occ, __global short* vx, __global short* vy, __global short* vz,
                      __global char* cls, const int nx, const int ny, const int nz, const int k2) {
    const int b = get_global_id(0), a = get_global_id(1);
    if (b > nz + 1) return;
    const int j0 = pad_index(a, b, 0, nz, k2);
    for (int c = 0; c < k2; ++c) { vx[j0 + c] = FAR; vy[j0 + c] = FAR; vz[j0 + c] = FAR; cls[j0 + c] = PADC; }
    if (a == 0 || a > nx || b == 0 || b > nz) return;
    __global const uchar* o = occ + (a - 1) * ny * nz + b - 1;  // voxel (x, 0, z); y has stride nz
    for (int c = 1; c <= ny; ++c) cls[j0 + c] = o[(c - 1) * nz];
}

// Swap the last two axes: padded (n0 + 2, n1 + 2, m2) -> padded (n0 + 2, n2 + 2, k2).
// Global size (k2, n2 + 2, n0 + 2) over the destination's (c, b, a): consecutive work-items write
// consecutive voxels (PoCL vectorises dimension 0: the stores are vector stores, the loads gathers).
__kernel void dt_swap(__global const short* ax, __global const short* ay, __global const short* az,
                      __global const char* ac, __global short* bx, __global short* by, __global short* bz,
                      __global char* bc, const int n1, const int n2, const int m2, const int k2) {
    const int c = get_global_id(0), b = get_global_id(1), a = get_global_id(2);
    if (c >= k2) return;
    const int j = pad_index(a, b, c, n2, k2);
    const int pad = b == 0 || b > n2 || c == 0 || c > n1;
    const int i = pad_index(a, c, b, n1, m2);
    bx[j] = pad ? FAR : ax[i];
    by[j] = pad ? FAR : ay[i];
    bz[j] = pad ? FAR : az[i];
    bc[j] = pad ? PADC : ac[i];
}

// Signed distance (nx, ny, nz) from the padded layout (x, y, z): outside +|v| h, inside -|v| h.
// Global size (nz, ny, nx).
__kernel void dt_finish(__global const short* vx, __global const short* vy, __global const short* vz,
                        __global const char* cls, const int ny, const int nz, const int m2, const float h,
                        __global float* dist) {
    const int z = get_global_id(0), y = get_global_id(1), x = get_global_id(2);
    if (z >= nz) return;
    const int j = pad_index(x + 1, y + 1, z + 1, ny, m2);
    const float l = sqrt((float)((int)vx[j] * vx[j] + (int)vy[j] * vy[j] + (int)vz[j] * vz[j])) * h;
    dist[(x * ny + y) * nz + z] = cls[j] ? -l : l;
}
