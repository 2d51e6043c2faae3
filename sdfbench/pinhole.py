"""The pinhole camera's formula (docs/design.md, Camera) as a leaf: `sdfbench.scene.camera.Camera`
uses it for its rays, and the comparison for the reference's ray directions (from the camera a
reference records in its ``meta``), so the two cannot differ."""

from __future__ import annotations

import math

import numpy as np


def _normalize(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def basis(eye, target, up) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """fwd, right, up' (float64 (3,)): right-handed, as gluLookAt."""
    fwd = _normalize(np.subtract(target, eye))
    right = _normalize(np.cross(fwd, up))
    return fwd, right, np.cross(right, fwd)


def directions(eye, target, up, fov_y: float, size) -> np.ndarray:
    """(H, W, 3) float64 unit ray directions of pixel centres, row 0 at the top."""
    W, H = size
    fwd, right, upp = basis(eye, target, up)
    t = math.tan(math.radians(fov_y) / 2)
    sx = (2 * (np.arange(W) + 0.5) / W - 1) * t * (W / H)
    sy = (1 - 2 * (np.arange(H) + 0.5) / H) * t
    d = fwd + sx[None, :, None] * right + sy[:, None, None] * upp
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def clip_to_bounds(bounds, o, d):
    """(t0, t1, ok) of rays o + t d, (..., 3) float64, against the box bounds = (lo, hi): t0 the
    entry (0 for an eye inside), t1 the exit, ok where the ray meets the box ahead of the eye.
    An axis-parallel ray is inside a slab for all t or for none (0 / 0 is NaN, which the max and
    min skip)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (bounds[0] - o) / d, (bounds[1] - o) / d
    t0 = np.nanmax(np.minimum(ta, tb), -1)
    t1 = np.nanmin(np.maximum(ta, tb), -1)
    ok = t1 >= np.maximum(t0, 0)
    return np.maximum(t0, 0), t1, ok
