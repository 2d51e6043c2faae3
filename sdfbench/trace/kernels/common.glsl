// The GLSL forms of common.cl's shared steps (camera rays, normals, root refinement, landing,
// the result), after the scene's generated sdfb_scene_fd.  One invocation traces one pixel of
// a chunk of rows: pixel (x, sdfb_row0 + y) of gl_GlobalInvocationID (x, y), written at
// y * W + x of the chunk's output buffers.  Every loop is bounded and every evaluation counted.

uniform float sdfb_cam[SDFB_CAM_SIZE];  // Camera.cl_args, laid out by CL_LAYOUT (SDFB_CAM_*)
layout(std430, binding = SDFB_BIND_RAYS) readonly buffer sdfb_RayBlock { float sdfb_rays[]; };
layout(std430, binding = SDFB_BIND_DEPTH) writeonly buffer sdfb_DepthBlock { float sdfb_depth[]; };
layout(std430, binding = SDFB_BIND_STATUS) writeonly buffer sdfb_StatusBlock { int sdfb_status[]; };
layout(std430, binding = SDFB_BIND_NORMAL) writeonly buffer sdfb_NormalBlock { vec4 sdfb_normal[]; };
layout(std430, binding = SDFB_BIND_STEPS) writeonly buffer sdfb_StepsBlock { int sdfb_steps[]; };
layout(std430, binding = SDFB_BIND_T_END) writeonly buffer sdfb_TEndBlock { float sdfb_t_end[]; };

uniform int sdfb_ray_mode;    // 1: make the camera rays here (make_ray), 0: read sdfb_rays
uniform float sdfb_eps;
uniform int sdfb_eps_rel;     // eps_mode == "relative"
uniform int sdfb_max_steps;
uniform float sdfb_h_normal;  // tolerances.normal_step of the scene

float sdfb_scene_f(const vec3 p) { float f, d; sdfb_scene_fd(p, f, d); return f; }
float sdfb_scene_d(const vec3 p) { float f, d; sdfb_scene_fd(p, f, d); return d; }

// OpenCL's fmax / fmin: the number where one operand is a NaN (GLSL's max and min are undefined there).
float sdfb_fmax(const float a, const float b) { return isnan(a) ? b : isnan(b) ? a : max(a, b); }
float sdfb_fmin(const float a, const float b) { return isnan(a) ? b : isnan(b) ? a : min(a, b); }

vec3 sdfb_cam3(const int off) { return vec3(sdfb_cam[off], sdfb_cam[off + 1], sdfb_cam[off + 2]); }

void sdfb_slab(const float ta, const float tb, inout float t_in, inout float t_out) {
    if (isnan(ta) || isnan(tb)) return;
    t_in = sdfb_fmax(t_in, min(ta, tb));
    t_out = sdfb_fmin(t_out, max(ta, tb));
}

// common.cl's make_ray: the camera ray of pixel (x, y), clipped to the bounds.
void sdfb_make_ray(const float x, const float y, out vec3 o, out vec3 d, out float t0, out float len) {
    const float th = sdfb_cam[SDFB_CAM_TAN_HALF_FOV];
    const float sx = (2.0 * (x + 0.5) / sdfb_cam[SDFB_CAM_W] - 1.0) * th * sdfb_cam[SDFB_CAM_ASPECT];
    const float sy = (1.0 - 2.0 * (y + 0.5) / sdfb_cam[SDFB_CAM_H]) * th;
    const vec3 eye = sdfb_cam3(SDFB_CAM_EYE);
    const vec3 dd = sdfb_cam3(SDFB_CAM_FWD) + sx * sdfb_cam3(SDFB_CAM_RIGHT) + sy * sdfb_cam3(SDFB_CAM_UP);
    d = dd / sqrt(dot(dd, dd));
    const vec3 ta = (sdfb_cam3(SDFB_CAM_LO) - eye) / d, tb = (sdfb_cam3(SDFB_CAM_HI) - eye) / d;
    float t_in = sdfb_NAN, t_out = sdfb_NAN;
    sdfb_slab(ta.x, tb.x, t_in, t_out);
    sdfb_slab(ta.y, tb.y, t_in, t_out);
    sdfb_slab(ta.z, tb.z, t_in, t_out);
    const float t_lo = sdfb_fmax(t_in, 0.0), t_hi = sdfb_fmin(t_out, sdfb_cam[SDFB_CAM_T_MAX]);
    const bool ok = t_out >= t_lo && t_hi >= t_lo;
    len = ok ? t_hi - t_lo : -1.0;
    t0 = ok ? t_lo : 0.0;
    o = ok ? eye + t_lo * d : eye;
}

// The ray of pixel (x, y) (row yl of the chunk): made from the camera, or read from the host's
// float64 rays rounded once (rays.ray_buffer's layout, SDFB_RAY_STRIDE floats a pixel).
void sdfb_read_ray(const int x, const int y, const int yl, out vec3 o, out vec3 d, out float t0,
                   out float len) {
    if (sdfb_ray_mode != 0) {
        sdfb_make_ray(float(x), float(y), o, d, t0, len);
        return;
    }
    const int r = SDFB_RAY_STRIDE * (yl * int(sdfb_cam[SDFB_CAM_W]) + x);
    o = vec3(sdfb_rays[r], sdfb_rays[r + 1], sdfb_rays[r + 2]);
    d = vec3(sdfb_rays[r + 3], sdfb_rays[r + 4], sdfb_rays[r + 5]);
    t0 = sdfb_rays[r + 6];
    len = sdfb_rays[r + 7];
}

// Unit outward normal: the analytic gradient (SDFB_GRADIENT: the scene has one and normals =
// "gradient"), else central differences of f at step h; -d where the gradient vanishes or is
// not finite.
vec3 sdfb_normal_at(const vec3 p, const float h, const vec3 d) {
#if SDFB_GRADIENT
    float f;
    vec3 g;
    sdfb_scene_fg(p, f, g);
#else
    const vec3 ex = vec3(h, 0.0, 0.0), ey = vec3(0.0, h, 0.0), ez = vec3(0.0, 0.0, h);
    const vec3 g = vec3(sdfb_scene_f(p + ex) - sdfb_scene_f(p - ex),
                        sdfb_scene_f(p + ey) - sdfb_scene_f(p - ey),
                        sdfb_scene_f(p + ez) - sdfb_scene_f(p - ez));
#endif
    const float len = sqrt(dot(g, g));
    if (!(len > 0.0) || isinf(len) || isnan(len)) return -d;
    return g / len;
}

// common.cl's normal_step: h_normal, at least SDFB_NORMAL_H_ULPS float spacings at p.
float sdfb_normal_step(const vec3 p) {
    const float m = max(max(abs(p.x), abs(p.y)), abs(p.z));
    return max(sdfb_h_normal, SDFB_NORMAL_H_ULPS * 1.1920928955078125e-7 * m);
}

// common.cl's refine_root: Illinois regula falsi on f between ta (fa > 0) and tb (fb <= 0).
float sdfb_refine_root(const vec3 o, const vec3 d, float ta, float fa, float tb, float fb,
                       const int iters, const float tol, inout int n, out float ta_out) {
    int side = 0;
    float tm = tb;
    for (int j = 0; j < iters && tb - ta > tol; ++j) {
        tm = (ta * fb - tb * fa) / (fb - fa);
        if (!(tm > ta && tm < tb)) tm = 0.5 * (ta + tb);
        const float fm = sdfb_scene_f(o + tm * d);
        n += 1;
        if (fm > 0.0) {
            ta = tm; fa = fm;
            if (side == 1) fb *= 0.5;
            side = 1;
        } else {
            tb = tm; fb = fm;
            if (side == -1) fa *= 0.5;
            side = -1;
            if (fm == 0.0) break;
        }
    }
    ta_out = ta;
    return tb;
}

// common.cl's land_hit (landing = "secant").
float sdfb_land_hit(const vec3 o, const vec3 d, const float t, const float t_out, const float eps_t,
                    const int refine_iters, inout int n, inout float t_known) {
    float f0, d0;
    sdfb_scene_fd(o + t * d, f0, d0);
    n += 1;
    float ta = t, fa = f0, tb, fb;
    if (!(f0 > 0.0)) {
        ta = t_out;
        fa = sdfb_scene_f(o + ta * d);
        n += 1;
        if (!(fa > 0.0) || !(ta < t)) return t;
        tb = t; fb = f0;
    } else {
        const float f1 = sdfb_scene_f(o + (t + eps_t) * d);
        n += 1;
        const float g = (f1 - f0) / eps_t;
        if (!(g < 0.0) || !(d0 > 0.0)) return t;
        tb = t + min(2.0 * f0 / -g, SDFB_LAND_REACH * eps_t * (f0 / d0) / -g);
        fb = sdfb_scene_f(o + tb * d);
        n += 1;
        if (!(fb <= 0.0)) return t;
    }
    return sdfb_refine_root(o, d, ta, fa, tb, fb, refine_iters, eps_t / SDFB_LAND_TOL_DIV, n, t_known);
}

// common.cl's start_ray: the ray's interval [t, tend] from its entry, INSIDE and MISS decided.
bool sdfb_start_ray(const int x, const int y, const int yl, out vec3 o, out vec3 d, out float t0,
                    out float t, out float tend, out int st, inout int n) {
    sdfb_read_ray(x, y, yl, o, d, t0, tend);
    st = SDFB_ST_MISS;
    t = 0.0;
    if (!(tend >= 0.0)) {
        t = tend = sdfb_INF;
        return false;
    }
    if (t0 == 0.0) {
        const float f0 = sdfb_scene_f(o);
        n += 1;
        if (isnan(f0)) { st = SDFB_ST_INVALID; return false; }
        if (f0 < 0.0) { st = SDFB_ST_INSIDE; return false; }
    }
    st = SDFB_ST_BUDGET;
    return true;
}

// common.cl's write_result, at the chunk's index idx.
void sdfb_write_result(const int idx, const int st, const float t, const float t_known, const vec3 o,
                       const vec3 d, const float t0, const int n) {
    sdfb_status[idx] = st;
    sdfb_steps[idx] = n;
    float te = t0 + t_known;
    if (st == SDFB_ST_HIT) {
        const vec3 p = o + t * d;
        const vec3 nr = sdfb_normal_at(p, sdfb_normal_step(p), d);
        const float dep = t0 + t;
        // a landed hit's bracket end stays below its depth (the float before it: nextafter)
        if (t_known < t && te >= dep && dep > 0.0) te = uintBitsToFloat(floatBitsToUint(dep) - 1u);
        sdfb_depth[idx] = dep;
        sdfb_normal[idx] = vec4(nr, 0.0);  // one store a pixel (std430 pads a vec3 to 16 bytes)
    } else {
        sdfb_depth[idx] = sdfb_INF;
        sdfb_normal[idx] = vec4(0.0);
    }
    sdfb_t_end[idx] = te;
}
