"""Signed distance transforms at 128^3 and 256^3, in one run: ours (OpenCL vector propagation,
kernel time from profiling events) beside the edt package (signed: two calls, 2 threads) and
scipy (two calls), and the accuracy of ours and of the paper's two-pass window against exact.

    python benchmarks/transform.py
"""
import time

import numpy as np

from sdfbench import clrt
from sdfbench.distance import edt_signed, exact_transform, vector_transform


def main():
    rt = clrt.runtime()
    print(f"device: {rt.name}")
    for n in (128, 256):
        x, y, z = np.meshgrid(*[np.arange(n) - n / 2 + 0.3] * 3, indexing="ij")
        inside = x * x + y * y + z * z < (n / 3) ** 2  # a sphere, off the sample centres
        vector_transform(inside, 1.0, rt)  # warm-up (build)
        t = time.perf_counter()
        ours, kernel_ms = vector_transform(inside, 1.0, rt)
        ours_s = time.perf_counter() - t
        t = time.perf_counter()
        peer = edt_signed(inside, 1.0)
        edt_s = time.perf_counter() - t
        t = time.perf_counter()
        exact = exact_transform(inside, 1.0)
        scipy_s = time.perf_counter() - t
        paper, _ = vector_transform(inside, 1.0, rt, variant="paper")
        e, ep = np.abs(ours - exact), np.abs(paper - exact)
        print(f"{n}^3: ours {ours_s:.2f} s (kernels {kernel_ms / 1e3:.2f} s), edt {edt_s:.2f} s, scipy {scipy_s:.2f} s; "
              f"ours/edt {ours_s / edt_s:.1f}x slower, ours/scipy {ours_s / scipy_s:.2f}x; "
              f"error (voxels) ours max {e.max():.3f} mean {e.mean():.2e}, paper max {ep.max():.2f} mean {ep.mean():.3f}, "
              f"edt vs scipy max {np.abs(peer - exact).max():.1e}")


if __name__ == "__main__":
    main()
