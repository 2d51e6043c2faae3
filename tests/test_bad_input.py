"""Every scene-validation rule and bad flag: exit 2, one line naming the file and key, nothing
written.  Runs the CLI entry point in-process (fast)."""

import pytest

from sdfbench.cli.main import main

CAMERA = "[camera]\neye = [0.0, 0.0, -3.0]\ntarget = [0.0, 0.0, 0.0]\nsize = [8, 6]\n"
SPHERE = '[shape]\ntype = "sphere"\nradius = 1.0\n'

CASES = [
    ("syntax", "[camera\n", "(toml)"),
    ("unknown top key", CAMERA + SPHERE + "colour = 1\n", "colour"),
    ("missing camera", SPHERE, "camera"),
    ("missing shape", CAMERA, "shape"),
    (
        "eye equals target",
        "[camera]\neye = [1.0, 1.0, 1.0]\ntarget = [1.0, 1.0, 1.0]\n" + SPHERE,
        "camera.target",
    ),
    (
        "up parallel",
        "[camera]\neye = [0.0, 0.0, -3.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, 2.0]\n"
        + SPHERE,
        "camera.up",
    ),
    (
        "up zero",
        "[camera]\neye = [0.0, 0.0, -3.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, 0.0]\n"
        + SPHERE,
        "camera.up",
    ),
    ("fov zero", CAMERA + "fov_y = 0.0\n" + SPHERE, "camera.fov_y"),
    ("fov 180", CAMERA + "fov_y = 180\n" + SPHERE, "camera.fov_y"),
    (
        "size zero",
        "[camera]\neye = [0.0, 0.0, -3.0]\ntarget = [0.0, 0.0, 0.0]\nsize = [0, 6]\n" + SPHERE,
        "camera.size[0]",
    ),
    (
        "size huge",
        "[camera]\neye = [0.0, 0.0, -3.0]\ntarget = [0.0, 0.0, 0.0]\nsize = [16000, 16000]\n"
        + SPHERE,
        "camera.size",
    ),
    (
        "size not pair",
        "[camera]\neye = [0.0, 0.0, -3.0]\ntarget = [0.0, 0.0, 0.0]\nsize = [8]\n" + SPHERE,
        "camera.size",
    ),
    ("eye wrong type", '[camera]\neye = "here"\ntarget = [0.0, 0.0, 0.0]\n' + SPHERE, "camera.eye"),
    ("unknown node type", CAMERA + '[shape]\ntype = "teapot"\n', "shape.type"),
    ("missing type", CAMERA + "[shape]\nradius = 1.0\n", "shape.type"),
    ("negative radius", CAMERA + '[shape]\ntype = "sphere"\nradius = -1.0\n', "shape.radius"),
    ("nan radius", CAMERA + '[shape]\ntype = "sphere"\nradius = nan\n', "shape.radius"),
    ("inf radius", CAMERA + '[shape]\ntype = "sphere"\nradius = inf\n', "shape.radius"),
    ("string radius", CAMERA + '[shape]\ntype = "sphere"\nradius = "big"\n', "shape.radius"),
    ("bool radius", CAMERA + '[shape]\ntype = "sphere"\nradius = true\n', "shape.radius"),
    ("missing radius", CAMERA + '[shape]\ntype = "sphere"\n', "shape.radius"),
    ("unknown node key", CAMERA + SPHERE + 'colour = "red"\n', "shape.colour"),
    (
        "known_limit not text",
        CAMERA + SPHERE + '[expect.sphere]\n"depth.p99" = 0.1\nknown_limit = 3\n',
        "expect.sphere.known_limit",
    ),
    (
        "known_limit empty",
        CAMERA + SPHERE + '[expect.sphere]\n"depth.p99" = 0.1\nknown_limit = " "\n',
        "expect.sphere.known_limit",
    ),
    (
        "children on primitive",
        CAMERA + SPHERE + '[[shape.children]]\ntype = "sphere"\nradius = 1.0\n',
        "shape.children",
    ),
    ("empty children", CAMERA + '[shape]\ntype = "union"\nchildren = []\n', "shape.children"),
    (
        "morph three children",
        CAMERA
        + '[shape]\ntype = "morph"\nweight = 0.5\n'
        + '[[shape.children]]\ntype = "sphere"\nradius = 1.0\n' * 3,
        "shape.children",
    ),
    (
        "difference one child",
        CAMERA
        + '[shape]\ntype = "difference"\n[[shape.children]]\ntype = "sphere"\nradius = 1.0\n',
        "shape.children",
    ),
    (
        "bad child deep",
        CAMERA
        + '[shape]\ntype = "union"\n[[shape.children]]\ntype = "sphere"\nradius = 1.0\n[[shape.children]]\ntype = "box"\nhalf_size = [1.0, 0.0, 1.0]\n',
        "shape.children[1].half_size[1]",
    ),
    (
        "morph weight out of range",
        CAMERA
        + '[shape]\ntype = "morph"\nweight = 1.5\n'
        + '[[shape.children]]\ntype = "sphere"\nradius = 1.0\n' * 2,
        "shape.weight",
    ),
    (
        "plane without bounds",
        CAMERA + '[shape]\ntype = "plane"\nnormal = [0.0, 1.0, 0.0]\n',
        "bounds",
    ),
    (
        "plane zero normal",
        CAMERA
        + '[bounds]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\n[shape]\ntype = "plane"\nnormal = [0.0, 0.0, 0.0]\n',
        "shape.normal",
    ),
    (
        "bounds inverted",
        CAMERA + SPHERE + "[bounds]\nmin = [1.0, -1.0, -1.0]\nmax = [-1.0, 1.0, 1.0]\n",
        "bounds.max[0]",
    ),
    ("bounds missing max", CAMERA + SPHERE + "[bounds]\nmin = [1.0, -1.0, -1.0]\n", "bounds.max"),
    ("rotate without axis", CAMERA + SPHERE + "rotate = { degrees = 30.0 }\n", "shape.rotate.axis"),
    (
        "rotate zero axis",
        CAMERA + SPHERE + "rotate = { axis = [0.0, 0.0, 0.0], degrees = 30.0 }\n",
        "shape.rotate.axis",
    ),
    ("negative scale", CAMERA + SPHERE + "scale = [1.0, -2.0, 1.0]\n", "shape.scale[1]"),
    ("zero scale", CAMERA + SPHERE + "scale = 0.0\n", "shape.scale"),
    ("translate short", CAMERA + SPHERE + "translate = [1.0, 2.0]\n", "shape.translate"),
    (
        "unsafe scale negative",
        CAMERA + SPHERE + "unsafe_bound_scale = -1.0\n",
        "shape.unsafe_bound_scale",
    ),
    (
        "blob count huge",
        CAMERA
        + '[shape]\ntype = "blobs"\nrandom = { count = 10000000, seed = 1, extent = 1.0, radius = 0.1 }\n',
        "shape.random.count",
    ),
    (
        "blob random and centers",
        CAMERA
        + '[shape]\ntype = "blobs"\ncenters = [[0.0, 0.0, 0.0]]\nradius = 0.5\nrandom = { count = 3, seed = 1, extent = 1.0, radius = 0.1 }\n',
        "shape.random",
    ),
    (
        "blob radius count",
        CAMERA
        + '[shape]\ntype = "blobs"\ncenters = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]\nradius = [0.5, 0.5, 0.5]\n',
        "shape.radius",
    ),
    (
        "blob threshold",
        CAMERA
        + '[shape]\ntype = "blobs"\ncenters = [[0.0, 0.0, 0.0]]\nradius = 0.5\nthreshold = 1.0\n',
        "shape.threshold",
    ),
    ("blob no centers", CAMERA + '[shape]\ntype = "blobs"\nradius = 0.5\n', "shape.centers"),
    (
        "mesh file missing",
        CAMERA
        + '[bounds]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\n[shape]\ntype = "mesh"\nfile = "nope.obj"\n',
        "shape.file",
    ),
    (
        "mesh not a mesh",
        CAMERA
        + '[bounds]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\n[shape]\ntype = "mesh"\nfile = "s.toml"\n',
        "shape.file",
    ),
    ("render unknown", CAMERA + SPHERE + "[render]\ncolour = 1\n", "render.colour"),
    ("render bad eps", CAMERA + SPHERE + "[render]\neps = 0.0\n", "render.eps"),
    (
        "render bad eps mode",
        CAMERA + SPHERE + '[render]\neps_mode = "sometimes"\n',
        "render.eps_mode",
    ),
    (
        "expect unknown method",
        CAMERA + SPHERE + '[expect.magic]\n"depth.p99" = 1.0\n',
        "expect.magic",
    ),
    (
        "expect unknown metric",
        CAMERA + SPHERE + '[expect.sphere]\n"depth.p42" = 1.0\n',
        'expect.sphere."depth.p42"',
    ),
    (
        "expect lower-is-better metric",
        CAMERA + SPHERE + '[expect.sphere]\n"mask.iou" = 1.0\n',
        'expect.sphere."mask.iou"',
    ),
    (
        "expect param of another method",
        CAMERA + SPHERE + "[expect.sphere]\nparams = { omega = 1.5 }\n",
        "expect.sphere.params.omega",
    ),
    (
        "sweep bad value",
        CAMERA + SPHERE + "[sweep]\nsphere = { eps = [1e-3, -1.0] }\n",
        "sweep.sphere.eps[1]",
    ),
    (
        "sweep unknown param",
        CAMERA + SPHERE + "[sweep]\nsphere = { dt = [0.1] }\n",
        "sweep.sphere.dt",
    ),
    (
        "eye beyond float32",
        "[camera]\neye = [1e300, 0.0, 0.0]\ntarget = [-1e300, 0.0, 0.0]\n" + SPHERE,
        "camera.eye",
    ),
    ("shape beyond float32", CAMERA + '[shape]\ntype = "sphere"\nradius = 1e35\n', "shape"),
    ("name empty", 'name = " "\n' + CAMERA + SPHERE, "name"),
    (
        "too many nodes",
        CAMERA
        + '[shape]\ntype = "union"\n'
        + '[[shape.children]]\ntype = "sphere"\nradius = 0.1\n' * 520,
        "more than 512 nodes",
    ),
    (
        "deep nesting",
        CAMERA
        + "[shape]\n"
        + "".join(f'type = "union"\n[[shape{".children" * (i + 1)}]]\n' for i in range(70))
        + 'type = "sphere"\nradius = 1.0\n',
        "nesting deeper",
    ),
]


def _render(tmp_path, capsys, text, *flags):
    """Write the scene and run `render` in-process: (exit status, stderr, scene path, output path)."""
    scene = tmp_path / "s.toml"
    scene.write_text(text)
    out = tmp_path / "out.npz"
    rc = main(["render", str(scene), "--out", str(out), *flags])
    return rc, capsys.readouterr().err, scene, out


def _assert_bad_input(rc, err, out, key):
    """Exit 2, one line naming the key, no traceback, no output file."""
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert key in lines[0], lines[0]
    assert "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("label,text,key", CASES, ids=[c[0] for c in CASES])
def test_scene_error(tmp_path, capsys, label, text, key):
    rc, err, scene, out = _render(tmp_path, capsys, text, "--size", "8x6")
    _assert_bad_input(rc, err, out, key)
    assert err.startswith(f"sdfbench: error: {scene}: "), err
    assert list(tmp_path.iterdir()) == [scene]


FLAG_CASES = [
    (["--eps", "-1"], "--eps"),
    (["--eps", "abc"], "--eps"),
    (["--max-steps", "1.5"], "--max-steps"),
    (["--size", "0x5"], "--size"),
    (["--size", "big"], "--size"),
    (["--method", "magic"], "arguments"),
    (["--omega", "2.5", "--method", "relaxed"], "--omega"),
    (["--omega", "1.5"], "--omega"),  # sphere does not take omega
    (["--device", "no-such-device"], "--device"),
    (["--precision", "half"], "--precision"),
]


@pytest.mark.parametrize("flags,key", FLAG_CASES, ids=[" ".join(c[0]) for c in FLAG_CASES])
def test_flag_error(tmp_path, capsys, flags, key):
    rc, err, _, out = _render(tmp_path, capsys, CAMERA + SPHERE, *flags)
    _assert_bad_input(rc, err, out, key)


def test_missing_scene_file(tmp_path, capsys):
    rc = main(["render", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o.npz")])
    assert rc == 2 and "no such scene file" in capsys.readouterr().err


def test_good_scene_renders(tmp_path, capsys):
    rc, _, _, out = _render(tmp_path, capsys, CAMERA + SPHERE, "--png", str(tmp_path / "png"))
    assert rc == 0
    assert out.exists() and len(list((tmp_path / "png").glob("*.png"))) == 3


# -- the right words (the hardening issue, items 15 and 19) ------------------------------------
BOUNDS = "[bounds]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\n"
TWO = (
    '[[shape.children]]\ntype = "sphere"\nradius = 1.0\ncenter = [-0.3, 0.0, 0.0]\n'
    '[[shape.children]]\ntype = "sphere"\nradius = 1.0\ncenter = [0.3, 0.0, 0.0]\n'
)
TINY = "below float32's smallest normal number"
SHORT = "too short to give a direction"
WORDS = [
    # before: "union takes at least 1 children, got 1025"
    (
        "1025 children",
        CAMERA
        + '[shape]\ntype = "union"\n'
        + '[[shape.children]]\ntype = "sphere"\nradius = 1.0\n' * 1025,
        "shape.children",
        "union takes 1 to 1024 children, got 1025",
    ),
    # before: "the shape is unbounded (a plane)" (|axis|^2 underflowed to 0, the rotation NaN)
    (
        "denormal rotate axis",
        CAMERA + SPHERE + "rotate = { axis = [1e-320, 0.0, 0.0], degrees = 30.0 }\n",
        "shape.rotate.axis",
        SHORT,
    ),
    (
        "denormal plane normal",
        CAMERA + BOUNDS + '[shape]\ntype = "plane"\nnormal = [0.0, 1e-320, 0.0]\n',
        "shape.normal",
        SHORT,
    ),
    (
        "denormal camera up",
        "[camera]\neye = [0.0, 0.0, -3.0]\ntarget = [0.0, 0.0, 0.0]\nup = [1e-320, 0.0, 0.0]\n"
        + SPHERE,
        "camera.up",
        SHORT,
    ),
    # before: k 1e-300 rendered 0 hits and every pixel INVALID (0/0 in float32); eps 1e-300 left
    # every hit BUDGET; a radius of 1e-300 is a sphere of radius 0 in float32
    (
        "tiny smooth k",
        CAMERA + '[shape]\ntype = "smooth_union"\nk = 1e-300\n' + TWO,
        "shape.k",
        TINY,
    ),
    ("tiny eps", CAMERA + SPHERE + "[render]\neps = 1e-300\n", "render.eps", TINY),
    ("tiny dt", CAMERA + SPHERE + "[render]\ndt = 1e-46\n", "render.dt", TINY),
    (
        "tiny sweep eps",
        CAMERA + SPHERE + "[sweep]\nsphere = { eps = [1e-3, 1e-300] }\n",
        "sweep.sphere.eps[1]",
        TINY,
    ),
    ("tiny radius", CAMERA + '[shape]\ntype = "sphere"\nradius = 1e-300\n', "shape.radius", TINY),
    ("tiny scale", CAMERA + SPHERE + "scale = [1.0, 1e-300, 1.0]\n", "shape.scale[1]", TINY),
    (
        "tiny blob radius",
        CAMERA + '[shape]\ntype = "blobs"\ncenters = [[0.0, 0.0, 0.0]]\nradius = 1e-40\n',
        "shape.radius",
        TINY,
    ),
]


@pytest.mark.parametrize("label,text,key,words", WORDS, ids=[c[0] for c in WORDS])
def test_scene_error_says_what_is_wrong(tmp_path, capsys, label, text, key, words):
    rc, err, scene, out = _render(tmp_path, capsys, text, "--size", "8x6")
    _assert_bad_input(rc, err, out, key)
    assert words in err, err


def test_a_tiny_flag_is_refused_with_the_limit(tmp_path, capsys):
    rc, err, _, out = _render(
        tmp_path, capsys, CAMERA + SPHERE, "--eps", "1e-300", "--precision", "double"
    )
    _assert_bad_input(rc, err, out, "--eps")
    assert TINY in err and "1.1754944e-38" in err


@pytest.mark.parametrize(
    "shape,flags,same_as",
    [
        (SPHERE, ["--eps", "1e-20"], SPHERE),
        (SPHERE, ["--eps", "1e-37"], SPHERE),
        (
            '[shape]\ntype = "smooth_union"\nk = 1e-30\n' + TWO,
            [],
            '[shape]\ntype = "union"\n' + TWO,
        ),
    ],
)
def test_small_values_above_the_limit_render_right(tmp_path, capsys, shape, flags, same_as):
    """The limit is float32's smallest normal, not an arbitrary floor: measured, eps 1e-20 and
    1e-37 give the default eps's hits (d reaches 0 in float32), and a smooth_union of k 1e-30
    the plain union's."""
    import numpy as np

    from sdfbench.frame import Frame

    rc, err, _, out = _render(tmp_path, capsys, CAMERA + shape, "--size", "24x18", *flags)
    assert rc == 0, err
    small = Frame.load(out)
    rc, err, _, out = _render(tmp_path, capsys, CAMERA + same_as, "--size", "24x18")
    default = Frame.load(out)
    assert small.status_counts()["BUDGET"] == 0 and small.status_counts()["INVALID"] == 0
    assert np.array_equal(small.hit, default.hit)
