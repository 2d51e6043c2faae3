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


def _call(fn, *args):
    """``fn(*args)`` in a worker, its exception sent as one that the parent can rebuild: an
    exception that does not survive pickling (a library's with a constructor of its own) is sent
    as a RuntimeError with its type and words, never lost in the pool's result thread."""
    import pickle

    try:
        return fn(*args)
    except Exception as e:
        try:
            pickle.loads(pickle.dumps(e))
        except Exception:
            raise RuntimeError(f"{type(e).__name__}: {e}") from None
        raise


def run(calls: list[tuple], jobs: int, done=None) -> list:
    """``[fn(*args) for fn, *args in calls]``, in `jobs` spawned processes when `jobs` > 1 and
    there is more than one call (each `fn` a module-level function, its arguments picklable),
    else here.  Results in the order of `calls`; `done()` is called as each call ends.  The first
    exception of a call is raised here; a worker that dies (killed, out of memory) raises
    `BrokenProcessPool` rather than leaving its call waiting for ever; an interrupt (Ctrl-C,
    SIGTERM) or an error ends every worker before it propagates."""
    if jobs <= 1 or len(calls) <= 1:
        out = []
        for fn, *args in calls:
            out.append(fn(*args))
            if done:
                done()
        return out
    from concurrent.futures import ProcessPoolExecutor

    pool = ProcessPoolExecutor(
        min(jobs, len(calls)),
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_quiet_interrupt,
    )
    try:
        pending = [pool.submit(_call, *call) for call in calls]
        if done:
            for f in pending:
                f.add_done_callback(lambda f: f.cancelled() or f.exception() or done())
        out = [f.result() for f in pending]
    except BaseException:
        _end_workers(pool)
        raise
    pool.shutdown()
    return out


def _end_workers(pool) -> None:
    """Stop `pool`'s workers now, mid-call, and wait for them: shutdown alone would let each
    finish the call it is in (a stability case can take a minute)."""
    # the executor's own processes, taken before shutdown forgets them (Python 3.14's
    # terminate_workers does the same)
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
    for p in procs:
        p.join(10)
    pool.shutdown(wait=True)
