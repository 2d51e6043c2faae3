"""Tracers against closed-form intersections, and their invariants (status, budgets, methods)."""

import math

import numpy as np
import pytest
from closed_form import ray_box, ray_ellipsoid, ray_sphere

import sdfbench
from sdfbench import frame as F
from sdfbench import tolerances
from sdfbench.scene import model as S


# float32 tracing: t accumulates one rounding per step; a few ulps of t at most, plus the
# float32 position error of p = o + t d (|o| ~ 3).
def f32_slack(t):
    return 4e-6 * np.abs(t) + 2e-6


def _check_one_sided(frame, t_true, t_inflated, eps_label):
    """t_inflated <= t_trace <= t_true on hits; true hits are traced hits; traced hits lie on the
    eps-inflated solid (sphere tracing on an exact SDF never overshoots)."""
    hit = frame.hit
    true_hit = np.isfinite(t_true)
    assert np.all(hit[true_hit]), (
        f"{(~hit[true_hit]).sum()} rays that hit the surface were not traced as HIT"
    )
    assert np.all(np.isfinite(t_inflated[hit])), "a HIT outside the eps-inflated solid"
    t = frame.depth.astype(np.float64)
    m = hit & true_hit
    over = t[m] - t_true[m]
    under = t_inflated[m] - t[m]
    assert over.max() <= f32_slack(t_true[m]).max(), (
        f"overshoot {over.max():.3g} past the true surface ({eps_label})"
    )
    assert under.max() <= f32_slack(t_true[m]).max(), (
        f"stopped {under.max():.3g} before the eps shell ({eps_label})"
    )


@pytest.mark.parametrize("method", ["sphere", "relaxed"])
def test_sphere_depth_closed_form(scenes, render_cache, method):
    sc = scenes["sphere"]
    eps = sc.render["eps"]
    fr = render_cache(sc, method)
    o, d = sc.camera.rays()
    _check_one_sided(
        fr, ray_sphere(o, d, (0, 0, 0), 1.0), ray_sphere(o, d, (0, 0, 0), 1.0 + eps), f"eps {eps}"
    )


def test_sphere_depth_double_is_tighter(scenes, render_cache):
    sc = scenes["sphere"]
    fr = render_cache(sc, "sphere", precision="double", eps=1e-9)
    o, d = sc.camera.rays()
    t_true = ray_sphere(o, d, (0, 0, 0), 1.0)
    m = fr.hit & np.isfinite(t_true)
    # eps 1e-9 makes the error at non-grazing pixels ~1e-9; the float32 depth output rounds to
    # half an ulp of t (t < 4 here: 2.4e-7).
    err = np.abs(fr.depth[m] - t_true[m])
    assert np.percentile(err, 50) < 1e-7
    assert err.max() < 1e-3  # grazing pixels: sqrt(2 R eps) ~ 4.5e-5, measured ~1e-5


def test_box_depth_closed_form(render_cache):
    lo, hi = np.array([-0.5, -0.4, -0.3]), np.array([0.5, 0.4, 0.3])
    sc = S.from_dict(
        {
            "camera": {"eye": [1.3, 1.1, -2.0], "target": [0, 0, 0], "size": [96, 72]},
            "shape": {"type": "box", "half_size": hi.tolist()},
        },
        source="box",
    )
    eps = 1e-4
    fr = render_cache(sc, "sphere", eps=eps)
    o, d = sc.camera.rays()
    # The set {d < eps} of an exact box SDF lies inside the box grown by eps on each face.
    _check_one_sided(fr, ray_box(o, d, lo, hi), ray_box(o, d, lo - eps, hi + eps), f"eps {eps}")


def test_nonuniform_scale_closed_form(scenes, render_cache):
    sc = scenes["ellipsoid"]
    eps = sc.render.get("eps", 1e-4)
    fr = render_cache(sc, "sphere")
    o, d = sc.camera.rays()
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    ol, dl = o @ Rz, d @ Rz  # rows times R = R^T applied: world -> local frame
    radii = np.array([1.5, 0.5, 1.0])
    # d = min(scale) * (|q| - 1) < eps  <=>  |q| < 1 + eps / min(scale)
    t_true = ray_ellipsoid(ol, dl, radii)
    t_infl = ray_ellipsoid(ol, dl, radii * (1 + eps / radii.min()))
    hit, true_hit = fr.hit, np.isfinite(t_true)
    budget = fr.status == F.BUDGET
    # grazing rays along the flat side may spend the budget: counted, never called hits
    assert np.all((hit | budget)[true_hit])
    assert budget.sum() <= 0.002 * budget.size, f"{budget.sum()} BUDGET rays"
    m = hit & true_hit
    t = fr.depth.astype(float)
    assert np.all(t[m] <= t_true[m] + f32_slack(t_true[m]))
    assert np.all(t[m] >= t_infl[m] - f32_slack(t_true[m]))


def test_hits_are_on_the_surface(scenes, render_cache):
    """Every HIT of the sphere tracer satisfies |f| <= eps at its point (numpy float64 f)."""
    for name in ("csg", "torus", "morph", "smooth-displace", "flat-faces"):
        sc = scenes[name]
        fr = render_cache(sc, "sphere", size=(64, 48))
        cam = sc.camera.with_size((64, 48))
        o, d = cam.rays()
        p = o[fr.hit] + fr.depth[fr.hit, None].astype(float) * d[fr.hit]
        f = sc.f(p)
        eps = sc.render.get("eps", 1e-4)
        # f vs d: for scaled or normalised nodes f may be larger than d by the bound's factor
        L = sc.shape.lipschitz
        assert np.all(f <= eps * max(L, 1) * 4 + f32_slack(fr.depth[fr.hit]) * 10), name
        assert np.all(f >= -f32_slack(fr.depth[fr.hit]) * 10 - eps), name


def test_budget_is_never_a_hit(scenes):
    sc = scenes["sphere"]
    fr = sdfbench.render(sc, "sphere", size=(32, 24), max_steps=2)
    assert (fr.status == F.BUDGET).sum() > 0
    assert not np.any(fr.hit & (fr.steps > 3))
    b = fr.status == F.BUDGET
    assert np.all(np.isinf(fr.depth[b])) and np.all(fr.normal[b] == 0)


def test_eye_inside_is_inside(render_cache):
    sc = S.from_dict(
        {
            "camera": {"eye": [0.1, 0.0, 0.0], "target": [1, 0, 0], "size": [16, 12]},
            "shape": {"type": "box", "half_size": [1, 1, 1]},
        },
        source="inside",
    )
    for m in ("sphere", "relaxed", "linear"):
        fr = render_cache(sc, m)
        assert np.all(fr.status == F.INSIDE), m


@pytest.mark.parametrize(
    "name", ["sphere", "csg", "torus", "morph", "ellipsoid", "flat-faces", "thin-plate", "blobs"]
)
def test_relaxed_matches_sphere_mask(scenes, render_cache, name):
    sc = scenes[name]
    a = render_cache(sc, "sphere", size=(96, 72))
    b = render_cache(sc, "relaxed", size=(96, 72))
    differ = (a.hit != b.hit).sum()
    assert differ <= tolerances.RELAXED_MASK_FRACTION * a.hit.size + 2, f"{differ} pixels differ"


def test_relaxed_takes_fewer_steps_on_flat_faces(scenes, render_cache):
    sc = scenes["flat-faces"]
    a = render_cache(sc, "sphere", size=(96, 72))
    b = render_cache(sc, "relaxed", size=(96, 72))
    assert b.steps.mean() < 0.9 * a.steps.mean(), (b.steps.mean(), a.steps.mean())


def test_linear_steps_over_the_thin_plate(scenes, render_cache):
    sc = scenes["thin-plate"]
    o, d = sc.camera.with_size((96, 72)).rays()
    c, s = math.cos(math.radians(10)), math.sin(math.radians(10))
    Rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    h = np.array([0.8, 0.002, 0.6])
    t_true = ray_box(o @ Rx, d @ Rx, -h, h)
    truth = np.isfinite(t_true)
    coarse = render_cache(sc, "linear", size=(96, 72), dt=0.05)
    fine = render_cache(sc, "linear", size=(96, 72), dt=0.0005, max_steps=20000)
    assert truth.sum() > 500
    assert (coarse.hit & truth).sum() < 0.5 * truth.sum(), (
        "dt = 0.05 should miss most of a 0.004 plate"
    )
    missed_fine = (truth & ~fine.hit).sum()
    assert missed_fine <= 0.01 * truth.sum(), f"dt = 0.0005 missed {missed_fine} of {truth.sum()}"


def test_linear_depth_closed_form(scenes, render_cache):
    sc = scenes["sphere"]
    fr = render_cache(sc, "linear", size=(64, 48))
    o, d = sc.camera.with_size((64, 48)).rays()
    t_true = ray_sphere(o, d, (0, 0, 0), 1.0)
    m = fr.hit & np.isfinite(t_true)
    assert m.sum() == np.isfinite(t_true).sum()
    # refinement stops when the bracket is below eps; the returned point is its inside end
    assert np.abs(fr.depth[m] - t_true[m]).max() <= sc.render["eps"] + f32_slack(3.0)


def test_normals_unit_and_close(scenes, render_cache):
    sc = scenes["sphere"]
    fr = render_cache(sc, "sphere")
    o, d = sc.camera.rays()
    p = o[fr.hit] + fr.depth[fr.hit, None] * d[fr.hit]
    n_true = p / np.linalg.norm(p, axis=-1, keepdims=True)
    n = fr.normal[fr.hit]
    assert np.allclose(np.linalg.norm(n, axis=-1), 1, atol=1e-5)
    ang = np.degrees(np.arccos(np.clip((n * n_true).sum(-1), -1, 1)))
    assert np.percentile(ang, 99) < 0.1 and ang.max() < 1.0


def test_frame_file_contract(scenes, render_cache, tmp_path):
    fr = render_cache(scenes["torus"], "sphere", size=(32, 24))
    path = tmp_path / "f.npz"
    fr.save(path)
    z = np.load(path, allow_pickle=False)
    assert z["depth"].dtype == np.float32 and z["depth"].shape == (24, 32)
    assert z["hit"].dtype == bool and np.array_equal(z["hit"], z["status"] == 1)
    assert z["status"].dtype == np.uint8 and z["normal"].shape == (24, 32, 3)
    assert z["steps"].dtype == np.int32
    import json

    meta = json.loads(str(z["meta"][()]))
    assert meta["format_version"] == 1 and meta["method"] == "sphere" and meta["scene"] == "torus"
    assert np.all(np.isinf(z["depth"][~z["hit"]]))
    assert np.all(z["normal"][~z["hit"]] == 0)
    back = sdfbench.Frame.load(path)
    assert np.array_equal(back.depth, fr.depth)


@pytest.mark.parametrize("lanes", [8, 16])
@pytest.mark.parametrize(
    "name",
    ["sphere", "csg", "torus", "morph", "blobs", "flat-faces", "smooth-displace", "ellipsoid"],
)
def test_packet_form_matches_scalar(scenes, render_cache, name, lanes):
    """Rays in float8 or float16 lanes: the same tree, the same results (the packet's
    camera rounds differently by an ulp, so a step may land eps apart)."""
    sc = scenes[name]
    # 101 x 62: tiles (4 x 2 or 4 x 4 pixels) inside the image read and write whole rows, the
    # right column and (16 lanes) the bottom row of tiles lane by lane; both paths are compared
    a = render_cache(sc, "sphere", size=(101, 62))
    b = render_cache(sc, "sphere", size=(101, 62), lanes=lanes)
    assert (a.hit != b.hit).sum() <= 2
    m = a.hit & b.hit
    eps = sc.render.get("eps", 1e-4)
    assert np.abs(a.depth[m] - b.depth[m]).max() <= 2 * eps + f32_slack(a.depth[m]).max()
    assert (
        np.array_equal(a.status == F.BUDGET, b.status == F.BUDGET)
        or abs(int((a.status == F.BUDGET).sum()) - int((b.status == F.BUDGET).sum())) <= 2
    )
    assert abs(a.steps.mean() - b.steps.mean()) < 0.01 * a.steps.mean() + 0.1
    cos = np.sum(a.normal[m] * b.normal[m], -1)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 1.0


@pytest.mark.parametrize("method", ["sphere", "segment"])
def test_relative_eps_in_lanes(scenes, render_cache, method):
    """eps_mode = "relative" (a hit where d < eps t, t from the eye) in the packet kernels: the
    scalar kernel's steps and hits, which differ from the absolute eps of the same number (the
    stability cases run relative eps on the scalar kernels only)."""
    sc = scenes["torus"]
    kw = {"size": (40, 30), "eps": 2e-3}
    rel = render_cache(sc, method, eps_mode="relative", **kw)
    rel16 = render_cache(sc, method, eps_mode="relative", lanes=16, **kw)
    abs16 = render_cache(sc, method, lanes=16, **kw)
    assert rel.hit.sum() > 300 and np.array_equal(rel.hit, rel16.hit)
    assert abs(rel.steps.mean() - rel16.steps.mean()) < 0.01 * rel.steps.mean()
    assert rel16.steps.mean() < 0.9 * abs16.steps.mean()  # eps t is the larger: fewer steps
    m = rel.hit
    assert np.all(
        np.abs(rel.depth[m] - rel16.depth[m])
        <= 2 * kw["eps"] * rel.depth[m] + f32_slack(rel.depth[m])
    )


def test_portable_packet_form_matches(scenes, render_cache, monkeypatch):
    """The packet kernels as other devices build them (OpenCL builtins, not builtins.cl's inline
    forms: SDFBENCH_INLINE_BUILTINS=0), in 8 lanes (PoCL's 16-lane library calls do not build on
    AVX2), give the frame of the inline form: the row loads and stores, and the lane-by-lane edge."""
    sc = scenes["torus"]
    a = render_cache(sc, "sphere", size=(101, 62), lanes=8)
    monkeypatch.setenv("SDFBENCH_INLINE_BUILTINS", "0")
    b = sdfbench.render(sc, "sphere", size=(101, 62), lanes=8)
    assert np.array_equal(a.hit, b.hit) and np.array_equal(a.status, b.status)
    assert np.abs(a.depth[a.hit] - b.depth[a.hit]).max() <= f32_slack(a.depth[a.hit]).max()
    assert abs(int(a.steps.sum()) - int(b.steps.sum())) <= 2


def test_packet_form_closed_form(scenes, render_cache):
    sc = scenes["sphere"]
    eps = sc.render["eps"]
    fr = render_cache(sc, "sphere", lanes=16)
    o, d = sc.camera.rays()
    _check_one_sided(
        fr,
        ray_sphere(o, d, (0, 0, 0), 1.0),
        ray_sphere(o, d, (0, 0, 0), 1.0 + eps),
        f"eps {eps}, packet",
    )


def test_planar_relaxation_never_takes_more_steps(scenes, render_cache):
    """relax_rule planar (Balint and Valasek 2018): on every bundled scene with an analytic bound no
    more steps per ray than plain sphere tracing, >= 30% fewer on flat-faces, and the same hit mask
    except on rays where one of the two ran out of budget."""
    from sdfbench.frame import BUDGET

    for name, sc in scenes.items():
        if "analytic" not in sc.supports:
            continue
        size = (80, 60)
        base = render_cache(sc, "sphere", size=size)
        fr = render_cache(sc, "relaxed", size=size, relax_rule="planar", omega=1.9)
        mean = lambda f: f.steps[f.steps > 0].mean()
        assert mean(fr) <= mean(base), name
        diff = fr.hit != base.hit
        assert not np.any(diff & (fr.status != BUDGET) & (base.status != BUDGET)), name
        if name == "flat-faces":
            assert mean(fr) <= 0.7 * mean(base)


@pytest.mark.parametrize("method", ["sphere", "relaxed"])
def test_landing_makes_eps_a_distance(scenes, render_cache, method):
    """landing = "secant" on blobs at eps 1e-4: the plain hit stops eps R / |n.d| short (R ~ 7-16,
    p99 ~ 7e-3 here); landed, the depth is within 2 eps of the certified reference (p99), never
    past it by more than the landing's tolerance, the mask and the stepped-through count
    unchanged, and the fallbacks counted in meta (they keep the plain hit: t_end = depth)."""
    from sdfbench.compare.metrics import compare
    from sdfbench.truth import golden

    sc = scenes["blobs"]
    size, ref = golden.golden_size(sc), golden.load_golden(sc)
    plain = render_cache(sc, method, size=size)
    landed = render_cache(sc, method, size=size, landing="secant")
    mp, ml = compare(plain, ref), compare(landed, ref)
    eps = landed.meta["params"]["eps"]
    assert mp.get("depth.p99") > 10 * eps  # what landing is for
    assert ml.get("depth.p99") <= 2 * eps
    assert np.array_equal(plain.hit, landed.hit) and ml.get("stepped_through") == mp.get(
        "stepped_through"
    )
    land = landed.meta["landing"]
    hit = landed.hit
    assert land["landed"] + land["fallback"] == hit.sum() and land["fallback"] < 0.01 * hit.sum()
    assert np.all(landed.extra["t_end"][hit] <= landed.depth[hit])


def test_landing_refuses_the_packet_kernels(scenes):
    with pytest.raises(sdfbench.InputError, match="scalar kernels only"):
        sdfbench.render(scenes["sphere"], "sphere", size=(8, 6), landing="secant", lanes=16)


INSIDE_EYE = {
    "camera": {"eye": [0.2, 0.1, -0.3], "target": [0, 0, 1], "size": [37, 23], "fov_y": 120},
    "shape": {"type": "box", "half_size": [1, 1, 1]},
    "bounds": {"min": [-1.5, -1.5, -0.5], "max": [1.5, 1.5, 1.5]},
}


@pytest.mark.parametrize("name", ["sphere", "torus", "flat-faces", "eye-inside"])
@pytest.mark.parametrize(
    "precision, lanes", [("float", 1), ("float", 16), ("float", 8), ("double", 1)]
)
def test_kernel_rays_match_the_host_rays(scenes, name, precision, lanes):
    """The camera rays the kernels make (ray_mode 1: make_ray, packet_make_rays) are the host's
    float64 rays (rays.ray_buffer) to a few roundings of the largest coordinate (the eye's or the
    bounds'): the entries, directions and t0 within RAY_ROUNDINGS of them, the length (a
    difference of two of them) within twice that; the same rays miss the bounds.  Also where the
    eye is inside the bounds (t0 = 0) and the image is not a whole number of tiles."""
    from sdfbench.trace.probes import kernel_rays
    from sdfbench.trace.rays import ray_buffer
    from sdfbench.trace.tracer import RAY_ROUNDINGS

    sc = S.from_dict(INSIDE_EYE) if name == "eye-inside" else scenes[name]
    size, t_max = (37, 23), 50.0
    got = kernel_rays(sc, size, t_max, precision, lanes).reshape(-1, 8)
    ref = ray_buffer(sc, size, t_max, np.float64).reshape(-1, 8)
    inside = ref[:, 7] >= 0
    assert np.array_equal(got[:, 7] >= 0, inside) and inside.sum() > 100
    reach = max(np.abs(sc.camera.eye).max(), np.abs(sc.bounds).max())
    u = 2.0 ** (-24 if precision == "float" else -53) * RAY_ROUNDINGS
    bound = np.array([reach] * 3 + [1] * 3 + [reach, 2 * reach]) * u
    err = np.abs(got - ref)[inside]
    assert (err <= bound).all(), (
        f"worst field errors {err.max(0) / (bound / RAY_ROUNDINGS)} roundings"
    )
    if name == "eye-inside":
        assert (ref[inside, 6] == 0).all() and (got[inside, 6] == 0).all()


def test_rays_are_made_in_the_kernel_where_the_scene_is_near(scenes, monkeypatch):
    """A near scene's kernels make their rays (meta "rays": "kernel"), and the frame is the one
    traced on the host's rays but for where the march stops within eps (a step lands eps apart);
    a far scene's (a unit sphere 1e4 away) read the host's float64 entries ("host")."""
    from sdfbench.trace import tracer

    sc = scenes["torus"]
    for kw in ({}, {"lanes": 16}):
        made = sdfbench.render(sc, "sphere", size=(64, 48), **kw)
        with monkeypatch.context() as m:
            m.setattr(tracer, "ray_mode", lambda scene, p: 0)
            host = sdfbench.render(sc, "sphere", size=(64, 48), **kw)
        assert made.meta["rays"] == "kernel" and host.meta["rays"] == "host"
        assert np.array_equal(made.status, host.status)
        both = made.hit
        eps = made.meta["params"]["eps"]
        assert (
            np.abs(made.depth[both] - host.depth[both]).max()
            <= 2 * eps + f32_slack(host.depth[both]).max()
        )
    far = S.from_dict(
        {
            "camera": {"eye": [0, 0, -1e4], "target": [0, 0, 0], "size": [16, 16], "fov_y": 0.02},
            "shape": {"type": "sphere", "radius": 1.0},
        }
    )
    assert tracer.ray_mode(far, {"eps": 1e-3, "precision": "float"}) == 0
    assert tracer.ray_mode(far, {"eps": 1e-3, "precision": "double"}) == 1
