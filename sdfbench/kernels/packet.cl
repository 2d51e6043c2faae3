// Sphere tracing in packet form: eight rays of one row per work-item, in float8 lanes, so PoCL
// runs the data-dependent march as vector code.  Lanes that finish are masked, the packet goes
// on while any lane is active; each lane's result is the scalar kernel's (same formulas).
// Float only.  Lane masks are int8 (-1 true), as OpenCL vector comparisons give them.

#define L8 (float8)(0, 1, 2, 3, 4, 5, 6, 7)

inline float8 scene_d8(const float8 x, const float8 y, const float8 z, __global const real* P) {
    float8 f, d;
    scene_fd8(x, y, z, P, &f, &d);
    return d;
}

inline float8 scene_f8(const float8 x, const float8 y, const float8 z, __global const real* P) {
    float8 f, d;
    scene_fd8(x, y, z, P, &f, &d);
    return f;
}

__kernel void trace_sphere8(TRACE_ARGS) {
    const int gx = get_global_id(0), y = get_global_id(1), W = (int)cam[14];
    const int x0 = 8 * gx;
    if (x0 >= W || y >= (int)cam[15]) return;
    // rays (camera_dir in lanes)
    const float8 px = (float8)(x0) + L8;
    const float sy = (1 - 2 * ((float)y + 0.5f) / cam[15]) * cam[12];
    const float8 sx = (2 * (px + 0.5f) / cam[14] - 1) * cam[12] * cam[13];
    float8 dx = cam[3] + sx * cam[6] + sy * cam[9];
    float8 dy = cam[4] + sx * cam[7] + sy * cam[10];
    float8 dz = cam[5] + sx * cam[8] + sy * cam[11];
    const float8 inv_len = 1 / sqrt(dx * dx + dy * dy + dz * dz);
    dx *= inv_len; dy *= inv_len; dz *= inv_len;
    const float ox = cam[0], oy = cam[1], oz = cam[2];
    // clip to the bounds (fmin/fmax drop the NaN of 0 * inf)
    const float8 ix = 1 / dx, iy = 1 / dy, iz = 1 / dz;
    const float8 ax = (box[0] - ox) * ix, bx = (box[3] - ox) * ix;
    const float8 ay = (box[1] - oy) * iy, by = (box[4] - oy) * iy;
    const float8 az = (box[2] - oz) * iz, bz = (box[5] - oz) * iz;
    const float8 t0 = fmax(fmax(fmin(ax, bx), fmin(ay, by)), fmin(az, bz));
    const float8 t1 = fmin(fmin(fmax(ax, bx), fmax(ay, by)), fmax(az, bz));
    const float8 tend = fmin(t1, t_max);
    float8 t = fmax(t0, 0.0f);
    int8 active = (t1 >= t) & (t <= tend);
    int8 st = (int8)(ST_MISS);
    int8 n = (int8)(0);
    // is the eye inside the solid?  one scalar evaluation serves every lane (one eye)
    const int eye_in_box = ox >= box[0] && ox <= box[3] && oy >= box[1] && oy <= box[4] && oz >= box[2] && oz <= box[5];
    if (eye_in_box && any(active)) {
        const float f0 = scene_f((real3)(ox, oy, oz), P);
        n = select(n, n + 1, active);
        if (isnan(f0)) { st = select(st, (int8)(ST_INVALID), active); active = (int8)(0); }
        else if (f0 < 0) { st = select(st, (int8)(ST_INSIDE), active); active = (int8)(0); }
    }
    st = select(st, (int8)(ST_BUDGET), active);
    float8 e = (float8)(eps);
    for (int i = 0; i < max_steps && any(active); ++i) {
        const float8 dist = scene_d8(ox + t * dx, oy + t * dy, oz + t * dz, P);
        n = select(n, n + 1, active);
        const int8 bad = active & isnan(dist);
        st = select(st, (int8)(ST_INVALID), bad);
        active &= ~bad;
        e = select(e, eps_rel ? eps * t : (float8)(eps), active);
        const int8 hit = active & (dist < e);
        st = select(st, (int8)(ST_HIT), hit);
        active &= ~hit;
        t = select(t, t + dist, active);
        const int8 out = active & (t > tend);
        st = select(st, (int8)(ST_MISS), out);
        active &= ~out;
    }
    // normals for the lanes that hit, by central differences in lanes (the scalar formula)
    const int8 hit = st == (int8)(ST_HIT);
    float8 nx = 0, ny = 0, nz = 0;
    if (any(hit)) {
        const float8 h = fmax(fmax(e, h_rel * t), h_min);
        const float8 qx = ox + t * dx, qy = oy + t * dy, qz = oz + t * dz;
        nx = scene_f8(qx + h, qy, qz, P) - scene_f8(qx - h, qy, qz, P);
        ny = scene_f8(qx, qy + h, qz, P) - scene_f8(qx, qy - h, qz, P);
        nz = scene_f8(qx, qy, qz + h, P) - scene_f8(qx, qy, qz - h, P);
        const float8 len = sqrt(nx * nx + ny * ny + nz * nz);
        const int8 ok = (len > 0) & isfinite(len);
        nx = select(-dx, nx / len, ok); ny = select(-dy, ny / len, ok); nz = select(-dz, nz / len, ok);
        nx = select((float8)(0), nx, hit); ny = select((float8)(0), ny, hit); nz = select((float8)(0), nz, hit);
    }
    const float8 dep = select((float8)(INFINITY), t, hit);
    float ad[8], anx[8], any_[8], anz[8];
    int as[8], an[8];
    vstore8(dep, 0, ad); vstore8(nx, 0, anx); vstore8(ny, 0, any_); vstore8(nz, 0, anz);
    vstore8(st, 0, as); vstore8(n, 0, an);
    for (int k = 0; k < 8 && x0 + k < W; ++k) {
        const int idx = y * W + x0 + k;
        depth[idx] = ad[k];
        status[idx] = (uchar)as[k];
        steps[idx] = an[k];
        normal[3 * idx] = anx[k]; normal[3 * idx + 1] = any_[k]; normal[3 * idx + 2] = anz[k];
    }
}
