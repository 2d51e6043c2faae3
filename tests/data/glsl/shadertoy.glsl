// What shaders write: #define, a struct, swizzles, float suffixes, pinned uniforms.
#define SCALE 0.5f
uniform float iTime;
uniform vec3 iOffset;
struct Shape { float d; vec3 col; };
Shape sdShape(vec3 q) { Shape s; s.d = length(q.xz) - SCALE; s.col = vec3(1.0); return s; }
float map(vec3 p) {
    vec3 q = p - iOffset + vec3(0.0, 0.0 * sin(iTime), 0.0);
    Shape s = sdShape(q);
    return max(s.d, abs(q.y) - 0.4);   // a capped cylinder
}
