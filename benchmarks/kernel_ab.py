"""A/B kernel times of two checkouts, interleaved, for a change that must not change speed.

    python benchmarks/kernel_ab.py OLD_CHECKOUT NEW_CHECKOUT [--rounds 4] [--set packet|scalar]

Each round runs one process per checkout (``PYTHONPATH=CHECKOUT``, the same venv), alternating,
and each process measures a few configurations: kernel medians of 20 launches after 3 warm-ups,
from OpenCL profiling events.  Prints, per configuration, every round's median for both, their
medians, the largest IQR and the ratio new / old.  Works with checkouts from before the layout by
stage (``sdfbench.tracers``) and after it (``sdfbench.trace``).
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
    "packet": (("sphere", (1024, 1024), "sphere", {"lanes": 16}),
               ("blobs", (640, 512), "sphere", {"lanes": 16}),
               ("blobs", (640, 512), "grid", {"res": 128, "iters": 20, "lanes": 16}),
               ("blobs", (640, 512), "grid", {"res": 64, "iters": 10, "resumes": 4, "lanes": 16})),
    "scalar": (("blobs", (320, 256), "grid", {"res": 64, "iters": 10, "resumes": 4}),
               ("blobs", (320, 256), "sphere", {"landing": "secant"}),
               ("blob-field", (320, 256), "grid", {"res": 64, "iters": 10, "resumes": 4}),
               ("sphere", (640, 512), "sphere", {})),
}


def measure(scenes_dir: Path, which: str = "packet") -> dict:
    import numpy as np
    import sdfbench
    try:
        from sdfbench.trace import prepare
    except ImportError:
        from sdfbench.tracers import prepare
    out = {}
    for scene, size, method, kw in CONFIGS[which]:
        tr = prepare(sdfbench.load(scenes_dir / f"{scene}.toml"), method, size=size, **kw)
        q1, med, q3 = np.percentile(tr.time(repeats=20, warmup=3), [25, 50, 75])
        out[f"{scene} {size[0]}x{size[1]} {method} {kw}"] = (float(med), float(q3 - q1))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--set", choices=sorted(CONFIGS), default="packet", help="which configurations")
    args = ap.parse_args()
    scenes = Path(__file__).resolve().parent.parent / "scenes"
    runs = {"old": [], "new": []}
    for _ in range(args.rounds):
        for which in ("old", "new"):
            checkout = Path(getattr(args, which)).resolve()
            env = dict(os.environ, PYTHONPATH=str(checkout))
            code = f"import json, sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import sdfbench; " \
                   f"from kernel_ab import measure; from pathlib import Path; " \
                   f"print(sdfbench.__file__); print(json.dumps(measure(Path({str(scenes)!r}), {args.set!r})))"
            # run in the checkout: `python -c` puts the working directory first on sys.path, so from
            # another checkout's root that one's package would be imported instead (it was)
            r = subprocess.run([sys.executable, "-c", code], env=env, cwd=checkout, capture_output=True, text=True,
                               check=True)
            lines = r.stdout.strip().splitlines()
            if not Path(lines[-2]).resolve().is_relative_to(checkout):
                raise SystemExit(f"{which}: imported {lines[-2]}, not the checkout {checkout}")
            runs[which].append(json.loads(lines[-1]))
    for key in runs["old"][0]:
        o = [r[key][0] for r in runs["old"]]
        n = [r[key][0] for r in runs["new"]]
        iqr = max(r[key][1] for r in runs["old"] + runs["new"])
        print(f"{key}\n  old {' '.join(f'{v:.2f}' for v in o)}  new {' '.join(f'{v:.2f}' for v in n)} ms; "
              f"medians {statistics.median(o):.2f} / {statistics.median(n):.2f}, largest IQR {iqr:.2f}, "
              f"new/old {statistics.median(n) / statistics.median(o):.3f}")


if __name__ == "__main__":
    main()
