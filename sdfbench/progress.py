"""Progress of long commands: a bar on a terminal, one line per phase on stderr otherwise (CI
logs, ``| tee``), nothing when the caller turns it off (``--json``, tests)."""

from __future__ import annotations

import sys
import time


class _Lines:
    """The non-terminal form: ``sdfbench: <desc>: <phase> (i/n, s)`` once per phase, and a last
    line with the total time.  The same methods as tqdm's that the commands use."""

    def __init__(self, total: int, desc: str):
        self.total, self.desc, self.n = total, desc, 0
        self.t0 = time.perf_counter()
        self.phase = None

    def _line(self, text: str) -> None:
        print(
            f"sdfbench: {self.desc}: {text} ({self.n}/{self.total}, {time.perf_counter() - self.t0:.0f} s)",
            file=sys.stderr,
            flush=True,
        )

    def set_postfix_str(self, phase: str) -> None:
        if phase != self.phase:
            self.phase = phase
            self._line(phase)

    def update(self, k: int = 1) -> None:
        self.n += k

    def write(self, text: str, file=None) -> None:
        print(text, file=file or sys.stderr, flush=True)

    def close(self) -> None:
        self._line("done")


class _Off:
    def set_postfix_str(self, phase: str) -> None:
        pass

    def update(self, k: int = 1) -> None:
        pass

    def write(self, text: str, file=None) -> None:
        print(text, file=file or sys.stderr)

    def close(self) -> None:
        pass


def bar(total: int, desc: str, enabled: bool = True):
    """A progress object with ``set_postfix_str(phase)``, ``update(k)``, ``write(text)`` and
    ``close()``: tqdm's bar on a terminal, `_Lines` elsewhere, `_Off` when not `enabled`."""
    if not enabled:
        return _Off()
    if sys.stderr.isatty():
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, file=sys.stderr)
    return _Lines(total, desc)
