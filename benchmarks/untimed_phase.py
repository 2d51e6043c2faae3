"""What the report's untimed phase (`report.html._untimed_first`) does on this machine: the
stability cases and a throw-away render of each bundled scene's section frames, each call timed,
first in one process and then in `--jobs` processes, each time with an empty PoCL cache; then the
same renders once more with the cache full (what the timed section pays after the phase).

    python benchmarks/untimed_phase.py --jobs 2

Prints each call's seconds in both runs, the work (sum of the calls) against the wall time, and
the warm renders' total.  Wall time, not kernel time: the phase is compiles and host work.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _timed(fn, *args):
    t = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t


def _calls():
    from sdfbench.bench import stress
    from sdfbench.paths import bundled_scenes
    from sdfbench.report import html
    from sdfbench.scene.model import load
    from sdfbench.truth import golden

    scenes = [load(p) for p in bundled_scenes()]
    warm = [
        (html._warm, sc, html.scene_methods(sc), golden.scaled_size(sc, html.REPORT_WIDTH), None)
        for sc in scenes
    ]
    return [(f"stress {n}", c) for n, c in zip(stress.ORDER, stress.case_calls())] + [
        (f"render {sc.name}", c) for sc, c in zip(scenes, warm)
    ]


def child(jobs: int, warm_again: bool) -> None:
    from sdfbench import workers

    names, calls = zip(*_calls())
    t = time.perf_counter()
    took = workers.run([(_timed, *c) for c in calls], jobs)
    wall = time.perf_counter() - t
    for n, s in zip(names, took):
        print(f"  {n:28} {s:6.1f} s")
    print(
        f"  {len(calls)} calls in {jobs} process(es): {sum(took):.1f} s of work in {wall:.1f} s wall"
    )
    if warm_again:
        renders = [c for n, c in zip(names, calls) if n.startswith("render")]
        print(
            f"  the renders again, PoCL's cache full, one process: {sum(_timed(*c) for c in renders):.1f} s"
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
