"""Hostile and broken input, by family (the hardening issue): every case through the CLI's
`main()` in this process, each ending in exit 2 with one error line naming the file or flag, and
nothing written or replaced; or, where the input is fine but odd, a run that says so.

The families are written against the command line only, so the same file runs against an older
checkout to count what failed before (``PYTHONPATH=OLD python -m pytest tests/test_hardening.py``).
"""

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import ROOT

from sdfbench.cli import main

SPHERE = str(ROOT / "scenes" / "sphere.toml")
SCENE = (
    "[camera]\neye = [0.0, 0.0, -3.0]\ntarget = [0.0, 0.0, 0.0]\nsize = [8, 6]\n"
    '[shape]\ntype = "sphere"\nradius = 1.0\n'
)


def cli(*argv) -> int:
    return main([str(a) for a in argv])


def _run(capsys, *argv):
    rc = cli(*argv)
    out, err = capsys.readouterr()
    return rc, out, err


def _bad(capsys, *argv, names=""):
    """The command is refused as bad input: exit 2, one line on stderr naming `names`."""
    rc, out, err = _run(capsys, *argv)
    lines = err.strip().splitlines()
    assert rc == 2, (argv, rc, err[-500:])
    assert len(lines) == 1 and lines[0].startswith("sdfbench: error: "), lines
    assert names in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    """A valid test frame and reference of the sphere at 16x12, and the folder they are in."""
    d = tmp_path_factory.mktemp("frames")
    assert cli("render", SPHERE, "--size", "16x12", "--out", str(d / "test.npz")) == 0
    assert (
        cli("reference", SPHERE, "--size", "16x12", "--res", "64", "--out", str(d / "ref.npz")) == 0
    )
    return d


def _npz(path, **arrays):
    np.savez(path, **arrays)
    return path


# -- frames that must not be judged ------------------------------------------------------------
def _frame_cases(ok: dict):
    H, W = ok["depth"].shape
    hit = ok["status"] == 1
    nan_hit = ok["depth"].copy()
    nan_hit[hit.nonzero()[0][0], hit.nonzero()[1][0]] = np.nan
    inf_hit = ok["depth"].copy()
    inf_hit[hit.nonzero()[0][0], hit.nonzero()[1][0]] = np.inf
    return {
        "status -1 (int8)": dict(ok, status=np.where(hit, 1, -1).astype(np.int8)),
        "status 5": dict(ok, status=np.where(hit, 1, 5).astype(np.uint8)),
        "status float": dict(ok, status=ok["status"].astype(np.float32)),
        "steps wrong shape": dict(ok, steps=np.zeros((H + 1, W), np.int32)),
        "complex depth": dict(ok, depth=ok["depth"].astype(np.complex64)),
        "string depth": dict(ok, depth=np.full((H, W), "far")),
        "negative depth": dict(ok, depth=np.where(hit, -ok["depth"], np.inf).astype(np.float32)),
        "NaN depth on a hit": dict(ok, depth=nan_hit),
        "inf depth on a hit": dict(ok, depth=inf_hit),
        "NaN normal on a hit": dict(
            ok, normal=np.where(hit[..., None], np.nan, 0).astype(np.float32)
        ),
        "list meta": dict(ok, meta=np.array("[1, 2]")),
        "meta not JSON": dict(ok, meta=np.array("{nope")),
        "bound wrong shape": dict(ok, depth_error_bound=np.zeros((H, W + 2), np.float32)),
        "no status and no hit": {k: v for k, v in ok.items() if k != "status"},
        "1-d depth": dict(ok, depth=ok["depth"].ravel()),
    }


def _ok_arrays(path):
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in ("depth", "status", "normal", "steps", "meta")}


FRAME_CASES = list(
    _frame_cases(
        {
            "depth": np.ones((2, 2), np.float32),
            "status": np.ones((2, 2), np.uint8),
            "normal": np.zeros((2, 2, 3), np.float32),
            "steps": np.zeros((2, 2), np.int32),
            "meta": np.array("{}"),
        }
    )
)


@pytest.mark.parametrize("case", FRAME_CASES)
def test_compare_refuses_an_invalid_frame(frames, tmp_path, capsys, case):
    bad = _npz(tmp_path / "bad.npz", **_frame_cases(_ok_arrays(frames / "test.npz"))[case])
    _bad(capsys, "compare", bad, frames / "ref.npz", "--json", names=str(bad))
    _bad(capsys, "compare", frames / "test.npz", bad, "--json", names=str(bad))  # as reference too


@pytest.mark.parametrize("case", ["npy file", "truncated", "not a zip", "empty file", "a folder"])
def test_compare_refuses_unreadable_files(frames, tmp_path, capsys, case):
    p = tmp_path / "x.npz"
    if case == "npy file":
        np.save(tmp_path / "x.npy", np.zeros((4, 4)))
        p = tmp_path / "x.npy"
    elif case == "truncated":
        p.write_bytes((frames / "test.npz").read_bytes()[:-200])
    elif case == "not a zip":
        p.write_text("depth = 1")
    elif case == "empty file":
        p.write_bytes(b"")
    else:
        p.mkdir()
    _bad(capsys, "compare", p, frames / "ref.npz", names=str(p))


def test_compare_a_frame_with_only_a_hit_mask(frames, tmp_path, capsys):
    """docs/design.md, Frame file: a foreign frame with `hit` and no `status` is read with status
    from hit."""
    ok = _ok_arrays(frames / "test.npz")
    p = _npz(tmp_path / "hit.npz", depth=ok["depth"], hit=ok["status"] == 1, normal=ok["normal"])
    rc, out, err = _run(capsys, "compare", p, frames / "ref.npz", "--json")
    assert rc == 0, err
    assert json.loads(out)["mask"]["mismatch_fraction"] < 0.05


def test_compare_refuses_frames_of_other_scenes_or_sizes(frames, tmp_path, capsys):
    other = tmp_path / "torus.npz"
    assert cli("render", ROOT / "scenes" / "torus.toml", "--size", "16x12", "--out", other) == 0
    line = _bad(capsys, "compare", other, frames / "ref.npz", names="scene_hash")
    assert "torus" in line and "sphere" in line
    small = tmp_path / "small.npz"
    assert cli("render", SPHERE, "--size", "8x6", "--out", small) == 0
    _bad(capsys, "compare", small, frames / "ref.npz", names="--size 16x12")


def test_compare_voxel_of_a_foreign_reference(frames, tmp_path, capsys):
    ok = _ok_arrays(frames / "test.npz")
    foreign = _npz(
        tmp_path / "foreign.npz", depth=ok["depth"], status=ok["status"], normal=ok["normal"]
    )
    _bad(
        capsys, "compare", frames / "test.npz", foreign, names="--voxel"
    )  # says which flag fixes it
    _bad(capsys, "compare", frames / "test.npz", foreign, "--voxel", "abc", names="--voxel")
    _bad(capsys, "compare", frames / "test.npz", foreign, "--voxel", "-1", names="--voxel")
    rc, out, _ = _run(capsys, "compare", frames / "test.npz", foreign, "--voxel", "0.01", "--json")
    assert rc == 0
    assert json.loads(out)["reference_error"]["p99"] is None  # unknown, never read as 0


# -- scene and sweep files -----------------------------------------------------------------------
def _scene_file(tmp_path, data: bytes, name="s.toml"):
    p = tmp_path / name
    p.write_bytes(data)
    return p


TOML_CASES = {
    "not UTF-8": b'name = "\xff\xfe"\n' + SCENE.encode(),
    "deeply nested arrays": b"x = " + b"[" * 300 + b"]" * 300 + b"\n" + SCENE.encode(),
    "deeply nested tables": b"name = 'n'\n"
    + b"z = "
    + b"{a = " * 300
    + b"1"
    + b"}" * 300
    + b"\n"
    + SCENE.encode(),
    "5000-digit integer": SCENE.encode().replace(b"radius = 1.0", b"radius = " + b"9" * 5000),
    "400-digit integer": SCENE.encode().replace(b"radius = 1.0", b"radius = " + b"9" * 400),
    "eps 1e300": SCENE.encode() + b"[render]\neps = 1e300\n",
    "t_max 1e300": SCENE.encode() + b"[render]\nt_max = 1e300\n",
    "frequency 1e300": SCENE.encode().replace(
        b'type = "sphere"\nradius = 1.0',
        b'type = "displace"\namplitude = 0.1\nfrequency = 1e300\n'
        b'[[shape.children]]\ntype = "sphere"\nradius = 1.0',
    ),
    "unsafe_bound_scale 1e300": SCENE.encode() + b"unsafe_bound_scale = 1e300\n",
    "a folder": None,
}


@pytest.mark.parametrize("case", list(TOML_CASES))
def test_bad_scene_files(tmp_path, capsys, case):
    if TOML_CASES[case] is None:
        p = tmp_path / "dir.toml"
        p.mkdir()
    else:
        p = _scene_file(tmp_path, TOML_CASES[case])
    out = tmp_path / "o.npz"
    _bad(capsys, "render", p, "--out", out, names=str(p))
    assert not out.exists()


def test_a_byte_order_mark_is_accepted(tmp_path, capsys):
    p = _scene_file(tmp_path, b"\xef\xbb\xbf" + SCENE.encode())
    rc, _, err = _run(capsys, "render", p, "--out", tmp_path / "o.npz")
    assert rc == 0, err


@pytest.mark.parametrize("case", ["empty", "not UTF-8", "unknown method", "comment only"])
def test_bad_sweep_files(tmp_path, capsys, case):
    text = {
        "empty": b"",
        "not UTF-8": b"sphere = { eps = [1e-3] }\n# \xff\n",
        "unknown method": b"teleport = { eps = [1e-3] }\n",
        "comment only": b"# nothing\n",
    }[case]
    p = _scene_file(tmp_path, text, "sweep.toml")
    _bad(capsys, "bench", SPHERE, "--sweep", p, "--size", "8x6", names=str(p))


# -- results files read back -------------------------------------------------------------------
RESULTS_CASES = {
    "empty object": "{}",
    "a list": "[1, 2]",
    "no method": '{"results": [{"scene": "sphere"}]}',
    "no results": '{"results": []}',
    "not JSON": "{results",
    "not UTF-8": b"\xff\xfe{}",
}


@pytest.mark.parametrize("case", list(RESULTS_CASES))
def test_bad_baselines_are_refused_before_the_sweep(tmp_path, capsys, monkeypatch, case):
    import sdfbench.bench.sweep as sweep

    monkeypatch.setattr(
        sweep,
        "run_bench",
        lambda *a, **k: pytest.fail("the sweep ran before the baseline was read"),
    )
    p = tmp_path / "old.json"
    data = RESULTS_CASES[case]
    p.write_bytes(data if isinstance(data, bytes) else data.encode())
    _bad(capsys, "bench", SPHERE, "--baseline", p, names=str(p))


@pytest.mark.parametrize("case", list(RESULTS_CASES))
def test_bad_report_from_folders(tmp_path, capsys, case):
    src = tmp_path / "from"
    src.mkdir()
    data = RESULTS_CASES[case]
    (src / "results.json").write_bytes(data if isinstance(data, bytes) else data.encode())
    _bad(capsys, "report", SPHERE, "--from", src, "--out", tmp_path / "r", names="results.json")
    assert not (tmp_path / "r").exists()


def _crafted(name, change):
    data = json.loads((ROOT / "tests" / "data" / "report" / name).read_text())
    change(data)
    return data


def _set(path, value):
    def change(d):
        for k in path[:-1]:
            d = d[k]
        d[path[-1]] = value

    return change


# Valid JSON of the right outline that the formatters read without complaint but the page could
# not show (before: exit 1 after the scene sections): one per kind of field the page reads
CRAFTED_FROM = {
    "unknown method": ("results.json", _set(("results", 0, "method"), "teleport")),
    "Pareto index out of range": ("results.json", _set(("pareto", "torus"), [10**6])),
    "Pareto index negative": ("results.json", _set(("pareto", "torus"), [-1])),
    "Pareto index of another scene": (
        "results.json",
        lambda d: (
            d["results"].__setitem__(0, dict(d["results"][0], scene="x")),
            d["pareto"].__setitem__("torus", [0]),
        ),
    ),
    "sizes not a table": ("results.json", _set(("sizes",), "big")),
    "scene_size a string": ("results.json", _set(("results", 0, "scene_size"), "big")),
    "size of one side": ("results.json", _set(("results", 0, "size"), [24])),
    "a metric a string": ("results.json", _set(("results", 0, "metrics", "stalled"), "lots")),
    "table size a string": ("table.json", _set(("size",), "x")),
    "table cell fps a list": ("table.json", _set(("cells", 0, "fps"), [1])),
    "table adequate_when a list": ("table.json", _set(("adequate_when",), [1])),
    "stress expectation without a case": (
        "stress.json",
        lambda d: d["expectations"][0].pop("case"),
    ),
}


@pytest.mark.parametrize("case", list(CRAFTED_FROM))
def test_crafted_report_from_files_are_refused_before_any_work(tmp_path, capsys, monkeypatch, case):
    """Each is refused (exit 2, the file named) before a scene is rendered: the file is made into
    its part of the page alone first (`check_given`)."""
    import sdfbench.report.html as html

    monkeypatch.setattr(
        html, "scene_section", lambda *a, **k: pytest.fail("a scene section ran before the check")
    )
    name, change = CRAFTED_FROM[case]
    src = tmp_path / "from"
    src.mkdir()
    (src / name).write_text(json.dumps(_crafted(name, change)))
    _bad(capsys, "report", SPHERE, "--from", src, "--out", tmp_path / "r", names=name)
    assert not (tmp_path / "r").exists()


# -- folder outputs ------------------------------------------------------------------------------
def _user_folder(tmp_path):
    d = tmp_path / "mine"
    d.mkdir()
    (d / "thesis.tex").write_text("years of work")
    return d


@pytest.mark.parametrize(
    "argv",
    [
        ["bench", SPHERE, "--quick", "--size", "8x6", "--repeats", "1", "--out"],
        ["report", SPHERE, "--out"],
        ["render", SPHERE, "--size", "8x6", "--out", "OUT", "--png"],
    ],
    ids=["bench", "report", "render-png"],
)
def test_folder_outputs_refuse_a_users_folder_and_files(tmp_path, capsys, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    argv = [a if a != "OUT" else str(tmp_path / "f.npz") for a in argv]
    mine = _user_folder(tmp_path)
    _bad(capsys, *argv, mine, names=str(mine))
    assert sorted(p.name for p in mine.iterdir()) == ["thesis.tex"]
    a_file = tmp_path / "a.txt"
    a_file.write_text("mine")
    _bad(capsys, *argv, a_file, names=str(a_file))
    assert a_file.read_text() == "mine" and not (tmp_path / "f.npz").exists()  # no work was done


def test_folder_outputs_replace_their_own_set_whole(tmp_path, capsys):
    out = tmp_path / "res"
    args = [
        "bench",
        SPHERE,
        "--sweep",
        ROOT / "tests" / "data" / "small-sweep.toml",
        "--size",
        "8x6",
        "--repeats",
        "1",
    ]
    assert cli(*args, "--out", out) == 0
    (out / "stale.png").write_text(
        "from an older run"
    )  # as if an earlier run had written it: listed
    marker = json.loads((out / ".sdfbench-output").read_text())
    (out / ".sdfbench-output").write_text(
        json.dumps({**marker, "written": marker["written"] + ["stale.png"]})
    )
    (out / "NOTES.txt").write_text("the user's own")
    first = json.loads((out / "results.json").read_text())
    assert cli(*args, "--out", out) == 0
    assert not (out / "stale.png").exists(), (
        "what sdfbench wrote is replaced by the new run's files"
    )
    assert (out / "NOTES.txt").read_text() == "the user's own", (
        "a file sdfbench did not write is kept"
    )
    assert (
        json.loads((out / "results.json").read_text())["results"][0]["scene"]
        == first["results"][0]["scene"]
    )
    assert [p.name for p in tmp_path.iterdir()] == ["res"], "no temp folder left beside it"
    capsys.readouterr()


def test_png_folder_keeps_its_other_images(tmp_path, capsys):
    png = tmp_path / "png"
    assert (
        cli("render", SPHERE, "--size", "8x6", "--out", str(tmp_path / "a.npz"), "--png", str(png))
        == 0
    )
    assert (
        cli(
            "render",
            SPHERE,
            "--size",
            "8x6",
            "--method",
            "linear",
            "--out",
            str(tmp_path / "b.npz"),
            "--png",
            str(png),
        )
        == 0
    )
    names = {p.name for p in png.glob("*.png")}
    assert {"sphere.sphere.depth.png", "sphere.linear.depth.png"} <= names, names
    capsys.readouterr()


def test_killed_report_leaves_the_old_set(tmp_path):
    """kill -9 while the new set is being written: the folder still holds the old set, complete,
    and the next run clears the dead run's temp folder."""
    out = tmp_path / "r"
    env = dict(os.environ, SDFBENCH_CACHE=str(tmp_path / "cache"))
    cmd = [
        sys.executable,
        "-c",
        "import sys; from sdfbench.cli import main; sys.exit(main(sys.argv[1:]))",
        "report",
        SPHERE,
        "--out",
        str(out),
        "--from",
        str(ROOT / "tests" / "data" / "report"),
        "--width",
        "160",
    ]
    assert subprocess.run(cmd, env=env, capture_output=True).returncode == 0
    old = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    interrupted = 0
    for _ in range(3):
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t = time.monotonic()
        while proc.poll() is None:
            if any(tmp_path.glob(".r.sdfbench-*.tmpdir/img/*.png")) or time.monotonic() - t > 300:
                proc.kill()  # the new set is half written (or the machine is stalled: killed all the same)
                interrupted += 1
                break
            time.sleep(0.002)
        proc.wait()
        now = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
        if not interrupted:  # the run ended before the kill: its set is the complete one now
            assert proc.returncode == 0 and now.keys() == old.keys()
            old = now
            continue
        assert now == old, "the folder is not the old set"
        break
    assert interrupted, "the kill came too late to interrupt the report: the test tested nothing"
    assert list(tmp_path.glob(".r.sdfbench-*.tmpdir"))  # the dead run's temp folder is there...
    assert subprocess.run(cmd, env=env, capture_output=True).returncode == 0
    assert not list(tmp_path.glob(".r.*"))  # ...until the next run clears it, with its owner record


# -- the rest of the families ------------------------------------------------------------------
def test_output_paths_checked_before_the_work(tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    _bad(capsys, "bench", SPHERE, "--quick", "--out", a_file, names="--out")
    _bad(
        capsys,
        "table",
        SPHERE,
        "--res",
        "32",
        "--iters",
        "5",
        "--size",
        "8x8",
        "--plot",
        tmp_path,
        names="--plot",
    )
    _bad(capsys, "render", SPHERE, "--out", tmp_path / "x.npz", "--png", a_file, names="--png")
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize("spec", [" ", "", "\t"])
def test_blank_device_names_are_refused(tmp_path, capsys, spec):
    _bad(capsys, "render", SPHERE, "--out", tmp_path / "o.npz", "--device", spec, names="--device")


@pytest.mark.parametrize("command", ["bench", "report"])
def test_an_unknown_device_is_refused_before_the_run(tmp_path, capsys, command, monkeypatch):
    """report --device X once ran its speed section on the default device and labelled it X."""
    import sdfbench.bench.sweep as sweep

    monkeypatch.setattr(sweep, "run_bench", lambda *a, **k: pytest.fail("the run started"))
    _bad(
        capsys,
        command,
        SPHERE,
        "--device",
        "no-such-device",
        "--out",
        tmp_path / "o",
        names="--device",
    )


def test_an_unwritable_cache_is_skipped_with_one_warning(tmp_path, capsys, monkeypatch):
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setenv("SDFBENCH_CACHE", str(blocker / "cache"))
    # the scene's frames go through the cache; the sweeps are read (--from) to keep this quick
    rc, _, err = _run(
        capsys,
        "report",
        ROOT / "scenes" / "torus.toml",
        "--out",
        tmp_path / "r",
        "--from",
        ROOT / "tests" / "data" / "report",
        "--width",
        "160",
    )
    assert rc == 0, err
    warnings = [l for l in err.splitlines() if "cache" in l and "warning" in l]
    assert len(warnings) == 1, err


def _mesh_scene(tmp_path, faces_transform):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=1, radius=0.8)
    v, f = faces_transform(m.vertices, m.faces)
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "m.obj")
    p = tmp_path / "mesh.toml"
    p.write_text(
        "[camera]\neye = [0.0, 0.0, -3.0]\ntarget = [0.0, 0.0, 0.0]\nsize = [8, 6]\n"
        '[shape]\ntype = "mesh"\nfile = "m.obj"\nsdf_res = 24\n'
    )
    return p


def test_meshes_inside_out_open_and_binary(tmp_path, capsys):
    inverted = _mesh_scene(tmp_path, lambda v, f: (v, f[:, ::-1]))
    _bad(
        capsys,
        "render",
        inverted,
        "--method",
        "grid",
        "--res",
        "16",
        "--out",
        tmp_path / "o.npz",
        names="wound inward",
    )
    opened = _mesh_scene(tmp_path, lambda v, f: (v, f[:-4]))
    rc, _, err = _run(
        capsys, "render", opened, "--method", "grid", "--res", "16", "--out", tmp_path / "o.npz"
    )
    assert rc == 0 and "warning" in err and "open" in err, err
    (tmp_path / "m.obj").write_bytes(bytes(range(256)) * 8)
    _bad(capsys, "render", opened, "--out", tmp_path / "o.npz", names="m.obj")


def test_far_objects_in_float32_are_refused_with_the_numbers(tmp_path, capsys):
    p = _scene_file(
        tmp_path,
        b"[camera]\neye = [1e7, 0.0, -3.0]\ntarget = [1e7, 0.0, 0.0]\nsize = [8, 6]\n"
        b'[shape]\ntype = "sphere"\nradius = 1.0\ntranslate = [1e7, 0.0, 0.0]\n',
    )
    line = _bad(capsys, "render", p, "--out", tmp_path / "o.npz", names="float32 spacing")
    assert "--precision double" in line
    rc, _, err = _run(capsys, "render", p, "--out", tmp_path / "o.npz", "--precision", "double")
    assert rc == 0, err


def test_every_optional_frame_key_survives_a_round_trip(tmp_path, frames):
    """Frame reads and writes every optional key of docs/design.md's Frame file table (and
    refuses others)."""
    from sdfbench.frame import OPTIONAL, Frame

    fr = Frame.load(frames / "test.npz")
    H, W = fr.shape
    rng = np.random.default_rng(0)
    for k, (tail, kinds, dtype) in OPTIONAL.items():
        shape = (H, W) + ((2,) if tail is None else tail)
        fr.extra[k] = (
            rng.random(shape) > 0.5
            if dtype == np.bool_
            else rng.integers(0, 3, shape)
            if kinds == "iu"
            else rng.random(shape)
        ).astype(dtype)
    fr.save(tmp_path / "all.npz")
    back = Frame.load(tmp_path / "all.npz")
    assert set(back.extra) == set(OPTIONAL)
    for k in OPTIONAL:
        assert back.extra[k].dtype == OPTIONAL[k][2] and np.array_equal(
            back.extra[k], fr.extra[k]
        ), k
    fr.extra["sparkle"] = np.zeros((H, W))
    with pytest.raises(Exception, match="sparkle"):
        fr.check("frame")
