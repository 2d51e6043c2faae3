"""A/B kernel times of two checkouts: the new code's kernel time over the old code's, paired, so
that a change of a few percent shows on a machine whose speed drifts by more within a minute.

    python benchmarks/kernel_ab.py OLD_CHECKOUT NEW_CHECKOUT [--pairs 30] [--launches 5]
                                   [--set packet|scalar] [--only TEXT ...]

Per configuration, one resident process a checkout (`sdfbench.bench.timing.Resident`, run in the
checkout with it on ``PYTHONPATH``, the same Python) prepares the trace and warms it up; then the
two take turns, the one going first alternating, at batches of `--launches` launches, `--pairs`
times (`sdfbench.bench.timing.paired_ratio`).  A batch's time is the median of its launches'
kernel ms from OpenCL profiling events.  Prints both sides' medians and the median of the paired
ratios new / old with their IQR.  Each side must import the sdfbench of its own checkout, or the
run stops; checkouts from before the layout by stage (``sdfbench.tracers``) work too.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sdfbench.bench.timing import Resident, checkout_env, paired_ratio

CONFIGS = {  # packet: the 16-lane kernels of benchmarks/vs_embree.py; scalar: one ray a work-item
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
SCENES = Path(__file__).resolve().parent.parent / "scenes"

# The resident side: argv[1] is the configuration; it needs nothing of this checkout's sdfbench.
RESIDENT = """
import json, statistics, sys
from pathlib import Path
import sdfbench
try:
    from sdfbench.trace import prepare
except ImportError:  # a checkout from before the layout by stage
    from sdfbench.tracers import prepare
scene, size, method, kw = json.loads(sys.argv[1])
trace = prepare(sdfbench.load(Path(scene)), method, size=tuple(size), **kw)
trace.time(repeats=3, warmup=2)
READY = sdfbench.__file__

def measure(n):
    return statistics.median(trace.time(repeats=n, warmup=1))
"""


def label(scene: str, size, method: str, kw: dict) -> str:
    return f"{scene} {size[0]}x{size[1]} {method} {kw}"


def resident(checkout: Path, config: tuple) -> Resident:
    """A resident process of `checkout` serving one configuration's batches."""
    scene, size, method, kw = config
    r = Resident(
        RESIDENT,
        [json.dumps([str(SCENES / f"{scene}.toml"), size, method, kw])],
        env=checkout_env(checkout),
        cwd=checkout,  # python -c puts the working folder first on sys.path
    )
    if not Path(r.ready).resolve().is_relative_to(checkout):
        r.close()
        raise SystemExit(f"{checkout}: imported {r.ready}, another checkout's sdfbench")
    return r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--pairs", type=int, default=30, help="batches each side runs")
    ap.add_argument("--launches", type=int, default=5, help="launches a batch")
    ap.add_argument("--set", choices=sorted(CONFIGS), default="packet", help="which configurations")
    ap.add_argument(
        "--only", action="append", help="configurations whose label holds TEXT (repeatable)"
    )
    args = ap.parse_args()
    old, new = args.old.resolve(), args.new.resolve()
    for config in CONFIGS[args.set]:
        name = label(*config)
        if args.only and not any(t in name for t in args.only):
            continue
        with resident(old, config) as a, resident(new, config) as b:
            r = paired_ratio(a.batch(args.launches), b.batch(args.launches), args.pairs)
        print(f"{name}\n  old {r.a}, new {r.b}; new / old {r}", flush=True)


if __name__ == "__main__":
    main()
