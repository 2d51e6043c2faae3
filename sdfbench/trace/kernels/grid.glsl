// grid.cl's grid tracer in GLSL: a fixed number of sphere-tracing steps on the distance grid
// (the paper's method), then probes past the last point with the true f and regula falsi on it.
// SDFB_SAMPLER_IMAGE 1: the grid is a 3D texture read by the texture unit's trilinear filter
// (GL_LINEAR, clamped to the edge), as the method ran it; 0: manual trilinear from a storage
// buffer, in float (the precise path: a GPU's filter weights have about 8 bits).
#if SDFB_SAMPLER_IMAGE
uniform sampler3D sdfb_grid_tex;
#else
layout(std430, binding = SDFB_BIND_GRID) readonly buffer sdfb_GridBlock { float sdfb_grid[]; };
#endif
uniform vec3 sdfb_grid_o;   // grid origin
uniform float sdfb_grid_h;  // spacing
uniform ivec3 sdfb_grid_n;  // samples along x, y, z
uniform int sdfb_iters;
uniform float sdfb_corr;    // correction, voxels
uniform float sdfb_delta;   // overshoot, voxels
uniform float sdfb_grid_eps;
uniform int sdfb_refine_iters;
uniform int sdfb_resumes;

// The grid distance at grid coordinates u (samples).  grid.cl's grid_buffer: clamped inside the
// grid (a NaN reads its corner), cell i and its fractions, three mixes.
float sdfb_read_grid(const vec3 u) {
#if SDFB_SAMPLER_IMAGE
    const vec3 n = vec3(sdfb_grid_n);
    return texture(sdfb_grid_tex, (vec3(u.z, u.y, u.x) + 0.5) / vec3(n.z, n.y, n.x)).x;
#else
    const ivec3 n = sdfb_grid_n;
    const vec3 c = any(isnan(u)) ? vec3(0.0) : min(max(u, vec3(0.0)), vec3(n - 1) - 1e-4);
    const ivec3 i = min(ivec3(floor(c)), n - 2);
    const vec3 f = c - vec3(i);
    const int b = (i.x * n.y + i.y) * n.z + i.z, sy = n.z, sx = n.y * n.z;
    const float c00 = sdfb_mix(sdfb_grid[b], sdfb_grid[b + 1], f.z);
    const float c01 = sdfb_mix(sdfb_grid[b + sy], sdfb_grid[b + sy + 1], f.z);
    const float c10 = sdfb_mix(sdfb_grid[b + sx], sdfb_grid[b + sx + 1], f.z);
    const float c11 = sdfb_mix(sdfb_grid[b + sx + sy], sdfb_grid[b + sx + sy + 1], f.z);
    return sdfb_mix(sdfb_mix(c00, c01, f.y), sdfb_mix(c10, c11, f.y), f.x);
#endif
}

void main() {
    const int x = int(gl_GlobalInvocationID.x), yl = int(gl_GlobalInvocationID.y);
    const int y = yl + sdfb_row0, W = int(sdfb_cam[SDFB_CAM_W]);
    if (x >= W || yl >= sdfb_rows) return;  // the chunk's rows end inside the frame
    vec3 o, d;
    float t, tend, t0;
    int st, n = 0;
    const float h = sdfb_grid_h, corr = sdfb_corr;
    float t_known = 0.0;  // t_end: the last probe with f > 0, not the first with f <= 0
    if (!sdfb_start_ray(x, y, yl, o, d, t0, t, tend, st, n)) t_known = t;
    else {
        const vec3 u0 = (o - sdfb_grid_o) / h, du = d / h;
        for (int pass = 0; pass <= sdfb_resumes; ++pass) {  // a grazing ray marches again
            float dist = sdfb_INF;
            for (int i = 0; i < sdfb_iters; ++i) {
                dist = sdfb_read_grid(u0 + t * du);
                n += 1;
                if (sdfb_grid_eps > 0.0 && dist < sdfb_grid_eps * h) break;
                t += max(dist - corr * h, 0.0);
                if (t > tend) break;
            }
            t_known = min(t, tend);
            if (t > tend) { st = SDFB_ST_MISS; break; }
            if (dist > (corr + 2.0) * h) { st = SDFB_ST_BUDGET; break; }  // iterations ran out far away
            // overshoot to a point inside: probes at k (corr + delta) h past t, k = 1..GRID_PROBES
            float t_out = t, f_out = sdfb_scene_f(o + t * d), t_in = t, f_in = f_out;
            n += 1;
            for (int k = 1; k <= SDFB_GRID_PROBES && f_in > 0.0 && t_in < tend; ++k) {
                t_out = t_in; f_out = f_in;
                t_in = min(t + float(k) * (corr + sdfb_delta) * h, tend);
                f_in = sdfb_scene_f(o + t_in * d);
                n += 1;
            }
            t_known = f_in > 0.0 ? t_in : f_out > 0.0 ? t_out : t_known;
            if (isnan(f_in) || isnan(f_out)) st = SDFB_ST_INVALID;
            else if (f_in > 0.0) {  // no inside point: the grid's surface is not confirmed
                st = SDFB_ST_MISS;
                if (pass < sdfb_resumes && t_in < tend) { t = t_in; continue; }  // grazing: march on
            }
            else if (f_out <= 0.0) st = SDFB_ST_INVALID;  // no point known outside: no bracket
            else {
                float ta_unused;
                t = sdfb_refine_root(o, d, t_out, f_out, t_in, f_in, sdfb_refine_iters, sdfb_eps, n, ta_unused);
                t_known = t;
                st = SDFB_ST_HIT;
            }
            break;
        }
    }
    sdfb_write_result(yl * W + x, st, t, t_known, o, d, t0, n);
}
