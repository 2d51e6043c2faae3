// Distance transforms on an occupancy grid (nx, ny, nz), index i = (ix * ny + iy) * nz + iz
// (C order of a numpy (nx, ny, nz) array).  Each voxel carries the integer vector to its
// nearest feature voxel; 'far' is encoded as a large vector.  The feature set is chosen by
// the caller: inside voxels for the outside distance, outside voxels for the inside one.

#define FAR 16000  // 3 * FAR^2 must fit an int: far voxels must compare as far

inline int idx3(const int x, const int y, const int z, const int ny, const int nz) {
    return (x * ny + y) * nz + z;
}

inline int len2(const short4 v) { return (int)v.x * v.x + (int)v.y * v.y + (int)v.z * v.z; }

// Features get vector 0, everything else FAR.
__kernel void dt_init(__global const uchar* inside, const int feature_value, __global short4* v) {
    const int i = get_global_id(0);
    v[i] = inside[i] == feature_value ? (short4)(0, 0, 0, 0) : (short4)(FAR, FAR, FAR, 0);
}

// The method's simplified window (the "paper" variant): a forward raster pass taking the
// neighbours at -x, -y, -z, then a backward pass taking +x, +y, +z.  Raster order makes
// voxel (x, y, z) depend on the plane x + y + z - 1 only, so each wavefront plane x + y + z = k
// is one launch, parallel over (x, y).
__kernel void dt_paper_plane(__global short4* v, const int nx, const int ny, const int nz,
                             const int k, const int dir) {
    const int x = get_global_id(0), y = get_global_id(1);
    if (x >= nx || y >= ny) return;
    const int z = k - x - y;
    if (z < 0 || z >= nz) return;
    const int i = idx3(x, y, z, ny, nz);
    short4 cur = v[i];
    int best = len2(cur);
    const int nb[3][3] = {{dir, 0, 0}, {0, dir, 0}, {0, 0, dir}};
    for (int j = 0; j < 3; ++j) {
        const int px = x - nb[j][0], py = y - nb[j][1], pz = z - nb[j][2];
        if (px < 0 || py < 0 || pz < 0 || px >= nx || py >= ny || pz >= nz) continue;
        const short4 pv = v[idx3(px, py, pz, ny, nz)];
        if (pv.x >= FAR) continue;
        const short4 cand = pv - (short4)(nb[j][0], nb[j][1], nb[j][2], 0);
        const int c2 = len2(cand);
        if (c2 < best) { best = c2; cur = cand; }
    }
    v[i] = cur;
}

// Signed result: outside voxels hold +|v_out| h, inside voxels -|v_in| h.
__kernel void dt_signed(__global const uchar* inside, __global const short4* vout,
                        __global const short4* vin, const float h, __global float* dist) {
    const int i = get_global_id(0);
    dist[i] = inside[i] ? -sqrt((float)len2(vin[i])) * h : sqrt((float)len2(vout[i])) * h;
}

// One slice of a raster pass along one axis in direction `dir`, for both classes at once: each
// voxel carries the vector to the nearest voxel of the *other* class.  A voxel of slice s looks
// at the 3 x 3 voxels q of slice s - dir (already final in this pass): a q of its own class
// offers q's feature (q's vector minus the step from q to here), a q of the other class is
// itself a feature.  The passes +-x, +-y, +-z in turn carry every feature across the volume.
// Index of (slice s, a, b) = s sa + a s1 + b s2; ea, e1, e2 are the unit vectors of the pass
// axis and of the slice's two axes.  Branch-free (clamped neighbours just repeat a candidate),
// so PoCL can vectorise across work-items.
__kernel void dt_slice(__global short4* v, __global const uchar* occ, const int n1, const int n2,
                       const int sa, const int s1, const int s2, const int s, const int dir,
                       const short4 ea, const short4 e1, const short4 e2) {
    const int a = get_global_id(0), b = get_global_id(1);
    if (a >= n1 || b >= n2) return;
    const int i = s * sa + a * s1 + b * s2;
    const uchar me = occ[i];
    short4 cur = v[i];
    int best = len2(cur);
    const int prev = (s - dir) * sa;
    const short4 back = (short4)(dir) * ea;
    for (int d1 = -1; d1 <= 1; ++d1) {
        const int qa = clamp(a + d1, 0, n1 - 1);
        for (int d2 = -1; d2 <= 1; ++d2) {
            const int qb = clamp(b + d2, 0, n2 - 1);
            const int j = prev + qa * s1 + qb * s2;
            // here - q = dir ea - (qa - a) e1 - (qb - b) e2
            const short4 step = back - (short4)(qa - a) * e1 - (short4)(qb - b) * e2;
            const short4 pv = v[j];
            const short4 cand = occ[j] == me ? pv - step : -step;
            const int c2 = len2(cand);
            const int better = c2 < best;
            best = better ? c2 : best;
            cur = better ? cand : cur;
        }
    }
    v[i] = cur;
}

__kernel void dt_fill(__global short4* v) { v[get_global_id(0)] = (short4)(FAR, FAR, FAR, 0); }

// Signed result of the one-field transform: outside +|v| h, inside -|v| h.
__kernel void dt_signed1(__global const uchar* inside, __global const short4* v, const float h,
                         __global float* dist) {
    const int i = get_global_id(0);
    const float l = sqrt((float)len2(v[i])) * h;
    dist[i] = inside[i] ? -l : l;
}

