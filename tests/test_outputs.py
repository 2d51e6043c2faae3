"""Outputs and atomic writes (docs/design.md, "Files, places and user text"): every output path
is checked before the work (a symlink, a device, a FIFO, a directory, an input of the command, a
path too long are refused with exit 2, and left as they were); files are written atomically with
the user's umask; folder outputs are swapped in whole, keep every file sdfbench did not write, and
a kill at any instant leaves the old set or the new one; temps are recognised by a token and an
owner record."""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from cmdline import SPHERE, cli, refused
from conftest import ROOT

import sdfbench.cli.commands
from sdfbench import fileio
from sdfbench.cli.main import main
from sdfbench.errors import InputError

# -- file targets ----------------------------------------------------------------------------------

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


def test_output_paths_checked_before_the_work(tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    refused(capsys, "bench", SPHERE, "--quick", "--out", a_file, words="--out")
    refused(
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
        words="--plot",
    )
    refused(capsys, "render", SPHERE, "--out", tmp_path / "x.npz", "--png", a_file, words="--png")
    assert not (tmp_path / "x.npz").exists()


# -- over-long paths (item 16): refused by the flag before any work, never an OSError --------------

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
    line = refused(capsys, *[str(a).replace("{d}", str(tmp_path)) for a in argv], words=flag)
    assert "bytes" in line and "OSError" not in line


# -- an output is never an input -------------------------------------------------------------------


@pytest.mark.parametrize(
    "cmd",
    [
        ["render", "{s}", "--size", "8x6", "--out", "{s}"],
        ["rays", "{s}", "--size", "8x6", "--out", "{s}"],
        ["grid", "{s}", "--res", "16", "--out", "{s}"],
        ["reference", "{s}", "--size", "8x6", "--out", "{s}"],
        ["table", "{s}", "--res", "16", "--iters", "5", "--size", "8x6", "--plot", "{s}"],
    ],
)
def test_an_output_that_is_an_input_is_refused(tmp_path, cmd, capsys):
    scene = tmp_path / "in.toml"
    scene.write_bytes(Path(SPHERE).read_bytes())
    frame = tmp_path / "f.npz"
    assert cli("rays", scene, "--size", "8x6", "--out", frame) == 0
    before = scene.read_bytes(), frame.read_bytes()
    args = [a.format(s=scene, f=frame) for a in cmd]
    rc = cli(*args)
    err = capsys.readouterr().err
    assert rc == 2 and "is also this command's input" in err, err
    assert (scene.read_bytes(), frame.read_bytes()) == before


# -- folder outputs --------------------------------------------------------------------------------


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
    refused(capsys, *argv, mine, words=str(mine))
    assert sorted(p.name for p in mine.iterdir()) == ["thesis.tex"]
    a_file = tmp_path / "a.txt"
    a_file.write_text("mine")
    refused(capsys, *argv, a_file, words=str(a_file))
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


def test_marked_folder_keeps_the_users_files_and_the_commands_input(tmp_path, capsys):
    rep = tmp_path / "myrep"
    args = [
        "--sweep",
        ROOT / "tests" / "data" / "small-sweep.toml",
        "--size",
        "8x6",
        "--repeats",
        "1",
    ]
    assert cli("bench", SPHERE, *args, "--out", rep) == 0
    (rep / "my_scene.toml").write_bytes(Path(SPHERE).read_bytes())
    (rep / "NOTES.txt").write_text("notes")
    (rep / "sub").mkdir()
    (rep / "sub" / "deep.txt").write_text("deep")
    assert cli("bench", rep / "my_scene.toml", *args, "--out", rep) == 0
    assert (rep / "NOTES.txt").read_text() == "notes" and (
        rep / "sub" / "deep.txt"
    ).read_text() == "deep"
    assert (rep / "my_scene.toml").read_bytes() == Path(SPHERE).read_bytes()
    assert (rep / "results.json").is_file()
    listed = set(json.loads((rep / fileio.MARKER).read_text())["written"])
    assert "results.json" in listed and not {"NOTES.txt", "my_scene.toml", "sub/deep.txt"} & listed
    # a --png folder: other images kept (keep=True), the user's file too, never listed as ours
    png = tmp_path / "png"
    assert cli("render", SPHERE, "--size", "8x6", "--out", tmp_path / "a.npz", "--png", png) == 0
    (png / "mine.txt").write_text("mine")
    assert (
        cli(
            "render",
            SPHERE,
            "--size",
            "8x6",
            "--method",
            "linear",
            "--out",
            tmp_path / "b.npz",
            "--png",
            png,
        )
        == 0
    )
    assert (png / "mine.txt").read_text() == "mine" and (png / "sphere.sphere.depth.png").is_file()
    assert "mine.txt" not in json.loads((png / fileio.MARKER).read_text())["written"]
    capsys.readouterr()


def test_working_folder_as_output_is_refused_with_the_reason(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli("render", SPHERE, "--size", "8x6", "--out", "a.npz", "--png", ".") == 2
    assert "working folder" in capsys.readouterr().err


# -- temps: token and owner record -----------------------------------------------------------------


def _dead_pid() -> int:
    p = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    return int(p.stdout)


@pytest.mark.parametrize("kind", [".tmp", ".tmpdir"])
def test_lookalike_temps_of_other_outputs_are_never_removed(tmp_path, kind):
    """r's writer cleans only r's own stale temps: r.9's live temp (the reported case), a user's
    file in the old pid-in-the-name pattern with a dead pid, another target's record, a forged
    record (wrong token), and a record of a live process all survive."""
    dead = _dead_pid()
    keep = [
        tmp_path / f".r.9.{dead}.abc{kind}",  # the old naming, r.9's, with a dead pid
        tmp_path / f".r.{dead}.mine{kind}",
    ]  # a user's file that parses as r's old temp
    for p in keep:
        p.mkdir() if kind == ".tmpdir" else p.write_text("x")
    # r.9's live temp, made by this (alive) process through the real code
    with fileio._owned_temp(tmp_path / "r.9", kind) as live:
        live.mkdir() if kind == ".tmpdir" else live.write_text("live")
        forged = tmp_path / ".r.sdfbench-0123456789abcdef.owner"
        forged.write_text(
            json.dumps(
                {"tool": "sdfbench", "token": "fedcba9876543210", "target": "r", "pid": dead}
            )
        )
        (tmp_path / f".r.sdfbench-0123456789abcdef{kind}").write_text("forged")
        # a genuine stale temp of r: its owner is dead
        stale = tmp_path / f".r.sdfbench-aaaaaaaaaaaaaaaa{kind}"
        stale.mkdir() if kind == ".tmpdir" else stale.write_text("stale")
        (tmp_path / ".r.sdfbench-aaaaaaaaaaaaaaaa.owner").write_text(
            json.dumps(
                {
                    "tool": "sdfbench",
                    "token": "aaaaaaaaaaaaaaaa",
                    "target": "r",
                    "kind": kind,
                    "pid": dead,
                }
            )
        )
        # a reused pid: this process's pid, another start time
        reused = tmp_path / f".r.sdfbench-bbbbbbbbbbbbbbbb{kind}"
        reused.write_text("reused")
        (tmp_path / ".r.sdfbench-bbbbbbbbbbbbbbbb.owner").write_text(
            json.dumps(
                {
                    "tool": "sdfbench",
                    "token": "bbbbbbbbbbbbbbbb",
                    "target": "r",
                    "pid": os.getpid(),
                    "start": "1",
                }
            )
        )
        fileio.remove_stale_temps(tmp_path / "r")
        assert live.exists(), "a live writer's temp of another output was removed"
        for p in keep:
            assert p.exists(), f"{p.name} is not sdfbench's temp of r"
        assert (tmp_path / f".r.sdfbench-0123456789abcdef{kind}").exists(), (
            "a record whose token differs is not r's"
        )
        assert not stale.exists() and not reused.exists(), "r's own stale temps stay"
        assert not (tmp_path / ".r.sdfbench-aaaaaaaaaaaaaaaa.owner").exists()


def test_concurrent_outputs_with_prefix_names_keep_each_others_sets(tmp_path):
    """report --out out/r.9 while report --out out/r runs: the two swaps leave both sets whole."""
    out = tmp_path / "out"
    for name in ("r.9", "r", "r.9"):
        with fileio.atomic_folder(out / name) as t:
            (t / "index.html").write_text(name)
            # the other output's swap runs in the middle of this one's build
            other = "r" if name.startswith("r.9") else "r.9"
            with fileio.atomic_folder(out / other) as t2:
                (t2 / "index.html").write_text(other)
            assert (t / "index.html").read_text() == name, "this build was disturbed"
    assert sorted(p.name for p in out.iterdir()) == ["r", "r.9"]
    assert (out / "r" / "index.html").read_text() == "r" and (
        out / "r.9" / "index.html"
    ).read_text() == "r.9"


# -- killed writers: the old file or set, whole ----------------------------------------------------

SCRIPT = """
import sys, numpy as np
from sdfbench import fileio
big = np.full((2500, 2500), float(sys.argv[2]), np.float32)   # 25 MB per array
fileio.write_npz(sys.argv[1], {k: big for k in "abcdefghij"})  # 250 MB: the write takes a while
"""


def test_killed_writer_leaves_the_old_file(tmp_path):
    target = tmp_path / "result.npz"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    subprocess.run([sys.executable, "-c", SCRIPT, str(target), "1"], check=True, env=env)
    rng = np.random.default_rng(7)  # seeded: a failure replays
    interrupted = 0
    for trial in range(6):
        p = subprocess.Popen([sys.executable, "-c", SCRIPT, str(target), "2"], env=env)
        # signal the writer while it writes: once its temp file exists (the only writer here)
        deadline = time.monotonic() + 60
        while (
            not list(tmp_path.glob(".result.npz.sdfbench-*.tmp"))
            and p.poll() is None
            and time.monotonic() < deadline
        ):
            time.sleep(0.002)
        time.sleep(float(rng.uniform(0, 0.05)))
        p.send_signal(signal.SIGKILL if trial % 2 == 0 else signal.SIGINT)
        p.wait()
        with np.load(target) as z:  # always a complete file: the old one or the new one
            v = float(z["a"][0, 0])
            assert v in (1.0, 2.0) and z["j"].shape == (2500, 2500)
        interrupted += v == 1.0 and p.returncode != 0
        if v == 2.0:  # the new one landed: make the next trial overwrite an old one again
            subprocess.run([sys.executable, "-c", SCRIPT, str(target), "1"], check=True, env=env)
    assert interrupted >= 2, (
        "the kills came too late to interrupt any write: the test tested nothing"
    )
    # the next run clears temp files left by killed writers
    subprocess.run([sys.executable, "-c", SCRIPT, str(target), "1"], check=True, env=env)
    assert not list(tmp_path.glob(".result.npz.*"))  # temps and their owner records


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


KILL_SCRIPT = r"""
import os, shutil, signal, sys
from pathlib import Path
from sdfbench import fileio
target, k, tag, exchange = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4] == "1"
calls, armed = [0], [False]
def killing(fn):
    def wrapped(*a, **kw):
        calls[0] += armed[0]
        if armed[0] and calls[0] == k:
            os.kill(os.getpid(), signal.SIGKILL)
        return fn(*a, **kw)
    return wrapped
if not exchange:
    fileio._exchange = lambda a, b: False   # a filesystem without RENAME_EXCHANGE
else:
    fileio._exchange = killing(fileio._exchange)
os.rename, os.replace, os.unlink, os.rmdir = (killing(f) for f in (os.rename, os.replace, os.unlink, os.rmdir))
shutil.rmtree = killing(shutil.rmtree)
with fileio.atomic_folder(target) as t:
    for name in ("a.txt", "b.txt", "c.txt"):
        (t / name).write_text(tag)
    armed[0] = True   # count from the swap: the build and the stale-temp clean-up are not the window
print("done", calls[0])
"""


def _set(folder: Path) -> str | None:
    """The tag of a complete set at `folder`, None if it is missing or mixed."""
    if not folder.is_dir():
        return None
    tags = {(folder / n).read_text() for n in ("a.txt", "b.txt", "c.txt") if (folder / n).is_file()}
    have = [n for n in ("a.txt", "b.txt", "c.txt") if (folder / n).is_file()]
    return tags.pop() if len(tags) == 1 and len(have) == 3 else "mixed"


@pytest.mark.parametrize("exchange", [True, False], ids=["rename-exchange", "two-renames"])
def test_swap_killed_at_every_instant_loses_nothing(tmp_path, exchange):
    """kill -9 before each file-system call of the swap in turn (the window from the finished
    build to the last removal), until a run gets through: with RENAME_EXCHANGE the target holds a
    complete set, old or new, after every kill; with two renames a kill between them leaves no
    target, and the next run puts the old set back before it builds.  Either way the next run
    succeeds, the user's file survives, and no temp or owner record is left."""
    target = tmp_path / "r"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    run = lambda k, tag: subprocess.run(
        [sys.executable, "-c", KILL_SCRIPT, str(target), str(k), tag, "1" if exchange else "0"],
        env=env,
        capture_output=True,
        text=True,
    )
    assert run(0, "old").returncode == 0
    (target / "NOTES.txt").write_text("mine")
    killed, gaps = 0, 0
    for k in range(1, 200):
        r = run(k, "new")
        if r.returncode == 0:
            break
        killed += 1
        state = _set(target)
        if state is None:
            gaps += 1
            assert not exchange, f"kill at call {k}: no set at the target"
            fileio.remove_stale_temps(target)  # what the next run does first
            state = _set(target)
            assert state == "old", f"kill at call {k}: the old set was not put back"
        assert state in ("old", "new"), f"kill at call {k}: {state}"
        assert (target / "NOTES.txt").read_text() == "mine"
        if state == "new":  # start every trial from the old set again
            assert run(0, "old").returncode == 0
    else:
        pytest.fail("the swap never completed")
    assert killed >= 3, "the window had fewer than three calls: the kills tested little"
    assert (gaps > 0) == (not exchange)
    assert _set(target) == "new" and (target / "NOTES.txt").read_text() == "mine"
    assert [p.name for p in tmp_path.iterdir()] == ["r"], "a temp or an owner record was left"


# -- a user's entries in a marked folder, and what a refusal may have made --------------------------
FOLDER_OUTPUTS = {
    "report": [
        "report",
        SPHERE,
        "--from",
        ROOT / "tests" / "data" / "report",
        "--width",
        "16",
        "--out",
    ],
    "bench": [
        "bench",
        SPHERE,
        "--sweep",
        ROOT / "tests" / "data" / "small-sweep.toml",
        "--size",
        "8x6",
        "--repeats",
        "1",
        "--out",
    ],
    "render --png": ["render", SPHERE, "--size", "8x6", "--out", "{t}/f.npz", "--png"],
}


@pytest.mark.parametrize("cmd", list(FOLDER_OUTPUTS))
def test_a_users_empty_folders_links_and_fifos_in_a_marked_folder_are_kept(
    tmp_path, monkeypatch, capsys, cmd
):
    """Before: an empty folder of the user's inside a report or bench folder was deleted by the
    next run (files and non-empty folders were kept), and so was a FIFO.  Now every entry that
    sdfbench did not write is in the new set as it was: empty folders at any depth (one inside
    sdfbench's own image folder too), a link to a folder, a FIFO, a file the user may not read."""
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "out"
    argv = [str(a).replace("{t}", str(tmp_path)) for a in FOLDER_OUTPUTS[cmd]] + [str(out)]
    assert cli(*argv) == 0
    inner = next(p for p in out.iterdir() if p.is_dir()) if cmd == "report" else out
    mine = ["empty", "a/b/c", str((inner / "mine").relative_to(out))]
    for rel in mine:
        (out / rel).mkdir(parents=True, exist_ok=True)
    (out / "linked").symlink_to(tmp_path)
    os.mkfifo(out / "fifo")
    (out / "secret.txt").write_text("mine")
    os.chmod(out / "secret.txt", 0)
    assert cli(*argv) == 0, capsys.readouterr().err
    for rel in mine:
        assert (out / rel).is_dir() and not any((out / rel).iterdir()), rel
    assert (out / "linked").is_symlink() and os.readlink(out / "linked") == str(tmp_path)
    assert stat.S_ISFIFO(os.lstat(out / "fifo").st_mode)
    assert stat.S_IMODE(os.lstat(out / "secret.txt").st_mode) == 0
    listed = set(json.loads((out / fileio.MARKER).read_text())["written"])
    assert not listed & {"linked", "fifo", "secret.txt", *mine}
    capsys.readouterr()


@pytest.mark.parametrize("kind", ["file", "folder"])
def test_a_write_that_fails_removes_the_folders_it_made(tmp_path, kind):
    """Before: a refusal met once the work had begun left the output's new parent folders behind
    (`report --out new/deeper/rep` made `new/deeper`).  The folders a write made are removed when
    it fails; one that was there before is kept."""
    (tmp_path / "new").mkdir()
    (tmp_path / "new" / "theirs.txt").write_text("x")
    target = tmp_path / "new" / "deeper" / "deepest" / ("f.npz" if kind == "file" else "rep")
    writer = fileio.atomic_path if kind == "file" else fileio.atomic_folder
    with pytest.raises(InputError):
        with writer(target):
            assert target.parent.is_dir()
            raise InputError("--thing", "", "refused once the work had begun")
    assert sorted(p.name for p in (tmp_path / "new").iterdir()) == ["theirs.txt"]


def test_a_refusal_inside_a_report_makes_no_folders(tmp_path, monkeypatch, capsys):
    import sdfbench.report.html as html

    def refuse(*a, **k):
        raise InputError("--width", "", "refused once the report had begun")

    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(html, "build_report", refuse)
    refused(capsys, "report", SPHERE, "--out", tmp_path / "new" / "deeper" / "rep", words="--width")
    assert [p.name for p in tmp_path.iterdir()] == []
