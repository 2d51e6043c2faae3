"""A declared Lipschitz constant checked by sampling, before it is trusted.

A user's GLSL map (`sdfbench.scene.nodes.GLSLMap`) declares its constant L (``lipschitz``, 1
for a true distance).  The safe step of every tracer, and the certificate's "no earlier root"
march, divide f by it, so a map whose slope exceeds it would be certified wrongly.  Before a
reference of such a scene is certified, |f(a) - f(b)| / |a - b| is sampled in float64 along
random segments through the bounds and along short segments near the surface; where the largest
exceeds the scene's L by more than rounding, the reference is refused (exit 2) with the value
and the point.  The certificate states both figures.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..scene.model import Scene

SEGMENTS = 2000  # random segments across the bounds
STEPS = 64  # samples along each (slopes between neighbours)
NEAR = 4000  # short segments about the samples nearest the surface
NEAR_STEP = 1e-3  # their length, in units of the bounds' diagonal
RTOL = 1e-6  # a slope this far above L is rounding (f in float64 over steps >= 1e-3 of the scale)


def _node_key(scene: Scene) -> str:
    """The key path of the scene's first GLSL map (``shape.children[1]``), for messages."""

    def walk(node, key):
        if node.TYPE == "glsl":
            return key
        for i, c in enumerate(node.children):
            k = walk(c, f"{key}.children[{i}]")
            if k:
                return k
        return None

    return walk(scene.shape, "shape") or "shape"


def sampled_lipschitz(scene: Scene, seed: int = 0) -> tuple[float, np.ndarray]:
    """(the largest sampled slope of f, the point (3,) float64 where it was found)."""
    rng = np.random.default_rng(seed)
    lo, hi = scene.bounds
    diag = float(np.linalg.norm(hi - lo))
    # segments between two points of the bounds (a box: the segment stays inside)
    a, b = rng.uniform(lo, hi, size=(2, SEGMENTS, 3))
    v = (b - a) / (STEPS - 1)
    step = np.linalg.norm(v, axis=-1)
    p = a[:, None, :] + np.arange(STEPS)[None, :, None] * v[:, None, :]  # (S, STEPS, 3)
    f = scene.f(p)
    slope = np.abs(np.diff(f, axis=1)) / np.maximum(step, 1e-300)[:, None]
    # near the surface: the samples of smallest |f|, each with a short segment of its own
    flat, fl = p.reshape(-1, 3), np.abs(f).ravel()
    near = flat[np.argsort(fl)[:NEAR]]
    w = rng.normal(size=near.shape)
    w *= (NEAR_STEP * diag) / np.linalg.norm(w, axis=-1, keepdims=True)
    w = np.clip(near + w, lo, hi) - near  # kept in the bounds
    g = np.abs(scene.f(near + w) - scene.f(near)) / np.maximum(np.linalg.norm(w, axis=-1), 1e-300)
    slopes = np.concatenate([slope.ravel(), g])
    mids = np.concatenate([(p[:, :-1] + 0.5 * v[:, None, :]).reshape(-1, 3), near + 0.5 * w])
    ok = np.isfinite(slopes)
    if not ok.any():
        return 0.0, np.zeros(3)
    i = int(np.argmax(np.where(ok, slopes, -np.inf)))
    return float(slopes[i]), mids[i]


def check_declared(scene: Scene) -> dict | None:
    """For a scene with a GLSL map: {"declared", "sampled_max", "at"}, or `InputError` where the
    sampled slope exceeds the declared constant; None for any other scene (its constants are
    derived, not declared)."""
    if not scene.user_maps:
        return None
    L = float(scene.shape.lipschitz)
    s, at = sampled_lipschitz(scene)
    if s > L * (1 + RTOL):
        key = _node_key(scene)
        raise InputError(
            scene.path,
            f"{key}.lipschitz",
            f"declared {L:g}, but f's slope reaches {s:.6g} at "
            f"({at[0]:.6g}, {at[1]:.6g}, {at[2]:.6g}) (sampled in float64): the steps "
            f"would overshoot; declare lipschitz = {np.ceil(s * 1000) / 1000:g} or more",
        )
    return {"declared": L, "sampled_max": s, "at": [float(v) for v in at]}


def describe(record: dict | None) -> str:
    """``certified given L = 1 (sampled max 0.97)``, or "" for a scene with no declared constant."""
    if not record:
        return ""
    return f"certified given L = {record['declared']:g} (sampled max {record['sampled_max']:.4g})"
