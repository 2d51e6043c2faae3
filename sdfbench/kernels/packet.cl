// Packet form: eight rays of one row per work-item, in float8 lanes, so PoCL runs the
// data-dependent marches as vector code.  Lanes that finish are masked and the packet goes on
// while any lane is active; each lane follows the scalar kernel's formulas.  Float only.  Lane
// masks are int8 (-1 true), as OpenCL vector comparisons give them.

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

typedef struct { float8 dx, dy, dz, t, tend; int8 active, st, n; } Packet;

// The packet's rays (camera_dir in lanes), clipped to the bounds, and the INSIDE test (one
// scalar evaluation serves every lane: they share the eye).
inline Packet packet_start(__global const real* P, __global const real* cam, __global const real* box,
                           const float t_max, const int x0, const int y) {
    Packet k;
    const float8 px = (float8)(x0) + L8;
    const float sy = (1 - 2 * ((float)y + 0.5f) / cam[15]) * cam[12];
    const float8 sx = (2 * (px + 0.5f) / cam[14] - 1) * cam[12] * cam[13];
    float8 dx = cam[3] + sx * cam[6] + sy * cam[9];
    float8 dy = cam[4] + sx * cam[7] + sy * cam[10];
    float8 dz = cam[5] + sx * cam[8] + sy * cam[11];
    const float8 inv_len = 1 / sqrt(dx * dx + dy * dy + dz * dz);
    k.dx = dx * inv_len; k.dy = dy * inv_len; k.dz = dz * inv_len;
    const float ox = cam[0], oy = cam[1], oz = cam[2];
    // fmin/fmax drop the NaN of 0 * inf: axis-parallel rays need no special case
    const float8 ax = (box[0] - ox) / k.dx, bx = (box[3] - ox) / k.dx;
    const float8 ay = (box[1] - oy) / k.dy, by = (box[4] - oy) / k.dy;
    const float8 az = (box[2] - oz) / k.dz, bz = (box[5] - oz) / k.dz;
    const float8 t0 = fmax(fmax(fmin(ax, bx), fmin(ay, by)), fmin(az, bz));
    const float8 t1 = fmin(fmin(fmax(ax, bx), fmax(ay, by)), fmax(az, bz));
    k.tend = fmin(t1, t_max);
    k.t = fmax(t0, 0.0f);
    k.active = (t1 >= k.t) & (k.t <= k.tend);
    k.st = (int8)(ST_MISS);
    k.n = (int8)(0);
    const int eye_in_box = ox >= box[0] && ox <= box[3] && oy >= box[1] && oy <= box[4] && oz >= box[2] && oz <= box[5];
    if (eye_in_box && any(k.active)) {
        const float f0 = scene_f((real3)(ox, oy, oz), P);
        k.n = select(k.n, k.n + 1, k.active);
        if (isnan(f0)) { k.st = select(k.st, (int8)(ST_INVALID), k.active); k.active = (int8)(0); }
        else if (f0 < 0) { k.st = select(k.st, (int8)(ST_INSIDE), k.active); k.active = (int8)(0); }
    }
    k.st = select(k.st, (int8)(ST_BUDGET), k.active);
    return k;
}

// Normals of the lanes that hit (central differences in lanes, the scalar formula), then the
// stores of every lane inside the image.
inline void packet_finish(const Packet k, const float8 e, const float h_rel, const float h_min,
                          __global const real* P, __global const real* cam, const int x0, const int y,
                          __global float* depth, __global uchar* status, __global float* normal,
                          __global int* steps) {
    const int W = (int)cam[14];
    const int8 hit = k.st == (int8)(ST_HIT);
    float8 nx = 0, ny = 0, nz = 0;
    if (any(hit)) {
        const float8 h = fmax(fmax(e, h_rel * k.t), h_min);
        const float8 qx = cam[0] + k.t * k.dx, qy = cam[1] + k.t * k.dy, qz = cam[2] + k.t * k.dz;
        nx = scene_f8(qx + h, qy, qz, P) - scene_f8(qx - h, qy, qz, P);
        ny = scene_f8(qx, qy + h, qz, P) - scene_f8(qx, qy - h, qz, P);
        nz = scene_f8(qx, qy, qz + h, P) - scene_f8(qx, qy, qz - h, P);
        const float8 len = sqrt(nx * nx + ny * ny + nz * nz);
        const int8 ok = (len > 0) & isfinite(len);
        nx = select(-k.dx, nx / len, ok); ny = select(-k.dy, ny / len, ok); nz = select(-k.dz, nz / len, ok);
        nx = select((float8)(0), nx, hit); ny = select((float8)(0), ny, hit); nz = select((float8)(0), nz, hit);
    }
    const float8 dep = select((float8)(INFINITY), k.t, hit);
    float ad[8], anx[8], any_[8], anz[8];
    int as[8], an[8];
    vstore8(dep, 0, ad); vstore8(nx, 0, anx); vstore8(ny, 0, any_); vstore8(nz, 0, anz);
    vstore8(k.st, 0, as); vstore8(k.n, 0, an);
    for (int j = 0; j < 8 && x0 + j < W; ++j) {
        const int idx = y * W + x0 + j;
        depth[idx] = ad[j];
        status[idx] = (uchar)as[j];
        steps[idx] = an[j];
        normal[3 * idx] = anx[j]; normal[3 * idx + 1] = any_[j]; normal[3 * idx + 2] = anz[j];
    }
}

__kernel void trace_sphere8(TRACE_ARGS) {
    const int x0 = 8 * get_global_id(0), y = get_global_id(1);
    if (x0 >= (int)cam[14] || y >= (int)cam[15]) return;
    Packet k = packet_start(P, cam, box, t_max, x0, y);
    const float ox = cam[0], oy = cam[1], oz = cam[2];
    float8 e = (float8)(eps);
    for (int i = 0; i < max_steps && any(k.active); ++i) {
        const float8 dist = scene_d8(ox + k.t * k.dx, oy + k.t * k.dy, oz + k.t * k.dz, P);
        k.n = select(k.n, k.n + 1, k.active);
        const int8 bad = k.active & isnan(dist);
        k.st = select(k.st, (int8)(ST_INVALID), bad);
        k.active &= ~bad;
        e = select(e, eps_rel ? eps * k.t : (float8)(eps), k.active);
        const int8 hit = k.active & (dist < e);
        k.st = select(k.st, (int8)(ST_HIT), hit);
        k.active &= ~hit;
        k.t = select(k.t, k.t + dist, k.active);
        const int8 out = k.active & (k.t > k.tend);
        k.st = select(k.st, (int8)(ST_MISS), out);
        k.active &= ~out;
    }
    packet_finish(k, e, h_rel, h_min, P, cam, x0, y, depth, status, normal, steps);
}

// Manual trilinear reads in lanes (a gather of the eight corners per lane).
inline float8 grid_buffer8(__global const float* g, const int nx, const int ny, const int nz,
                           float8 ux, float8 uy, float8 uz) {
    ux = clamp(ux, 0.0f, nx - 1 - 1e-4f); uy = clamp(uy, 0.0f, ny - 1 - 1e-4f); uz = clamp(uz, 0.0f, nz - 1 - 1e-4f);
    const int8 ix = min(convert_int8(floor(ux)), nx - 2), iy = min(convert_int8(floor(uy)), ny - 2), iz = min(convert_int8(floor(uz)), nz - 2);
    const float8 fx = ux - convert_float8(ix), fy = uy - convert_float8(iy), fz = uz - convert_float8(iz);
    const int8 b = (ix * ny + iy) * nz + iz;
    const int sy = nz, sx = ny * nz;
    int bb[8];
    vstore8(b, 0, bb);
    float c[8][8];
    for (int j = 0; j < 8; ++j) {
        const int o = bb[j];
        c[0][j] = g[o]; c[1][j] = g[o + 1]; c[2][j] = g[o + sy]; c[3][j] = g[o + sy + 1];
        c[4][j] = g[o + sx]; c[5][j] = g[o + sx + 1]; c[6][j] = g[o + sx + sy]; c[7][j] = g[o + sx + sy + 1];
    }
    const float8 c00 = mix(vload8(0, c[0]), vload8(0, c[1]), fz), c01 = mix(vload8(0, c[2]), vload8(0, c[3]), fz);
    const float8 c10 = mix(vload8(0, c[4]), vload8(0, c[5]), fz), c11 = mix(vload8(0, c[6]), vload8(0, c[7]), fz);
    return mix(mix(c00, c01, fy), mix(c10, c11, fy), fx);
}

// The grid tracer in lanes (buffer sampling): the scalar kernel's steps, probes and refinement.
__kernel void trace_grid8(GRID_ARGS, __global const float* g) {
    const int x0 = 8 * get_global_id(0), y = get_global_id(1);
    if (x0 >= (int)cam[14] || y >= (int)cam[15]) return;
    Packet k = packet_start(P, cam, box, t_max, x0, y);
    const float ex = cam[0], ey = cam[1], ez = cam[2];  // ox, oy, oz: the grid origin
    float8 dist = (float8)(INFINITY);
    int8 march = k.active;
    for (int i = 0; i < iters && any(march); ++i) {
        const float8 dl = grid_buffer8(g, nx, ny, nz, (ex + k.t * k.dx - ox) / h, (ey + k.t * k.dy - oy) / h,
                                       (ez + k.t * k.dz - oz) / h);
        dist = select(dist, dl, march);
        k.n = select(k.n, k.n + 1, march);
        if (grid_eps > 0) march &= ~(dist < grid_eps * h);
        k.t = select(k.t, k.t + fmax(dist - corr * h, 0.0f), march);
        march &= ~(k.t > k.tend);
    }
    const int8 gone = k.active & (k.t > k.tend);
    k.st = select(k.st, (int8)(ST_MISS), gone);
    const int8 far = k.active & ~gone & (dist > (corr + 2.0f) * h);  // iterations ran out far away
    k.st = select(k.st, (int8)(ST_BUDGET), far);
    int8 near = k.active & ~gone & ~far;
    if (any(near)) {
        float8 t_out = k.t, f_out = scene_f8(ex + k.t * k.dx, ey + k.t * k.dy, ez + k.t * k.dz, P);
        float8 t_in = t_out, f_in = f_out;
        k.n = select(k.n, k.n + 1, near);
        for (int j = 1; j <= GRID_PROBES; ++j) {
            const int8 pa = near & (f_in > 0) & (t_in < k.tend);
            if (!any(pa)) break;
            t_out = select(t_out, t_in, pa); f_out = select(f_out, f_in, pa);
            t_in = select(t_in, fmin(k.t + j * (corr + delta) * h, k.tend), pa);
            f_in = select(f_in, scene_f8(ex + t_in * k.dx, ey + t_in * k.dy, ez + t_in * k.dz, P), pa);
            k.n = select(k.n, k.n + 1, pa);
        }
        const int8 bad = near & (isnan(f_in) | isnan(f_out) | ((f_in <= 0) & (f_out <= 0)));
        const int8 miss = near & ~bad & (f_in > 0);
        int8 ref = near & ~bad & ~miss;
        k.st = select(k.st, (int8)(ST_INVALID), bad);
        k.st = select(k.st, (int8)(ST_MISS), miss);
        // Illinois regula falsi in lanes (refine_root's rules)
        float8 ta = t_out, fa = f_out, tb = t_in, fb = f_in;
        int8 side = (int8)(0);
        ref &= (tb - ta > eps);
        for (int j = 0; j < refine_iters && any(ref); ++j) {
            float8 tm = (ta * fb - tb * fa) / (fb - fa);
            tm = select(0.5f * (ta + tb), tm, (tm > ta) & (tm < tb));
            const float8 fm = scene_f8(ex + tm * k.dx, ey + tm * k.dy, ez + tm * k.dz, P);
            k.n = select(k.n, k.n + 1, ref);
            const int8 pos = ref & (fm > 0), neg = ref & ~(fm > 0);
            ta = select(ta, tm, pos); fb = select(fb, 0.5f * fb, pos & (side == 1));
            fa = select(fa, fm, pos); side = select(side, (int8)(1), pos);
            tb = select(tb, tm, neg); fa = select(fa, 0.5f * fa, neg & (side == -1));
            fb = select(fb, fm, neg); side = select(side, (int8)(-1), neg);
            ref &= ~(neg & (fm == 0)) & (tb - ta > eps);
        }
        const int8 hit = near & ~bad & ~miss;
        k.t = select(k.t, tb, hit);
        k.st = select(k.st, (int8)(ST_HIT), hit);
    }
    packet_finish(k, (float8)(eps), h_rel, h_min, P, cam, x0, y, depth, status, normal, steps);
}
