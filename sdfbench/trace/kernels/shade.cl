// The shading pass of a lit scene: after the shadow and texture passes, one work-item per pixel
// in every form, the generated scene_shade (scene/lighting.py shade_point, the reference's formula
// in numpy) from the hit, its normal, the view, the texture's albedo and the shadow mask.
__kernel void shade_pass(SHADE_ARGS) {
    const int x = get_global_id(0), y = get_global_id(1), W = (int)cam[CAM_W];
    if (x >= W || y >= (int)cam[CAM_H]) return;
    const int idx = y * W + x;
    real r = 0, g = 0, b = 0;
    if (status[idx] == ST_HIT) {
        real3 d;
        real t_unused;
        const real3 p = pass_hit(cam, rays, ray_mode, t_hit, x, y, idx, &d, &t_unused);
        real ar = 1, ag = 1, ab = 1;
#if SCENE_TEXTURED
        ar = albedo[3 * idx]; ag = albedo[3 * idx + 1]; ab = albedo[3 * idx + 2];
#endif
        scene_shade(p.x, p.y, p.z, normal[3 * idx], normal[3 * idx + 1], normal[3 * idx + 2], -d.x, -d.y, -d.z,
                    ar, ag, ab, shadow + idx * n_lights, &r, &g, &b);
    }
    color[3 * idx] = (float)r;
    color[3 * idx + 1] = (float)g;
    color[3 * idx + 2] = (float)b;
}
