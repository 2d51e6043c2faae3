"""The HTML report: user text escaped, and opened in a real (headless) browser."""

import json
import os
import re
import shutil
import subprocess

import numpy as np
import pytest
from conftest import ROOT, require

from sdfbench import system
from sdfbench.report.html import build_report
from sdfbench.scene import model as S

EVIL = '<script>window.sdfbenchErrors = 99</script><b>bold</b> & "quotes"'


# the tests of the one built report, on one xdist worker: the module fixture is built once
ON_THE_REPORT = pytest.mark.xdist_group("report-fixture")


@pytest.fixture(scope="module")
def report(tmp_path_factory, scenes):
    tmp = tmp_path_factory.mktemp("report")
    old = os.environ.get("SDFBENCH_CACHE")
    os.environ["SDFBENCH_CACHE"] = str(tmp / "cache")
    try:
        evil = S.from_dict(
            {
                "name": "evil <i>name</i>",
                "description": EVIL,
                "camera": {"eye": [0, 0, -3], "target": [0, 0, 0], "size": [64, 48]},
                "shape": {"type": "torus", "major": 0.6, "minor": 0.2},
            },
            source="evil.toml",
        )
        canned = json.loads(
            (ROOT / "tests" / "data" / "report" / "stress.json").read_text()
        )  # test_stress runs them live
        index = build_report(
            [scenes["sphere"], evil], tmp / "out", progress=False, given={"stress.json": canned}
        )
    finally:
        if old is None:
            del os.environ["SDFBENCH_CACHE"]
        else:
            os.environ["SDFBENCH_CACHE"] = old
    return index


@ON_THE_REPORT
def test_user_text_is_escaped(report):
    html = report.read_text()
    assert "&lt;script&gt;window.sdfbenchErrors = 99&lt;/script&gt;" in html
    assert "<b>bold</b>" not in html and "evil &lt;i&gt;name&lt;/i&gt;" in html
    # file names from scene names stay inside the report folder
    for src in re.findall(r'src="([^"]+)"', html):
        assert src.startswith("img/") and ".." not in src and "<" not in src


@ON_THE_REPORT
def test_environment_names_the_build(report):
    """The environment says whether inline builtins were used and PoCL's target (the devices
    matrix in docs/performance.md)."""
    from sdfbench.trace import runtime as clrt

    rt = clrt.runtime()
    html = report.read_text()
    assert f"inline builtins {'on' if rt.inline_builtins else 'off'}" in html
    assert f"PoCL compiles for {rt.pocl_target}" in html


@ON_THE_REPORT
def test_the_matrix_as_a_picture(report):
    """verdict.png beside index.html: the matrix's rows and columns (one scene x method cell each),
    its cells in the page's outcome colours (README shows docs/verdict.png, taken from a report)."""
    from PIL import Image

    from sdfbench.report.verdict import MATRIX_COLOURS

    img = Image.open(report.parent / "verdict.png").convert("RGB")
    assert 300 < img.width < 2000 and 80 < img.height < 1200
    html = report.read_text()
    outcomes = set(re.findall(r'data-outcome="([a-z ]+)"', html))  # the page's cells
    seen = {"#%02x%02x%02x" % px for _, px in img.getcolors(1 << 20)}
    assert outcomes and all(MATRIX_COLOURS[o] in seen for o in outcomes), (outcomes, len(seen))


@ON_THE_REPORT
def test_report_in_a_real_browser(report, tmp_path):
    require("chromium")
    exe = system.chromium()
    flags = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars"]
    url = report.resolve().as_uri()
    dom = subprocess.run(
        flags + ["--virtual-time-budget=10000", "--dump-dom", url],
        capture_output=True,
        text=True,
        timeout=120,
    ).stdout
    body = re.search(r"<body([^>]*)>", dom)
    assert body, dom[:500]
    attrs = dict(re.findall(r'data-([a-z-]+)="([^"]*)"', body.group(1)))
    assert int(attrs["images"]) > 10, attrs
    assert attrs["images-broken"] == "0", attrs
    assert attrs["errors"] == "0", attrs
    shot = tmp_path / "shot.png"
    subprocess.run(
        flags + ["--window-size=1280,1600", f"--screenshot={shot}", url],
        capture_output=True,
        timeout=120,
    )
    from PIL import Image

    px = np.asarray(Image.open(shot).convert("L"), float)
    assert px.std() > 10, "the screenshot is blank"


def test_lit_and_uv_sections(tmp_path, monkeypatch):
    """A lit scene's shading section, with and without a uv texture: the uv error maps and the
    reference's fallback mask appear for the particle texture only (a lit scene without uv once
    broke the template)."""
    import copy

    from test_shading import PARTICLE, PLATE

    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    plate = S.from_dict(copy.deepcopy(PLATE), source="plate.toml", stem="plate")
    raw = copy.deepcopy(PARTICLE)
    raw["texture"]["res"] = 16
    particle = S.from_dict(
        raw, source="particle.toml", stem="particle", base_dir=str(ROOT / "scenes")
    )
    canned = json.loads((ROOT / "tests" / "data" / "report" / "stress.json").read_text())
    index = build_report(
        [plate, particle],
        tmp_path / "out",
        progress=False,
        given={"stress.json": canned},
        speed_scenes=[],
        width=48,
    )
    html = index.read_text()
    assert html.count("<h4>Shading") == 2 and html.count("uv fallback (cyan)") == 1
    assert "particle.sphere.uverr.png" in html and "plate.sphere.uverr.png" not in html
    assert "uv error p50 / p99 (texels)" in html


def test_report_images_are_exact_where_they_can_be_indexed():
    """Heatmaps, masks and status maps (<= 256 colours) are indexed PNGs that decode to exactly
    their pixels; images of more colours stay RGB and exact unless asked to be lossy (the report's
    normals and shading), which keeps 256 colours (measured on a 2D ramp: within 8 levels, 2.6 on
    average)."""
    import io

    from PIL import Image

    from sdfbench.report import images

    rng = np.random.default_rng(3)
    few = rng.choice(np.arange(200 * 3, dtype=np.uint8).reshape(200, 3), (40, 50))  # 200 colours
    many = rng.integers(0, 256, (40, 50, 3), dtype=np.uint8)
    smooth = np.stack(
        [*np.meshgrid(np.linspace(0, 255, 50), np.linspace(0, 255, 40)), np.full((40, 50), 128.0)],
        -1,
    ).astype(np.uint8)
    decode = lambda b: Image.open(io.BytesIO(b))
    assert decode(images.rgb_png(few)).mode == "P"
    assert np.array_equal(np.asarray(decode(images.rgb_png(few)).convert("RGB")), few)
    assert np.array_equal(np.asarray(decode(images.rgb_png(many)).convert("RGB")), many)
    lossy = decode(images.rgb_png(smooth, lossy=True))
    err = np.abs(
        np.asarray(lossy.convert("RGB"), int) - smooth
    )  # 2000 colours of a 2D ramp into 256
    assert lossy.mode == "P" and err.max() <= 12 and err.mean() <= 4


def test_the_matrix_cell_is_the_worst_check_and_no_check_is_never_a_pass():
    from sdfbench.report.html import judgement

    c = lambda outcome, key="depth.p99", slack=False: {
        "outcome": outcome,
        "slack": slack,
        "short": f"{key} 1 <= 2: x",
        "line": f"{key}: {outcome}",
    }
    assert judgement([])["outcome"] == "not judged"
    both = judgement([c("pass"), c("pass")])
    assert both["outcome"] == "pass" and both["label"] == "ok 2/2"
    assert (
        judgement([c("pass"), c("known limit", "mask.mismatch_fraction")])["outcome"]
        == "known limit"
    )
    worst = judgement([c("known limit"), c("fail", "normal_deg.p99"), c("no data")])
    assert worst["outcome"] == "fail" and worst["worst"].startswith("normal_deg.p99")
    assert judgement([c("pass"), c("no data")])["outcome"] == "cannot judge"


def test_a_rerun_encodes_nothing_and_twins_share_their_images(tmp_path, monkeypatch):
    """Two scenes that differ only in name make byte-identical images, written once and shared
    by both sections; a re-run with the same inputs takes each section and plot from the cache
    (no image encoded: the encoders are made to fail) and writes the same page and images; a
    changed [expect] bound is a new section, judged again."""
    import copy

    from sdfbench.report import images

    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    raw = {
        "camera": {"eye": [0, 0, -3], "target": [0, 0, 0], "size": [64, 48]},
        "shape": {"type": "torus", "major": 0.6, "minor": 0.2},
        "expect": {"sphere": {"mask.mismatch_fraction": 0.01}},
    }
    twins = [
        S.from_dict({**copy.deepcopy(raw), "name": n}, source=f"{n}.toml", stem=n)
        for n in ("first", "second")
    ]
    canned = json.loads((ROOT / "tests" / "data" / "report" / "stress.json").read_text())
    build = lambda scenes, out: build_report(
        scenes,
        tmp_path / out,
        progress=False,
        given={"stress.json": canned},
        speed_scenes=[],
        width=64,
    )
    html = build(twins, "one").read_text()
    srcs = re.findall(r'src="(img/[^"]+)"', html)
    assert html.count('id="second"') == 1 and "img/first.sphere.normal.png" in srcs
    assert not any(s.startswith("img/second.") for s in srcs)
    files = {p.name: p.read_bytes() for p in (tmp_path / "one" / "img").iterdir()}
    assert len(set(files.values())) == len(files)  # no two image files hold the same bytes

    def no_encoding(*a, **k):
        raise AssertionError("an image was encoded on a re-run with the same inputs")

    monkeypatch.setattr(images, "rgb_png", no_encoding)
    monkeypatch.setattr(images, "indexed_png", no_encoding)
    again = build(twins, "two").read_text()
    # the page's date and the time it took are the only things that differ
    strip = lambda h: re.sub(
        r"\d{4}-\d\d-\d\dT[\d:]+|<tr><th class=\"l\">time taken</th>.*?</tr>", "", h
    )
    assert strip(again) == strip(html)
    assert {
        p.name: p.read_bytes() for p in (tmp_path / "two" / "img").iterdir() if p.name in files
    } == files

    stricter = copy.deepcopy(raw)
    stricter["expect"]["sphere"]["mask.mismatch_fraction"] = 0.001
    changed = S.from_dict({**stricter, "name": "first"}, source="first.toml", stem="first")
    with pytest.raises(AssertionError, match="encoded on a re-run"):
        build([changed], "three")


def test_untimed_work_in_worker_processes(tmp_path, monkeypatch, capsys):
    """`report --jobs 2` runs the stability cases and the first compiles in two spawned processes
    before anything is timed: the cases' rows are those that one process gives (the canned set's
    cases, each expectation judged the same), and a bad process count is refused by name."""
    from sdfbench import fileio, workers
    from sdfbench.bench import stress
    from sdfbench.cli.main import main

    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    calls = []
    real = workers.run
    monkeypatch.setattr(
        workers,
        "run",
        lambda c, jobs, done=None: calls.append((len(c), jobs)) or real(c, jobs, done),
    )
    monkeypatch.setattr(
        stress, "CASES", {n: stress.CASES[n] for n in ("far", "eps")}
    )  # two quick cases
    monkeypatch.setattr(stress, "ORDER", ["eps", "far"])
    scene = tmp_path / "torus.toml"
    scene.write_text(
        'name = "torus"\n[camera]\neye = [0, 0, -3]\ntarget = [0, 0, 0]\nsize = [48, 36]\n'
        '[shape]\ntype = "torus"\nmajor = 0.6\nminor = 0.2\n'
    )
    (tmp_path / "given").mkdir()  # the speed section canned: only the untimed work is run here
    shutil.copy(ROOT / "tests" / "data" / "report" / "results.json", tmp_path / "given")
    assert (
        main(
            [
                "report",
                str(scene),
                "--out",
                str(tmp_path / "r"),
                "--jobs",
                "2",
                "--width",
                "48",
                "--from",
                str(tmp_path / "given"),
            ]
        )
        == 0
    )
    assert calls[0] == (2 + 1, 2)  # two cases and one scene's warm-up, in two processes
    got = json.loads((tmp_path / "r" / "stress.json").read_text())
    alone = stress.run_cases(progress=False)
    assert got["rows"] == json.loads(fileio.dumps([r for rs in alone.values() for r in rs]))
    assert [e["outcome"] for e in got["expectations"]] == [
        e["outcome"] for e in stress.judge(alone)
    ]
    capsys.readouterr()
    for bad in ("0", "two", "1000"):
        assert main(["report", str(scene), "--jobs", bad]) == 2
        assert "--jobs" in capsys.readouterr().err
    monkeypatch.setenv("SDFBENCH_JOBS", "-1")
    assert main(["stress"]) == 2 and "SDFBENCH_JOBS" in capsys.readouterr().err


def test_a_damaged_section_entry_is_recomputed(tmp_path, monkeypatch):
    """A cached section or plot that holds its key but not a section (a value of another shape,
    images that are not base64) is made again, not a crash."""
    from sdfbench import paths

    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    scene = S.from_dict(
        {
            "name": "torus",
            "camera": {"eye": [0, 0, -3], "target": [0, 0, 0], "size": [32, 24]},
            "shape": {"type": "torus", "major": 0.6, "minor": 0.2},
        },
        source="torus.toml",
    )
    canned = json.loads((ROOT / "tests" / "data" / "report" / "stress.json").read_text())
    build = lambda out: build_report(
        [scene],
        tmp_path / out,
        progress=False,
        given={"stress.json": canned},
        speed_scenes=[],
        width=32,
    ).read_text()
    first = build("one")
    entries = [
        p for p in paths.cache_dir().glob("*.json") if p.name.startswith(("section-", "plot-"))
    ]
    assert any(p.name.startswith("section-") for p in entries)
    for i, p in enumerate(entries):
        key = json.loads(p.read_text())["entry"]
        p.write_text(
            json.dumps(
                {
                    "entry": key,
                    "value": [{"images": {"a.png": "not base64 !"}, "value": 1}, "x", 3][i % 3],
                }
            )
        )
    strip = lambda h: re.sub(
        r"\d{4}-\d\d-\d\dT[\d:]+|<tr><th class=\"l\">time taken</th>.*?</tr>", "", h
    )
    assert strip(build("two")) == strip(first)


def test_a_scene_whose_part_is_missing_is_left_out_with_its_line(tmp_path, monkeypatch, scenes):
    """A GLSL map's scene without GL: before, the main job's report ended in a device error at
    that scene; now the report goes on without it and says why, on the page and as a warning
    (bench leaves it out the same way)."""
    from sdfbench.bench.sweep import run_bench
    from sdfbench.errors import SdfbenchWarning

    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("SDFBENCH_WITHOUT", "gl")
    line = system.status("gl").line()
    small = S.from_dict(
        {
            "camera": {"eye": [0, 0, -3], "target": [0, 0, 0], "size": [32, 24]},
            "shape": {"type": "sphere", "radius": 0.5},
        },
        source="small.toml",
        stem="small",
    )
    canned = json.loads((ROOT / "tests" / "data" / "report" / "stress.json").read_text())
    with pytest.warns(SdfbenchWarning, match="glsl-boxes is left out: EGL and Mesa") as got:
        index = build_report(
            [scenes["glsl-boxes"], small],
            tmp_path / "out",
            progress=False,
            given={"stress.json": canned},
            speed_scenes=[],
            width=48,
        )
    assert [str(w.message) for w in got if "left out" in str(w.message)] == [
        f"glsl-boxes is left out: {line}"
    ]
    html = index.read_text()
    assert 'data-left-out="glsl-boxes"' in html and 'id="small"' in html
    assert 'id="glsl-boxes"' not in html
    with pytest.warns(SdfbenchWarning, match="glsl-boxes is left out"):
        res = run_bench([scenes["glsl-boxes"], small], size=(16, 12), repeats=1, progress=False)
    assert {r["scene"] for r in res["results"]} == {"small"}
