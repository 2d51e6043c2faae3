// The method's preprocessed path: a fixed number of sphere-tracing steps on a distance grid read
// with trilinear interpolation, an overshoot to a point inside, a check with the true f, and
// regula falsi on the true f between the last point known outside and the first known inside.

// f at the grid samples: origin + h * (ix, iy, iz), C order (nx, ny, nz).
__kernel void sample_grid(__global const real* P, const float ox, const float oy, const float oz,
                          const float h, const int nx, const int ny, const int nz, __global float* out) {
    const int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
    if (x >= nx) return;  // Runtime.nd_range pads the first axis
    const real3 p = (real3)(ox + h * x, oy + h * y, oz + h * z);
    out[(x * ny + y) * nz + z] = (float)scene_f(p, P);
}

// Manual trilinear interpolation from a buffer, in float (the precise path).  Clamped by
// fmax/fmin, not clamp: a NaN coordinate then reads the grid's corner, never outside it.
SDF_INLINE float grid_buffer(__global const float* g, const int nx, const int ny, const int nz, const float3 u) {
    const float3 c = fmin(fmax(u, (float3)(0)), (float3)(nx - 1, ny - 1, nz - 1) - 1e-4f);
    const int3 i = min(convert_int3(floor(c)), (int3)(nx - 2, ny - 2, nz - 2));
    const float3 f = c - convert_float3(i);
    const int b = (i.x * ny + i.y) * nz + i.z, sy = nz, sx = ny * nz;
    const float c00 = mix(g[b], g[b + 1], f.z), c01 = mix(g[b + sy], g[b + sy + 1], f.z);
    const float c10 = mix(g[b + sx], g[b + sx + 1], f.z), c11 = mix(g[b + sx + sy], g[b + sx + sy + 1], f.z);
    return mix(mix(c00, c01, f.y), mix(c10, c11, f.y), f.x);
}

// GRID_ARGS: the kernels' common arguments, declared once in trace/programs.py

// GRID_PROBES: the overshoot probes after the fixed iterations (programs.KERNEL_CONSTANTS)

// READ(u) yields the grid distance at grid coordinates u (in samples); the image path adds the
// texel-centre offset 0.5 itself.
#define GRID_TRACE_BODY(READ)                                                                    \
    const int x = get_global_id(0), y = get_global_id(1), W = (int)cam[CAM_W];                     \
    if (x >= W || y >= (int)cam[CAM_H]) return;                                                    \
    real3 o, d;                                                                                 \
    real t, tend, t0;                                                                           \
    uchar st;                                                                                   \
    int n = 0;                                                                                  \
    const float3 org = (float3)(ox, oy, oz);                                                    \
    real t_known = 0;  /* t_end: the last probe with f > 0, not the first with f <= 0 */         \
    if (!start_ray(P, cam, rays, ray_mode, x, y, &o, &d, &t0, &t, &tend, &st, &n)) t_known = t;            \
    else {                                                                                      \
        /* the ray in grid coordinates (samples): no division in the loop */                    \
        const float3 u0 = (convert_float3(o) - org) / h, du = convert_float3(d) / h;            \
        for (int pass = 0; pass <= resumes; ++pass) {  /* a grazing ray marches again */        \
            float dist = INFINITY;                                                              \
            for (int i = 0; i < iters; ++i) {                                                   \
                const float3 u = u0 + (float)t * du;                                            \
                dist = READ(u);                                                                 \
                n += 1;                                                                         \
                if (grid_eps > 0 && dist < grid_eps * h) break;                                 \
                t += fmax(dist - corr * h, 0.0f);                                               \
                if (t > tend) break;                                                            \
            }                                                                                   \
            t_known = fmin(t, tend);                                                            \
            if (t > tend) { st = ST_MISS; break; }                                              \
            if (dist > (corr + 2.0f) * h) { st = ST_BUDGET; break; }  /* iterations ran out far away */\
            /* overshoot to a point inside: probes at k (corr + delta) h past t, k = 1..PROBES */\
            real t_out = t, f_out = scene_f(o + t * d, P), t_in = t, f_in = f_out;              \
            n += 1;                                                                             \
            for (int k = 1; k <= GRID_PROBES && f_in > 0 && t_in < tend; ++k) {                 \
                t_out = t_in; f_out = f_in;                                                     \
                t_in = fmin(t + k * (corr + delta) * h, tend);                                  \
                f_in = scene_f(o + t_in * d, P);                                                \
                n += 1;                                                                         \
            }                                                                                   \
            t_known = f_in > 0 ? t_in : f_out > 0 ? t_out : t_known;                              \
            if (isnan(f_in) || isnan(f_out)) st = ST_INVALID;                                   \
            else if (f_in > 0) {  /* no inside point: the grid's surface is not confirmed */    \
                st = ST_MISS;                                                                   \
                if (pass < resumes && t_in < tend) { t = t_in; continue; }  /* grazing: march on */\
            }                                                                                   \
            else if (f_out <= 0) st = ST_INVALID;  /* no point known outside: no bracket */     \
            else {                                                                              \
                real ta_unused;                                                                 \
                t = refine_root(o, d, t_out, f_out, t_in, f_in, refine_iters, eps, P, &n, &ta_unused); \
                t_known = t;                                                                    \
                st = ST_HIT;                                                                    \
            }                                                                                   \
            break;                                                                              \
        }                                                                                       \
    }                                                                                           \
    write_result(y * W + x, st, t, t_known, o, d, t0, n, h_normal, P, depth, status, normal, steps, t_end, t_hit);

#define READ_BUFFER(u) grid_buffer(g, nx, ny, nz, u)
__kernel void trace_grid_buffer(GRID_ARGS, GRID_BUFFER) { GRID_TRACE_BODY(READ_BUFFER) }

#define READ_IMAGE(u) read_imagef(img, smp, (float4)((u).z + 0.5f, (u).y + 0.5f, (u).x + 0.5f, 0.0f)).x
__kernel void trace_grid_image(GRID_ARGS, GRID_IMAGE) {
    const sampler_t smp = CLK_NORMALIZED_COORDS_FALSE | CLK_ADDRESS_CLAMP_TO_EDGE | CLK_FILTER_LINEAR;
    GRID_TRACE_BODY(READ_IMAGE)
}

#ifdef SHADOW_BODY  // shadow.cl is in the program (a lit scene)
// Shadow rays on the grid: from the start of linear search (p + 2 eps n, doubled until the true
// f > 0), `iters` grid steps per pass; near a surface a sign change of the true f within the
// probes confirms the shadow, else the ray marches on from the last probe; a pass whose iterations
// end far from any surface marches on from there.  Up to `shadow_resumes` passes after the first;
// passes that run out: undecided.  The start is the true surface's, not the grid's: the first pass
// stalls on the grid's own surface and its probes carry the ray off it.  The offset (correction +
// 1) h, which clears the grid's surface, crossed creases into neighbouring blobs at res 64 (f < 0
// at the start) or under their overhangs, and put lit pixels in shadow and shadowed ones lit on
// textured-blobs.  A budget of the primary's `resumes` alone left rays undecided on
// textured-spheres and textured-blobs at res 128 (`compare`'s shadow.agreement and
// shadow.undecided measure both).  The probes are spaced evenly from
// where the steps stalled, as the primary kernel's: probes from the previous probe (spacings 1.5,
// 3, 4.5, 6 h) stepped over a sphere 9 voxels up a shadow ray and called the plane below it lit.
#define MARCH_GRID                                                                               \
    const real3 q = sign_start(p, nr, eps, P, &n);                                                \
    const real reach = light_reach(lights, i, box, q, l);                                        \
    const float3 u0 = (convert_float3(q) - (float3)(ox, oy, oz)) / h, du = convert_float3(l) / h; \
    real t = 0;                                                                                   \
    s = SH_UNDECIDED;                                                                             \
    for (int pass = 0; pass <= shadow_resumes; ++pass) {                                          \
        float dist = INFINITY;                                                                    \
        for (int k = 0; k < iters && t <= reach; ++k) {                                           \
            dist = grid_buffer(g, nx, ny, nz, u0 + (float)t * du);                                \
            n += 1;                                                                               \
            if (!(dist > corr * h)) break;  /* stalled on a surface: the probes decide */          \
            t += dist - corr * h;                                                                 \
        }                                                                                         \
        if (t > reach) { s = SH_LIT; break; }                                                     \
        if (dist > (corr + 2.0f) * h) continue;  /* the iterations ran out far from a surface */  \
        int found = 0;                                                                            \
        const real t_probe = t;  /* probes at k (corr + delta) h past where the steps stalled */   \
        for (int k = 1; k <= GRID_PROBES; ++k) {                                                  \
            const real tp = fmin(t_probe + k * (corr + delta) * h, reach);                        \
            const real f = scene_f(q + tp * l, P);                                                \
            n += 1;                                                                               \
            if (isnan(f)) { found = -1; break; }                                                  \
            if (f <= 0) { found = 1; break; }                                                     \
            if (tp >= reach) { found = 2; break; }                                                \
            t = tp;  /* no inside point yet: a graze, marching on from the last probe */          \
        }                                                                                         \
        if (found == 1) s = SH_DARK;                                                              \
        if (found == 2) s = SH_LIT;                                                               \
        if (found != 0) break;                                                                    \
    }

__kernel void shadow_grid_buffer(SHADOW_ARGS, GRID_PARAMS, GRID_BUFFER, GRID_SHADOW) { SHADOW_BODY(MARCH_GRID) }
#endif
