"""The certified mesh reference against closed forms (sphere, ellipsoid, thin-plate, flat-faces) at
the golden size and at 640x480, and its truth classes on every bundled scene.

    python benchmarks/reference_accuracy.py [--sizes golden,640x480] [--scenes a,b]

Per closed-form scene and size: the fraction of reference hits certified (all, and off silhouettes),
the certified depth's largest relative error against the closed form, the fraction of certified
pixels whose `depth_error_bound` covers the actual error, the old first-order estimate's coverage of
the mesh's own error (certified pixels) and its statistics where it is all there is (mesh-only
pixels), the mesh's own error, the build time split, and evaluations of f per ray.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import sdfbench
from sdfbench.compare.metrics import silhouette_mask
from sdfbench.frame import CERTIFIED, TRUTH_NAMES
from sdfbench.truth import golden
from sdfbench.truth.closed_form import first_hit
from sdfbench.truth.reference import reference_frame

CLOSED = ("sphere", "ellipsoid", "thin-plate", "flat-faces")


def closed_form_rows(name: str, size) -> dict:
    sc = sdfbench.load(f"scenes/{name}.toml")
    size = golden.golden_size(sc) if size == "golden" else size
    t = time.perf_counter()
    fr = reference_frame(sc, golden.golden_res(sc), size=size)
    wall = time.perf_counter() - t
    o, d = sc.camera.with_size(size).rays()
    t_cf = first_hit(sc.shape, o, d, bounds=sc.bounds)
    truth = fr.extra["truth"]
    hit = fr.hit
    sil = silhouette_mask(fr, fr.meta["voxel"])
    cert = (truth == CERTIFIED) & np.isfinite(t_cf)
    err = np.abs(fr.depth[cert] - t_cf[cert])
    b = fr.extra["depth_error_bound"][cert].astype(float)
    tm = fr.meta["timings"]
    return {
        "scene": name,
        "size": f"{size[0]}x{size[1]}",
        "res": fr.meta["params"]["res"],
        "certified_of_hits": float(np.mean(truth[hit] == CERTIFIED)),
        "certified_off_silhouettes": float(np.mean(truth[hit & ~sil] == CERTIFIED)),
        "max_rel_error": float((err / t_cf[cert]).max()),
        "bound_covers": float(np.mean(b >= err)),
        "mask_vs_closed_form": int(
            np.sum((hit != np.isfinite(t_cf)) & (truth != 2) & (truth != 3))
        ),  # as compare judges
        "first_order": fr.meta["truth"]["first_order_estimate"],
        "counts": fr.meta["truth"]["counts"],
        "reasons": fr.meta["truth"]["reasons"],
        "evals": fr.meta["truth"]["evaluations_per_ray"],
        "mesh_error_p99": fr.meta["certificate"]["mesh_error"]["p99"],
        "time": {
            "total_s": wall,
            "sampling_s": tm["sampling_s"],
            "mc_s": tm["marching_cubes_s"],
            "bvh_s": tm["bvh_build_s"],
            "cast_s": tm["ray_cast_s"],
            "certify_s": tm["certify_s"],
        },
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="golden,640x480")
    ap.add_argument("--scenes", default=",".join(CLOSED))
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    sizes = [
        s if s == "golden" else tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")
    ]
    for name in args.scenes.split(","):
        for size in sizes:
            r = closed_form_rows(name, size)
            fo = r["first_order"]
            print(
                f"{r['scene']:11} {r['size']:>8} res {r['res']}: certified {r['certified_of_hits']:.2%} of hits "
                f"({r['certified_off_silhouettes']:.2%} off silhouettes); max rel error {r['max_rel_error']:.2e}; "
                f"bound covers {r['bound_covers']:.2%}; mask vs closed form {r['mask_vs_closed_form']} px; "
                f"mesh error p99 {r['mesh_error_p99']:.2e}"
            )
            print(
                f"{'':21}first-order estimate covers the mesh's error on "
                f"{fo.get('certified', {}).get('covers_fraction', float('nan')):.1%} of certified px; mesh-only px "
                f"{fo.get('mesh_only', {}).get('pixels', 0)}; counts {r['counts']}; reasons "
                f"{ {k: v for k, v in r['reasons'].items() if v} }"
            )
            t = r["time"]
            print(
                f"{'':21}evaluations/ray mean {r['evals']['mean']:.1f} p99 {r['evals']['p99']:.0f} max "
                f"{r['evals']['max']}; time {t['total_s']:.1f} s (sampling {t['sampling_s']:.1f}, MC {t['mc_s']:.1f}, "
                f"BVH {t['bvh_s']:.2f}, cast {t['cast_s']:.3f}, certify {t['certify_s']:.2f})"
            )
    print("\ntruth classes of the golden references (" + ", ".join(TRUTH_NAMES) + "):")
    import json

    man = json.loads(open("reference/manifest.json").read())
    for name in man:
        fr = golden.load_golden(sdfbench.load(f"scenes/{name}.toml"))
        tr = fr.meta["truth"]
        print(
            f"  {name:16} {tr['counts']}  not certified: { {k: v for k, v in tr['reasons'].items() if v} or 'none' }"
        )


if __name__ == "__main__":
    main()
