// A user's raymarcher as a method: its trace() over the scene's rays, each from the eye, between
// the ray's entry into the scene's bounds and its exit (t from the eye).  NaN from the user's
// code is a status (INVALID), never a crash; its t range and its normals' length are the frame
// check's (sdfbench.trace.glsl.prepare_shader).

void main() {
    const int x = int(gl_GlobalInvocationID.x), yl = int(gl_GlobalInvocationID.y);
    const int y = yl + sdfb_row0, W = int(sdfb_cam[SDFB_CAM_W]);
    if (x >= W || yl >= sdfb_rows) return;
    const int idx = yl * W + x;
    vec3 o, d;
    float t0, len;
    sdfb_read_ray(x, y, yl, o, d, t0, len);
    float t = sdfb_INF;
    vec3 n = vec3(0.0);
    int steps = 0, st = SDFB_ST_MISS;
    if (len >= 0.0) {
        const bool hit = SDFB_USER_TRACE(sdfb_cam3(SDFB_CAM_EYE), d, t0, t0 + len, t, n, steps);
        if (hit) st = (isnan(t) || isinf(t) || any(isnan(n)) || any(isinf(n))) ? SDFB_ST_INVALID : SDFB_ST_HIT;
    }
    sdfb_status[idx] = st;
    sdfb_steps[idx] = max(steps, 0);
    sdfb_depth[idx] = st == SDFB_ST_HIT ? t : sdfb_INF;
    sdfb_normal[idx] = st == SDFB_ST_HIT ? vec4(n, 0.0) : vec4(0.0);
    sdfb_t_end[idx] = st == SDFB_ST_HIT ? t : (len >= 0.0 ? t0 + len : sdfb_INF);
}
