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
    remove_stale_temps(path)
    with _owned_temp(path, ".tmp") as tmp:
        tmp.touch()
        os.chmod(tmp, 0o666 & ~_umask())
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        check_file_target(path, what)  # nothing has put a link or a device there meanwhile
        os.replace(tmp, path)


# ---- temp files and folders: recognised by a token and an owner record, never by a name alone --
#
# A temp beside the output `name` is ``.<name>.sdfbench-<token>.<kind>`` (kind ``tmp``, ``tmpdir``),
# and before it is made sdfbench writes its owner record ``.<name>.sdfbench-<token>.owner``: JSON
# naming the tool, the token, the target's name, the process id and that process's start time
# (so a reused pid is not taken for the owner).  A temp is removed only when a record that
# sdfbench wrote for exactly this target names it and its owner no longer runs.  A file that
# merely looks like a temp (a user's ``.r.9.1234.tmpdir``, another target's temps) is never
# touched: the names are matched exactly, token and all, against the record.

OWNER_MAX_BYTES = 4096  # an owner record is a few hundred bytes; a larger file is not one of ours


def _process_start(pid: int) -> str | None:
    """The start time of process `pid` (Linux /proc, field 22 of its stat), None elsewhere."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read().decode(errors="replace")
        return stat.rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _alive(owner: dict) -> bool:
    pid = owner.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process: alive
        return True
    start = _process_start(pid)
    return start is None or owner.get("start") is None or start == owner.get("start")


@contextlib.contextmanager
def _owned_temp(path: Path, kind: str) -> Iterator[Path]:
    """A temp path beside `path` (``.<name>.sdfbench-<token><kind>``, not yet created) whose owner
    record is written first; the record and anything left at the temp path go afterwards."""
    import secrets
    token = secrets.token_hex(8)
    stem = path.parent / f".{path.name}.sdfbench-{token}"
    owner = Path(f"{stem}.owner")
    record = {"tool": "sdfbench", "token": token, "target": path.name, "kind": kind, "pid": os.getpid(),
              "start": _process_start(os.getpid())}
    owner.write_text(json.dumps(record))
    tmp = Path(f"{stem}{kind}")
    try:
        yield tmp
    finally:
        _remove_path(tmp)
        owner.unlink(missing_ok=True)


def _remove_path(p: Path) -> None:
    import shutil
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    elif p.exists() or p.is_symlink():
        p.unlink(missing_ok=True)


def _stale_owners(path: Path) -> list[tuple[Path, dict]]:
    """Owner records of temps of `path` whose owner no longer runs: (record's path, record)."""
    import re
    pattern = re.compile(rf"^\.{re.escape(path.name)}\.sdfbench-([0-9a-f]{{16}})\.owner$")
    out = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return out
    for e in entries:
        m = pattern.match(e.name)
        if not m or not e.is_file(follow_symlinks=False):
            continue
        try:
            if e.stat(follow_symlinks=False).st_size > OWNER_MAX_BYTES:
                continue
            rec = json.loads(Path(e.path).read_text())
        except (OSError, ValueError, UnicodeDecodeError):
            continue
        if (isinstance(rec, dict) and rec.get("tool") == "sdfbench" and rec.get("token") == m.group(1)
                and rec.get("target") == path.name and not _alive(rec)):
            out.append((Path(e.path), rec))
    return out


def remove_stale_temps(path: Path) -> None:
    """Remove the temps of `path` left by a writer that was killed (its owner record says so).  A
    folder swap interrupted between its two renames (no ``RENAME_EXCHANGE``) left the old set
    aside and nothing at `path`: it is put back first."""
    for owner, rec in _stale_owners(path):
        stem = str(owner)[: -len(".owner")]
        old = Path(stem + ".old")
        if old.is_dir() and not old.is_symlink() and not (path.exists() or path.is_symlink()):
            os.rename(old, path)  # the old set back where it was
        for kind in (".tmp", ".tmpdir", ".old"):
            _remove_path(Path(stem + kind))
        owner.unlink(missing_ok=True)


MARKER = ".sdfbench-output"  # in every folder sdfbench writes as a whole (report, bench --out, --png)


def check_folder_target(path: str | os.PathLike, what: str = "--out") -> Path:
    """`path` as an output folder, or `InputError` naming `what`: it must be new, empty, or one
    that sdfbench wrote (holding `MARKER`), never a symlink or a file.  Checked before any work.
    ``.`` and ``..`` name the folder they are (the swap then works on its real name)."""
    text = os.fspath(path)
    if not text.strip():
        raise InputError(what, "", "an empty path is not an output folder")
    path = Path(text)
    if path.name in ("", ".", ".."):
        path = Path(os.path.realpath(path))
    if path.is_symlink():
        raise InputError(what, "", f"{text} is a symbolic link; refusing to write through it")
    if path.exists():
        if not path.is_dir():
            raise InputError(what, "", f"{text} exists and is not a folder; refusing to replace it")
        if path == Path(os.getcwd()).resolve() or Path(os.getcwd()).resolve().is_relative_to(path.resolve()):
            raise InputError(what, "", f"{text} is the working folder (or holds it): a folder output is "
                             "swapped in whole, which the working folder cannot be; give a folder inside it")
        if any(path.iterdir()) and not (path / MARKER).is_file():
            raise InputError(what, "", f"{text} holds files that sdfbench did not write (no {MARKER}); "
                             "give a new or empty folder")
    parent = path.resolve().parent
    check_file_target(parent / f".{path.name}.probe", what)  # the parent: a folder we can write in
    return path


def _written(folder: Path) -> set[str] | None:
    """The files (relative paths) sdfbench wrote into `folder` last time, from its marker; None
    where the marker lists none (a folder written before markers held the list)."""
    try:
        m = folder / MARKER
        if m.is_file() and not m.is_symlink() and m.stat().st_size < (16 << 20):
            rec = json.loads(m.read_text())
            if isinstance(rec, dict) and isinstance(rec.get("written"), list):
                return {str(f) for f in rec["written"] if isinstance(f, str)}
    except (OSError, ValueError, UnicodeDecodeError):
        pass
    return None


def _files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file() or p.is_symlink())


def _exchange(a: Path, b: Path) -> bool:
    """Swap the two paths in one step (Linux renameat2 with RENAME_EXCHANGE): True, or False
    where the system or the filesystem cannot (the caller then renames twice, with recovery)."""
    import ctypes
    import errno
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EXDEV, getattr(errno, "EOPNOTSUPP", errno.ENOTSUP)):
        return False
    raise OSError(err, os.strerror(err), str(a))


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike, *, keep: bool = False, what: str = "--out") -> Iterator[Path]:
    """Build a folder's new contents in a sibling temp folder, then swap it in: a reader sees the
    old set or the new one at every instant, never a mix and never nothing (``RENAME_EXCHANGE``;
    where the filesystem lacks it, two renames, and the next run puts back an old set that a kill
    between them left aside).

    Files in the old folder that sdfbench did not write there (its marker lists what it wrote) are
    carried into the new set, the command's own inputs among them: a user's notes or scene file in
    a report folder are never lost.  ``keep``: carry every old file the new set does not replace
    (outputs that add files to a folder, as ``--png``)."""
    import shutil
    path = check_folder_target(path, what)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(path)
    with _owned_temp(path, ".tmpdir") as tmp:
        tmp.mkdir()
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        written = set(_files(tmp))
        if path.is_dir():
            ours = _written(path)
            for rel in _files(path):
                if rel == MARKER or rel in written:
                    continue
                # a folder whose marker lists nothing (written before markers did): nothing counts as
                # sdfbench's, so nothing is dropped
                mine = ours is not None and rel in ours
                if mine and not keep:
                    continue
                dst = tmp / rel
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path / rel, dst, follow_symlinks=False)
                if mine:
                    written.add(rel)  # kept (--png), still sdfbench's
        (tmp / MARKER).write_text(json.dumps({"tool": "sdfbench", "note": "written by sdfbench: the next run "
                                              "replaces the files listed here and keeps every other",
                                              "written": sorted(written)}, indent=0) + "\n")
        check_folder_target(path, what)  # still ours (nothing put a link or a user's folder there meanwhile)
        if not path.exists():
            os.rename(tmp, path)
        elif not _exchange(tmp, path):
            old = Path(str(tmp)[: -len(".tmpdir")] + ".old")
            os.rename(path, old)  # a kill here leaves the old set at `old`: remove_stale_temps restores it
            os.rename(tmp, path)
            _remove_path(old)
        # after the exchange the old set sits at `tmp`, removed with the owner record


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
