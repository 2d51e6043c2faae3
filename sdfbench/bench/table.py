"""The method's Table 1 (frame rate against grid resolution x iteration count) with measured
accuracy beside every speed (`sdfbench table`)."""

from __future__ import annotations

import time

import numpy as np

from .. import plots
from ..compare.metrics import compare
from ..scene.model import Scene
from ..trace import prepare
from ..trace.distance import distance_grid
from ..truth.golden import best_reference, golden_res

# The method's published Table 1: G. Liktor, "Ray Tracing Implicit Surfaces on the GPU", Computer
# Graphics & Geometry 10(3), 2008 (fps at 1280x1024 on a GeForce 8600GTS, its blob object); None:
# not given.
PAPER = 'G. Liktor, "Ray Tracing Implicit Surfaces on the GPU", Computer Graphics & Geometry 10(3), 2008'
PUBLISHED_DEVICE = "GeForce 8600GTS"
PUBLISHED_FPS = {
    (64, 5): 146,
    (64, 10): 91,
    (64, 15): 62,
    (64, 20): 42,
    (128, 5): 147,
    (128, 10): 83,
    (128, 15): 42,
    (128, 20): 27,
    (256, 5): 40,
    (256, 10): 6.5,
    (256, 15): 2.5,
    (256, 20): None,
}

# A cell is "adequate" when every one of these holds (override with --adequate KEY=V,...):
# depth within one reference voxel on 99% of pixels, at most 1% of pixels with a wrong hit mask,
# at most 1% of the reference's hits stepped through.
ADEQUATE = {"depth_voxels.p99": 1.0, "mask.mismatch_fraction": 0.01, "stepped_through": 0.01}


def run_table(
    scene: Scene,
    res_list=(64, 128, 256),
    iters_list=(5, 10, 15, 20),
    size=(1280, 1024),
    *,
    cube: bool = False,
    repeats: int = 5,
    adequate: dict | None = None,
    device=None,
    progress: bool = True,
    lanes: int = 16,
    resumes: int = 0,
    accuracy_size=None,
) -> dict:
    """Each cell timed at `size` and judged at `accuracy_size` (default: `size` itself, the timed
    frame) with the same camera, grid and method, against a certified reference
    (`golden.best_reference`: the golden at the scene's camera size; any other size is certified
    once, which takes minutes at 1280x1024, and cached)."""
    adequate = {**ADEQUATE, **(adequate or {})}
    acc_size = tuple(accuracy_size) if accuracy_size else tuple(size)
    t = time.perf_counter()
    ref, ref_kind = best_reference(
        scene, acc_size
    )  # the golden at its size; else built once and cached
    ref_s = time.perf_counter() - t
    cells, glsl_cells = [], []
    from ..progress import bar as progress_bar

    glsl, glsl_note = _glsl_here()
    bar = progress_bar(
        len(res_list) * len(iters_list) * (2 if glsl else 1), f"table {scene.name}", progress
    )
    for res in res_list:
        bar.set_postfix_str(f"res {res}")
        g = distance_grid(scene, res, cube=cube, device=device)
        for iters in iters_list:
            kw = dict(device=device, grid=g, res=res, iters=iters, lanes=lanes, resumes=resumes)
            cell, tr = _cell(scene, size, acc_size, ref, adequate, repeats, **kw)
            cells.append(cell)
            bar.update(1)
            if glsl:  # the same grid on the GLSL backend, read through the texture unit
                kw = dict(device=device, grid=g, res=res, iters=iters, resumes=resumes, **GLSL)
                cell, glsl_tr = _cell(scene, size, acc_size, ref, adequate, repeats, **kw)
                glsl_cells.append(cell)
                bar.update(1)
    bar.close()
    mitsuba, mitsuba_note = table_mitsuba(scene, res_list, size, acc_size, ref, repeats, adequate)
    import datetime

    return {
        "scene": scene.name,
        "size": list(size),
        "accuracy_size": list(acc_size),
        "device": tr.rt.name,
        "cube": cube,
        "lanes": lanes,
        "measured": datetime.datetime.now().isoformat(timespec="seconds"),
        "resumes": resumes,
        "reference": {
            "method": "mesh",
            "res": golden_res(scene),
            "voxel": ref.meta["voxel"],
            "kind": ref_kind,
            "build_s": ref_s,
        },
        "adequate_when": adequate,
        "repeats": repeats,
        "cells": cells,
        "glsl_cells": glsl_cells,
        "glsl_device": glsl_tr.worker.info["renderer"] if glsl_cells else None,
        "glsl_note": glsl_note,
        "mitsuba": mitsuba,
        "mitsuba_note": mitsuba_note,
    }


# The GLSL rows: the grid in a 3D texture read by the texture unit's trilinear filter, as the
# method ran it (one ray an invocation: no lanes)
GLSL = {"backend": "glsl", "sampler": "image"}


def _glsl_here() -> tuple[bool, str]:
    """(whether the GLSL rows run here, the line that says why not)."""
    from ..system import status

    st = status("gl")
    return st.present, "" if st.present else f"no GLSL rows: {st.line()}"


def _cell(scene: Scene, size, acc_size, ref, adequate: dict, repeats: int, **kw):
    """One cell of Table 1: the grid tracer with `kw` (device, grid, res, iters, lanes,
    resumes) timed at `size`, judged at `acc_size` against `ref`; (the cell, its tracer)."""
    tr = prepare(scene, "grid", size=size, **kw)
    times = tr.time(repeats=repeats, warmup=1)
    q1, ms, q3 = (float(v) for v in np.percentile(times, [25, 50, 75]))
    same = acc_size == tuple(size)
    fr = tr.read() if same else prepare(scene, "grid", size=acc_size, **kw).run()
    metrics = compare(fr, ref)
    W, H = size
    g, res, iters = kw["grid"], kw["res"], kw["iters"]
    pre = g.meta["timings"]
    cell = {
        "res": res,
        "iters": iters,
        "grid_shape": list(g.distance.shape),
        "preprocess_ms": tr.prep["preprocess_ms"],
        "sampling_ms": pre["sampling_s"] * 1e3,
        "transform_ms": pre["transform_s"] * 1e3,
        "grid_build_ms": pre.get("build_s", 0.0) * 1e3,
        "tracer_build_ms": tr.build_ms,
        "upload_ms": tr.prep["upload_ms"],
        "ms": ms,
        "ms_iqr": q3 - q1,
        "ms_min": float(min(times)),
        "ms_max": float(max(times)),
        "fps": 1e3 / ms,
        "mrays": W * H / ms / 1e3,
        "depth_p50": metrics.get("depth.p50"),
        "depth_p99": metrics.get("depth.p99"),
        "depth_p99_voxels": metrics.get("depth_voxels.p99"),
        "normal_p99_deg": metrics.get("normal_deg.p99"),
        "false_hit": metrics.get("mask.false_hit"),
        "false_miss": metrics.get("mask.false_miss"),
        "mismatch": metrics.get("mask.mismatch_fraction"),
        "stepped_through": metrics.get("stepped_through"),
        "status": fr.status_counts(),
        "steps_mean": metrics.get("steps.mean"),
        "published_fps": PUBLISHED_FPS.get((res, iters)),
    }
    cell["adequate"] = all(
        metrics.get(k) is not None and metrics.get(k) <= v for k, v in adequate.items()
    )
    return cell, tr


def table_mitsuba(
    scene, res_list, size, acc_size, ref, repeats: int, adequate: dict
) -> tuple[list, str]:
    """The Mitsuba peer beside Table 1: one cell per resolution (it has no iteration axis), its
    sdfgrid over the scene's sampled f at that res, timed at `size` and judged at `acc_size`
    against the same certified reference; ([], why) where Mitsuba cannot run here."""
    from ..trace.mitsuba import available, render_mitsuba

    ok, why = available()
    if not ok:
        return [], why
    out = []
    for res in res_list:
        fr = render_mitsuba(scene, size=size, res=res, repeats=repeats)
        t = fr.meta["timings"]
        judged = (
            fr
            if tuple(acc_size) == tuple(size)
            else render_mitsuba(scene, size=acc_size, res=res, repeats=1)
        )
        m = compare(judged, ref)
        W, H = size
        cell = {
            "res": res,
            "ms": t["kernel_ms"],
            "ms_iqr": t["kernel_iqr_ms"],
            "fps": 1e3 / t["kernel_ms"],
            "mrays": W * H / t["kernel_ms"] / 1e3,
            "first_call_ms": t["first_call_ms"],
            "grid_ms": t["grid_ms"],
            "depth_p99_voxels": m.get("depth_voxels.p99"),
            "depth_p99": m.get("depth.p99"),
            "normal_p99_deg": m.get("normal_deg.p99"),
            "mismatch": m.get("mask.mismatch_fraction"),
            "stepped_through": m.get("stepped_through"),
        }
        cell["adequate"] = all(
            m.get(k) is not None and m.get(k) <= v
            for k, v in adequate.items()
            if k != "stepped_through"
        )  # a foreign frame: no t_end, stepped-through unknown
        out.append(cell)
    return out, fr.meta["peer"]["about"]


def format_table(result: dict) -> str:
    """Rows: resolution; columns: iterations; each cell fps (published) / depth p99 / adequate."""
    iters = sorted({c["iters"] for c in result["cells"]})
    res = sorted({c["res"] for c in result["cells"]})
    by = {(c["res"], c["iters"]): c for c in result["cells"]}
    W, H = result["size"]
    resumed = (
        f", grazing rays resumed up to {result['resumes']} times" if result.get("resumes") else ""
    )
    acc = result.get("accuracy_size")
    judged = f" (accuracy judged at {acc[0]}x{acc[1]})" if acc and list(acc) != [W, H] else ""
    lines = [
        f"Table 1 of {PAPER}, reproduced: {result['scene']} at {W}x{H}{judged} on {result['device']}{resumed}",
        f"(fps = 1000 / median kernel ms of {result['repeats']} frames; published fps on a {PUBLISHED_DEVICE} at "
        "1280x1024 in brackets; "
        "depth p99 in reference voxels; * = adequate: "
        + ", ".join(f"{k} <= {v:g}" for k, v in result["adequate_when"].items())
        + ")",
        "",
    ]
    head = f"{'res':>5} | " + " | ".join(f"{f'{k} iterations':^30}" for k in iters)
    lines += [head, "-" * len(head)]
    for r in res:
        cells = []
        for k in iters:
            c = by[(r, k)]
            pub = "-" if c["published_fps"] is None else f"{c['published_fps']:g}"
            dv = "-" if c["depth_p99_voxels"] is None else f"{c['depth_p99_voxels']:.2f}"
            cells.append(
                f"{c['fps']:6.1f} ({pub:>4}) {dv:>5}v {c['mismatch']:6.2%}{'*' if c['adequate'] else ' '}"
            )
        lines.append(f"{r:>5} | " + " | ".join(f"{s:^30}" for s in cells))
    if result.get("mitsuba"):
        lines.append("")
        lines.append(
            f"beside it, the Mitsuba 3 peer (sdfgrid over the sampled f, no iteration axis; {result.get('mitsuba_note')}):"
        )
        for c in result["mitsuba"]:
            dv = "-" if c["depth_p99_voxels"] is None else f"{c['depth_p99_voxels']:.2f}"
            lines.append(
                f"{c['res']:>5} | {c['fps']:6.1f} fps {dv:>5}v {c['mismatch']:6.2%}{'*' if c['adequate'] else ' '}"
                f"  (first call {c['first_call_ms']:.0f} ms: the JIT)"
            )
    elif result.get("mitsuba_note"):
        lines += ["", result["mitsuba_note"]]
    glsl = {(c["res"], c["iters"]): c for c in result.get("glsl_cells") or []}
    if glsl:
        lines += [
            "",
            f"the same on the GLSL backend ({result['glsl_device']}; the grid in a 3D "
            "texture, GL_LINEAR):",
        ]
        for r in res:
            cells = []
            for k in iters:
                c = glsl[(r, k)]
                dv = "-" if c["depth_p99_voxels"] is None else f"{c['depth_p99_voxels']:.2f}"
                cells.append(
                    f"{c['fps']:6.1f}        {dv:>5}v {c['mismatch']:6.2%}"
                    f"{'*' if c['adequate'] else ' '}"
                )
            lines.append(f"{r:>5} | " + " | ".join(f"{s:^30}" for s in cells))
    elif result.get("glsl_note"):
        lines += ["", result["glsl_note"]]
    lines.append("")
    lines.append(
        "cell: fps (published) depth-p99 mask-mismatch; preprocessing per resolution (sampling + "
        "transform + upload; OpenCL builds apart): "
        + ", ".join(
            f"{c['res']}: {c['preprocess_ms']:.0f} ms"
            + (f" (+ build {c['grid_build_ms']:.0f})" if c.get("grid_build_ms", 0) >= 1 else "")
            for c in result["cells"]
            if c["iters"] == iters[0]
        )
    )
    return "\n".join(lines)


def plot_table(result: dict) -> bytes:
    """PNG: depth error p99 (voxels) and mask mismatch against kernel ms (median, the bar its
    interquartile range), one series per resolution, labelled by iterations."""
    plt = plots.pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), dpi=100, gridspec_kw={"wspace": 0.35})
    for ax, key, label, floor in (
        (axes[0], "depth_p99_voxels", "depth error p99 (reference voxels)", 1e-4),
        (axes[1], "mismatch", "mask mismatch (fraction of pixels)", 1e-5),
    ):
        series = [(result["cells"], "", "o-"), (result.get("glsl_cells") or [], " GLSL", "s--")]
        every = [
            max(c[key] if c[key] is not None else np.nan, floor) for s, _, _ in series for c in s
        ]
        for cells, suffix, fmt in series:
            for r in sorted({c["res"] for c in cells}):
                cs = [c for c in cells if c["res"] == r]
                ys = [max(c[key] if c[key] is not None else np.nan, floor) for c in cs]
                ax.errorbar(
                    [c["ms"] for c in cs],
                    ys,
                    xerr=[c.get("ms_iqr", 0) / 2 for c in cs],
                    fmt=fmt,
                    label=f"res {r}{suffix}",
                    capsize=2,
                )
                for c, y in zip(cs, ys):
                    ax.annotate(
                        str(c["iters"]),
                        (c["ms"], y),
                        fontsize=7,
                        xytext=(3, 3),
                        textcoords="offset points",
                    )
        ax.set_xlabel("kernel ms per frame")
        ax.set_ylabel(label)
        if np.nanmax(every) > 10 * np.nanmin(
            every
        ):  # a log axis only where the values span a decade
            ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    W, H = result["size"]
    fig.suptitle(
        f"{result['scene']} at {W}x{H}: error and mask against time (labels: iterations)",
        fontsize=9,
    )
    return plots.png(fig)
