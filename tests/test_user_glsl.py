"""Users' GLSL (sdfbench/scene/glsl.py, the glsl node, the shader method): a map written the way
shaders are, traced as written, certified in float64 against closed forms; the double prelude
against numpy, in ulps; the declared Lipschitz constant checked; every bad input a clear error.
Skipped with the optional part's line where EGL and Mesa are missing (fails under CI=true)."""

from __future__ import annotations

import numpy as np
import pytest
from closed_form import ray_sphere
from conftest import ROOT, require

from sdfbench import gl, paths, trace
from sdfbench.cli.main import main
from sdfbench.errors import InputError
from sdfbench.scene import model as S
from sdfbench.scene.glsl import UserGLSL, tokenize
from sdfbench.truth import lipschitz

DATA = ROOT / "tests" / "data" / "glsl"
CAM = {"eye": [0.0, 0.5, -3.0], "target": [0.0, 0.0, 0.0], "size": [48, 36]}
BOUNDS = {"min": [-1.0, -1.0, -1.0], "max": [1.0, 1.0, 1.0]}


@pytest.fixture(scope="module", autouse=True)
def gl_here():
    require("gl")


def _scene(shape, **more):
    return S.from_dict(
        {"camera": CAM, "bounds": BOUNDS, "shape": shape, **more}, source=str(DATA / "s.toml")
    )


def _map(name, **kw):
    return {"type": "glsl", "file": str(DATA / name), **kw}


# -- the double prelude ------------------------------------------------------------------------
def _prelude(fn, a, b=None):
    """sdfb_d<fn> of the prelude at float64 arguments, on GL."""
    n = len(a)
    nx = min(n, 1024)
    ny = -(-n // nx)
    rows = np.zeros((ny * nx, 2))
    rows[:n, 0] = a
    if b is not None:
        rows[:n, 1] = b
    call = f"sdfb_d{fn}(x)" if b is None else f"sdfb_d{fn}(x, y)"
    src = "\n".join(
        [
            "#version 450",
            f"layout(local_size_x = {gl.LOCAL[0]}, local_size_y = {gl.LOCAL[1]}) in;",
            "uniform int sdfb_row0, sdfb_rows, nx;",
            "layout(std430, binding = 2) readonly buffer I { double v[]; };",
            "layout(std430, binding = 4) writeonly buffer O { double o[]; };",
            paths.package_text("sdfbench.scene", "double.glsl"),
            "void main() {",
            "    const int x_ = int(gl_GlobalInvocationID.x), yl = int(gl_GlobalInvocationID.y);",
            "    if (x_ >= nx || yl >= sdfb_rows) return;",
            "    const int i = yl * nx + x_;",
            f"    const double x = v[2 * i], y = v[2 * i + 1]; o[i] = {call};",
            "}",
        ]
    )
    w = gl.worker()
    h = w.prepare(
        gl.Program(
            fn,
            src,
            (nx, ny),
            row_buffers={2: rows.reshape(ny, nx, 2)},
            uniforms={"nx": nx},
            outputs={"o": gl.Output(4, "f8")},
        )
    )
    try:
        return w.run(h).outputs["o"].ravel()[:n]
    finally:
        w.release(h)


# (function, its domain, numpy's, the largest error allowed in ulps of numpy's result).  The
# bounds sit an ulp or two above what llvmpipe measures (1 for sin, cos, exp; 2-3 for the
# rest; pow's grows with |y log2 x|: 15 over this domain), for a GPU's other roundings.
RNG = np.random.default_rng(7)
PRELUDE = [
    ("sin", RNG.uniform(-100, 100, 100_000), None, np.sin, 2),
    ("cos", RNG.uniform(-100, 100, 100_000), None, np.cos, 2),
    ("tan", RNG.uniform(-1.5, 1.5, 100_000), None, np.tan, 4),
    ("exp", RNG.uniform(-700, 700, 100_000), None, np.exp, 2),
    ("exp2", RNG.uniform(-1000, 1000, 100_000), None, np.exp2, 2),
    ("log", np.exp(RNG.uniform(-700, 700, 100_000)), None, np.log, 3),
    ("log2", np.exp(RNG.uniform(-700, 700, 100_000)), None, np.log2, 3),
    ("atan", np.tan(RNG.uniform(-1.57, 1.57, 100_000)), None, np.arctan, 3),
    ("asin", RNG.uniform(-1, 1, 100_000), None, np.arcsin, 4),
    ("acos", RNG.uniform(-1, 1, 100_000), None, np.arccos, 4),
    ("sinh", RNG.uniform(-700, 700, 100_000), None, np.sinh, 3),
    ("cosh", RNG.uniform(-700, 700, 100_000), None, np.cosh, 2),
    ("tanh", RNG.uniform(-20, 20, 100_000), None, np.tanh, 4),
    ("atan", RNG.uniform(-10, 10, 100_000), RNG.uniform(-10, 10, 100_000), np.arctan2, 4),
    ("pow", np.exp(RNG.uniform(-5, 5, 100_000)), RNG.uniform(-20, 20, 100_000), np.power, 32),
]


@pytest.mark.parametrize(
    "fn,a,b,ref,bound", PRELUDE, ids=[f"{p[0]}{'2' if p[2] is not None else ''}" for p in PRELUDE]
)
def test_the_double_prelude_against_numpy(fn, a, b, ref, bound):
    got = _prelude(fn, a, b)
    want = ref(a) if b is None else ref(a, b)
    ulps = np.abs(got - want) / np.spacing(np.abs(want))
    print(f"{fn}: largest error {ulps.max():.0f} ulps, p99 {np.percentile(ulps, 99):.0f}")
    assert ulps.max() <= bound, (fn, ulps.max(), a[np.argmax(ulps)])


def test_the_prelude_keeps_the_special_values():
    nan, inf = np.nan, np.inf
    assert np.isnan(_prelude("log", np.array([-1.0, nan]))).all()
    assert list(_prelude("log", np.array([0.0, inf]))) == [-inf, inf]
    assert list(_prelude("exp", np.array([1000.0, -1000.0, -inf]))) == [inf, 0.0, 0.0]
    assert np.isnan(_prelude("sin", np.array([inf, nan]))).all()
    assert np.isnan(_prelude("asin", np.array([1.5]))).all()
    assert list(_prelude("pow", np.array([0.0, 0.0, 2.0]), np.array([2.0, -1.0, 0.0]))) == [
        0.0,
        inf,
        1.0,
    ]


# -- the map node: traced as written, certified in float64 -------------------------------------
def test_a_map_is_its_closed_form_in_float64_and_traced_in_float32(rng):
    sc = _scene(_map("sphere.glsl", feature_size=1.6))
    p = rng.uniform(-1, 1, size=(5000, 3))
    exact = np.linalg.norm(p, axis=-1) - 0.8
    assert np.abs(sc.f(p) - exact).max() <= 4 * np.spacing(1.0)  # the truth is float64
    fr = trace.render(sc, "sphere", backend="glsl")
    o, d = sc.camera.rays()
    t = ray_sphere(o.reshape(-1, 3), d.reshape(-1, 3), np.zeros(3), 0.8).reshape(fr.shape)
    assert np.array_equal(fr.hit, np.isfinite(t))
    # sphere tracing stops within eps / |n . d| of the surface (eps 1e-4): where |n . d| > 1/2
    # the depth is within 2 eps of the closed form; the relative error is what the note reports
    hit = fr.hit
    q = (o + t[..., None] * d)[hit]
    facing = np.abs((q / 0.8 * d[hit]).sum(-1)) > 0.5
    err = np.abs(fr.depth[hit] - t[hit])
    assert err[facing].max() < 2e-4 + 1e-6
    print(
        f"max relative depth error {np.max(err / t[hit]):.3g}, where |n . d| > 1/2 "
        f"{np.max(err[facing] / t[hit][facing]):.3g}"
    )
    with pytest.raises(InputError, match="mesh: method grid only|analytic"):
        trace.render(sc, "sphere")  # OpenCL cannot run GLSL: never a wrong frame


def test_float_literals_become_double_in_the_rewrite():
    u = UserGLSL("float map(vec3 p) { return length(p) - 0.1; }", "m.glsl", "u1", "map")
    assert "0.1lf" in u.double_source and "dvec3 u1_p" in u.double_source
    assert "0.1lf" not in u.float_source and "vec3 u1_p" in u.float_source
    sc = _scene(_map("sphere.glsl"))
    f = sc.f(np.array([[0.1, 0.0, 0.0]]))
    assert abs(f[0] - (0.1 - 0.8)) < 1e-16  # 0.8 as a float would be 1.2e-8 off


def test_two_files_with_the_same_names_compose_without_clashing(rng):
    """Two maps that both define sdfb_P and t0 (sdfbench's own names), in a union with a
    transform: each file's names are its own, and neither meets the generated code's."""
    shape = {
        "type": "union",
        "children": [_map("clash.glsl"), {**_map("clash2.glsl"), "translate": [0.0, 0.1, 0.0]}],
    }
    sc = _scene(shape)
    p = rng.uniform(-1, 1, size=(2000, 3))
    a = np.linalg.norm(p - [0.25, 0.0, 0.0], axis=-1) - 0.5
    b = np.linalg.norm(p - [0.0, 0.1, 0.0] - [-0.25, 0.0, 0.0], axis=-1) - 0.5  # t0(0.25) = -0.25
    assert np.abs(sc.f(p) - np.minimum(a, b)).max() < 1e-12
    fr = trace.render(sc, "sphere", backend="glsl")
    assert fr.hit.sum() > 100


def test_what_shaders_write_is_taken(rng):
    sc = _scene(_map("shadertoy.glsl", uniforms={"iTime": 3.0, "iOffset": [0.1, 0.0, 0.0]}))
    p = rng.uniform(-1, 1, size=(2000, 3))
    q = p - [0.1, 0.0, 0.0]
    exact = np.maximum(np.linalg.norm(q[:, [0, 2]], axis=-1) - 0.5, np.abs(q[:, 1]) - 0.4)
    assert np.abs(sc.f(p) - exact).max() < 1e-12
    assert trace.render(sc, "grid", backend="glsl", res=32).hit.any()


def test_the_opencl_grid_method_reads_the_maps_samples():
    sc = _scene(_map("sphere.glsl"))
    fr = trace.render(sc, "grid", res=48)  # OpenCL: the scene's f sampled in float64
    g = trace.render(sc, "grid", res=48, backend="glsl")  # GLSL refines on the map itself
    assert (fr.status == g.status).mean() > 0.99


# -- bad input: one line naming the file and its line ------------------------------------------
BAD = [
    ("void main() {}\nfloat map(vec3 p) { return 0.0; }", "line 1", "main"),
    ("#version 450\nfloat map(vec3 p) { return 0.0; }", "line 1", "#version is refused"),
    ("#extension GL_ARB_foo : enable\nfloat map(vec3 p) { return 0.0; }", "line 1", "#extension"),
    ("\n#line 9\nfloat map(vec3 p) { return 0.0; }", "line 2", "#line"),
    (
        "layout(std430) buffer B { float b[]; };\nfloat map(vec3 p) { return 0.0; }",
        "line 1",
        "layout",
    ),
    ("uniform sampler2D tex;\nfloat map(vec3 p) { return 0.0; }", "line 1", "sampler"),
    ("float map(vec3 p) { return texture(t, p.xy).x; }", "line 1", "reads a texture"),
    ("out vec4 color;\nfloat map(vec3 p) { return 0.0; }", "line 1", "declares a shader output"),
    ("float map(vec3 p) { return gl_FragCoord.x; }", "line 1", "gl_ variable"),
    ("uniform float iTime;\nfloat map(vec3 p) { return iTime; }", "line 1", "not pinned"),
    ("int map(vec3 p) { return 0; }", "line 1", "map returns int"),
    ("float sdf(vec3 p) { return 0.0; }", "", "defines no map"),
    ("float map(vec3 p) { return 0.0; } /* never closed", "line 1", "never closed"),
    ("float map(vec3 p) { return 0.0 @ 1.0; }", "line 1", "not a GLSL character"),
]


@pytest.mark.parametrize("text,key,what", BAD, ids=[b[2] for b in BAD])
def test_a_file_a_map_may_not_be_is_refused_with_its_line(tmp_path, text, key, what):
    f = tmp_path / "m.glsl"
    f.write_text(text)
    with pytest.raises(InputError, match=what) as e:
        _scene({"type": "glsl", "file": str(f)})
    assert e.value.source == str(f) and e.value.key == key


def test_a_pin_that_names_no_uniform_or_has_the_wrong_shape_is_refused():
    with pytest.raises(InputError, match="declares no uniform iNothing"):
        _scene(_map("sphere.glsl", uniforms={"iNothing": 1.0}))
    with pytest.raises(InputError, match="takes 3 finite numbers"):
        _scene(_map("shadertoy.glsl", uniforms={"iTime": 0.0, "iOffset": [1.0, 2.0]}))


def test_what_is_not_a_text_file_or_too_large_is_refused(tmp_path):
    b = tmp_path / "b.glsl"
    b.write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(InputError, match="not UTF-8 text"):
        _scene({"type": "glsl", "file": str(b)})
    with pytest.raises(InputError, match="no such GLSL file"):
        _scene({"type": "glsl", "file": str(tmp_path / "none.glsl")})
    with pytest.raises(InputError, match="is a folder"):
        _scene({"type": "glsl", "file": str(tmp_path)})
    big = tmp_path / "big.glsl"
    big.write_text("// " + "x" * (2 << 20) + "\nfloat map(vec3 p) { return 0.0; }")
    with pytest.raises(InputError, match="at most 1 MiB"):
        _scene({"type": "glsl", "file": str(big)})


def test_a_construct_without_a_double_form_is_refused_by_name(tmp_path):
    f = tmp_path / "m.glsl"
    f.write_text("float map(vec3 p) {\n    return asinh(length(p)) - 0.5;\n}\n")
    sc = _scene({"type": "glsl", "file": str(f)})
    with pytest.raises(InputError, match="asinh.. has no double form") as e:
        sc.f(np.zeros((1, 3)))
    assert e.value.source == str(f) and e.value.key == "line 2"


def test_a_compile_error_names_the_users_file_and_line(tmp_path, capsys):
    f = tmp_path / "m.glsl"
    f.write_text("// a typo on line 3\nfloat map(vec3 p) {\n    return lenght(p) - 0.5;\n}\n")
    toml = tmp_path / "s.toml"
    toml.write_text(
        "[camera]\neye = [0, 0, -3]\ntarget = [0, 0, 0]\nsize = [8, 8]\n[bounds]\n"
        'min = [-1, -1, -1]\nmax = [1, 1, 1]\n[shape]\ntype = "glsl"\nfile = "m.glsl"\n'
    )
    out = tmp_path / "f.npz"
    assert main(["render", str(toml), "--backend", "glsl", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{f}:3: error:" in err and "lenght" in err and not out.exists()
    with pytest.raises(InputError, match=rf"{f}:3: error"):
        S.load(toml).f(np.zeros((1, 3)))  # its float64 rewrite: the same line


def test_nan_from_a_map_is_a_status_not_a_crash(tmp_path):
    f = tmp_path / "m.glsl"
    f.write_text(
        "float map(vec3 p) { return p.x > 0.0 ? sqrt(-1.0 - p.y * p.y) : length(p) - 0.5; }"
    )
    fr = trace.render(_scene({"type": "glsl", "file": str(f)}), "sphere", backend="glsl")
    assert (fr.status == 4).any() and fr.hit.any()  # INVALID where NaN met, hits elsewhere


def test_a_map_that_does_not_return_in_time_ends_the_command(tmp_path, capsys):
    f = tmp_path / "slow.glsl"
    body = "v = v * 1.0001 + sin(v); " * 16
    f.write_text(
        "float map(vec3 p) { float v = p.x;\n"
        f"    for (int i = 0; i < 60000; ++i) {{ {body}}}\n"
        "    return length(p) - 0.5 + 1e-30 * v; }\n"
    )
    toml = tmp_path / "s.toml"
    toml.write_text(
        "[camera]\neye = [0, 0, -3]\ntarget = [0, 0, 0]\nsize = [256, 256]\n[bounds]\n"
        'min = [-1, -1, -1]\nmax = [1, 1, 1]\n[shape]\ntype = "glsl"\nfile = "slow.glsl"\n'
    )
    out = tmp_path / "f.npz"
    rc = main(
        ["render", str(toml), "--backend", "glsl", "--shader-timeout", "2", "--out", str(out)]
    )
    err = capsys.readouterr().err
    assert rc == 1 and "no answer from GL in 2 s" in err and "the GL worker was stopped" in err
    assert not out.exists() and gl.worker().alive()


# -- the declared Lipschitz constant -----------------------------------------------------------
def test_the_declared_constant_is_checked_by_sampling():
    rec = lipschitz.check_declared(_scene(_map("sphere.glsl")))
    assert rec["declared"] == 1.0 and 0.99 < rec["sampled_max"] <= 1.0 + 1e-6
    assert lipschitz.describe(rec).startswith("certified given L = 1 (sampled max")
    with pytest.raises(InputError, match=r"declared 1, but f's slope reaches 1\.99") as e:
        lipschitz.check_declared(_scene(_map("steep.glsl")))
    assert e.value.key == "shape.lipschitz"
    rec = lipschitz.check_declared(_scene(_map("steep.glsl", lipschitz=2.0)))
    assert 1.98 < rec["sampled_max"] <= 2.0 * (1 + 1e-6)
    assert lipschitz.check_declared(_scene({"type": "sphere", "radius": 0.5})) is None


# -- the shader method: the user's raymarcher --------------------------------------------------
def test_a_users_raymarcher_is_judged_like_any_method(scenes, tmp_path):
    """The bundled raymarcher with the habit docs/glsl.md warns of, a relative eps (0.001 t)."""
    sc = scenes["sphere"]
    march = tmp_path / "march.glsl"
    text = (ROOT / "scenes" / "glsl" / "march.glsl").read_text()
    march.write_text(text.replace("d < 1e-4", "d < 0.001 * t"))
    fr = trace.render(sc, "shader", shader=str(march))
    ref = trace.render(sc, "sphere")
    assert fr.meta["method"] == "shader" and fr.meta["params"]["shader"] == str(march)
    assert (fr.hit == ref.hit).mean() > 0.99
    both = fr.hit & ref.hit
    # its relative eps (0.001 t) stops short of the surface: seen, not hidden
    assert np.median(ref.depth[both] - fr.depth[both]) > 1e-4
    assert fr.steps.max() <= 128 and fr.steps[fr.hit].min() >= 1


RAYMARCHERS = [
    (
        "bool trace(vec3 ro, vec3 rd, float tmin, float tmax, out float t, out vec3 n, out int steps)"
        " { t = tmax + 1.0; n = vec3(0, 0, 1); steps = 1; return true; }",
        "outside \\[tmin, tmax\\]",
    ),
    (
        "bool trace(vec3 ro, vec3 rd, float tmin, float tmax, out float t, out vec3 n, out int steps)"
        " { t = tmin; n = vec3(0, 0, 2); steps = 1; return true; }",
        "not unit",
    ),
    (
        "float map(vec3 p) { return 0.0; }\nbool trace(vec3 ro, vec3 rd, float tmin, float tmax, "
        "out float t, out vec3 n, out int steps) { return false; }",
        "defines map",
    ),
    ("float march(vec3 p) { return 0.0; }", "defines no trace"),
]


@pytest.mark.parametrize("text,what", RAYMARCHERS, ids=["t range", "normal", "map", "no trace"])
def test_a_raymarcher_that_breaks_the_convention_is_refused(scenes, tmp_path, text, what):
    f = tmp_path / "march.glsl"
    f.write_text(text)
    with pytest.raises(InputError, match=what) as e:
        trace.render(scenes["sphere"], "shader", shader=str(f), size=(16, 12))
    assert e.value.source == str(f)


def test_a_raymarcher_whose_t_is_nan_gets_invalid_statuses(scenes, tmp_path):
    f = tmp_path / "march.glsl"
    f.write_text(
        "bool trace(vec3 ro, vec3 rd, float tmin, float tmax, out float t, out vec3 n, "
        "out int steps) { t = sqrt(-tmin); n = vec3(0, 0, 1); steps = 1; return true; }"
    )
    fr = trace.render(scenes["sphere"], "shader", shader=str(f), size=(16, 12))
    assert (fr.status == 4).sum() > 0 and not fr.hit.any()


def test_tokens_keep_their_lines():
    toks = tokenize("a /* two\nlines */ b\n// c\nd")
    assert [(t.text, t.line) for t in toks if t.kind == "ident"] == [("a", 1), ("b", 2), ("d", 4)]
