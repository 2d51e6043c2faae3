"""The 16-lane tracers against Embree on the same rays, in one process: how many times faster the
sphere tracer (and segment tracing) is than Embree on the sphere at 1024x1024, and the grid tracer
on the blobs at 640x512, with the grid tracer's hit-mask mismatch against the analytic surface.

    python benchmarks/vs_embree.py [--repeats 12] [--only sphere|blobs]

Embree casts the same rays (started at the bounds) on the 256^3 marching-cubes mesh, its wall
time (`sdfbench.bench.sweep.cast_ms`); ours are kernel times from OpenCL profiling events.  All
sides are interleaved (`sdfbench.bench.timing.interleaved`: one warm-up each, then `--repeats`
rounds, the order rotated each round); each row gives the medians (IQR) and Embree's median over
ours.  The grid's mask is against segment tracing with a budget no ray exhausts.
"""

from __future__ import annotations

import argparse
import warnings

import sdfbench
from sdfbench import paths
from sdfbench.bench.sweep import cast_ms, frame_rays
from sdfbench.bench.timing import interleaved
from sdfbench.trace import prepare, render
from sdfbench.trace import runtime as clrt
from sdfbench.truth.reference import Caster, build_mesh

MESH_RES = 256
CASES = {
    "sphere": ((1024, 1024), [("sphere", {"lanes": 16}), ("segment", {"lanes": 16})]),
    "blobs": (
        (640, 512),
        [
            ("grid", {"lanes": 16, "res": r, "iters": i, "resumes": 4})
            for r, i in ((64, 10), (64, 20), (128, 10), (128, 20))
        ],
    ),
}


def against_embree(name: str, repeats: int) -> None:
    """One scene's configurations and Embree, interleaved: a table row each."""
    scene = sdfbench.load(paths.bundled_scene(name))
    size, configs = CASES[name]
    caster = Caster(build_mesh(scene, MESH_RES))
    rays = frame_rays(scene, size)
    traces = [prepare(scene, m, size=size, **kw) for m, kw in configs]
    *ours, embree = interleaved(
        [lambda t=t: t.time(repeats=1, warmup=0)[0] for t in traces]
        + [lambda: cast_ms(caster, *rays)],
        repeats,
    )
    truth = render(scene, "segment", size=size, max_steps=50_000) if name == "blobs" else None
    W, H = size
    for (m, kw), t, tr in zip(configs, ours, traces):
        fr = tr.run()
        notes = (
            f"{W * H / t.median / 1e3:.0f} Mrays/s, {fr.steps[fr.steps > 0].mean():.1f} steps/ray"
        )
        if truth is not None:
            notes += f", mask mismatch {(fr.hit != truth.hit).mean():.3%}"
        params = ", ".join(f"{k} {v}" for k, v in kw.items() if k != "lanes")
        print(
            f"| {name} {W}x{H} | {m} x16{' ' + params if params else ''} | {t} | {embree} | "
            f"{embree.median / t.median:.2f}x | {notes} |",
            flush=True,
        )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=12)
    ap.add_argument("--only", choices=sorted(CASES))
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    print(
        f"device: {clrt.runtime(None).name}; Embree on the {MESH_RES}^3 mesh; medians (IQR) of "
        f"{a.repeats} interleaved repeats\n"
    )
    print("| scene | method | ours | Embree | Embree / ours | notes |")
    print("|---|---|---|---|---|---|")
    for name in [a.only] if a.only else CASES:
        against_embree(name, a.repeats)


if __name__ == "__main__":
    main()
