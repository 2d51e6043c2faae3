"""User text (docs/design.md, "Files, places and user text"): scene names and descriptions never
enter generated OpenCL source (a hostile name builds the same program and renders the same frame,
bit for bit, as the clean scene); printed, control characters are escaped; in plot titles it is
plain text; made into file names it cannot escape a folder and stays within the system's limits."""

from pathlib import Path

import numpy as np
import pytest
import tomli_w
from cmdline import SPHERE

import sdfbench
from sdfbench import fileio
from sdfbench import trace as tracers
from sdfbench.cli.main import main
from sdfbench.cli.main import main as cli_main
from sdfbench.frame import Frame
from sdfbench.trace import runtime as clrt

# -- names in generated source ---------------------------------------------------------------------

CLEAN = {
    "name": "clean",
    "camera": {"eye": [0.3, 0.6, -2.5], "target": [0.0, 0.0, 0.0], "fov_y": 40.0, "size": [24, 16]},
    "render": {"eps": 1e-3, "max_steps": 96},
    "shape": {
        "type": "difference",
        "children": [
            {"type": "box", "half_size": [0.5, 0.4, 0.5]},
            {"type": "sphere", "radius": 0.6},
        ],
    },
}

# The family: line breaks of every kind (a `//` comment ends at each), preprocessor lines, comment
# terminators, quotes, backslash line continuation, NUL-free control characters and non-ASCII.
HOSTILE = [
    "x\n#define ST_HIT 3",
    "x\r\n#define ST_MISS 1\r\n",
    "x\r#undef ST_HIT",
    "x\\\n#define ST_HIT 3",
    "*/ #define ST_HIT 3 /*",
    "\" ' ` $(rm -rf /) ; }",
    "x\u2028y\u2029z\x0b\x0c",
    "sph\u00e8re \u7403 \U0001f600",
]

METHODS = [
    ("sphere", {}),
    ("sphere", {"lanes": 16}),
    ("linear", {}),
    ("grid", {"res": 32, "iters": 10}),
]


def _scene(tmp_path, name, description=""):
    raw = dict(CLEAN, name=name, description=description)
    p = tmp_path / "s.toml"
    p.write_text(tomli_w.dumps(raw))
    return sdfbench.load(p)


def _built_sources(monkeypatch, scene) -> list[str]:
    """Every OpenCL source that rendering `scene` with each method hands to the runtime."""
    seen = []
    real = clrt.Runtime.build
    monkeypatch.setattr(
        clrt.Runtime, "build", lambda self, src, opts=(): seen.append(src) or real(self, src, opts)
    )
    for method, params in METHODS:
        tracers.render(scene, method, **params)
    monkeypatch.setattr(clrt.Runtime, "build", real)
    return seen


def test_generated_source_holds_no_scene_text(tmp_path, monkeypatch):
    ref = _built_sources(monkeypatch, _scene(tmp_path, "clean"))
    assert len(ref) >= len(METHODS)
    for text in HOSTILE:
        s = _scene(tmp_path, text, description=text)
        assert s.name == text  # the hostile text is really there, in the scene
        built = _built_sources(monkeypatch, s)  # (a grid cached by scene hash is not sampled again)
        assert len(built) >= len(METHODS)
        assert set(built) <= set(ref), f"name {text!r} changed a generated program"


@pytest.mark.parametrize("method,params", METHODS)
def test_hostile_names_render_bit_for_bit(tmp_path, method, params):
    clean = tracers.render(_scene(tmp_path, "clean"), method, **params)
    assert clean.hit.any()
    for text in HOSTILE[:3]:
        f = tracers.render(_scene(tmp_path, text, description=text), method, **params)
        for key in ("depth", "status", "normal", "steps"):
            np.testing.assert_array_equal(
                getattr(f, key), getattr(clean, key), err_msg=f"{text!r}: {key}"
            )


def test_hostile_name_through_the_cli(tmp_path):
    out_clean, out_bad = tmp_path / "clean.npz", tmp_path / "bad.npz"
    p = tmp_path / "s.toml"
    p.write_text(tomli_w.dumps(CLEAN))
    assert main(["render", str(p), "--method", "sphere", "--out", str(out_clean)]) == 0
    p.write_text(tomli_w.dumps(dict(CLEAN, name=HOSTILE[0])))
    assert main(["render", str(p), "--method", "sphere", "--out", str(out_bad)]) == 0
    a, b = Frame.load(out_clean), Frame.load(out_bad)
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.depth, b.depth)


# -- names in plots and on the terminal ------------------------------------------------------------


@pytest.mark.parametrize(
    "name", ["$$", "cost $5 a $\\frac{1}{0}$ b $\\sqrt{"]
)  # "$$": the ValueError before
def test_dollars_in_scene_names_are_plain_text_in_plots(tmp_path, name, capsys):
    """Before: a `$` in a scene name was parsed as mathtext by the plot titles, and `report` and
    `bench` ended in `internal error: ValueError` after all the work, writing nothing."""
    import json as _json

    from sdfbench.cli.main import main

    scene = tmp_path / "s.toml"
    scene.write_text(
        f"name = {_json.dumps(name)}\n[camera]\neye = [0, 0, -3]\ntarget = [0, 0, 0]\nsize = [16, 12]\n"
        '[shape]\ntype = "sphere"\nradius = 1.0\n'
    )
    out = tmp_path / "b"
    sweep = tmp_path / "sweep.toml"
    sweep.write_text("sphere = { eps = [1e-3] }\nmesh = { res = [32] }\n")
    assert (
        main(["bench", str(scene), "--sweep", str(sweep), "--repeats", "1", "--out", str(out)]) == 0
    ), capsys.readouterr().err
    assert any(out.glob("*.png")), "the Pareto plot with the name in its title"
    table_png = tmp_path / "t.png"
    assert (
        main(
            [
                "table",
                str(scene),
                "--res",
                "16",
                "--iters",
                "5",
                "--size",
                "16x12",
                "--plot",
                str(table_png),
            ]
        )
        == 0
    )
    assert table_png.stat().st_size > 1000
    capsys.readouterr()


TERMINAL_HOSTILE = "evil\u001b]0;owned\u0007\u001b[2J\u202e name"


def test_control_characters_never_reach_the_terminal(tmp_path, capsys):
    """Before: a scene name with an OSC title sequence and a clear-screen reached the terminal raw
    (the render line, the progress lines), and so did unknown keys echoed in error lines."""
    import json as _json

    from sdfbench.cli.main import main

    scene = tmp_path / "s.toml"
    body = '[camera]\neye = [0, 0, -3]\ntarget = [0, 0, 0]\nsize = [16, 12]\n[shape]\ntype = "sphere"\nradius = 1.0\n'
    scene.write_text(f"name = {_json.dumps(TERMINAL_HOSTILE)}\n" + body)
    assert main(["render", str(scene), "--out", str(tmp_path / "f.npz")]) == 0
    sweep = tmp_path / "sweep.toml"
    sweep.write_text("sphere = { eps = [1e-3] }\n")
    assert (
        main(["bench", str(scene), "--sweep", str(sweep), "--repeats", "1", "--size", "8x6"]) == 0
    )
    bad = tmp_path / "bad.toml"
    bad.write_text(
        body + f"{_json.dumps(TERMINAL_HOSTILE)} = 1\n"
    )  # an unknown key, echoed in the error line
    assert main(["render", str(bad), "--out", str(tmp_path / "g.npz")]) == 2
    cap = capsys.readouterr()
    for text in (cap.out, cap.err):
        assert not any(c in text for c in "\u001b\u0007\u202e"), repr(text[:300])
    assert "evil\\x1b]0;owned\\x07" in cap.out and "evil\\x1b" in cap.err  # escaped, still readable


# -- names made into file names --------------------------------------------------------------------


def test_scene_names_cannot_escape(tmp_path):
    for name in ("../../etc/passwd", "/abs/path", "..", "a/../../b", "con\0x", "näme with spaces"):
        s = fileio.safe_name(name)
        assert "/" not in s and ".." not in s and s not in ("", ".") and "\0" not in s
        p = (tmp_path / f"{s}.npz").resolve()
        assert p.parent == tmp_path.resolve()


def test_a_long_scene_name_gets_file_names_the_system_takes(tmp_path, capsys):
    """A scene name is user text of any length: the files named after it (the --png images, the
    report's images, the golden file) keep a stem of at most NAME_STEM_MAX characters and a hash."""
    from sdfbench import fileio

    name = "a" * 300
    stems = {
        fileio.unique_name(name),
        fileio.unique_name(name + "b"),
        fileio.unique_name("a" * 120),
    }
    assert len(stems) == 3 and all(len(s) <= fileio.NAME_STEM_MAX + 9 for s in stems)
    scene = tmp_path / "long.toml"
    scene.write_text(Path(SPHERE).read_text().replace('name = "sphere"', f'name = "{name}"'))
    assert (
        cli_main(
            [
                "render",
                str(scene),
                "--size",
                "8x6",
                "--out",
                str(tmp_path / "o.npz"),
                "--png",
                str(tmp_path / "png"),
            ]
        )
        == 0
    ), capsys.readouterr().err
    assert len(list((tmp_path / "png").glob("*.png"))) == 3
