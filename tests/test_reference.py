"""The mesh reference itself: against closed forms, closed and outward meshes, Embree against
trimesh's own ray caster, golden files reproducible and staleness detected."""

import json
import time

import numpy as np
import pytest
from closed_form import ray_sphere
from conftest import SCENE_IDS, require

import sdfbench
from sdfbench import paths, system
from sdfbench.compare.testing import assert_frame_close
from sdfbench.frame import CERTIFIED, INSIDE, MESH_ONLY
from sdfbench.scene import model as S
from sdfbench.truth import golden
from sdfbench.truth.reference import build_mesh, reference_frame


@pytest.fixture(scope="module")
def sphere_refs(scenes):
    sc = scenes["sphere"]
    return {res: reference_frame(sc, res, size=(96, 72)) for res in (32, 64, 128)}


def test_certified_depth_is_the_closed_form_and_the_mesh_converges(scenes, sphere_refs):
    """Certified depth against the closed form (not shared code): within 1e-9 relative at every
    mesh resolution, every reference hit certified; the mesh's own depth (depth_mesh) converges
    as h^2 (about 4x per halving of h; allow 2.5x)."""
    sc = scenes["sphere"]
    o, d = sc.camera.with_size((96, 72)).rays()
    t_true = ray_sphere(o, d, (0, 0, 0), 1.0)
    mesh_errs = {}
    for res, fr in sphere_refs.items():
        assert fr.depth.dtype == np.float64 and fr.meta["certificate"]["kind"] == "closed_form"
        m = fr.hit & np.isfinite(t_true)
        assert np.all(fr.extra["truth"][fr.hit] == CERTIFIED), res
        assert np.max(np.abs(fr.depth[m] - t_true[m]) / t_true[m]) < 1e-9, res
        mesh_errs[res] = np.mean(np.abs(fr.extra["depth_mesh"][m] - t_true[m]))
    assert mesh_errs[32] > 2.5 * mesh_errs[64] > 2.5 * 2.5 * mesh_errs[128], mesh_errs


@pytest.mark.parametrize("res", [32, 64, 128])
def test_depth_error_bound_is_a_bound(scenes, sphere_refs, res):
    """On every certified pixel the stored bound covers the actual error against the closed form
    (float64 closed form: its own rounding is ~1e-15, far below the bound's rounding margin)."""
    sc = scenes["sphere"]
    fr = sphere_refs[res]
    o, d = sc.camera.with_size((96, 72)).rays()
    t_true = ray_sphere(o, d, (0, 0, 0), 1.0)
    m = (fr.extra["truth"] == CERTIFIED) & np.isfinite(t_true)
    err = np.abs(fr.depth[m] - t_true[m])
    assert m.sum() > 1000 and np.all(fr.extra["depth_error_bound"][m] >= err)


def test_box_reference_closed_form():
    sc = S.from_dict(
        {
            "camera": {"eye": [1.5, 1.2, -2.0], "target": [0, 0, 0], "size": [64, 48]},
            "shape": {"type": "box", "half_size": [0.5, 0.4, 0.3]},
        }
    )
    fr = reference_frame(sc, 96)
    c = fr.meta["certificate"]
    assert c["kind"] == "closed_form" and c["bound_covers_fraction"] == 1.0
    assert c["relative_error_max"] < 1e-9
    # flat faces are exact in marching cubes; edges are cut by up to a voxel
    assert c["mesh_error_voxels"]["p50"] < 0.01 and c["mesh_error_voxels"]["max"] < 1.5


def test_lost_features_are_certified_from_f(scenes):
    """A plate thinner than the mesh's voxel: where marching cubes loses it, the march on f still
    brackets it, and f defines the surface: those pixels are certified hits (class 1, counted as
    `recovered`), never left out.  Before, they were class 3 and excluded from every metric, the mask
    included, so a frame that missed all of them passed the mask check."""
    from sdfbench.compare.metrics import compare
    from sdfbench.frame import CERTIFIED, DISAGREE

    sc = scenes["thin-plate"]
    fr = reference_frame(sc, 64, size=(64, 48))
    lost = fr.hit & ~np.isfinite(fr.extra["depth_mesh"])  # f hits where the mesh has nothing
    assert lost.sum() > 50 and fr.meta["truth"]["reasons"]["recovered"] >= lost.sum()
    assert (fr.extra["truth"][lost] == CERTIFIED).all() and not (
        fr.extra["truth"] == DISAGREE
    ).any()
    test = sdfbench.render(sc, "sphere", size=(64, 48))
    assert np.sum(test.hit & lost) > 0.9 * lost.sum()  # the tracer sees the plate there
    m = compare(test, fr)
    assert m.get("pixels.excluded") == 0 and m.get("reference_error.certified_fraction") > 0.99
    blind = sdfbench.Frame(
        test.depth.copy(), test.status.copy(), test.normal.copy(), test.steps, dict(test.meta)
    )
    blind.status[lost], blind.depth[lost], blind.normal[lost] = (
        0,
        np.inf,
        0,
    )  # misses every lost pixel
    assert compare(blind, fr).get("mask.false_miss") >= lost.sum()


@pytest.mark.parametrize("name", ["blobs", "blob-field"])
def test_segment_bound_certifies_the_same_depths_for_less(scenes, monkeypatch, name):
    """The certifying march on the blobs' segment bound as well as their ball: the same depth on
    every pixel both certify (to float64 rounding of the probe brackets), no fewer pixels certified,
    and fewer than half the evaluations of f a ray (a lambda counted as one)."""
    import functools

    from sdfbench.truth import certify

    sc = scenes[name]
    size, mesh = (40, 30), build_mesh(sc, 64)
    plain = certify.certify
    frames = {}
    for segment in (False, True):
        monkeypatch.setattr(certify, "certify", functools.partial(plain, segment=segment))
        frames[segment] = reference_frame(sc, size=size, mesh=mesh)
    ball, seg = frames[False], frames[True]
    both = (ball.extra["truth"] == CERTIFIED) & (seg.extra["truth"] == CERTIFIED) & ball.hit
    assert both.sum() > 0.3 * ball.hit.sum()
    assert np.allclose(ball.depth[both], seg.depth[both], rtol=1e-13, atol=0)
    assert np.sum(seg.extra["truth"] == CERTIFIED) >= np.sum(ball.extra["truth"] == CERTIFIED)
    ev = [f.meta["truth"]["evaluations_per_ray"]["mean"] for f in (ball, seg)]
    assert ev[1] < 0.5 * ev[0], f"evaluations a ray: ball {ev[0]:.1f}, segment {ev[1]:.1f}"


def test_a_mesh_is_built_once_per_scene_and_resolution(scenes, monkeypatch):
    """mesh_of: the reference, the golden and the bench's mesh cells of one scene and resolution
    share one build in a process; another resolution or scene is another build; past
    MESHES_KEPT_BYTES the oldest is dropped (the newest is always kept)."""
    from collections import OrderedDict

    from sdfbench.truth import reference

    built = []
    monkeypatch.setattr(reference, "_MESHES", OrderedDict())
    monkeypatch.setattr(
        reference,
        "build_mesh",
        lambda sc, res, cube=False: built.append((sc.name, res)) or build_mesh(sc, res, cube=cube),
    )
    a = reference.mesh_of(scenes["sphere"], 24)
    assert reference.mesh_of(scenes["sphere"], 24) is a and built == [("sphere", 24)]
    reference.mesh_of(scenes["sphere"], 16), reference.mesh_of(scenes["torus"], 16)
    assert built == [("sphere", 24), ("sphere", 16), ("torus", 16)]
    monkeypatch.setattr(reference, "MESHES_KEPT_BYTES", 0)
    reference.mesh_of(scenes["sphere"], 24)
    assert list(reference._MESHES) == [(scenes["sphere"].hash, 24, False)] and len(built) == 3


def test_two_threads_asking_at_once_share_one_build(scenes, monkeypatch):
    """mesh_of: a second thread that asks for the mesh while the first builds it waits for that
    build (one build, one mesh for both), as bench cells in an executor's threads do."""
    import threading
    from collections import OrderedDict

    from sdfbench.truth import reference

    monkeypatch.setattr(reference, "_MESHES", OrderedDict())
    building, built = threading.Event(), []

    def counting_build(sc, res, cube=False):
        built.append(res)
        building.set()
        time.sleep(0.5)  # the second thread asks meanwhile
        return build_mesh(sc, res, cube=cube)

    monkeypatch.setattr(reference, "build_mesh", counting_build)
    got = [None, None]

    def ask(i):
        got[i] = reference.mesh_of(scenes["sphere"], 20)

    first = threading.Thread(target=ask, args=(0,))
    first.start()
    assert building.wait(30)
    second = threading.Thread(target=ask, args=(1,))
    second.start()
    first.join(60), second.join(60)
    assert built == [20] and got[0] is got[1] is not None


@pytest.mark.parametrize(
    "name", [n for n in SCENE_IDS if n not in ("blob-field", "flat-faces")]
)  # those two: slow to sample / open at the bounds, covered below
def test_meshes_closed_and_outward(scenes, name):
    sc = scenes[name]
    if sc.user_maps:  # its f runs on GL
        require("gl")
    m = build_mesh(sc, 48)
    assert m.info["outward"], name
    assert m.info["watertight"], (name, m.info)


def test_mesh_measures_with_and_without_pymeshlab(scenes, monkeypatch):
    """The Hausdorff distance of the sphere's meshes at res and res/2 is within the coarse mesh's
    voxel (marching cubes puts vertices on the grid's edges, within one voxel of the surface);
    without pymeshlab (the `measures` extra) the measure says how to install it and the rest stays."""
    from sdfbench.truth.reference import mesh_measures

    require("meshlab")
    sc = scenes["sphere"]
    fine, coarse = build_mesh(sc, 32), build_mesh(sc, 16)
    got = mesh_measures(sc, fine, coarse, samples=2000)
    assert 0 < got["hausdorff"]["max"] < coarse.grid.h, got["hausdorff"]
    monkeypatch.setenv("SDFBENCH_WITHOUT", "meshlab")
    got = mesh_measures(sc, fine, coarse, samples=2000)
    assert system.PARTS["meshlab"].install in got["hausdorff"]["unavailable"]
    assert got["surface_to_mesh"]["max"] < fine.grid.h


def test_open_boundary_reported(scenes):
    m = build_mesh(scenes["flat-faces"], 48)
    assert not m.info["watertight"] and m.info["open_boundary_edges"] > 0


def test_rays_from_inside_are_inside():
    sc = S.from_dict(
        {
            "camera": {"eye": [0.1, 0.0, 0.0], "target": [1, 0, 0], "size": [16, 12]},
            "shape": {"type": "box", "half_size": [1, 1, 1]},
        }
    )
    fr = reference_frame(sc, 64)
    assert np.all(fr.status == INSIDE)


def test_embree_matches_trimesh_ray_caster(scenes):
    import trimesh

    sc = scenes["torus"]
    mesh = build_mesh(sc, 64)
    fr = reference_frame(sc, 64, size=(40, 30), mesh=mesh)
    o, d = sc.camera.with_size((40, 30)).rays()
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    ray = trimesh.ray.ray_triangle.RayMeshIntersector(tm)  # trimesh's pure-numpy caster
    loc, idx_ray, _ = ray.intersects_location(
        o.reshape(-1, 3), d.reshape(-1, 3), multiple_hits=True
    )
    t_np = np.full(o.shape[0] * o.shape[1], np.inf)
    dist = np.linalg.norm(loc - o.reshape(-1, 3)[idx_ray], axis=-1)
    np.minimum.at(t_np, idx_ray, dist)  # unordered hits: keep the nearest
    t_np = t_np.reshape(30, 40)
    mesh_hit = np.isfinite(fr.extra["depth_mesh"])
    both = mesh_hit & np.isfinite(t_np)
    assert np.sum(mesh_hit != np.isfinite(t_np)) <= 2
    assert np.abs(fr.extra["depth_mesh"][both] - t_np[both]).max() < 1e-4


def test_embree_casts_on_the_cores_the_process_may_use(scenes, monkeypatch):
    """Caster's threads default to the process's cores (as PoCL's CPU device uses every core), so
    that bench's "x Embree" compares like with like; split over any number of threads, the hits
    are the same."""
    from sdfbench.truth import reference

    mesh = build_mesh(scenes["torus"], 32)
    o, d = scenes["torus"].camera.with_size((40, 30)).rays()
    rays = (o.reshape(-1, 3).astype(np.float32), d.reshape(-1, 3).astype(np.float32))
    far = np.full(len(rays[0]), 10.0, np.float32)
    monkeypatch.setattr(reference, "usable_cores", lambda: 7)
    seven = reference.Caster(mesh)
    assert seven.threads == 7 and reference.Caster(mesh, threads=1).threads == 1
    t7, p7 = seven.cast(*rays, far)
    t1, p1 = reference.Caster(mesh, threads=1).cast(*rays, far)
    assert np.isfinite(t7).any() and np.array_equal(t7, t1) and np.array_equal(p7, p1)


def test_perturbed_frame_fails_the_checks(scenes):
    sc = scenes["sphere"]
    ref = golden.load_golden(sc)
    test = sdfbench.render(sc, "sphere", size=golden.golden_size(sc))
    bounds = sc.expect["sphere"]["bounds"]
    assert_frame_close(test, ref, bounds)
    bad = sdfbench.Frame(
        depth=test.depth + np.float32(0.01),
        status=test.status,
        normal=test.normal,
        steps=test.steps,
        meta=test.meta,
    )
    with pytest.raises(AssertionError, match=r"depth_interior.p99 = .* \(bound .*\): fail"):
        assert_frame_close(bad, ref, bounds)


def test_bound_below_reference_error_cannot_judge(scenes):
    sc = scenes["csg"]
    ref = golden.load_golden(sc)
    with pytest.raises(AssertionError, match="cannot judge"):
        assert_frame_close(ref, ref, {"depth.p99": 1e-15})  # certified to ~1e-12: 1e-15 is below it


def test_uncertified_reference_cannot_judge_depth(scenes):
    """A reference whose depth is certified on under 99% of the common hits cannot judge a depth
    bound (the p99 may lie among the rest), whatever the measured value."""
    ref = golden.load_golden(scenes["csg"])
    worse = sdfbench.Frame(
        ref.depth, ref.status, ref.normal, ref.steps, dict(ref.meta), dict(ref.extra)
    )
    b, t = ref.extra["depth_error_bound"].copy(), ref.extra["truth"].copy()
    fifth = t[::5]  # a fifth of the pixels: mesh only (a NaN bound where truth still says
    fifth[fifth == CERTIFIED] = MESH_ONLY  # certified would be a damaged reference, refused)
    b[::5] = np.nan
    worse.extra["depth_error_bound"], worse.extra["truth"] = b, t
    with pytest.raises(AssertionError, match="of the reference's hits .* are certified"):
        assert_frame_close(ref, worse, {"depth.p99": 1.0})
    for key in (
        "normal_deg.p99",
        "mask.mismatch_fraction",
    ):  # what the uncertified pixels can hide, too
        with pytest.raises(AssertionError, match="cannot judge"):
            assert_frame_close(ref, worse, {key: 10.0})


def test_golden_reproduces(scenes, tmp_path):
    sc = scenes["sphere"]
    fresh = golden.build_golden(sc, folder=tmp_path)
    stored = golden.load_golden(sc)
    assert np.array_equal(fresh.status, stored.status)
    m = fresh.hit
    # the same libraries and inputs reproduce bit for bit; across library versions, allow float32 noise
    assert np.abs(fresh.depth[m] - stored.depth[m]).max() <= 1e-5
    man = json.loads((tmp_path / "manifest.json").read_text())
    assert man["sphere"]["scene_hash"] == sc.hash


def test_stale_reference_is_reported(scenes, tmp_path):
    sc = scenes["sphere"]
    golden.build_golden(sc, folder=tmp_path)
    changed = S.from_dict(
        {
            "name": "sphere",
            "camera": {"eye": [0, 0, -3], "target": [0, 0, 0], "size": [160, 120]},
            "shape": {"type": "sphere", "radius": 0.9},
        }
    )
    with pytest.raises(golden.StaleReference, match="stale"):
        golden.load_golden(changed, folder=tmp_path)


def test_compare_cli_json(scenes, tmp_path, capsys):
    from sdfbench.cli.main import main

    sc = scenes["sphere"]
    t = tmp_path / "t.npz"
    assert (
        main(["render", sc.path, "--out", str(t)]) == 0
    )  # the camera's size: the golden reference's
    capsys.readouterr()
    assert main(["compare", str(t), str(paths.packaged_references() / "sphere.npz"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for k in (
        "depth",
        "depth_voxels",
        "depth_interior",
        "depth_silhouette",
        "normal_deg",
        "mask",
        "status",
        "steps",
        "reference_error",
    ):
        assert k in d
    assert d["mask"]["iou"] > 0.99


def test_assert_frame_close_fails_on_invalid_frames_and_on_no_data(scenes, render_cache):
    """A NaN or inf depth on a HIT pixel, or no pixel hit in both, never passes."""
    import dataclasses

    sc = scenes["sphere"]
    ref = golden.load_golden(sc)
    fr = render_cache(sc, "sphere", size=golden.golden_size(sc))
    bounds = {"depth_interior.p99": 1.0, "mask.mismatch_fraction": 1.0}
    assert_frame_close(fr, ref, bounds)
    for bad in (np.nan, np.inf):
        depth = fr.depth.copy()
        depth[np.argwhere(fr.hit)[0][0], np.argwhere(fr.hit)[0][1]] = bad
        with pytest.raises(AssertionError, match="depth"):
            assert_frame_close(dataclasses.replace(fr, depth=depth), ref, bounds)
    nothing = dataclasses.replace(
        fr, status=np.zeros_like(fr.status), depth=np.full_like(fr.depth, np.inf)
    )
    with pytest.raises(AssertionError, match="no data"):
        assert_frame_close(nothing, ref, bounds)


@pytest.mark.parametrize(
    "name,size",
    [
        ("sphere", None),
        ("ellipsoid", None),
        ("thin-plate", None),
        ("flat-faces", None),
        ("flat-faces", (640, 480)),
    ],
)
def test_certified_depth_against_closed_forms(scenes, name, size):
    """Certified depth against the closed forms (spheres, boxes, planes and their unions, clipped
    to the bounds): within 1e-9 relative, the bound covering the error on every certified pixel,
    the mask equal off the pixels where the mesh lost the surface, and >= 99% of the hits
    certified.  At 640x480 flat-faces has rays that clip the box's bottom edge by a sliver thinner
    than the bracket scan's spacing: the balls must stop there rather than certify the plane behind."""
    from sdfbench.frame import DISAGREE, MESH_ONLY
    from sdfbench.truth.closed_form import first_hit

    sc = scenes[name]
    size = size or golden.golden_size(sc)
    fr = (
        golden.load_golden(sc)
        if size == golden.golden_size(sc)
        else reference_frame(sc, golden.golden_res(sc), size=size)
    )
    o, d = sc.camera.with_size(size).rays()
    t_cf = first_hit(sc.shape, o, d, bounds=sc.bounds)
    truth = fr.extra["truth"]
    c = (truth == CERTIFIED) & np.isfinite(t_cf)
    err = np.abs(fr.depth[c] - t_cf[c])
    assert np.max(err / t_cf[c]) < 1e-9
    assert np.all(fr.extra["depth_error_bound"][c] >= err)
    assert (
        np.sum((fr.hit != np.isfinite(t_cf)) & ~np.isin(truth, (MESH_ONLY, DISAGREE))) == 0
    )  # off the left-out pixels
    assert np.mean(truth[fr.hit] == CERTIFIED) >= 0.99
