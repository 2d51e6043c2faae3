"""The stability cases (sdfbench.stress) with each one's expected behaviour asserted."""

import pytest

from sdfbench.bench import stress


@pytest.fixture(scope="module")
def rows():
    return {name: fn() for name, fn in stress.CASES.items()}


def _pick(rs, **kw):
    out = [r for r in rs if all(r.get(k) == v for k, v in kw.items())]
    assert out, kw
    return out


def test_all_outputs_valid(rows):
    """No NaN, statuses in range, unit normals on hits, in every case and method."""
    for name, rs in rows.items():
        for r in rs:
            if "valid" in r:
                assert r["valid"], (name, r)


def test_far_relative_eps_keeps_float32_within_4_ulps(rows):
    for m in ("sphere", "relaxed"):
        th = _pick(rows["far"], case="far-threshold", method=m, precision="float", eps_mode="relative")[0]
        assert th["largest_distance_within_4_ulps"] == 1e6
        # absolute eps 1e-4 cannot be met once ulp(t) > eps: BUDGET, never a false hit
        far = _pick(rows["far"], case="far", method=m, precision="float", eps_mode="absolute", distance=1e5)[0]
        assert far["budget"] > 0 and far["hits"] + far["budget"] == far["truth_hits"]
        dbl = _pick(rows["far"], case="far-threshold", method=m, precision="double", eps_mode="relative")[0]
        assert dbl["largest_distance_within_4_ulps"] == 1e6


def test_far_from_origin(rows):
    for r in rows["far-from-origin"]:
        assert r["hits"] >= 0.95 * r["truth_hits"], r
        # float32 positions near 2.2e5 are spaced 0.0156 apart: errors of a few of those
        limit = 0.1 if r["precision"] == "float" else 0.005
        assert r["depth_err_max"] < limit, r


def test_eps_bias_follows_eps_down_to_float_resolution(rows):
    for r in rows["eps"]:
        if 1e-6 <= r["eps"] <= 1e-2:
            assert 0.5 * r["eps"] < r["bias_mean"] < 2 * r["eps"], r
            assert r["budget"] == 0
        if r["eps"] <= 1e-7:  # below float32 resolution at t ~ 2: rays stop converging, reported
            assert r["budget"] > 0 and r["false_hits"] == 0, r


def test_inside_everywhere(rows):
    for r in rows["inside"]:
        assert r["inside_fraction"] == 1.0, r


def test_thin_features(rows):
    th = {r["method"]: r["thinnest_found_99pct"] for r in rows["thin"] if r["case"] == "thin-threshold"}
    assert th["sphere"] == 0.0003  # sphere tracing finds every plate
    lin = {r["thickness"]: r["hit_fraction"] for r in rows["thin"] if r.get("method") == "linear" and "thickness" in r}
    assert lin[0.001] < 0.5 and lin[0.0003] < 0.5  # dt 0.01 at 30 degrees steps over them
    grid = {r["thickness"]: r for r in rows["thin"] if r.get("method") == "grid" and "thickness" in r}
    assert "refused" in grid[0.001] or grid[0.001]["hit_fraction"] < 0.5  # below a voxel (h ~ 0.03)


def test_bad_bounds_step_through(rows):
    b = {r["variant"]: r for r in rows["bounds"]}
    assert b["unsafe x1 (safe)"]["stepped_through"] == 0
    assert b["unsafe x1.9"]["stepped_through"] > 0.5 * b["unsafe x1.9"]["truth_hits"]
    assert b["unsafe x3"]["stepped_through"] > 0.5 * b["unsafe x3"]["truth_hits"]
    assert b["scale [1, 0.1, 1] corrected"]["stepped_through"] == 0
    assert b["scale [1, 0.1, 1] uncorrected"]["stepped_through"] > 0
    assert b["displace with bound"]["stepped_through"] == 0
    assert b["displace without bound"]["stepped_through"] > 0
    assert b["morph of two valid bounds"]["stepped_through"] == 0


def test_grid_extremes(rows):
    g = rows["grid"]
    for r in _pick(g, res=8):
        assert "empty" in r["refused"]  # h spans the whole bounds: a clear refusal, not garbage
    for res in (12, 256):
        on = _pick(g, res=res, correction=1.0, sampler="buffer")[0]
        off = _pick(g, res=res, correction=0.0, sampler="buffer")[0]
        img = _pick(g, res=res, correction=1.0, sampler="image")[0]
        assert on["mismatch"] < 0.01 and on["invalid"] == 0
        assert off["invalid"] > 100  # uncorrected sample distances step inside the solid
        assert abs(img["mismatch"] - on["mismatch"]) < 0.005


def test_frozen_regressions():
    """Past failures replayed from their frozen floats: the hit never lies beyond the closed form."""
    import sdfbench
    from sdfbench.scene import model as S
    from sdfbench.truth.closed_form import first_hit
    from regressions import FROZEN
    for case in FROZEN:
        sc = S.from_dict({"camera": {"eye": case["eye"], "target": case["target"], "size": [1, 1]},
                          "shape": case["shape"]}, source="frozen")
        fr = sdfbench.render(sc, case["method"], **case["params"])
        o, d = sc.camera.rays()
        t = first_hit(sc.shape, o, d)[0, 0]
        assert fr.hit[0, 0], case["what"]
        assert fr.depth[0, 0] - t <= 4e-6 * t, (case["what"], float(fr.depth[0, 0] - t))


def test_far_eyes_are_refused_with_the_numbers(rows):
    """Beyond the schema's limit at load; within it but where float32 cannot resolve the object,
    before tracing, naming the spacing, the feature and the fix."""
    load = _pick(rows["nan-inf"], variant="eye at 1e30")
    assert [r["method"] for r in load] == ["load"] and "camera.eye" in load[0]["refused"]
    far = _pick(rows["nan-inf"], variant="eye at 1e17 along x")
    assert {r["method"] for r in far} == set(stress.ALL)
    for r in far:
        assert "refused" in r and "float32 spacing" in r["refused"] and "precision double" in r["refused"], r
