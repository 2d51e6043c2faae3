"""The grid tracer against Mitsuba 3's sdfgrid and Embree, side by side in one process: how many
times faster than Mitsuba each side is, per scene and frame size, with each side's accuracy against
the certified reference at the scene's camera size (its shipped golden reference: certifying
1024x1024 blob rays would take minutes).  Medians and IQR of interleaved repeats
(`sdfbench.bench.timing.interleaved`: a warm-up each, Mitsuba's JIT included, then each round
times every side once, the order rotating).

    python benchmarks/mitsuba_peer.py [--repeats 10] [--sizes 1024x1024,640x512]

Sides: the grid tracer in 16 lanes (res 64; blobs: 10 iterations and 4 resumes, as in
benchmarks/vs_embree.py; sphere: 20 iterations), Mitsuba's sdfgrid over the sampled f at the same res, and
Embree on the marching-cubes mesh at res 128 (the quick preset's finest).
"""

from __future__ import annotations

import argparse
import warnings

import sdfbench
from sdfbench import paths
from sdfbench.bench.sweep import cast_ms, frame_rays
from sdfbench.bench.timing import interleaved
from sdfbench.compare.metrics import compare
from sdfbench.trace import prepare, render
from sdfbench.trace.mitsuba import available, render_mitsuba
from sdfbench.truth import golden
from sdfbench.truth.reference import Caster, build_mesh, reference_frame

CONFIG = {
    "blobs": {"res": 64, "iters": 10, "resumes": 4, "lanes": 16},
    "sphere": {"res": 64, "iters": 20, "lanes": 16},
}


def sides(scene, kw: dict, size, caster) -> dict:
    """The three sides' measures at `size`: the grid tracer's kernel ms, Mitsuba's (its first call,
    Dr.Jit's JIT, is the warm-up) and Embree's cast of the same rays."""
    tr = prepare(scene, "grid", size=size, **kw)
    rays = frame_rays(scene, size)
    return {
        "grid": lambda: tr.time(repeats=1, warmup=0)[0],
        "mitsuba": lambda: render_mitsuba(scene, size=size, res=kw["res"], repeats=1).meta[
            "timings"
        ]["kernel_ms"],
        "embree": lambda: cast_ms(caster, *rays),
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
        # the mesh path's own error is compare's mesh_error on the reference
        m_err = compare(reference_frame(sc, 128, size=cam, mesh=mesh), ref).get("mesh_error")
        for size in sizes:
            times = interleaved(sides(sc, kw, size, caster), a.repeats)
            for side, t in times.items():
                if side == "embree":
                    err, mask = (m_err or {}).get("p99"), 0.0
                    err = "-" if err is None else f"{err / ref.meta['voxel']:.3f} (mesh_error)"
                else:
                    err = f"{acc[side].get('depth_voxels.p99'):.3f}"
                    mask = acc[side].get("mask.mismatch_fraction")
                print(
                    f"| {name} | {size[0]}x{size[1]} | {side} | {t.median:.2f} | {t.iqr:.2f} | "
                    f"{err} | {mask:.2%} | {times['mitsuba'].median / t.median:.2f}x |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
