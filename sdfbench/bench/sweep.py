"""`sdfbench bench`: the speed/accuracy trade of every method, measured side by side.

Each configuration (scene, method, params) is one *cell*: warm-up, then `repeats` timed launches;
kernel time from OpenCL profiling events (median and interquartile range), host time separately;
accuracy from the compare metrics against the scene's best reference (its golden reference at the
golden size, else a fresh mesh reference at the scene's default resolution).  Embree is timed in
the same process on the same rays for the `mesh` method, on as many threads as the process may use
cores (as the tracers' CPU device uses every core; ``embree_threads`` in every cell and in the
environment), so every speed is also a ratio against it (``vs_embree`` = Embree ray-cast ms /
this kernel's ms).

Cells are independent: `run_bench` takes any `concurrent.futures`-style executor (an object with
``submit(fn, *args)`` returning futures with ``result()``), e.g. a ``dask.distributed.Client``.  The
default runs them one after another in this process, which is what timings on one machine need.
"""

from __future__ import annotations

import csv
import datetime
import io
import itertools
import platform
import sys
import warnings

import numpy as np

from .. import plots
from ..compare.metrics import compare
from ..errors import SdfbenchWarning
from ..frame import BUDGET
from ..methods import METHODS
from ..pinhole import clip_to_bounds
from ..scene import sampling
from ..scene.model import Scene
from ..trace import runtime as clrt
from ..truth import golden
from ..truth.reference import Caster, mesh_method_frame, mesh_of
from ..versions import __version__, cpu_name, library_versions, usable_cores
from .timing import Timing, timed, wall_ms

# A method's cells: the product of each table's values (a list of tables: the union of their
# products), less the combinations a backend does not take (`methods.not_applicable`).
QUICK = {
    "sphere": {"eps": [1e-2, 1e-3, 1e-4], "lanes": [1, 16], "backend": ["opencl", "glsl"]},
    "relaxed": {
        "omega": [1.6, 1.9],
        "relax_rule": ["fixed", "planar"],
        "landing": ["off", "secant"],
    },
    "segment": {"seg_bound": ["segment", "ball"], "lanes": [16]},
    "linear": {"dt": [0.05, 0.02, 0.005], "max_steps": [4096]},
    "grid": [
        {"res": [64, 128], "iters": [20], "resumes": [0, 4], "lanes": [16]},
        {"res": [64, 128], "iters": [20], "resumes": [4], "backend": ["glsl"]},
    ],
    "mesh": {"res": [32, 64, 128]},
    "mitsuba": {
        "res": [64, 128]
    },  # the peer people pick for SDFs, on the grid tracer's resolutions
}
FULL = {
    "sphere": {
        "eps": [1e-2, 1e-3, 1e-4, 1e-5],
        "max_steps": [64, 256, 1024],
        "lanes": [1, 8, 16],
        "backend": ["opencl", "glsl"],
        "normals": ["gradient", "central"],
    },
    "relaxed": {
        "omega": [1.2, 1.4, 1.6, 1.8, 1.95],
        "relax_rule": ["fixed", "planar"],
        "landing": ["off", "secant"],
    },
    "segment": {
        "eps": [1e-2, 1e-3, 1e-4, 1e-5],
        "kappa": [1.5, 2.0, 4.0],
        "seg_bound": ["segment", "ball"],
        "lanes": [1, 16],
    },
    "linear": {"dt": [0.1, 0.05, 0.02, 0.01, 0.005, 0.002], "max_steps": [8192]},
    "grid": {
        "res": [64, 128, 256],
        "iters": [5, 10, 15, 20],
        "sampler": ["buffer", "image"],
        "correction": [0.0, 1.0],
        "resumes": [0, 4],
        "lanes": [1],
        "backend": ["opencl", "glsl"],
    },
    "mesh": {"res": [32, 64, 128, 256, 512]},  # memory permitting (bench.tessellation)
    "mitsuba": {"res": [64, 128, 256], "mitsuba_field": ["sampled", "danielsson"]},
}
ERROR_KEY = "depth_voxels.p99"  # the error axis of the frontier
MASK_TARGET = 0.01  # configurations with more mask mismatch than this are not on the frontier


def configurations(scene: Scene, quick: bool, sweep: dict | None = None) -> list[tuple[str, dict]]:
    """(method, params) of every cell for a scene: the preset, overridden by its [sweep] table;
    a sweep file (`sweep`, the same format) replaces the preset: only its methods run.  A
    backend that cannot run the scene, or whose optional part is missing (one line says so), has
    no cells; a method that needs a user's file (a raymarcher) runs with its [expect] table's."""
    from ..methods import available, not_applicable
    from ..scene.model import tracer_runs

    preset = sweep if sweep is not None else (QUICK if quick else FULL)
    out = []
    for method, grids in preset.items():
        m = METHODS[method]
        if m.peer == "mitsuba":
            from ..trace.mitsuba import available as mitsuba_here

            ok, why = mitsuba_here()
            if not ok:  # one line, the method left out: never a crash
                warnings.warn(SdfbenchWarning(why), stacklevel=2)
                continue
        for grid in grids if isinstance(grids, list) else [grids]:
            grid = {**grid, **(scene.sweep.get(method, {}) if sweep is None else {})}
            keys = list(grid)
            for vals in itertools.product(*(grid[k] for k in keys)):
                params = dict(zip(keys, vals))
                backend = params.get("backend") or next(iter(m.backends), None)
                if m.needs_on(backend) not in scene.supports or not_applicable(method, params):
                    continue  # the backend cannot run the scene, or does not take the values
                if m.backends and not available(method, backend):
                    _gl_missing(method, backend)
                    continue
                if m.peer == "embree":
                    refused = mesh_configuration_fits(scene, params["res"])
                    if refused:
                        warnings.warn(SdfbenchWarning(refused), stacklevel=2)
                        continue
                if params not in [p for mm, p in out if mm == method]:
                    out.append((method, params))
    if sweep is None:  # a user's raymarcher: as the scene's [expect] names it
        needing = [name for name, m in METHODS.items() if m.requires]
        out += [(m, given) for m, _, given in tracer_runs(scene, needing)]
    return out


def _gl_missing(method: str, backend: str) -> None:
    """One line: the backend's optional part is missing, its cells are left out."""
    from ..system import status

    st = status(METHODS[method].backend(backend).part)
    warnings.warn(SdfbenchWarning(f"the {backend} cells are left out: {st.line()}"), stacklevel=3)


MESH_BYTES_PER_SAMPLE = 8 * 3  # the float64 sample grid and marching cubes' working copies


def mesh_configuration_fits(scene, res: int) -> str | None:
    """None if the mesh at `res` fits in memory, else the refusal with the numbers."""
    grid = sampling.sampling_grid(scene.bounds, res)
    need = grid.count * MESH_BYTES_PER_SAMPLE
    avail = sampling.available_bytes()
    if need > 0.7 * avail:
        return (
            f"{scene.name}: mesh res {res} ({'x'.join(map(str, grid.shape))} samples) needs about "
            f"{need / 2**30:.2f} GiB, more than 70% of the {avail / 2**30:.2f} GiB available: left out"
        )
    return None


def environment(device=None) -> dict:
    """The machine and the devices of a run: the OpenCL device's description, and the GL one's
    (renderer, version, llvmpipe's threads) where the GLSL backend's part is here."""
    from ..system import status

    rt = clrt.runtime(device)
    st = status("gl")
    if st.present:
        from .. import gl

        gl_env = gl.info()
    else:
        gl_env = {"missing": st.line()}
    return {
        **rt.info(),
        "gl": gl_env,
        "cpu": cpu_name(),
        "embree_threads": usable_cores(),  # the threads of Embree's casts here (`Caster`)
        "platform": platform.platform(),
        "versions": library_versions(),
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "command": " ".join(["sdfbench"] + sys.argv[1:]),
    }


def measure_cell(
    scene: Scene, method: str, params: dict, size, repeats: int = 5, device=None
) -> dict:
    """One configuration: timings and metrics (JSON-able), the tracers on `device`."""
    ref, _ = golden.best_reference(scene, size)
    W, H = size
    if METHODS[method].peer == "embree":  # the mesh reference, measured as a method
        cell, frame = _measure_mesh(scene, params["res"], size, repeats)
    elif METHODS[method].peer == "mitsuba":
        from ..trace.mitsuba import render_mitsuba

        frame = render_mitsuba(scene, size=size, repeats=repeats, **params)
        t = frame.meta["timings"]
        cell = {
            "kernel_ms": t["kernel_ms"],
            "kernel_iqr_ms": t["kernel_iqr_ms"],
            "repeats": repeats,
            "host_ms": 0.0,
            "preprocess_ms": t["grid_ms"],
            "build_ms": t["first_call_ms"],
            "jit_first_ms": t["first_call_ms"],
            "jit_second_ms": t["second_call_ms"],
            "peer": frame.meta["peer"],
        }
    else:
        from ..trace import prepare

        prepare_ms, tr = timed(prepare, scene, method, size=size, device=device, **params)
        # a preparation (the grid) is timed by its own parts; otherwise the program build and upload
        pre_ms = tr.prep.get("preprocess_ms", prepare_ms)
        kernel = Timing(tr.time(repeats=repeats, warmup=1))
        host_ms, frame = timed(tr.run)
        cell = {
            "device": (frame.meta.get("device") or {}).get("device"),  # GL's renderer on GLSL
            "kernel_ms": kernel.median,
            "kernel_iqr_ms": kernel.iqr,
            "repeats": repeats,
            "host_ms": host_ms,
            "preprocess_ms": pre_ms,
            "build_ms": tr.build_ms,
        }
        for (
            name
        ) in tr.passes:  # a lit scene's shadow rays and texture, timed apart from the primary rays
            cell[f"{name}_ms"] = Timing(tr.time_pass(name, repeats=repeats)).median
    metrics = compare(frame, ref).to_dict()
    cell.update(
        {
            "scene": scene.name,
            "method": method,
            "params": params,
            "size": list(size),
            "mrays": W * H / cell["kernel_ms"] / 1e3 if cell["kernel_ms"] > 0 else None,
            "metrics": metrics,
            "budget": int(np.sum(frame.status == BUDGET)),
            "landing": frame.meta.get("landing"),  # landed hits and fallbacks (landing = "secant")
            "scene_size": float(
                np.max(scene.bounds[1] - scene.bounds[0])
            ),  # for targets relative to it
            "unsafe_bounds": scene.unsafe,
        }
    )
    return cell


def _measure_mesh(scene: Scene, res: int, size, repeats: int):
    mesh = mesh_of(scene, res)  # a cell's preprocessing time is that of the build it uses
    caster = Caster(mesh)
    rays = frame_rays(scene, size)
    cast_ms(caster, *rays)  # warm-up
    cast = Timing([cast_ms(caster, *rays) for _ in range(repeats)])
    frame = mesh_method_frame(
        scene, mesh, size, caster
    )  # judged by its own hits, not certified ones
    med = cast.median
    tm = mesh.info["timings"]
    pre = (tm["sampling_s"] + tm["marching_cubes_s"] + caster.build_s) * 1e3
    return (
        {
            "kernel_ms": med,
            "kernel_iqr_ms": cast.iqr,
            "repeats": repeats,
            "host_ms": med,
            "preprocess_ms": pre,
            "total_ms": pre + med,
            "sampling_ms": tm["sampling_s"] * 1e3,
            "marching_cubes_ms": tm["marching_cubes_s"] * 1e3,
            "triangles": int(len(mesh.faces)),
            "grid_mib": mesh.grid.count * 8 / 2**20,
            "mesh_mib": (len(mesh.vertices) * 3 * 4 + len(mesh.faces) * 3 * 4) / 2**20,
            "bvh_ms": caster.build_s * 1e3,
            "embree_threads": caster.threads,
        },
        frame,
    )


# What a cell measures of time, and the threads it was measured on (they differ run to run and
# machine to machine); everything else in a cell is a result that a run elsewhere (a cluster
# worker) must reproduce exactly.
TIMING_KEYS = frozenset(
    {
        "kernel_ms",
        "kernel_iqr_ms",
        "host_ms",
        "preprocess_ms",
        "build_ms",
        "total_ms",
        "shadow_ms",
        "texture_ms",
        "shade_ms",
        "sampling_ms",
        "marching_cubes_ms",
        "bvh_ms",
        "mrays",
        "vs_embree",
        "embree_peer",
        "embree_threads",
        "vs_mitsuba",
        "mitsuba_peer",
        "jit_first_ms",
        "jit_second_ms",
    }
)


def results_without_timings(data: dict) -> list[dict]:
    """The cells of a `run_bench` result with their `TIMING_KEYS` removed."""
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in data["results"]]


class _Serial:
    """The default executor: each cell runs in this process when its result is asked for (so
    progress can name the cell before it runs)."""

    class _Later:
        def __init__(self, fn, args, kw):
            self.call = (fn, args, kw)

        def result(self):
            fn, args, kw = self.call
            return fn(*args, **kw)

    def submit(self, fn, *args, **kw):
        return self._Later(fn, args, kw)


def load_sweep(path) -> dict:
    """A sweep file: TOML with the scene's [sweep] format, {method = {param = [values]}}; an empty
    one is bad input (it would sweep nothing)."""
    from ..errors import InputError
    from ..scene.model import _sweep
    from ..scene.schema import read_toml

    sweep = _sweep(read_toml(path, "sweep file"), str(path))
    if not sweep:
        raise InputError(
            str(path), "", "names no method: give {method = {param = [values]}} tables"
        )
    return sweep


OVERHEAD_SHARE = (
    0.10  # size="auto": launch overhead at most this share of the fastest kernel's time
)
SPEED_WIDTHS = (160, 320, 640, 1280)  # the frame widths size="auto" tries, smallest first


def speed_size(scene: Scene, device=None, repeats: int = 7) -> tuple[tuple[int, int], dict]:
    """The smallest frame (the camera's, scaled to `SPEED_WIDTHS`) at which each side's fixed cost
    is at most `OVERHEAD_SHARE` of its time, so that speeds and the ratio to Embree measure the
    tracing, not the launch: ours, the median kernel time of a 1x1 launch against the fastest
    tracer's (the 16-lane sphere tracer, or the first tracer the scene supports); Embree's, the
    median time to cast one ray against its cast of the frame (on the quick preset's finest mesh,
    its threads `Caster`'s default).  At 160x120 Embree's fixed cost (threads, the Python call) is most of its time."""
    from ..trace import prepare

    method = next(name for name in ("sphere", "grid") if METHODS[name].needs in scene.supports)
    kw = {"lanes": 16}
    over = Timing(prepare(scene, method, size=(1, 1), device=device, **kw).time(repeats, 2)).median
    caster = Caster(mesh_of(scene, max(QUICK["mesh"]["res"])))
    one = np.zeros((1, 3), np.float32), np.array([[0, 0, 1]], np.float32), np.zeros(1, np.float32)
    embree_over = Timing([cast_ms(caster, *one) for _ in range(repeats)]).median
    tried = []
    for w in SPEED_WIDTHS:
        size = golden.scaled_size(scene, w)
        k = Timing(prepare(scene, method, size=size, device=device, **kw).time(repeats)).median
        rays = frame_rays(scene, size)
        e = Timing([cast_ms(caster, *rays) for _ in range(repeats)]).median
        share = max(over / k if k > 0 else 1.0, embree_over / e if e > 0 else 1.0)
        tried.append({"size": list(size), "kernel_ms": k, "embree_ms": e, "share": share})
        if share <= OVERHEAD_SHARE or size == golden.scaled_size(scene, SPEED_WIDTHS[-1]):
            break
    return size, {
        "method": method,
        "params": kw,
        "overhead_ms": over,
        "embree_overhead_ms": embree_over,
        "tried": tried,
        "share_target": OVERHEAD_SHARE,
        "met": bool(tried[-1]["share"] <= OVERHEAD_SHARE),
    }


def frame_rays(scene: Scene, size):
    """(start, dir, far) of the camera's rays at `size`, started at the bounds, as Embree gets
    them: (W * H, 3), (W * H, 3) and (W * H,) float32."""
    o, d = scene.camera.with_size(size).rays()
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    t0, t1, ok = clip_to_bounds(scene.bounds, o, d)
    far = np.where(ok, np.maximum(t1 - t0, 0), 0).astype(np.float32)
    return (o + t0[:, None] * d).astype(np.float32), d.astype(np.float32), far


def cast_ms(caster, start, d, far) -> float:
    """Wall milliseconds of Embree casting the rays `frame_rays` gives (`Caster.cast`)."""
    return wall_ms(caster.cast, start, d, far)


def run_bench(
    scenes: list[Scene],
    *,
    quick: bool = True,
    size=None,
    repeats: int = 5,
    executor=None,
    progress: bool = True,
    sweep: dict | None = None,
    device=None,
) -> dict:
    """Every cell of the preset (or `sweep`) on every scene, through `executor` (default: one after
    another here), the tracers on `device` (default PoCL's CPU device); `size` (W, H), None (each
    scene's golden size) or "auto" (`speed_size`: launch overhead under 10%, recorded in
    ``sizes``)."""
    from ..system import first_missing

    executor = executor or _Serial()
    jobs = []
    sizes = {}
    for sc in scenes:
        if st := first_missing(sc.parts):  # its f needs a part missing here (GL for a GLSL map)
            warnings.warn(SdfbenchWarning(f"{sc.name} is left out: {st.line()}"), stacklevel=2)
            continue
        if size == "auto":
            sz, sizes[sc.name] = speed_size(sc, device)
        else:
            sz = tuple(size) if size else golden.golden_size(sc)
        for method, params in configurations(sc, quick, sweep):
            jobs.append((sc, method, params, sz))
    from ..progress import bar as progress_bar

    bar = progress_bar(len(jobs), "bench", progress)
    results = []
    futures = [
        (executor.submit(measure_cell, sc, method, p, sz, repeats, device), sc.name, method)
        for sc, method, p, sz in jobs
    ]
    for fut, name, method in futures:
        bar.set_postfix_str(f"{name} {method}")
        results.append(fut.result())
        bar.update(1)
    bar.close()
    _add_ratios(results)
    return {
        "environment": environment(device),
        "preset": "sweep file" if sweep is not None else "quick" if quick else "full",
        "results": results,
        "sizes": sizes,
        "pareto": {sc.name: pareto(results, sc.name) for sc in scenes},
        "sdfbench": __version__,
    }


def _add_ratios(results: list[dict]) -> None:
    """vs_embree: Embree's ray-cast ms (its finest mesh in the sweep, same scene and rays) / ours,
    and ``embree_threads`` the threads that Embree cell cast on (a mesh cell keeps its own; None
    where the scene has no mesh cell); vs_mitsuba: Mitsuba's ray-cast ms (its sampled grid at the
    cell's res where the cell has one, a grid tracer; else its finest) / ours."""
    for r in results:
        r.setdefault("embree_threads", None)
    for name in {r["scene"] for r in results}:
        for kind in ("embree", "mitsuba"):
            rows = [
                r
                for r in results
                if r["scene"] == name
                and METHODS[r["method"]].peer == kind
                and r["params"].get("mitsuba_field", "sampled") == "sampled"
            ]
            if not rows:
                continue
            finest = max(rows, key=lambda r: r["params"]["res"])
            by_res = {r["params"]["res"]: r for r in rows}
            for r in results:
                if r["scene"] == name:
                    peer = (
                        by_res.get(r["params"].get("res"), finest)
                        if kind == "mitsuba" and r["method"] == "grid"
                        else finest
                    )
                    r[f"vs_{kind}"] = peer["kernel_ms"] / r["kernel_ms"] if r["kernel_ms"] else None
                    r[f"{kind}_peer"] = {"res": peer["params"]["res"], "ms": peer["kernel_ms"]}
                    if kind == "embree" and r["embree_threads"] is None:
                        r["embree_threads"] = peer["embree_threads"]


def error_of(r: dict) -> float:
    v = r["metrics"]["depth_voxels"]["p99"]
    return float("inf") if v is None else v


def _ratio(v) -> str:
    """A peer ratio for the table: "-" where that peer was not measured (not 0.00)."""
    return f"{v:.2f}" if v else "-"


def _pct(v) -> str:
    return "-" if v is None else f"{v:.2%}"


def pareto(results: list[dict], scene: str) -> list[int]:
    """Indices (into results) of the non-dominated cells of a scene in (kernel_ms, error), among
    cells whose mask mismatch is at most MASK_TARGET."""
    idx = [
        i
        for i, r in enumerate(results)
        if r["scene"] == scene
        and r["metrics"]["mask"]["mismatch_fraction"] <= MASK_TARGET
        and np.isfinite(error_of(r))
    ]
    front = []
    for i in idx:
        ti, ei = results[i]["kernel_ms"], error_of(results[i])
        if not any(
            (results[j]["kernel_ms"] <= ti and error_of(results[j]) <= ei)
            and (results[j]["kernel_ms"] < ti or error_of(results[j]) < ei)
            for j in idx
        ):
            front.append(i)
    return sorted(front, key=lambda i: results[i]["kernel_ms"])


def cheapest_meeting(results: list[dict], scene: str, target: float) -> dict | None:
    ok = [
        r
        for r in results
        if r["scene"] == scene
        and error_of(r) <= target
        and r["metrics"]["mask"]["mismatch_fraction"] <= MASK_TARGET
    ]
    return min(ok, key=lambda r: r["kernel_ms"]) if ok else None


def plateau(results: list[dict], scene: str, method: str) -> float | None:
    """The error at which a method stops improving: its best error within 10% of its minimum."""
    errs = sorted(error_of(r) for r in results if r["scene"] == scene and r["method"] == method)
    errs = [e for e in errs if np.isfinite(e)]
    return errs[0] if errs else None


def params_text(p: dict) -> str:
    return " ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in p.items())


def format_results(data: dict) -> str:
    lines = []
    res = data["results"]
    env = data["environment"]
    threads = env.get("embree_threads")  # results written before it was recorded have none
    lines.append(
        f"device: {env['device']} ({env['driver']}); cpu: {env['cpu']}"
        + (f"; Embree on {threads} threads" if threads else "")
        + f"; preset {data['preset']}"
    )
    for scene, front in data["pareto"].items():
        lines.append("")
        lines.append(f"== {scene}  (error = depth p99 in reference voxels; * = Pareto frontier)")
        lines.append(
            f"{'method':8} {'params':40} {'kernel ms':>10} {'iqr':>7} {'pre ms':>8} {'Mrays/s':>8} "
            f"{'vs Embree':>9} {'vs Mitsuba':>10} {'error':>7} {'mask':>7} {'thru':>7} {'stalled':>7} {'steps':>6} {'p99':>5} {'budget':>6}"
        )
        for i, r in enumerate(res):
            if r["scene"] != scene:
                continue
            metrics = r["metrics"]
            lines.append(
                f"{r['method']:8} {params_text(r['params'])[:40]:40} {r['kernel_ms']:10.2f} {r['kernel_iqr_ms']:7.2f} "
                f"{r['preprocess_ms']:8.0f} {r['mrays'] or 0:8.2f} {_ratio(r.get('vs_embree')):>9} {_ratio(r.get('vs_mitsuba')):>10} "
                f"{error_of(r):7.3f} {metrics['mask']['mismatch_fraction']:7.2%} {_pct(metrics['stepped_through']):>7} {_pct(metrics['stalled']):>7} "
                f"{(metrics['steps']['mean'] or 0):6.1f} {(metrics['steps']['p99'] or 0):5.0f} {r['budget']:6d}"
                + (" *" if i in front else "")
            )
        for target in (1.0, 0.1):
            c = cheapest_meeting(res, scene, target)
            lines.append(
                f"cheapest with error <= {target:g} voxel: "
                + (
                    f"{c['method']} {params_text(c['params'])} at {c['kernel_ms']:.2f} ms"
                    if c
                    else "none"
                )
            )
        lines.append(
            "error where each method stops improving: "
            + ", ".join(
                f"{method} {plateau(res, scene, method):.3g}"
                for method in sorted({r["method"] for r in res if r["scene"] == scene})
                if plateau(res, scene, method) is not None
            )
        )
    return "\n".join(lines)


def to_csv(data: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(
        [
            "scene",
            "method",
            "params",
            "kernel_ms",
            "kernel_iqr_ms",
            "repeats",
            "host_ms",
            "preprocess_ms",
            "mrays",
            "vs_embree",
            "vs_mitsuba",
            "depth_voxels_p99",
            "depth_p99",
            "normal_p99_deg",
            "mismatch_fraction",
            "stepped_through",
            "stalled",
            "steps_mean",
            "steps_p99",
            "steps_max",
            "budget",
        ]
    )
    for r in data["results"]:
        metrics = r["metrics"]
        w.writerow(
            [
                r["scene"],
                r["method"],
                params_text(r["params"]),
                r["kernel_ms"],
                r["kernel_iqr_ms"],
                r["repeats"],
                r["host_ms"],
                r["preprocess_ms"],
                r["mrays"],
                r.get("vs_embree"),
                r.get("vs_mitsuba"),
                metrics["depth_voxels"]["p99"],
                metrics["depth"]["p99"],
                metrics["normal_deg"]["p99"],
                metrics["mask"]["mismatch_fraction"],
                metrics["stepped_through"],
                metrics["stalled"],
                metrics["steps"]["mean"],
                metrics["steps"]["p99"],
                metrics["steps"]["max"],
                r["budget"],
            ]
        )
    return buf.getvalue()


def pareto_png(data: dict, scene: str) -> bytes:
    """Error against kernel time, log-log, one series per method, frontier marked."""
    plt = plots.pyplot()
    res = data["results"]
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=100)
    for method in METHODS:
        rs = [
            r
            for r in res
            if r["scene"] == scene and r["method"] == method and np.isfinite(error_of(r))
        ]
        if rs:
            ax.scatter(
                [r["kernel_ms"] for r in rs],
                [max(error_of(r), 1e-5) for r in rs],
                label=method,
                s=22,
            )
    front = [res[i] for i in data["pareto"].get(scene, [])]
    if front:
        ax.plot(
            [r["kernel_ms"] for r in front],
            [max(error_of(r), 1e-5) for r in front],
            "k--",
            lw=1,
            label="Pareto frontier",
        )
    plots.log_axes(
        ax,
        "kernel ms per frame (Embree: ray cast ms)",
        "depth error p99 (reference voxels)",
        f"{scene}: speed / accuracy",
    )
    return plots.png(fig)


def check_results(data: dict) -> None:
    """Raise (KeyError, TypeError, ValueError) unless `data` is a complete `run_bench` result:
    what the formatter, the frontier plots and `baseline_diff` read."""
    res = data["results"]
    if not isinstance(res, list) or not res:
        raise ValueError("no results")
    if not isinstance(data["pareto"], dict):
        raise TypeError("pareto is not a table")
    for i, r in enumerate(res):  # what the page links and looks up, beyond what the formatter reads
        if r["method"] not in METHODS:
            raise ValueError(
                f"results[{i}].method {r['method']!r} is not a method ({', '.join(METHODS)})"
            )
        v = r["size"]
        if not (isinstance(v, list) and len(v) == 2 and all(type(n) is int and n > 0 for n in v)):
            raise TypeError(f"results[{i}].size is not [W, H] in pixels: {v!r}")
        v = r.get("scene_size", 1.0)
        if type(v) not in (int, float) or not 0 < v < float("inf"):
            raise TypeError(f"results[{i}].scene_size is not a length in scene units: {v!r}")
    for scene, front in data["pareto"].items():
        if not isinstance(front, list) or any(
            type(j) is not int or not 0 <= j < len(res) or res[j]["scene"] != scene for j in front
        ):
            raise ValueError(
                f"pareto[{scene!r}] is not a list of indices into results of that scene"
            )
    if not isinstance(data.get("sizes", {}), dict):
        raise TypeError("sizes is not a table")
    format_results(data)
    baseline_diff(data, data)


def baseline_diff(new: dict, old: dict, *, rel: float = 0.10) -> list[str]:
    """What changed beyond the noise: kernel time by more than max(rel, 3 IQR) and accuracy by more
    than 20% of depth error or 0.1% of mask mismatch, matching cells by (scene, method, params)."""
    key = lambda r: (r["scene"], r["method"], params_text(r["params"]))
    olds = {key(r): r for r in old.get("results", [])}
    out = []
    for r in new["results"]:
        o = olds.get(key(r))
        if o is None:
            continue
        a, b = o["kernel_ms"], r["kernel_ms"]
        noise = max(rel * a, 3 * max(r.get("kernel_iqr_ms", 0), o.get("kernel_iqr_ms", 0)))
        if abs(b - a) > noise:
            out.append(
                f"{key(r)[0]} {key(r)[1]} {key(r)[2]}: kernel {a:.2f} -> {b:.2f} ms "
                f"({'slower' if b > a else 'faster'}, {b / a:.2f}x; noise {noise:.2f} ms)"
            )
        ea, eb = error_of(o), error_of(r)
        if (
            np.isfinite(ea)
            and np.isfinite(eb)
            and abs(eb - ea) > 0.2 * max(ea, 1e-6)
            and abs(eb - ea) > 1e-3
        ):
            out.append(f"{key(r)[0]} {key(r)[1]} {key(r)[2]}: error {ea:.4g} -> {eb:.4g} voxels")
        ma, mb = (
            o["metrics"]["mask"]["mismatch_fraction"],
            r["metrics"]["mask"]["mismatch_fraction"],
        )
        if abs(mb - ma) > 1e-3:
            out.append(f"{key(r)[0]} {key(r)[1]} {key(r)[2]}: mask mismatch {ma:.3%} -> {mb:.3%}")
    return out
