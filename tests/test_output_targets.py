"""Output targets (docs/design.md, "Files, places and user text"): a file target that is a symlink,
a device, a FIFO or a directory is refused with exit 2 before any work, and left as it was;
written files get the user's umask."""

import os
import stat

import pytest
from conftest import ROOT

import sdfbench.cli.commands
from sdfbench import fileio
from sdfbench.cli.main import main
from sdfbench.errors import InputError

SPHERE = str(ROOT / "scenes" / "sphere.toml")

# every command that writes one file, with the flag that names it
FILE_OUTPUTS = [
    (["render", SPHERE, "--out"], "--out"),
    (["rays", SPHERE, "--out"], "--out"),
    (["reference", SPHERE, "--out"], "--out"),
    (["grid", SPHERE, "--res", "32", "--out"], "--out"),
    (["table", SPHERE, "--res", "32", "--iters", "5", "--size", "8x8", "--plot"], "--plot"),
]


def _targets(tmp_path):
    """name -> (path, a function telling whether the target is still as it was)."""
    victim = tmp_path / "victim.txt"
    victim.write_text("the user's file")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    link = tmp_path / "link.npz"
    link.symlink_to(victim)
    dangling = tmp_path / "dangling.npz"
    dangling.symlink_to(tmp_path / "nowhere" / "x.npz")
    folder = tmp_path / "folder.npz"
    folder.mkdir()
    (folder / "keep").write_text("k")
    out = {
        "fifo": (fifo, lambda: stat.S_ISFIFO(os.lstat(fifo).st_mode)),
        "symlink to a file": (
            link,
            lambda: link.is_symlink() and victim.read_text() == "the user's file",
        ),
        "dangling symlink": (
            dangling,
            lambda: dangling.is_symlink() and not (tmp_path / "nowhere").exists(),
        ),
        "directory": (folder, lambda: (folder / "keep").read_text() == "k"),
        "under a regular file": (victim / "x.npz", lambda: victim.read_text() == "the user's file"),
        "empty": ("", lambda: True),
        "dot": (".", lambda: True),
        "trailing slash": (str(tmp_path / "new") + "/", lambda: not (tmp_path / "new").exists()),
    }
    try:  # a character device like /dev/null (as root; elsewhere mknod is refused and it is skipped)
        dev = tmp_path / "null"
        os.mknod(dev, stat.S_IFCHR | 0o666, os.makedev(1, 3))
        out["character device"] = (dev, lambda: stat.S_ISCHR(os.lstat(dev).st_mode))
    except PermissionError:
        pass
    return out


@pytest.mark.parametrize("argv,flag", FILE_OUTPUTS, ids=[a[0] for a, _ in FILE_OUTPUTS])
def test_bad_file_targets_are_refused_before_work(tmp_path, monkeypatch, capsys, argv, flag):
    def no_work(*a, **k):
        raise AssertionError("the scene was loaded: the output was not checked first")

    monkeypatch.setattr(sdfbench.cli.commands, "load_scene", no_work)
    monkeypatch.chdir(tmp_path)
    for kind, (target, intact) in _targets(tmp_path).items():
        assert main(argv + [str(target)]) == 2, kind
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"sdfbench: error: {flag}: "), (kind, err)
        assert intact(), f"{kind}: the target was changed"
    assert not list(tmp_path.rglob("*.tmp")), "a temp file was left behind"
    for kind in ("fifo", "dangling.npz", "null"):
        p = tmp_path / kind
        if p.exists() or p.is_symlink():
            p.unlink()


def test_atomic_writes_refuse_special_targets_too(tmp_path):
    """The writers check again at the rename, so no caller can bypass the command line's check."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "elsewhere")
    for target in (fifo, link, tmp_path):
        with pytest.raises(InputError):
            fileio.write_bytes(target, b"x")
    assert (
        stat.S_ISFIFO(os.lstat(fifo).st_mode)
        and link.is_symlink()
        and not (tmp_path / "elsewhere").exists()
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo", "link"]


@pytest.mark.parametrize("umask,mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_written_files_follow_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        fileio.write_bytes(tmp_path / "a.bin", b"x")
        fileio.write_npz(tmp_path / "b.npz", {"a": [1]})
    finally:
        os.umask(old)
    for name in ("a.bin", "b.npz"):
        assert stat.S_IMODE(os.stat(tmp_path / name).st_mode) == mode, name


def test_regular_file_is_replaced(tmp_path):
    out = tmp_path / "rays.npz"
    out.write_text("old")
    assert main(["rays", SPHERE, "--size", "4x3", "--out", str(out)]) == 0
    assert out.read_bytes()[:2] == b"PK"
