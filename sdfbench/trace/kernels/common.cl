// Shared by every sdfbench program: precision, status codes, camera rays, bounds clipping,
// normals and root refinement.  The scene's scene_fd() is generated and pasted after this file.
#ifdef SDF_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double real;
typedef double3 real3;
#else
typedef float real;
typedef float3 real3;
#endif

// Value selection that the emitted code uses instead of `if`, so the same scene code can be
// emitted for a packet of rays in vector lanes (where a comparison is a lane mask).
#define SEL(c, a, b) ((c) ? (a) : (b))
#define ANY(c) (c)

// ST_MISS ... ST_INVALID (frame.py's status codes) and CAM_* (the camera buffer's offsets,
// scene/camera.py) are defined before this file by the program assembly (trace/programs.py).

SDF_INLINE void scene_fd(const real x, const real y, const real z, __global const real* P,
                     real* f_out, real* d_out);
#if SCENE_GRADIENT
SDF_INLINE void scene_fg(const real x, const real y, const real z, __global const real* P,
                         real* f_out, real* gx, real* gy, real* gz);
#endif
// particle.cl's (a particle texture's generated scene_uv calls it where precompute = false)
SDF_INLINE int particle_flow(const real x, const real y, const real z, const real cx, const real cy,
                             const real cz, const real r, const real h, __global const real* P,
                             real* qx, real* qy, real* qz);

// Trilinear read of a sampled field g (nx, ny, nz, C order) with sample i at o + h * i, clamped
// to the grid: a mesh node's sampled signed distance lives in the parameter buffer like this.
// fmax/fmin return the other operand for a NaN, so a NaN point (a finished packet lane's) reads
// the grid's corner; clamp's result and a NaN's conversion to int are undefined.
SDF_INLINE real grid_trilinear(__global const real* g, const int nx, const int ny, const int nz,
                           const real ox, const real oy, const real oz, const real h,
                           const real x, const real y, const real z) {
    const real ux = fmin(fmax((x - ox) / h, (real)0), (real)(nx - 1));
    const real uy = fmin(fmax((y - oy) / h, (real)0), (real)(ny - 1));
    const real uz = fmin(fmax((z - oz) / h, (real)0), (real)(nz - 1));
    const int ix = min((int)ux, nx - 2), iy = min((int)uy, ny - 2), iz = min((int)uz, nz - 2);
    const real fx = ux - ix, fy = uy - iy, fz = uz - iz;
    const int b = (ix * ny + iy) * nz + iz, sy = nz, sx = ny * nz;
    const real c00 = mix(g[b], g[b + 1], fz), c01 = mix(g[b + sy], g[b + sy + 1], fz);
    const real c10 = mix(g[b + sx], g[b + sx + 1], fz), c11 = mix(g[b + sx + sy], g[b + sx + sy + 1], fz);
    return mix(mix(c00, c01, fy), mix(c10, c11, fy), fx);
}

// Bilinear read of a linear RGB image (h, w, 3, row 0 at v = 0) at u, v in [0, 1), repeating, between
// texel centres: a texture's image lives in the parameter buffer like this (scene/textures.py).
SDF_INLINE void image_bilinear(__global const real* img, const int w, const int h, const real u, const real v,
                               real* r, real* g, real* b) {
    const real x = u * w - (real)0.5, y = v * h - (real)0.5;
    const real x0 = floor(x), y0 = floor(y), fx = x - x0, fy = y - y0;
    const int j0 = ((int)x0 % w + w) % w, i0 = ((int)y0 % h + h) % h, j1 = (j0 + 1) % w, i1 = (i0 + 1) % h;
    __global const real* a = img + 3 * (i0 * w + j0);
    __global const real* bq = img + 3 * (i0 * w + j1);
    __global const real* c = img + 3 * (i1 * w + j0);
    __global const real* dq = img + 3 * (i1 * w + j1);
    *r = ((1 - fx) * a[0] + fx * bq[0]) * (1 - fy) + ((1 - fx) * c[0] + fx * dq[0]) * fy;
    *g = ((1 - fx) * a[1] + fx * bq[1]) * (1 - fy) + ((1 - fx) * c[1] + fx * dq[1]) * fy;
    *b = ((1 - fx) * a[2] + fx * bq[2]) * (1 - fy) + ((1 - fx) * c[2] + fx * dq[2]) * fy;
}

SDF_INLINE real scene_f(const real3 p, __global const real* P) {
    real f, d;
    scene_fd(p.x, p.y, p.z, P, &f, &d);
    return f;
}

SDF_INLINE real scene_d(const real3 p, __global const real* P) {
    real f, d;
    scene_fd(p.x, p.y, p.z, P, &f, &d);
    return d;
}

// One slab of make_ray's clip: a NaN end (0 / 0) leaves the interval as it is (numpy's minimum
// keeps the NaN, which nanmax skips); fmax / fmin of NaN and a number give the number.
SDF_INLINE void slab(const real ta, const real tb, real* t_in, real* t_out) {
    if (isnan(ta) || isnan(tb)) return;
    *t_in = fmax(*t_in, fmin(ta, tb));
    *t_out = fmin(*t_out, fmax(ta, tb));
}

// The camera ray of pixel (x, y), made here in the trace's precision (ray_mode 1): pinhole.directions,
// pinhole.clip_to_bounds and rays.ray_buffer's formulas in their order, from the camera buffer (its
// basis, the bounds lo / hi and t_max).  *o the entry, *d the unit direction, *t0 the entry's t,
// *len the length inside the bounds (< 0: it misses them, and *o is the eye, *t0 0).
SDF_INLINE void make_ray(__global const real* cam, const real x, const real y, real3* o, real3* d, real* t0, real* len) {
    const real th = cam[CAM_TAN_HALF_FOV];
    const real sx = (2 * (x + (real)0.5) / cam[CAM_W] - 1) * th * cam[CAM_ASPECT];
    const real sy = (1 - 2 * (y + (real)0.5) / cam[CAM_H]) * th;
    const real3 eye = vload3(0, cam + CAM_EYE);
    const real3 dd = vload3(0, cam + CAM_FWD) + sx * vload3(0, cam + CAM_RIGHT) + sy * vload3(0, cam + CAM_UP);
    *d = dd / sqrt(dot(dd, dd));
    const real3 ta = (vload3(0, cam + CAM_LO) - eye) / *d, tb = (vload3(0, cam + CAM_HI) - eye) / *d;
    real t_in = NAN, t_out = NAN;
    slab(ta.x, tb.x, &t_in, &t_out); slab(ta.y, tb.y, &t_in, &t_out); slab(ta.z, tb.z, &t_in, &t_out);
    const real t_lo = fmax(t_in, (real)0), t_hi = fmin(t_out, cam[CAM_T_MAX]);
    const int ok = t_out >= t_lo && t_hi >= t_lo;
    *len = ok ? t_hi - t_lo : (real)-1;
    *t0 = ok ? t_lo : (real)0;
    *o = ok ? eye + t_lo * *d : eye;
}

// The ray of pixel idx: made from the camera (ray_mode 1, make_ray), or read from the host's ray
// buffer (ray_mode 0: trace/rays.py, computed in float64, or a pass's shadow rays): *o the entry
// into the bounds, *len its length there (< 0: it misses them).
// RAY_STRIDE: reals a ray (rays.RAY_STRIDE, in the program header)
SDF_INLINE void read_ray(__global const real* cam, __global const real* rays, const int ray_mode, const int x,
                         const int y, real3* o, real3* d, real* t0, real* len) {
    if (ray_mode) {  // pixel (x, y), not idx: its / and % made LLVM emit a `freeze`, which Oclgrind cannot check
        make_ray(cam, (real)x, (real)y, o, d, t0, len);
        return;
    }
    __global const real* r = rays + RAY_STRIDE * (y * (int)cam[CAM_W] + x);
    *o = (real3)(r[0], r[1], r[2]);
    *d = (real3)(r[3], r[4], r[5]);
    *t0 = r[6];
    *len = r[7];
}

// The passes after the primary kernel (shadow.cl, texture.cl, shade.cl): the hit point of pixel idx,
// (x, y) of index idx, entry + t_hit d, its ray's direction in *d and its t from the eye in *t.
SDF_INLINE real3 pass_hit(__global const real* cam, __global const real* rays, const int ray_mode,
                          __global const float* t_hit, const int x, const int y, const int idx, real3* d, real* t) {
    real3 o;
    real t0, len_unused;
    read_ray(cam, rays, ray_mode, x, y, &o, d, &t0, &len_unused);
    *t = t0 + (real)t_hit[idx];
    return o + (real)t_hit[idx] * *d;
}

// Unit outward normal: the analytic gradient where the scene's nodes all have one (SCENE_GRADIENT:
// one evaluation, Node.fgrad), else central differences of f at step h (six); -d (facing the eye)
// where the gradient vanishes or is not finite, so a normal is always finite and unit.
SDF_INLINE real3 normal_at(const real3 p, const real h, const real3 d, __global const real* P) {
#if SCENE_GRADIENT
    real f, gx, gy, gz;
    scene_fg(p.x, p.y, p.z, P, &f, &gx, &gy, &gz);
    const real3 g = (real3)(gx, gy, gz);
#else
    const real3 ex = (real3)(h, 0, 0), ey = (real3)(0, h, 0), ez = (real3)(0, 0, h);
    const real3 g = (real3)(scene_f(p + ex, P) - scene_f(p - ex, P),
                            scene_f(p + ey, P) - scene_f(p - ey, P),
                            scene_f(p + ez, P) - scene_f(p - ez, P));
#endif
    const real len = sqrt(dot(g, g));
    if (!(len > 0) || !isfinite(len)) return -d;
    return g / len;
}

// Illinois regula falsi on the true f between ta (f = fa > 0) and tb (f = fb <= 0), at most
// `iters` evaluations (each counted in *n); stops when the bracket is narrower than tol.
SDF_INLINE real refine_root(const real3 o, const real3 d, real ta, real fa, real tb, real fb,
                        const int iters, const real tol, __global const real* P, int* n, real* ta_out) {
    int side = 0;
    real tm = tb;
    for (int j = 0; j < iters && tb - ta > tol; ++j) {
        tm = (ta * fb - tb * fa) / (fb - fa);
        if (!(tm > ta && tm < tb)) tm = (real)0.5 * (ta + tb);  // keep inside the bracket
        const real fm = scene_f(o + tm * d, P);
        *n += 1;
        if (fm > 0) {
            ta = tm; fa = fm;
            if (side == 1) fb *= (real)0.5;
            side = 1;
        } else {
            tb = tm; fb = fm;
            if (side == -1) fa *= (real)0.5;
            side = -1;
            if (fm == 0) break;
        }
    }
    *ta_out = ta;  // the last point known outside
    return tb;     // the first point known inside (or on) the surface
}

// The `landing = "secant"` option of the analytic tracers: after d < eps at t, land on the true
// surface.  f falls along the ray at the rate g (a forward difference over eps_t); twice Newton's
// step, at most LAND_REACH eps_t (f / d) / |g| (that is LAND_REACH x eps R / |n . d|, R = L / |grad f|,
// how far short of the surface a bound-based hit can stop), must reach f <= 0: then regula falsi
// to eps_t / LAND_TOL_DIV on that bracket, and *t_known becomes its outside end.  No sign change,
// or f not falling: the plain hit is kept (a fallback; its t_end is its t).  A hit already inside
// (f <= 0 at t) is bracketed from t_out, the last point the march knew outside.
// LAND_REACH, LAND_TOL_DIV, LAND_ITERS (regula falsi evaluations of the landing at most): in the
// program header (programs.KERNEL_CONSTANTS), shared with the GLSL kernels
SDF_INLINE real land_hit(const real3 o, const real3 d, const real t, const real t_out, const real eps_t,
                         const int refine_iters, __global const real* P, int* n, real* t_known) {
    real f0, d0;
    const real3 p = o + t * d;
    scene_fd(p.x, p.y, p.z, P, &f0, &d0);
    *n += 1;
    real ta = t, fa = f0, tb, fb;
    if (!(f0 > 0)) {
        ta = t_out;
        fa = scene_f(o + ta * d, P);
        *n += 1;
        if (!(fa > 0) || !(ta < t)) return t;
        tb = t; fb = f0;
    } else {
        const real f1 = scene_f(o + (t + eps_t) * d, P);
        *n += 1;
        const real g = (f1 - f0) / eps_t;
        if (!(g < 0) || !(d0 > 0)) return t;
        tb = t + fmin(2 * f0 / -g, LAND_REACH * eps_t * (f0 / d0) / -g);
        fb = scene_f(o + tb * d, P);
        *n += 1;
        if (!(fb <= 0)) return t;
    }
    real t_in = refine_root(o, d, ta, fa, tb, fb, refine_iters, eps_t / LAND_TOL_DIV, P, n, t_known);
    return t_in;
}

// The central-difference step: h_normal (tolerances.NORMAL_H_ROOT of the precision times the
// scene's feature size: truncation and rounding balance near the cube root of the precision),
// at least NORMAL_H_ULPS spacings of the float at p, so that p + h and p - h stay apart.
SDF_INLINE real normal_step(const real3 p, const real h_normal) {
    const real m = fmax(fmax(fabs(p.x), fabs(p.y)), fabs(p.z));
#ifdef SDF_DOUBLE
    return fmax(h_normal, NORMAL_H_ULPS * DBL_EPSILON * m);
#else
    return fmax(h_normal, NORMAL_H_ULPS * FLT_EPSILON * m);
#endif
}

// t and t_known are from the entry o (t0 from the eye).  t_known: the last ray parameter known to
// be outside the surface (docs/design.md, Frame file `t_end`): a hit's t, the end of the interval
// for a miss past it, the last certified point otherwise.
SDF_INLINE void write_result(const int idx, const uchar st, const real t, const real t_known, const real3 o,
                         const real3 d, const real t0, const int n, const real h_normal,
                         __global const real* P, __global real* depth,
                         __global uchar* status, __global float* normal, __global int* steps,
                         __global real* t_end, __global float* t_hit) {
    status[idx] = st;
    t_hit[idx] = st == ST_HIT ? (float)t : INFINITY;  // from the entry: where shadow rays start
    steps[idx] = n;
    // depth and t_end in the trace's precision (a double trace of a far scene keeps its t)
    real te = t0 + t_known;
    if (st == ST_HIT) {
        const real3 p = o + t * d;
        const real3 nr = normal_at(p, normal_step(p, h_normal), d, P);
        const real dep = t0 + t;
        // a landed hit's bracket end stays below its depth after t0 is added (the host tells
        // landed hits from fallbacks by t_end < depth); every t before t_known is outside too
        if (t_known < t && te >= dep) te = nextafter(dep, (real)0);
        depth[idx] = dep;
        normal[3 * idx] = (float)nr.x;
        normal[3 * idx + 1] = (float)nr.y;
        normal[3 * idx + 2] = (float)nr.z;
    } else {
        depth[idx] = INFINITY;
        normal[3 * idx] = normal[3 * idx + 1] = normal[3 * idx + 2] = 0.0f;
    }
    t_end[idx] = te;
}

// The scene's f and d at points (n, 3): for the tests that compare against numpy.
__kernel void eval_fd(__global const real* P, __global const real* pts, const int n,
                      __global real* f, __global real* d) {
    const int i = get_global_id(0);
    if (i >= n) return;
    real fv, dv;
    scene_fd(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2], P, &fv, &dv);
    f[i] = fv;
    d[i] = dv;
}
