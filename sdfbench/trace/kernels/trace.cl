// Analytic tracers: sphere tracing, over-relaxed sphere tracing, linear search.
// Every kernel: one work-item per pixel, bounded loops, every f / d evaluation counted.

// TRACE_ARGS: the kernels' common arguments, declared once in trace/programs.py

// Common start: the ray from its entry o into the bounds (t0 from the eye), its interval [*t,
// *tend] = [0, length], and INSIDE / MISS decided early.  Returns 1 when marching should go on.
SDF_INLINE int start_ray(__global const real* P, __global const real* cam, __global const real* rays, const int ray_mode,
                         const int x, const int y, real3* o, real3* d, real* t0, real* t, real* tend, uchar* st, int* n) {
    read_ray(cam, rays, ray_mode, x, y, o, d, t0, tend);
    *st = ST_MISS;
    *t = 0;
    if (!(*tend >= 0)) {  // off the bounds: outside all along (t_end = inf)
        *t = *tend = INFINITY;
        return 0;
    }
    if (*t0 == 0) {  // the eye is inside the bounds: is it inside the solid?
        const real f0 = scene_f(*o, P);
        *n += 1;
        if (isnan(f0)) { *st = ST_INVALID; return 0; }
        if (f0 < 0) { *st = ST_INSIDE; return 0; }
    }
    *st = ST_BUDGET;
    return 1;
}

__kernel void trace_sphere(TRACE_ARGS, LAND_ARGS) {
    const int x = get_global_id(0), y = get_global_id(1), W = (int)cam[CAM_W];
    if (x >= W || y >= (int)cam[CAM_H]) return;
    real3 o, d;
    real t, tend, t0, e = eps;
    uchar st;
    int n = 0;
    real t_known = 0, t_out = 0;
    if (start_ray(P, cam, rays, ray_mode, x, y, &o, &d, &t0, &t, &tend, &st, &n)) {
        t_out = t;
        for (int i = 0; i < max_steps; ++i) {
            const real dist = scene_d(o + t * d, P);
            n += 1;
            if (isnan(dist)) { st = ST_INVALID; break; }
            e = eps_rel ? eps * (t0 + t) : eps;
            if (dist < e) { st = ST_HIT; break; }
            t_out = t;
            t += dist;
            if (t > tend) { st = ST_MISS; break; }
        }
    }
    t_known = fmin(t, tend);
    if (st == ST_HIT && landing) t = land_hit(o, d, t, t_out, e, LAND_ITERS, P, &n, &t_known);
    write_result(y * W + x, st, t, t_known, o, d, t0, n, h_normal, P, depth, status, normal, steps, t_end, t_hit);
}

// Segment tracing (Galin et al. 2020): step |f| / lambda, lambda a Lipschitz bound of f over the
// segment [t, t + s] ahead (scene_fd_seg; seg_ball: over the ball of radius s instead), at most s
// and never less than the ball bound d; the next segment is kappa times this step (the paper's
// growth rule).  The hit test is sphere tracing's, d < eps on the same bound, so the two stop by
// one rule.  A tree with no segment bound (every primitive but blobs is an exact distance, L = 1)
// compiles to sphere tracing (SCENE_SEGMENT 0).  Every bound evaluation counts as a step.
__kernel void trace_segment(TRACE_ARGS, SEGMENT_ARGS) {
    const int x = get_global_id(0), y = get_global_id(1), W = (int)cam[CAM_W];
    if (x >= W || y >= (int)cam[CAM_H]) return;
    real3 o, d;
    real t, tend, t0, e = eps;
    uchar st;
    int n = 0;
    if (start_ray(P, cam, rays, ray_mode, x, y, &o, &d, &t0, &t, &tend, &st, &n)) {
        real s = fmin((real)SCENE_SEG_REACH, tend - t);
        for (int i = 0; i < max_steps; ++i) {
            const real3 p = o + t * d;
            real f, dist;
            scene_fd(p.x, p.y, p.z, P, &f, &dist);
            n += 1;
            if (isnan(dist)) { st = ST_INVALID; break; }
            e = eps_rel ? eps * (t0 + t) : eps;
            if (dist < e) { st = ST_HIT; break; }
            real step = dist;
#if SCENE_SEGMENT
            const real lam = scene_fd_seg(p.x, p.y, p.z, d.x, d.y, d.z, s, seg_ball, P);
            n += 1;
            step = fmax(dist, lam >= 0 ? fmin(s, f / lam) : (real)0);  // lambda NaN: the ball step
            s = fmin(kappa * step, (real)SCENE_SEG_REACH);
#endif
            t += step;
            if (t > tend) { st = ST_MISS; break; }
        }
    }
    write_result(y * W + x, st, t, fmin(t, tend), o, d, t0, n, h_normal, P, depth, status, normal, steps, t_end, t_hit);
}

// Over-relaxed sphere tracing (Keinert et al. 2014): step omega * d; when the unbounding spheres
// of two successive points stop overlapping, or the step crossed the surface, the space between
// them is not certified: go back to the plain step from the last point and continue with
// omega = 1.  planar (Balint and Valasek 2018): model d along the ray as a plane's, falling at the
// rate beta it fell over the last step; the next sphere still overlaps this one while the step is
// below 2 d / (1 + beta), so step PLANAR_SAFETY times that (at least d, at most omega d), and
// after a failed step go on with the rule (a failure is the model's, not the ray's).
#define PLANAR_SAFETY 0.9f
__kernel void trace_relaxed(TRACE_ARGS, RELAXED_ARGS, LAND_ARGS) {
    const int x = get_global_id(0), y = get_global_id(1), W = (int)cam[CAM_W];
    if (x >= W || y >= (int)cam[CAM_H]) return;
    real3 o, d;
    real t, tend, t0, e = eps;
    uchar st;
    int n = 0;
    real t_known = 0;
    if (!start_ray(P, cam, rays, ray_mode, x, y, &o, &d, &t0, &t, &tend, &st, &n)) t_known = t;
    else {
        real w = omega, t_prev = t, r_prev = 0, k = 1;  // k: the factor of the step into t
        for (int i = 0; i < max_steps; ++i) {
            const real dist = scene_d(o + t * d, P);
            n += 1;
            if (isnan(dist)) { st = ST_INVALID; break; }
            // dist < 0: the relaxed step crossed the surface (the spheres may still overlap
            // across it, so the overlap test alone would accept a point past the surface).
            if (k > 1 && (dist < 0 || fabs(dist) + r_prev < t - t_prev)) {
                t = t_prev + r_prev;
                if (!planar) w = 1;
                k = 1;
                continue;
            }
            e = eps_rel ? eps * (t0 + t) : eps;
            if (dist < e) { st = ST_HIT; break; }
            if (planar) {  // the first step, with no rate to go on, is plain
                const real beta = i > 0 && t > t_prev ? (r_prev - dist) / (t - t_prev) : (real)1;
                k = clamp((real)(2 * PLANAR_SAFETY) / (1 + fmax(beta, (real)-0.9)), (real)1, omega);
            } else {
                k = w;
            }
            t_prev = t;
            r_prev = dist;
            t += k * dist;
            if (t > tend) {
                if (t_prev + r_prev > tend) { st = ST_MISS; break; }
                t = t_prev + r_prev;  // the relaxed step left the interval: take the plain one
                k = 1;
            }
        }
        // out of budget after a relaxed step: its point is not certified, the plain step's end is
        if (st == ST_BUDGET && k > 1) t_known = t_prev + r_prev;
        else t_known = fmin(t, tend);
        if (st == ST_HIT && landing) t = land_hit(o, d, t, t_prev, e, LAND_ITERS, P, &n, &t_known);
    }
    write_result(y * W + x, st, t, t_known, o, d, t0, n, h_normal, P, depth, status, normal, steps, t_end, t_hit);
}

// Fixed-step linear search on the sign of the true f, then Illinois refinement.  A feature
// thinner than dt can fall between two samples: that is what this baseline is for.
__kernel void trace_linear(TRACE_ARGS, LINEAR_ARGS) {
    const int x = get_global_id(0), y = get_global_id(1), W = (int)cam[CAM_W];
    if (x >= W || y >= (int)cam[CAM_H]) return;
    real3 o, d;
    real t, tend, t0;
    uchar st;
    int n = 0;
    real ta_unused;  // linear: a hit's t_end is its t
    if (start_ray(P, cam, rays, ray_mode, x, y, &o, &d, &t0, &t, &tend, &st, &n)) {
        real fa = scene_f(o + t * d, P);
        n += 1;
        if (isnan(fa)) st = ST_INVALID;
        else if (fa <= 0) st = ST_HIT;  // the surface is cut by the bounds at the entry point
        else {
            for (int i = 0; i < max_steps; ++i) {
                const real tb = fmin(t + dt, tend);
                const real fb = scene_f(o + tb * d, P);
                n += 1;
                if (isnan(fb)) { st = ST_INVALID; break; }
                if (fb <= 0) {
                    t = refine_root(o, d, t, fa, tb, fb, refine_iters, eps, P, &n, &ta_unused);
                    st = ST_HIT;
                    break;
                }
                if (tb >= tend) { st = ST_MISS; t = tb; break; }
                t = tb;
                fa = fb;
            }
        }
    }
    write_result(y * W + x, st, t, fmin(t, tend), o, d, t0, n, h_normal, P, depth, status, normal, steps, t_end, t_hit);
}

#if SCENE_SEGMENT
// The segment bound at segments (n rows of x, y, z, vx, vy, vz, s): for the tests against numpy.
__kernel void eval_seg(__global const real* P, __global const real* seg, const int n, const int ball,
                       __global real* lam) {
    const int i = get_global_id(0);
    if (i >= n) return;
    __global const real* r = seg + 7 * i;
    lam[i] = scene_fd_seg(r[0], r[1], r[2], r[3], r[4], r[5], r[6], ball, P);
}
#endif
