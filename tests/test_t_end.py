"""t_end, the last ray parameter known outside (docs/design.md, Frame file), in every tracer (scalar
and packet, grid included), and the metrics it splits: "stepped through" against "stalled"."""

import numpy as np
import pytest

import sdfbench
from sdfbench.compare.metrics import compare
from sdfbench.pinhole import clip_to_bounds
from sdfbench.truth import closed_form, golden

CASES = [
    ("sphere", {}),
    ("relaxed", {}),
    ("linear", {}),
    ("grid", {"res": 64}),
    ("sphere", {"lanes": 8}),
    ("grid", {"res": 64, "lanes": 8}),
]


@pytest.mark.parametrize("method,params", CASES, ids=[f"{m}-{p.get('lanes', 1)}" for m, p in CASES])
def test_t_end_on_a_sphere(scenes, render_cache, method, params):
    """Against the closed form: a hit's t_end is its depth; a ray that misses the bounds is
    outside all along (inf); no ray is known outside past the sphere's surface (up to eps over
    |n . d|: the sphere is where the tracers stop, not beyond)."""
    sc = scenes["sphere"]
    size = (48, 36)
    fr = render_cache(sc, method, size=size, **params)
    t_end = fr.extra["t_end"]
    o, d = sc.camera.with_size(size).rays()
    t_true = closed_form.first_hit(sc.shape, o, d)
    _, _, inb = clip_to_bounds(sc.bounds, o.reshape(-1, 3), d.reshape(-1, 3))
    assert np.array_equal(t_end[fr.hit], fr.depth[fr.hit])
    assert np.all(np.isinf(t_end[~inb.reshape(fr.shape)]))
    surf = np.isfinite(t_true)
    assert np.all(t_end[surf] <= t_true[surf] + 1e-3)


def test_stepped_through_and_stalled_are_told_apart(scenes, render_cache):
    """Linear search with dt 0.02 steps over the 0.004 plate (stepped through, never stalled);
    the grid's 20 fixed iterations leave grazing rays on flat-faces short of it (stalled)."""
    sc = scenes["thin-plate"]
    lin = compare(
        render_cache(sc, "linear", size=golden.golden_size(sc), dt=0.02), golden.load_golden(sc)
    )
    assert lin.get("stepped_through") > 0.3 and lin.get("stalled") == 0
    sc = scenes["flat-faces"]
    grid = compare(
        render_cache(sc, "grid", size=golden.golden_size(sc), res=128, iters=20),
        golden.load_golden(sc),
    )
    assert grid.get("stalled") > 0.05 > 0.01 > grid.get("stepped_through")
    assert grid.get("stepped_through_rule").startswith("max(eps")


def test_without_t_end_non_hits_are_unknown(scenes, render_cache):
    sc = scenes["sphere"]
    ref = golden.load_golden(sc)
    fr = render_cache(sc, "sphere", size=golden.golden_size(sc))
    bare = sdfbench.Frame(fr.depth, fr.status, fr.normal, fr.steps, dict(fr.meta), {})
    m = compare(bare, ref)
    assert m.get("stepped_through") is None and m.get("stalled") is None
    assert m.get("stepped_through_hits") == 0
    assert "non-hits unknown" in m.table()
