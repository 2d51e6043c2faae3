"""Summary statistics of per-pixel errors, shared by the comparison and the ground truth."""

from __future__ import annotations

import numpy as np

from .metric_keys import STATS


def stats(a: np.ndarray, keys=STATS) -> dict:
    """{key: value} over the finite values of `a` (any shape); every value None when there are none.
    `keys` from ``p50, p95, p99, max, mean``."""
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {k: None for k in keys}
    f = {
        "p50": lambda: np.percentile(a, 50),
        "p95": lambda: np.percentile(a, 95),
        "p99": lambda: np.percentile(a, 99),
        "max": a.max,
        "mean": a.mean,
    }
    return {k: float(f[k]()) for k in keys}
