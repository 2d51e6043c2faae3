"""Where the 16-lane kernels' time goes: the sphere tracer on the sphere at 1024^2 and the grid
tracer on the blobs at 640x512 (res 64, 10 iterations, 4 resumes), each in full and with phases
taken out, and both at several work-group sizes.

    python benchmarks/kernel_phases.py [--repeats 20] [--only phases|workgroups]

1. phases: the sphere tracer in full, with one step a ray and with none (no hits, no normals: the
   frame's fixed cost, its rays made in the kernel or read from the host's buffer); the grid
   tracer with its default regula falsi, one evaluation of it, and none;
2. work-groups: both kernels at work-group sizes of 1, 2, 4, 8 and 4x2 work-items (the first is
   the runtime's).

Kernel medians (IQR) from OpenCL profiling events, the configurations of each part interleaved
(`sdfbench.bench.timing.interleaved`: a warm-up each, then `--repeats` rounds).
"""

from __future__ import annotations

import argparse
import warnings

import sdfbench
from sdfbench import paths
from sdfbench.bench.timing import interleaved
from sdfbench.trace import prepare, tracer
from sdfbench.trace import runtime as clrt

SPHERE = {"size": (1024, 1024), "lanes": 16}
GRID = {"size": (640, 512), "lanes": 16, "res": 64, "iters": 10, "resumes": 4}


def print_times(traces: dict, repeats: int) -> None:
    times = interleaved(
        {k: lambda t=t: t.time(repeats=1, warmup=0)[0] for k, t in traces.items()}, repeats
    )
    for k, t in times.items():
        print(f"  {k:28} {t}")


def host_rays(make):
    """make() with the rays read from the host's buffer (ray mode 0) instead of made in the kernel."""
    mode = tracer.ray_mode
    tracer.ray_mode = lambda scene, p: 0
    try:
        return make()
    finally:
        tracer.ray_mode = mode


def phases(sphere, blobs, repeats: int) -> None:
    traces = {
        "sphere 1024^2": prepare(sphere, "sphere", **SPHERE),
        "sphere, one step a ray": prepare(sphere, "sphere", **SPHERE, max_steps=1),
        "sphere, no step": prepare(sphere, "sphere", **SPHERE, max_steps=0),
        "sphere, no step, host rays": host_rays(
            lambda: prepare(sphere, "sphere", **SPHERE, max_steps=0)
        ),
        "grid": prepare(blobs, "grid", **GRID),
        "grid, refine_iters 1": prepare(blobs, "grid", **GRID, refine_iters=1),
        "grid, refine_iters 0": prepare(blobs, "grid", **GRID, refine_iters=0),
    }
    full, none = traces["grid"].run(), traces["grid, refine_iters 0"].run()
    hits, refine = int(full.hit.sum()), int(full.steps.sum() - none.steps.sum())
    print(
        f"phases (the grid's regula falsi: {refine} evaluations of f over {hits} hits, "
        f"{refine / hits:.1f} a hit)"
    )
    print_times(traces, repeats)


def workgroups(sphere, blobs, repeats: int) -> None:
    cls = type(clrt.runtime(None))
    used = cls.packet_local_size
    print(f"work-groups (the runtime's: {clrt.runtime(None).packet_local_size})")
    try:
        for wg in [(1, 1), (2, 1), (4, 1), (8, 1), (4, 2)]:
            cls.packet_local_size = property(lambda self, wg=wg: wg)
            print(f" {wg}")
            print_times(
                {
                    "sphere 1024^2": prepare(sphere, "sphere", **SPHERE),
                    "sphere, one step a ray": prepare(sphere, "sphere", **SPHERE, max_steps=1),
                    "grid": prepare(blobs, "grid", **GRID),
                },
                repeats,
            )
    finally:
        cls.packet_local_size = used


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--only", choices=("phases", "workgroups"))
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    print(f"device: {clrt.runtime(None).name}")
    sphere, blobs = (sdfbench.load(paths.bundled_scene(n)) for n in ("sphere", "blobs"))
    if a.only in (None, "phases"):
        phases(sphere, blobs, a.repeats)
    if a.only in (None, "workgroups"):
        workgroups(sphere, blobs, a.repeats)


if __name__ == "__main__":
    main()
