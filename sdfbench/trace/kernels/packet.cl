// Packet form: LANES rays per packet (8 or 16, set with -D LANES=N), a 4 x 2 or 4 x 4 tile of
// pixels (a tile crosses fewer silhouettes than a row of 16: fewer lanes idle while one grazes), in
// floatN lanes, so PoCL runs the data-dependent marches as vector code.  Each work-item traces two
// packets, one tile above the other, with their steps interleaved in one loop: a step is a chain
// of dependent operations, and two independent chains keep the core busy while each waits
// (`python benchmarks/kernel_ab.py` times such a change against the code before).  Lanes that
// finish are masked and a packet goes on while any lane is active; each lane follows the scalar
// kernel's formulas.  Float only.  Lane masks are intN (-1 true), as OpenCL vector comparisons
// give them, so a step count adds one in the masked lanes as `n -= mask` (one operation where
// select(n, n + 1, mask) is two).

// lanes.cl (pasted before the scene's packet code) defines floatL, intL and the lane helpers.
#define TILE_X 4  // a packet is a TILE_X x TILE_ROWS tile of pixels
#define TILE_ROWS (LANES / TILE_X)

// A tile wholly inside the image reads its rays as whole rows: a row's TILE_X rays are 32
// consecutive floats (RAY_STRIDE 8), read as four 8-wide loads, and each field is a shuffle of
// them (gathering and scattering lanes one float at a time through private arrays was the larger
// part of the 16-lane sphere tracer's frame).  a<r>, b<r>: row r's first and second two rays;
// TILE_FIELD(s08) takes field 0 of each ray (.s0 and .s8 of both), s19 field 1, and so on.
// 8-wide, not vload16: PoCL's library vload16 takes a 512-bit register, an ABI that AVX2 builds
// break (the portable build read wrong rays).
#if RAY_STRIDE != 8 || TILE_X != 4
#error "the tile's row loads assume 8 floats per ray and 4 rays per row"
#endif
#define TILE_HALF(p, k) (float16)(vload8(2 * (k), p), vload8(2 * (k) + 1, p))
#define TILE_ROW(r, p, pitch) const float16 a##r = TILE_HALF((p) + (r) * (pitch), 0), b##r = TILE_HALF((p) + (r) * (pitch), 1);
#if LANES == 16
#define TILE_LOAD(p, pitch) TILE_ROW(0, p, pitch) TILE_ROW(1, p, pitch) TILE_ROW(2, p, pitch) TILE_ROW(3, p, pitch)
#define TILE_FIELD(sw) (floatL)(a0.sw, b0.sw, a1.sw, b1.sw, a2.sw, b2.sw, a3.sw, b3.sw)
#else
#define TILE_LOAD(p, pitch) TILE_ROW(0, p, pitch) TILE_ROW(1, p, pitch)
#define TILE_FIELD(sw) (floatL)(a0.sw, b0.sw, a1.sw, b1.sw)
#endif

// m: the lanes whose value is wanted (the others may come back as anything)
SDF_INLINE floatL scene_dL(const floatL x, const floatL y, const floatL z, __global const real* P, const intL m) {
    floatL f, d;
    scene_fd_packet(x, y, z, P, m, &f, &d);
    return d;
}

// f alone.  Where the nodes all have their gradient (SCENE_GRADIENT) it comes from scene_fg_packet,
// whose gradient the compiler drops: the same f (Node.fgrad adds the same terms in the same order),
// but a blob loop there enters a blob only where its support holds one of the lanes' points, where
// scene_fd_packet's enters every blob within the support grown by the largest radius, which its
// distance bound needs, so the grid tracer's probes and regula falsi in lanes enter fewer blobs.
// The scalar kernels' scene_f keeps scene_fd: there the same change made the scalar grid tracer
// slower on the blobs (`python benchmarks/kernel_ab.py OLD NEW --set scalar` compares the two).
SDF_INLINE floatL scene_fL(const floatL x, const floatL y, const floatL z, __global const real* P, const intL m) {
#if SCENE_GRADIENT
    floatL f, gx, gy, gz;
    scene_fg_packet(x, y, z, P, m, &f, &gx, &gy, &gz);
#else
    floatL f, d;
    scene_fd_packet(x, y, z, P, m, &f, &d);
#endif
    return f;
}

// ex, ey, ez: the entry into the bounds, t0 its t from the eye (t is from the entry).  tk: the last
// t known outside where a kernel knows better than the default rule (a hit's t, else
// min(t, tend)); NaN elsewhere
typedef struct { floatL ex, ey, ez, dx, dy, dz, t0, t, tend, tk; intL active, st, n; } Packet;

#if LANES == 16
#define LANE_IDS (intL)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15)
#else
#define LANE_IDS (intL)(0, 1, 2, 3, 4, 5, 6, 7)
#endif

// common.cl's make_ray in lanes (ray_mode 1), the same formulas in the same order: lane j's pixel
// is (x0 + j % TILE_X, y0 + j / TILE_X), a lane off the image tracing its last pixel.
SDF_INLINE void packet_make_rays(__global const real* cam, const int x0, const int y0, Packet* k, floatL* len) {
    const intL j = LANE_IDS;
    // the bounds broadcast to intL: Oclgrind 21.10 computes min(intN, int) wrongly (garbage lanes)
    const floatL x = convert_floatL(min(x0 + (j % TILE_X), (intL)((int)cam[CAM_W] - 1)));
    const floatL y = convert_floatL(min(y0 + j / TILE_X, (intL)((int)cam[CAM_H] - 1)));
    const float th = cam[CAM_TAN_HALF_FOV];
    const floatL sx = (2 * (x + 0.5f) / cam[CAM_W] - 1) * th * cam[CAM_ASPECT];
    const floatL sy = (1 - 2 * (y + 0.5f) / cam[CAM_H]) * th;
    floatL dx = cam[CAM_FWD] + sx * cam[CAM_RIGHT] + sy * cam[CAM_UP];
    floatL dy = cam[CAM_FWD + 1] + sx * cam[CAM_RIGHT + 1] + sy * cam[CAM_UP + 1];
    floatL dz = cam[CAM_FWD + 2] + sx * cam[CAM_RIGHT + 2] + sy * cam[CAM_UP + 2];
    const floatL n = sqrt(dx * dx + dy * dy + dz * dz);
    dx /= n; dy /= n; dz /= n;
    const float ex = cam[CAM_EYE], ey = cam[CAM_EYE + 1], ez = cam[CAM_EYE + 2];
    floatL t_in = (floatL)(NAN), t_out = (floatL)(NAN);
#define PACKET_SLAB(d, e, c)                                                                   \
    {                                                                                      \
        const floatL ta = (cam[CAM_LO + c] - e) / d, tb = (cam[CAM_HI + c] - e) / d;       \
        const intL nan_ = isnan(ta) | isnan(tb);  /* numpy's minimum keeps it; nanmax skips it */ \
        t_in = select(fmax(t_in, fmin(ta, tb)), t_in, nan_);                               \
        t_out = select(fmin(t_out, fmax(ta, tb)), t_out, nan_);                            \
    }
    PACKET_SLAB(dx, ex, 0) PACKET_SLAB(dy, ey, 1) PACKET_SLAB(dz, ez, 2)
#undef PACKET_SLAB
    const floatL t_lo = fmax(t_in, 0.0f), t_hi = fmin(t_out, (floatL)(cam[CAM_T_MAX]));
    const intL ok = (t_out >= t_lo) & (t_hi >= t_lo);
    *len = select((floatL)(-1), t_hi - t_lo, ok);
    k->t0 = select((floatL)(0), t_lo, ok);
    k->ex = select((floatL)(ex), ex + t_lo * dx, ok); k->ey = select((floatL)(ey), ey + t_lo * dy, ok);
    k->ez = select((floatL)(ez), ez + t_lo * dz, ok);
    k->dx = dx; k->dy = dy; k->dz = dz;
}

// The packet's rays, made from the camera (ray_mode 1) or gathered from a ray buffer (the host's,
// trace/rays.py, or a pass's shadow rays), and the INSIDE test where the eye is inside the bounds
// (one scalar evaluation serves every lane: they share the eye).
SDF_INLINE Packet packet_start(__global const real* P, __global const real* cam, __global const real* rays,
                               const int ray_mode, const int x0, const int y0) {
    Packet k;
    const int W = (int)cam[CAM_W], H = (int)cam[CAM_H];
    floatL len;
    if (ray_mode) {
        packet_make_rays(cam, x0, y0, &k, &len);
    } else if (x0 + TILE_X <= W && y0 + TILE_ROWS <= H) {  // the whole tile inside the image
        TILE_LOAD(rays + RAY_STRIDE * (y0 * W + x0), RAY_STRIDE * W)
        k.ex = TILE_FIELD(s08); k.ey = TILE_FIELD(s19); k.ez = TILE_FIELD(s2a);
        k.dx = TILE_FIELD(s3b); k.dy = TILE_FIELD(s4c); k.dz = TILE_FIELD(s5d);
        k.t0 = TILE_FIELD(s6e); len = TILE_FIELD(s7f);
    } else {
        float v[RAY_STRIDE][LANES];  // [field][lane]
        for (int j = 0; j < LANES; ++j) {  // lanes off the image trace its last pixel (not stored)
            const int x = min(x0 + j % TILE_X, W - 1), y = min(y0 + j / TILE_X, H - 1);
            __global const real* r = rays + RAY_STRIDE * (y * W + x);
            for (int c = 0; c < RAY_STRIDE; ++c) v[c][j] = r[c];
        }
        k.ex = vloadL(0, v[0]); k.ey = vloadL(0, v[1]); k.ez = vloadL(0, v[2]);
        k.dx = vloadL(0, v[3]); k.dy = vloadL(0, v[4]); k.dz = vloadL(0, v[5]);
        k.t0 = vloadL(0, v[6]); len = vloadL(0, v[7]);
    }
    k.active = len >= 0;
    k.t = select((floatL)(INFINITY), (floatL)(0), k.active);
    k.tend = select((floatL)(INFINITY), len, k.active);
    k.tk = select((floatL)(NAN), (floatL)(INFINITY), ~k.active);  // off the bounds: outside all along
    k.st = (intL)(ST_MISS);
    k.n = (intL)(0);
    const intL at_eye = k.active & (k.t0 == 0);  // the lanes whose entry is the eye
    if (any(at_eye)) {
        const float f0 = scene_f((real3)(cam[CAM_EYE], cam[CAM_EYE + 1], cam[CAM_EYE + 2]), P);
        k.n = select(k.n, k.n + 1, at_eye);
        if (isnan(f0)) { k.st = select(k.st, (intL)(ST_INVALID), at_eye); k.active &= ~at_eye; }
        else if (f0 < 0) { k.st = select(k.st, (intL)(ST_INSIDE), at_eye); k.active &= ~at_eye; }
    }
    k.st = select(k.st, (intL)(ST_BUDGET), k.active);
    return k;
}

// Row r of the tile (lanes i0..i3) to the outputs: a vector store per row and output, the
// normals' 12 interleaved floats as three.
#define TILE_STORE_ROW(r, i0, i1, i2, i3)                                                   \
    {                                                                                      \
        const int o = (y0 + (r)) * W + x0;                                                 \
        vstore4(dep.s##i0##i1##i2##i3, 0, depth + o);                                      \
        vstore4(k.n.s##i0##i1##i2##i3, 0, steps + o);                                      \
        vstore4(tk.s##i0##i1##i2##i3, 0, t_end + o);                                       \
        vstore4(th.s##i0##i1##i2##i3, 0, t_hit + o);                                       \
        const int4 s4 = k.st.s##i0##i1##i2##i3;                                            \
        vstore4((uchar4)((uchar)s4.x, (uchar)s4.y, (uchar)s4.z, (uchar)s4.w), 0, status + o); \
        vstore4((float4)(nx.s##i0, ny.s##i0, nz.s##i0, nx.s##i1), 0, normal + 3 * o);      \
        vstore4((float4)(ny.s##i1, nz.s##i1, nx.s##i2, ny.s##i2), 1, normal + 3 * o);      \
        vstore4((float4)(nz.s##i2, nx.s##i3, ny.s##i3, nz.s##i3), 2, normal + 3 * o);      \
    }
#if LANES == 16
#define TILE_STORE TILE_STORE_ROW(0, 0, 1, 2, 3) TILE_STORE_ROW(1, 4, 5, 6, 7) \
                   TILE_STORE_ROW(2, 8, 9, a, b) TILE_STORE_ROW(3, c, d, e, f)
#else
#define TILE_STORE TILE_STORE_ROW(0, 0, 1, 2, 3) TILE_STORE_ROW(1, 4, 5, 6, 7)
#endif

// Normals of the lanes that hit (central differences in lanes, the scalar formula), then the
// stores of every lane inside the image.
SDF_INLINE void packet_finish(const Packet k, const float h_normal,
                          __global const real* P, __global const real* cam, const int x0, const int y0,
                          __global float* depth, __global uchar* status, __global float* normal,
                          __global int* steps, __global float* t_end, __global float* t_hit) {
    const int W = (int)cam[CAM_W];
    const intL hit = k.st == (intL)(ST_HIT);
    floatL nx = 0, ny = 0, nz = 0;
    if (any(hit)) {
        const floatL qx = k.ex + k.t * k.dx, qy = k.ey + k.t * k.dy, qz = k.ez + k.t * k.dz;
#if SCENE_GRADIENT  // common.cl's normal_at in lanes
        floatL f;
        scene_fg_packet(qx, qy, qz, P, hit, &f, &nx, &ny, &nz);
#else
        const floatL h = fmax((floatL)(h_normal), NORMAL_H_ULPS * FLT_EPSILON * fmax(fmax(fabs(qx), fabs(qy)), fabs(qz)));
        nx = scene_fL(qx + h, qy, qz, P, hit) - scene_fL(qx - h, qy, qz, P, hit);
        ny = scene_fL(qx, qy + h, qz, P, hit) - scene_fL(qx, qy - h, qz, P, hit);
        nz = scene_fL(qx, qy, qz + h, P, hit) - scene_fL(qx, qy, qz - h, P, hit);
#endif
        const floatL len = sqrt(nx * nx + ny * ny + nz * nz);
        const intL ok = (len > 0) & isfinite(len);
        nx = select(-k.dx, nx / len, ok); ny = select(-k.dy, ny / len, ok); nz = select(-k.dz, nz / len, ok);
        nx = select((floatL)(0), nx, hit); ny = select((floatL)(0), ny, hit); nz = select((floatL)(0), nz, hit);
    }
    const floatL dep = select((floatL)(INFINITY), k.t0 + k.t, hit);
    const floatL th = select((floatL)(INFINITY), k.t, hit);
    const floatL tk = k.t0 + select(select(k.tk, fmin(k.t, k.tend), isnan(k.tk)), k.t, hit);
    const int H = (int)cam[CAM_H];
    if (x0 + TILE_X <= W && y0 + TILE_ROWS <= H) {  // the whole tile inside the image: row stores
        TILE_STORE
        return;
    }
    float ad[LANES], anx[LANES], any_[LANES], anz[LANES], ak[LANES], ah[LANES];
    int as[LANES], an[LANES];
    vstoreL(dep, 0, ad); vstoreL(nx, 0, anx); vstoreL(ny, 0, any_); vstoreL(nz, 0, anz); vstoreL(tk, 0, ak); vstoreL(th, 0, ah);
    vstoreL(k.st, 0, as); vstoreL(k.n, 0, an);
    for (int j = 0; j < LANES; ++j) {
        const int x = x0 + j % TILE_X, y = y0 + j / TILE_X;
        if (x >= W || y >= H) continue;
        const int idx = y * W + x;
        depth[idx] = ad[j];
        status[idx] = (uchar)as[j];
        steps[idx] = an[j];
        t_end[idx] = ak[j];
        t_hit[idx] = ah[j];
        normal[3 * idx] = anx[j]; normal[3 * idx + 1] = any_[j]; normal[3 * idx + 2] = anz[j];
    }
}

#define SPHERE_STEP(k, e)                                                                  \
    {                                                                                      \
        const floatL dist = scene_dL(k.ex + k.t * k.dx, k.ey + k.t * k.dy, k.ez + k.t * k.dz, P, k.active); \
        k.n -= k.active;                                                                          \
        const intL bad = k.active & isnan(dist);                                           \
        k.st = select(k.st, (intL)(ST_INVALID), bad);                                      \
        k.active &= ~bad;                                                                  \
        if (eps_rel) e = select(e, eps * (k.t0 + k.t), k.active);  /* else e stays eps */           \
        const intL hit = k.active & (dist < e);                                            \
        k.st = select(k.st, (intL)(ST_HIT), hit);                                          \
        k.active &= ~hit;                                                                  \
        k.t = select(k.t, k.t + dist, k.active);                                           \
        const intL out = k.active & (k.t > k.tend);                                        \
        k.st = select(k.st, (intL)(ST_MISS), out);                                         \
        k.active &= ~out;                                                                  \
    }

__kernel void trace_sphere_packet(TRACE_ARGS, LAND_ARGS) {  // landing: scalar only (refused on the host)
    const int x0 = TILE_X * get_global_id(0), y0 = 2 * (LANES / TILE_X) * get_global_id(1);
    if (x0 >= (int)cam[CAM_W] || y0 >= (int)cam[CAM_H]) return;
    const int y1 = y0 + LANES / TILE_X;
    Packet a = packet_start(P, cam, rays, ray_mode, x0, y0), b = packet_start(P, cam, rays, ray_mode, x0, y1);
    floatL ea = (floatL)(eps), eb = (floatL)(eps);
    for (int i = 0; i < max_steps && (any(a.active) || any(b.active)); ++i) {
        SPHERE_STEP(a, ea)
        SPHERE_STEP(b, eb)
    }
    packet_finish(a, h_normal, P, cam, x0, y0, depth, status, normal, steps, t_end, t_hit);
    if (y1 < (int)cam[CAM_H]) packet_finish(b, h_normal, P, cam, x0, y1, depth, status, normal, steps, t_end, t_hit);
}

#if SCENE_SEGMENT
#define SEGMENT_BOUND(k, dist, s)                                                         \
    {                                                                                      \
        const floatL px = k.ex + k.t * k.dx, py = k.ey + k.t * k.dy, pz = k.ez + k.t * k.dz;     \
        floatL f, d_;                                                                      \
        scene_fd_packet(px, py, pz, P, k.active, &f, &d_);                                 \
        dist = d_;                                                                         \
        k.n -= k.active;                                                                          \
        const intL bad = k.active & isnan(dist);                                           \
        k.st = select(k.st, (intL)(ST_INVALID), bad);                                      \
        k.active &= ~bad;                                                                  \
        if (eps_rel) e##k = select(e##k, eps * (k.t0 + k.t), k.active);  /* else e stays eps */      \
        const intL hit = k.active & (dist < e##k);                                         \
        k.st = select(k.st, (intL)(ST_HIT), hit);                                          \
        k.active &= ~hit;                                                                  \
        if (any(k.active)) {                                                               \
            const floatL lam = scene_fd_packet_seg(px, py, pz, k.dx, k.dy, k.dz, s, seg_ball, P, k.active); \
            k.n -= k.active;                                                                      \
            dist = fmax(dist, select((floatL)(0), fmin(s, f / lam), lam >= 0));            \
            s = select(s, fmin(kappa * dist, (floatL)(SCENE_SEG_REACH)), k.active);        \
        }                                                                                  \
        k.t = select(k.t, k.t + dist, k.active);                                           \
        const intL out = k.active & (k.t > k.tend);                                        \
        k.st = select(k.st, (intL)(ST_MISS), out);                                         \
        k.active &= ~out;                                                                  \
    }
#endif

// The scalar kernel's segment tracing in lanes; without a segment bound, SPHERE_STEP itself.
__kernel void trace_segment_packet(TRACE_ARGS, SEGMENT_ARGS) {
    const int x0 = TILE_X * get_global_id(0), y0 = 2 * (LANES / TILE_X) * get_global_id(1);
    if (x0 >= (int)cam[CAM_W] || y0 >= (int)cam[CAM_H]) return;
    const int y1 = y0 + LANES / TILE_X;
    Packet a = packet_start(P, cam, rays, ray_mode, x0, y0), b = packet_start(P, cam, rays, ray_mode, x0, y1);
    floatL ea = (floatL)(eps), eb = (floatL)(eps);
#if SCENE_SEGMENT
    floatL sa = fmin((floatL)(SCENE_SEG_REACH), a.tend - a.t), sb = fmin((floatL)(SCENE_SEG_REACH), b.tend - b.t);
    floatL da, db;
#endif
    for (int i = 0; i < max_steps && (any(a.active) || any(b.active)); ++i) {
#if SCENE_SEGMENT
        SEGMENT_BOUND(a, da, sa)
        SEGMENT_BOUND(b, db, sb)
#else
        SPHERE_STEP(a, ea)
        SPHERE_STEP(b, eb)
#endif
    }
    packet_finish(a, h_normal, P, cam, x0, y0, depth, status, normal, steps, t_end, t_hit);
    if (y1 < (int)cam[CAM_H]) packet_finish(b, h_normal, P, cam, x0, y1, depth, status, normal, steps, t_end, t_hit);
}

// The z pairs (g[o + off], g[o + off + 1]) of every lane's cell o = bb[j], into lo and hi
#define GRID_ZP(j, off) const float2 p##j = vload2(0, g + bb[0x##j] + (off));
#if LANES == 16
#define GRID_ZPAIRS(off, lo, hi) {                                                                \
        GRID_ZP(0, off) GRID_ZP(1, off) GRID_ZP(2, off) GRID_ZP(3, off) GRID_ZP(4, off) GRID_ZP(5, off) GRID_ZP(6, off) GRID_ZP(7, off) \
        GRID_ZP(8, off) GRID_ZP(9, off) GRID_ZP(a, off) GRID_ZP(b, off) GRID_ZP(c, off) GRID_ZP(d, off) GRID_ZP(e, off) GRID_ZP(f, off) \
        lo = (floatL)(p0.x, p1.x, p2.x, p3.x, p4.x, p5.x, p6.x, p7.x, p8.x, p9.x, pa.x, pb.x, pc.x, pd.x, pe.x, pf.x); \
        hi = (floatL)(p0.y, p1.y, p2.y, p3.y, p4.y, p5.y, p6.y, p7.y, p8.y, p9.y, pa.y, pb.y, pc.y, pd.y, pe.y, pf.y); }
#else
#define GRID_ZPAIRS(off, lo, hi) {                                                                \
        GRID_ZP(0, off) GRID_ZP(1, off) GRID_ZP(2, off) GRID_ZP(3, off) GRID_ZP(4, off) GRID_ZP(5, off) GRID_ZP(6, off) GRID_ZP(7, off) \
        lo = (floatL)(p0.x, p1.x, p2.x, p3.x, p4.x, p5.x, p6.x, p7.x);                           \
        hi = (floatL)(p0.y, p1.y, p2.y, p3.y, p4.y, p5.y, p6.y, p7.y); }
#endif

// Manual trilinear reads in lanes (a gather of the eight corners per lane); m: the lanes whose
// value is wanted.  Every lane gathers, so every lane's index must be in bounds: a finished lane's
// t is +inf (its point inf or NaN), a lane of a tile over the image's edge traces a copy, a NaN
// ray gives NaN.  The coordinates are clamped in float by fmax/fmin, which return the other
// operand for a NaN (clamp's result for a NaN is undefined, and so is a NaN or an infinity
// converted to int: Oclgrind counted 236 to over 1000 reads outside the grid a frame), and
// the lanes outside m read sample 0.
SDF_INLINE floatL grid_bufferL(__global const float* g, const int nx, const int ny, const int nz,
                           floatL ux, floatL uy, floatL uz, const intL m) {
    ux = fmin(fmax(ux, 0.0f), nx - 1 - 1e-4f); uy = fmin(fmax(uy, 0.0f), ny - 1 - 1e-4f); uz = fmin(fmax(uz, 0.0f), nz - 1 - 1e-4f);
    // the bounds broadcast to intL: Oclgrind 21.10 computes min(intN, int) wrongly (garbage lanes)
    const intL ix = min(convert_intL(floor(ux)), (intL)(nx - 2)), iy = min(convert_intL(floor(uy)), (intL)(ny - 2)),
               iz = min(convert_intL(floor(uz)), (intL)(nz - 2));
    const floatL fx = ux - convert_floatL(ix), fy = uy - convert_floatL(iy), fz = uz - convert_floatL(iz);
    const intL b = select((intL)(0), (ix * ny + iy) * nz + iz, m);
    const int sy = nz, sx = ny * nz;
    int bb[LANES];
    vstoreL(b, 0, bb);
    // each corner pair along z is two adjacent floats, read as one float2: half the loads of
    // eight scalar reads a lane, and the pairs' halves go straight into the lanes
    floatL lo0, hi0, lo1, hi1, lo2, hi2, lo3, hi3;
    GRID_ZPAIRS(0, lo0, hi0) GRID_ZPAIRS(sy, lo1, hi1) GRID_ZPAIRS(sx, lo2, hi2) GRID_ZPAIRS(sx + sy, lo3, hi3)
    const floatL c00 = mix(lo0, hi0, fz), c01 = mix(lo1, hi1, fz);
    const floatL c10 = mix(lo2, hi2, fz), c11 = mix(lo3, hi3, fz);
    return mix(mix(c00, c01, fy), mix(c10, c11, fy), fx);
}

// The grid tracer in lanes (buffer sampling): the scalar kernel's steps, probes and refinement.
// The grid tracer in lanes, two packets per work-item like the sphere tracer.  The state of one
// packet between the passes of its march (see the scalar kernel): the ray in grid coordinates,
// the lanes still marching, the bracket found by the probes.
typedef struct { floatL ux, uy, uz, dux, duy, duz, dist, t_out, f_out, t_in, f_in; intL todo, march, bracket; } GridRays;

#define GRID_STEP(k, s)                                                                      \
    if (any(s.march)) {                                                                      \
        const floatL dl = grid_bufferL(g, nx, ny, nz, s.ux + k.t * s.dux, s.uy + k.t * s.duy, s.uz + k.t * s.duz, s.march); \
        s.dist = select(s.dist, dl, s.march);                                               \
        k.n -= s.march;                                                                            \
        if (grid_eps > 0) s.march &= ~(s.dist < grid_eps * h);                              \
        k.t = select(k.t, k.t + fmax(s.dist - corr * h, 0.0f), s.march);                    \
        s.march &= ~(k.t > k.tend);                                                          \
    }

// After a march: classify, probe past the near lanes, and send grazing lanes back (s->todo).
SDF_INLINE void grid_probe(Packet* k, GridRays* s, const int pass, const int resumes, const float corr,
                           const float delta, const float h, __global const real* P) {
    const intL gone = s->todo & (k->t > k->tend);
    k->st = select(k->st, (intL)(ST_MISS), gone);
    const intL far = s->todo & ~gone & (s->dist > (corr + 2.0f) * h);  // iterations ran out far away
    k->st = select(k->st, (intL)(ST_BUDGET), far);
    k->tk = select(k->tk, (floatL)(NAN), gone | far);  // the default rule: min(t, tend)
    const intL near = s->todo & ~gone & ~far;
    s->todo = (intL)(0);
    if (!any(near)) return;
    s->t_out = select(s->t_out, k->t, near);
    s->f_out = select(s->f_out, scene_fL(k->ex + k->t * k->dx, k->ey + k->t * k->dy, k->ez + k->t * k->dz, P, near), near);
    s->t_in = select(s->t_in, s->t_out, near);
    s->f_in = select(s->f_in, s->f_out, near);
    k->n -= near;
    for (int j = 1; j <= GRID_PROBES; ++j) {
        const intL pa = near & (s->f_in > 0) & (s->t_in < k->tend);
        if (!any(pa)) break;
        s->t_out = select(s->t_out, s->t_in, pa); s->f_out = select(s->f_out, s->f_in, pa);
        s->t_in = select(s->t_in, fmin(k->t + j * (corr + delta) * h, k->tend), pa);
        s->f_in = select(s->f_in, scene_fL(k->ex + s->t_in * k->dx, k->ey + s->t_in * k->dy, k->ez + s->t_in * k->dz, P, pa), pa);
        k->n -= pa;
    }
    // t_end: the last probe with f > 0 (the first with f <= 0 is not outside)
    k->tk = select(k->tk, select(select(k->t, s->t_out, s->f_out > 0), s->t_in, s->f_in > 0), near);
    const intL bad = near & (isnan(s->f_in) | isnan(s->f_out) | ((s->f_in <= 0) & (s->f_out <= 0)));
    const intL miss = near & ~bad & (s->f_in > 0);
    // no inside point past a near approach: a grazing ray, which marches on from the last probe
    const intL graze = pass < resumes ? miss & (s->t_in < k->tend) : (intL)(0);  // masks are -1, not 1
    k->t = select(k->t, s->t_in, graze);
    s->todo = graze;
    k->st = select(k->st, (intL)(ST_INVALID), bad);
    k->st = select(k->st, (intL)(ST_MISS), miss & ~graze);
    s->bracket |= near & ~bad & ~miss;
}

// Illinois regula falsi in lanes (refine_root's rules) on the bracketed lanes.
SDF_INLINE void grid_refine(Packet* k, const GridRays* s, const int refine_iters, const float eps,
                            __global const real* P) {
    if (!any(s->bracket)) return;
    floatL ta = s->t_out, fa = s->f_out, tb = s->t_in, fb = s->f_in;
    intL side = (intL)(0);
    intL ref = s->bracket & (tb - ta > eps);
    for (int j = 0; j < refine_iters && any(ref); ++j) {
        floatL tm = (ta * fb - tb * fa) / (fb - fa);
        tm = select(0.5f * (ta + tb), tm, (tm > ta) & (tm < tb));
        const floatL fm = scene_fL(k->ex + tm * k->dx, k->ey + tm * k->dy, k->ez + tm * k->dz, P, ref);
        k->n -= ref;
        const intL pos = ref & (fm > 0), neg = ref & ~(fm > 0);
        ta = select(ta, tm, pos); fb = select(fb, 0.5f * fb, pos & (side == 1));
        fa = select(fa, fm, pos); side = select(side, (intL)(1), pos);
        tb = select(tb, tm, neg); fa = select(fa, 0.5f * fa, neg & (side == -1));
        fb = select(fb, fm, neg); side = select(side, (intL)(-1), neg);
        ref &= ~(neg & (fm == 0)) & (tb - ta > eps);
    }
    k->t = select(k->t, tb, s->bracket);
    k->st = select(k->st, (intL)(ST_HIT), s->bracket);
}

SDF_INLINE GridRays grid_rays(const Packet k, const float ox, const float oy, const float oz, const float h) {
    GridRays s;
    s.ux = (k.ex - ox) / h; s.uy = (k.ey - oy) / h; s.uz = (k.ez - oz) / h;  // the entry in grid coordinates
    s.dux = k.dx / h; s.duy = k.dy / h; s.duz = k.dz / h;  // as the scalar kernel: no division in the loop
    s.dist = (floatL)(INFINITY);
    s.t_out = s.f_out = s.t_in = s.f_in = (floatL)(0);
    s.todo = k.active; s.march = (intL)(0); s.bracket = (intL)(0);
    return s;
}

__kernel void trace_grid_packet(GRID_ARGS, GRID_BUFFER) {
    const int x0 = TILE_X * get_global_id(0), y0 = 2 * (LANES / TILE_X) * get_global_id(1);
    if (x0 >= (int)cam[CAM_W] || y0 >= (int)cam[CAM_H]) return;
    const int y1 = y0 + LANES / TILE_X;
    Packet a = packet_start(P, cam, rays, ray_mode, x0, y0), b = packet_start(P, cam, rays, ray_mode, x0, y1);
    GridRays sa = grid_rays(a, ox, oy, oz, h), sb = grid_rays(b, ox, oy, oz, h);
    for (int pass = 0; pass <= resumes && (any(sa.todo) || any(sb.todo)); ++pass) {  // grazing rays march again
        sa.march = sa.todo; sb.march = sb.todo;
        sa.dist = sb.dist = (floatL)(INFINITY);
        for (int i = 0; i < iters && (any(sa.march) || any(sb.march)); ++i) {
            GRID_STEP(a, sa)  // the two packets' steps interleave: each hides the other's latency
            GRID_STEP(b, sb)
        }
        grid_probe(&a, &sa, pass, resumes, corr, delta, h, P);
        grid_probe(&b, &sb, pass, resumes, corr, delta, h, P);
    }
    grid_refine(&a, &sa, refine_iters, eps, P);
    grid_refine(&b, &sb, refine_iters, eps, P);
    packet_finish(a, h_normal, P, cam, x0, y0, depth, status, normal, steps, t_end, t_hit);
    if (y1 < (int)cam[CAM_H]) packet_finish(b, h_normal, P, cam, x0, y1, depth, status, normal, steps, t_end, t_hit);
}
