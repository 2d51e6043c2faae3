"""Signals and workers: SIGTERM is handled as SIGINT is (every worker stopped, every temp removed,
exit 143, or 130 for SIGINT; one line, no warnings from the standard library), and the worker pool
never loses an error or hangs: a worker's exception reaches the caller, a worker that dies ends the
call, an interrupt ends every worker."""

from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import worker_calls as calls
from cmdline import SPHERE, cli
from conftest import ROOT

from sdfbench import fileio, workers
from sdfbench.errors import InputError

FROM = ROOT / "tests" / "data" / "report"


# -- the worker pool ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "fn,raised,words",
    [
        (calls.refuse, InputError, "case.toml: device: no device 1"),
        (calls.raise_two_part, RuntimeError, "TwoPartError: 1 and 1"),
        (calls.die, Exception, "terminated abruptly"),
    ],
    ids=["bad input", "an exception that does not unpickle", "a worker killed"],
)
def test_a_workers_failure_reaches_the_caller(time_limit, fn, raised, words):
    """Before: an InputError raised in a worker could not be rebuilt in the parent (TypeError in
    the pool's result thread) and the call waited for ever, as it did for a worker killed."""
    t = time.monotonic()
    with pytest.raises(raised, match=words):
        workers.run([(calls.double, 1), (fn, 1), (calls.sleep, 30)], 2)
    assert time.monotonic() - t < 20, "the other workers were not ended"
    assert workers.run([(calls.double, 1), (calls.double, 2)], 2) == [2, 4]


@pytest.mark.parametrize("when", ["mid-call", "as a worker starts"])
def test_an_interrupt_ends_every_worker(time_limit, monkeypatch, when):
    """SIGTERM (raised as `Terminated` by the command line's handler) while the workers run their
    calls, or just as one has started (before the pool has recorded it): it propagates at once and
    no worker is left running."""
    import threading
    from multiprocessing.context import SpawnProcess

    from sdfbench.errors import Terminated

    def terminate(signum, frame):
        raise Terminated()

    if when == "as a worker starts":
        real = SpawnProcess.start

        def start(self):
            real(self)
            os.kill(os.getpid(), signal.SIGTERM)

        monkeypatch.setattr(SpawnProcess, "start", start)
    old = signal.signal(signal.SIGTERM, terminate)
    before = set(multiprocessing.active_children())
    timer = threading.Timer(1.5, os.kill, (os.getpid(), signal.SIGTERM))
    if when == "mid-call":
        timer.start()
    t = time.monotonic()
    try:
        with pytest.raises(Terminated):
            workers.run([(calls.sleep, 60), (calls.sleep, 60)], 2)
    finally:
        timer.cancel()
        signal.signal(signal.SIGTERM, old)
    assert time.monotonic() - t < 20
    started = [p.pid for p in set(multiprocessing.active_children()) - before]
    deadline = time.monotonic() + 10  # an ended worker may wait a moment to be reaped
    while [p for p in started if _running(p)] and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [p for p in started if _running(p)], "a worker is still running"


def _running(pid: int) -> bool:
    """Whether process `pid` runs (the operating system's word: the pool's may lag behind)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


# -- SIGTERM and SIGINT of a command, inside its atomic write ---------------------------------------
WRITES = {
    "render --out": (["render", SPHERE, "--size", "8x6", "--out", "{d}/f.npz"], "f.npz"),
    "render --png": (
        ["render", SPHERE, "--size", "8x6", "--out", "{d}/g.npz", "--png", "{d}/png"],
        "png",
    ),
    "rays": (["rays", SPHERE, "--size", "8x6", "--out", "{d}/r.npz"], "r.npz"),
    "report": (["report", SPHERE, "--from", FROM, "--width", "16", "--out", "{d}/rep"], "rep"),
}


def _tree(d: Path) -> dict:
    return {
        str(p.relative_to(d)): p.read_bytes() if p.is_file() else None
        for p in sorted(d.rglob("*"))
        if "cache" not in p.parts
    }


@pytest.mark.parametrize(
    "sig,rc,words", [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")]
)
@pytest.mark.parametrize("cmd", list(WRITES))
def test_a_signal_inside_a_write_removes_its_temps_and_keeps_the_old_output(
    tmp_path, monkeypatch, capsys, cmd, sig, rc, words
):
    """The signal arrives once the command's temp (file or folder) exists, the first time the
    writer reads the umask: exit 143 for SIGTERM (before: killed at once, its temp and owner
    record left until the next run), 130 for SIGINT, one line, the old output as it was, no temp
    and no owner record left, the cache's included."""
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "d" / "cache"))
    d = tmp_path / "d"
    argv = [str(a).replace("{d}", str(d)) for a in WRITES[cmd][0]]
    assert cli(*argv) == 0
    capsys.readouterr()
    old = _tree(d)
    real = fileio._umask

    def signalled():
        os.kill(os.getpid(), sig)
        time.sleep(0.05)  # the handler runs here, in this (the main) thread
        return real()

    monkeypatch.setattr(fileio, "_umask", signalled)
    if sig == signal.SIGTERM:  # a command that left SIGTERM unhandled must not end the suite
        old_handler = signal.signal(sig, lambda *a: None)
    try:
        assert cli(*argv) == rc
    finally:
        if sig == signal.SIGTERM:
            signal.signal(sig, old_handler)
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == f"sdfbench: {words}" and not [l for l in err if "Traceback" in l], err
    assert _tree(d) == old
    assert not list(tmp_path.rglob(".*.sdfbench-*")), "a temp or an owner record was left"


# -- SIGTERM of a report while its workers run ----------------------------------------------------
def _children(pid: int) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        try:
            stat = (p / "stat").read_text()
        except (OSError, ValueError):
            continue
        if p.name.isdigit() and int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            out.append(int(p.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")
def test_sigterm_of_a_report_in_its_worker_phase_is_clean(tmp_path):
    """Before (7 of 36 trials): the workers printed BrokenPipeError tracebacks, the resource
    tracker "6 leaked semaphore objects", and the report's temp folder and owner record stayed
    until the next run.  SIGTERM to the command alone (not its group), once its two workers run
    the stability cases: exit 143, one line, no worker left, nothing beside the output."""
    src = tmp_path / "from"  # the speed section and Table 1 canned: the stability cases run
    src.mkdir()
    for name in ("results.json", "table.json"):
        (src / name).write_bytes((FROM / name).read_bytes())
    env = dict(os.environ, SDFBENCH_CACHE=str(tmp_path / "cache"), SDFBENCH_JOBS="2")
    main = "import sys; from sdfbench.cli import main; sys.exit(main(sys.argv[1:]))"
    argv = ["report", SPHERE, "--from", str(src), "--width", "16", "--out", str(tmp_path / "r")]
    p = subprocess.Popen(
        [sys.executable, "-c", main, *argv],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while len(_children(p.pid)) < 3 and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)  # the resource tracker and two workers
        assert p.poll() is None, "the report ended before its workers started"
        time.sleep(1.0)  # the workers are in their cases
        workers_then = _children(p.pid)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 143, err
    for words in ("Traceback", "BrokenPipe", "resource_tracker", "leaked"):
        assert words not in err, err
    assert err.strip().splitlines()[-1] == "sdfbench: terminated", err
    deadline = time.monotonic() + 10  # an ended child may wait a moment to be reaped
    while [c for c in workers_then if _running(c)] and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [c for c in workers_then if _running(c)], "a worker still runs"
    assert [x.name for x in tmp_path.iterdir() if x.name.startswith(".")] == []
