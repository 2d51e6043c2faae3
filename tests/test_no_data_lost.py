"""Nothing lost (docs/design.md, "Files, places and user text"): temps are recognised by a token
and an owner record, never by a name a user or another output could also have; an output is never
one of its command's inputs; a folder output keeps every file sdfbench did not write; and a folder
swap killed at any instant leaves the old set or the new one."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

from sdfbench import fileio
from sdfbench.cli.main import main as cli_main

SPHERE = str(ROOT / "scenes" / "sphere.toml")


def cli(*args) -> int:
    return cli_main([str(a) for a in args])


def _dead_pid() -> int:
    p = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    return int(p.stdout)


# ---- temps: token and owner record ------------------------------------------------------------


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


# ---- an output is never an input ---------------------------------------------------------------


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


# ---- folder outputs keep what sdfbench did not write -------------------------------------------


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


# ---- a swap killed at every instant ------------------------------------------------------------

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
