"""Frame rates of the method's textured figures at their size, 1280x1024, beside the published ones
(G. Liktor 2008, a GeForce 8600GTS; ours: PoCL on this CPU): the primary kernel, the shadow, texture
and shading passes (kernel medians of 7 launches after warm-up, OpenCL profiling events), and the
cost of the shadows as a fraction of the frame without them, and of the texture as a fraction of the
untextured frame (the paper's figure 7: 24 fps textured against 70 untextured, +190%).

    python benchmarks/figures.py [--size 1280x1024] [--repeats 7]
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

import sdfbench
from sdfbench.trace import prepare

HERE = Path(__file__).resolve().parent
# (figure, scene, what the paper measured, its fps, our configurations)
FIGURES = [
    (
        "5",
        "textured-spheres",
        "procedurally textured spheres",
        53.0,
        [("sphere", {"lanes": 16}), ("grid", {"lanes": 16, "res": 128, "iters": 20})],
    ),
    (
        "6",
        "textured-planar",
        "planar / tri-planar texture on a blob model",
        55.0,
        [("segment", {"lanes": 16}), ("grid", {"lanes": 16, "res": 64, "iters": 10, "resumes": 4})],
    ),
    (
        "6",
        "textured-blobs",
        "planar / tri-planar texture on a blob model",
        55.0,
        [("segment", {"lanes": 16}), ("grid", {"lanes": 16, "res": 64, "iters": 10, "resumes": 4})],
    ),
    (
        "7",
        "textured-morph",
        "metamorphosis of two textured objects (70 fps untextured)",
        24.0,
        [("sphere", {"lanes": 16}), ("grid", {"lanes": 16, "res": 128, "iters": 20})],
    ),
    (
        "6",
        "textured-particle",
        "particle-based texture on a blob model",
        37.0,
        [("segment", {"lanes": 16}), ("grid", {"lanes": 16, "res": 64, "iters": 10, "resumes": 4})],
    ),
]


def median_ms(times):
    return float(np.median(times))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="1280x1024")
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    size = tuple(int(v) for v in a.size.split("x"))
    print(
        "| figure | scene | method | primary ms | shadow ms | texture ms | shading ms | fps, all passes "
        "(primary only) | shadows' cost | texture's cost | paper fps (8600GTS) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for fig, name, what, paper, configs in FIGURES:
        sc = sdfbench.load(HERE.parent / "scenes" / f"{name}.toml")
        for m, kw in configs:
            tr = prepare(sc, m, size=size, **kw)
            primary = median_ms(tr.time(repeats=a.repeats, warmup=1))
            shadow = median_ms(tr.time_pass("shadow", repeats=a.repeats))
            texture = median_ms(tr.time_pass("texture", repeats=a.repeats))
            shade = median_ms(tr.time_pass("shade", repeats=a.repeats))
            full = primary + shadow + texture + shade
            print(
                f"| {fig} | {name} | {m} {kw} | {primary:.1f} | {shadow:.1f} | {texture:.1f} | {shade:.1f} | "
                f"{1e3 / full:.1f} ({1e3 / primary:.1f}) | +{shadow / (full - shadow):.0%} | "
                f"+{texture / (full - texture):.0%} | {paper:g} ({what}) |",
                flush=True,
            )


if __name__ == "__main__":
    main()
