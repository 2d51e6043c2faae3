"""The mesh reference itself: against closed forms, closed and outward meshes, Embree against
trimesh's own ray caster, golden files reproducible and staleness detected."""

import json

import numpy as np
import pytest

import sdfbench
from sdfbench import paths
from sdfbench.truth import golden
from sdfbench.scene import model as S
from sdfbench.frame import INSIDE
from sdfbench.truth.reference import build_mesh, reference_frame
from sdfbench.compare.testing import assert_frame_close
from closed_form import ray_sphere


@pytest.fixture(scope="module")
def sphere_refs(scenes):
    sc = scenes["sphere"]
    return {res: reference_frame(sc, res, size=(96, 72)) for res in (32, 64, 128)}


def test_sphere_reference_converges_to_closed_form(scenes, sphere_refs):
    sc = scenes["sphere"]
    o, d = sc.camera.with_size((96, 72)).rays()
    t_true = ray_sphere(o, d, (0, 0, 0), 1.0)
    errs = {}
    for res, fr in sphere_refs.items():
        m = fr.hit & np.isfinite(t_true)
        errs[res] = np.mean(np.abs(fr.depth[m] - t_true[m]))
        assert fr.meta["certificate"]["kind"] == "closed_form"
    # marching cubes on a smooth surface: error ~ h^2, so about 4x per halving of h (allow 2.5x)
    assert errs[32] > 2.5 * errs[64] > 2.5 * 2.5 * errs[128], errs


def test_error_bound_tracks_the_true_error(scenes, sphere_refs):
    sc = scenes["sphere"]
    fr = sphere_refs[128]
    o, d = sc.camera.with_size((96, 72)).rays()
    t_true = ray_sphere(o, d, (0, 0, 0), 1.0)
    m = fr.hit & np.isfinite(t_true)
    err = np.abs(fr.depth[m] - t_true[m])
    b = fr.extra["depth_error_bound"][m]
    big = err > 1e-5  # above float32 noise of t
    ratio = np.median(b[big] / err[big])
    assert 0.5 < ratio < 2.0, ratio  # a first-order estimate: right on the median


def test_box_reference_closed_form():
    sc = S.from_dict({"camera": {"eye": [1.5, 1.2, -2.0], "target": [0, 0, 0], "size": [64, 48]},
                      "shape": {"type": "box", "half_size": [0.5, 0.4, 0.3]}})
    fr = reference_frame(sc, 96)
    c = fr.meta["certificate"]
    assert c["kind"] == "closed_form"
    # flat faces are exact in marching cubes; edges are cut by up to a voxel
    assert c["error_voxels"]["p50"] < 0.01 and c["error_voxels"]["max"] < 1.5


def test_meshes_closed_and_outward(scenes):
    for name, sc in scenes.items():
        if name in ("blob-field", "flat-faces"):
            continue  # slow to sample / open at the bounds: covered below
        m = build_mesh(sc, 48)
        assert m.info["outward"], name
        assert m.info["watertight"], (name, m.info)


def test_open_boundary_reported(scenes):
    m = build_mesh(scenes["flat-faces"], 48)
    assert not m.info["watertight"] and m.info["open_boundary_edges"] > 0


def test_rays_from_inside_are_inside():
    sc = S.from_dict({"camera": {"eye": [0.1, 0.0, 0.0], "target": [1, 0, 0], "size": [16, 12]},
                      "shape": {"type": "box", "half_size": [1, 1, 1]}})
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
    loc, idx_ray, _ = ray.intersects_location(o.reshape(-1, 3), d.reshape(-1, 3), multiple_hits=True)
    t_np = np.full(o.shape[0] * o.shape[1], np.inf)
    dist = np.linalg.norm(loc - o.reshape(-1, 3)[idx_ray], axis=-1)
    np.minimum.at(t_np, idx_ray, dist)  # unordered hits: keep the nearest
    t_np = t_np.reshape(30, 40)
    both = fr.hit & np.isfinite(t_np)
    assert np.sum(fr.hit != np.isfinite(t_np)) <= 2
    assert np.abs(fr.depth[both] - t_np[both]).max() < 1e-4


def test_perturbed_frame_fails_the_checks(scenes):
    sc = scenes["sphere"]
    ref = golden.load_golden(sc)
    test = sdfbench.render(sc, "sphere", size=golden.golden_size(sc))
    bounds = sc.expect["sphere"]["bounds"]
    assert_frame_close(test, ref, bounds)
    bad = sdfbench.Frame(depth=test.depth + np.float32(0.01), status=test.status, normal=test.normal,
                         steps=test.steps, meta=test.meta)
    with pytest.raises(AssertionError, match=r"depth_interior.p99 = .* \(bound .*\): fail"):
        assert_frame_close(bad, ref, bounds)


def test_bound_below_reference_error_cannot_judge(scenes):
    sc = scenes["csg"]
    ref = golden.load_golden(sc)
    with pytest.raises(AssertionError, match="cannot judge"):
        assert_frame_close(ref, ref, {"depth.p99": 1e-9})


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
    changed = S.from_dict({"name": "sphere", "camera": {"eye": [0, 0, -3], "target": [0, 0, 0], "size": [160, 120]},
                           "shape": {"type": "sphere", "radius": 0.9}})
    with pytest.raises(golden.StaleReference, match="stale"):
        golden.load_golden(changed, folder=tmp_path)


def test_compare_cli_json(scenes, tmp_path, capsys):
    from sdfbench.cli.main import main
    sc = scenes["sphere"]
    t = tmp_path / "t.npz"
    assert main(["render", sc.path, "--out", str(t), "--size", "160x120"]) == 0
    capsys.readouterr()
    assert main(["compare", str(t), str(paths.packaged_references() / "sphere.npz"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for k in ("depth", "depth_voxels", "depth_interior", "depth_silhouette", "normal_deg", "mask",
              "status", "steps", "reference_error"):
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
    nothing = dataclasses.replace(fr, status=np.zeros_like(fr.status), depth=np.full_like(fr.depth, np.inf))
    with pytest.raises(AssertionError, match="no data"):
        assert_frame_close(nothing, ref, bounds)
