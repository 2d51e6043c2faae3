"""Closed-form first hits for scenes made of spheres, boxes and planes (any transform) joined by
unions: the reference certificate for those scenes.  Other scenes return None.

Each convex piece meets a ray in one interval [t_in, t_out] of its ray parameter (a plane: a half
line); a union's first hit inside the bounds is the earliest max(t_in, entry) over the pieces
whose interval reaches into the bounds.  A ray entering the bounds inside a piece hits at the
entry, as the tracers and the mesh reference say.
"""

from __future__ import annotations

import numpy as np

from ..scene.nodes import Box, Node, Plane, Sphere, Union


def first_hit(
    root: Node,
    o: np.ndarray,
    d: np.ndarray,
    *,
    surface_only: bool = False,
    bounds: np.ndarray | None = None,
) -> np.ndarray | None:
    """t of the first hit of rays o + t d ((..., 3) float64), inf on a miss; None if no closed form.

    `bounds` (2, 3): only hits inside the box count (the scene's bounds clip every renderer); without
    it, t >= 0.  An ``unsafe_bound_scale`` changes the bound, not the surface: by default such a
    scene gets no certificate (its reference should not look trustworthy); ``surface_only=True``
    gives the surface's closed form anyway (the stress cases judge the wrong bound against it)."""
    if not _supported(root, surface_only):
        return None
    lo, hi = _clip(o, d, bounds)
    t_in, t_out = _interval(root, o, d, lo, hi)
    return np.where(t_in <= t_out, t_in, np.inf)


def _supported(n: Node, surface_only: bool) -> bool:
    if n.unsafe_bound_scale != 1 and not surface_only:
        return False
    if isinstance(n, Union):
        return all(_supported(c, surface_only) for c in n.children)
    return isinstance(n, (Sphere, Box, Plane))


def _clip(o, d, bounds):
    """[lo, hi] of the ray parameter: inside the bounds (if given) and t >= 0."""
    if bounds is None:
        return np.zeros(o.shape[:-1]), np.full(o.shape[:-1], np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (bounds[0] - o) / d, (bounds[1] - o) / d
    lo = np.maximum(np.nanmax(np.minimum(ta, tb), -1), 0.0)
    return lo, np.nanmin(np.maximum(ta, tb), -1)


def _interval(n: Node, o, d, lo, hi):
    """(t_in, t_out) of the first part of the solid within [lo, hi]; t_in > t_out when there is none."""
    tr = n.transform
    if tr is not None:  # local ray q = R^T (p - t) / s keeps the parameter t
        R, s = tr.matrix, np.asarray(tr.scale)
        o = ((o - np.asarray(tr.translate)) @ R) / s
        d = (d @ R) / s
    if isinstance(n, Union):
        ins = [_interval(c, o, d, lo, hi) for c in n.children]
        first = np.argmin(np.stack([np.where(a <= b, a, np.inf) for a, b in ins]), 0)
        t_in = np.choose(first, [a for a, _ in ins])
        t_out = np.choose(first, [b for _, b in ins])
        return t_in, t_out
    if isinstance(n, Sphere):
        oc = o - np.asarray(n.center)
        a = np.sum(d * d, -1)
        b = np.sum(oc * d, -1)
        c = np.sum(oc * oc, -1) - n.radius**2
        disc = b * b - a * c
        sq = np.sqrt(np.maximum(disc, 0))
        t0, t1 = (-b - sq) / a, (-b + sq) / a
        t0, t1 = np.where(disc >= 0, t0, np.inf), np.where(disc >= 0, t1, -np.inf)
    elif isinstance(n, Box):
        blo = np.asarray(n.center) - n.half_size
        bhi = np.asarray(n.center) + n.half_size
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (blo - o) / d, (bhi - o) / d
        t0 = np.nanmax(np.minimum(ta, tb), -1)
        t1 = np.nanmin(np.maximum(ta, tb), -1)
    else:  # Plane: the solid dot(p, n) <= offset
        nn = np.asarray(n.normal)
        f0 = o @ nn - n.offset
        slope = d @ nn
        with np.errstate(divide="ignore", invalid="ignore"):
            tc = -f0 / slope
        parallel_in = np.where(
            f0 <= 0, -np.inf, np.inf
        )  # along the plane: all inside or all outside
        t0 = np.where(slope < 0, tc, np.where(slope > 0, -np.inf, parallel_in))
        t1 = np.where(slope > 0, tc, np.where(slope < 0, np.inf, -parallel_in))
    return np.maximum(t0, lo), np.minimum(t1, hi)
