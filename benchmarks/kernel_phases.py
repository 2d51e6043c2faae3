"""Where the 16-lane kernels' time goes, and the normals' error, for docs/performance.md's roofline
section (issue 27).  Kernel medians from OpenCL profiling events after warm-up (`Trace.time`),
the configurations of each part interleaved, `--rounds` rounds:

1. phases: the sphere tracer on the sphere at 1024^2 in full, with one step a ray and with none
   (no hits, no normals: the frame's fixed cost, its rays made in the kernel or read from the
   host's buffer); the grid tracer on the blobs at 640x512 (res 64, 10
   iterations, 4 resumes) with its default regula falsi, one evaluation of it, and none;
2. work-groups: both kernels at work-group sizes 1, 2, 4, 8 and 4x2 (one is what the runtime uses);
3. normals: on the bundled blob scenes, the angle (radians, the chord) between each hit's normal
   and the unit gradient of numpy's float64 f by central differences there, with the analytic
   gradient (`Node.fgrad`) and with the six-evaluation central differences it replaced.

    python benchmarks/kernel_phases.py [--rounds 3] [--only phases|workgroups|normals]
"""

from __future__ import annotations

import argparse
import statistics
import warnings
from pathlib import Path

import numpy as np

import sdfbench
from sdfbench.trace import prepare, render
from sdfbench.trace import runtime as clrt

SCENES = Path(__file__).resolve().parent.parent / "scenes"
GRID = {"lanes": 16, "res": 64, "iters": 10, "resumes": 4}


def _medians(traces: dict, rounds: int) -> None:
    for _ in range(rounds):
        print(
            "  "
            + ", ".join(
                f"{k} {statistics.median(t.time(repeats=10, warmup=2)):.2f} ms"
                for k, t in traces.items()
            )
        )


def _host_rays(make):
    """make() with the rays read from the host's buffer (ray_mode 0) instead of made in the kernel."""
    from sdfbench.trace import tracer

    mode = tracer.ray_mode
    tracer.ray_mode = lambda scene, p: 0
    try:
        return make()
    finally:
        tracer.ray_mode = mode


def phases(rounds: int) -> None:
    sphere, blobs = (sdfbench.load(SCENES / f"{n}.toml") for n in ("sphere", "blobs"))
    traces = {
        "sphere 1024^2": prepare(sphere, "sphere", size=(1024, 1024), lanes=16),
        "sphere, one step a ray": prepare(
            sphere, "sphere", size=(1024, 1024), lanes=16, max_steps=1
        ),
        "sphere, no step": prepare(sphere, "sphere", size=(1024, 1024), lanes=16, max_steps=0),
        "sphere, no step, host rays": _host_rays(
            lambda: prepare(sphere, "sphere", size=(1024, 1024), lanes=16, max_steps=0)
        ),
        "grid": prepare(blobs, "grid", size=(640, 512), **GRID),
        "grid, refine_iters 1": prepare(blobs, "grid", size=(640, 512), **GRID, refine_iters=1),
        "grid, refine_iters 0": prepare(blobs, "grid", size=(640, 512), **GRID, refine_iters=0),
    }
    steps = {k: t.run() for k, t in traces.items()}
    hits = int(steps["grid"].hit.sum())
    refine = int(steps["grid"].steps.sum() - steps["grid, refine_iters 0"].steps.sum())
    print(
        f"phases: the grid's regula falsi {refine} evaluations of f over {hits} hits ({refine / hits:.1f} a hit)"
    )
    _medians(traces, rounds)


def workgroups(rounds: int) -> None:
    rt = clrt.runtime(None)
    sphere, blobs = (sdfbench.load(SCENES / f"{n}.toml") for n in ("sphere", "blobs"))
    cls, used = type(rt), type(rt).packet_local_size
    print(f"work-groups (the runtime's: {rt.packet_local_size})")
    try:
        for wg in [(1, 1), (2, 1), (4, 1), (8, 1), (4, 2)]:
            cls.packet_local_size = property(lambda self, wg=wg: wg)
            print(f" {wg}")
            _medians(
                {
                    "sphere 1024^2": prepare(sphere, "sphere", size=(1024, 1024), lanes=16),
                    "sphere, one step a ray": prepare(
                        sphere, "sphere", size=(1024, 1024), lanes=16, max_steps=1
                    ),
                    "grid": prepare(blobs, "grid", size=(640, 512), **GRID),
                },
                rounds,
            )
    finally:
        cls.packet_local_size = used


def _normal_error(scene, method, kw) -> np.ndarray:
    fr = render(scene, method, size=(160, 120), **kw)
    o, d = scene.camera.with_size((160, 120)).rays()
    p = (o + fr.depth[..., None].astype(float) * d)[fr.hit]
    h = 1e-6
    g = np.stack([(scene.f(p + h * e) - scene.f(p - h * e)) / (2 * h) for e in np.eye(3)], -1)
    g /= np.linalg.norm(g, axis=-1, keepdims=True)
    return np.linalg.norm(fr.normal[fr.hit] - g, axis=-1)


def normals() -> None:
    from sdfbench.scene.nodes import Node

    print("normals: angle to numpy's float64 gradient (rad), p99 / max")
    analytic = Node.__dict__["has_gradient"]
    for name in ("blobs", "blob-field"):
        for method, kw in (("sphere", {}), ("sphere", {"lanes": 16}), ("grid", {"lanes": 16})):
            row = []
            for label in ("analytic", "central differences"):
                if (
                    label != "analytic"
                ):  # every tree without a gradient: the kernels' six evaluations
                    Node.has_gradient = property(lambda self: False)
                try:
                    err = _normal_error(sdfbench.load(SCENES / f"{name}.toml"), method, kw)
                finally:
                    Node.has_gradient = analytic
                row.append(f"{label} {np.percentile(err, 99):.2g} / {err.max():.2g}")
            print(f"  {name} {method} {kw}: " + ", ".join(row))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--only", choices=("phases", "workgroups", "normals"))
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    print(f"device: {clrt.runtime(None).name}")
    if a.only in (None, "phases"):
        phases(a.rounds)
    if a.only in (None, "workgroups"):
        workgroups(a.rounds)
    if a.only in (None, "normals"):
        normals()


if __name__ == "__main__":
    main()
