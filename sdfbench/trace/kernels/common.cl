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

// Trilinear read of a sampled field g (nx, ny, nz, C order) with sample i at o + h * i, clamped
// to the grid: a mesh node's sampled signed distance lives in the parameter buffer like this.
SDF_INLINE real grid_trilinear(__global const real* g, const int nx, const int ny, const int nz,
                           const real ox, const real oy, const real oz, const real h,
                           const real x, const real y, const real z) {
    const real ux = clamp((x - ox) / h, (real)0, (real)(nx - 1));
    const real uy = clamp((y - oy) / h, (real)0, (real)(ny - 1));
    const real uz = clamp((z - oz) / h, (real)0, (real)(nz - 1));
    const int ix = min((int)ux, nx - 2), iy = min((int)uy, ny - 2), iz = min((int)uz, nz - 2);
    const real fx = ux - ix, fy = uy - iy, fz = uz - iz;
    const int b = (ix * ny + iy) * nz + iz, sy = nz, sx = ny * nz;
    const real c00 = mix(g[b], g[b + 1], fz), c01 = mix(g[b + sy], g[b + sy + 1], fz);
    const real c10 = mix(g[b + sx], g[b + sx + 1], fz), c11 = mix(g[b + sx + sy], g[b + sx + sy + 1], fz);
    return mix(mix(c00, c01, fy), mix(c10, c11, fy), fx);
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

// cam: eye[3], fwd[3], right[3], up[3], tan(fov_y / 2), aspect, W, H (DESIGN.md camera).
SDF_INLINE real3 camera_dir(__global const real* cam, const int x, const int y) {
    const real3 fwd = (real3)(cam[CAM_FWD], cam[CAM_FWD + 1], cam[CAM_FWD + 2]);
    const real3 right = (real3)(cam[CAM_RIGHT], cam[CAM_RIGHT + 1], cam[CAM_RIGHT + 2]);
    const real3 up = (real3)(cam[CAM_UP], cam[CAM_UP + 1], cam[CAM_UP + 2]);
    const real sx = (2 * ((real)x + (real)0.5) / cam[CAM_W] - 1) * cam[CAM_TAN_HALF_FOV] * cam[CAM_ASPECT];
    const real sy = (1 - 2 * ((real)y + (real)0.5) / cam[CAM_H]) * cam[CAM_TAN_HALF_FOV];
    const real3 d = fwd + sx * right + sy * up;
    return d / sqrt(dot(d, d));
}

// Slab test against box = lo[3], hi[3].  fmin/fmax drop the NaN of 0 * inf, so axis-parallel
// rays (direction components 0 or -0.0) are handled without a special case.
SDF_INLINE int clip_ray(const real3 o, const real3 d, __global const real* box, real* t0, real* t1) {
    const real3 inv = (real3)(1, 1, 1) / d;
    const real3 ta = ((real3)(box[0], box[1], box[2]) - o) * inv;
    const real3 tb = ((real3)(box[3], box[4], box[5]) - o) * inv;
    const real3 lo = fmin(ta, tb), hi = fmax(ta, tb);
    *t0 = fmax(fmax(lo.x, lo.y), lo.z);
    *t1 = fmin(fmin(hi.x, hi.y), hi.z);
    return *t1 >= fmax(*t0, (real)0);
}

// Unit outward normal from central differences of f; -d (facing the eye) where the gradient
// vanishes or is not finite, so a normal is always finite and unit.
SDF_INLINE real3 normal_at(const real3 p, const real h, const real3 d, __global const real* P) {
    const real3 ex = (real3)(h, 0, 0), ey = (real3)(0, h, 0), ez = (real3)(0, 0, h);
    const real3 g = (real3)(scene_f(p + ex, P) - scene_f(p - ex, P),
                            scene_f(p + ey, P) - scene_f(p - ey, P),
                            scene_f(p + ez, P) - scene_f(p - ez, P));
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
#define LAND_REACH 4
#define LAND_TOL_DIV 16
#define LAND_ITERS 24  // regula falsi evaluations of the landing at most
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

SDF_INLINE real normal_step(const real eps_t, const real t, const real h_rel, const real h_min) {
    return fmax(fmax(eps_t, h_rel * t), h_min);
}

// t_known: the last ray parameter known to be outside the surface (DESIGN.md, Frame file `t_end`):
// a hit's t, the end of the interval for a miss past it, the last certified point otherwise.
SDF_INLINE void write_result(const int idx, const uchar st, const real t, const real t_known, const real3 o,
                         const real3 d, const int n, const real eps_t, const real h_rel,
                         const real h_min, __global const real* P, __global float* depth,
                         __global uchar* status, __global float* normal, __global int* steps,
                         __global float* t_end) {
    status[idx] = st;
    steps[idx] = n;
    t_end[idx] = (float)t_known;
    if (st == ST_HIT) {
        const real3 nr = normal_at(o + t * d, normal_step(eps_t, t, h_rel, h_min), d, P);
        depth[idx] = (float)t;
        normal[3 * idx] = (float)nr.x;
        normal[3 * idx + 1] = (float)nr.y;
        normal[3 * idx + 2] = (float)nr.z;
    } else {
        depth[idx] = INFINITY;
        normal[3 * idx] = normal[3 * idx + 1] = normal[3 * idx + 2] = 0.0f;
    }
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

// The camera's ray directions (H, W, 3), for the numpy-vs-OpenCL camera test.
__kernel void camera_rays(__global const real* cam, __global real* dirs) {
    const int x = get_global_id(0), y = get_global_id(1);
    const int W = (int)cam[CAM_W], H = (int)cam[CAM_H];
    if (x >= W || y >= H) return;
    const real3 d = camera_dir(cam, x, y);
    const int i = 3 * (y * W + x);
    dirs[i] = d.x; dirs[i + 1] = d.y; dirs[i + 2] = d.z;
}
