"""The tessellation trade (the method's argument that a mesh "gives only an approximation" unless
f is sampled at a huge number of points), measured: bench's `mesh` cells over marching-cubes
resolutions, each judged by Embree's hits on its mesh against the certified reference, with what
it costs; and for each tracer, the resolution at which the mesh matches its error.

Error: ``depth.p99`` of |t - t_true| over the certified pixels hit in both (scene units, since
the voxel changes with the resolution); a tracer's error is its best ``depth.p99`` among its cells
with mask mismatch <= `sweep.MASK_TARGET`.
"""

from __future__ import annotations

import numpy as np

from .. import plots
from ..methods import METHODS
from . import sweep


def _err(r: dict) -> float:
    v = r["metrics"]["depth"]["p99"]
    return float("inf") if v is None else float(v)


def trade(results: list[dict], scene: str) -> dict:
    """{"mesh": rows by resolution, "tracers": per method its best error and the mesh that
    matches it}.  Mesh rows: res, error, triangles, mesh and grid MiB, meshing + BVH ms, ray-cast
    ms and Mrays/s."""
    mesh = sorted(
        (r for r in results if r["scene"] == scene and METHODS[r["method"]].peer == "embree"),
        key=lambda r: r["params"]["res"],
    )
    rows = [
        {
            "res": r["params"]["res"],
            "error": _err(r),
            "triangles": r.get("triangles"),
            "mesh_mib": r.get("mesh_mib"),
            "grid_mib": r.get("grid_mib"),
            "meshing_bvh_ms": r["preprocess_ms"],
            "cast_ms": r["kernel_ms"],
            "mrays": r["mrays"],
        }
        for r in mesh
    ]
    tracers = []
    for method in METHODS:
        if METHODS[method].peer == "embree":
            continue
        cells = [
            r
            for r in results
            if r["scene"] == scene
            and r["method"] == method
            and r["metrics"]["mask"]["mismatch_fraction"] <= sweep.MASK_TARGET
            and np.isfinite(_err(r))
        ]
        if not cells:
            continue
        best = min(cells, key=_err)
        match = next((m for m in rows if m["error"] <= _err(best)), None)
        tracers.append(
            {
                "method": method,
                "params": best["params"],
                "error": _err(best),
                "kernel_ms": best["kernel_ms"],
                "mesh": match,
                "finest": rows[-1]["res"] if rows else None,
            }
        )
    return {"mesh": rows, "tracers": tracers}


def trade_png(t: dict, scene: str) -> bytes:
    """Mesh error against resolution (log-log), each tracer's best error as a line."""
    plt = plots.pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=100)
    rows = [r for r in t["mesh"] if np.isfinite(r["error"])]
    if rows:
        ax.plot(
            [r["res"] for r in rows],
            [r["error"] for r in rows],
            "o-",
            color="k",
            label="mesh (Embree on marching cubes)",
        )
        for r in (r for r in rows if r["triangles"]):  # results from before the counts: no label
            ax.annotate(
                f"{r['triangles'] / 1e3:.0f}k tri",
                (r["res"], r["error"]),
                fontsize=6,
                textcoords="offset points",
                xytext=(4, 4),
            )
    for i, tr in enumerate(t["tracers"]):
        ax.axhline(
            max(tr["error"], 1e-9),
            ls="--",
            lw=1,
            color=f"C{i}",
            label=f"{tr['method']} (best, {tr['kernel_ms']:.1f} ms)",
        )
    plots.log_axes(
        ax,
        "marching-cubes resolution (samples along the longest axis)",
        "depth error p99 against certified depth (scene units)",
        f"{scene}: the tessellation trade",
        xbase=2,
    )
    return plots.png(fig)
