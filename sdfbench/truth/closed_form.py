"""Closed-form first hits for scenes whose root is one sphere or box (any transform): the
reference certificate for those scenes.  Other scenes return None."""

from __future__ import annotations

import numpy as np

from ..scene.nodes import Box, Node, Sphere


def first_hit(root: Node, o: np.ndarray, d: np.ndarray, *, surface_only: bool = False) -> np.ndarray | None:
    """t of the first hit of rays o + t d ((..., 3) float64), inf on a miss; None if no closed form.

    An ``unsafe_bound_scale`` changes the bound, not the surface: by default such a scene gets no
    certificate (its reference should not look trustworthy); ``surface_only=True`` gives the
    surface's closed form anyway (the stress cases judge the wrong bound against it)."""
    if not isinstance(root, (Sphere, Box)) or (root.unsafe_bound_scale != 1 and not surface_only):
        return None
    tr = root.transform
    if tr is not None:  # local ray q = R^T (p - t) / s keeps the parameter t
        R, s = tr.matrix, np.asarray(tr.scale)
        o = ((o - np.asarray(tr.translate)) @ R) / s
        d = (d @ R) / s
    if isinstance(root, Sphere):
        oc = o - np.asarray(root.center)
        a = np.sum(d * d, -1)
        b = np.sum(oc * d, -1)
        c = np.sum(oc * oc, -1) - root.radius**2
        disc = b * b - a * c
        sq = np.sqrt(np.maximum(disc, 0))
        t0, t1 = (-b - sq) / a, (-b + sq) / a
        t = np.where(t0 >= 0, t0, t1)
        return np.where((disc >= 0) & (t >= 0), t, np.inf)
    lo = np.asarray(root.center) - root.half_size
    hi = np.asarray(root.center) + root.half_size
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (lo - o) / d, (hi - o) / d
    tmin = np.nanmax(np.minimum(ta, tb), -1)
    tmax = np.nanmin(np.maximum(ta, tb), -1)
    t = np.where(tmin >= 0, tmin, tmax)
    return np.where((tmax >= np.maximum(tmin, 0)), t, np.inf)
