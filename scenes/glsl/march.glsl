// A Shadertoy-style raymarcher: sphere tracing from where the ray enters the scene, a hit where
// the distance falls below eps, the normal by central differences of map (the tetrahedron of
// four evaluations).  eps is absolute: a relative one (0.001 * t, the common habit) stops about
// 0.001 t short of the surface, which the depth check fails (docs/glsl.md).
vec3 calcNormal(vec3 p) {
    const float h = 0.0005;
    const vec2 k = vec2(1.0, -1.0);
    return normalize(k.xyy * map(p + k.xyy * h) + k.yyx * map(p + k.yyx * h) +
                     k.yxy * map(p + k.yxy * h) + k.xxx * map(p + k.xxx * h));
}

bool trace(vec3 ro, vec3 rd, float tmin, float tmax, out float t, out vec3 n, out int steps) {
    t = tmin;
    for (steps = 0; steps < 256; steps++) {
        float d = map(ro + t * rd);
        if (d < 1e-4) {
            n = calcNormal(ro + t * rd);
            return true;
        }
        t += d;
        if (t > tmax) break;
    }
    return false;
}
