// The unit-ish sphere of the closed-form checks, written as a shader writes it.
const float R = 0.8;
float map(vec3 p) { return length(p) - R; }
