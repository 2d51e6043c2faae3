"""Inputs, the files read (docs/bad-input.md): every input is a regular file of bounded size,
checked before it is read; an npz's arrays are checked from their headers before any is inflated;
JSON nesting is bounded; a frame, a reference or a results file that cannot be judged or shown is
refused naming the file and the key (exit 2), before any work."""

from __future__ import annotations

import io
import json
import os
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from cmdline import SPHERE, cli, refused, run
from conftest import ROOT

from sdfbench.cli.main import main as cli_main

# -- files that are not bounded regular files ------------------------------------------------------


@pytest.fixture
def specials(tmp_path):
    """Inputs that are not bounded regular files: a device, a FIFO, a procfs file (size 0, any
    length), a folder, and a symbolic link to a device."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    (tmp_path / "folder").mkdir()
    (tmp_path / "zero-link").symlink_to("/dev/zero")
    return {
        "/dev/zero": "not a regular file",
        "/dev/urandom": "not a regular file",
        str(fifo): "not a regular file",
        str(tmp_path / "folder"): "is a folder",
        str(tmp_path / "zero-link"): "not a regular file",
    }


def test_scene_sweep_baseline_and_frames_are_regular_files(tmp_path, specials, capsys):
    out = tmp_path / "o.npz"
    for path, words in specials.items():
        refused(capsys, "render", path, "--out", out, words=words)
        refused(capsys, "bench", SPHERE, "--sweep", path, "--size", "8x6", words=words)
        refused(capsys, "bench", SPHERE, "--baseline", path, "--size", "8x6", words=words)
        refused(capsys, "compare", path, path, words=words)
    # procfs: a regular file that says size 0; read as TOML it is bad input, never a hang
    refused(capsys, "render", "/proc/self/status", "--out", out, words="/proc/self/status")
    refused(
        capsys,
        "compare",
        "/proc/self/status",
        "/proc/self/status",
        words="not a readable .npz frame file",
    )
    assert not out.exists()


def _scene_with(tmp_path, extra_shape: str = "", texture: str = "") -> Path:
    p = tmp_path / "s.toml"
    shape = extra_shape or 'type = "sphere"\nradius = 1.0'
    p.write_text(
        f"[camera]\neye = [0, 0, -3]\ntarget = [0, 0, 0]\nsize = [16, 12]\n[shape]\n{shape}\n{texture}"
    )
    return p


def test_texture_and_mesh_files_are_regular_files(tmp_path, specials, capsys):
    light = '[[light]]\ntype = "directional"\nto_light = [0, 1, 0]\n'
    for path, words in specials.items():
        sc = _scene_with(
            tmp_path, texture=f'{light}[texture]\ntype = "planar"\naxis = "y"\nimage = "{path}"\n'
        )
        refused(capsys, "render", sc, "--out", tmp_path / "o.npz", words=words)
        sc = _scene_with(tmp_path, extra_shape=f'type = "mesh"\nfile = "{path}"')
        line = refused(
            capsys, "render", sc, "--method", "grid", "--out", tmp_path / "o.npz", words=words
        )
        assert "no such mesh file" not in line


def _png(width: int, height: int) -> bytes:
    """A PNG whose header declares width x height and whose data is one tiny (wrong) block."""

    def chunk(kind, data):
        return (
            struct.pack(">I", len(data))
            + kind
            + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
        )

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(b"\0" * 64))
        + chunk(b"IEND", b"")
    )


@pytest.mark.parametrize("w,h", [(100000, 100000), (20000, 8), (8, 70000)])
def test_a_texture_that_declares_a_huge_image_is_refused_before_decoding(tmp_path, capsys, w, h):
    (tmp_path / "bomb.png").write_bytes(_png(w, h))
    light = '[[light]]\ntype = "directional"\nto_light = [0, 1, 0]\n'
    sc = _scene_with(
        tmp_path, texture=f'{light}[texture]\ntype = "planar"\naxis = "y"\nimage = "bomb.png"\n'
    )
    line = refused(capsys, "render", sc, "--out", tmp_path / "o.npz")
    assert f"declares {w}x{h}" in line or "decompression bomb" in line, (
        line
    )  # PIL refuses the largest itself


def _npz_declaring(path: Path, arrays: dict) -> None:
    """An .npz whose members carry headers declaring `arrays` ({name: (shape, descr)}) and almost
    no data: a bomb when inflated."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, (shape, descr) in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array_header_1_0(
                buf, {"descr": descr, "fortran_order": False, "shape": shape}
            )
            z.writestr(f"{name}.npy", b"\x93NUMPY\x01\x00" + buf.getvalue()[8:] + b"\0" * 64)


@pytest.mark.parametrize(
    "arrays,words",
    [
        (
            {"depth": ((20000, 20000), "<f4"), "normal": ((20000, 20000, 3), "<f4")},
            "declares 20000x20000 pixels",
        ),
        (
            {
                "depth": ((8000, 8000), "<f8"),
                "normal": ((8000, 8000, 3), "<f8"),
                "color": ((8000, 8000, 3), "<f8"),
                "uv": ((8000, 8000, 2), "<f8"),
                "t_end": ((8000, 8000), "<f8"),
                "x": ((8000, 8000, 2), "<f8"),
            },
            "MiB in all",
        ),
        ({"depth": ((4, 4), "|O"), "normal": ((4, 4, 3), "<f4")}, "pickled"),
    ],
)
def test_npz_bombs_are_refused_from_their_headers(tmp_path, capsys, arrays, words):
    import resource

    bomb = tmp_path / "bomb.npz"
    _npz_declaring(bomb, arrays)
    assert bomb.stat().st_size < 100_000
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    refused(capsys, "compare", bomb, bomb, words=words)
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 200, f"peak memory grew {grown_mb:.0f} MB while refusing a bomb"


def _nested(depth: int) -> str:
    """JSON text nested `depth` lists deep (json.dumps itself cannot write it)."""
    return "[" * depth + "1" + "]" * depth


def test_deeply_nested_json_is_bad_input_not_a_crash(tmp_path, capsys):
    deep = '{"results": ' + _nested(100_000) + "}"
    (tmp_path / "from").mkdir()
    (tmp_path / "from" / "results.json").write_text(deep)
    refused(
        capsys,
        "report",
        SPHERE,
        "--from",
        tmp_path / "from",
        "--out",
        tmp_path / "rep",
        words="nested too deeply",
    )
    (tmp_path / "old.json").write_text(deep)
    refused(
        capsys,
        "bench",
        SPHERE,
        "--baseline",
        tmp_path / "old.json",
        "--size",
        "8x6",
        words="nested too deeply",
    )
    # a frame whose meta nests too deeply
    fr = tmp_path / "f.npz"
    assert cli_main(["rays", str(SPHERE), "--size", "8x6", "--out", str(tmp_path / "r.npz")]) == 0
    capsys.readouterr()
    np.savez(
        fr,
        depth=np.full((6, 8), np.inf, np.float32),
        hit=np.zeros((6, 8), bool),
        normal=np.zeros((6, 8, 3), np.float32),
        meta=np.array(_nested(100_000)),
    )
    refused(capsys, "compare", fr, fr, words="nested too deeply")


# -- memory estimated before the allocation (item 7) -----------------------------------------------


@pytest.mark.parametrize(
    "argv,words",
    [
        (
            ["reference", SPHERE, "--size", "8192x8192", "--out", "{d}/r.npz"],
            "a 8192x8192 certified reference needs about 68.75 GiB",
        ),
        (
            ["render", SPHERE, "--size", "8192x8192", "--out", "{d}/r.npz"],
            "a 8192x8192 frame needs about 13.75 GiB",
        ),
        (
            ["render", "{d}/mesh.toml", "--size", "8x6", "--method", "grid", "--out", "{d}/r.npz"],
            "the mesh's 512x512x512 float64 signed-distance grid needs about 1.00 GiB",
        ),
        (
            ["render", "{d}/particle.toml", "--size", "8x6", "--out", "{d}/r.npz"],
            "particle.toml: texture.res: a 256x203x163 particle-texture channel grid needs about 1.01 GiB",
        ),
    ],
)
def test_what_will_not_fit_is_refused_with_the_numbers(tmp_path, capsys, monkeypatch, argv, words):
    """Before: `reference --size 8192x8192` reached 12.7 GB and MemoryError (about 60 GB needed),
    a mesh's sdf_res 512 std::bad_alloc under 12 GB; a particle texture's res 256 channels take
    1.1 GB while they are built.  With 1 GiB available (as the estimate reads
    it) each is refused before anything is allocated, with what it needs and what there is."""
    from sdfbench.scene import sampling

    monkeypatch.setattr(sampling, "available_bytes", lambda: 1 << 30)
    scene = (
        (ROOT / "scenes" / "icosahedron.toml").read_text().replace("sdf_res = 96", "sdf_res = 512")
    )
    (tmp_path / "mesh.toml").write_text(
        scene.replace('file = "meshes/', f'file = "{ROOT}/scenes/meshes/')
    )
    particle = (
        (ROOT / "scenes" / "textured-particle.toml").read_text().replace("res = 128", "res = 256")
    )
    (tmp_path / "particle.toml").write_text(
        particle.replace('image = "textures/', f'image = "{ROOT}/scenes/textures/')
    )
    line = refused(capsys, *[str(a).replace("{d}", str(tmp_path)) for a in argv], words=words)
    assert "of the 1.00 GiB available" in line
    assert not (tmp_path / "r.npz").exists()


# -- frames that must not be judged ----------------------------------------------------------------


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
    refused(capsys, "compare", bad, frames / "ref.npz", "--json", words=str(bad))
    refused(
        capsys, "compare", frames / "test.npz", bad, "--json", words=str(bad)
    )  # as reference too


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
    refused(capsys, "compare", p, frames / "ref.npz", words=str(p))


def test_compare_a_frame_with_only_a_hit_mask(frames, tmp_path, capsys):
    """docs/design.md, Frame file: a foreign frame with `hit` and no `status` is read with status
    from hit."""
    ok = _ok_arrays(frames / "test.npz")
    p = _npz(tmp_path / "hit.npz", depth=ok["depth"], hit=ok["status"] == 1, normal=ok["normal"])
    rc, out, err = run(capsys, "compare", p, frames / "ref.npz", "--json")
    assert rc == 0, err
    assert json.loads(out)["mask"]["mismatch_fraction"] < 0.05


def test_compare_refuses_frames_of_other_scenes_or_sizes(frames, tmp_path, capsys):
    other = tmp_path / "torus.npz"
    assert cli("render", ROOT / "scenes" / "torus.toml", "--size", "16x12", "--out", other) == 0
    line = refused(capsys, "compare", other, frames / "ref.npz", words="scene_hash")
    assert "torus" in line and "sphere" in line
    small = tmp_path / "small.npz"
    assert cli("render", SPHERE, "--size", "8x6", "--out", small) == 0
    refused(capsys, "compare", small, frames / "ref.npz", words="--size 16x12")


def test_compare_voxel_of_a_foreign_reference(frames, tmp_path, capsys):
    ok = _ok_arrays(frames / "test.npz")
    foreign = _npz(
        tmp_path / "foreign.npz", depth=ok["depth"], status=ok["status"], normal=ok["normal"]
    )
    refused(
        capsys, "compare", frames / "test.npz", foreign, words="--voxel"
    )  # says which flag fixes it
    refused(capsys, "compare", frames / "test.npz", foreign, "--voxel", "abc", words="--voxel")
    refused(capsys, "compare", frames / "test.npz", foreign, "--voxel", "-1", words="--voxel")
    rc, out, _ = run(capsys, "compare", frames / "test.npz", foreign, "--voxel", "0.01", "--json")
    assert rc == 0
    assert json.loads(out)["reference_error"]["p99"] is None  # unknown, never read as 0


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


# -- results files read back -----------------------------------------------------------------------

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
    refused(capsys, "bench", SPHERE, "--baseline", p, words=str(p))


@pytest.mark.parametrize("case", list(RESULTS_CASES))
def test_bad_report_from_folders(tmp_path, capsys, case):
    src = tmp_path / "from"
    src.mkdir()
    data = RESULTS_CASES[case]
    (src / "results.json").write_bytes(data if isinstance(data, bytes) else data.encode())
    refused(capsys, "report", SPHERE, "--from", src, "--out", tmp_path / "r", words="results.json")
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
    refused(capsys, "report", SPHERE, "--from", src, "--out", tmp_path / "r", words=name)
    assert not (tmp_path / "r").exists()


# -- meshes ----------------------------------------------------------------------------------------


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
    refused(
        capsys,
        "render",
        inverted,
        "--method",
        "grid",
        "--res",
        "16",
        "--out",
        tmp_path / "o.npz",
        words="wound inward",
    )
    opened = _mesh_scene(tmp_path, lambda v, f: (v, f[:-4]))
    rc, _, err = run(
        capsys, "render", opened, "--method", "grid", "--res", "16", "--out", tmp_path / "o.npz"
    )
    assert rc == 0 and "warning" in err and "open" in err, err
    (tmp_path / "m.obj").write_bytes(bytes(range(256)) * 8)
    refused(capsys, "render", opened, "--out", tmp_path / "o.npz", words="m.obj")


# -- a loop of links where a file is read ----------------------------------------------------------
def test_a_loop_of_links_is_bad_input_wherever_a_file_is_read(tmp_path, capsys):
    """Before: a loop as a mesh or texture file ended in `internal error: RuntimeError: Symlink
    loop from ...` (pathlib's resolve), and so did a loop above a folder output.  Each is one line
    with the system's words, exit 2."""
    loop = {}
    for name in ("m.obj", "t.png", "s.toml", "b.json", "f.npz", "dir"):
        loop[name] = tmp_path / f"loop-{name}"
        loop[name].symlink_to(loop[name])
    light = '[[light]]\ntype = "directional"\nto_light = [0, 1, 0]\n'
    mesh = _scene_with(tmp_path, extra_shape=f'type = "mesh"\nfile = "{loop["m.obj"]}"')
    mesh = mesh.rename(tmp_path / "mesh.toml")
    texture = _scene_with(
        tmp_path,
        texture=f'{light}[texture]\ntype = "planar"\naxis = "y"\nimage = "{loop["t.png"]}"\n',
    )
    o = tmp_path / "o.npz"
    for argv in (
        ["render", mesh, "--method", "grid", "--out", o],
        ["render", texture, "--out", o],
        ["render", loop["s.toml"], "--out", o],
        ["bench", SPHERE, "--sweep", loop["s.toml"], "--size", "8x6"],
        ["bench", SPHERE, "--baseline", loop["b.json"], "--size", "8x6"],
        ["compare", loop["f.npz"], loop["f.npz"]],
        ["report", SPHERE, "--from", loop["dir"], "--out", tmp_path / "r"],
        ["bench", SPHERE, "--size", "8x6", "--out", loop["dir"] / "b"],
        ["render", SPHERE, "--size", "8x6", "--out", o, "--png", loop["dir"] / "png"],
        ["report", SPHERE, "--out", loop["dir"] / "r"],
    ):
        line = refused(capsys, *argv)
        assert "symbolic links" in line or "a symbolic link" in line or "not a folder" in line, line
    assert not o.exists()


# -- a reference whose error bounds are damaged -----------------------------------------------------
def _damaged(ref: dict, value: float, truth_class: int, where: str) -> dict:
    from sdfbench.frame import CERTIFIED

    truth, bound = ref["truth"].copy(), ref["depth_error_bound"].copy()
    certified = truth == CERTIFIED
    truth[certified] = truth_class
    pick = certified if where == "every" else np.zeros_like(certified)
    if where == "one":
        pick[tuple(np.argwhere(certified)[0])] = True
    bound[pick] = value
    return dict(ref, truth=truth, depth_error_bound=bound)


@pytest.mark.parametrize("where", ["every", "one"])
@pytest.mark.parametrize("truth_class", [1, 4], ids=["certified", "exact"])
@pytest.mark.parametrize(
    "value", [np.nan, np.inf, -np.inf, -1e-3], ids=["nan", "inf", "-inf", "negative"]
)
def test_compare_refuses_a_reference_whose_bounds_are_damaged(
    frames, tmp_path, capsys, value, truth_class, where
):
    """Before: NaN bounds on every certified pixel gave exit 0 and "-" for every depth metric (the
    pixels left out as uncertified), and the test helper said "no pixel is HIT in both frames"
    though both had hundreds.  Where `truth` says certified or exact the bound must be a finite
    number >= 0: anything else is a damaged reference, refused naming the key."""
    with np.load(frames / "ref.npz", allow_pickle=False) as z:
        ref = dict(z)
    bad = _npz(tmp_path / "bad.npz", **_damaged(ref, value, truth_class, where))
    line = refused(capsys, "compare", frames / "test.npz", bad, words=f"{bad}: depth_error_bound")
    assert "damaged" in line


def test_compare_refuses_a_truth_class_that_does_not_exist(frames, tmp_path, capsys):
    with np.load(frames / "ref.npz", allow_pickle=False) as z:
        ref = dict(z)
    bad = _npz(
        tmp_path / "bad.npz",
        **dict(ref, truth=np.where(ref["truth"] == 1, 7, ref["truth"]).astype(np.uint8)),
    )
    refused(capsys, "compare", frames / "test.npz", bad, words=f"{bad}: truth")


def test_the_test_helper_names_a_damaged_bound(frames):
    from sdfbench.compare.testing import assert_frame_close
    from sdfbench.frame import CERTIFIED, Frame

    test, ref = Frame.load(frames / "test.npz"), Frame.load(frames / "ref.npz")
    ref.extra["depth_error_bound"] = np.where(ref.extra["truth"] == CERTIFIED, np.nan, 0).astype(
        np.float32
    )
    with pytest.raises(AssertionError, match="depth_error_bound.*damaged") as e:
        assert_frame_close(test, ref, {"depth.p99": 0.1})
    assert "no pixel is HIT" not in str(e.value)
