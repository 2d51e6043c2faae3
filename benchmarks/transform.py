"""Signed distance transforms at 128^3 and 256^3, in one run: ours (OpenCL vector propagation)
beside the edt package (signed: two calls, 2 threads) and scipy (two calls), signed against signed,
and the accuracy of ours and of the paper's two-pass window against exact.

Times are wall-clock medians of 5 runs (scipy: 3) after one warm-up, each from the boolean
occupancy to the signed float32 distances on the host; ours also gives the median of its kernel
time from OpenCL profiling events.  ``--breakdown``: ours stage by stage instead (kernel ms of
the load, each pass, the swap and the finish, and the idle gaps between launches; medians of 5).

    python benchmarks/transform.py [--breakdown]
"""

import argparse
import statistics
import time

import numpy as np

from sdfbench.trace import runtime as clrt
from sdfbench.trace.distance import edt_signed, exact_transform, vector_transform


def median_s(fn, repeats):
    """Median wall seconds of `repeats` calls after a warm-up, and the last call's result."""
    fn()  # warm-up (program build, caches)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def ours(inside, rt, repeats=5):
    """Median wall seconds and median kernel milliseconds (profiling events) of our transform."""
    kernel_ms = []

    def run():
        d, ms = vector_transform(inside, 1.0, rt)
        kernel_ms.append(ms)
        return d

    wall, d = median_s(run, repeats)
    return wall, d, statistics.median(kernel_ms[1:])


def breakdown(inside, rt, repeats=5):
    """Median kernel ms of each stage of our transform, and of the gaps between its launches."""
    vector_transform(inside, 1.0, rt)  # warm-up
    runs = []
    for _ in range(repeats):
        b = {}
        vector_transform(inside, 1.0, rt, breakdown=b)
        runs.append(b)
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--breakdown", action="store_true", help="ours stage by stage")
    args = ap.parse_args()
    rt = clrt.runtime()
    print(f"device: {rt.name}")
    for n in (128, 256):
        x, y, z = np.meshgrid(*[np.arange(n) - n / 2 + 0.3] * 3, indexing="ij")
        inside = x * x + y * y + z * z < (n / 3) ** 2  # a sphere, off the sample centres
        if args.breakdown:
            print(
                f"{n}^3: "
                + ", ".join(f"{k} {v:.1f}" for k, v in breakdown(inside, rt).items())
                + " (ms)"
            )
            continue
        ours_s, mine, kernel_ms = ours(inside, rt)
        edt_s, peer = median_s(lambda inside=inside: edt_signed(inside, 1.0), 5)
        scipy_s, exact = median_s(lambda inside=inside: exact_transform(inside, 1.0), 3)
        paper, _ = vector_transform(inside, 1.0, rt, variant="paper")
        e, ep = np.abs(mine - exact), np.abs(paper - exact)
        print(
            f"{n}^3: ours {ours_s:.3f} s (kernels {kernel_ms / 1e3:.3f} s), edt {edt_s:.3f} s, scipy {scipy_s:.2f} s; "
            f"speed-up over edt {edt_s / ours_s:.2f}x, over scipy {scipy_s / ours_s:.1f}x; "
            f"error (voxels) ours max {e.max():.3f} mean {e.mean():.2e}, paper max {ep.max():.2f} mean {ep.mean():.3f}, "
            f"edt vs scipy max {np.abs(peer - exact).max():.1e}"
        )


if __name__ == "__main__":
    main()
