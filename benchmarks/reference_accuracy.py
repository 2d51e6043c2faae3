"""The mesh reference against the closed form on the sphere scene at res 128 and 256: depth error in
voxels (interior and silhouette), how well depth_error_bound predicts it, Embree rays/s, time split.

    python benchmarks/reference_accuracy.py
"""
import numpy as np

import sdfbench
from sdfbench.truth.closed_form import first_hit
from sdfbench.compare.metrics import silhouette_mask
from sdfbench.truth.reference import reference_frame


def main():
    sc = sdfbench.load("scenes/sphere.toml")
    o, d = sc.camera.rays()
    t_cf = first_hit(sc.shape, o, d)
    for res in (128, 256):
        fr = reference_frame(sc, res, convergence=False)
        h = fr.meta["voxel"]
        m = fr.hit & np.isfinite(t_cf)
        err = np.zeros(fr.shape)
        err[m] = np.abs(fr.depth[m].astype(float) - t_cf[m])
        sil = silhouette_mask(fr, h)
        for name, sel in (("interior", m & ~sil), ("silhouette", m & sil)):
            e = err[sel] / h
            print(f"res {res} {name}: mean {e.mean():.4f} max {e.max():.4f} voxels ({sel.sum()} px)")
        e, b = err[m], fr.extra["depth_error_bound"][m].astype(float)
        print(f"res {res}: bound >= error on {np.mean(b >= e):.1%} of pixels, median bound / error "
              f"{np.median(b[e > 0] / e[e > 0]):.3f}")
        t = fr.meta["timings"]
        W, H = fr.meta["size"]
        print(f"res {res}: sampling {t['sampling_s']:.2f} s, marching cubes {t['marching_cubes_s']:.2f} s, "
              f"BVH {t['bvh_build_s']:.2f} s, ray cast {t['ray_cast_s'] * 1e3:.1f} ms = "
              f"{t['rays_per_s'] / 1e6:.2f} Mrays/s ({W}x{H}, 2 threads)")


if __name__ == "__main__":
    main()
