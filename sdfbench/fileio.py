"""Atomic writes: a temp file in the destination folder, then ``os.replace``.

An interrupted run never leaves a half-written file where a good one is expected: the old file
stays until the new one is complete and flushed.  Only a regular file (or nothing) is ever
replaced: a symlink, a device, a FIFO or a directory at the target is refused (`check_file_target`,
which the command line runs on every output path before any work).  Files get the user's umask.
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

from .errors import InputError


def check_file_target(path: str | os.PathLike, what: str = "--out") -> Path:
    """`path` as an output file, or `InputError` naming `what` (the flag) if writing there would
    replace something that is not a regular file or go through a symlink.

    Checked before any work (so a bad target costs nothing) and again by `atomic_path` just before
    the rename (so no caller can bypass it).  Existing regular files are replaced.
    """
    text = os.fspath(path)
    if not text.strip():
        raise InputError(what, "", "an empty path is not an output file")
    path = Path(text)
    if text.endswith(("/", os.sep)) or path.name in ("", ".", ".."):
        raise InputError(what, "", f"{text!r} names a folder, not an output file")
    if path.is_symlink():
        raise InputError(what, "", f"{text} is a symbolic link; refusing to write through it")
    if path.exists() and not path.is_file():
        kind = "a directory" if path.is_dir() else "not a regular file (a device, FIFO or socket)"
        raise InputError(what, "", f"{text} is {kind}; refusing to replace it")
    for parent in path.parents:  # the nearest existing ancestor must be a folder we can write in
        if parent.exists() or parent.is_symlink():
            if not parent.is_dir():
                raise InputError(what, "", f"{parent} is not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise InputError(what, "", f"cannot write in {parent} (permission denied)")
            break
    return path


def _umask() -> int:
    """The process's umask, read without changing it where Linux tells it (setting and restoring
    it, the only portable way, would race with files other threads create meanwhile)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, what: str = "output") -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` if the block succeeds.

    The temp file is created with mode 0666 less the umask (as ``open`` would), not mkstemp's 0600.
    """
    path = check_file_target(path, what)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temps(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(tmp)
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        check_file_target(path, what)  # nothing has put a link or a device there meanwhile
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _remove_stale_temps(path: Path) -> None:
    """Temp files of `path` left by a writer that was killed (its pid no longer runs)."""
    for t in path.parent.glob(f".{path.name}.*.tmp"):
        _remove_if_dead(t, path.name, lambda p: p.unlink(missing_ok=True))


def _remove_if_dead(temp: Path, name: str, remove) -> None:
    """Remove `temp` (``.<name>.<pid>.<...>``) if the process that made it no longer runs."""
    try:
        pid = int(temp.name[len(name) + 2 :].split(".")[0])
        os.kill(pid, 0)
    except ProcessLookupError:
        remove(temp)
    except (ValueError, PermissionError, OSError):
        pass


MARKER = ".sdfbench-output"  # in every folder sdfbench writes as a whole (report, bench --out, --png)


def check_folder_target(path: str | os.PathLike, what: str = "--out") -> Path:
    """`path` as an output folder, or `InputError` naming `what`: it must be new, empty, or one
    that sdfbench wrote (holding `MARKER`), never a symlink or a file; so no user's own files are
    ever replaced.  Checked before any work."""
    text = os.fspath(path)
    if not text.strip():
        raise InputError(what, "", "an empty path is not an output folder")
    path = Path(text)
    if path.is_symlink():
        raise InputError(what, "", f"{text} is a symbolic link; refusing to write through it")
    if path.exists():
        if not path.is_dir():
            raise InputError(what, "", f"{text} exists and is not a folder; refusing to replace it")
        if any(path.iterdir()) and not (path / MARKER).is_file():
            raise InputError(what, "", f"{text} holds files that sdfbench did not write (no {MARKER}); "
                             "give a new or empty folder")
    parent = path.resolve().parent
    check_file_target(parent / f".{path.name}.probe", what)  # the parent: a folder we can write in
    return path


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike, *, keep: bool = False, what: str = "--out") -> Iterator[Path]:
    """Build a folder's new contents in a sibling temp folder, then swap it in by renames (the old
    set renamed aside, the new one into place, the old one removed): a reader sees the old set or
    the new one, never a mix; an interrupted run leaves the old set.  ``keep``: start the new set
    from a copy of the old one's files (outputs that add files to a folder, as ``--png``)."""
    import shutil
    path = check_folder_target(path, what)
    path.parent.mkdir(parents=True, exist_ok=True)
    for stale in path.parent.glob(f".{path.name}.*.tmpdir"):  # left by a killed run
        _remove_if_dead(stale, path.name, shutil.rmtree)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmpdir"))
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        if keep and path.is_dir():
            shutil.copytree(path, tmp, dirs_exist_ok=True)
        yield tmp
        (tmp / MARKER).write_text("written by sdfbench: this folder is replaced as a whole by the next run\n")
        check_folder_target(path, what)  # still ours (nothing put a link or a user's folder there meanwhile)
        old = None
        if path.exists():
            old = path.parent / f".{path.name}.{os.getpid()}.old.tmpdir"
            os.rename(path, old)
        os.rename(tmp, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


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


@contextlib.contextmanager
def locked(path: str | os.PathLike) -> Iterator[None]:
    """Hold an exclusive lock on ``<path>.lock`` (beside the shared file `path`) for the block, so
    that read-modify-write cycles of concurrent runs do not lose each other's changes."""
    import fcntl
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "a") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def unique_name(name: str) -> str:
    """A file-name stem for a scene name, distinct for distinct names: the name itself when it is
    already safe, else its `safe_name` plus ``~`` and a hash of the exact name ('ball 1' and
    'ball_1' get different files; ``~`` never occurs in a safe name, so no safe name matches)."""
    safe = safe_name(name)
    if safe == name:
        return name
    import hashlib
    return f"{safe}~{hashlib.sha256(name.encode()).hexdigest()[:8]}"


def safe_name(name: str) -> str:
    """A file-name-safe form of a scene name: letters, digits, '-', '_', '.'; never a path.

    Scene names are user text: this keeps them from escaping an output folder ('../x', '/etc')."""
    import re
    s = re.sub(r"\.{2,}", ".", re.sub(r"[^A-Za-z0-9_.-]+", "_", name)).strip("._") or "scene"
    return s[:100]
