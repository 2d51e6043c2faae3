"""Untimed work on every core: independent calls run in spawned worker processes.

What runs here is never timed (PoCL's first compile of a scene's kernels, the stability cases):
the report runs it as a phase of its own, before anything it times, so no timing shares the
cores with it.  PoCL compiles one kernel at a time per process (a lock around LLVM), and the
stability cases are Python and numpy around small launches, so each such process keeps about one
core busy; spawned, not forked, as an OpenCL runtime does not survive a fork."""

from __future__ import annotations

import multiprocessing
import os
import signal

JOBS_ENV = "SDFBENCH_JOBS"


MAX_JOBS = 64  # each worker holds an OpenCL runtime and a scene's frames (about 0.5 GB)


def check_jobs(text: str, where: str) -> int:
    """`text` as a number of worker processes, 1..MAX_JOBS; else `InputError` naming `where`."""
    from .errors import InputError

    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= MAX_JOBS:
        raise InputError(
            where, "", f"{text!r} is not a number of processes (a whole number, 1..{MAX_JOBS})"
        )
    return n


def default_jobs() -> int:
    """Worker processes for untimed work: $SDFBENCH_JOBS, else the cores this process may use."""
    raw = os.environ.get(JOBS_ENV)
    if raw is not None:
        return check_jobs(raw, JOBS_ENV)
    from .versions import usable_cores

    return min(usable_cores(), MAX_JOBS)


def _quiet_interrupt():
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it ends the workers


def run(calls: list[tuple], jobs: int, done=None) -> list:
    """``[fn(*args) for fn, *args in calls]``, in `jobs` spawned processes when `jobs` > 1 and
    there is more than one call (each `fn` a module-level function, its arguments picklable),
    else here.  Results in the order of `calls`; `done()` is called as each call ends.  An
    exception in a call is raised here; an interrupt ends every worker."""
    if jobs <= 1 or len(calls) <= 1:
        out = []
        for fn, *args in calls:
            out.append(fn(*args))
            if done:
                done()
        return out
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(
        min(jobs, len(calls)), initializer=_quiet_interrupt
    ) as pool:  # its exit terminates them
        pending = [
            pool.apply_async(fn, args, callback=done and (lambda _: done())) for fn, *args in calls
        ]
        return [p.get() for p in pending]
