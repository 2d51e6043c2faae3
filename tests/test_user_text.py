"""User text (docs/design.md, "Files, places and user text"): scene names and descriptions never
enter generated OpenCL source (a hostile name builds the same program and renders the same frame,
bit for bit, as the clean scene); printed, control characters are escaped; in plot titles it is
plain text; made into file names it cannot escape a folder and stays within the system's limits."""

import os
import sys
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


# -- file names that are not UTF-8, terminals that are not either, newlines in paths -------------------
BYTES_NAME = os.fsdecode(b"caf\xe9")  # a Latin-1 name: not valid UTF-8
FROM = Path(__file__).parent / "data" / "report"


def test_file_names_that_are_not_utf8_work_end_to_end(tmp_path, monkeypatch, capsys):
    """Before: `report` with such a scene or output path ended in `internal error:
    UnicodeEncodeError` (the page shows the command that made it), and error lines showed the
    byte as `\\udce9`.  The files are written as the system gave their names; the page and the
    terminal show the byte as `\\xe9`."""
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    scene = tmp_path / f"{BYTES_NAME}.toml"
    scene.write_bytes(Path(SPHERE).read_bytes())
    out = tmp_path / f"f-{BYTES_NAME}.npz"
    assert (
        main(
            [
                "render",
                str(scene),
                "--size",
                "8x6",
                "--out",
                str(out),
                "--png",
                str(tmp_path / f"png-{BYTES_NAME}"),
            ]
        )
        == 0
    )
    assert out.exists() and os.fsencode(out).endswith(b"f-caf\xe9.npz")
    assert "caf\\xe9" in capsys.readouterr().out
    monkeypatch.setattr(sys, "argv", ["sdfbench", "report", str(scene)])  # the page's command
    rep = tmp_path / f"rep-{BYTES_NAME}"
    rc = main(["report", str(scene), "--from", str(FROM), "--width", "16", "--out", str(rep)])
    assert rc == 0, capsys.readouterr().err
    assert "caf\\xe9.toml" in (rep / "index.html").read_text(encoding="utf-8")
    capsys.readouterr()
    assert main(["render", str(tmp_path / f"missing-{BYTES_NAME}.toml"), "--out", str(out)]) == 2
    assert "missing-caf\\xe9.toml: no such scene file" in capsys.readouterr().err


def test_a_terminal_that_takes_only_ascii_gets_escapes(tmp_path, monkeypatch):
    """Before: under LC_ALL=POSIX with PYTHONUTF8=0 (an ASCII terminal), a scene named
    "sph\\u00e8re" ended `render`, `bench` and `table` in `internal error: UnicodeEncodeError`."""
    import io

    scene = tmp_path / "s.toml"
    scene.write_text(
        Path(SPHERE)
        .read_text(encoding="utf-8")
        .replace('name = "sphere"', 'name = "sph\u00e8re \u7403"'),
        encoding="utf-8",
    )
    streams = {n: io.TextIOWrapper(io.BytesIO(), encoding="ascii") for n in ("stdout", "stderr")}
    for name, stream in streams.items():
        monkeypatch.setattr(sys, name, stream)
    assert main(["render", str(scene), "--size", "8x6", "--out", str(tmp_path / "f.npz")]) == 0
    streams["stdout"].flush()
    assert "sph\\xe8re \\u7403" in streams["stdout"].buffer.getvalue().decode("ascii")


NEWLINES = {
    "a missing scene": ["render", "{d}/no\nsuch.toml", "--out", "{d}/x.npz"],
    "a carriage return": ["render", "{d}/no\rsuch.toml", "--out", "{d}/x.npz"],
    "an output under a file": ["render", SPHERE, "--out", "{d}/a\nfile/x.npz"],
    "--from": ["report", SPHERE, "--from", "{d}/no\nfrom", "--out", "{d}/r"],
    "compare": ["compare", "{d}/t\n.npz", "{d}/r\n.npz"],
    "a sweep": ["bench", SPHERE, "--sweep", "{d}/s\nw.toml"],
    "a mesh file": ["render", "{d}/mesh.toml", "--method", "grid", "--out", "{d}/x.npz"],
}


@pytest.mark.parametrize("case", list(NEWLINES))
def test_a_newline_in_a_path_is_escaped_in_the_one_line_error(tmp_path, capsys, case):
    """Before: `sdfbench: error: no` then the rest of the path on the next line."""
    (tmp_path / "a\nfile").write_text("x")
    (tmp_path / "mesh.toml").write_text(
        "[camera]\neye = [0, 0, -3]\ntarget = [0, 0, 0]\nsize = [8, 6]\n"
        '[bounds]\nmin = [-1, -1, -1]\nmax = [1, 1, 1]\n[shape]\ntype = "mesh"\nfile = "no\\nmesh.obj"\n'
    )
    argv = [a.replace("{d}", str(tmp_path)) for a in NEWLINES[case]]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert (
        err.count("\n") == 1
        and err.startswith("sdfbench: error: ")
        and ("\\n" in err or "\\r" in err)
    ), repr(err)


def test_every_text_file_is_read_and_written_with_an_explicit_encoding():
    """The locale never decides how a file is read or written: every `open` in text mode and every
    `read_text` / `write_text` in the package names its encoding (`fileio.write_text` writes
    UTF-8 always)."""
    import ast

    bare = []
    for f in sorted((Path(sdfbench.__file__).parent).rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.Call):
                continue
            fn = node.func
            name = (
                fn.id
                if isinstance(fn, ast.Name)
                else fn.attr
                if isinstance(fn, ast.Attribute)
                else ""
            )
            kw = {k.arg for k in node.keywords}
            ours = isinstance(fn, ast.Attribute) and getattr(fn.value, "id", "") == "fileio"
            if name in ("read_text", "write_text") and isinstance(fn, ast.Attribute) and not ours:
                if "encoding" not in kw:
                    bare.append(f"{f.name}:{node.lineno} {name}")
            elif name == "open" and isinstance(fn, ast.Name):
                mode = (
                    node.args[1]
                    if len(node.args) > 1
                    else next((k.value for k in node.keywords if k.arg == "mode"), None)
                )
                binary = isinstance(mode, ast.Constant) and "b" in str(mode.value)
                if not binary and "encoding" not in kw:
                    bare.append(f"{f.name}:{node.lineno} open")
    assert not bare, bare
