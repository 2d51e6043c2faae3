"""The step rules against plain sphere tracing: relaxed tracing (the fixed rule at omega 1.6, the
planar rule at 1.6 and 1.9) and segment tracing (the segment's Lipschitz bound and the ball's)
take fewer evaluations of f a ray on every bundled scene with an analytic bound, at hit masks
that differ from sphere tracing's only where a ray runs out of budget.

    python benchmarks/step_rules.py [--size WxH] [--repeats 9] [SCENE ...]

Per scene (at its golden size unless ``--size``) and configuration: mean and p99 evaluations per
ray (segment tracing counts each bound evaluation too), kernel ms (the median of `--repeats`
interleaved launches after warm-up, profiling events; scalar kernels, and 16 lanes where the
method has a packet form), and the hit-mask differences against sphere tracing at the scene's
budget (with how many of them are rays where either side ran out of budget) and at a budget no ray
exhausts.
"""

import argparse
import warnings

import numpy as np

import sdfbench
from sdfbench import paths, trace
from sdfbench.bench.timing import interleaved
from sdfbench.frame import BUDGET
from sdfbench.truth import golden

CONFIGS = (
    ("sphere", {}),
    ("relaxed", {"relax_rule": "fixed", "omega": 1.6}),
    ("relaxed", {"relax_rule": "planar", "omega": 1.6}),
    ("relaxed", {"relax_rule": "planar", "omega": 1.9}),
    ("segment", {}),
    ("segment", {"seg_bound": "ball"}),
    ("sphere", {"lanes": 16}),
    ("segment", {"lanes": 16}),
)
UNLIMITED = 50_000  # steps: no bundled scene's ray needs as many


def label(method: str, kw: dict) -> str:
    return (
        method
        + "".join(f" {v}" for k, v in kw.items() if k != "lanes")
        + (" x16" if kw.get("lanes") else "")
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", help="bundled scene names (default: all)")
    ap.add_argument("--size", help="WxH (default: each scene's golden size)")
    ap.add_argument("--repeats", type=int, default=9)
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    scene_paths = [paths.bundled_scene(s) for s in a.scenes] or paths.bundled_scenes()
    print(
        "| scene | method | mean steps | p99 | kernel ms (IQR) | mask vs sphere (budget rays) "
        "| mask, no budget |"
    )
    print("|---|---|---|---|---|---|---|")
    for p in scene_paths:
        sc = sdfbench.load(p)
        if "analytic" not in sc.supports:
            continue
        size = tuple(int(v) for v in a.size.split("x")) if a.size else golden.golden_size(sc)
        traces = [trace.prepare(sc, m, size=size, **kw) for m, kw in CONFIGS]
        times = interleaved([lambda t=t: t.time(repeats=1, warmup=0)[0] for t in traces], a.repeats)
        base = trace.render(sc, "sphere", size=size)
        base_u = trace.render(sc, "sphere", size=size, max_steps=UNLIMITED)
        for (m, kw), t, tr in zip(CONFIGS, times, traces):
            fr = tr.run()
            fu = trace.render(sc, m, size=size, max_steps=UNLIMITED, **kw)
            diff = fr.hit != base.hit
            budget = diff & ((fr.status == BUDGET) | (base.status == BUDGET))
            s = fr.steps[fr.steps > 0]
            print(
                f"| {sc.name} | {label(m, kw)} | {s.mean():.1f} | {np.percentile(s, 99):.0f} | "
                f"{t} | {diff.mean():.3%} ({int(budget.sum())}) | "
                f"{(fu.hit != base_u.hit).mean():.3%} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
