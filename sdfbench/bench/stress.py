"""`sdfbench stress`: where each method breaks.  Every case states its expected behaviour and
measures the outcome against independent truth (closed forms; the mesh reference where one is
meaningful).  `run_stress()` runs them and judges each expectation: a `StressResult` (the rows,
the outcomes, their JSON), which `sdfbench stress` prints and the report shows; the tests in
tests/test_stress.py assert the same expectations, and frozen regression floats live in
tests/regressions.py."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Callable

import numpy as np

from ..errors import InputError
from ..frame import BUDGET, HIT, INSIDE, INVALID, MISS
from ..methods import METHODS, TRACERS, available, not_applicable
from ..methods import label as column
from ..scene.model import from_dict
from ..trace import render
from ..truth.closed_form import first_hit

# the tracers a case runs (a user's raymarcher needs a file: it is judged by its scene's [expect])
ALL = tuple(method for method in TRACERS if not METHODS[method].requires)
ANALYTIC = tuple(method for method in ALL if METHODS[method].preparation is None)


def _variants(methods) -> list[tuple[str, str, dict]]:
    """(the rows' name, method, its backend's keywords) of each method on each of its backends
    whose optional part is here: ``sphere``, ``sphere (glsl)``, ...  A case runs every one."""
    out = []
    for method in methods:
        for b in METHODS[method].backends:
            if b != "opencl" and not available(method, b):
                continue  # GL missing: the GLSL expectations are "not run" (Expect.part)
            out.append((column(method, b), method, {} if b == "opencl" else {"backend": b}))
    return out


def _takes(method: str, bkw: dict, **params) -> bool:
    """Whether the backend of `bkw` takes these parameter values (GLSL: float only)."""
    return not_applicable(method, {**bkw, **params}) is None


def _gridded(method: str) -> bool:
    """Whether the method traces a precomputed distance grid (float32 only, a resolution to pick)."""
    return METHODS[method].preparation == "grid"


def _scene(shape, eye, target, size=(48, 36), fov=30.0, bounds=None, render_=None, light=None):
    raw = {
        "camera": {"eye": list(eye), "target": list(target), "size": list(size), "fov_y": fov},
        "shape": shape,
    }
    if light:
        raw["light"] = light
    if bounds is not None:
        raw["bounds"] = {"min": list(bounds[0]), "max": list(bounds[1])}
    if render_:
        raw["render"] = render_
    return from_dict(raw, source="stress")


def _truth(sc):
    o, d = sc.camera.rays()
    return first_hit(sc.shape, o, d, surface_only=True, bounds=sc.bounds)


def _ulps(t, t_true):
    return np.abs(t.astype(np.float64) - t_true) / np.spacing(
        np.float32(t_true).astype(np.float32)
    ).astype(float)


def _valid_outputs(fr) -> bool:
    """No NaN anywhere, statuses in range, normals unit where HIT, zero elsewhere."""
    n = np.linalg.norm(fr.normal, axis=-1)
    return (
        not np.isnan(fr.depth).any()
        and not np.isnan(fr.normal).any()
        and fr.status.max() <= INVALID
        and np.allclose(n[fr.hit], 1, atol=1e-4)
        and np.all(n[~fr.hit] == 0)
        and np.all(np.isinf(fr.depth[~fr.hit]))
    )


def case_far(methods=ANALYTIC, distances=(1, 10, 100, 1e3, 1e4, 1e5, 1e6)):
    """A unit sphere at distance D: float32 depth error in ulps of t against the closed form, for
    absolute and relative eps, float and double.  Expected: rays march from their entry into the
    bounds (float64 on the host), so the error is eps's while eps is above ulp(t) and a few ulps of t
    beyond, to 1e6, with either eps mode; double stays near 0."""
    rows = []
    for name, method, bkw in _variants(methods):
        for prec in ("float", "double"):
            if not _takes(method, bkw, precision=prec):
                continue
            for mode, eps in (("absolute", 1e-4), ("relative", 2e-7 if prec == "float" else 1e-9)):
                within = None
                for D in distances:
                    sc = _scene(
                        {"type": "sphere", "radius": 1.0},
                        (0, 0, -D - 1),
                        (0, 0, 0),
                        size=(8, 8),
                        fov=max(1e-4, math.degrees(2 * math.atan(0.5 / D))),
                    )
                    kw = {
                        "precision": prec,
                        "eps": eps,
                        "eps_mode": mode,
                        "t_max": 10 * D + 10,
                        "max_steps": 4096,
                    }
                    if "dt" in METHODS[method].params:  # a fixed-step method
                        # rays are clipped to the bounds first: dt is a length of the object's
                        # scale, whatever the distance
                        kw = {
                            "precision": prec,
                            "dt": 0.01,
                            "t_max": 10 * D + 10,
                            "max_steps": 1000,
                            "eps": eps if mode == "absolute" else eps * D,
                        }
                    fr = render(sc, method, **bkw, **kw)
                    t = _truth(sc)
                    ok = fr.hit & np.isfinite(t)
                    u = float(np.median(_ulps(fr.depth[ok], t[ok]))) if ok.any() else math.inf
                    if u <= 4 and (ok.sum() == np.isfinite(t).sum()):
                        within = D
                    rows.append(
                        {
                            "case": "far",
                            "method": name,
                            "precision": prec,
                            "eps_mode": mode,
                            "distance": D,
                            "median_ulps": u,
                            "hits": int(ok.sum()),
                            "truth_hits": int(np.isfinite(t).sum()),
                            "budget": int(np.sum(fr.status == BUDGET)),
                            "valid": _valid_outputs(fr),
                        }
                    )
                rows.append(
                    {
                        "case": "far-threshold",
                        "method": name,
                        "precision": prec,
                        "eps_mode": mode,
                        "largest_distance_within_4_ulps": within,
                    }
                )
    return rows


def case_far_normals(methods=ALL, distances=(3, 1e2, 1e4, 1e5)):
    """A unit sphere at distance D filling the frame, float32: the normals' angle to the closed
    form's.  Expected: rays start at their entry (float64 on the host) and the difference step is
    the scene's (`tolerances.NORMAL_H_ROOT`), not a multiple of t, so the error does not grow with D."""
    rows = []
    for name, method, bkw in _variants(methods):
        for D in distances:
            sc = _scene(
                {"type": "sphere", "radius": 1.0},
                (0, 0, -D),
                (0, 0, 0),
                size=(32, 32),
                fov=math.degrees(2 * math.atan(1.2 / D)),
                render_={"t_max": 10 * D + 10},
            )
            fr = render(
                sc,
                method,
                **bkw,
                **(
                    {"res": 32, "iters": 20}
                    if _gridded(method)
                    else {"dt": 0.01}
                    if "dt" in METHODS[method].params
                    else {}
                ),
            )
            o, d = sc.camera.rays()
            t = _truth(sc)
            ok = fr.hit & np.isfinite(t)
            p = o[ok] + t[ok, None] * d[ok]
            cos = np.sum(
                fr.normal[ok].astype(float) * p / np.linalg.norm(p, axis=-1, keepdims=True), -1
            )
            ang = np.degrees(np.arccos(np.clip(cos, -1, 1)))
            rows.append(
                {
                    "case": "far-normals",
                    "method": name,
                    "distance": D,
                    "hits": int(ok.sum()),
                    "truth_hits": int(np.isfinite(t).sum()),
                    "normal_deg_p99": float(np.percentile(ang, 99)) if ok.any() else None,
                    "valid": _valid_outputs(fr),
                }
            )
    return rows


def case_far_from_origin(methods=ALL):
    """Embree's watertightness placement: a sphere near (1.5e5, 1e3, -2.2e5), seen from 3 away.
    Expected: float32 absolute error ~ ulp(|p|) = 0.016, so eps 1e-4 cannot be met: BUDGET or
    coarse hits, reported as such; double meets it."""
    c = (1.5e5, 1e3, -2.2e5)
    rows = []
    for name, method, bkw in _variants(methods):
        for prec in ("float", "double"):
            if (_gridded(method) and prec == "double") or not _takes(method, bkw, precision=prec):
                continue
            sc = _scene(
                {"type": "sphere", "radius": 1.0, "translate": list(c)},
                (c[0], c[1], c[2] - 3),
                c,
                size=(24, 18),
            )
            kw = {"precision": prec}
            if _gridded(method):
                kw.update(res=64, iters=20)
            fr = render(sc, method, **bkw, **kw)
            t = _truth(sc)
            ok = fr.hit & np.isfinite(t)
            rows.append(
                {
                    "case": "far-from-origin",
                    "method": name,
                    "precision": prec,
                    "depth_err_max": float(np.abs(fr.depth[ok] - t[ok]).max())
                    if ok.any()
                    else None,
                    "hits": int(ok.sum()),
                    "truth_hits": int(np.isfinite(t).sum()),
                    "budget": int(np.sum(fr.status == BUDGET)),
                    "valid": _valid_outputs(fr),
                }
            )
    return rows


def case_eps(
    methods=("sphere", "relaxed"), epsilons=(1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
):
    """Tiny and huge eps on a unit sphere 3 away: bias (mean t_true - t, positive: stops early) and
    BUDGET rays.  Expected: bias ~ eps / cos(theta) down to float32 resolution (~1e-7 t), below which
    rays stop converging (BUDGET) rather than report wrong hits."""
    rows = []
    sc = _scene({"type": "sphere", "radius": 1.0}, (0, 0, -3), (0, 0, 0), size=(48, 36))
    t = _truth(sc)
    for name, method, bkw in _variants(methods):
        for eps in epsilons:
            fr = render(sc, method, eps=eps, max_steps=512, **bkw)
            ok = fr.hit & np.isfinite(t)
            bias = t[ok] - fr.depth[ok]
            rows.append(
                {
                    "case": "eps",
                    "method": name,
                    "eps": eps,
                    "bias_mean": float(bias.mean()) if ok.any() else None,
                    "bias_max": float(bias.max()) if ok.any() else None,
                    "budget": int(np.sum(fr.status == BUDGET)),
                    "false_hits": int(np.sum(fr.hit & ~np.isfinite(t))),
                    "valid": _valid_outputs(fr),
                }
            )
    return rows


def case_inside(methods=ALL):
    """Camera inside a box: every ray INSIDE in tracers and in the mesh reference."""
    from ..truth.reference import reference_frame

    sc = _scene(
        {"type": "box", "half_size": [1, 1, 1]}, (0.2, 0.1, 0.0), (1, 0.3, 0.2), size=(16, 12)
    )
    rows = []
    for name, method, bkw in _variants(methods):
        fr = render(sc, method, **bkw, **({"res": 32} if _gridded(method) else {}))
        rows.append(
            {
                "case": "inside",
                "method": name,
                "inside_fraction": float(np.mean(fr.status == INSIDE)),
                "valid": _valid_outputs(fr),
            }
        )
    ref = reference_frame(sc, 48)
    rows.append(
        {
            "case": "inside",
            "method": "mesh",
            "inside_fraction": float(np.mean(ref.status == INSIDE)),
            "valid": True,
        }
    )
    return rows


def case_thin(thicknesses=(0.1, 0.03, 0.01, 0.003, 0.001, 0.0003)):
    """Plates of decreasing thickness seen at 30 degrees: hit fraction against the closed form.
    Expected: sphere tracing finds every plate; linear search (dt 0.01) starts missing near
    dt * sin(angle); the grid (res 64, h ~ 0.03) near a voxel."""
    rows = []
    found = {}
    for th in thicknesses:
        shape = {"type": "box", "half_size": [0.8, th / 2, 0.8]}
        sc = _scene(shape, (0, 1.5, -2.6), (0, 0, 0), size=(48, 36))
        t = _truth(sc)
        truth = np.isfinite(t)
        for name, method, kw in (
            ("sphere", "sphere", {"eps": min(1e-4, th / 10)}),
            *(
                (name, m, {"eps": min(1e-4, th / 10), **bkw})
                for name, m, bkw in _variants(["sphere"])
                if bkw
            ),
            ("linear", "linear", {"dt": 0.01, "max_steps": 4096}),
            ("grid", "grid", {"res": 64, "iters": 20}),
        ):
            try:
                fr = render(sc, method, **kw)
            except InputError as e:  # e.g. no inside sample at all: the grid cannot hold the plate
                rows.append(
                    {
                        "case": "thin",
                        "method": name,
                        "thickness": th,
                        "hit_fraction": 0.0,
                        "refused": e.message,
                        "valid": True,
                    }
                )
                continue
            frac = float(np.sum(fr.hit & truth) / max(truth.sum(), 1))
            rows.append(
                {
                    "case": "thin",
                    "method": name,
                    "thickness": th,
                    "hit_fraction": frac,
                    "valid": _valid_outputs(fr),
                }
            )
            found.setdefault(name, []).append((th, frac))
    for method, fr_ in found.items():
        # the thinnest plate such that it and every thicker one are found on >= 99% of rays
        thinnest = None
        for th, frac in fr_:
            if frac < 0.99:
                break
            thinnest = th
        rows.append({"case": "thin-threshold", "method": method, "thinnest_found_99pct": thinnest})
    return rows


# Where a case of wrong bounds is seen from, (eye, fov_y): the front, or along y, the axis a
# non-uniform scale squashes, where a bound without its correction overestimates most
FRONT = ((0.05, 0.02, -3), 30.0)
ALONG_Y = ((0.02, 3.0, 0.05), 60.0)
SQUASHED = {"type": "sphere", "radius": 1.0, "scale": [1.0, 0.1, 1.0]}
# (variant, shape, view) of the wrong bounds that a closed form judges
WRONG_BOUNDS = (
    ("unsafe x1 (safe)", {"type": "sphere", "radius": 0.3}, FRONT),
    ("unsafe x1.9", {"type": "sphere", "radius": 0.3, "unsafe_bound_scale": 1.9}, FRONT),
    ("unsafe x3", {"type": "sphere", "radius": 0.3, "unsafe_bound_scale": 3.0}, FRONT),
    ("scale [1, 0.1, 1] corrected", SQUASHED, ALONG_Y),
    ("scale [1, 0.1, 1] uncorrected", {**SQUASHED, "unsafe_bound_scale": 10.0}, ALONG_Y),
)


def case_bounds():
    """Wrong bounds, counted as rays that step through against the closed form (sphere tracing):
    unsafe_bound_scale > 1, non-uniform scale without its correction (scale the bound back up by
    max/min scale), displacement without its bound; and a morph of two valid bounds (valid)."""
    rows = []
    for variant, shape, (eye, fov) in WRONG_BOUNDS:
        sc = _scene(shape, eye, (0, 0, 0), size=(48, 36), fov=fov)
        t = _truth(sc)
        for name, method, bkw in _variants(["sphere"]):
            fr = render(sc, method, max_steps=1024, **bkw)
            truth = np.isfinite(t)
            with np.errstate(invalid="ignore"):
                through = (truth & (fr.status == MISS)) | (truth & fr.hit & (fr.depth - t > 1e-3))
            rows.append(
                {
                    "case": "bounds",
                    "method": name,
                    "variant": variant,
                    "stepped_through": int(through.sum()),
                    "truth_hits": int(truth.sum()),
                    "budget": int(np.sum(fr.status == BUDGET)),
                    "valid": _valid_outputs(fr),
                }
            )
    return rows + _bounds_without_closed_form()


def _bounds_without_closed_form():
    """`case_bounds`' rows of the bounds that no closed form judges, counted against the float64
    f along each ray (`_dense_through`): a displacement with its bound (1 + a f G) and without
    (unsafe x that factor); a morph of two valid bounds."""
    from ..scene.nodes import NOISE_SLOPE

    a, f = 0.08, 12.0
    displaced = {
        "type": "displace",
        "amplitude": a,
        "frequency": f,
        "children": [{"type": "sphere", "radius": 0.8}],
    }
    morph = {
        "type": "morph",
        "weight": 0.5,
        "children": [
            {"type": "sphere", "radius": 0.7},
            {"type": "box", "half_size": [0.5, 0.5, 0.5]},
        ],
    }
    rows = []
    for label, shape, eye, kw in (
        ("displace with bound", displaced, (0, 0, -3), {"max_steps": 2048}),
        (
            "displace without bound",
            {**displaced, "unsafe_bound_scale": 1 + a * f * NOISE_SLOPE},
            (0, 0, -3),
            {"max_steps": 2048},
        ),
        ("morph of two valid bounds", morph, (0.3, 0.2, -3), {}),
    ):
        sc = _scene(shape, eye, (0, 0, 0), size=(32, 24))
        fr = render(sc, "sphere", **kw)
        rows.append(
            {
                "case": "bounds",
                "method": "sphere",
                "variant": label,
                "stepped_through": _dense_through(sc, fr),
                "budget": int(np.sum(fr.status == BUDGET)),
                "valid": _valid_outputs(fr),
            }
        )
    return rows


def _dense_through(sc, fr, samples=4000) -> int:
    """Rays whose float64 f changes sign before the traced hit (or anywhere, for a MISS)."""
    o, d = sc.camera.rays()
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    lo, hi = sc.bounds
    count = 0
    ts = np.linspace(0, 8, samples)
    for i in range(len(o)):
        st = fr.status.ravel()[i]
        tend = fr.depth.ravel()[i] - 1e-3 if st == HIT else 8.0
        if st not in (HIT, MISS):
            continue
        tt = ts[ts < tend]
        if tt.size and np.any(sc.f(o[i] + tt[:, None] * d[i]) < 0):
            count += 1
    return count


def case_nan_inf():
    """Degenerate input: an axis-aligned ray (direction components exactly 0 and -0.0), a 1x1
    image, an eye far beyond the object.  Expected: no hang, no NaN in outputs, valid statuses; an
    eye beyond the schema's limit is refused at load, and a trace whose rays' entries float64 cannot
    place near the object is refused before tracing (``refused``)."""
    rows = []
    for label, shape, eye, size in (  # a 1x1 image's one ray is the view axis: axis-aligned
        ("axis-aligned 1x1", {"type": "sphere", "radius": 1.0}, (0, 0, -3), (1, 1)),
        ("axis-aligned -z", {"type": "sphere", "radius": 1.0}, (0, 0, 3), (1, 1)),
        ("eye at 1e30", {"type": "sphere", "radius": 1.0}, (0, 0, -1e30), (4, 4)),
        ("eye at 1e17 along x", {"type": "box", "half_size": [1, 1, 1]}, (1e17, 0, 0), (4, 4)),
    ):
        try:
            sc = _scene(shape, eye, (0, 0, 0), size=size)
        except InputError as e:
            rows.append(
                {"case": "nan-inf", "method": "load", "variant": label, "refused": e.line()}
            )
            continue
        for name, method, bkw in _variants(ALL):
            try:
                fr = render(sc, method, **bkw, **({"res": 16} if _gridded(method) else {}))
            except InputError as e:
                rows.append(
                    {"case": "nan-inf", "method": name, "variant": label, "refused": e.line()}
                )
                continue
            rows.append(
                {
                    "case": "nan-inf",
                    "method": name,
                    "variant": label,
                    "valid": _valid_outputs(fr),
                    "status": fr.status_counts(),
                }
            )
    return rows


SHADOW_SCENES = {
    "sphere on a plate": (
        {
            "type": "union",
            "children": [
                {"type": "sphere", "radius": 0.5, "center": [0, 0.5, 0]},
                {"type": "box", "half_size": [1.5, 0.05, 1.5], "center": [0, -0.05, 0]},
            ],
        },
        (0.0, 2.0, -3.5),
    ),
    "blobs": (
        {
            "type": "blobs",
            "threshold": 0.3,
            "radius": 0.45,
            "centers": [
                [-0.5, 0.0, 0.0],
                [0.0, 0.25, 0.1],
                [0.5, 0.0, 0.0],
                [0.0, -0.3, -0.2],
                [0.2, 0.5, 0.3],
            ],
        },
        (0.0, 1.2, -2.6),
    ),
}
SHADOW_LIGHT = [
    {"type": "directional", "to_light": [0.5, 1.0, 0.2]},
    {"type": "point", "position": [-1.5, 2.0, -1.0]},
]


def case_shadows(offsets=(0.0, 1.0, 2.0, 8.0, 32.0)):
    """Shadow rays against Embree's occlusion rays from the certified reference (a directional and
    a point light), on a sphere over a plate (exact distances) and on blobs (a bound 7-16 times
    the distance): agreement over the pixels the reference judges, and self-shadow acne (lit in
    the reference, in shadow in the tracer) against the start offset of the sphere tracer's rule."""
    from ..compare.metrics import compare
    from ..truth.reference import reference_frame

    rows = []
    for label, (shape, eye) in SHADOW_SCENES.items():
        sc = _scene(shape, eye, (0, 0.1, 0), size=(48, 36), fov=40.0, light=SHADOW_LIGHT)
        ref = reference_frame(sc, 96)
        runs = [(method, {"res": 64, "iters": 20} if _gridded(method) else {}) for method in ALL]
        runs += [
            ("sphere", {"shadow_offset": o, "shadow_rule": r})
            for r in ("fixed", "doubling")
            for o in offsets
        ]
        for method, kw in runs:
            fr = render(sc, method, **kw)
            sh = compare(fr, ref).to_dict()["shadow"]
            rows.append(
                {
                    "case": "shadows",
                    "variant": label,
                    "method": method,
                    **kw,
                    "agreement": sh["agreement"],
                    "acne": sh["acne"],
                    "undecided": sh["undecided"],
                    "judged": sh["judged"],
                    "shadow_steps_mean": fr.meta["shadows"]["steps_mean"],
                    "valid": _valid_outputs(fr),
                }
            )
    return rows


def case_grid():
    """Grid extremes: resolution 8 and 256, image vs buffer, correction on and off, against the
    closed form of a sphere."""
    rows = []
    sc = _scene({"type": "sphere", "radius": 1.0}, (0.1, 0.2, -3), (0, 0, 0), size=(48, 36))
    t = _truth(sc)
    truth = np.isfinite(t)
    for res in (8, 12, 256):
        for sampler in ("buffer", "image"):
            for corr in (1.0, 0.0):
                try:
                    fr = render(sc, "grid", res=res, iters=20, sampler=sampler, correction=corr)
                except InputError as e:  # res 8: h = the whole bounds, no sample inside
                    rows.append(
                        {
                            "case": "grid",
                            "method": "grid",
                            "res": res,
                            "sampler": sampler,
                            "correction": corr,
                            "refused": e.message,
                            "valid": True,
                        }
                    )
                    continue
                ok = fr.hit & truth
                rows.append(
                    {
                        "case": "grid",
                        "method": "grid",
                        "res": res,
                        "sampler": sampler,
                        "correction": corr,
                        "mismatch": float(np.mean(fr.hit != truth)),
                        "depth_err_max": float(np.abs(fr.depth[ok] - t[ok]).max())
                        if ok.any()
                        else None,
                        "invalid": int(np.sum(fr.status == INVALID)),
                        "valid": _valid_outputs(fr),
                    }
                )
    return rows


CASES = {
    "far": case_far,
    "far-normals": case_far_normals,
    "far-from-origin": case_far_from_origin,
    "eps": case_eps,
    "inside": case_inside,
    "thin": case_thin,
    "bounds": case_bounds,
    "nan-inf": case_nan_inf,
    "grid": case_grid,
    "shadows": case_shadows,
}


# The cases that take longest first, so that worker processes end together
LONGEST_FIRST = ("shadows", "thin", "bounds")
ORDER = [
    *LONGEST_FIRST,
    *(n for n in CASES if n not in LONGEST_FIRST),
]  # the order cases are started in


def run_case(name: str) -> list[dict]:
    """The rows of case `name` of `CASES` (a module-level call: `workers.run` sends it by name)."""
    return CASES[name]()


def case_calls() -> list[tuple]:
    """Every case as a `workers.run` call, in `ORDER`."""
    return [(run_case, n) for n in ORDER]


def cases_from(results: list) -> dict[str, list[dict]]:
    """The results of `case_calls()` as name -> rows, in the order of `CASES`."""
    rows = dict(zip(ORDER, results))
    return {n: rows[n] for n in CASES}


def run_cases(progress=True, jobs: int = 1) -> dict[str, list[dict]]:
    """Every case of `CASES`: name -> its rows; in `jobs` processes (`workers.run`: none is timed)."""
    from .. import workers
    from ..progress import bar as progress_bar

    bar = progress_bar(len(CASES), "stress", progress)
    rows = cases_from(workers.run(case_calls(), jobs, done=lambda: bar.update(1)))
    bar.close()
    return rows


def run_stress(progress=True, jobs: int = 1) -> StressResult:
    """Every case of `CASES` (`run_cases`, in `jobs` processes), each expectation judged."""
    return StressResult.judged(run_cases(progress, jobs))


# -- what each case must show ------------------------------------------------------------------
@dataclass(frozen=True)
class Expect:
    """What a case must show for a method: a guarantee (``breaks`` False: the method holds up)
    or a known break (``breaks`` True: the case exists to break it, and the break must happen).
    Either way, an outcome other than the declared one is a surprise (as strict as the accuracy
    checks' known failures)."""

    case: str
    method: str
    shows: str
    holds: Callable[[list[dict]], bool]
    breaks: bool = False
    part: str | None = None  # the optional system part its method needs (GL for GLSL's)

    def judged(self, rows: list[dict]) -> dict:
        """Its outcome on its case's rows: {case, method, shows, kind ("holds" or "known
        break"), outcome ("as expected", "surprise", or "not run" where its optional part is
        missing)}.  A predicate that raises is a bug of ours, never an outcome:
        `ExpectationError`, from the predicate's exception."""
        from ..system import status

        if self.part and not status(self.part).present:
            return {
                "case": self.case,
                "method": self.method,
                "shows": self.shows,
                "kind": "known break" if self.breaks else "holds",
                "outcome": "not run",
                "why": status(self.part).line(),
            }
        try:
            ok = bool(self.holds(rows))
        except Exception as e:
            raise ExpectationError(
                f"the stress expectation {self.case!r} / {self.method!r} ({self.shows!r}) "
                f"raised {type(e).__name__}: {e}"
            ) from e
        return {
            "case": self.case,
            "method": self.method,
            "shows": self.shows,
            "kind": "known break" if self.breaks else "holds",
            "outcome": "as expected" if ok else "surprise",
        }


class ExpectationError(RuntimeError):
    """An expectation's predicate failed on the rows it judges: a bug, not a surprise."""


def _rows_where(rows, **kw):
    return [r for r in rows if all(r.get(k) == v for k, v in kw.items())]


def _row_where(rows, **kw):
    found = _rows_where(rows, **kw)
    return found[0] if found else {}


def _far_float(method, precisions=("float", "double")):
    def holds(rows):
        within = [
            _row_where(rows, case="far-threshold", method=method, precision=p, eps_mode=e).get(
                "largest_distance_within_4_ulps"
            )
            for p in precisions
            for e in ("absolute", "relative")
        ]
        far = _rows_where(rows, case="far", method=method)
        return (
            within == [1e6] * (2 * len(precisions))
            and bool(far)
            and all(r["hits"] == r["truth_hits"] and r["budget"] == 0 for r in far)
        )

    return holds


def _bounds(variant, through: bool, method: str = "sphere"):
    def holds(rows):
        r = _row_where(rows, variant=variant, method=method)
        if not r:
            return False
        return (
            r["stepped_through"] > 0.5 * r["truth_hits"] if through else r["stepped_through"] == 0
        )

    return holds


def _grid_extremes(rows):
    if not all(
        "empty" in r.get("refused", "") for r in _rows_where(rows, res=8)
    ) or not _rows_where(rows, res=8):
        return False
    for res in (12, 256):
        on, off, img = (
            _row_where(rows, res=res, correction=c, sampler=smp)
            for c, smp in ((1.0, "buffer"), (0.0, "buffer"), (1.0, "image"))
        )
        if not (
            on
            and off
            and img
            and on["mismatch"] < 0.01
            and on["invalid"] == 0
            and off["invalid"] > 100
            and abs(img["mismatch"] - on["mismatch"]) < 0.005
        ):
            return False
    return True


def _refused_far(rows):
    load = _rows_where(rows, variant="eye at 1e30")
    far = _rows_where(rows, variant="eye at 1e17 along x")
    return (
        [r["method"] for r in load] == ["load"]
        and "camera.eye" in load[0]["refused"]
        and {r["method"] for r in far} == {name for name, _, _ in _variants(ALL)}
        and all("float64 spacing at the eye" in r.get("refused", "") for r in far)
    )


EXPECT = [
    *(
        Expect(
            case,
            "all",
            "valid outputs: no NaN, statuses in range, unit normals on hits",
            lambda rows: all(r["valid"] for r in rows if "valid" in r),
        )
        for case in CASES
    ),
    *(
        Expect(
            "far",
            method,
            "rays start at their entry (float64 on the host): float32 depth within 4 ulps of t "
            "to 1e6 with relative eps and with absolute eps 1e-4 once it is below ulp(t) (double too), "
            "every hit found, no BUDGET",
            _far_float(method),
        )
        for method in ("sphere", "relaxed", "segment")
    ),
    Expect(
        "far",
        "sphere (glsl)",
        "the GLSL backend's rays start at their entry too: float32 depth within 4 ulps of t to 1e6 "
        "with either eps mode (float32 alone: GLSL has no double path), every hit found, no BUDGET",
        _far_float("sphere (glsl)", ("float",)),
        part="gl",
    ),
    Expect(
        "far-normals",
        "all",
        "float32 normals of a unit sphere within 0.1 degree (p99) of the closed form "
        "at every distance to 1e5, every hit found",
        lambda rows: (
            bool(rows)
            and all(r["hits"] == r["truth_hits"] and r["normal_deg_p99"] <= 0.1 for r in rows)
        ),
    ),
    Expect(
        "far-from-origin",
        "all",
        ">= 95% of the closed form's hits; depth error below a few float32 "
        "spacings at 2.2e5 (0.1; double 0.005)",
        lambda rows: (
            bool(rows)
            and all(
                r["hits"] >= 0.95 * r["truth_hits"]
                and r["depth_err_max"] < (0.1 if r["precision"] == "float" else 0.005)
                for r in rows
            )
        ),
    ),
    Expect(
        "eps",
        "sphere, relaxed, sphere (glsl)",
        "depth bias follows eps (0.5 to 2 eps) from 1e-2 down to 1e-6 with no "
        "BUDGET; below float32 resolution (1e-8) d rounds below eps within float32's spacing of the surface: "
        "bias < 4e-7 (a few ulps at the entry-relative point), no BUDGET, no false hit",
        lambda rows: (
            bool(rows)
            and all(
                (
                    not 1e-6 <= r["eps"] <= 1e-2
                    or (0.5 * r["eps"] < r["bias_mean"] < 2 * r["eps"] and r["budget"] == 0)
                )
                and (
                    r["eps"] > 1e-8
                    or (0 <= r["bias_mean"] < 4e-7 and r["budget"] == 0 and r["false_hits"] == 0)
                )
                for r in rows
            )
        ),
    ),
    Expect(
        "inside",
        "all",
        "every ray from inside a solid is INSIDE, in every tracer and the mesh reference",
        lambda rows: bool(rows) and all(r["inside_fraction"] == 1.0 for r in rows),
    ),
    Expect(
        "thin",
        "sphere",
        "finds every plate down to 3e-4 thick",
        lambda rows: (
            _row_where(rows, case="thin-threshold", method="sphere").get("thinnest_found_99pct")
            == 0.0003
        ),
    ),
    Expect(
        "thin",
        "sphere (glsl)",
        "finds every plate down to 3e-4 thick, as the OpenCL sphere tracer does",
        lambda rows: (
            _row_where(rows, case="thin-threshold", method="sphere (glsl)").get(
                "thinnest_found_99pct"
            )
            == 0.0003
        ),
        part="gl",
    ),
    Expect(
        "thin",
        "linear",
        "steps over plates thinner than dt (1e-3, 3e-4 at dt 0.01): hit fraction < 0.5",
        lambda rows: all(
            _row_where(rows, method="linear", thickness=t).get("hit_fraction", 1) < 0.5
            for t in (0.001, 0.0003)
        ),
        breaks=True,
    ),
    Expect(
        "thin",
        "grid",
        "a plate thinner than a voxel (1e-3 at h ~ 0.03) is refused or missed",
        lambda rows: (lambda r: bool(r) and ("refused" in r or r["hit_fraction"] < 0.5))(
            _row_where(rows, method="grid", thickness=0.001)
        ),
        breaks=True,
    ),
    Expect(
        "bounds",
        "sphere",
        "a safe bound (x1) never steps through",
        _bounds("unsafe x1 (safe)", False),
    ),
    Expect(
        "bounds",
        "sphere",
        "bounds scaled x1.9 step through most hits",
        _bounds("unsafe x1.9", True),
        breaks=True,
    ),
    Expect(
        "bounds",
        "sphere",
        "bounds scaled x3 step through most hits",
        _bounds("unsafe x3", True),
        breaks=True,
    ),
    Expect(
        "bounds",
        "sphere (glsl)",
        "a safe bound never steps through on the GLSL backend either; bounds scaled x3 step "
        "through most hits there too",
        lambda rows: (
            _bounds("unsafe x1 (safe)", False, "sphere (glsl)")(rows)
            and _bounds("unsafe x3", True, "sphere (glsl)")(rows)
        ),
        part="gl",
    ),
    Expect(
        "bounds",
        "sphere",
        "a non-uniform scale with the corrected bound never steps through",
        _bounds("scale [1, 0.1, 1] corrected", False),
    ),
    Expect(
        "bounds",
        "sphere",
        "the same scale without the correction steps through",
        lambda rows: (
            _row_where(rows, variant="scale [1, 0.1, 1] uncorrected").get("stepped_through", 0) > 0
        ),
        breaks=True,
    ),
    Expect(
        "bounds",
        "sphere",
        "displacement with its grown bound never steps through",
        _bounds("displace with bound", False),
    ),
    Expect(
        "bounds",
        "sphere",
        "displacement without it steps through",
        lambda rows: (
            _row_where(rows, variant="displace without bound").get("stepped_through", 0) > 0
        ),
        breaks=True,
    ),
    Expect(
        "bounds",
        "sphere",
        "a morph of two valid bounds never steps through",
        _bounds("morph of two valid bounds", False),
    ),
    Expect(
        "nan-inf",
        "all",
        "an eye beyond 1e18 is refused at load; one at 1e17 is refused in every "
        "precision with the numbers (float64 cannot place the rays' entries)",
        _refused_far,
    ),
    Expect(
        "shadows",
        "all",
        "shadow masks agree with Embree's occlusion on >= 99.8% of the judged pixels "
        "(sphere, relaxed, segment, linear) and >= 99% (grid res 64), on exact distances and on blobs",
        lambda rows: (
            bool(rows)
            and all(
                r["agreement"] >= (0.99 if r["method"] == "grid" else 0.998)
                for r in rows
                if "shadow_offset" not in r
            )
        ),
    ),
    Expect(
        "shadows",
        "sphere",
        "a shadow ray from the hit itself (shadow_offset 0) is all acne: every lit pixel in shadow",
        lambda rows: (
            bool(_rows_where(rows, shadow_offset=0.0))
            and all(r["acne"] == 1.0 for r in _rows_where(rows, shadow_offset=0.0))
        ),
        breaks=True,
    ),
    Expect(
        "shadows",
        "sphere",
        "from 1 eps up no acne, fixed or doubled; doubling leaves no more undecided "
        "rays than the fixed offset",
        lambda rows: (
            bool(_rows_where(rows, shadow_rule="doubling"))
            and all(
                r["acne"] == 0.0
                and r["undecided"]
                <= _row_where(
                    rows,
                    variant=r["variant"],
                    shadow_rule="fixed",
                    shadow_offset=r["shadow_offset"],
                )["undecided"]
                for r in _rows_where(rows, shadow_rule="doubling")
                if r["shadow_offset"] >= 1
            )
            and all(
                r["acne"] == 0.0
                for r in _rows_where(rows, shadow_rule="fixed")
                if r["shadow_offset"] >= 1
            )
        ),
    ),
    Expect(
        "grid",
        "grid",
        "res 8 is refused (empty); at res 12 and 256 the corrected grid has < 1% mask "
        "mismatch and no INVALID, the uncorrected one steps inside (> 100 INVALID), image = buffer to 0.5%",
        _grid_extremes,
    ),
]


def judge(cases: dict[str, list[dict]]) -> list[dict]:
    """Each of `EXPECT` judged on its case's rows (`cases`: name -> rows; a case not run has
    none): `Expect.judged`."""
    return [e.judged(cases.get(e.case, [])) for e in EXPECT]


@dataclass(frozen=True)
class StressResult:
    """The stability cases' rows and each expectation's outcome: what `sdfbench stress` prints
    (``--json``: `to_json`) and the report's stability section shows (``stress.json``).

    Attributes
    ----------
    rows : list of dict
        Every case's rows in the order of `CASES`, each with ``case`` (the case, or its summary
        such as ``far-threshold``), ``method`` and what the case measured.
    expectations : list of dict
        Each of `EXPECT` judged, in its order (`Expect.judged`).
    """

    rows: list[dict]
    expectations: list[dict]

    @classmethod
    def judged(cls, cases: dict[str, list[dict]]) -> StressResult:
        """The result of the cases' rows (name -> rows: `run_cases`), each expectation judged."""
        return cls([r for rows in cases.values() for r in rows], judge(cases))

    @classmethod
    def from_json(cls, data: dict) -> StressResult:
        """`to_json`'s output read back (``report --from``); KeyError, TypeError or ValueError
        unless it is complete."""
        if not isinstance(data["rows"], list):
            raise TypeError("rows is not a list")
        result = cls(data["rows"], data["expectations"])
        format_judgement(result.expectations)  # what the table and the page read is there
        return result

    @cached_property
    def surprises(self) -> list[dict]:
        """The expectations whose outcome is a surprise (`sdfbench stress` then exits 1)."""
        return [e for e in self.expectations if e["outcome"] == "surprise"]

    def to_json(self) -> dict:
        """{"rows", "expectations"}: ``sdfbench stress --json``, the report's ``stress.json``."""
        return {"rows": self.rows, "expectations": self.expectations}

    def table(self) -> str:
        """The rows case by case, then each expectation's outcome and the summary."""
        return f"{format_rows(self.rows)}\n\n== expectations\n{format_judgement(self.expectations)}"


def format_judgement(results: list[dict]) -> str:
    lines = [f"{'case':16} {'method':16} {'kind':11} {'outcome':12} what it must show"]
    for r in results:
        lines.append(
            f"{r['case']:16} {r['method']:16} {r['kind']:11} {r['outcome']:12} {r['shows']}"
        )
    bad = [r for r in results if r["outcome"] == "surprise"]
    breaks = sum(r["kind"] == "known break" for r in results)
    lines.append(
        f"\n{len(results) - len(bad)} of {len(results)} as expected ({breaks} of them known breaks of a "
        f"method, shown as designed); {len(bad)} surprise{'s' if len(bad) != 1 else ''}"
    )
    return "\n".join(lines)


def format_rows(rows: list[dict]) -> str:
    out = []
    for case in dict.fromkeys(r["case"] for r in rows):
        out.append(f"\n== {case}")
        for r in rows:
            if r["case"] == case:
                out.append("  " + "  ".join(f"{k}={_f(v)}" for k, v in r.items() if k != "case"))
    return "\n".join(out)


def _f(v):
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, dict):
        return ",".join(f"{k}:{n}" for k, n in v.items() if n)
    return str(v)
