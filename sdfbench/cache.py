"""Result cache in `sdfbench.paths.cache_dir()` ($SDFBENCH_CACHE, else the user cache folder):
entries keyed by what they are of (a kind, the scenes by hash and name, the parameters, the
sdfbench version and the device), written atomically, each holding its own key, so a re-run
reuses what is still valid and never uses a half-written, damaged or misplaced entry."""

from __future__ import annotations

import hashlib
import json
import sys

from . import fileio, paths
from .errors import InputError
from .frame import Frame
from .versions import __version__

# Bump when what an entry holds changes for the same inputs (a reference or metric algorithm, a
# file format): the package version alone stays the same between such changes, and an old entry
# would be reused.  2: frames validated on load, the layout by stage; 3: certified references
# (depth float64, truth classes) and the metrics judged on them; 4: scene names in the key, each
# entry holding its key; 5: frames' normals from the analytic gradient where the scene has one.
CACHE_FORMAT = 5


def key(kind: str, scenes=(), **parts) -> str:
    """The cache key of an entry of `kind` ("frame", "reference", "bench", ...) for `scenes`
    (`Scene` objects) and the JSON-able `parts`.

    A scene enters by its hash *and* its name: the hash covers what is rendered, not the name, so
    two files that differ only in name share it (compare's scene check relies on that), while a
    cached result names its scene in its meta, rows and plots."""
    ids = [[s.hash, s.name] for s in scenes]
    blob = json.dumps(
        {
            "kind": kind,
            "scenes": ids,
            **parts,
            "sdfbench": __version__,
            "cache_format": CACHE_FORMAT,
        },
        sort_keys=True,
        default=str,
    )
    return f"{kind}-{hashlib.sha256(blob.encode()).hexdigest()[:24]}"


_warned: set = set()


def _store(p, write) -> None:
    """Write a cache entry; a cache that cannot be written is skipped with one warning line per
    folder and the run goes on uncached (docs/design.md, Files, places and user text)."""
    try:
        write(p)
    except (OSError, InputError) as e:
        if p.parent not in _warned:
            _warned.add(p.parent)
            why = e.line() if isinstance(e, InputError) else (e.strerror or str(e))
            print(
                f"sdfbench: warning: cannot write the cache in {p.parent} ({why}); going on uncached",
                file=sys.stderr,
            )


def _drop(p) -> None:
    try:
        p.unlink(missing_ok=True)
    except OSError:
        pass


def has(k: str) -> bool:
    """Whether an entry is stored under key `k` (whether it is still valid is checked on use)."""
    return any((paths.cache_dir() / f"{k}{ext}").is_file() for ext in (".npz", ".json"))


def frame(k: str, compute) -> Frame:
    """The Frame cached under key `k`, else ``compute()``'s, stored with ``meta["cache_entry"] = k``.
    An entry that cannot be read, or that holds another key (a file copied or renamed into this
    one's place), is recomputed."""
    p = paths.cache_dir() / f"{k}.npz"
    if p.exists():
        try:
            fr = Frame.load(p)
            if fr.meta.get("cache_entry") == k:
                return fr
        except InputError:  # damaged: recomputed
            pass
        _drop(p)
    fr = compute()
    fr.meta["cache_entry"] = k
    _store(p, fr.save)
    return fr


def data(k: str, compute, check=None):
    """The JSON-able result cached under key `k`, else ``compute()``'s, stored as
    ``{"entry": k, "value": ...}``.  An entry that cannot be read, is of another shape, holds
    another key or whose value ``check(value)`` refuses (raises KeyError, TypeError or
    ValueError) is recomputed."""
    p = paths.cache_dir() / f"{k}.json"
    if p.exists():
        try:
            d = fileio.loads_json(fileio.read_input(p, "results file"), str(p))
            if isinstance(d, dict) and d.get("entry") == k and "value" in d:
                if check:
                    check(d["value"])
                return d["value"]
        except (
            InputError,
            KeyError,
            TypeError,
            ValueError,
        ):  # damaged, nested too deeply, not a file: recomputed
            pass
        _drop(p)
    d = compute()
    _store(p, lambda path: fileio.write_json(path, {"entry": k, "value": d}))
    return json.loads(fileio.dumps(d))
