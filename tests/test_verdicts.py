"""Verdicts that hold outside the bundled scenes: a frame's normals must be unit where it hits
(never renormalised silently), foreign frames' dtypes are read as what they are or refused with
the fix, and a bound names a metric that takes one."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import write_scene

import sdfbench
from sdfbench.compare.testing import assert_frame_close
from sdfbench.errors import InputError
from sdfbench.frame import Frame
from sdfbench.truth import golden


def _rotate(n: np.ndarray, degrees: float) -> np.ndarray:
    """Normals (..., 3) turned about an axis perpendicular to each (unit ones stay unit)."""
    a = np.cross(n, [0.3, 1.0, 0.2])
    a /= np.linalg.norm(a, axis=-1, keepdims=True)
    t = np.radians(degrees)
    return (
        n * np.cos(t)
        + np.cross(a, n) * np.sin(t)
        + a * (a * n).sum(-1, keepdims=True) * (1 - np.cos(t))
    )


@pytest.fixture(scope="module")
def sphere_pair(scenes):
    sc = scenes["sphere"]
    ref = golden.load_golden(sc)
    fr = sdfbench.render(sc, "sphere", size=golden.golden_size(sc))
    return fr, ref


def _save(tmp_path, fr: Frame, **replace) -> str:
    arrays = {k: v for k, v in fr.arrays().items()}
    arrays.update(replace)
    p = tmp_path / "f.npz"
    np.savez(p, **arrays)
    return str(p)


@pytest.mark.parametrize("scale,turn", [(2.0, 10.0), (0.5, 0.0), (1.01, 0.0), (1.002, 0.0)])
def test_non_unit_normals_are_refused_with_the_length(tmp_path, sphere_pair, scale, turn):
    """Before: normals scaled by 2 and turned 10 degrees scored normal_deg 0 (compare clipped the
    dot product) and passed normal_deg.p99 0.1."""
    fr, ref = sphere_pair
    n = fr.normal.copy()
    n[fr.hit] = _rotate(n[fr.hit].astype(np.float64), turn) * scale
    with pytest.raises(
        InputError, match=r"not unit within 0\.001 \(lengths .*renormalise|n / np.linalg.norm"
    ) as e:
        Frame.load(_save(tmp_path, fr, normal=n.astype(np.float32)))
    import re

    lo, hi = (
        float(v) for v in re.search(r"lengths ([\d.e+-]+)\.\.([\d.e+-]+)", e.value.message).groups()
    )
    assert lo <= scale * (1 + 1e-5) and hi >= scale * (1 - 1e-5), "the measured length is reported"
    bad = Frame(fr.depth, fr.status, n.astype(np.float32), fr.steps, dict(fr.meta), dict(fr.extra))
    with pytest.raises(AssertionError, match="not unit"):  # the Python API: the same refusal
        assert_frame_close(bad, ref, {"normal_deg.p99": 0.1})


def test_unit_normals_within_the_tolerance_pass(tmp_path, sphere_pair):
    fr, ref = sphere_pair
    n = fr.normal.copy()
    n[fr.hit] *= 1.0005
    assert Frame.load(_save(tmp_path, fr, normal=n)).hit.sum() == fr.hit.sum()


@pytest.mark.parametrize("dtype", [np.uint8, np.int8, np.float16, np.int16])
def test_quantised_normal_dumps_are_refused_with_how_to_decode(tmp_path, sphere_pair, dtype):
    fr, _ = sphere_pair
    n = fr.normal
    q = (
        np.round((n * 0.5 + 0.5) * 255).astype(dtype)
        if np.dtype(dtype).kind in "iu"
        else n.astype(dtype)
    )
    with pytest.raises(InputError, match="never renormalises silently"):
        Frame.load(_save(tmp_path, fr, normal=q))


def test_foreign_masks_and_depths(tmp_path, sphere_pair):
    fr, _ = sphere_pair
    base = {"depth": fr.depth, "normal": fr.normal}
    p = tmp_path / "g.npz"
    np.savez(p, **base, status=fr.hit)  # a bool status: the hint names `hit`
    with pytest.raises(InputError, match="give a bool mask as `hit`"):
        Frame.load(p)
    np.savez(p, **base, hit=fr.hit.astype(np.uint8))  # a 0/1 mask in integers is a mask
    assert (Frame.load(p).hit == fr.hit).all()
    np.savez(p, **base, hit=fr.hit.astype(np.uint8) * 3)
    with pytest.raises(InputError, match="a hit mask holds 0 and 1"):
        Frame.load(p)
    np.savez(p, normal=fr.normal, hit=fr.hit, depth=fr.depth.astype(np.float16))
    with pytest.raises(InputError, match="float16"):
        Frame.load(p)


@pytest.mark.parametrize(
    "key,words",
    [
        ("mask.mismatch", "did you mean 'mask.mismatch_fraction'"),
        ("depth.p999", "did you mean 'depth.p99'"),
        ("mask", "a group of metrics, not one; bound one of mask.false_hit"),
        ("depth_voxels", "a group of metrics"),
        ("mask.iou", "higher is better"),
        ("color.psnr", "higher is better"),
        ("nonsense", "valid keys: "),
    ],
)
def test_bound_keys_name_the_valid_ones(tmp_path, sphere_pair, key, words):
    """Before: `mask.mismatch` raised a bare KeyError from metrics.py, `mask` a TypeError, and
    `mask.iou` was taken as an upper bound."""
    fr, ref = sphere_pair
    with pytest.raises(InputError, match=words.replace("(", r"\(").replace(".", r"\.")):
        assert_frame_close(fr, ref, {key: 0.5})
    text = f'[camera]\neye = [0, 0, -3]\ntarget = [0, 0, 0]\n[shape]\ntype = "sphere"\nradius = 1.0\n[expect.sphere]\n"{key}" = 0.5\n'
    with pytest.raises(InputError, match=words.replace("(", r"\(").replace(".", r"\.")):
        sdfbench.load(write_scene(tmp_path, text))
