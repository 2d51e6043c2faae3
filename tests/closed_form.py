"""Closed-form ray intersections, written independently of sdfbench's kernels and evaluator."""

import numpy as np


def ray_sphere(o, d, center, radius):
    """First t >= 0 of |o + t d - c| = r, inf where none. o, d: (..., 3), d unit."""
    oc = o - np.asarray(center)
    b = np.sum(oc * d, -1)
    c = np.sum(oc * oc, -1) - radius * radius
    disc = b * b - c
    sq = np.sqrt(np.maximum(disc, 0))
    t = np.where(-b - sq >= 0, -b - sq, -b + sq)
    return np.where((disc >= 0) & (t >= 0), t, np.inf)


def ray_box(o, d, lo, hi):
    """Entry t of the ray into the box [lo, hi] (0 if it starts inside), inf where it misses."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        ta, tb = (np.asarray(lo) - o) * inv, (np.asarray(hi) - o) * inv
    tmin = np.nanmax(np.minimum(ta, tb), -1)
    tmax = np.nanmin(np.maximum(ta, tb), -1)
    ok = tmax >= np.maximum(tmin, 0)
    return np.where(ok, np.maximum(tmin, 0), np.inf)


def ray_ellipsoid(o, d, radii):
    """Axis-aligned ellipsoid at the origin: scale the ray into the unit sphere."""
    r = np.asarray(radii, float)
    os_, ds = o / r, d / r
    a = np.sum(ds * ds, -1)
    b = np.sum(os_ * ds, -1)
    c = np.sum(os_ * os_, -1) - 1
    disc = b * b - a * c
    t = (-b - np.sqrt(np.maximum(disc, 0))) / a
    return np.where((disc >= 0) & (t >= 0), t, np.inf)
