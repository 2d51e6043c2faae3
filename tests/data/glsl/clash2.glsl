// The same names as clash.glsl, meaning other things.
float sdfb_P = -0.25;
float t0(float x) { return -x; }
float map(vec3 p) { return length(p - vec3(t0(-sdfb_P), 0.0, 0.0)) - 0.5; }
