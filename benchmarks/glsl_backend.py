"""The GLSL backend against the OpenCL one on the same rays, interleaved in one process: the GLSL
sphere tracer against the 16-lane and the scalar OpenCL kernels (the sphere at 1024x1024, the
blobs at 640x512), and the two grid backends (buffer and image samplers) on the blobs.

    python benchmarks/glsl_backend.py [--repeats 10] [--only sphere|blobs|grid]

Both backends start each ray at its entry into the bounds and make it in the kernel, with the same
eps; kernel times are GL timestamp queries around each dispatch and OpenCL profiling events
(`sdfbench.bench.timing.interleaved`: one warm-up each, then `--repeats` rounds, the order rotated
each round).  Each row: the medians (IQR), the ratio GLSL / OpenCL, and the step counts, so that a
time a step can be compared too.  The GL device is the one `sdfbench doctor` names (Mesa's
llvmpipe unless --gl-device names another; its threads: LP_NUM_THREADS).
"""

from __future__ import annotations

import argparse

import sdfbench
from sdfbench import gl, paths
from sdfbench.bench.timing import interleaved
from sdfbench.trace import prepare
from sdfbench.trace import runtime as clrt

GRID = {"res": 64, "iters": 10, "resumes": 4}
CASES = {
    "sphere": (
        "sphere",
        (1024, 1024),
        [("sphere", {"backend": "glsl"}), ("sphere", {"lanes": 16}), ("sphere", {})],
    ),
    "blobs": (
        "blobs",
        (640, 512),
        [("sphere", {"backend": "glsl"}), ("sphere", {"lanes": 16}), ("sphere", {})],
    ),
    "grid": (
        "blobs",
        (640, 512),
        [
            ("grid", {"backend": "glsl", **GRID}),
            ("grid", {"backend": "glsl", "sampler": "image", **GRID}),
            ("grid", {"lanes": 16, **GRID}),
            ("grid", GRID),
            ("grid", {"sampler": "image", **GRID}),
        ],
    ),
}


def compare(name: str, repeats: int) -> list[dict]:
    """One case's configurations, interleaved: a row each (kernel ms, its IQR, the ratio to the
    16-lane OpenCL kernel, steps a pixel, ns a step)."""
    scene_name, size, configs = CASES[name]
    scene = sdfbench.load(paths.bundled_scene(scene_name))
    traces = [prepare(scene, m, size=size, **kw) for m, kw in configs]
    times = interleaved([lambda t=t: t.time(repeats=1, warmup=0)[0] for t in traces], repeats)
    base = times[next(i for i, (_, kw) in enumerate(configs) if kw.get("lanes") == 16)].median
    W, H = size
    rows = []
    for (m, kw), t, tr in zip(configs, times, traces):
        steps = int(tr.run().steps.sum())
        rows.append(
            {
                "scene": scene_name,
                "size": [W, H],
                "method": m,
                "params": kw,
                "kernel_ms": t.median,
                "iqr_ms": t.iqr,
                "vs_opencl_16": t.median / base,
                "steps_per_pixel": steps / (W * H),
                "ns_per_step": t.median * 1e6 / steps,
            }
        )
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--only", choices=tuple(CASES), action="append")
    args = ap.parse_args(argv)
    info = gl.info()
    print(
        f"GL: {info['renderer']}, OpenGL {info['version']}, threads {info['threads']}; "
        f"OpenCL: {clrt.runtime().name}"
    )
    print(
        "| scene | configuration | kernel ms (IQR) | / OpenCL's 16 lanes | steps a pixel | ns a step |"
    )
    print("|---|---|---|---|---|---|")
    for name in args.only or CASES:
        for r in compare(name, args.repeats):
            W, H = r["size"]
            label = ", ".join(f"{k} {v}" for k, v in r["params"].items() if k not in GRID)
            print(
                f"| {r['scene']} {W}x{H} | {r['method']} {label or 'scalar'} | {r['kernel_ms']:.2f} "
                f"({r['iqr_ms']:.2f}) | {r['vs_opencl_16']:.2f} | {r['steps_per_pixel']:.1f} | "
                f"{r['ns_per_step']:.2f} |"
            )


if __name__ == "__main__":
    main()
