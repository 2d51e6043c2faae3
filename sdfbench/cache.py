"""Result cache in `sdfbench.paths.cache_dir()` ($SDFBENCH_CACHE, else the user cache folder):
entries keyed by the scene hash, the parameters, the sdfbench version and the device, written
atomically, so a re-run reuses what is still valid and never reads a half-written entry."""

from __future__ import annotations

import hashlib
import json
import sys

from . import fileio, paths
from .errors import InputError
from .frame import Frame
from .versions import __version__



# Bump when what an entry holds changes for the same inputs (a reference or metric algorithm, a
# file format): the package version alone stays 0.1.0 between such changes, and an old entry
# would be reused.  2: frames validated on load, the layout by stage; 3: certified references
# (depth float64, truth classes) and the metrics judged on them.
CACHE_FORMAT = 3


def key(**parts) -> str:
    blob = json.dumps({**parts, "sdfbench": __version__, "cache_format": CACHE_FORMAT}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


_warned: set = set()


def _store(p, write) -> None:
    """Write a cache entry; a cache that cannot be written is skipped with one warning line per
    folder and the run goes on uncached (DESIGN.md)."""
    try:
        write(p)
    except (OSError, InputError) as e:
        if p.parent not in _warned:
            _warned.add(p.parent)
            why = e.line() if isinstance(e, InputError) else (e.strerror or str(e))
            print(f"sdfbench: warning: cannot write the cache in {p.parent} ({why}); going on uncached",
                  file=sys.stderr)


def _drop(p) -> None:
    try:
        p.unlink(missing_ok=True)
    except OSError:
        pass


def frame(k: str, compute) -> Frame:
    p = paths.cache_dir() / f"{k}.npz"
    if p.exists():
        try:
            return Frame.load(p)
        except InputError:  # a damaged entry is recomputed
            _drop(p)
    fr = compute()
    _store(p, fr.save)
    return fr


def data(k: str, compute):
    p = paths.cache_dir() / f"{k}.json"
    if p.exists():
        try:
            return fileio.loads_json(fileio.read_input(p, "results file"), str(p))
        except InputError:  # damaged, nested too deeply, not a file: recomputed
            _drop(p)
    d = compute()
    _store(p, lambda path: fileio.write_json(path, d))
    return json.loads(fileio.dumps(d))
