"""The numpy float64 backend that every node's math is written against.

A node writes its function once, in terms of a small math namespace `m` (``m.sqrt``, ``m.min``,
``m.max``, ``m.abs``, ``m.clamp``, ``m.sin``, ``m.blobs``, ``m.blob_segment``, ``m.grid_lookup``) and of the
coordinates ``x, y, z``.  With `NumpyMath` the coordinates are float64 arrays and the result is the
evaluator the tests trust; with `sdfbench.codegen.writer.CLWriter` they are symbols and the result
is OpenCL C source.  One definition, two backends, so the two cannot drift apart in their formulas
(the tests still compare them numerically, float32 against float64).
"""

from __future__ import annotations

import numpy as np

from . import blobs


class NumpyMath:
    """float64 numpy backend: coordinates are arrays of one shape."""

    sqrt = staticmethod(np.sqrt)
    floor = staticmethod(np.floor)
    log2 = staticmethod(np.log2)
    atan2 = staticmethod(np.arctan2)
    pow = staticmethod(np.power)
    acos = staticmethod(np.arccos)

    @staticmethod
    def user_map(node, x, y, z):
        """A user's GLSL map (`sdfbench.scene.nodes.GLSLMap`) in float64, evaluated on GL."""
        from .glsl import evaluate_double

        p = np.stack(np.broadcast_arrays(x, y, z), -1)
        return evaluate_double(node.user, p)

    @staticmethod
    def less(a, b):
        return np.less(a, b)

    @staticmethod
    def select(c, a, b):
        return np.where(c, a, b)

    @staticmethod
    def table(values, index):
        """values[index] (index: float arrays of whole numbers)."""
        return np.asarray(values)[np.asarray(index).astype(np.int64)]

    abs = staticmethod(np.abs)
    sin = staticmethod(np.sin)
    clamp = staticmethod(np.clip)

    @staticmethod
    def min(*args):
        out = args[0]
        for a in args[1:]:
            out = np.minimum(out, a)
        return out

    @staticmethod
    def max(*args):
        out = args[0]
        for a in args[1:]:
            out = np.maximum(out, a)
        return out

    @staticmethod
    def blobs(centers, radii, threshold, x, y, z):
        return blobs.evaluate(centers, radii, threshold, x, y, z)

    @staticmethod
    def blob_segment(centers, radii, x, y, z, vx, vy, vz, s, ball):
        return blobs.segment_lipschitz(centers, radii, x, y, z, vx, vy, vz, s, ball)


def _numpy_grid_lookup(vals, origin, h, x, y, z):
    """Trilinear interpolation of vals (nx, ny, nz) at world points (clamped to the grid)."""
    from scipy.ndimage import map_coordinates

    shape = np.broadcast(x, y, z).shape
    u = [((np.broadcast_to(c, shape) - o) / h).ravel() for c, o in zip((x, y, z), origin)]
    u = [np.clip(c, 0, n - 1) for c, n in zip(u, vals.shape)]
    return map_coordinates(vals, u, order=1, mode="nearest").reshape(shape)


NumpyMath.grid_lookup = staticmethod(_numpy_grid_lookup)


def image_bilinear(img: np.ndarray, u, v):
    """numpy: (r, g, b) of the linear image (h, w, 3) at u, v in [0, 1) (repeating), bilinear between
    texel centres; texel (i, j) covers [j / w, (j + 1) / w) x [i / h, (i + 1) / h), row 0 at v = 0."""
    h, w, _ = img.shape
    x = np.asarray(u, float) * w - 0.5
    y = np.asarray(v, float) * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    j0, i0 = x0.astype(np.int64) % w, y0.astype(np.int64) % h
    j1, i1 = (j0 + 1) % w, (i0 + 1) % h
    top = img[i0, j0] * (1 - fx)[..., None] + img[i0, j1] * fx[..., None]
    bot = img[i1, j0] * (1 - fx)[..., None] + img[i1, j1] * fx[..., None]
    c = top * (1 - fy)[..., None] + bot * fy[..., None]
    return c[..., 0], c[..., 1], c[..., 2]


NumpyMath.image = staticmethod(image_bilinear)
