"""`sdfbench report`: one self-contained HTML report (index.html plus its images beside it)."""

from __future__ import annotations

import base64
import contextlib
import datetime
import hashlib
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from .. import cache, fileio, paths, plots, system
from ..bench import stress, tessellation
from ..bench import sweep as bench
from ..bench.table import (
    PAPER,
    PUBLISHED_DEVICE,
    PUBLISHED_FPS,
    format_table,
    plot_table,
    run_table,
)
from ..compare.metrics import compare, pixel_errors
from ..compare.testing import check_bounds
from ..errors import InputError, SdfbenchWarning
from ..frame import STATUS_NAMES
from ..methods import METHODS, TRACERS, label
from ..progress import bar as progress_bar
from ..scene import params as P
from ..scene.model import Scene, expectation, not_run, tracer_runs
from ..trace import runtime as clrt
from ..truth import golden
from ..versions import __version__, code_hash, cpu_name, library_versions, source_revision
from . import images
from .verdict import matrix_png, verdict

# Table 1 as the method measured it: its resolutions and iterations at 1280x1024, its accuracy
# judged at the blobs' camera size, where the golden reference is shipped (`sdfbench table` judges
# at 1280x1024: a reference of 1.3 million rays certified once, which takes minutes, then cached)
QUICK_TABLE = {"res": (64, 128, 256), "iters": (5, 10, 15, 20), "size": (1280, 1024), "repeats": 5}
# The speed/accuracy section of a report on the bundled scenes: three that span the methods' range
# (an exact primitive, blobs, long grazing planes); a report on scenes the user names covers them all.
BENCH_SCENES = ("sphere", "blobs", "flat-faces")
DEPTH_ERR_VMAX_VOXELS = 1.0


class _Images:
    """Writes PNGs into the report's img/ folder and hands back their relative paths; an image
    whose bytes were already written (a textured scene's depth is its plain twin's) is written
    once and shared."""

    def __init__(self, folder: Path):
        self.folder = folder
        self._paths: dict[str, str] = {}  # SHA-256 of the bytes -> their path

    def put(self, name: str, png: bytes) -> str:
        h = hashlib.sha256(png).hexdigest()
        if h not in self._paths:
            fileio.write_bytes(self.folder / "img" / name, png)
            self._paths[h] = f"img/{name}"
        return self._paths[h]


class _Recorder:
    """An `_Images` stand-in that keeps the PNGs (name -> bytes) instead of writing them, so that
    what a section made can be cached and written into any report (`_cached_images`)."""

    def __init__(self):
        self.images: dict[str, bytes] = {}

    def put(self, name: str, png: bytes) -> str:
        self.images[name] = png
        return f"img/{name}"


def _cached_images(k: str, img: _Images, make):
    """``make(recorder)``'s value with the images it put, cached under key `k` (JSON, the PNGs in
    base64) and written through `img`; the value's image paths are the ones `img` gave (a shared
    image's path is the first writer's)."""

    def record():
        rec = _Recorder()
        value = make(rec)
        return {
            "value": value,
            "images": {n: base64.b64encode(b).decode("ascii") for n, b in rec.images.items()},
        }

    def pngs(entry) -> dict:  # raises on an entry of another shape (binascii.Error is a ValueError)
        if not isinstance(entry, dict) or "value" not in entry:
            raise TypeError("not a cached section")
        return {n: base64.b64decode(b, validate=True) for n, b in entry["images"].items()}

    entry = cache.data(k, record, pngs)
    moved = {f"img/{n}": img.put(n, png) for n, png in pngs(entry).items()}
    moved = {a: b for a, b in moved.items() if a != b}
    return _repath(entry["value"], moved) if moved else entry["value"]


def _repath(v, moved: dict):
    """`v` with every string that is a key of `moved` replaced by its value (nested dicts, lists)."""
    if isinstance(v, dict):
        return {k: _repath(x, moved) for k, x in v.items()}
    if isinstance(v, list):
        return [_repath(x, moved) for x in v]
    return moved.get(v, v) if isinstance(v, str) else v


def _drawn(name: str, data, draw) -> bytes:
    """The PNG ``draw()`` makes of the JSON-able `data` (a plot named `name`), drawn once per data
    and code (`versions.code_hash`) and kept in the result cache."""
    k = cache.key(
        "plot",
        name=name,
        data=hashlib.sha256(fileio.dumps(data).encode()).hexdigest(),
        code=code_hash(),
    )
    return base64.b64decode(
        cache.data(
            k,
            lambda: base64.b64encode(draw()).decode("ascii"),
            lambda v: base64.b64decode(v, validate=True),
        )
    )


def _plot(img: _Images, name: str, data, draw) -> str:
    """The report path of plot `name` (`_drawn`), written through `img`."""
    return img.put(name, _drawn(name, data, draw))


def _frame_key(scene: Scene, method: str, given: dict, size, device) -> tuple[str, dict]:
    """(cache key, resolved parameters) of the report's frame of `scene` by `method` with the
    parameters `given` (`tracer_runs`): keyed by the device that traces it (the GL renderer on the
    GLSL backend) and by the content of a user's file it reads."""
    p = P.resolve(method, scene.render, given)
    return cache.key(
        "frame",
        [scene],
        method=method,
        params=p,
        size=list(size),
        device=device_name(p, device),
        files=user_files(p),
    ), p


def device_name(p: dict, device) -> str:
    """The device a frame of parameters `p` is traced on: the OpenCL one, or on the GLSL
    backend (and a user's raymarcher) the GL renderer."""
    if p.get("backend") == "glsl" or p.get("shader"):
        from .. import gl

        return "GL / " + gl.info()["renderer"]
    return clrt.runtime(device).name


def user_files(p: dict) -> dict:
    """A user's raymarcher named by `p` (``shader``): its content's hash (a cache key changes
    when the file does)."""
    if not p.get("shader"):
        return {}
    import hashlib
    from pathlib import Path

    try:
        return {"shader": hashlib.sha256(Path(p["shader"]).read_bytes()).hexdigest()}
    except OSError:
        return {"shader": None}  # the render refuses it, naming the file


def _frame_for(scene: Scene, method: str, given: dict, size, device):
    k, p = _frame_key(scene, method, given, size, device)
    from ..trace import render

    return cache.frame(k, lambda: render(scene, method, size=size, device=device, **given)), p


def _short(c) -> str:
    v = "-" if c.value is None else f"{c.value:.3g}"
    mark = {"pass": "ok", "fail": "FAIL", "cannot judge": "cannot judge", "no data": "no data"}[
        c.outcome
    ]
    return f"{c.key} {v} <= {c.bound:.3g}: {mark}" + (" (slack)" if c.slack else "")


def _range(a):
    a = a[np.isfinite(a)]
    return (float(a.min()), float(a.max())) if a.size else (0.0, 1.0)


REPORT_WIDTH = 320  # frames in the report are this wide (or the camera's width, if smaller)


def scene_methods(scene: Scene) -> list[tuple[str, str | None, dict]]:
    """(method, backend, given parameters) of the tracers a scene's section shows: each backend
    that runs the scene (`sdfbench.scene.model.tracer_runs`)."""
    return tracer_runs(scene)


def scene_section(scene: Scene, img: _Images, device, width: int = REPORT_WIDTH) -> dict:
    """The template's data of one scene's section, its images written through `img`.

    Cached as a whole: it is a function of its reference (the golden's SHA-256, or the fresh
    reference's cache entry), its frames' cache entries, the scene's bounds and the code, so a
    re-run with the same inputs encodes no image and computes no metric again."""
    size = golden.scaled_size(scene, width)
    ref, ref_kind = golden.best_reference(scene, size)
    k = cache.key(
        "section",
        [scene],
        size=list(size),
        width=width,
        expect=scene.expect,
        code=code_hash(),
        shown=[scene.description, scene.path],  # shown in the section, not in the scene hash
        reference=ref.meta.get("golden_sha256") or ref.meta.get("cache_entry"),
        frames=[_frame_key(scene, m, g, size, device)[0] for m, _, g in scene_methods(scene)],
    )
    return _cached_images(
        k, img, lambda rec: _make_section(scene, rec, device, size, ref, ref_kind)
    )


def _make_section(scene: Scene, img, device, size, ref, ref_kind) -> dict:
    """`scene_section`'s data, made: the reference's images, then a row per method."""
    h = ref.meta["voxel"]
    name = fileio.unique_name(scene.name)
    depth_range = _range(np.where(ref.hit, ref.depth, np.nan))
    smax = 1
    frames = {}
    for method, backend, given in scene_methods(scene):
        frames[method, backend] = _frame_for(scene, method, given, size, device)
        smax = max(smax, int(frames[method, backend][0].steps.max()))
    ref_imgs = _reference_images(img, name, ref, depth_range)
    rows = [
        _method_row(scene, img, name, method, backend, fr, p, ref, depth_range)
        for (method, backend), (fr, p) in frames.items()
    ]
    judged = {r["method"]: judgement(r["checks"]) for r in rows}
    for method in scene.expect:  # a backend that cannot run the scene says so in the matrix
        for b in METHODS[method].backends:
            why = not_run(scene, method, b)
            if why:
                judged.setdefault(
                    label(method, b),
                    {"outcome": "not run", "label": "not run", "worst": why, "line": why},
                )
    return {
        "name": scene.name,
        "anchor": name,
        "description": scene.description,
        "path": scene.path,
        "judged": judged,
        "unsafe": scene.unsafe,
        "size": list(size),
        "voxel": h,
        "ref_kind": ref_kind,
        "ref_res": ref.meta.get("params", {}).get("res"),
        "depth_range": list(depth_range),
        "steps_max": smax,
        "certificate": ref.meta.get("certificate", {}),
        "mesh": ref.meta.get("mesh", {}),
        "truth": ref.meta.get("truth"),
        "mesh_measures": ref.meta.get("mesh_measures", {}),
        "ref_img": ref_imgs,
        "rows": rows,
        "lit": "color" in ref.extra,
        "shading_err_vmax": SHADING_ERR_VMAX,
        "uv_err_vmax": UV_ERR_VMAX_TEXELS,
    }


def _reference_images(img, name: str, ref, depth_range) -> dict:
    """The reference's depth and normal images, and its colour and particle-flow fallbacks
    where it has them; their report paths."""
    out = {
        "depth": img.put(
            f"{name}.ref.depth.png",
            images.colormap_png(np.where(ref.hit, ref.depth, np.nan), "viridis_r", *depth_range),
        ),
        "normal": img.put(
            f"{name}.ref.normal.png", images.rgb_png(images.normal_rgb(ref), lossy=True)
        ),
    }
    if "color" in ref.extra:  # a lit scene: its shaded reference (sRGB-encoded for the page)
        out["color"] = img.put(
            f"{name}.ref.color.png", images.rgb_png(images.srgb8(ref.extra["color"]), lossy=True)
        )
    if "uv_fallback" in ref.extra:  # where the reference's exact particle flow fell back
        out["uv_fallback"] = img.put(
            f"{name}.ref.uvfb.png", images.rgb_png(images.fallback_rgb(ref))
        )
    return out


def _method_row(
    scene: Scene, img, name: str, method: str, backend, fr, p: dict, ref, depth_range
) -> dict:
    """A method's row of a scene's section: its frame `fr` (parameters `p`, on `backend`) against
    `ref`, its checks against the scene's [expect] bounds (`expectation`), its images."""
    met = compare(fr, ref)
    exp = expectation(scene, method, backend)
    checks = check_bounds(met, exp["bounds"]) if exp else []
    known = exp["known_limit"] if exp else None
    column = label(method, backend)
    traced = fr.steps[fr.steps > 0]
    srange = (int(traced.min()), int(traced.max())) if traced.size else (1, 1)
    return {
        "method": column,
        "backend": backend,
        "device": fr.meta.get("device", {}).get("device"),
        "not_judged": [
            f"{k}: not judged: {why}" for k, why in (exp or {}).get("not_judged", {}).items()
        ],
        "params": bench.params_text(
            {k: v for k, v in p.items() if k != "backend" and v != P.PARAMS[k].default}
        )
        or "defaults",
        "metrics": met.to_dict(),
        "kernel_ms": fr.meta.get("timings", {}).get("kernel_ms"),
        "checks": [
            {
                "line": c.line(),
                "short": _short(c),
                "slack": c.slack,
                # a failure the scene declares (its [expect.M] known_limit) is the method's
                # known limit, shown apart from a regression
                "outcome": "known limit" if c.outcome == "fail" and known else c.outcome,
            }
            for c in checks
        ],
        "known_limit": known,
        "steps_range": list(srange),
        "img": _frame_images(img, name, fileio.unique_name(column), fr, ref, srange, depth_range),
        "timings": fr.meta.get("timings", {}),
    }


def _frame_images(img, name: str, method: str, fr, ref, srange, depth_range) -> dict:
    """A method's images: depth, normals, steps (on its own scale: a shared one hid a 14-33 range
    under 512), depth and normal error against `ref`, the mask, and a lit frame's shading."""
    err, ang = pixel_errors(fr, ref)
    err = err / ref.meta["voxel"]  # voxels
    stem = f"{name}.{method}"
    return {
        "depth": img.put(
            f"{stem}.depth.png",
            images.colormap_png(np.where(fr.hit, fr.depth, np.nan), "viridis_r", *depth_range),
        ),
        "normal": img.put(f"{stem}.normal.png", images.rgb_png(images.normal_rgb(fr), lossy=True)),
        "steps": img.put(
            f"{stem}.steps.png",
            images.colormap_png(
                np.where(fr.steps > 0, fr.steps, np.nan),
                "magma",
                srange[0],
                max(srange[1], srange[0] + 1),
                log=True,
            ),
        ),
        "depth_err": img.put(
            f"{stem}.derr.png", images.colormap_png(err, "inferno", 0, DEPTH_ERR_VMAX_VOXELS)
        ),
        "normal_err": img.put(f"{stem}.nerr.png", images.colormap_png(ang, "inferno", 0, 10.0)),
        "mask": img.put(f"{stem}.mask.png", images.rgb_png(images.mask_overlay(fr, ref))),
        # a backend that renders geometry only has no colour (its lit checks are not judged)
        **(_shading_images(img, name, method, fr, ref) if "color" in fr.extra else {}),
    }


SHADING_ERR_VMAX = 0.25  # the colour-difference heatmap's top (linear RGB, largest channel)

# A row's checks, worst first: the outcome of its worst check is the matrix cell's colour
WORST_FIRST = ("fail", "known limit", "cannot judge", "no data", "pass")


def judgement(checks: list[dict]) -> dict:
    """The matrix cell of one scene and method from its checks (rows' "checks"): {"outcome": fail,
    known limit, cannot judge, pass or not judged, "worst": the worst check's short line, "line":
    its full line}.  A row with no declared check is "not judged", never a pass."""
    if not checks:
        return {
            "outcome": "not judged",
            "label": "no check",
            "worst": "no check declared",
            "line": "the scene declares no [expect] bound for this method",
        }
    worst = min(checks, key=lambda c: (WORST_FIRST.index(c["outcome"]), not c["slack"]))
    outcome = "cannot judge" if worst["outcome"] == "no data" else worst["outcome"]
    n_pass = sum(c["outcome"] == "pass" for c in checks)
    label = {
        "pass": f"ok {n_pass}/{len(checks)}",
        "fail": "FAIL",
        "known limit": "known limit",
        "cannot judge": "cannot judge",
    }[outcome]
    return {"outcome": outcome, "label": label, "worst": worst["short"], "line": worst["line"]}


def matrix(sections: list[dict]) -> dict:
    """{"methods": the (method, backend) columns any section has, "rows": [{name, anchor, cells:
    {column: judgement or None (the method does not take the scene)}, "headline"}]}: the
    report's first table."""
    order = [label(m, b) for m in TRACERS for b in METHODS[m].backends]
    methods = [c for c in order if any(c in s["judged"] for s in sections)]
    rows = []
    for s in sections:
        counts = {}
        for j in s["judged"].values():
            counts[j["outcome"]] = counts.get(j["outcome"], 0) + 1
        headline = ", ".join(
            f"{n} {o}"
            for o in (*WORST_FIRST[:3], "pass", "not judged", "not run")
            if (n := counts.get(o))
        )
        rows.append(
            {
                "name": s["name"],
                "anchor": s["anchor"],
                "cells": {m: s["judged"].get(m) for m in methods},
                "headline": f"{len(s['judged'])} methods: {headline}",
            }
        )
    return {"methods": methods, "rows": rows}


def _shading_images(img, name: str, m: str, fr, ref) -> dict:
    """A lit frame's colour (sRGB) and its difference from the shaded reference (the largest
    channel's |difference| in linear RGB, on the pixels hit in both)."""
    both = fr.hit & ref.hit
    diff = np.where(both, np.abs(fr.extra["color"] - ref.extra["color"]).max(-1), np.nan)
    out = {
        "color": img.put(
            f"{name}.{m}.color.png", images.rgb_png(images.srgb8(fr.extra["color"]), lossy=True)
        ),
        "color_err": img.put(
            f"{name}.{m}.cerr.png", images.colormap_png(diff, "inferno", 0, SHADING_ERR_VMAX)
        ),
    }
    if "uv" in fr.extra and "uv" in ref.extra:
        out["uv_err"] = img.put(
            f"{name}.{m}.uverr.png",
            images.rgb_png(images.uv_error_rgb(fr, ref, UV_ERR_VMAX_TEXELS)),
        )
    return out


UV_ERR_VMAX_TEXELS = 1.0  # the uv error heatmap's top, in texels


def _result_key(kind: str, device, scenes=(), **key) -> str:
    """The cache key of a section's results: the key's parts plus the device's name."""
    return cache.key(kind, scenes, device=clrt.runtime(device).name, **key)


def _given_or_cached(given: dict, name: str, device, compute, kind: str, scenes=(), **key):
    """A section's results: the file `report --from` gave, else computed once per cache key
    (`_result_key`) and kept in the result cache."""
    if name in given:
        return given[name]
    return cache.data(_result_key(kind, device, scenes, **key), compute)


def _glsl_rows(given: dict, name: str = "table.json") -> str | None:
    """The GL renderer the GLSL rows of `name` (Table 1, the bench results) run on here (part of
    their cache key), or None."""
    from ..system import status

    if name in given or not status("gl").present:
        return None
    from .. import gl

    return gl.info()["renderer"]


def _mitsuba_column(given: dict) -> bool:
    """Whether Table 1 gets the Mitsuba peer's column here (part of its cache key)."""
    if "table.json" in given:
        return False  # not computed: the key is not used
    from ..trace.mitsuba import available

    return available()[0]


def check_given(given: dict, sources: dict) -> None:
    """Each `report --from` file (`given`: name -> data, `sources`: name -> path) made into its
    part of the page alone, in a scratch folder, before any work: a file that its own format
    check passes but the page cannot show (an unknown method, a Pareto index out of range, a size
    of the wrong type) is `InputError` naming the file, not a crash after the scene sections."""
    import tempfile

    import jinja2

    for name, data in given.items():
        with tempfile.TemporaryDirectory(prefix="sdfbench-check-") as tmp:
            try:
                build_report(
                    [],
                    Path(tmp),
                    given={name: data},
                    progress=False,
                    speed_scenes=[],
                    compute=False,
                )
            except (
                KeyError,
                TypeError,
                ValueError,
                IndexError,
                AttributeError,
                ZeroDivisionError,
                OverflowError,
                jinja2.TemplateError,
            ) as e:
                plots.pyplot().close("all")  # the figures a failed plot left open
                raise InputError(
                    str(sources[name]),
                    "",
                    f"not a {name} the report can show ({type(e).__name__}: {e})",
                ) from None


def _runnable(scenes: list[Scene]) -> tuple[dict[str, str], list[Scene]]:
    """({name: why} of the scenes whose f needs a part missing here (`Scene.parts`: a GLSL map
    without GL), each said in a warning too; the others)."""
    left_out = {sc.name: st.line() for sc in scenes if (st := system.first_missing(sc.parts))}
    for name, line in left_out.items():  # said after the run, and on the page
        warnings.warn(SdfbenchWarning(f"{name} is left out: {line}"), stacklevel=3)
    return left_out, [s for s in scenes if s.name not in left_out]


def warm(scene: Scene, runs: list[tuple], size, device=None) -> None:
    """Render the report's frames of `scene` by `runs` ((method, backend, given parameters)) and
    drop them: PoCL compiles their kernels into its cache, so the frames rendered after, alone,
    find them there.  A failure is left for that render to report."""
    from ..trace import render

    for m, _, given in runs:
        try:
            render(scene, m, size=size, device=device, **given)
        except Exception:  # noqa: BLE001 - the timed render says what went wrong
            pass


def _untimed_first(scenes: list[Scene], stress_key: str | None, device, width: int, jobs: int):
    """The untimed work, in `jobs` processes, before anything is timed: with more than one, PoCL's
    first compile of the kernels of every frame not yet cached (`warm`); the stability cases when
    `stress_key` names an entry not cached yet.  Returns those cases' rows, or None."""
    from .. import workers

    cases = stress.case_calls() if stress_key and not cache.has(stress_key) else []
    warmups = []
    for sc in scenes if jobs > 1 else ():  # in one process a warm-up would only render twice
        size = golden.scaled_size(sc, width)
        missing = [
            r
            for r in scene_methods(sc)
            if not cache.has(_frame_key(sc, r[0], r[2], size, device)[0])
        ]
        if missing:
            warmups.append((warm, sc, missing, size, device))
    out = workers.run(cases + warmups, jobs)  # the longest (the cases) first
    return stress.cases_from(out[: len(cases)]) if cases else None


def build_report(
    scenes: list[Scene],
    out: Path,
    *,
    given: dict | None = None,
    device=None,
    progress: bool = True,
    speed_scenes: list[Scene] | None = None,
    width: int = REPORT_WIDTH,
    compute: bool = True,
    jobs: int = 1,
) -> Path:
    """Write the report into the folder `out`; `given`: results read instead of run
    ({"results.json": bench result, "table.json": Table 1 result}, as `report --from` reads them);
    `speed_scenes`: the scenes of the speed section (default: those of `BENCH_SCENES` present);
    `compute`: False to run nothing that is not given (`check_given`); `jobs`: processes for the
    untimed work (`_untimed_first`).

    In parts, each timed: the untimed work, the scenes' sections (`scene_section`), Table 1
    (`_table_part`), the speed sweep (`_bench_part`), the stability cases (`_stress_part`); then
    the raw results and the page (`_write_page`)."""
    given = given or {}
    t_all = time.perf_counter()
    left_out, scenes_run = _runnable(scenes)
    out = Path(out)
    img = _Images(out)
    timings = {}
    bar = progress_bar(len(scenes) + 4, "report", progress)
    stress_parts = {"kind": "stress", "expectations": [e.shows for e in stress.EXPECT]}
    stress_key = (
        _result_key(device=device, **stress_parts)
        if compute and "stress.json" not in given
        else None
    )
    # untimed work first, on every core, alone: nothing timed shares the cores with it
    doing = f"compiling, stability cases ({jobs} processes)" if jobs > 1 else "stability cases"
    with _part(bar, timings, "untimed_s", doing):
        stress_cases = (
            _untimed_first(scenes_run, stress_key, device, width, jobs) if compute else None
        )
    t = time.perf_counter()
    sections = []
    for sc in scenes:
        bar.set_postfix_str(sc.name)
        if sc.name not in left_out:
            sections.append(scene_section(sc, img, device, width))
        bar.update(1)
    timings["scenes_s"] = time.perf_counter() - t
    with _part(bar, timings, "table_s", "Table 1"):
        table, table_view = _table_part(scenes_run, given, device, img)
    with _part(bar, timings, "bench_s", "speed / accuracy"):
        if speed_scenes is None:
            speed_scenes = [s for s in scenes_run if s.name in BENCH_SCENES]
        bres, bench_view = _bench_part(speed_scenes, given, device, img)
    with _part(bar, timings, "stress_s", "stability"):
        stressed = _stress_part(given, device, compute, stress_cases, stress_parts)
    bar.close()
    # the raw results beside the page: `report --from` this folder reads them back
    if bres:
        fileio.write_json(out / "results.json", bres)
    if table:
        fileio.write_json(out / "table.json", table)
    fileio.write_json(out / "stress.json", stressed.to_json())
    cbars = {
        c: _plot(
            img,
            f"cbar_{c}.png",
            c,
            lambda c=c: images.colormap_png(np.tile(np.linspace(0, 1, 256), (10, 1)), c, 0, 1),
        )
        for c in ("viridis_r", "inferno", "magma")
    }
    env = _environment(device, bres, table)
    timings["total_s"] = time.perf_counter() - t_all
    _write_page(
        out,
        device,
        sections=sections,
        left_out=left_out,
        table=table_view,
        bench=bench_view,
        stress=stressed,
        env=env,
        timings=timings,
        verdict=verdict(bres),
        cbars=cbars,
    )
    return out / "index.html"


@contextlib.contextmanager
def _part(bar, timings: dict, key: str, doing: str):
    """A part of the report: `doing` shown on the progress bar, its seconds in ``timings[key]``."""
    bar.set_postfix_str(doing)
    t = time.perf_counter()
    yield
    bar.update(1)
    timings[key] = time.perf_counter() - t


def _table_part(scenes: list[Scene], given: dict, device, img: _Images):
    """(Table 1's result or None, the template's view of it): the quick preset on the blobs, or
    table.json from ``--from``."""
    blobs = next((s for s in scenes if s.name == "blobs"), None)
    if "table.json" not in given and blobs is None:
        return None, None
    table = _given_or_cached(
        given,
        "table.json",
        device,
        lambda: run_table(
            blobs,
            QUICK_TABLE["res"],
            QUICK_TABLE["iters"],
            QUICK_TABLE["size"],
            repeats=QUICK_TABLE["repeats"],
            device=device,
            progress=False,
            accuracy_size=golden.golden_size(blobs),
        ),
        kind="table",
        scenes=[blobs] if blobs else [],
        mitsuba=_mitsuba_column(given),  # a table without the peer's column is not one with it
        glsl=_glsl_rows(given),  # nor one without the GLSL rows, or with another GL device's
        judged_at="golden",
        **{k: list(v) if isinstance(v, tuple) else v for k, v in QUICK_TABLE.items()},
    )
    if not table:
        return table, None
    return table, {
        "data": table,
        "res": sorted({c["res"] for c in table["cells"]}),
        "iters": sorted({c["iters"] for c in table["cells"]}),
        "by": {(c["res"], c["iters"]): c for c in table["cells"]},
        "glsl_by": {(c["res"], c["iters"]): c for c in table.get("glsl_cells") or []},
        "published": PUBLISHED_FPS,
        "paper": PAPER,
        "published_device": PUBLISHED_DEVICE,
        "text": format_table(table),
        "plot": _plot(img, "table1.png", table, lambda: plot_table(table)),
    }


def _bench_part(scenes: list[Scene], given: dict, device, img: _Images):
    """(The speed sweep's result or None, the template's view of it): the quick bench on
    `scenes` at the size where launch overhead is small, or results.json from ``--from``."""
    if "results.json" not in given and not scenes:
        return None, None
    bres = _given_or_cached(
        given,
        "results.json",
        device,
        lambda: bench.run_bench(
            scenes, quick=True, size="auto", repeats=3, progress=False, device=device
        ),
        kind="bench",
        scenes=scenes,
        preset="quick",
        size="auto",
        glsl=_glsl_rows(given, "results.json"),  # its GLSL cells are the GL device's
    )
    if not bres:
        return bres, None
    view = {"data": bres, "scenes": []}
    for name, front in bres["pareto"].items():
        rows = [
            dict(r, index=i, frontier=i in front)
            for i, r in enumerate(bres["results"])
            if r["scene"] == name
        ]
        trade = tessellation.trade(bres["results"], name)
        view["scenes"].append(
            {
                "name": name,
                "size": rows[0]["size"] if rows else None,
                "rows": rows,
                "sizing": bres.get("sizes", {}).get(name),
                "plot": _plot(
                    img,
                    f"pareto_{fileio.unique_name(name)}.png",
                    [bres, name],
                    lambda name=name: bench.pareto_png(bres, name),
                ),
                "trade": trade,
                "trade_plot": _plot(
                    img,
                    f"tessellation_{fileio.unique_name(name)}.png",
                    [trade, name],
                    lambda trade=trade, name=name: tessellation.trade_png(trade, name),
                )
                if trade["mesh"]
                else None,
            }
        )
    return bres, view


def _stress_part(given: dict, device, compute: bool, cases, key: dict) -> stress.StressResult:
    """The stability cases' result: stress.json from ``--from``, else the cases the untimed work
    ran (`cases`, name -> rows) or run now, judged and cached under `key`; none without
    `compute`."""
    if not compute and "stress.json" not in given:
        return stress.StressResult([], [])
    data = _given_or_cached(
        given,
        "stress.json",
        device,
        lambda: (
            stress.StressResult.judged(cases) if cases else stress.run_stress(progress=False)
        ).to_json(),
        **key,
    )
    return stress.StressResult.from_json(data)


def _environment(device, bres: dict | None, table: dict | None) -> dict:
    """What the page says of where and when it was made, and when its results were measured."""
    return {
        **clrt.runtime(device).info(),
        "cpu": cpu_name(),
        "versions": library_versions(),
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "command": " ".join(["sdfbench"] + sys.argv[1:]),
        "source": source_revision(),
        "bench_measured": (bres or {}).get("environment", {}).get("date"),
        "table_measured": (table or {}).get("measured"),
        "parts": system.statuses(),  # the optional system parts, as `sdfbench doctor` lists them
        "gl": _gl_environment(),
    }


def _gl_environment() -> dict | None:
    """The GLSL backend's device (renderer, GL version, llvmpipe's threads), or None without GL."""
    if not system.status("gl").present:
        return None
    from .. import gl

    return gl.info()


def _write_page(out: Path, device, **parts) -> None:
    """index.html from the template and `parts` (its sections, Table 1, bench, stress, env,
    timings, verdict, colour bars), with the matrix of verdicts, also as verdict.png."""
    import jinja2

    envj = jinja2.Environment(
        loader=jinja2.FunctionLoader(
            paths.template_text
        ),  # importlib.resources, as all package data
        autoescape=jinja2.select_autoescape(["html"]),
        undefined=jinja2.StrictUndefined,
    )
    envj.filters["g"] = lambda v, f="{:.3g}": "-" if v is None else f.format(v)
    envj.filters["pct"] = lambda v: "-" if v is None else f"{v:.2%}"
    mat = matrix(parts["sections"])
    if mat["rows"]:  # the matrix as a picture too (README's, kept in docs/)
        title = (
            f"sdfbench {__version__} on {clrt.runtime(device).name}: worst check of each scene "
            "and method against its [expect] bounds"
        )
        fileio.write_bytes(
            out / "verdict.png", _drawn("verdict.png", [mat, title], lambda: matrix_png(mat, title))
        )
    html = envj.get_template("report.html").render(
        matrix=mat,
        version=__version__,
        status_names=STATUS_NAMES,
        mask_colours=images.MASK_COLOURS,
        status_colours={STATUS_NAMES[k]: v for k, v in images.STATUS_COLOURS.items()},
        depth_err_vmax=DEPTH_ERR_VMAX_VOXELS,
        **parts,
    )
    fileio.write_text(out / "index.html", html)
