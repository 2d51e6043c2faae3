"""Segment tracing against sphere tracing and relaxed tracing on every bundled scene with an
analytic bound, at the golden size: mean and p99 evaluations per ray (segment tracing counts each
bound evaluation too), kernel ms (median of 9 interleaved launches after warm-up, scalar kernels,
and 16 lanes where the method has a packet form), and the hit-mask differences against sphere
tracing at the scene's budget and at a budget no ray exhausts (the same hit test, d < eps).

    python benchmarks/segment_tracing.py [--size WxH] [SCENE ...]
"""

import argparse
import glob
import warnings

import numpy as np

import sdfbench
from sdfbench import trace
from sdfbench.frame import BUDGET
from sdfbench.truth import golden

CONFIGS = (
    ("sphere", {}),
    ("relaxed", {"relax_rule": "fixed"}),
    ("relaxed", {"relax_rule": "planar", "omega": 1.9}),
    ("segment", {}),
    ("segment", {"seg_bound": "ball"}),
)
PACKET = (("sphere", {"lanes": 16}), ("segment", {"lanes": 16}))
UNLIMITED = 50_000  # steps: no bundled scene's ray needs as many
REPEATS = 9


def label(method, kw):
    return (
        method
        + "".join(f" {v}" for k, v in kw.items() if k != "lanes")
        + (" x16" if kw.get("lanes") else "")
    )


def interleaved_ms(traces):
    """Median kernel ms of each prepared trace, launched in turn REPEATS times after one warm-up."""
    for t in traces:
        t.time(repeats=1, warmup=1)
    runs = [[t.time(repeats=1, warmup=0)[0] for t in traces] for _ in range(REPEATS)]
    return [float(np.median(col)) for col in zip(*runs)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*")
    ap.add_argument("--size", help="WxH (default: each scene's golden size)")
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    paths = [f"scenes/{s}.toml" for s in a.scenes] or sorted(glob.glob("scenes/*.toml"))
    print(
        "| scene | method | mean steps | p99 | kernel ms | mask vs sphere (budget rays) | mask, no budget |"
    )
    print("|---|---|---|---|---|---|---|")
    for p in paths:
        sc = sdfbench.load(p)
        if "analytic" not in sc.supports:
            continue
        size = tuple(int(v) for v in a.size.split("x")) if a.size else golden.golden_size(sc)
        configs = CONFIGS + PACKET
        ms = interleaved_ms([trace.prepare(sc, m, size=size, **kw) for m, kw in configs])
        base = trace.render(sc, "sphere", size=size)
        base_u = trace.render(sc, "sphere", size=size, max_steps=UNLIMITED)
        for (m, kw), t in zip(configs, ms):
            fr = trace.render(sc, m, size=size, **kw)
            fu = trace.render(sc, m, size=size, max_steps=UNLIMITED, **kw)
            diff = fr.hit != base.hit
            budget = diff & ((fr.status == BUDGET) | (base.status == BUDGET))
            s = fr.steps[fr.steps > 0]
            print(
                f"| {sc.name} | {label(m, kw)} | {s.mean():.1f} | {np.percentile(s, 99):.0f} | {t:.2f} | "
                f"{diff.mean():.3%} ({int(budget.sum())}) | {(fu.hit != base_u.hit).mean():.3%} |"
            )


if __name__ == "__main__":
    main()
