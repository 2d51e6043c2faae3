"""Segment tracing (Galin et al. 2020): its Lipschitz bound over the segment ahead against f
sampled densely along the segment (float64), the OpenCL bound against numpy, and the tracer
against sphere tracing (the same hit test: identical where L = 1, fewer evaluations on blobs)."""

from pathlib import Path

import numpy as np
import pytest

from sdfbench import frame as F
from sdfbench.scene import model as S
from sdfbench.scene.evaluate import NumpyMath
from sdfbench.trace import probes

CAM = {"eye": [0, 0, -3], "target": [0, 0, 0], "size": [8, 8]}
BLOBS = {
    "type": "blobs",
    "threshold": 0.4,
    "random": {"count": 30, "seed": 3, "extent": 0.6, "radius": 0.35},
}
FIELD = {
    "type": "blobs",
    "threshold": 0.35,
    "random": {"count": 150, "seed": 5, "extent": 0.8, "radius": 0.2},
}  # cell lists
# the bound through every operator and transform that passes it on
TREES = {
    "blobs": BLOBS,
    "field-cells": FIELD,
    "transformed": {
        **BLOBS,
        "rotate": {"axis": [1, 2, 0], "degrees": 35},
        "scale": [1.4, 0.7, 1.1],
        "translate": [0.1, 0, 0],
    },
    "field-transformed": {
        **FIELD,
        "rotate": {"axis": [0, 1, 1], "degrees": 50},
        "scale": [0.8, 1.3, 1.0],
    },
    "union": {
        "type": "union",
        "children": [BLOBS, {"type": "sphere", "radius": 0.3, "center": [0.9, 0, 0]}],
    },
    "difference": {
        "type": "difference",
        "children": [BLOBS, {"type": "sphere", "radius": 0.4, "center": [0.2, 0.2, -0.3]}],
    },
    "smooth_union": {
        "type": "smooth_union",
        "k": 0.2,
        "children": [BLOBS, {"type": "box", "half_size": [0.2, 0.5, 0.2], "center": [0.7, 0, 0]}],
    },
    "morph": {
        "type": "morph",
        "weight": 0.4,
        "children": [BLOBS, {"type": "torus", "major": 0.6, "minor": 0.2}],
    },
    "displace": {"type": "displace", "amplitude": 0.04, "frequency": 6.0, "children": [BLOBS]},
}


def tree(name):
    return S.from_dict({"camera": CAM, "shape": TREES[name]}, source=f"segment-{name}")


def _segments(sc, rng, n):
    """n segments (p, unit v, s) from points about the solid, no longer than the bound's reach."""
    lo, hi = sc.bounds
    p = rng.uniform(lo - 0.1, hi + 0.1, size=(n, 3))
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    s = np.minimum(rng.uniform(0.0, 1.0, n) ** 2, sc.shape.segment_reach)
    return p, v, s


def _lam(sc, p, v, s, ball):
    return sc.shape.segment_lipschitz(NumpyMath, *p.T, *v.T, s, ball)


@pytest.mark.parametrize("name", sorted(TREES))
def test_segment_bound_holds_along_the_segment(name, rng):
    """|f(p + u2 v) - f(p + u1 v)| <= lambda |u2 - u1| between 257 samples of every segment, for the
    segment bound and for the ball bound (which holds it: lambda_ball >= lambda_segment); the
    segment bound of a blob set is not vacuous (it reaches a good fraction of the sampled slope)."""
    sc = tree(name)
    assert sc.shape.segment_bounded
    p, v, s = _segments(sc, rng, 1500)
    u = np.linspace(0.0, 1.0, 257)
    q = p[:, None, :] + (u[None, :, None] * s[:, None, None]) * v[:, None, :]
    f = sc.f(q.reshape(-1, 3)).reshape(q.shape[:2])
    slope = np.abs(np.diff(f, axis=1)).max(1) / np.maximum(s / 256, 1e-300)
    seg, ball = _lam(sc, p, v, s, False), _lam(sc, p, v, s, True)
    assert np.all(slope <= seg * (1 + 1e-9) + 1e-12), (
        f"{(slope > seg * (1 + 1e-9)).sum()} segments steeper than their bound"
    )
    assert np.all(seg <= ball * (1 + 1e-12))
    if TREES[name]["type"] != "blobs":
        return  # an operator's other child can hold f constant where the blobs' bound is not 0
    live = (seg > 0) & (s > 1e-3)
    assert np.median(slope[live] / seg[live]) > 0.2, "the bound is many times the slope it bounds"


BOUNDED = [
    p.stem
    for p in sorted((Path(__file__).resolve().parent.parent / "scenes").glob("*.toml"))
    if S.load(p).shape.segment_bounded
]


def test_the_bundled_scenes_with_a_segment_bound():
    assert {"blobs", "blob-field", "textured-blobs"} <= set(BOUNDED)


@pytest.mark.parametrize("name", BOUNDED)
def test_segment_bound_holds_on_the_bundled_scenes(scenes, name, rng):
    """The certifying march's bound (certify.py: no root in [0, min(s, f / lambda)) ahead) against
    the slope of f sampled at 513 points of 600 random segments of each bundled scene that has one,
    as long as the march asks (up to `segment_reach`), from points in and about its bounds."""
    sc = scenes[name]
    p, v, s = _segments(sc, rng, 600)
    s = np.minimum(s, sc.shape.segment_reach)
    u = np.linspace(0.0, 1.0, 513)
    q = p[:, None, :] + (u[None, :, None] * s[:, None, None]) * v[:, None, :]
    f = sc.f(q.reshape(-1, 3)).reshape(q.shape[:2])
    slope = np.abs(np.diff(f, axis=1)).max(1) / np.maximum(s / 512, 1e-300)
    lam = _lam(sc, p, v, s, False)
    over = slope > lam * (1 + 1e-9) + 1e-12
    assert not over.any(), (
        f"{over.sum()} segments steeper than their bound (worst {np.max(slope / lam):.6g}x)"
    )
    assert np.any(slope > 0.2 * lam), "the bound is vacuous on every segment"


def test_cell_lists_sum_what_every_blob_sums(rng):
    """blobs.segment_lipschitz sums a point's cell list where the segment fits in it: the same
    bound as the sum over every blob (the blobs the list leaves out add exactly 0), to rounding."""
    from sdfbench.scene import blobs

    sc = tree("field-cells")
    c, r = sc.shape.centers_array, sc.shape.radii_array
    assert blobs.blob_cells(c, r) is not None
    p, v, s = _segments(sc, rng, 2000)
    s = np.minimum(s, float(r.max()))
    for ball in (False, True):
        got = blobs.segment_lipschitz(c, r, *p.T, *v.T, s, ball)
        vv = np.sum(v * v, 1)[:, None]
        every = blobs._segment_terms(
            c[None], r[None], p, [v[:, i : i + 1] for i in range(3)], s[:, None], vv, ball
        ).sum(-1) * np.sqrt(vv[:, 0])
        assert np.allclose(got, every, rtol=1e-12, atol=0), np.max(np.abs(got - every) / every)
        assert np.count_nonzero(every) > len(every) // 4


@pytest.mark.parametrize("name", ["blobs", "field-cells", "field-transformed", "smooth_union"])
@pytest.mark.parametrize("ball", [False, True])
def test_opencl_segment_bound_matches_numpy(name, ball, rng):
    """The emitted bound (float32, and through cell lists for 150 blobs) is numpy's to float rounding."""
    sc = tree(name)
    p, v, s = _segments(sc, rng, 3000)
    want = _lam(sc, p, v, s, ball)
    got = probes.segment_cl(sc, np.column_stack([p, v, s]), ball=ball).astype(np.float64)
    assert np.all(np.abs(got - want) <= 1e-4 * (1 + want)), np.abs(got - want).max()
    got64 = probes.segment_cl(sc, np.column_stack([p, v, s]), ball=ball, precision="double")
    assert np.allclose(got64, want, rtol=1e-10, atol=1e-12)


def test_no_blob_no_bound():
    """Exact distances (L = 1): the bound is the constant L, so no segment code is emitted."""
    from sdfbench.codegen.emit import emit_scene

    sc = S.from_dict({"camera": CAM, "shape": TREES["union"]["children"][1]})
    assert (
        not sc.shape.segment_bounded
        and sc.shape.segment_lipschitz(NumpyMath, 0, 0, 0, 1, 0, 0, 1.0, False) == 1.0
    )
    src = emit_scene(sc.shape).source
    assert "#define SCENE_SEGMENT 0" in src and "_seg(" not in src
    assert "#define SCENE_SEGMENT 1" in emit_scene(tree("morph").shape).source


@pytest.mark.parametrize("name", ["sphere", "csg", "torus", "smooth-displace"])
def test_segment_is_sphere_tracing_where_l_is_one(scenes, render_cache, name):
    """No node with a segment bound: the same steps and the same depths as sphere tracing."""
    sc = scenes[name]
    for lanes in (1, 16):
        a = render_cache(sc, "sphere", size=(64, 48), lanes=lanes)
        b = render_cache(sc, "segment", size=(64, 48), lanes=lanes)
        assert np.array_equal(a.status, b.status) and np.array_equal(a.steps, b.steps)
        assert np.array_equal(a.depth, b.depth)


@pytest.mark.parametrize("name", ["blobs", "blob-field"])
def test_segment_tracing_on_blobs(scenes, render_cache, name):
    """The same hit test as sphere tracing on the same bound: the same hit mask once neither runs
    out of budget, >= 3x fewer evaluations (bound evaluations counted), fewer than the ball bound
    built from the same per-blob slope ranges; the packet form agrees with the scalar one."""
    sc = scenes[name]
    size, budget = (80, 64), 20000
    sph = render_cache(sc, "sphere", size=size, max_steps=budget)
    seg = render_cache(sc, "segment", size=size, max_steps=budget)
    ball = render_cache(sc, "segment", size=size, max_steps=budget, seg_bound="ball")
    assert not (sph.status == F.BUDGET).any() and not (seg.status == F.BUDGET).any()
    assert (sph.hit != seg.hit).mean() <= 0.0005
    assert sph.steps.mean() >= 3 * seg.steps.mean(), (sph.steps.mean(), seg.steps.mean())
    assert seg.steps.mean() < ball.steps.mean()
    m = sph.hit & seg.hit
    eps = sc.render["eps"] if "eps" in sc.render else 1e-4
    # both stop where d < eps, inside the eps-shell of the bound: within a few eps R of each other
    assert np.percentile(np.abs(sph.depth[m] - seg.depth[m]), 99) < 50 * eps
    pk = render_cache(sc, "segment", size=size, max_steps=budget, lanes=16)
    assert (pk.hit != seg.hit).sum() <= 2 and abs(
        pk.steps.mean() - seg.steps.mean()
    ) < 0.01 * seg.steps.mean()
