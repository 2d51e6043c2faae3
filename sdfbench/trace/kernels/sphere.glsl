// trace.cl's trace_sphere in GLSL: sphere tracing on the distance bound (Hart 1996) from the
// ray's entry into the bounds, eps absolute or relative, landing = "secant" optional.
uniform int sdfb_landing;

void main() {
    const int x = int(gl_GlobalInvocationID.x), yl = int(gl_GlobalInvocationID.y);
    const int y = yl + sdfb_row0, W = int(sdfb_cam[SDFB_CAM_W]);
    if (x >= W || yl >= sdfb_rows) return;  // the chunk's rows end inside the frame
    vec3 o, d;
    float t, tend, t0, e = sdfb_eps;
    int st, n = 0;
    float t_known = 0.0, t_out = 0.0;
    if (sdfb_start_ray(x, y, yl, o, d, t0, t, tend, st, n)) {
        t_out = t;
        for (int i = 0; i < sdfb_max_steps; ++i) {
            const float dist = sdfb_scene_d(o + t * d);
            n += 1;
            if (isnan(dist)) { st = SDFB_ST_INVALID; break; }
            e = sdfb_eps_rel != 0 ? sdfb_eps * (t0 + t) : sdfb_eps;
            if (dist < e) { st = SDFB_ST_HIT; break; }
            t_out = t;
            t += dist;
            if (t > tend) { st = SDFB_ST_MISS; break; }
        }
    }
    t_known = min(t, tend);
    if (st == SDFB_ST_HIT && sdfb_landing != 0)
        t = sdfb_land_hit(o, d, t, t_out, e, SDFB_LAND_ITERS, n, t_known);
    sdfb_write_result(yl * W + x, st, t, t_known, o, d, t0, n);
}
