"""The file contracts of docs/design.md through the command line: reference, grid, rays, report
--from, and the README's accuracy-check snippet."""

import json
import re
import shutil
from pathlib import Path

import numpy as np

from sdfbench.cli.main import main

ROOT = Path(__file__).resolve().parent.parent


def test_reference_command(scenes, tmp_path, capsys):
    out = tmp_path / "ref.npz"
    assert (
        main(
            ["reference", scenes["torus"].path, "--res", "48", "--size", "40x30", "--out", str(out)]
        )
        == 0
    )
    z = np.load(out, allow_pickle=False)
    assert z["depth"].shape == (30, 40) and z["normal_face"].shape == (30, 40, 3)
    b, truth = z["depth_error_bound"], z["truth"]
    assert z["depth"].dtype == np.float64 and b.dtype == np.float32
    # certified misses are exact (0); not certified or disagreeing pixels have no bound (NaN)
    assert np.all(b[~z["hit"] & (truth == 0)] == 0) and np.all(
        np.isnan(b[(truth == 2) | (truth == 3)])
    )
    assert np.all(np.isfinite(b[truth == 1]))
    meta = json.loads(str(z["meta"][()]))
    assert meta["method"] == "mesh" and meta["certificate"]["kind"] in ("closed_form", "certified")
    assert meta["mesh"]["watertight"] and "sampling_s" in meta["timings"]
    assert np.all(z["steps"] == 0)


def test_grid_command_file(scenes, tmp_path):
    for method in ("danielsson", "exact", "sampled"):
        out = tmp_path / f"{method}.npz"
        assert (
            main(["grid", scenes["csg"].path, "--res", "32", "--method", method, "--out", str(out)])
            == 0
        )
        z = np.load(out, allow_pickle=False)
        assert z["distance"].dtype == np.float32 and z["distance"].ndim == 3
        assert z["inside"].dtype == bool and z["inside"].shape == z["distance"].shape
        assert (
            z["origin"].dtype == np.float64
            and z["origin"].shape == (3,)
            and z["spacing"].shape == ()
        )
        assert json.loads(str(z["meta"][()]))["method"] == method
        # sample point = origin + spacing * index: f < 0 exactly where `inside`
        from sdfbench import load

        sc = load(scenes["csg"].path)
        idx = np.argwhere(np.ones(z["inside"].shape, bool))[::97]
        f = sc.f(z["origin"] + z["spacing"] * idx)
        assert (
            np.mean((f < 0) == z["inside"][tuple(idx.T)]) > 0.999
        )  # float32 sampling at the surface


def test_rays_command(scenes, tmp_path):
    out = tmp_path / "rays.npz"
    assert main(["rays", scenes["sphere"].path, "--size", "16x12", "--out", str(out)]) == 0
    z = np.load(out, allow_pickle=False)
    o, d = scenes["sphere"].camera.with_size((16, 12)).rays(np.float32)
    assert np.array_equal(z["directions"], d) and np.array_equal(z["origins"], o)
    # by default at the golden reference's size: a frame on these rays compares with it at once
    assert main(["rays", scenes["sphere"].path, "--out", str(out)]) == 0
    from sdfbench.truth.golden import golden_size

    W, H = golden_size(scenes["sphere"])
    assert np.load(out, allow_pickle=False)["directions"].shape == (H, W, 3)


def test_report_from_existing_results(scenes, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    res = tmp_path / "results"
    sweep = tmp_path / "sweep.toml"  # a few cells: the contract here is --from, not the preset
    sweep.write_text("[sphere]\neps = [1e-2, 1e-3]\n[grid]\nres = [32]\n[mesh]\nres = [32]\n")
    assert (
        main(
            [
                "bench",
                scenes["sphere"].path,
                "--sweep",
                str(sweep),
                "--size",
                "32x24",
                "--repeats",
                "1",
                "--out",
                str(res),
            ]
        )
        == 0
    )
    shutil.copy(
        ROOT / "tests" / "data" / "report" / "stress.json", res
    )  # canned: test_stress runs the cases live
    assert (
        main(
            [
                "table",
                scenes["blobs"].path,
                "--res",
                "32",
                "--iters",
                "5",
                "--size",
                "48x36",
                "--repeats",
                "1",
                "--json",
            ]
        )
        == 0
    )
    (res / "table.json").write_text(capsys.readouterr().out.strip().splitlines()[-1])
    assert (
        main(["report", scenes["sphere"].path, "--from", str(res), "--out", str(tmp_path / "r")])
        == 0
    )
    html = (tmp_path / "r" / "index.html").read_text()
    assert "Table 1" in html and "blobs" in html and "Pareto" in html
    # the report keeps its raw data, and a report can be rebuilt from another report's folder
    assert json.loads((tmp_path / "r" / "results.json").read_text()) == json.loads(
        (res / "results.json").read_text()
    )
    assert json.loads((tmp_path / "r" / "table.json").read_text())["scene"] == "blobs"
    assert "commit <code>" in html or "no checkout" in html
    assert (
        main(
            [
                "report",
                scenes["sphere"].path,
                "--from",
                str(tmp_path / "r"),
                "--out",
                str(tmp_path / "r2"),
            ]
        )
        == 0
    )
    assert (tmp_path / "r2" / "results.json").read_bytes() == (
        tmp_path / "r" / "results.json"
    ).read_bytes()


def test_readme_accuracy_snippet(scenes, tmp_path, monkeypatch):
    """The README's Python example runs as written on a frame from 'another renderer'."""
    import sdfbench
    from sdfbench.truth.golden import golden_size

    sc = scenes["sphere"]
    fr = sdfbench.render(sc, "sphere", size=golden_size(sc))
    # another renderer's dump: only the required keys
    np.savez(
        tmp_path / "my_renderer_output.npz", depth=fr.depth, status=fr.status, normal=fr.normal
    )
    text = (ROOT / "README.md").read_text()
    code = next(
        c for c in re.findall(r"```python\n(.*?)```", text, re.S) if "assert_frame_close" in c
    )
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "sphere.toml").write_text(Path(sc.path).read_text())
    exec(compile(code, "README.md", "exec"), {})


def test_every_flag_explains_itself(capsys):
    """Each argument of each command has help text; each default and each choice is shown."""
    import argparse

    from sdfbench.cli.main import build_parser

    ap = build_parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    for name, parser in sub.choices.items():
        text = parser.format_help()
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, f"{name} {action.dest}: no help text"
            if action.default not in (None, False, argparse.SUPPRESS):
                assert str(action.default) in text, (
                    f"{name} {action.dest}: default {action.default} not shown"
                )
            for c in action.choices or ():
                assert str(c) in text, f"{name} {action.dest}: choice {c} not shown"
    render = sub.choices["render"].format_help()
    for choice in ("float, double", "buffer, image", "absolute, relative", "1, 8, 16"):
        assert choice in " ".join(render.split()), choice


def test_progress_is_one_line_per_phase_off_a_terminal(scenes, capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    assert (
        main(["bench", scenes["torus"].path, "--quick", "--size", "16x12", "--repeats", "1"]) == 0
    )
    lines = [l for l in capsys.readouterr().err.splitlines() if l.startswith("sdfbench: bench:")]
    from sdfbench.methods import METHODS, available

    assert [l.split(": ")[2].split(" (")[0] for l in lines] == [
        f"torus {m}" for m in METHODS if available(m) and not METHODS[m].requires
    ] + ["done"]
