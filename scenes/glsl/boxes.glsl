// Rounded boxes repeated on a 3 x 3 grid, written the way shaders write them (after Inigo
// Quilez's sdRoundBox and his limited domain repetition).
#define SPACING 0.8
#define COUNT 1.0       // cells on each side of the middle one

float sdRoundBox(vec3 p, vec3 b, float r) {
    vec3 q = abs(p) - b + r;
    return length(max(q, 0.0)) + min(max(q.x, max(q.y, q.z)), 0.0) - r;
}

float map(vec3 p) {
    vec2 cell = clamp(round(p.xz / SPACING), -COUNT, COUNT);
    vec3 q = p - vec3(cell.x, 0.0, cell.y) * SPACING;
    return sdRoundBox(q, vec3(0.25, 0.3, 0.25), 0.08);
}
