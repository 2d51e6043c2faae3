// Wyvill's particle-based projection (scene/textures.py, particle_flow: the same steps, so the
// float64 numpy flow is this function's truth): from x follow grad f / |grad f| toward a sphere
// helper (centre c, radius r; outward from its inside, inward from outside) by midpoint steps of a
// tenth of the distance left (at least r PARTICLE_MIN_STEP), to the crossing, interpolated into *q.
// Returns 1 (fallback) where the gradient vanishes (outside every blob's support, at a blob's
// centre) or PARTICLE_STEPS run out: *q is then the helper point nearest the last position.
// h: the central-difference step of grad f.  PARTICLE_* are defined by the program assembly
// (trace/programs.py) from textures.py's constants.
//
// Used by the particle_channels kernel (the method's precomputed channels) and, for a texture
// with precompute = false, by the texture pass per pixel (through the generated scene_uv).

SDF_INLINE real3 particle_dir(const real3 y, const real h, __global const real* P, real* len) {
    const real3 ex = (real3)(h, 0, 0), ey = (real3)(0, h, 0), ez = (real3)(0, 0, h);
    const real3 g = (real3)(scene_f(y + ex, P) - scene_f(y - ex, P), scene_f(y + ey, P) - scene_f(y - ey, P),
                            scene_f(y + ez, P) - scene_f(y - ez, P)) / (2 * h);
    *len = sqrt(dot(g, g));
    return g / fmax(*len, (real)PARTICLE_TINY_GRAD);
}

SDF_INLINE int particle_flow(const real x, const real y, const real z, const real cx, const real cy,
                             const real cz, const real r, const real h, __global const real* P,
                             real* qx, real* qy, real* qz) {
    const real3 c = (real3)(cx, cy, cz);
    real3 p = (real3)(x, y, z);
    const real sign = length(p - c) < r ? 1 : -1;
    for (int k = 0; k < PARTICLE_STEPS; ++k) {
        const real r1 = length(p - c);
        const real step = fmax((real)0.1 * fabs(r1 - r), r * (real)PARTICLE_MIN_STEP);
        real n1, n2;
        const real3 d1 = particle_dir(p, h, P, &n1);
        const real3 d2 = particle_dir(p + (real)0.5 * step * sign * d1, h, P, &n2);
        if (!(n1 >= (real)PARTICLE_TINY_GRAD && n2 >= (real)PARTICLE_TINY_GRAD)) break;  // flat (or NaN)
        const real3 p2 = p + step * sign * d2;
        const real r2 = length(p2 - c);
        if ((r1 - r) * (r2 - r) <= 0) {
            const real a = r2 != r1 ? (r - r1) / (r2 - r1) : 0;
            const real3 q = p + a * (p2 - p);
            *qx = q.x; *qy = q.y; *qz = q.z;
            return 0;
        }
        p = p2;
    }
    const real3 v = p - c;
    const real3 q = c + r * v / fmax(length(v), (real)1e-30);
    *qx = q.x; *qy = q.y; *qz = q.z;
    return 1;
}

// The channels' flow: one work-item per point of pts (n, 3), the helper point into q (n, 3) and
// fallback (n,) 1 or 0.
__kernel void particle_channels(PARTICLE_ARGS) {
    const int i = get_global_id(0);
    if (i >= n) return;
    real qx, qy, qz;
    fallback[i] = (uchar)particle_flow(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2], helper[0], helper[1], helper[2],
                                       helper[3], h, P, &qx, &qy, &qz);
    q[3 * i] = qx;
    q[3 * i + 1] = qy;
    q[3 * i + 2] = qz;
}
