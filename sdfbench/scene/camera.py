"""The pinhole camera of docs/design.md, in numpy (float64); `trace/kernels/common.cl` has the same
formula, reading the buffer `Camera.cl_args` writes through the offsets of `CL_LAYOUT` (generated
into every program as ``CAM_*`` macros, so the two cannot disagree on the layout)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .. import pinhole

# The camera buffer of the kernels: name -> (offset, length).  One definition: `Camera.cl_args`
# fills it, and the program assembly writes it as ``#define CAM_<NAME> <offset>``.
# lo, hi, t_max: the scene bounds and the ray length, for the kernels that make their camera rays
# (common.cl's make_ray, `sdfbench.trace.rays.ray_mode`).
CL_LAYOUT = {
    "eye": (0, 3),
    "fwd": (3, 3),
    "right": (6, 3),
    "up": (9, 3),
    "tan_half_fov": (12, 1),
    "aspect": (13, 1),
    "w": (14, 1),
    "h": (15, 1),
    "lo": (16, 3),
    "hi": (19, 3),
    "t_max": (22, 1),
}
CL_SIZE = sum(n for _, n in CL_LAYOUT.values())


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
        """fwd, right, up' (float64 (3,)): right-handed, as gluLookAt (`sdfbench.pinhole`)."""
        return pinhole.basis(self.eye, self.target, self.up)

    def cl_args(self, bounds=None, t_max: float = math.inf) -> np.ndarray:
        """(CL_SIZE,) float64: the kernels' camera buffer, laid out by `CL_LAYOUT`, with the scene
        `bounds` ((2, 3): lo, hi; default: all space) and `t_max` the kernels clip their rays to."""
        fwd, right, up = self.basis()
        lo, hi = (np.full(3, -math.inf), np.full(3, math.inf)) if bounds is None else bounds
        values = {
            "eye": self.eye,
            "fwd": fwd,
            "right": right,
            "up": up,
            "tan_half_fov": math.tan(math.radians(self.fov_y) / 2),
            "aspect": self.width / self.height,
            "w": self.width,
            "h": self.height,
            "lo": lo,
            "hi": hi,
            "t_max": t_max,
        }
        out = np.empty(CL_SIZE)
        for name, (off, n) in CL_LAYOUT.items():
            out[off : off + n] = values[name]
        return out

    def rays(self, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
        """origins, directions : (H, W, 3) arrays of `dtype`; directions are unit."""
        d = pinhole.directions(self.eye, self.target, self.up, self.fov_y, self.size)
        o = np.broadcast_to(np.asarray(self.eye, float), d.shape)
        return o.astype(dtype), d.astype(dtype)


def zbuffer_to_t(
    z: np.ndarray, camera: Camera, *, ndc: bool = False, near: float = None, far: float = None
) -> np.ndarray:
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
