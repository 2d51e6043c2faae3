"""Derive the [expect] depth bounds of the bundled scenes from their certified golden references
and print them beside today's bounds and the measured values (README, "Accuracy checks").

    python benchmarks/derive_expect.py [--write] [scenes/NAME.toml ...]

``--write`` puts the derived depth_interior.p99 into each scene file's [expect.M] tables.

Rules (per pixel first, then the p99 over the reference's certified interior pixels; if every
pixel's error is below its bound, the p99 of the errors is below the p99 of the bounds):

- sphere, relaxed: the march stops where the bound d = f / L < eps, which lies within
  eps R / |n . d| of the surface along the ray, R = L / |grad f| (1 for exact distances; the
  blobs' local bound sums slopes, R ~ 7-18); measured just outside each certified hit as
  (f / d) / |grad f|;
- linear, grid: refined with regula falsi on the true f to a t-bracket narrower than eps: the
  error is at most eps, whatever the angle;
- both: plus twice the reference's own p99 bound (~1e-12 now, certified).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

import sdfbench
from sdfbench import trace
from sdfbench.compare.metrics import compare, silhouette_mask
from sdfbench.frame import CERTIFIED
from sdfbench.truth import golden

ROOT = Path(__file__).resolve().parent.parent
FIRST_ORDER_MARGIN = 1.1  # the sphere-tracing rule is first order in eps (curvature adds)
T_ULPS = 4  # float32 rounding of t: the refinement's last secant and the store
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


def derive(scene) -> dict:
    ref = golden.load_golden(scene)
    size = golden.golden_size(scene)
    o, d = scene.camera.with_size(size).rays()
    sel = (ref.extra["truth"] == CERTIFIED) & ~silhouette_mask(ref, ref.meta["voxel"])
    ref_p99 = float(np.percentile(ref.extra["depth_error_bound"][sel], 99))
    R = bound_ratio(scene, ref, o, d, sel)
    cos = np.abs(np.sum(ref.normal[sel].astype(float) * d[sel], -1))
    out = {}
    for method, exp in scene.expect.items():
        eps = exp["params"].get("eps", scene.render.get("eps", 1e-4))
        if method in ("sphere", "relaxed"):  # first order in eps: FIRST_ORDER_MARGIN for the rest
            b = FIRST_ORDER_MARGIN * float(np.percentile(eps * R / np.maximum(cos, 1e-3), 99))
            why = f"{FIRST_ORDER_MARGIN} x p99 eps R / |n.d|"
        else:  # a hard bound, plus float32 rounding of t at the farthest hit
            b, why = eps + T_ULPS * float(np.spacing(np.float32(np.nanmax(np.where(sel, ref.depth, np.nan))))), \
                f"eps + {T_ULPS} float32 ulp(t)"
        fr = trace.render(scene, method, size=size, **exp["params"])
        m = compare(fr, ref)
        out[method] = {"derived": _round_up(b + 2 * ref_p99), "rule": why, "now": exp["bounds"].get("depth_interior.p99"),
                       "measured": m.get("depth_interior.p99"), "R_p99": float(np.percentile(R, 99))}
    return out


def write(path: Path, derived: dict) -> None:
    """Replace each [expect.M] table's depth_interior.p99 value in the file's text."""
    lines, method = path.read_text().splitlines(keepends=True), None
    for i, line in enumerate(lines):
        if line.startswith("[expect."):
            method = line.strip()[len("[expect."):-1]
        elif line.startswith('"depth_interior.p99"') and method in derived:
            lines[i] = f'"depth_interior.p99" = {derived[method]["derived"]:.3g}\n'
    path.write_text("".join(lines))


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
            write(p, derived)
        for method, r in derived.items():
            print(f"{sc.name:16s} {method:8s} derived {r['derived']:.3g} ({r['rule']}, R p99 {r['R_p99']:.3g})  "
                  f"now {r['now']}  measured {r['measured']:.3g}")


if __name__ == "__main__":
    main(sys.argv[1:])
