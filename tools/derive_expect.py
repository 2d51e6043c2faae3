"""Derive the [expect] depth bounds of the bundled scenes from their certified golden references
and print them beside today's bounds and the measured values (docs/truth.md).

    python tools/derive_expect.py [--write] [scenes/NAME.toml ...]

``--write`` puts the derived depth_interior.p99 into each scene file's [expect.M] tables.

Rules (per pixel first, then the p99 over the reference's certified interior pixels; if every
pixel's error is below its bound, the p99 of the errors is below the p99 of the bounds):

- sphere, relaxed, segment: the march stops where the bound d = f / L < eps, which lies within
  eps R / |n . d| of the surface along the ray, R = L / |grad f| (1 for exact distances; the
  blobs' local bound sums slopes, R ~ 7-18); measured just outside each certified hit as
  (f / d) / |grad f|;
- linear, grid: refined with regula falsi on the true f to a t-bracket narrower than eps: the
  error is at most eps, whatever the angle;
- both: plus twice the reference's own p99 bound (~1e-12 now, certified).

``normal_deg.p99``, per pixel (then 1.1 x the p99, as above): the angle between the true normal at
the certified hit and (a) the normal where the method stops (eps R / |n . d| short along the ray
for sphere, relaxed and segment, eps for linear and grid), (b) its central difference with the
kernels' step h = max(NORMAL_H_ROOT x feature size, NORMAL_H_ULPS float32 spacings of |x|)
(truncation, `sdfbench.tolerances`), both in float64, plus (c) float32 rounding of the
difference, NOISE_K u |x| / (h |grad f|) radians (u = 2^-24; NOISE_K = sqrt(3) x 4: four roundings
of coordinate-sized terms per evaluation of f, in each of three components).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

import sdfbench
from sdfbench import tolerances, trace
from sdfbench.compare.metrics import compare, silhouette_mask
from sdfbench.frame import CERTIFIED
from sdfbench.trace.tracer import normal_step
from sdfbench.truth import golden

ROOT = Path(__file__).resolve().parent.parent
FIRST_ORDER_MARGIN = 1.1  # the sphere-tracing rule is first order in eps (curvature adds)
T_ULPS = 4  # float32 rounding of t: the refinement's last secant and the store
NOISE_K = 3**0.5 * 4
MODEL_MARGIN = (
    1.1  # a modelled normal bound replaces the scene's only this far above what is measured
)
U32 = 2.0**-24
STOP_ON_BOUND = ("sphere", "relaxed", "segment")  # the methods that stop where d < eps
OFFSET = 1e-4  # how far outside the certified hit R is measured (f / d is 0 / 0 on the surface)


def bound_ratio(scene, ref, o, d, sel):
    """(n,) R = (f / d) / |grad f| just outside the certified hits `sel`."""
    x = o[sel] + ref.depth[sel][:, None] * d[sel] + OFFSET * ref.normal[sel].astype(float)
    f, b = scene.fd(x)
    g = np.stack([(scene.f(x + e) - scene.f(x - e)) / 2e-6 for e in np.eye(3) * 1e-6], -1)
    return (f / b) / np.linalg.norm(g, axis=-1)


def _round_up(v: float, digits: int = 2) -> float:
    """v rounded up to `digits` significant digits (a bound stays a bound)."""
    e = 10.0 ** (np.floor(np.log10(v)) - digits + 1)
    return float(np.ceil(v / e) * e)


def _unit(g):
    return g / np.linalg.norm(g, axis=-1, keepdims=True)


def _grad(scene, x, h):
    return np.stack([(scene.f(x + e) - scene.f(x - e)) / (2 * h) for e in np.eye(3) * h], -1)


def normal_bound(scene, x, d, cos, t, shift, eps) -> np.ndarray:
    """(n,) degrees: the per-pixel normal error model of the module docstring."""
    n_true = _unit(_grad(scene, x, 1e-6))
    at_stop = _unit(_grad(scene, x - shift[:, None] * d, 1e-6))
    h = np.maximum(
        normal_step(scene, "float"), tolerances.NORMAL_H_ULPS * 2.0**-23 * np.abs(x).max(-1)
    )
    g_h = np.stack(
        [
            (scene.f(x + e[None] * h[:, None]) - scene.f(x - e[None] * h[:, None])) / (2 * h)
            for e in np.eye(3)
        ],
        -1,
    )
    ang = lambda a, b: np.arccos(np.clip(np.sum(a * b, -1), -1, 1))
    noise = (
        NOISE_K
        * U32
        * np.maximum(1.0, np.linalg.norm(x, axis=-1))
        / (h * np.linalg.norm(g_h, axis=-1))
    )
    return np.degrees(ang(n_true, at_stop) + ang(n_true, _unit(g_h)) + noise)


def derive(scene) -> dict:
    ref = golden.load_golden(scene)
    size = golden.golden_size(scene)
    o, d = scene.camera.with_size(size).rays()
    sel = (ref.extra["truth"] == CERTIFIED) & ~silhouette_mask(ref, ref.meta["voxel"])
    ref_p99 = float(np.percentile(ref.extra["depth_error_bound"][sel], 99))
    R = bound_ratio(scene, ref, o, d, sel)
    cos = np.abs(np.sum(ref.normal[sel].astype(float) * d[sel], -1))
    allc = ref.extra["truth"] == CERTIFIED
    R_all = bound_ratio(scene, ref, o, d, allc)
    cos_all = np.abs(np.sum(ref.normal[allc].astype(float) * d[allc], -1))
    out = {}
    for method, exp in scene.expect.items():
        eps = exp["params"].get("eps", scene.render.get("eps", 1e-4))
        # normal_deg is over every common hit, silhouettes included
        x = o[allc] + ref.depth[allc][:, None] * d[allc]
        t = ref.depth[allc]
        shift = (
            (eps * R_all / np.maximum(cos_all, 1e-3))
            if method in STOP_ON_BOUND
            else np.full(len(t), eps)
        )
        nb = _round_up(
            FIRST_ORDER_MARGIN
            * float(np.percentile(normal_bound(scene, x, d[allc], cos_all, t, shift, eps), 99))
        )
        if method in STOP_ON_BOUND:  # first order in eps: FIRST_ORDER_MARGIN for the rest
            b = FIRST_ORDER_MARGIN * float(np.percentile(eps * R / np.maximum(cos, 1e-3), 99))
            why = f"{FIRST_ORDER_MARGIN} x p99 eps R / |n.d|"
        else:  # a hard bound, plus float32 rounding of t at the farthest hit
            b, why = (
                eps
                + T_ULPS
                * float(np.spacing(np.float32(np.nanmax(np.where(sel, ref.depth, np.nan))))),
                f"eps + {T_ULPS} float32 ulp(t)",
            )
        fr = trace.render(scene, method, size=size, **exp["params"])
        m = compare(fr, ref)
        out[method] = {
            "derived": _round_up(b + 2 * ref_p99),
            "rule": why,
            "now": exp["bounds"].get("depth_interior.p99"),
            "measured": m.get("depth_interior.p99"),
            "R_p99": float(np.percentile(R, 99)),
            "normal": nb,
            "normal_now": exp["bounds"].get("normal_deg.p99"),
            "normal_measured": m.get("normal_deg.p99"),
            "all": {
                k: m.get(k)
                for k in (
                    "normal_deg.p99",
                    "mask.mismatch_fraction",
                    "depth_interior.p99",
                    "shadow.disagreement",
                    "shadow.false_lit",
                )
            },
        }
    return out


SLACK_REASONS = {  # why a derived or target bound sits far above what is measured, by key
    "depth_interior.p99": "a hard bound (the refinement's t-bracket eps); Illinois ends far inside it",
    "normal_deg.p99": "worst-case float32 rounding of the central difference; typical is ~10x less",
    "mask.mismatch_fraction": "a target, not derived: methods that converge here miss far fewer pixels",
    "shadow.disagreement": "a target, not derived: off shadow boundaries a right march agrees exactly; this lets one judged pixel in a thousand round the other way",
    "shadow.false_lit": "a target, not derived: off shadow boundaries a right march agrees exactly; this lets one judged pixel in a thousand round the other way",
}


def write(path: Path, derived: dict, measured: dict) -> None:
    """Put the derived depth_interior.p99 and normal_deg.p99 (where the model is at least
    MODEL_MARGIN above what is measured: machines round differently) into each [expect.M] table of the file's text, and a `slack` line naming the reason
    for each bound over SLACK_FACTOR x its measured value."""
    from sdfbench.compare.testing import SLACK_FACTOR

    lines, method = path.read_text().splitlines(keepends=True), None
    out = []
    for line in lines:
        if line.startswith("[expect."):
            method = line.strip()[len("[expect.") : -1]
        elif method in derived and line.startswith("slack ="):
            continue  # rewritten below
        elif line.startswith('"depth_interior.p99"') and method in derived:
            line = f'"depth_interior.p99" = {derived[method]["derived"]:.3g}\n'
        elif line.startswith('"normal_deg.p99"') and method in derived:
            r = derived[method]
            # too close to the measured value to call, or so far above it that the scene's bound,
            # itself above the measured value, says more: keep the scene's
            vacuous = (
                r["normal"] > SLACK_FACTOR * r["normal_measured"]
                and (r["normal_now"] or 0) >= MODEL_MARGIN * r["normal_measured"]
            )
            if r["normal"] >= MODEL_MARGIN * r["normal_measured"] and not vacuous:
                line = f'"normal_deg.p99" = {r["normal"]:.3g}\n'
        out.append(line)
        if method in derived and line.startswith('"mask.mismatch_fraction"'):
            bounds = {k: float(line.split("=")[1]) for k in ("mask.mismatch_fraction",)}
            if method not in STOP_ON_BOUND:
                bounds["depth_interior.p99"] = derived[method]["derived"]
            bounds["normal_deg.p99"] = next(
                float(x.split("=")[1]) for x in out[::-1] if x.startswith('"normal_deg.p99"')
            )
            table = out[max(i for i, x in enumerate(out) if x.startswith("[expect.")) :]
            bounds.update(
                {
                    x.split("=")[0].strip().strip('"'): float(x.split("=")[1])
                    for x in table
                    if x.startswith('"shadow.')
                }
            )  # the lit scenes' shadow targets
            slack = {
                k: SLACK_REASONS[k]
                for k, b in bounds.items()
                if b > SLACK_FACTOR * max(measured[method].get(k) or 0.0, 1e-300)
            }
            if slack:
                out.append(
                    "slack = { " + ", ".join(f'"{k}" = "{v}"' for k, v in slack.items()) + " }\n"
                )
    path.write_text("".join(out))


def main(argv):
    warnings.simplefilter("ignore")
    rewrite = "--write" in argv
    argv = [a for a in argv if a != "--write"]
    paths = [Path(a) for a in argv] or sorted((ROOT / "scenes").glob("*.toml"))
    for p in paths:
        sc = sdfbench.load(p)
        if not sc.expect or sc.shape.TYPE == "mesh":
            continue
        derived = derive(sc)
        if rewrite:
            write(p, derived, {m: r["all"] for m, r in derived.items()})
        for method, r in derived.items():
            print(
                f"{sc.name:16s} {method:8s} derived {r['derived']:.3g} ({r['rule']}, R p99 {r['R_p99']:.3g})  "
                f"now {r['now']}  measured {r['measured']:.3g};  normal_deg.p99 derived {r['normal']:.3g} "
                f"now {r['normal_now']} measured {r['normal_measured']:.3g}"
            )


if __name__ == "__main__":
    main(sys.argv[1:])
