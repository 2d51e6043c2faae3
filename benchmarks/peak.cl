// The sphere tracer's step with nothing else (benchmarks/roofline.py): per work-item CHAINS
// independent packets of 16 rays in float16 lanes (set with -D CHAINS=N), every lane active for all
// `steps` steps, no memory traffic inside the loop.  One step: p = o + t d (3 multiply-adds),
// |p|^2 (1 mul, 2 multiply-adds), sqrt, the sphere's - r, the hit compare and select, t += d: 13
// floating-point operations per lane, counting sqrt and a compare as one.  A step is a chain of
// dependent operations (about 40 cycles), so one chain measures latency, not the peak: the peak is
// the rate with enough chains in flight to fill the core (measured 3.2, 6.0, 8.7 G steps/s with
// 1, 2, 4 chains on a 2-core Zen 4 EPYC).
#ifndef CHAINS
#define CHAINS 4
#endif
__kernel void sphere_steps(__global float* out, const int steps) {
    const float g = (float)get_global_id(0);
    const float16 lane = (float16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    const float16 dy = (float16)(0.3f), dz = (float16)(0.95f);
    const float16 ox = (float16)(0.1f), oy = (float16)(0.2f), oz = (float16)(-3.0f);
    float16 dx[CHAINS], t[CHAINS], hit[CHAINS];
#pragma unroll
    for (int c = 0; c < CHAINS; ++c) {
        dx[c] = (float16)(0.01f) * lane + g * 1e-6f + c * 1e-3f;
        t[c] = (float16)(0);
        hit[c] = (float16)(0);
    }
    for (int i = 0; i < steps / CHAINS; ++i) {
#pragma unroll
        for (int c = 0; c < CHAINS; ++c) {
            // a * b + c, not fma(): PoCL's float16 fma call fails to build here; LLVM contracts these
            const float16 px = t[c] * dx[c] + ox, py = t[c] * dy + oy, pz = t[c] * dz + oz;
            const float16 r2 = px * px + (py * py + pz * pz);
            const float16 d = sqrt(r2) - (float16)(-1.0f);  // radius -1: d > 0, every lane marches on
            hit[c] = select(hit[c], t[c], d < (float16)(1e-30f));
            t[c] += d;
        }
    }
    float16 s = (float16)(0);
#pragma unroll
    for (int c = 0; c < CHAINS; ++c) s += t[c] + hit[c];
    vstore16(s, get_global_id(0), out);
}
