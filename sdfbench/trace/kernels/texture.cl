// The texture pass of a textured scene (scene/textures.py): after the primary kernel, one
// work-item per pixel in every form, the texture's albedo at each hit from its point, normal and
// pixel footprint (the generated scene_albedo); the shading pass multiplies the diffuse colour by it.
// Where the scene's texture has (u, v) (SCENE_UV: planar, particle), they are computed once
// (scene_uv) and written to uv and uv_fallback, and the albedo is their pattern's (scene_pattern).
__kernel void texture_pass(TEXTURE_ARGS) {
    const int x = get_global_id(0), y = get_global_id(1), W = (int)cam[CAM_W];
    if (x >= W || y >= (int)cam[CAM_H]) return;
    const int idx = y * W + x;
    real r = 0, g = 0, b = 0;
#if SCENE_UV
    real u = 0, v = 0;
    int fb = 0;
#endif
    if (status[idx] == ST_HIT) {
        real3 d;
        real t;
        const real3 p = pass_hit(cam, rays, ray_mode, t_hit, x, y, idx, &d, &t);
#if SCENE_UV
        fb = scene_uv(p.x, p.y, p.z, P, &u, &v);
        scene_pattern(u, v, P, &r, &g, &b);
#else
        // a pixel's width at the hit (perlin's until_pixel): t x 2 tan(fov / 2) / H
        const real footprint = t * 2 * cam[CAM_TAN_HALF_FOV] / cam[CAM_H];
        scene_albedo(p.x, p.y, p.z, normal[3 * idx], normal[3 * idx + 1], normal[3 * idx + 2], footprint, P, &r, &g, &b);
#endif
    }
#if SCENE_UV
    uv[2 * idx] = (float)u;
    uv[2 * idx + 1] = (float)v;
    uv_fallback[idx] = (uchar)fb;
#endif
    albedo[3 * idx] = (float)r;
    albedo[3 * idx + 1] = (float)g;
    albedo[3 * idx + 2] = (float)b;
}
