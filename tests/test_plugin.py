"""The pytest plugin (entry point pytest11) in a user's suite of its own, run by pytester: the
certified reference fixture, and an assertion that writes the images of a failing comparison."""

import pytest

pytest_plugins = ["pytester"]

USER_TESTS = """
import numpy as np
import sdfbench
from sdfbench.truth import closed_form

SCENE = {scene!r}

def _closed_form_frame(ref, scene, shift=0.0):
    o, d = scene.camera.with_size(ref.shape[::-1]).rays()
    t = closed_form.first_hit(scene.shape, o, d) + shift
    hit = np.isfinite(t)
    p = o + np.where(hit, t, 0)[..., None] * d
    n = np.where(hit[..., None], p / np.linalg.norm(p, axis=-1, keepdims=True), 0)
    return sdfbench.Frame(depth=np.where(hit, t, np.inf).astype(np.float32), status=hit.astype(np.uint8),
                          normal=n.astype(np.float32), steps=np.zeros(hit.shape, np.int32),
                          meta={{"scene_hash": scene.hash}})

def test_good(sdf_reference, sdf_assert_close):
    scene = sdfbench.load(SCENE)
    ref = sdf_reference(SCENE, size=(40, 30))
    assert ref.meta["truth"]["counts"]["certified"] > 0
    sdf_assert_close(_closed_form_frame(ref, scene), ref, {{"depth.p99": 1e-5, "mask.mismatch_fraction": 0.01}})

def test_bad(sdf_reference, sdf_assert_close):
    scene = sdfbench.load(SCENE)
    ref = sdf_reference(scene, size=(40, 30))
    sdf_assert_close(_closed_form_frame(ref, scene, shift=0.01), ref, {{"depth.p99": 1e-3}})
"""


def test_plugin_in_a_users_suite(pytester, scenes, tmp_path):
    pytester.makepyfile(test_user=USER_TESTS.format(scene=str(scenes["sphere"].path)))
    failures = tmp_path / "failures"
    # the entry point loads the plugin, as in any suite where sdfbench is installed
    # (pytest-playwright keeps process-wide state that cannot nest: off in the inner run)
    r = pytester.runpytest_inprocess("-p", "no:playwright", f"--sdfbench-failures={failures}", "-q")
    r.assert_outcomes(passed=1, failed=1)
    r.stdout.fnmatch_lines(["*depth.p99 = 0.01* (bound 0.001): fail*", f"*images in {failures}*"])
    folder = failures / "test_user.py_test_bad"
    names = {p.name for p in folder.iterdir()}
    assert names >= {
        "depth_error.png",
        "mask_difference.png",
        "test.depth.png",
        "reference.depth.png",
    }
    assert "test.steps.png" not in names and "reference.steps.png" not in names, (
        "no blank steps images"
    )


def test_strict_reference_refuses_another_size(sdf_reference, scenes):
    with pytest.raises(ValueError, match="golden reference at"):
        sdf_reference(scenes["sphere"], size=(40, 30), strict=True)
