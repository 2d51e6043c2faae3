// Before the generated scene code of every GLSL program: its parameter buffer, the constants it
// uses, and the trilinear read of a mesh node's sampled distance (common.cl's grid_trilinear).
const float sdfb_INF = uintBitsToFloat(0x7F800000u);
const float sdfb_NAN = uintBitsToFloat(0x7FC00000u);

layout(std430, binding = SDFB_BIND_P) readonly buffer sdfb_ParamBlock { float sdfb_P[]; };

// OpenCL's mix(a, b, t) = a + (b - a) t: GLSL's mix rounds as a (1 - t) + b t, so the backends
// would differ in the last bit of every interpolation.
float sdfb_mix(const float a, const float b, const float t) { return a + (b - a) * t; }

// Trilinear read of a field (nx, ny, nz, C order) at sdfb_P[off], sample i at o + h i, clamped to
// the grid; a NaN point reads the grid's corner (GLSL's clamp of a NaN is undefined).
float sdfb_grid_trilinear(const int off, const ivec3 n, const vec3 o, const float h, const vec3 p) {
    const vec3 u = any(isnan(p)) ? vec3(0.0) : clamp((p - o) / h, vec3(0.0), vec3(n - 1));
    const ivec3 i = min(ivec3(u), n - 2);
    const vec3 f = u - vec3(i);
    const int b = off + (i.x * n.y + i.y) * n.z + i.z, sy = n.z, sx = n.y * n.z;
    const float c00 = sdfb_mix(sdfb_P[b], sdfb_P[b + 1], f.z);
    const float c01 = sdfb_mix(sdfb_P[b + sy], sdfb_P[b + sy + 1], f.z);
    const float c10 = sdfb_mix(sdfb_P[b + sx], sdfb_P[b + sx + 1], f.z);
    const float c11 = sdfb_mix(sdfb_P[b + sx + sy], sdfb_P[b + sx + sy + 1], f.z);
    return sdfb_mix(sdfb_mix(c00, c01, f.y), sdfb_mix(c10, c11, f.y), f.x);
}
