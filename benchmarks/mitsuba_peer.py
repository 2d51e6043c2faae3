"""Mitsuba 3's sdfgrid against the grid tracer and Embree, side by side in one process: median and
IQR of interleaved repeats (each round times every side once, the order rotating), per scene and
frame size, with each side's accuracy against the certified reference at the scene's camera size
(its shipped golden reference: certifying 1024x1024 blob rays would take minutes).

    python benchmarks/mitsuba_peer.py [--repeats 10] [--sizes 1024x1024,640x512]

Sides: the grid tracer in 16 lanes (res 64; blobs: 10 iterations and 4 resumes, the speed goal's
configuration; sphere: 20 iterations), Mitsuba's sdfgrid over the sampled f at the same res, and
Embree on the marching-cubes mesh at res 128 (the quick preset's finest).
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

import sdfbench
from sdfbench import paths
from sdfbench.bench.sweep import _cast_ms, _frame_rays
from sdfbench.compare.metrics import compare
from sdfbench.trace import prepare, render
from sdfbench.trace.mitsuba import available, render_mitsuba
from sdfbench.truth import golden
from sdfbench.truth.reference import Caster, build_mesh

CONFIG = {
    "blobs": {"res": 64, "iters": 10, "resumes": 4, "lanes": 16},
    "sphere": {"res": 64, "iters": 20, "lanes": 16},
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--sizes", default="1024x1024,640x512")
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    ok, why = available()
    if not ok:
        raise SystemExit(why)
    print(why)
    sizes = [tuple(int(v) for v in s.split("x")) for s in a.sizes.split(",")]
    print(
        "| scene | size | side | median ms | IQR ms | depth p99 (voxels) | mask mismatch | vs Mitsuba |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, kw in CONFIG.items():
        sc = sdfbench.load(paths.bundled_scene(name))
        ref = golden.load_golden(sc)
        cam = golden.golden_size(sc)
        acc = {
            "grid": compare(render(sc, "grid", size=cam, **kw), ref),
            "mitsuba": compare(render_mitsuba(sc, size=cam, res=kw["res"], repeats=1), ref),
        }
        mesh = build_mesh(sc, 128)
        caster = Caster(mesh)
        from sdfbench.truth.reference import reference_frame

        acc["embree"] = None  # the mesh path's own error is compare's mesh_error on the reference
        m_err = compare(reference_frame(sc, 128, size=cam, mesh=mesh), ref).get("mesh_error")
        for size in sizes:
            tr = prepare(sc, "grid", size=size, **kw)
            tr.time(repeats=2, warmup=1)
            rays = _frame_rays(sc, size)
            _cast_ms(caster, *rays)
            render_mitsuba(sc, size=size, res=kw["res"], repeats=1)  # the JIT, apart
            times = {"grid": [], "mitsuba": [], "embree": []}
            sides = list(times)
            for r in range(a.repeats):
                for side in sides[r % 3 :] + sides[: r % 3]:
                    if side == "grid":
                        times[side] += tr.time(repeats=1, warmup=0)
                    elif side == "embree":
                        times[side].append(_cast_ms(caster, *rays))
                    else:
                        times[side].append(
                            render_mitsuba(sc, size=size, res=kw["res"], repeats=1).meta["timings"][
                                "kernel_ms"
                            ]
                        )
            med = {k: float(np.median(v)) for k, v in times.items()}
            for side in sides:
                q1, q3 = np.percentile(times[side], [25, 75])
                if side == "embree":
                    err, mask = (m_err or {}).get("p99"), 0.0
                    err = "-" if err is None else f"{err / ref.meta['voxel']:.3f} (mesh_error)"
                else:
                    err = f"{acc[side].get('depth_voxels.p99'):.3f}"
                    mask = acc[side].get("mask.mismatch_fraction")
                print(
                    f"| {name} | {size[0]}x{size[1]} | {side} | {med[side]:.2f} | {q3 - q1:.2f} | {err} | "
                    f"{mask:.2%} | {med['mitsuba'] / med[side]:.2f}x |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
