"""Our signed Danielsson transform (OpenCL vector propagation) against the `edt` package and
scipy, signed against signed, at 128^3 and 256^3: its speed over each, and the accuracy of ours
and of the paper's two-pass window against the exact transform.

    python benchmarks/transform.py [--repeats 5] [--breakdown]

The occupancy is a sphere off the sample centres.  Every side runs from the boolean occupancy to
the signed float32 distances on the host; the three are interleaved (`sdfbench.bench.timing`: one
warm-up each, then `--repeats` rounds).  Ours gives its wall time and its kernel time (the sum of
its launches' profiling events); `edt` and scipy their wall time, `edt` on every core as PoCL
is.  ``--breakdown``: ours stage by stage instead (kernel ms of the load, each pass, the swap and
the finish, and the idle gaps between launches; medians of `--repeats`).
"""

import argparse
import os

import numpy as np

from sdfbench.bench.timing import Timing, interleaved, timed
from sdfbench.trace import runtime as clrt
from sdfbench.trace.distance import edt_signed, exact_transform, vector_transform


def breakdown(inside, rt, repeats: int) -> dict:
    """Median kernel ms of each stage of our transform, and of the gaps between its launches."""
    vector_transform(inside, 1.0, rt)  # warm-up
    runs = []
    for _ in range(repeats):
        b = {}
        vector_transform(inside, 1.0, rt, breakdown=b)
        runs.append(b)
    return {k: Timing([r[k] for r in runs]).median for k in runs[0]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--breakdown", action="store_true", help="ours stage by stage")
    args = ap.parse_args()
    rt = clrt.runtime()
    threads = os.cpu_count()
    print(f"device: {rt.name}; edt on {threads} threads; medians (IQR) of {args.repeats} rounds")
    for n in (128, 256):
        x, y, z = np.meshgrid(*[np.arange(n) - n / 2 + 0.3] * 3, indexing="ij")
        inside = x * x + y * y + z * z < (n / 3) ** 2
        if args.breakdown:
            stages = breakdown(inside, rt, args.repeats)
            print(f"{n}^3: " + ", ".join(f"{k} {v:.1f}" for k, v in stages.items()) + " (ms)")
            continue
        kernel_ms = []

        def ours(inside=inside, kernel_ms=kernel_ms):
            ms, (_, k) = timed(vector_transform, inside, 1.0, rt)
            kernel_ms.append(k)
            return ms

        wall, peer, scipy = interleaved(
            [
                ours,
                lambda inside=inside: timed(edt_signed, inside, 1.0, threads)[0],
                lambda inside=inside: timed(exact_transform, inside, 1.0)[0],
            ],
            args.repeats,
        )
        kernel = Timing(kernel_ms[1:])  # the warm-up's left out
        mine = vector_transform(inside, 1.0, rt)[0]
        paper = vector_transform(inside, 1.0, rt, variant="paper")[0]
        exact = exact_transform(inside, 1.0)
        e, ep = np.abs(mine - exact), np.abs(paper - exact)
        ee = np.abs(edt_signed(inside, 1.0, threads) - exact)
        print(
            f"{n}^3: ours {wall} wall, {kernel} kernels; edt {peer}; scipy {scipy}\n"
            f"  speed-up: over edt {peer.median / wall.median:.2f}x (kernels "
            f"{peer.median / kernel.median:.2f}x), over scipy {scipy.median / wall.median:.1f}x\n"
            f"  error (voxels): ours max {e.max():.3f} mean {e.mean():.2e}, paper max "
            f"{ep.max():.2f} mean {ep.mean():.3f}, edt max {ee.max():.1e}",
            flush=True,
        )


if __name__ == "__main__":
    main()
