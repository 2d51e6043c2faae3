"""What the report's untimed phase costs on this machine: the stability cases and a throw-away
render of each bundled scene's section frames (what `sdfbench report` runs in worker processes
before it times anything), each call timed, first in one process and then in `--jobs` processes,
each time with an empty PoCL cache; then the same renders once more with the cache full (what the
timed section pays after the phase).

    python tools/untimed_phase.py --jobs 2

Prints each call's seconds in both runs, the work (the sum of the calls) against the wall time,
and the warm renders' total.  Wall time, not kernel time: the phase is compiles and host work.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

from sdfbench.bench.timing import timed, wall_ms

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _calls():
    from sdfbench.bench import stress
    from sdfbench.paths import bundled_scenes
    from sdfbench.report import html
    from sdfbench.scene.model import load
    from sdfbench.truth import golden

    scenes = [load(p) for p in bundled_scenes()]
    renders = [
        (html.warm, sc, html.scene_methods(sc), golden.scaled_size(sc, html.REPORT_WIDTH))
        for sc in scenes
    ]
    return [(f"stress {n}", c) for n, c in zip(stress.ORDER, stress.case_calls())] + [
        (f"render {sc.name}", c) for sc, c in zip(scenes, renders)
    ]


def child(jobs: int, warm_again: bool) -> None:
    from sdfbench import workers

    names, calls = zip(*_calls())
    wall, took = timed(workers.run, [(wall_ms, *c) for c in calls], jobs)
    for n, ms in zip(names, took):
        print(f"  {n:28} {ms / 1e3:6.1f} s")
    print(
        f"  {len(calls)} calls in {jobs} process(es): {sum(took) / 1e3:.1f} s of work in "
        f"{wall / 1e3:.1f} s wall"
    )
    if warm_again:
        renders = [c for n, c in zip(names, calls) if n.startswith("render")]
        print(
            "  the renders again, PoCL's cache full, one process: "
            f"{sum(wall_ms(*c) for c in renders) / 1e3:.1f} s"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        return child(args.child, args.child > 1)
    for jobs in (1, args.jobs):
        with (
            tempfile.TemporaryDirectory(prefix="sdfbench-pocl-") as pocl,
            tempfile.TemporaryDirectory(prefix="sdfbench-cache-") as cache,
        ):
            print(f"{jobs} process(es), empty PoCL cache:", flush=True)
            env = {**os.environ, "POCL_CACHE_DIR": pocl, "SDFBENCH_CACHE": cache}
            subprocess.run(
                [sys.executable, __file__, "--child", str(jobs)], env=env, check=True, cwd=ROOT
            )


if __name__ == "__main__":
    main()
