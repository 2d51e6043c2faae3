// Shadow rays (docs/design.md, Frame file `shadow`): a pass after the primary kernel, one
// work-item per pixel in every form (the packet tracers' hits too), from each hit toward each
// light, marched by the primary method's rule: 0 lit (it left the bounds, or reached a point
// light), 1 in shadow (it met the surface; or the hit faces away, n . l <= 0: its ray enters the
// body at once), 2 undecided (the step budget ran out, or f was NaN).  Its evaluations go to
// shadow_steps, apart from steps.
//
// The start: a hit of sphere tracing lies where the bound d < eps, so a ray from it would stop at
// once (self-shadow acne).  It starts at q = p + off n instead, off = shadow_offset x eps (and at
// least SHADOW_ULPS float spacings of |p|), doubled until d(q) >= 2 eps (the bound, not the
// distance, must clear the hit test: the blobs' bound is 7-16 times the distance); shadow_offset 0
// is no offset at all, and shadow_rule "fixed" keeps shadow_offset x eps without doubling (both for
// the acne stress case).  linear and grid: 2 eps doubled until f(q) > 0 (sign_start).

// lights: n_lights rows of LIGHT_STRIDE: type (0 directional, 1 point), then to_light or position
#define LIGHT_STRIDE 4
#define SH_LIT 0
#define SH_DARK 1
#define SH_UNDECIDED 2
#define SHADOW_DOUBLINGS 8
#define SHADOW_ULPS 64

// Toward light i from p: the unit direction, and in *tmax where the ray stops being able to meet
// the surface: the exit from the bounds, or the point light (from q, after the offset).
SDF_INLINE real3 light_dir(__global const real* lights, const int i, const real3 p) {
    __global const real* L = lights + LIGHT_STRIDE * i;
    const real3 v = (real3)(L[1], L[2], L[3]);
    return L[0] == 0 ? v : normalize(v - p);
}

SDF_INLINE real light_reach(__global const real* lights, const int i, __global const real* box, const real3 q,
                            const real3 l) {
    const real3 inv = (real3)(1, 1, 1) / l;
    const real3 ta = ((real3)(box[0], box[1], box[2]) - q) * inv, tb = ((real3)(box[3], box[4], box[5]) - q) * inv;
    const real3 hi = fmax(ta, tb);
    real reach = fmax(fmin(fmin(hi.x, hi.y), hi.z), (real)0);
    __global const real* L = lights + LIGHT_STRIDE * i;
    if (L[0] != 0) reach = fmin(reach, length((real3)(L[1], L[2], L[3]) - q));
    return reach;
}

SDF_INLINE real spacing_floor(const real3 p) {
#ifdef SDF_DOUBLE
    return SHADOW_ULPS * DBL_EPSILON * fmax(fmax(fabs(p.x), fabs(p.y)), fabs(p.z));
#else
    return SHADOW_ULPS * FLT_EPSILON * fmax(fmax(fabs(p.x), fabs(p.y)), fabs(p.z));
#endif
}

// The start q of a ray marched on the bound d: p + off n, off doubled until d(q) >= 2 eps.
SDF_INLINE real3 bound_start(const real3 p, const real3 nr, const real eps, const real shadow_offset,
                             const int shadow_fixed, __global const real* P, int* n) {
    if (shadow_offset == 0) return p;
    real off = fmax(shadow_offset * eps, spacing_floor(p));
    real3 q = p + off * nr;
    for (int k = 0; k < (shadow_fixed ? 0 : SHADOW_DOUBLINGS) && !(scene_d(q, P) >= 2 * eps); ++k) {
        *n += 1;
        off *= 2;
        q = p + off * nr;
    }
    *n += 1;
    return q;
}

// The start q of a ray marched on the sign of the true f: p + off n, off = 2 eps (at least the
// float-spacing floor) doubled until f(q) > 0 (linear search; the grid's probes).
SDF_INLINE real3 sign_start(const real3 p, const real3 nr, const real eps, __global const real* P, int* n) {
    real off = fmax(2 * eps, spacing_floor(p));
    real3 q = p + off * nr;
    for (int k = 0; k < SHADOW_DOUBLINGS && !(scene_f(q, P) > 0); ++k) {
        *n += 1;
        off *= 2;
        q = p + off * nr;
    }
    *n += 1;
    return q;
}

// The per-pixel loop around a method's march MARCH(q_from_p, l, i) that sets `s`.
#define SHADOW_BODY(MARCH)                                                                      \
    const int x = get_global_id(0), y = get_global_id(1), W = (int)cam[CAM_W];                    \
    if (x >= W || y >= (int)cam[CAM_H]) return;                                                   \
    const int idx = y * W + x;                                                                    \
    int n = 0;                                                                                    \
    const int hit = status[idx] == ST_HIT;                                                        \
    real3 d;                                                                                      \
    real t_unused;                                                                                \
    const real3 p = pass_hit(cam, rays, ray_mode, t_hit, x, y, idx, &d, &t_unused);                                    \
    const real3 nr = (real3)(normal[3 * idx], normal[3 * idx + 1], normal[3 * idx + 2]);         \
    for (int i = 0; i < n_lights; ++i) {                                                          \
        uchar s = SH_LIT;                                                                         \
        if (hit) {                                                                                \
            const real3 l = light_dir(lights, i, p);                                              \
            if (!(dot(nr, l) > 0)) s = SH_DARK;                                                   \
            else { MARCH }                                                                        \
        }                                                                                         \
        shadow[idx * n_lights + i] = s;                                                           \
    }                                                                                             \
    shadow_steps[idx] = n;

// The packet forms (tracer.py, pixel_passes): per light, shadow_rays writes each hit's shadow ray
// into a ray buffer (trace/rays.py's layout: the start q, the direction l, t0 the hit's t from the
// eye, the reach as its length), the method's primary packet kernel traces it, and shadow_resolve
// maps its status to the mask (HIT: shadow, MISS: lit, else undecided), so a shadow ray is marched
// by the method's own packet code; its count then includes the refinement and normal of a ray that
// meets the surface.  START sets q by the method's rule (bound_start).  The grid keeps the scalar
// pass (methods.py says why).
#define SH_TRACED 3
#define SHADOW_RAYS_BODY(START)                                                                 \
    const int x = get_global_id(0), y = get_global_id(1), W = (int)cam[CAM_W];                    \
    if (x >= W || y >= (int)cam[CAM_H]) return;                                                   \
    const int idx = y * W + x;                                                                    \
    int n = 0;                                                                                    \
    real3 d, q = (real3)(0, 0, 0), l = (real3)(0, 0, 0);                                         \
    real t_eye, len = -1;                                                                         \
    uchar s = SH_LIT;                                                                             \
    if (status[idx] == ST_HIT) {                                                                  \
        const real3 p = pass_hit(cam, rays, ray_mode, t_hit, x, y, idx, &d, &t_eye);                                   \
        const real3 nr = (real3)(normal[3 * idx], normal[3 * idx + 1], normal[3 * idx + 2]);     \
        l = light_dir(lights, light, p);                                                          \
        if (!(dot(nr, l) > 0)) s = SH_DARK;                                                       \
        else { START; len = light_reach(lights, light, box, q, l); s = SH_TRACED; }              \
    }                                                                                             \
    __global real* r = shadow_rays + RAY_STRIDE * idx;                                            \
    r[0] = q.x; r[1] = q.y; r[2] = q.z; r[3] = l.x; r[4] = l.y; r[5] = l.z;                       \
    r[6] = s == SH_TRACED ? t_eye : (real)1;  /* > 0: not the eye's own entry (packet_start) */   \
    r[7] = len;                                                                                   \
    shadow[idx * n_lights + light] = s;                                                           \
    shadow_steps[idx] = (light == 0 ? 0 : shadow_steps[idx]) + n;

#define BOUND_START q = bound_start(p, nr, eps, shadow_offset, shadow_fixed, P, &n)
__kernel void shadow_rays(SHADOW_ARGS, SHADOW_RAYS_ARGS) { SHADOW_RAYS_BODY(BOUND_START) }

__kernel void shadow_resolve(SHADOW_RESOLVE_ARGS) {
    const int x = get_global_id(0), y = get_global_id(1), W = (int)cam[CAM_W];
    if (x >= W || y >= (int)cam[CAM_H]) return;
    const int idx = y * W + x;
    const int i = idx * n_lights + light;
    if (shadow[i] != SH_TRACED) return;
    shadow[i] = sh_status[idx] == ST_HIT ? SH_DARK : sh_status[idx] == ST_MISS ? SH_LIT : SH_UNDECIDED;
    shadow_steps[idx] += sh_steps[idx];
}

// sphere tracing on the bound (sphere; relaxed too: its step rule changes the cost, not the answer)
#define MARCH_SPHERE                                                                             \
    const real3 q = bound_start(p, nr, eps, shadow_offset, shadow_fixed, P, &n);                                \
    const real reach = light_reach(lights, i, box, q, l);                                        \
    real t = 0;                                                                                   \
    s = SH_UNDECIDED;                                                                             \
    for (int k = 0; k < max_steps; ++k) {                                                         \
        const real dist = scene_d(q + t * l, P);                                                  \
        n += 1;                                                                                   \
        if (isnan(dist)) break;                                                                   \
        if (dist < eps) { s = SH_DARK; break; }                                                   \
        t += dist;                                                                                \
        if (t > reach) { s = SH_LIT; break; }                                                     \
    }

__kernel void shadow_sphere(SHADOW_ARGS) { SHADOW_BODY(MARCH_SPHERE) }

#if SCENE_SEGMENT
// segment tracing's step (trace.cl, trace_segment), each bound evaluation counted
#define MARCH_SEGMENT                                                                            \
    const real3 q = bound_start(p, nr, eps, shadow_offset, shadow_fixed, P, &n);                                \
    const real reach = light_reach(lights, i, box, q, l);                                        \
    real t = 0, sg = fmin((real)SCENE_SEG_REACH, reach);                                          \
    s = SH_UNDECIDED;                                                                             \
    for (int k = 0; k < max_steps; ++k) {                                                         \
        const real3 r = q + t * l;                                                                \
        real f, dist;                                                                             \
        scene_fd(r.x, r.y, r.z, P, &f, &dist);                                                    \
        n += 1;                                                                                   \
        if (isnan(dist)) break;                                                                   \
        if (dist < eps) { s = SH_DARK; break; }                                                   \
        const real lam = scene_fd_seg(r.x, r.y, r.z, l.x, l.y, l.z, sg, seg_ball, P);             \
        n += 1;                                                                                   \
        const real step = fmax(dist, lam >= 0 ? fmin(sg, f / lam) : (real)0);                     \
        sg = fmin(kappa * step, (real)SCENE_SEG_REACH);                                           \
        t += step;                                                                                \
        if (t > reach) { s = SH_LIT; break; }                                                     \
    }
#else
#define MARCH_SEGMENT MARCH_SPHERE
#endif
__kernel void shadow_segment(SHADOW_ARGS, SEGMENT_ARGS) { SHADOW_BODY(MARCH_SEGMENT) }

// linear search: fixed steps dt on the sign of the true f
#define MARCH_LINEAR                                                                             \
    const real3 q = sign_start(p, nr, eps, P, &n);                                                \
    const real reach = light_reach(lights, i, box, q, l);                                        \
    real t = 0;                                                                                   \
    s = SH_UNDECIDED;                                                                             \
    for (int k = 0; k < max_steps; ++k) {                                                         \
        t = fmin(t + dt, reach);                                                                  \
        const real f = scene_f(q + t * l, P);                                                     \
        n += 1;                                                                                   \
        if (isnan(f)) break;                                                                      \
        if (f <= 0) { s = SH_DARK; break; }                                                       \
        if (t >= reach) { s = SH_LIT; break; }                                                    \
    }

__kernel void shadow_linear(SHADOW_ARGS, LINEAR_ARGS) { SHADOW_BODY(MARCH_LINEAR) }
