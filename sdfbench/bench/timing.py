"""How every benchmark times: interleaved repeats, medians after warm-up with their IQR, and
paired ratios of two workloads.

A *measure* is a callable that runs a workload once and returns its time in milliseconds: a
kernel's time from OpenCL profiling events (``lambda: trace.time(repeats=1, warmup=0)[0]``), the
wall time of a host call (``lambda: wall_ms(caster.cast, *rays)``), of a command
(``lambda: command_ms(["pytest", "-q"])``), or of a batch run by another process (`Resident`).

- `interleaved` warms each measure up, then runs them all in turn, the order rotated by one each
  round (`rotation`), so that a drift of the machine's speed, and whatever one workload leaves
  behind (busy threads, cold caches), falls on all of them alike.  It gives one `Timing` a
  measure: the samples, their median and interquartile range.
- `paired_ratio` does the same for two measures and keeps the pairs: the median of the ratios
  b / a of each round and their IQR (`Ratio`).  A change of a few percent shows in it where the
  medians of separate runs drift by more.
- `Resident` keeps a measure in a process of its own (another checkout of sdfbench on
  ``PYTHONPATH``, say) and asks it for one batch at a time, so that two checkouts take turns.

Only this module reads the clock; the statistics are numpy's (`numpy.percentile`, linear).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

Measure = Callable[[], float]


def quartiles(samples: Sequence[float]) -> tuple[float, float, float]:
    """(q1, median, q3) of `samples` (numpy's linear percentiles 25, 50, 75)."""
    q1, med, q3 = np.percentile(np.asarray(samples, float), [25, 50, 75])
    return float(q1), float(med), float(q3)


@dataclass(frozen=True)
class Timing:
    """Repeated times of one workload.

    Attributes
    ----------
    samples : tuple of float
        Milliseconds, in the order they were taken (warm-up excluded); any sequence of numbers
        is taken.
    """

    samples: tuple[float, ...]

    def __post_init__(self):
        object.__setattr__(self, "samples", tuple(float(v) for v in self.samples))
        if not self.samples:
            raise ValueError("a Timing needs at least one sample")

    @property
    def median(self) -> float:
        return quartiles(self.samples)[1]

    @property
    def iqr(self) -> float:
        """The interquartile range q3 - q1: the noise band of the median."""
        q1, _, q3 = quartiles(self.samples)
        return q3 - q1

    def to_dict(self) -> dict:
        return {"median_ms": self.median, "iqr_ms": self.iqr, "repeats": len(self.samples)}

    def __str__(self) -> str:
        return f"{self.median:.2f} ms (IQR {self.iqr:.2f})"


@dataclass(frozen=True)
class Ratio:
    """Paired times of two workloads, a and b, one pair a round.

    Attributes
    ----------
    a, b : Timing
        Their samples, pair i being ``a.samples[i]``, ``b.samples[i]``.
    """

    a: Timing
    b: Timing

    def __post_init__(self):
        if len(self.a.samples) != len(self.b.samples):
            raise ValueError("paired timings need as many samples each")

    @property
    def ratios(self) -> tuple[float, ...]:
        """b / a of each pair."""
        return tuple(y / x for x, y in zip(self.a.samples, self.b.samples))

    @property
    def median(self) -> float:
        """The median of the ratios (not the ratio of the medians)."""
        return quartiles(self.ratios)[1]

    @property
    def q1(self) -> float:
        return quartiles(self.ratios)[0]

    @property
    def q3(self) -> float:
        return quartiles(self.ratios)[2]

    def __str__(self) -> str:
        q1, med, q3 = quartiles(self.ratios)
        return f"{med:.3f}x (IQR {q1:.3f}-{q3:.3f}, {len(self.ratios)} pairs)"


def rotation(n: int, rounds: int) -> list[list[int]]:
    """The order in which `interleaved` runs `n` measures in each of `rounds` rounds: round r
    starts at measure r mod n, so that none always runs right after the same one (for two, the
    one going first alternates)."""
    return [[(r + k) % n for k in range(n)] for r in range(rounds)]


def interleaved(measures, repeats: int, warmup: int = 1):
    """Time several workloads side by side.

    Parameters
    ----------
    measures : sequence or mapping of callables
        Each returns the time of one run of its workload in milliseconds.
    repeats : int
        Rounds; each runs every measure once, in the order `rotation` gives.
    warmup : int
        Runs of each measure first, not kept (program builds, caches, a JIT).

    Returns
    -------
    list of Timing, or dict of Timing
        One a measure, in their order (keyed as `measures` where it is a mapping).
    """
    if isinstance(measures, Mapping):
        return dict(zip(measures, interleaved(list(measures.values()), repeats, warmup)))
    if repeats < 1:
        raise ValueError(f"repeats must be at least 1, not {repeats}")
    for m in measures:
        for _ in range(warmup):
            m()
    samples = [[] for _ in measures]
    for order in rotation(len(measures), repeats):
        for j in order:
            samples[j].append(float(measures[j]()))
    return [Timing(s) for s in samples]


def paired_ratio(a: Measure, b: Measure, pairs: int, warmup: int = 1) -> Ratio:
    """The two workloads taking turns `pairs` times (the first alternating), after `warmup`
    runs of each: their paired `Ratio` b / a."""
    ta, tb = interleaved([a, b], pairs, warmup)
    return Ratio(ta, tb)


def timed(fn: Callable, *args, **kw) -> tuple[float, object]:
    """(wall milliseconds, result) of one call ``fn(*args, **kw)``."""
    t = time.perf_counter()
    out = fn(*args, **kw)
    return (time.perf_counter() - t) * 1e3, out


def wall_ms(fn: Callable, *args, **kw) -> float:
    """Wall milliseconds of one call ``fn(*args, **kw)`` (its result dropped)."""
    return timed(fn, *args, **kw)[0]


def command_ms(cmd: str | Sequence[str], cwd=None, env: Mapping | None = None) -> float:
    """Wall milliseconds of a command (a string runs in the shell); its output is captured, and a
    failure raises `subprocess.CalledProcessError` with the end of its stderr."""
    ms, done = timed(
        subprocess.run,
        cmd,
        shell=isinstance(cmd, str),
        cwd=cwd,
        env=None if env is None else dict(env),
        capture_output=True,
        text=True,
    )
    if done.returncode:
        raise subprocess.CalledProcessError(done.returncode, cmd, done.stdout, done.stderr[-2000:])
    return ms


# The resident's side: `code` has defined measure(n) (and READY, the line to answer first); then
# one JSON number a line read.  Written here so that the process needs nothing of this module (an
# older checkout on its path has none).
_LOOP = """
import json as _json, sys as _sys
print(str(globals().get("READY", "ready")).replace("\\n", " "), flush=True)
for _line in _sys.stdin:
    print(_json.dumps(float(measure(int(_line)))), flush=True)
"""


class Resident:
    """A measure kept in a process of its own.

    Parameters
    ----------
    code : str
        Python run with ``python -c`` that defines ``measure(n) -> float`` (the milliseconds of a
        batch of n runs: their median, say) and optionally ``READY``, a line it answers once set
        up (the path of the sdfbench it imported, say).
    args : sequence of str
        Its ``sys.argv[1:]``.
    env, cwd
        Its environment and working folder.  ``python -c`` puts the working folder first on
        ``sys.path``: run it in the checkout it should import.

    Calling it with n returns one batch's milliseconds; `batch` makes that a `Measure`.  The
    process ends with `close` (or the ``with`` block).
    """

    def __init__(self, code: str, args: Sequence[str] = (), env: Mapping | None = None, cwd=None):
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code + _LOOP, *args],
            env=None if env is None else dict(env),
            cwd=cwd,
            text=True,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
        )
        self.ready = self._answer()

    def _answer(self) -> str:
        line = self.proc.stdout.readline()
        if not line:
            self.proc.wait()
            raise RuntimeError(f"the resident process exited ({self.proc.returncode}) unasked")
        return line.strip()

    def __call__(self, n: int = 1) -> float:
        self.proc.stdin.write(f"{int(n)}\n")
        self.proc.stdin.flush()
        return float(json.loads(self._answer()))

    def batch(self, n: int) -> Measure:
        """The measure of a batch of `n` runs."""
        return lambda: self(n)

    def close(self) -> None:
        if self.proc.stdin and not self.proc.stdin.closed:
            self.proc.stdin.close()
        self.proc.wait()

    def __enter__(self) -> Resident:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def checkout_env(checkout) -> dict:
    """This process's environment with `checkout` (a folder holding an ``sdfbench`` package) first
    on ``PYTHONPATH``: what a `Resident` or command of another checkout runs with."""
    return {**os.environ, "PYTHONPATH": os.fspath(checkout)}
