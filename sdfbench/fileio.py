"""Atomic writes: a temp file in the destination folder, then ``os.replace``.

An interrupted run never leaves a half-written file where a good one is expected: the old file
stays until the new one is complete and flushed.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
from pathlib import Path
from typing import Iterator

import numpy as np


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temps(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _remove_stale_temps(path: Path) -> None:
    """Temp files of `path` left by a writer that was killed (its pid no longer runs)."""
    for t in path.parent.glob(f".{path.name}.*.tmp"):
        try:
            pid = int(t.name[len(path.name) + 2 :].split(".")[0])
            os.kill(pid, 0)
        except ProcessLookupError:
            t.unlink(missing_ok=True)
        except (ValueError, PermissionError, OSError):
            continue


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: str | os.PathLike, text: str) -> None:
    write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike, obj) -> None:
    write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n")


def write_npz(path: str | os.PathLike, arrays: dict, *, compressed: bool = False) -> None:
    """Write a ``.npz`` atomically (loadable with ``allow_pickle=False``)."""
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **arrays)
    write_bytes(path, buf.getvalue())


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def dumps(obj, *, sort_keys: bool = False) -> str:
    """JSON with numpy scalars and arrays converted (the one JSON encoder of the project)."""
    return json.dumps(obj, default=_json_default, sort_keys=sort_keys)


def safe_name(name: str) -> str:
    """A file-name-safe form of a scene name: letters, digits, '-', '_', '.'; never a path.

    Scene names are user text: this keeps them from escaping an output folder ('../x', '/etc')."""
    import re
    s = re.sub(r"\.{2,}", ".", re.sub(r"[^A-Za-z0-9_.-]+", "_", name)).strip("._") or "scene"
    return s[:100]
