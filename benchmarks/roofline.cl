// The roofline's peaks (benchmarks/roofline.py), appended to a scene's packet
// program (the header, common.cl, the scene's generated code, lanes.cl, grid.cl and packet.cl):
// each kernel is one tracer's own step with every lane busy and no memory traffic in its loop.
//
// scene_steps: the scene's generated packet step (scene_dL, what trace_sphere_packet and
// trace_segment_packet's ball steps call) at the frame's own rays, CHAINS packets a work-item.
// grid_steps: the grid tracer's step (grid_bufferL, a trilinear read of the distance grid) the same
// way.  A lane walks its ray from its entry by |d| + 1% of its length and wraps at its end, so the
// points stay where the tracer's are (inside the bounds, in the blob cells they visit), and no lane
// ends.  copy: float4 in, float4 out, for the device's copy bandwidth; fill: float4 out only, for
// its write bandwidth (a frame's outputs are writes: on a CPU each line written is read first).
#ifndef CHAINS
#define CHAINS 2
#endif

// v's lane of the first lane set in m (v's first lane where none is), in every lane.
SDF_INLINE floatL first_of(const intL m, const floatL v) {
    int a[LANES];
    float b[LANES];
    vstoreL(m, 0, a);
    vstoreL(v, 0, b);
    for (int j = 0; j < LANES; ++j) if (a[j]) return (floatL)(b[j]);
    return (floatL)(b[0]);
}

// The lanes' rays from the frame's ray buffer; a lane that misses the bounds walks its pixel's
// neighbour's ray (the first lane that meets them) so that it is busy too.
SDF_INLINE Packet peak_packet(__global const real* P, __global const real* cam, __global const real* rays,
                              const int x0, const int y0, floatL* len) {
    Packet k = packet_start(P, cam, rays, 1, x0, y0);  // rays made from the camera (its buffer has the bounds)
    const intL in = k.active;
    k.ex = select(first_of(in, k.ex), k.ex, in); k.ey = select(first_of(in, k.ey), k.ey, in);
    k.ez = select(first_of(in, k.ez), k.ez, in); k.dx = select(first_of(in, k.dx), k.dx, in);
    k.dy = select(first_of(in, k.dy), k.dy, in); k.dz = select(first_of(in, k.dz), k.dz, in);
    const floatL l = select(first_of(in, k.tend), k.tend, in);
    *len = select(l, (floatL)(1.0f), !isfinite(l) | (l <= 0));
    return k;
}

__kernel void copy(__global const float4* a, __global float4* b) {
    b[get_global_id(0)] = a[get_global_id(0)];
}

__kernel void fill(__global float4* b) {
    b[get_global_id(0)] = (float4)(get_global_id(0));
}

// The peak loop of both kernels: CHAINS walks along each lane's ray, each step DIST(t) (a distance
// in world units at the ray's point t), then the walks' ends stored so that nothing is dead code.
#define CHAIN_WALK(DIST)                                                                    \
    floatL t[CHAINS];                                                                       \
    _Pragma("unroll") for (int c = 0; c < CHAINS; ++c) t[c] = len * (c / (float)CHAINS);   \
    for (int i = 0; i < steps / CHAINS; ++i) {                                              \
        _Pragma("unroll") for (int c = 0; c < CHAINS; ++c) {                                \
            const floatL d = DIST(t[c]);                                                    \
            t[c] += fabs(d) + 0.01f * len;                                                  \
            t[c] = select(t[c], t[c] - len, t[c] > len);                                    \
        }                                                                                   \
    }                                                                                       \
    floatL s = (floatL)(0);                                                                 \
    _Pragma("unroll") for (int c = 0; c < CHAINS; ++c) s += t[c];                           \
    vstoreL(s, get_global_id(1) * get_global_size(0) + get_global_id(0), out);

__kernel void scene_steps(__global const real* P, __global const real* cam, __global const real* rays,
                          __global float* out, const int steps) {
    const int x0 = TILE_X * get_global_id(0), y0 = TILE_ROWS * get_global_id(1);
    floatL len;
    const Packet k = peak_packet(P, cam, rays, x0, y0, &len);
    const intL all = (intL)(-1);
#define SCENE_AT(tc) scene_dL(k.ex + (tc) * k.dx, k.ey + (tc) * k.dy, k.ez + (tc) * k.dz, P, all)
    CHAIN_WALK(SCENE_AT)
#undef SCENE_AT
}

__kernel void grid_steps(__global const real* P, __global const real* cam, __global const real* rays,
                         __global const float* g, const float ox, const float oy, const float oz, const float h,
                         const int nx, const int ny, const int nz, __global float* out, const int steps) {
    const int x0 = TILE_X * get_global_id(0), y0 = TILE_ROWS * get_global_id(1);
    floatL len;
    const Packet k = peak_packet(P, cam, rays, x0, y0, &len);
    const GridRays r = grid_rays(k, ox, oy, oz, h);
    const intL all = (intL)(-1);
    // the grid holds world distances, as the scene's step does
#define GRID_AT(tc) grid_bufferL(g, nx, ny, nz, r.ux + (tc) * r.dux, r.uy + (tc) * r.duy, r.uz + (tc) * r.duz, all)
    CHAIN_WALK(GRID_AT)
#undef GRID_AT
}
