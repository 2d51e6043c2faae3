// The camera rays as the kernels make them (ray_mode 1), written out in rays.ray_buffer's layout:
// for the test against the host's float64 rays (trace/probes.py's kernel_rays).
__kernel void camera_rays(__global const real* cam, __global real* out) {
    const int x = get_global_id(0), y = get_global_id(1), W = (int)cam[CAM_W];
    if (x >= W || y >= (int)cam[CAM_H]) return;
    real3 o, d;
    real t0, len;
    make_ray(cam, (real)x, (real)y, &o, &d, &t0, &len);
    __global real* r = out + RAY_STRIDE * (y * W + x);
    r[0] = o.x; r[1] = o.y; r[2] = o.z; r[3] = d.x; r[4] = d.y; r[5] = d.z; r[6] = t0; r[7] = len;
}

#ifdef LANES
// packet.cl's packet_make_rays, one packet (a TILE_X x TILE_ROWS tile) a work-item.
__kernel void camera_rays_packet(__global const real* cam, __global real* out) {
    const int x0 = TILE_X * get_global_id(0), y0 = TILE_ROWS * get_global_id(1), W = (int)cam[CAM_W];
    if (x0 >= W || y0 >= (int)cam[CAM_H]) return;
    Packet k;
    floatL len;
    packet_make_rays(cam, x0, y0, &k, &len);
    float v[RAY_STRIDE][LANES];
    vstoreL(k.ex, 0, v[0]); vstoreL(k.ey, 0, v[1]); vstoreL(k.ez, 0, v[2]);
    vstoreL(k.dx, 0, v[3]); vstoreL(k.dy, 0, v[4]); vstoreL(k.dz, 0, v[5]);
    vstoreL(k.t0, 0, v[6]); vstoreL(len, 0, v[7]);
    for (int j = 0; j < LANES; ++j) {
        const int x = x0 + j % TILE_X, y = y0 + j / TILE_X;
        if (x >= W || y >= (int)cam[CAM_H]) continue;
        for (int c = 0; c < RAY_STRIDE; ++c) out[RAY_STRIDE * (y * W + x) + c] = v[c][j];
    }
}
#endif
