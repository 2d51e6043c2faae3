"""Steps per ray of relaxed sphere tracing's step rules against plain sphere tracing on every
bundled scene that has an analytic bound, at the golden size, with hit-mask differences (and how
many of them are rays where one side ran out of budget) and kernel ms (median of 9 launches after
warm-up, scalar kernels: relaxed has no packet form).

    python benchmarks/relaxed_rules.py
"""

import glob
import warnings

import numpy as np

import sdfbench
from sdfbench import trace
from sdfbench.frame import BUDGET
from sdfbench.truth import golden

RULES = (("fixed", 1.6), ("planar", 1.6), ("planar", 1.9))


def mean_steps(fr):
    return float(fr.steps[fr.steps > 0].mean())


def kernel_ms(sc, method, size, **kw):
    return float(np.median(trace.prepare(sc, method, size=size, **kw).time(repeats=9, warmup=2)))


def main():
    warnings.simplefilter("ignore")
    print(
        f"{'scene':16} {'sphere':>7}  {'ms':>8}  "
        + "  ".join(f"{r} {o}".rjust(34) for r, o in RULES)
    )
    for p in sorted(glob.glob("scenes/*.toml")):
        sc = sdfbench.load(p)
        if "analytic" not in sc.supports:
            continue
        size = golden.golden_size(sc)
        base = trace.render(sc, "sphere", size=size)
        cells = [f"{kernel_ms(sc, 'sphere', size):.2f} ms"]
        for rule, omega in RULES:
            fr = trace.render(sc, "relaxed", size=size, relax_rule=rule, omega=omega)
            diff = fr.hit != base.hit
            budget = diff & ((fr.status == BUDGET) | (base.status == BUDGET))
            ms = kernel_ms(sc, "relaxed", size, relax_rule=rule, omega=omega)
            cells.append(
                f"{mean_steps(fr):6.1f} ({mean_steps(fr) / mean_steps(base) - 1:+4.0%}) {ms:.2f} ms "
                f"mask {int(diff.sum())}/{int(budget.sum())}b"
            )
        print(
            f"{sc.name:16} {mean_steps(base):7.1f}  {cells[0]:>8}  "
            + "  ".join(c.rjust(34) for c in cells[1:])
        )


if __name__ == "__main__":
    main()
