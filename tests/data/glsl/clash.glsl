// Names that sdfbench's generated code and another file use too.
float sdfb_P = 0.25;
float t0(float x) { return x; }
vec2 map(vec3 p) { return vec2(length(p - vec3(t0(sdfb_P), 0.0, 0.0)) - 0.5, 1.0); }
