"""Nothing unbounded (docs/bad-input.md): every input is a regular file of bounded size, checked
before it is read; an npz's arrays are checked from their headers before any is inflated; JSON
nesting is bounded.  Each family with cases beyond the reported ones: devices, FIFOs, procfs
files, folders, decompression bombs, nesting."""

from __future__ import annotations

import io
import os
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

from sdfbench.cli.main import main as cli_main

SPHERE = ROOT / "scenes" / "sphere.toml"


def _bad(capsys, *argv, words=""):
    rc = cli_main([str(a) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, (argv, rc, err)
    assert len(err) == 1 and err[0].startswith("sdfbench: error: ") and words in err[0], err
    return err[0]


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
        _bad(capsys, "render", path, "--out", out, words=words)
        _bad(capsys, "bench", SPHERE, "--sweep", path, "--size", "8x6", words=words)
        _bad(capsys, "bench", SPHERE, "--baseline", path, "--size", "8x6", words=words)
        _bad(capsys, "compare", path, path, words=words)
    # procfs: a regular file that says size 0; read as TOML it is bad input, never a hang
    _bad(capsys, "render", "/proc/self/status", "--out", out, words="/proc/self/status")
    _bad(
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
        _bad(capsys, "render", sc, "--out", tmp_path / "o.npz", words=words)
        sc = _scene_with(tmp_path, extra_shape=f'type = "mesh"\nfile = "{path}"')
        line = _bad(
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
    line = _bad(capsys, "render", sc, "--out", tmp_path / "o.npz")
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
    _bad(capsys, "compare", bomb, bomb, words=words)
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 200, f"peak memory grew {grown_mb:.0f} MB while refusing a bomb"


def _nested(depth: int) -> str:
    """JSON text nested `depth` lists deep (json.dumps itself cannot write it)."""
    return "[" * depth + "1" + "]" * depth


def test_deeply_nested_json_is_bad_input_not_a_crash(tmp_path, capsys):
    deep = '{"results": ' + _nested(100_000) + "}"
    (tmp_path / "from").mkdir()
    (tmp_path / "from" / "results.json").write_text(deep)
    _bad(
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
    _bad(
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
    _bad(capsys, "compare", fr, fr, words="nested too deeply")


@pytest.mark.parametrize(
    "argv",
    [
        ["bench", SPHERE, "--size", "8x6", "--out", "{t}/b"],
        ["report", SPHERE, "--out", "{t}/r"],
        ["table", SPHERE, "--size", "8x6", "--plot", "{t}/p.png"],
        ["render", SPHERE, "--out", "{t}/f.npz"],
        ["grid", SPHERE, "--res", "16", "--out", "{t}/g.npz"],
    ],
)
def test_a_bad_device_is_refused_before_any_work(tmp_path, monkeypatch, capsys, argv):
    """Before: SDFBENCH_DEVICE=garbage failed after work had started (a cache entry written, an
    empty parent folder left), `table --device nonexistent` printed a progress line first."""
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("SDFBENCH_DEVICE", "garbage")
    (tmp_path / "t").mkdir()
    args = [str(a).format(t=tmp_path / "t") for a in argv]
    rc = cli_main(args)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "no OpenCL device matches 'garbage'" in err[0], err
    assert not list((tmp_path / "t").iterdir()) and not (tmp_path / "cache").exists()


# -- over-long paths (item 16): refused by the flag before any work, never an OSError ----------
LONG = "n" * 256  # one component over NAME_MAX
NEAR = "n" * 240  # a legal name whose temp (.<name>.sdfbench-<token>.tmpdir) would not be


@pytest.mark.parametrize(
    "argv,flag",
    [
        (["render", SPHERE, "--size", "8x6", "--out", "{d}/" + LONG + ".npz"], "--out"),
        (["render", SPHERE, "--size", "8x6", "--out", "{d}/" + NEAR], "--out"),
        (
            ["render", SPHERE, "--size", "8x6", "--out", "{d}/o.npz", "--png", "{d}/" + LONG],
            "--png",
        ),
        (
            [
                "render",
                SPHERE,
                "--size",
                "8x6",
                "--out",
                "{d}/" + "/".join(["d" * 200] * 21) + "/o.npz",
            ],
            "--out",
        ),
        (
            [
                "table",
                ROOT / "scenes" / "blobs.toml",
                "--res",
                "16",
                "--iters",
                "5",
                "--plot",
                "{d}/" + LONG + ".png",
            ],
            "--plot",
        ),
        (["report", SPHERE, "--from", "{d}/" + LONG, "--out", "{d}/r"], "--from"),
        (
            [
                "report",
                SPHERE,
                "--from",
                ROOT / "tests" / "data" / "report",
                "--out",
                "{d}/" + NEAR,
            ],
            "--out",
        ),
        (["bench", SPHERE, "--quick", "--out", "{d}/" + LONG], "--out"),
    ],
)
def test_over_long_paths_are_refused_by_their_flag(tmp_path, capsys, argv, flag):
    """Before: each ended `internal error: OSError` (exit 1), some after all the work."""
    line = _bad(capsys, *[str(a).replace("{d}", str(tmp_path)) for a in argv], words=flag)
    assert "bytes" in line and "OSError" not in line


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
    scene.write_text(SPHERE.read_text().replace('name = "sphere"', f'name = "{name}"'))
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


# -- memory estimated before the allocation (item 7) ------------------------------------------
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
    line = _bad(capsys, *[str(a).replace("{d}", str(tmp_path)) for a in argv], words=words)
    assert "of the 1.00 GiB available" in line
    assert not (tmp_path / "r.npz").exists()
