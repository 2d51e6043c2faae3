"""What certifying a reference costs, with and without the scene's segment bound in the marches
(`sdfbench.truth.certify.march`'s `seg`): the segment bound takes fewer evaluations of f a ray and
less time for the same references.  Prints evaluations of f per ray (a segment bound counts as
one) and the seconds of `certify` (the median of `--repeats` references, as each reference's
metadata times it), and how the two references differ (depth, bound, truth class per pixel).

    python benchmarks/certify_cost.py blobs blob-field            # at the scenes' camera sizes
    python benchmarks/certify_cost.py blobs --size 1280x1024 --repeats 1
"""

from __future__ import annotations

import argparse
import functools

import numpy as np

from sdfbench.bench.timing import Timing
from sdfbench.frame import TRUTH_NAMES
from sdfbench.scene import model
from sdfbench.truth import certify, reference


def run(scene, size, mesh, segment: bool, repeats: int):
    """(frame, median certify seconds) of `repeats` references with the segment march on or off."""
    plain = certify.certify
    certify.certify = functools.partial(plain, segment=segment)
    try:
        frames = [reference.reference_frame(scene, size=size, mesh=mesh) for _ in range(repeats)]
    finally:
        certify.certify = plain
    return frames[-1], Timing([f.meta["timings"]["certify_s"] for f in frames]).median


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--size", default=None, help="WxH (default: the scene's camera size)")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    size = tuple(int(v) for v in a.size.split("x")) if a.size else None
    print(
        f"{'scene':14} {'size':>9} {'march':8} {'evals/ray':>9} {'p99':>6} {'max':>6} {'certify s':>9}  classes"
    )
    for name in a.scenes:
        scene = model.load(name)
        mesh = reference.exact_mesh(scene) or reference.build_mesh(
            scene, reference.default_res(scene)
        )
        out = {}
        for segment in (False, True):
            fr, sec = run(scene, size, mesh, segment, a.repeats)
            ev = fr.meta["truth"]["evaluations_per_ray"]
            counts = fr.meta["truth"]["counts"]
            W, H = fr.meta["size"]
            print(
                f"{scene.name:14} {f'{W}x{H}':>9} {'segment' if segment else 'ball':8} {ev['mean']:9.1f} "
                f"{ev['p99']:6.0f} {ev['max']:6d} {sec:9.2f}  {counts}"
            )
            out[segment] = fr
        b, s = out[False], out[True]
        same_class = b.extra["truth"] == s.extra["truth"]
        both = same_class & np.isfinite(b.depth) & np.isfinite(s.depth)
        dd = np.abs(b.depth[both] - s.depth[both])
        eb, es = b.extra["depth_error_bound"][both], s.extra["depth_error_bound"][both]
        moved = {
            f"{TRUTH_NAMES[i]}->{TRUTH_NAMES[j]}": int(
                np.sum((b.extra["truth"] == i) & (s.extra["truth"] == j))
            )
            for i in range(5)
            for j in range(5)
            if i != j and np.any((b.extra["truth"] == i) & (s.extra["truth"] == j))
        }
        print(
            f"{'':14} class changed at {int((~same_class).sum())} pixels {moved}; of {int(both.sum())} hits in "
            f"one class, depth identical at {int((dd == 0).sum())} (max |diff| {dd.max() if dd.size else 0:.3g}), "
            f"bound at {int(np.sum((eb == es) | (np.isnan(eb) & np.isnan(es))))}"
        )


if __name__ == "__main__":
    main()
