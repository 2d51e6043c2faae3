"""Distance transforms against scipy's exact EDT, and the grid tracer's measured behaviour."""

import numpy as np
import pytest

import sdfbench
from sdfbench.compare.metrics import compare
from sdfbench.errors import InputError
from sdfbench.frame import INVALID
from sdfbench.scene import model as S
from sdfbench.trace import runtime as clrt
from sdfbench.trace.distance import distance_grid, exact_transform, vector_transform
from sdfbench.truth import golden

HALF_VOXEL = 0.5


@pytest.mark.parametrize("name", ["sphere", "csg", "blobs", "torus", "flat-faces"])
def test_danielsson_within_half_a_voxel(scenes, name):
    g = distance_grid(scenes[name], 48)
    err = (g.distance - exact_transform(g.inside, g.spacing)) / g.spacing
    assert np.abs(err).max() <= HALF_VOXEL, np.abs(err).max()


def test_paper_variant_error_is_measured_and_larger(scenes):
    sc = scenes["sphere"]
    full = distance_grid(sc, 48)
    paper = distance_grid(sc, 48, variant="paper")
    ex = exact_transform(full.inside, full.spacing)
    e_full = np.abs(full.distance - ex).max() / full.spacing
    e_paper = np.abs(paper.distance - ex).max() / full.spacing
    print(f"max error: full {e_full:.3f} voxels, paper {e_paper:.3f} voxels")
    assert e_paper > 2 * e_full  # the simplified window misses diagonal paths


def test_plane_distances_exact():
    rt = clrt.runtime()
    inside = np.zeros((20, 17, 15), bool)
    inside[:, :6, :] = True  # the half-space y < 6 in samples
    d, _ = vector_transform(inside, 0.1, rt)
    assert np.allclose(d, exact_transform(inside, 0.1), atol=1e-6)


@pytest.mark.parametrize("shape", [(37, 23, 50), (5, 40, 17), (31, 3, 2), (1, 1, 33), (16, 16, 16)])
def test_danielsson_on_odd_shapes(shape):
    """Shapes off the kernel's 16 lanes, thin and single-voxel axes: the padding must neither act
    as a feature nor change, whatever the shape."""
    rng = np.random.default_rng(sum(shape))
    inside = rng.random(shape) < 0.03
    inside.flat[0] = True
    inside.flat[-1] = False
    d, _ = vector_transform(inside, 0.5, clrt.runtime())
    assert np.abs(d - exact_transform(inside, 0.5)).max() <= HALF_VOXEL * 0.5


def test_portable_kernels_give_the_same_transform(monkeypatch):
    """Devices other than PoCL's CPU build distance.cl without builtins.cl (squares by widening
    and multiplying, not vpmaddwd; no prefetch): with SDFBENCH_INLINE_BUILTINS=0 PoCL builds that
    form, and its integer vectors must give the same distances bit for bit, on a shape off the
    16 lanes in every axis."""
    rng = np.random.default_rng(7)
    inside = rng.random((37, 23, 50)) < 0.05
    rt = clrt.runtime()
    assert rt.inline_builtins
    fast, _ = vector_transform(inside, 0.5, rt)
    monkeypatch.setenv("SDFBENCH_INLINE_BUILTINS", "0")
    assert not rt.inline_builtins
    portable, _ = vector_transform(inside, 0.5, rt)
    assert np.array_equal(fast, portable)


def test_breakdown_adds_up_to_the_kernel_time():
    inside = np.zeros((20, 17, 40), bool)
    inside[5:9, 4:12, 10:30] = True
    b = {}
    _, ms = vector_transform(inside, 1.0, clrt.runtime(), breakdown=b)
    stages = {"dt_load", "dt_swap", "dt_finish"} | {f"pass {s}{a}" for s in "+-" for a in "xyz"}
    assert set(b) == stages | {"gaps"}
    assert sum(v for k, v in b.items() if k != "gaps") == pytest.approx(ms)
    assert b["gaps"] >= 0


def test_single_inside_voxel():
    rt = clrt.runtime()
    inside = np.zeros((9, 11, 7), bool)
    inside[4, 5, 3] = True
    d, _ = vector_transform(inside, 1.0, rt)
    assert np.allclose(d, exact_transform(inside, 1.0), atol=1e-6)
    assert d[4, 5, 3] == -1.0  # nearest outside sample one step away


def test_empty_grid_is_an_error():
    sc = S.from_dict(
        {
            "camera": {"eye": [0, 0, -3], "target": [0, 0, 0]},
            "shape": {"type": "sphere", "radius": 0.5},
            "bounds": {"min": [2, 2, 2], "max": [3, 3, 3]},
        }
    )
    with pytest.raises(InputError, match="empty"):
        distance_grid(sc, 16)


def test_non_cubic_bounds(scenes):
    g = distance_grid(scenes["flat-faces"], 40)
    assert g.distance.shape[0] == 40 and g.distance.shape[1] < 20
    assert np.abs(g.distance - exact_transform(g.inside, g.spacing)).max() <= HALF_VOXEL * g.spacing


def test_memory_refused_before_allocation(scenes, monkeypatch):
    from sdfbench.scene import sampling

    monkeypatch.setattr(sampling, "available_bytes", lambda: 1 << 20)
    with pytest.raises(InputError, match="GiB"):
        distance_grid(scenes["sphere"], 256)


def test_grid_tracer_needs_its_correction(scenes):
    """Without the conservative correction, fixed steps on sample-to-sample distances land inside
    the solid on many rays (INVALID: no bracket); with it, the mask matches the reference."""
    sc = scenes["blobs"]
    ref = golden.load_golden(sc)
    size = golden.golden_size(sc)
    on = sdfbench.render(sc, "grid", size=size, res=128, iters=20)
    off = sdfbench.render(sc, "grid", size=size, res=128, iters=20, correction=0.0)
    m_on = compare(on, ref)
    assert (off.status == INVALID).sum() > 10 * max(1, (on.status == INVALID).sum())
    assert m_on.get("mask.mismatch_fraction") < 0.05
    assert m_on.get("depth_interior.p99") < 4 * ref.meta["voxel"]


def test_image_and_buffer_sampling_agree(scenes):
    sc = scenes["sphere"]
    a = sdfbench.render(sc, "grid", size=(80, 60), res=64, iters=20)
    b = sdfbench.render(sc, "grid", size=(80, 60), res=64, iters=20, sampler="image")
    assert (a.hit != b.hit).sum() <= 0.01 * a.hit.size


def test_mesh_scene_is_grid_only_with_a_clear_error(scenes, tmp_path, capsys):
    from sdfbench.cli.main import main

    rc = main(
        [
            "render",
            scenes["icosahedron"].path,
            "--method",
            "sphere",
            "--out",
            str(tmp_path / "o.npz"),
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "icosahedron.toml: shape:" in err and "grid" in err
    assert not (tmp_path / "o.npz").exists()


def test_mesh_reference_is_exact_and_sampled_sdf_matches_libigl(scenes, rng):
    import igl

    sc = scenes["icosahedron"]
    ref = golden.load_golden(sc)
    assert ref.meta["certificate"]["kind"] == "exact_mesh"
    assert np.all(ref.extra["depth_error_bound"] == 0)
    node = sc.shape
    v, f = node.mesh
    _, origin, h = node.sdf
    p = rng.uniform(v.min(0), v.max(0), size=(3000, 3))
    exact = igl.signed_distance(p, v, f, sign_type=igl.SIGNED_DISTANCE_TYPE_PSEUDONORMAL)[0]
    # trilinear of a distance sampled at h: exact on planes, off by at most ~h/2 near edges/vertices
    assert np.abs(sc.f(p) - exact).max() < 0.5 * h
    # the mesh hash does not depend on where the checkout is
    assert "sha256:" in sc.shape.params()["file"]


@pytest.mark.parametrize("lanes", [8, 16])
@pytest.mark.parametrize(
    "name,resumes",
    [
        ("sphere", 0),
        ("blobs", 0),
        ("csg", 0),
        ("flat-faces", 0),
        ("blobs", 4),
        ("blob-field", 4),
        ("icosahedron", 0),
    ],
)
def test_grid_packet_form_matches_scalar(scenes, name, resumes, lanes):
    sc = scenes[name]
    a = sdfbench.render(sc, "grid", size=(100, 60), res=64, iters=20, resumes=resumes)
    b = sdfbench.render(sc, "grid", size=(100, 60), res=64, iters=20, lanes=lanes, resumes=resumes)
    assert (a.status != b.status).sum() <= 2
    m = a.hit & b.hit
    # as many rays as may change status may also bracket a different root: a ray past a box edge
    # on flat-faces (100x60, pixel (52, 38)) finds the first root in lanes and one 6e-3 behind it
    # in the scalar kernel, whose float3 arithmetic rounds differently
    far = np.abs(a.depth[m] - b.depth[m]) > 2 * sc.render.get("eps", 1e-4) + 1e-5
    assert far.sum() <= 2, far.sum()


@pytest.mark.parametrize("name", ["blobs", "blob-field"])
def test_resumes_turn_grazing_misses_into_the_hits_behind(scenes, name):
    """The method ends a ray that stalls beside a surface it does not meet as a MISS (the probes
    find no inside point); marching on from the last probe finds what lies behind.  Measured on
    the golden frames at res 128, 20 iterations: blobs 2.2% -> 0.2% mask mismatch, blob-field
    6.7% -> 0.9%, and no false hits made."""
    sc = scenes[name]
    ref = golden.load_golden(sc)
    size = golden.golden_size(sc)
    m0 = compare(sdfbench.render(sc, "grid", size=size, res=128, iters=20, lanes=16), ref).get(
        "mask"
    )
    m4 = compare(
        sdfbench.render(sc, "grid", size=size, res=128, iters=20, lanes=16, resumes=4), ref
    ).get("mask")
    assert m0["mismatch_fraction"] > 0.015  # the method's grazing misses are there to be fixed
    assert m4["mismatch_fraction"] < m0["mismatch_fraction"] / 5
    assert m4["false_hit"] <= m0["false_hit"] + 0.001 * ref.status.size


def test_grid_packets_on_a_large_frame_with_cell_lists(scenes):
    """Regression: with the blob cell lists, each inlined evaluation kept private arrays, and at
    640x512 the 16-lane grid kernel overflowed PoCL's work-group stack (a segfault).  Run in a child
    process so that a crash is a failure with its exit status, not the end of the suite."""
    import subprocess
    import sys

    code = (
        "import sdfbench; sc = sdfbench.load(%r); "
        "fr = sdfbench.render(sc, 'grid', size=(640, 512), res=64, iters=10, lanes=16, resumes=4); "
        "print(int((fr.status == 1).sum()))"
    ) % scenes["blob-field"].path
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, (run.returncode, run.stderr[-2000:])
    assert int(run.stdout.split()[-1]) > 1000
