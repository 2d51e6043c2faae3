"""`sdfbench stress`: where each method breaks.  Every case states its expected behaviour and
measures the outcome against independent truth (closed forms; the mesh reference where one is
meaningful).  `run_stress()` returns rows; the tests in tests/test_stress.py assert the same
expectations, and frozen regression floats live in tests/regressions.py."""

from __future__ import annotations

import math
import sys

import numpy as np

from ..scene import model as S
from ..truth.closed_form import first_hit
from ..errors import InputError
from ..frame import BUDGET, HIT, INSIDE, INVALID, MISS
from ..methods import METHODS, TRACERS
from ..trace import render

ALL = TRACERS
ANALYTIC = tuple(m for m in TRACERS if METHODS[m].preparation is None)


def _gridded(m: str) -> bool:
    """Whether the method traces a precomputed distance grid (float32 only, a resolution to pick)."""
    return METHODS[m].preparation == "grid"


def _scene(shape, eye, target, size=(48, 36), fov=30.0, bounds=None, render_=None):
    raw = {"camera": {"eye": list(eye), "target": list(target), "size": list(size), "fov_y": fov},
           "shape": shape}
    if bounds is not None:
        raw["bounds"] = {"min": list(bounds[0]), "max": list(bounds[1])}
    if render_:
        raw["render"] = render_
    return S.from_dict(raw, source="stress")


def _truth(sc):
    o, d = sc.camera.rays()
    return first_hit(sc.shape, o, d, surface_only=True)


def _ulps(t, t_true):
    return np.abs(t.astype(np.float64) - t_true) / np.spacing(np.float32(t_true).astype(np.float32)).astype(float)


def _valid_outputs(fr) -> bool:
    """No NaN anywhere, statuses in range, normals unit where HIT, zero elsewhere."""
    n = np.linalg.norm(fr.normal, axis=-1)
    return (not np.isnan(fr.depth).any() and not np.isnan(fr.normal).any() and fr.status.max() <= INVALID
            and np.allclose(n[fr.hit], 1, atol=1e-4) and np.all(n[~fr.hit] == 0)
            and np.all(np.isinf(fr.depth[~fr.hit])))


def case_far(methods=ANALYTIC, distances=(1, 10, 100, 1e3, 1e4, 1e5, 1e6)):
    """A unit sphere at distance D: float32 depth error in ulps of t against the closed form, for
    absolute and relative eps, float and double.  Expected: error grows with D under absolute eps
    (eps fixed while t's ulp grows) and stays bounded with relative eps; double stays near 0."""
    rows = []
    for m in methods:
        for prec in ("float", "double"):
            for mode, eps in (("absolute", 1e-4), ("relative", 2e-7 if prec == "float" else 1e-9)):
                within = None
                for D in distances:
                    sc = _scene({"type": "sphere", "radius": 1.0}, (0, 0, -D - 1), (0, 0, 0), size=(8, 8),
                                fov=max(1e-4, math.degrees(2 * math.atan(0.5 / D))))
                    kw = {"precision": prec, "eps": eps, "eps_mode": mode, "t_max": 10 * D + 10,
                          "max_steps": 4096}
                    if "dt" in METHODS[m].params:  # a fixed-step method
                        # rays are clipped to the bounds first: dt is a length of the object's
                        # scale, whatever the distance
                        kw = {"precision": prec, "dt": 0.01, "t_max": 10 * D + 10, "max_steps": 1000,
                              "eps": eps if mode == "absolute" else eps * D}
                    fr = render(sc, m, **kw)
                    t = _truth(sc)
                    ok = fr.hit & np.isfinite(t)
                    u = float(np.median(_ulps(fr.depth[ok], t[ok]))) if ok.any() else math.inf
                    if u <= 4 and (ok.sum() == np.isfinite(t).sum()):
                        within = D
                    rows.append({"case": "far", "method": m, "precision": prec, "eps_mode": mode, "distance": D,
                                 "median_ulps": u, "hits": int(ok.sum()), "truth_hits": int(np.isfinite(t).sum()),
                                 "budget": int(np.sum(fr.status == BUDGET)), "valid": _valid_outputs(fr)})
                rows.append({"case": "far-threshold", "method": m, "precision": prec, "eps_mode": mode,
                             "largest_distance_within_4_ulps": within})
    return rows


def case_far_from_origin(methods=ALL):
    """Embree's watertightness placement: a sphere near (1.5e5, 1e3, -2.2e5), seen from 3 away.
    Expected: float32 absolute error ~ ulp(|p|) = 0.016, so eps 1e-4 cannot be met: BUDGET or
    coarse hits, reported as such; double meets it."""
    c = (1.5e5, 1e3, -2.2e5)
    rows = []
    for m in methods:
        for prec in ("float", "double"):
            if _gridded(m) and prec == "double":
                continue
            sc = _scene({"type": "sphere", "radius": 1.0, "translate": list(c)}, (c[0], c[1], c[2] - 3), c,
                        size=(24, 18))
            kw = {"precision": prec}
            if _gridded(m):
                kw.update(res=64, iters=20)
            fr = render(sc, m, **kw)
            t = _truth(sc)
            ok = fr.hit & np.isfinite(t)
            rows.append({"case": "far-from-origin", "method": m, "precision": prec,
                         "depth_err_max": float(np.abs(fr.depth[ok] - t[ok]).max()) if ok.any() else None,
                         "hits": int(ok.sum()), "truth_hits": int(np.isfinite(t).sum()),
                         "budget": int(np.sum(fr.status == BUDGET)), "valid": _valid_outputs(fr)})
    return rows


def case_eps(methods=("sphere", "relaxed"), epsilons=(1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)):
    """Tiny and huge eps on a unit sphere 3 away: bias (mean t_true - t, positive: stops early) and
    BUDGET rays.  Expected: bias ~ eps / cos(theta) down to float32 resolution (~1e-7 t), below which
    rays stop converging (BUDGET) rather than report wrong hits."""
    rows = []
    sc = _scene({"type": "sphere", "radius": 1.0}, (0, 0, -3), (0, 0, 0), size=(48, 36))
    t = _truth(sc)
    for m in methods:
        for eps in epsilons:
            fr = render(sc, m, eps=eps, max_steps=512)
            ok = fr.hit & np.isfinite(t)
            bias = t[ok] - fr.depth[ok]
            rows.append({"case": "eps", "method": m, "eps": eps, "bias_mean": float(bias.mean()) if ok.any() else None,
                         "bias_max": float(bias.max()) if ok.any() else None,
                         "budget": int(np.sum(fr.status == BUDGET)), "false_hits": int(np.sum(fr.hit & ~np.isfinite(t))),
                         "valid": _valid_outputs(fr)})
    return rows


def case_inside(methods=ALL):
    """Camera inside a box: every ray INSIDE in tracers and in the mesh reference."""
    from ..truth.reference import reference_frame
    sc = _scene({"type": "box", "half_size": [1, 1, 1]}, (0.2, 0.1, 0.0), (1, 0.3, 0.2), size=(16, 12))
    rows = []
    for m in methods:
        fr = render(sc, m, **({"res": 32} if _gridded(m) else {}))
        rows.append({"case": "inside", "method": m, "inside_fraction": float(np.mean(fr.status == INSIDE)),
                     "valid": _valid_outputs(fr)})
    ref = reference_frame(sc, 48, convergence=False)
    rows.append({"case": "inside", "method": "mesh", "inside_fraction": float(np.mean(ref.status == INSIDE)),
                 "valid": True})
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
        for m, kw in (("sphere", {"eps": min(1e-4, th / 10)}), ("linear", {"dt": 0.01, "max_steps": 4096}),
                      ("grid", {"res": 64, "iters": 20})):
            try:
                fr = render(sc, m, **kw)
            except InputError as e:  # e.g. no inside sample at all: the grid cannot hold the plate
                rows.append({"case": "thin", "method": m, "thickness": th, "hit_fraction": 0.0,
                             "refused": e.message, "valid": True})
                continue
            frac = float(np.sum(fr.hit & truth) / max(truth.sum(), 1))
            rows.append({"case": "thin", "method": m, "thickness": th, "hit_fraction": frac, "valid": _valid_outputs(fr)})
            found.setdefault(m, []).append((th, frac))
    for m, fr_ in found.items():
        # the thinnest plate such that it and every thicker one are found on >= 99% of rays
        thinnest = None
        for th, frac in fr_:
            if frac < 0.99:
                break
            thinnest = th
        rows.append({"case": "thin-threshold", "method": m, "thinnest_found_99pct": thinnest})
    return rows


def case_bounds():
    """Wrong bounds, counted as rays that step through against the closed form (sphere tracing):
    unsafe_bound_scale > 1, non-uniform scale without its correction (scale the bound back up by
    max/min scale), displacement without its bound; and a morph of two valid bounds (valid)."""
    rows = []
    cases = [
        ("unsafe x1 (safe)", {"type": "sphere", "radius": 0.3}),
        ("unsafe x1.9", {"type": "sphere", "radius": 0.3, "unsafe_bound_scale": 1.9}),
        ("unsafe x3", {"type": "sphere", "radius": 0.3, "unsafe_bound_scale": 3.0}),
        ("scale [1, 0.1, 1] corrected", {"type": "sphere", "radius": 1.0, "scale": [1.0, 0.1, 1.0]}),
        ("scale [1, 0.1, 1] uncorrected", {"type": "sphere", "radius": 1.0, "scale": [1.0, 0.1, 1.0],
                                            "unsafe_bound_scale": 10.0}),
    ]
    for label, shape in cases:
        # seen along y, the squashed axis, where an uncorrected bound overestimates most
        eye = (0.02, 3.0, 0.05) if "scale" in label else (0.05, 0.02, -3)
        sc = _scene(shape, eye, (0, 0, 0), size=(48, 36), fov=60.0 if "scale" in label else 30.0)
        t = _truth(sc)
        fr = render(sc, "sphere", max_steps=1024)
        truth = np.isfinite(t)
        with np.errstate(invalid="ignore"):
            through = (truth & (fr.status == MISS)) | (truth & fr.hit & (fr.depth - t > 1e-3))
        rows.append({"case": "bounds", "method": "sphere", "variant": label, "stepped_through": int(through.sum()),
                     "truth_hits": int(truth.sum()), "budget": int(np.sum(fr.status == BUDGET)), "valid": _valid_outputs(fr)})
    # displacement: with its bound (1 + a f G) and without (unsafe x that factor); no closed form,
    # so against the float64 f along the ray sampled densely (a sign change before the hit)
    from ..scene.nodes import NOISE_SLOPE
    a, f = 0.08, 12.0
    for label, extra in (("displace with bound", {}), ("displace without bound", {"unsafe_bound_scale": 1 + a * f * NOISE_SLOPE})):
        sc = _scene({"type": "displace", "amplitude": a, "frequency": f, **extra,
                     "children": [{"type": "sphere", "radius": 0.8}]}, (0, 0, -3), (0, 0, 0), size=(32, 24))
        fr = render(sc, "sphere", max_steps=2048)
        rows.append({"case": "bounds", "method": "sphere", "variant": label,
                     "stepped_through": _dense_through(sc, fr), "budget": int(np.sum(fr.status == BUDGET)),
                     "valid": _valid_outputs(fr)})
    sc = _scene({"type": "morph", "weight": 0.5, "children": [{"type": "sphere", "radius": 0.7},
                                                             {"type": "box", "half_size": [0.5, 0.5, 0.5]}]},
                (0.3, 0.2, -3), (0, 0, 0), size=(32, 24))
    fr = render(sc, "sphere")
    rows.append({"case": "bounds", "method": "sphere", "variant": "morph of two valid bounds",
                 "stepped_through": _dense_through(sc, fr), "budget": int(np.sum(fr.status == BUDGET)),
                 "valid": _valid_outputs(fr)})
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
    eye beyond the schema's limit is refused at load, and a float32 trace whose rays reach
    coordinates where float32 cannot resolve the object is refused before tracing (``refused``)."""
    rows = []
    for label, shape, eye in (
        ("axis-aligned 1x1", {"type": "sphere", "radius": 1.0}, (0, 0, -3)),
        ("axis-aligned -z", {"type": "sphere", "radius": 1.0}, (0, 0, 3)),
        ("eye at 1e30", {"type": "sphere", "radius": 1.0}, (0, 0, -1e30)),
        ("eye at 1e17 along x", {"type": "box", "half_size": [1, 1, 1]}, (1e17, 0, 0)),
    ):
        size = (1, 1) if "1x1" in label or "-z" in label else (4, 4)
        try:
            sc = _scene(shape, eye, (0, 0, 0), size=size)
        except InputError as e:
            rows.append({"case": "nan-inf", "method": "load", "variant": label, "refused": e.line()})
            continue
        for m in ALL:
            try:
                fr = render(sc, m, **({"res": 16} if _gridded(m) else {}))
            except InputError as e:
                rows.append({"case": "nan-inf", "method": m, "variant": label, "refused": e.line()})
                continue
            rows.append({"case": "nan-inf", "method": m, "variant": label, "valid": _valid_outputs(fr),
                         "status": fr.status_counts()})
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
                    rows.append({"case": "grid", "method": "grid", "res": res, "sampler": sampler,
                                 "correction": corr, "refused": e.message, "valid": True})
                    continue
                ok = fr.hit & truth
                rows.append({"case": "grid", "method": "grid", "res": res, "sampler": sampler, "correction": corr,
                             "mismatch": float(np.mean(fr.hit != truth)),
                             "depth_err_max": float(np.abs(fr.depth[ok] - t[ok]).max()) if ok.any() else None,
                             "invalid": int(np.sum(fr.status == INVALID)), "valid": _valid_outputs(fr)})
    return rows


CASES = {"far": case_far, "far-from-origin": case_far_from_origin, "eps": case_eps, "inside": case_inside,
         "thin": case_thin, "bounds": case_bounds, "nan-inf": case_nan_inf, "grid": case_grid}


def run_stress(progress=True) -> list[dict]:
    from ..progress import bar as progress_bar
    bar = progress_bar(len(CASES), "stress", progress)
    rows = []
    for name, fn in CASES.items():
        bar.set_postfix_str(name)
        rows += fn()
        bar.update(1)
    bar.close()
    return rows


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
