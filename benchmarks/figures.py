"""Frame rates of the method's textured figures at their size, 1280x1024, beside the published ones
(G. Liktor 2008, on a GeForce 8600GTS; ours on the device sdfbench runs on): the primary kernel, the
shadow, texture and shading passes, the frame rate of all of them, and what the shadows cost as a
share of the frame without them, and the texture of the untextured frame (the paper's figure 7:
24 fps textured against 70 untextured, +190%).

    python benchmarks/figures.py [--size 1280x1024] [--repeats 7]

Kernel medians of `--repeats` launches after warm-up, from OpenCL profiling events.
"""

from __future__ import annotations

import argparse
import warnings

import sdfbench
from sdfbench import paths
from sdfbench.bench.timing import Timing
from sdfbench.trace import prepare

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


PASSES = ("shadow", "texture", "shade")


def frame_ms(trace, repeats: int) -> dict:
    """Median kernel ms of `trace`'s primary launch and of each of its `PASSES`."""
    ms = {"primary": Timing(trace.time(repeats=repeats, warmup=1)).median}
    for p in PASSES:
        ms[p] = Timing(trace.time_pass(p, repeats=repeats)).median
    return ms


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
        sc = sdfbench.load(paths.bundled_scene(name))
        for m, kw in configs:
            ms = frame_ms(prepare(sc, m, size=size, **kw), a.repeats)
            full = sum(ms.values())
            primary, shadow, texture = ms["primary"], ms["shadow"], ms["texture"]
            print(
                f"| {fig} | {name} | {m} {kw} | {primary:.1f} | {shadow:.1f} | {texture:.1f} | "
                f"{ms['shade']:.1f} | {1e3 / full:.1f} ({1e3 / primary:.1f}) | "
                f"+{shadow / (full - shadow):.0%} | +{texture / (full - texture):.0%} | "
                f"{paper:g} ({what}) |",
                flush=True,
            )


if __name__ == "__main__":
    main()
