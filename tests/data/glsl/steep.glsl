// A sphere whose function grows twice as fast as the distance: L = 2, not 1.
float map(vec3 p) { return 2.0 * (length(p) - 0.8); }
