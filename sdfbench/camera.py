"""The pinhole camera of DESIGN.md, in numpy (float64); `kernels/common.cl` has the same formula."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np


def _normalize(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


@dataclass(frozen=True)
class Camera:
    eye: tuple
    target: tuple
    up: tuple = (0.0, 1.0, 0.0)
    fov_y: float = 45.0
    size: tuple = (640, 480)  # (width, height)

    @property
    def width(self) -> int:
        return self.size[0]

    @property
    def height(self) -> int:
        return self.size[1]

    def with_size(self, size) -> "Camera":
        return replace(self, size=tuple(int(s) for s in size)) if size else self

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """fwd, right, up' (float64 (3,)): right-handed, as gluLookAt."""
        fwd = _normalize(np.subtract(self.target, self.eye))
        right = _normalize(np.cross(fwd, self.up))
        return fwd, right, np.cross(right, fwd)

    def cl_args(self) -> np.ndarray:
        """(16,) float64: eye, fwd, right, up', tan(fov/2), aspect, W, H (kernel argument order)."""
        fwd, right, up = self.basis()
        t = math.tan(math.radians(self.fov_y) / 2)
        return np.concatenate([self.eye, fwd, right, up, [t, self.width / self.height,
                                                           self.width, self.height]])

    def rays(self, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
        """origins, directions : (H, W, 3) arrays of `dtype`; directions are unit."""
        W, H = self.size
        fwd, right, up = self.basis()
        t = math.tan(math.radians(self.fov_y) / 2)
        sx = (2 * (np.arange(W) + 0.5) / W - 1) * t * (W / H)
        sy = (1 - 2 * (np.arange(H) + 0.5) / H) * t
        d = fwd + sx[None, :, None] * right + sy[:, None, None] * up
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        o = np.broadcast_to(np.asarray(self.eye, float), d.shape)
        return o.astype(dtype), d.astype(dtype)


def zbuffer_to_t(z: np.ndarray, camera: Camera, *, ndc: bool = False, near: float = None,
                 far: float = None) -> np.ndarray:
    """Convert another renderer's depth buffer to the ray parameter t (distance from the eye).

    Parameters
    ----------
    z : (H, W) float
        View-space depth along fwd (positive), or with ``ndc=True`` an OpenGL NDC depth in
        [-1, 1] together with `near` and `far`.  Non-finite or background values stay inf.
    camera : Camera
        The camera that made the image (same pixel convention, row 0 at the top).

    Returns
    -------
    t : (H, W) float32
    """
    z = np.asarray(z, float)
    if ndc:
        if near is None or far is None:
            raise ValueError("ndc=True needs near and far")
        z = 2 * near * far / (far + near - z * (far - near))
    _, d = camera.rays()
    fwd, _, _ = camera.basis()
    cos = d @ fwd  # t = z / cos(angle between the ray and fwd)
    t = z / cos
    return np.where(np.isfinite(t) & (t > 0), t, np.inf).astype(np.float32)
