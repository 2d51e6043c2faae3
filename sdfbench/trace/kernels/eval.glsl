// The scene's f, d (and, where it has one, its gradient) at points: for the tests that compare
// the GLSL code with numpy and OpenCL.  Points in rows of the item grid, 3 floats each.
layout(std430, binding = SDFB_BIND_RAYS) readonly buffer sdfb_PointBlock { float sdfb_pts[]; };
layout(std430, binding = SDFB_BIND_DEPTH) writeonly buffer sdfb_FBlock { float sdfb_f[]; };
layout(std430, binding = SDFB_BIND_STATUS) writeonly buffer sdfb_DBlock { float sdfb_d[]; };
layout(std430, binding = SDFB_BIND_NORMAL) writeonly buffer sdfb_GBlock { float sdfb_g[]; };
uniform int sdfb_nx;

void main() {
    const int x = int(gl_GlobalInvocationID.x), yl = int(gl_GlobalInvocationID.y);
    if (x >= sdfb_nx || yl >= sdfb_rows) return;
    const int i = yl * sdfb_nx + x;
    const vec3 p = vec3(sdfb_pts[3 * i], sdfb_pts[3 * i + 1], sdfb_pts[3 * i + 2]);
    float f, d;
    sdfb_scene_fd(p, f, d);
    sdfb_f[i] = f;
    sdfb_d[i] = d;
#if SDFB_GRADIENT
    vec3 g;
    sdfb_scene_fg(p, f, g);
    sdfb_g[3 * i] = g.x; sdfb_g[3 * i + 1] = g.y; sdfb_g[3 * i + 2] = g.z;
#endif
}
