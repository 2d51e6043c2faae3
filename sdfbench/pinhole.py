"""The pinhole camera's formula (DESIGN.md, Camera) as a leaf: `sdfbench.scene.camera.Camera`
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
