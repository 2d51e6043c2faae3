"""A/B wall time of two shell commands: the second's time over the first's, paired, for whole
jobs whose speed matters (the test suite, a report) on a machine whose speed drifts between runs.

    python benchmarks/command_ab.py "COMMAND_A" "COMMAND_B" [--pairs 4] [--warmup 0]

The two commands take turns `--pairs` times, the one going first alternating, after `--warmup`
runs of each (`sdfbench.bench.timing.paired_ratio` of `command_ms`).  For example the test suite
of two checkouts, each with its own venv:

    python benchmarks/command_ab.py "cd ../old && .venv/bin/python -m pytest -q" \\
        "cd ../new && .venv/bin/python -m pytest -q" --pairs 2

Prints each pair's seconds, both medians and the median of the paired ratios B / A with their IQR.
A command that fails stops the run with the end of its stderr.
"""

from __future__ import annotations

import argparse
import subprocess
import sys

from sdfbench.bench.timing import command_ms, paired_ratio


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", help="command A (run in the shell)")
    ap.add_argument("b", help="command B")
    ap.add_argument("--pairs", type=int, default=4)
    ap.add_argument("--warmup", type=int, default=0, help="runs of each before the pairs")
    args = ap.parse_args()
    try:
        r = paired_ratio(
            lambda: command_ms(args.a), lambda: command_ms(args.b), args.pairs, args.warmup
        )
    except subprocess.CalledProcessError as e:
        sys.exit(f"`{e.cmd}` exited {e.returncode}:\n{e.stderr}")
    for i, (x, y) in enumerate(zip(r.a.samples, r.b.samples)):
        print(f"pair {i + 1}: A {x / 1e3:.1f} s, B {y / 1e3:.1f} s")
    print(f"A {r.a.median / 1e3:.1f} s, B {r.b.median / 1e3:.1f} s; B / A {r}")


if __name__ == "__main__":
    main()
