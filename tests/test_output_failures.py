"""Outputs when the system fails under them (docs/design.md, Exit status; "Files, places and
user text"): a full disk is one line naming the output and the system's words, exit 1, the old
output as it was and nothing left beside it; a target that cannot be replaced (a read-only file
system, an immutable file or folder) is found before the work, exit 2; a multi-file update (a
golden reference and its manifest) replaces both or neither; what cannot be removed keeps its
owner record for the next run.  The mounts need root: without it those tests skip, as does
`chattr` where the file system keeps no attributes."""

from __future__ import annotations

import errno
import json
import os
import subprocess
from pathlib import Path

import pytest
from cmdline import SPHERE, cli, refused, run
from conftest import ROOT

import sdfbench.cli.commands
from sdfbench import fileio, paths

FROM = ROOT / "tests" / "data" / "report"
TINY = (
    'name = "tiny"\n[camera]\neye = [0.0, 0.0, -3.0]\ntarget = [0.0, 0.0, 0.0]\nsize = [8, 6]\n'
    '[shape]\ntype = "sphere"\nradius = 1.0\n'
)


def outputs(o) -> dict:
    """Every command that writes, its output in the folder `o`; the last argument names it."""
    return {
        "render --out": ["render", SPHERE, "--size", "8x6", "--out", f"{o}/f.npz"],
        "render --png": [
            "render",
            SPHERE,
            "--size",
            "8x6",
            "--out",
            f"{o}.f.npz",
            "--png",
            f"{o}/png",
        ],
        "rays": ["rays", SPHERE, "--size", "8x6", "--out", f"{o}/r.npz"],
        "grid": ["grid", SPHERE, "--res", "16", "--out", f"{o}/g.npz"],
        "reference": ["reference", SPHERE, "--size", "8x6", "--res", "16", "--out", f"{o}/ref.npz"],
        "table --plot": [
            "table",
            SPHERE,
            "--res",
            "16",
            "--iters",
            "5",
            "--size",
            "8x6",
            "--repeats",
            "1",
            "--plot",
            f"{o}/t.png",
        ],
        "bench --out": [
            "bench",
            SPHERE,
            "--sweep",
            ROOT / "tests" / "data" / "small-sweep.toml",
            "--size",
            "8x6",
            "--repeats",
            "1",
            "--out",
            f"{o}/b",
        ],
        "report": ["report", SPHERE, "--from", FROM, "--width", "16", "--out", f"{o}/rep"],
    }


COMMANDS = list(outputs("."))


def _dead_pid() -> int:
    p = subprocess.run(["sh", "-c", "echo $$"], capture_output=True, text=True)
    return int(p.stdout)


def _snapshot(d: Path) -> dict:
    return {
        str(p.relative_to(d)): p.read_bytes() if p.is_file() and not p.is_symlink() else None
        for p in sorted(d.rglob("*"))
    }


def _mount(where: Path, options: str) -> None:
    if os.geteuid() != 0:
        pytest.skip("mounting a small file system needs root")
    where.mkdir(parents=True, exist_ok=True)
    p = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)], capture_output=True
    )
    if p.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {p.stderr.decode().strip()}")


def _umount(where: Path) -> None:
    subprocess.run(["umount", str(where)], capture_output=True)


def _chattr(flag: str, path) -> None:
    subprocess.run(["chattr", flag, str(path)], capture_output=True, check=True)


def _immutable_or_skip(path: Path) -> None:
    if os.geteuid() != 0:
        pytest.skip("chattr +i needs root")
    try:
        p = subprocess.run(["chattr", "+i", str(path)], capture_output=True)
    except FileNotFoundError:
        pytest.skip("chattr is not installed")
    if p.returncode:
        pytest.skip(f"chattr +i is not supported here: {p.stderr.decode().strip()}")


@pytest.fixture(scope="module")
def disk(tmp_path_factory):
    """A 4 MiB file system that the tests fill (`_fill`) and empty again."""
    d = tmp_path_factory.mktemp("disk") / "full"
    _mount(d, "size=4m")
    yield d
    _umount(d)


def _fill(disk: Path) -> Path:
    filler = disk / "filler"
    subprocess.run(["dd", "if=/dev/zero", f"of={filler}", "bs=4k"], capture_output=True)
    return filler


# -- a full disk ------------------------------------------------------------------------------------
@pytest.mark.parametrize("cmd", COMMANDS)
def test_a_full_disk_is_one_line_and_keeps_the_old_output(disk, tmp_path, monkeypatch, capsys, cmd):
    """Before: `internal error: OSError: [Errno 28] No space left on device` (exit 1), and a 0-byte
    owner record left beside the output that no later run removed.  Now: `system error: <the
    output>: No space left on device`, exit 1, and the disk holds what it held."""
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    o = disk / cmd.replace(" ", "")
    o.mkdir()
    argv = outputs(o)[cmd]
    assert cli(*argv) == 0  # the old output, while there is room
    capsys.readouterr()
    filler = _fill(disk)
    try:
        before = _snapshot(disk)
        rc, _, err = run(capsys, *argv)
        lines = err.strip().splitlines()
        assert rc == 1, err
        assert lines[-1].startswith(f"sdfbench: system error: {o}") and lines[-1].endswith(
            "No space left on device"
        ), lines
        assert not [line for line in lines if "error" in line][:-1] and "Traceback" not in err
        assert _snapshot(disk) == before, "the old output changed, or something was left"
    finally:
        filler.unlink()


def test_a_cache_on_a_full_disk_is_skipped_and_leaves_nothing(disk, tmp_path, monkeypatch, capsys):
    """Before: one cold report with its cache on a full disk left 41 empty owner records."""
    cache = disk / "cache"
    monkeypatch.setenv("SDFBENCH_CACHE", str(cache))
    filler = _fill(disk)
    try:
        before = _snapshot(disk)
        rc, _, err = run(capsys, *outputs(tmp_path)["report"])
        assert rc == 0, err
        assert err.count("warning: cannot write the cache") == 1, err
        assert _snapshot(disk) == before
    finally:
        filler.unlink()


def _golden(capsys, scene: Path):
    """`sdfbench golden SCENE` as on an installed package: into the cache's references."""
    return run(capsys, "golden", scene)


@pytest.fixture
def installed(monkeypatch):
    """The package as installed (no checkout): `golden` writes into the cache."""
    monkeypatch.setattr(paths, "checkout_references", lambda: None)


def test_golden_on_a_full_disk_keeps_the_old_pair(disk, installed, monkeypatch, capsys):
    monkeypatch.setenv("SDFBENCH_CACHE", str(disk / "gcache"))
    scene = disk / "tiny.toml"
    scene.write_text(TINY)
    assert _golden(capsys, scene)[0] == 0
    scene.write_text(TINY.replace("radius = 1.0", "radius = 0.9"))  # the scene changed
    filler = _fill(disk)
    try:
        before = _snapshot(disk)
        rc, _, err = _golden(capsys, scene)
        assert rc == 1 and err.strip().splitlines()[-1].endswith("No space left on device"), err
        assert _snapshot(disk) == before
    finally:
        filler.unlink()


# -- targets that cannot be replaced: found before the work -----------------------------------------
def _no_work(monkeypatch):
    def no_work(*a, **k):
        raise AssertionError("the scene was loaded: the output was not checked first")

    monkeypatch.setattr(sdfbench.cli.commands, "load_scene", no_work)


@pytest.mark.parametrize("cmd", COMMANDS)
def test_a_read_only_file_system_is_found_before_the_work(tmp_path, monkeypatch, capsys, cmd):
    """Before: refused in words that were not the system's ("permission denied")."""
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    ro = tmp_path / "ro"
    _mount(ro, "size=1m")
    try:
        assert cli(*outputs(ro)[cmd]) == 0
        capsys.readouterr()
        subprocess.run(["mount", "-o", "remount,ro", str(ro)], check=True)
        _no_work(monkeypatch)
        line = refused(capsys, *outputs(ro)[cmd], words=str(ro))
        assert "Read-only file system" in line, line
    finally:
        _umount(ro)


@pytest.mark.parametrize("what", ["the target", "its folder"])
@pytest.mark.parametrize("cmd", COMMANDS)
def test_an_immutable_target_is_found_before_the_work(tmp_path, monkeypatch, capsys, cmd, what):
    """Before: the work ran, then `internal error: PermissionError` at the rename."""
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    o = tmp_path / "o"
    o.mkdir()
    argv = outputs(o)[cmd]
    assert cli(*argv) == 0
    capsys.readouterr()
    target = Path(argv[-1]) if what == "the target" else o
    _immutable_or_skip(target)
    try:
        _no_work(monkeypatch)
        line = refused(capsys, *argv, words=str(target))
        assert "immutable" in line, line
    finally:
        _chattr("-i", target)


# -- a multi-file update: the golden reference and its manifest -------------------------------------
@pytest.fixture
def golden_pair(tmp_path, installed, monkeypatch, capsys):
    """A golden reference and its manifest built into the cache, the scene then changed: (scene,
    references folder, their bytes)."""
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    scene = tmp_path / "tiny.toml"
    scene.write_text(TINY)
    assert _golden(capsys, scene)[0] == 0
    scene.write_text(TINY.replace("radius = 1.0", "radius = 0.9"))
    folder = paths.golden_dir()
    return scene, folder, _snapshot(folder)


@pytest.mark.parametrize("immutable", ["manifest.json", "tiny.npz"])
def test_golden_refuses_before_building_where_a_part_cannot_be_replaced(
    golden_pair, monkeypatch, capsys, immutable
):
    """Before: with the manifest immutable, `golden SCENE` replaced the reference file, then
    failed on the manifest (exit 1): the old golden was gone and the new one not recorded."""
    from sdfbench.truth import golden

    scene, folder, before = golden_pair
    _immutable_or_skip(folder / immutable)
    monkeypatch.setattr(golden, "reference_frame", lambda *a, **k: pytest.fail("it was built"))
    try:
        line = refused(capsys, "golden", scene, words=str(folder / immutable))
        assert "immutable" in line
        assert _snapshot(folder) == before
    finally:
        _chattr("-i", folder / immutable)


def test_golden_whose_second_rename_fails_puts_the_first_back(golden_pair, monkeypatch, capsys):
    """The manifest's rename fails after the reference file's (no root needed): the old pair is
    back as it was, and no temp is left."""
    scene, folder, before = golden_pair
    real = os.replace

    def failing(src, dst, *a, **k):
        if Path(dst).name == "manifest.json" and ".sdfbench-" in Path(src).name:
            raise OSError(errno.EIO, os.strerror(errno.EIO), str(dst))
        return real(src, dst, *a, **k)

    monkeypatch.setattr(os, "replace", failing)
    rc, _, err = run(capsys, "golden", scene)
    assert rc == 1 and err.strip().splitlines()[-1].endswith(os.strerror(errno.EIO)), err
    assert _snapshot(folder) == before


def test_atomic_files_replace_all_or_none(tmp_path, monkeypatch):
    """Both files replaced, or (the second rename failing) neither: the first is put back."""
    a, b = tmp_path / "a.txt", tmp_path / "sub" / "b.txt"
    a.write_text("old a")
    with fileio.atomic_files(a, b) as (ta, tb):
        ta.write_text("new a")
        tb.write_text("new b")
    assert (a.read_text(), b.read_text()) == ("new a", "new b")
    real = os.replace

    def failing(src, dst):
        if Path(dst) == b:
            raise OSError(errno.EIO, os.strerror(errno.EIO), str(dst))
        return real(src, dst)

    monkeypatch.setattr(os, "replace", failing)
    with pytest.raises(OSError):
        with fileio.atomic_files(a, b) as (ta, tb):
            ta.write_text("newer a")
            tb.write_text("newer b")
    assert (a.read_text(), b.read_text()) == ("new a", "new b")
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a.txt", "b.txt", "sub"]


# -- what cannot be removed keeps its record; errors name the output ---------------------------------
@pytest.mark.parametrize("cmd", ["render --png", "bench --out", "report"])
def test_an_old_set_that_cannot_be_removed_keeps_its_owner_record(
    tmp_path, monkeypatch, capsys, cmd
):
    """Before: a report whose old set held an immutable file exited 0 and left the old set in
    `.rep.sdfbench-TOKEN.tmpdir` without an owner record, so that no later run removed it.  Now it
    says so in one warning, keeps the record, and the next run removes the old set."""
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    o = tmp_path / "o"
    o.mkdir()
    argv = outputs(o)[cmd]
    out = Path(argv[-1])
    assert cli(*argv) == 0
    (out / "NOTES.txt").write_text("mine")
    _immutable_or_skip(out / "NOTES.txt")
    try:
        rc, _, err = run(capsys, *argv)
        assert rc == 0 and (out / "NOTES.txt").read_text() == "mine", err
        warnings = [line for line in err.splitlines() if "warning" in line]
        assert len(warnings) == 1 and "NOTES.txt" in warnings[0], err
        left = sorted(p.name.rsplit(".", 1)[1] for p in o.glob(f".{out.name}.sdfbench-*"))
        assert left == ["owner", "tmpdir"], left
    finally:
        for p in o.rglob("NOTES.txt"):
            _chattr("-i", p)
    # the run that left it has ended (it ran in this process: its record is made to say so)
    (record,) = o.glob(f".{out.name}.sdfbench-*.owner")
    record.write_text(json.dumps({**json.loads(record.read_text()), "pid": _dead_pid()}))
    assert cli(*argv) == 0
    assert not list(o.glob(f".{out.name}.sdfbench-*"))
    capsys.readouterr()


def test_an_empty_owner_record_left_over_is_removed(tmp_path):
    """A record left empty (the disk was full as it was written, or a kill came between) names no
    process: the next writer of its output removes it, once it is old enough not to be a record
    being written now."""
    out = tmp_path / "r.npz"
    old = tmp_path / ".r.npz.sdfbench-0123456789abcdef.owner"
    new = tmp_path / ".r.npz.sdfbench-fedcba9876543210.owner"
    for p in (old, new):
        p.write_bytes(b"")
    os.utime(old, (0, 0))
    other = tmp_path / ".s.npz.sdfbench-0123456789abcdef.owner"  # another output's: not r's
    other.write_bytes(b"")
    os.utime(other, (0, 0))
    fileio.write_bytes(out, b"x")
    assert not old.exists() and new.exists() and other.exists()


def test_a_failed_owner_record_is_not_left(tmp_path, monkeypatch):
    """The record is written in full or removed (a full disk meets it at the write)."""
    real = os.fdopen

    class Full:
        def __init__(self, fd, mode):
            self.fh = real(fd, mode)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()

        def write(self, data):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fdopen", Full)
    with pytest.raises(OSError) as e:
        fileio.write_bytes(tmp_path / "sub" / "r.npz", b"x")
    assert e.value.filename == str(tmp_path / "sub" / "r.npz")
    assert list(tmp_path.iterdir()) == [], "a record or the folder made for the output was left"


def test_an_os_error_names_the_output_not_its_temp(tmp_path):
    """Inside a folder output, an OSError that names a file in the temp folder names that file in
    the output; one that names no file names the output; one about another file is left as it is."""
    out = tmp_path / "rep"
    with pytest.raises(OSError) as e:
        with fileio.atomic_folder(out) as tmp:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp / "img" / "a.png"))
    assert e.value.filename == str(out / "img" / "a.png") and e.value.errno == errno.ENOSPC
    with pytest.raises(OSError) as e:
        with fileio.atomic_folder(out):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert e.value.filename == str(out)
    with pytest.raises(OSError) as e:
        with fileio.atomic_path(tmp_path / "f.npz"):
            raise OSError(errno.EIO, os.strerror(errno.EIO), "/elsewhere/input.obj")
    assert e.value.filename == "/elsewhere/input.obj"
    assert list(tmp_path.iterdir()) == []
