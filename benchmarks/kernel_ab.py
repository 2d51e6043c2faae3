"""A/B kernel times of two checkouts, interleaved, for a change that must not change speed.

    python benchmarks/kernel_ab.py OLD_CHECKOUT NEW_CHECKOUT [--rounds 4] [--set packet|scalar]
    python benchmarks/kernel_ab.py OLD_CHECKOUT NEW_CHECKOUT --batches 40 [--set packet|scalar]

Each round runs one process per checkout (``PYTHONPATH=CHECKOUT``, the same venv), alternating,
and each process measures a few configurations: kernel medians of 20 launches after 3 warm-ups,
from OpenCL profiling events.  Prints, per configuration, every round's median for both, their
medians, the largest IQR and the ratio new / old.  Works with checkouts from before the layout by
stage (``sdfbench.tracers``) and after it (``sdfbench.trace``).

``--batches N`` pairs finer, for changes of a few percent on a machine whose speed drifts by more
within a minute: per configuration, one process per checkout stays up, and the two take turns
(alternating which goes first) at batches of 5 launches, N times; it prints the median of the N
ratios new / old and their interquartile range (5% changes showed as ratios with an IQR of about
0.02, where the rounds' medians moved by 10%).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

CONFIGS = {  # packet: the 16-lane kernels of the speed goals; scalar: one ray a work-item
    "packet": (
        ("sphere", (1024, 1024), "sphere", {"lanes": 16}),
        ("blobs", (640, 512), "sphere", {"lanes": 16}),
        ("blobs", (640, 512), "grid", {"res": 128, "iters": 20, "lanes": 16}),
        ("blobs", (640, 512), "grid", {"res": 64, "iters": 10, "resumes": 4, "lanes": 16}),
    ),
    "scalar": (
        ("blobs", (320, 256), "grid", {"res": 64, "iters": 10, "resumes": 4}),
        ("blobs", (320, 256), "sphere", {"landing": "secant"}),
        ("blob-field", (320, 256), "grid", {"res": 64, "iters": 10, "resumes": 4}),
        ("sphere", (640, 512), "sphere", {}),
    ),
}


def prepared(scenes_dir: Path, scene: str, size, method: str, kw: dict):
    """One configuration's `Trace`, from whichever layout the checkout on the path has."""
    import sdfbench

    try:
        from sdfbench.trace import prepare
    except ImportError:
        from sdfbench.tracers import prepare
    return prepare(
        sdfbench.load(Path(scenes_dir) / f"{scene}.toml"), method, size=tuple(size), **kw
    )


def measure(scenes_dir: Path, which: str = "packet") -> dict:
    import numpy as np

    out = {}
    for scene, size, method, kw in CONFIGS[which]:
        tr = prepared(scenes_dir, scene, size, method, kw)
        q1, med, q3 = np.percentile(tr.time(repeats=20, warmup=3), [25, 50, 75])
        out[f"{scene} {size[0]}x{size[1]} {method} {kw}"] = (float(med), float(q3 - q1))
    return out


# the --batches mode's resident process: argv[1] this folder, argv[2] the configuration
SERVER = """
import json, statistics, sys
sys.path.insert(0, sys.argv[1])
import sdfbench
from kernel_ab import prepared
tr = prepared(*json.loads(sys.argv[2]))
tr.time(repeats=3, warmup=2)
print(sdfbench.__file__, flush=True)
for line in sys.stdin:
    print(json.dumps(statistics.median(tr.time(repeats=int(line), warmup=1))), flush=True)
"""


def paired(old: Path, new: Path, scenes: Path, which: str, batches: int) -> None:
    """The --batches mode: per configuration, two resident processes taking turns."""
    for scene, size, method, kw in CONFIGS[which]:
        procs = []
        for checkout in (old, new):
            p = subprocess.Popen(
                [
                    sys.executable,
                    "-c",
                    SERVER,
                    str(Path(__file__).parent),
                    json.dumps([str(scenes), scene, size, method, kw]),
                ],
                env=dict(os.environ, PYTHONPATH=str(checkout)),
                cwd=checkout,
                text=True,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
            )
            if not Path(p.stdout.readline().strip()).resolve().is_relative_to(checkout):
                raise SystemExit(f"{checkout}: imported another checkout's sdfbench")
            procs.append(p)
        times = ([], [])
        for b in range(batches):
            for j in (0, 1) if b % 2 == 0 else (1, 0):
                procs[j].stdin.write("5\n")
                procs[j].stdin.flush()
                times[j].append(json.loads(procs[j].stdout.readline()))
        for p in procs:
            p.stdin.close()
            p.wait()
        r = sorted(n / o for o, n in zip(*times))
        q = len(r) // 4
        print(
            f"{scene} {size[0]}x{size[1]} {method} {kw}\n  old {statistics.median(times[0]):.2f} ms, new "
            f"{statistics.median(times[1]):.2f} ms; new/old {statistics.median(r):.3f} (IQR {r[q]:.3f}-{r[-q - 1]:.3f}, "
            f"{batches} batches)"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--set", choices=sorted(CONFIGS), default="packet", help="which configurations")
    ap.add_argument(
        "--batches", type=int, default=0, help="pair by batches of launches in resident processes"
    )
    args = ap.parse_args()
    scenes = Path(__file__).resolve().parent.parent / "scenes"
    if args.batches:
        return paired(
            Path(args.old).resolve(), Path(args.new).resolve(), scenes, args.set, args.batches
        )
    runs = {"old": [], "new": []}
    for _ in range(args.rounds):
        for which in ("old", "new"):
            checkout = Path(getattr(args, which)).resolve()
            env = dict(os.environ, PYTHONPATH=str(checkout))
            code = (
                f"import json, sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import sdfbench; "
                f"from kernel_ab import measure; from pathlib import Path; "
                f"print(sdfbench.__file__); print(json.dumps(measure(Path({str(scenes)!r}), {args.set!r})))"
            )
            # run in the checkout: `python -c` puts the working directory first on sys.path, so from
            # another checkout's root that one's package would be imported instead (it was)
            r = subprocess.run(
                [sys.executable, "-c", code],
                env=env,
                cwd=checkout,
                capture_output=True,
                text=True,
                check=True,
            )
            lines = r.stdout.strip().splitlines()
            if not Path(lines[-2]).resolve().is_relative_to(checkout):
                raise SystemExit(f"{which}: imported {lines[-2]}, not the checkout {checkout}")
            runs[which].append(json.loads(lines[-1]))
    for key in runs["old"][0]:
        o = [r[key][0] for r in runs["old"]]
        n = [r[key][0] for r in runs["new"]]
        iqr = max(r[key][1] for r in runs["old"] + runs["new"])
        print(
            f"{key}\n  old {' '.join(f'{v:.2f}' for v in o)}  new {' '.join(f'{v:.2f}' for v in n)} ms; "
            f"medians {statistics.median(o):.2f} / {statistics.median(n):.2f}, largest IQR {iqr:.2f}, "
            f"new/old {statistics.median(n) / statistics.median(o):.3f}"
        )


if __name__ == "__main__":
    main()
