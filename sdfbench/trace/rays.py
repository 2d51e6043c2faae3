"""The rays every kernel marches, computed on the host in float64: per pixel the ray's entry into
the scene bounds, its direction, the entry's distance from the eye and its length inside the bounds.

A kernel marches t from 0 at the entry and reports t0 + t.  A hit far from the eye is then the entry
plus a short t d, not eye + t d in float32, whose rounding (2^-24 t per coordinate: 6e-4 at t = 1e4)
would swamp a small object's normals and depth.
"""

from __future__ import annotations

import numpy as np

from ..pinhole import clip_to_bounds
from ..scene.model import Scene

# Per pixel: entry x, y, z; direction x, y, z (unit); t0 (the entry's t from the eye); length (the
# interval inside the bounds and within t_max; negative: the ray misses them).  Row-major pixels.
RAY_FIELDS = ("ex", "ey", "ez", "dx", "dy", "dz", "t0", "length")
RAY_STRIDE = len(RAY_FIELDS)


def ray_buffer(scene: Scene, size, t_max: float, dtype) -> np.ndarray:
    """(H * W * RAY_STRIDE,) `dtype`: the camera's rays at `size`, clipped to the bounds and to
    t_max in float64, then rounded once."""
    o, d = scene.camera.with_size(size).rays()
    t0, t1, ok = clip_to_bounds(scene.bounds, o, d)  # an eye inside the bounds: t0 = 0, the eye
    t1 = np.minimum(t1, t_max)
    length = np.where(ok & (t1 >= t0), t1 - t0, -1.0)
    out = np.concatenate([o + t0[..., None] * d, d, t0[..., None], length[..., None]], -1)
    out[length < 0, :3] = o[length < 0]  # a missing ray's fields other than length are not read
    out[length < 0, 6] = 0.0
    return np.ascontiguousarray(out, dtype=dtype).ravel()
