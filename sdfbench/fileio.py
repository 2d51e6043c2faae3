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
import shutil
import sys
from pathlib import Path
from typing import Iterator

import numpy as np

from .errors import InputError, undecodable_escaped


def check_file_target(path: str | os.PathLike, what: str = "--out") -> Path:
    """`path` as an output file, or `InputError` naming `what` (the flag) if writing there would
    replace something that is not a regular file, go through a symlink, or fail for a reason the
    system can tell now: a folder that cannot be written in (permission, a read-only file system,
    an immutable folder), an immutable or append-only target, a loop of links on the way.

    Checked before any work (so a bad target costs nothing) and again by `atomic_path` just before
    the rename (so no caller can bypass it).  Existing regular files are replaced.
    """
    text = os.fspath(path)
    if not text.strip():
        raise InputError(what, "", "an empty path is not an output file")
    check_path_length(text, what)
    path = Path(text)
    if text.endswith(("/", os.sep)) or path.name in ("", ".", ".."):
        raise InputError(what, "", f"{text!r} names a folder, not an output file")
    if path.is_symlink():
        raise InputError(what, "", f"{text} is a symbolic link; refusing to write through it")
    if path.exists() and not path.is_file():
        kind = "a directory" if path.is_dir() else "not a regular file (a device, FIFO or socket)"
        raise InputError(what, "", f"{text} is {kind}; refusing to replace it")
    if path.is_file() and _immutable(path):
        raise InputError(what, "", f"{text} is {_IMMUTABLE}; it cannot be replaced")
    check_parent(path, what)
    return path


_IMMUTABLE = "immutable or append-only (chattr +i or +a)"


def check_parent(path: Path, what: str) -> None:
    """`InputError` naming `what` unless the nearest existing ancestor of `path` is a folder that
    this process can make files in; the system's words say why not."""
    for parent in path.parents:
        if not (parent.exists() or parent.is_symlink()):
            continue
        try:
            os.stat(parent)
        except OSError as e:  # a loop of links, a dangling link
            raise InputError(what, "", f"{parent}: {e.strerror}") from None
        if not parent.is_dir():
            raise InputError(what, "", f"{parent} is not a folder")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise InputError(what, "", f"cannot write in {parent} ({_why_not_writable(parent)})")
        return


def _why_not_writable(folder: Path) -> str:
    """The system's words for a folder that `os.access` says cannot be written in."""
    import errno

    try:
        if os.statvfs(folder).f_flag & os.ST_RDONLY:
            return os.strerror(errno.EROFS)
    except OSError:
        pass
    if _immutable(folder):
        return f"{os.strerror(errno.EPERM)}: it is {_IMMUTABLE}"
    return os.strerror(errno.EACCES)


def _immutable(path: Path) -> bool:
    """Whether `path` carries the immutable or append-only attribute (Linux ``chattr``), which
    refuses its replacement, its removal and new entries in it even to root; False where the
    file system keeps no such attributes."""
    import fcntl
    import struct

    fs_ioc_getflags, immutable, append = 0x80086601, 0x10, 0x20  # linux/fs.h
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return False
    try:
        flags = struct.unpack("l", fcntl.ioctl(fd, fs_ioc_getflags, struct.pack("l", 0)))[0]
    except OSError:
        return False
    finally:
        os.close(fd)
    return bool(flags & (immutable | append))


def real_path(path: str | os.PathLike) -> Path:
    """`path` with its links resolved as far as they go: a loop of links is left for the open to
    report (ELOOP), never the RuntimeError of `Path.resolve` (Python before 3.13)."""
    return Path(os.path.realpath(path))


def _umask() -> int:
    """The process's umask, read without changing it where Linux tells it (setting and restoring
    it, the only portable way, would race with files other threads create meanwhile)."""
    try:
        with open("/proc/self/status", encoding="utf-8") as fh:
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
    An OSError on the way (a full disk) names `path`, not the temp; the folders made for it are
    removed again when the block fails.
    """
    path = check_file_target(path, what)
    with _parents_made(path), _naming(path):
        remove_stale_temps(path)
        with _owned_temp(path, ".tmp") as tmp:
            tmp.touch()
            os.chmod(tmp, 0o666 & ~_umask())
            yield tmp
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
            check_file_target(path, what)  # nothing has put a link or a device there meanwhile
            os.replace(tmp, path)


@contextlib.contextmanager
def _parents_made(path: Path) -> Iterator[None]:
    """Make the missing folders above `path`; remove them again if the block fails, so that a
    refused or failed write leaves no empty folders behind."""
    made = [p for p in path.parents if not (p.exists() or p.is_symlink())]
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        yield
    except BaseException:
        for p in made:  # deepest first
            try:
                p.rmdir()
            except OSError:  # something else was put there meanwhile: kept
                break
        raise


@contextlib.contextmanager
def _naming(path: Path) -> Iterator[None]:
    """An OSError in the block (a full disk) that names no file, or a temp of `path` (or a file
    in one), is raised again naming `path` (and the file in it): the user gave that path, and
    the temp is gone when the error is shown."""
    prefix = str(path.parent / f".{path.name}.sdfbench-")
    try:
        yield
    except OSError as e:
        name = e.filename
        if name is None:
            name = str(path)
        elif str(name).startswith(prefix):
            _, sep, inside = str(name)[len(prefix) :].partition(os.sep)
            name = str(path / inside) if sep else str(path)
        else:
            raise
        raise OSError(e.errno, e.strerror, name) from None


# ---- temp files and folders: recognised by a token and an owner record, never by a name alone --
#
# A temp beside the output `name` is ``.<name>.sdfbench-<token>.<kind>`` (kind ``tmp``, ``tmpdir``),
# and before it is made sdfbench writes its owner record ``.<name>.sdfbench-<token>.owner``: JSON
# naming the tool, the token, the target's name, the process id and that process's start time
# (so a reused pid is not taken for the owner).  A temp is removed only when a record that
# sdfbench wrote for exactly this target names it and its owner no longer runs.  A file that
# merely looks like a temp (a user's ``.r.9.1234.tmpdir``, another target's temps) is never
# touched: the names are matched exactly, token and all, against the record.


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
    record is written first; the temps of the token and their record go afterwards.  A temp that
    cannot be removed (a user's immutable file in an old set) keeps its record, so that a later
    run removes it once it can, and says so in a warning."""
    import secrets

    token = secrets.token_hex(8)
    stem = path.parent / f".{path.name}.sdfbench-{token}"
    owner = Path(f"{stem}.owner")
    record = {
        "tool": "sdfbench",
        "token": token,
        "target": path.name,
        "kind": kind,
        "pid": os.getpid(),
        "start": _process_start(os.getpid()),
    }
    _write_record(owner, record)
    try:
        yield Path(f"{stem}{kind}")
    finally:
        failed = _remove_temps(stem)
        if failed is None:
            owner.unlink(missing_ok=True)
        else:
            import warnings

            from .errors import SdfbenchWarning

            warnings.warn(
                SdfbenchWarning(
                    f"could not remove sdfbench's temp {failed.filename} ({failed.strerror}); "
                    "it is kept with its owner record, and the next run removes it once it can"
                ),
                stacklevel=1,
            )


def _write_record(owner: Path, record: dict) -> None:
    """Write an owner record, new (never over another file); on any failure (no byte free) it is
    removed again, so that no empty record is left."""
    data = json.dumps(record).encode("utf-8")
    fd = os.open(owner, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
    except BaseException:
        owner.unlink(missing_ok=True)
        raise


_TEMP_KINDS = (".tmp", ".tmpdir", ".old")


def _remove_temps(stem: str | Path) -> OSError | None:
    """Remove the temps of one token (``<stem>.tmp``, ``.tmpdir``, ``.old``): None when all are
    gone, else the first OSError met (the rest is still removed as far as it can be)."""
    failed = [_remove_path(Path(f"{stem}{kind}")) for kind in _TEMP_KINDS]
    return next((e for e in failed if e is not None), None)


def _remove_path(p: Path) -> OSError | None:
    """Remove `p`, a file or a folder tree (links not followed): None when it is gone, else the
    first OSError met."""
    errors = []

    def failed(path: str, e: OSError) -> None:  # rmtree names the entry alone: named in full
        errors.append(OSError(e.errno, e.strerror, path))

    try:
        if p.is_dir() and not p.is_symlink():
            if sys.version_info >= (3, 12):
                shutil.rmtree(p, onexc=lambda fn, path, e: failed(path, e))
            else:
                shutil.rmtree(p, onerror=lambda fn, path, info: failed(path, info[1]))
        elif p.exists() or p.is_symlink():
            p.unlink()
    except OSError as e:
        errors.append(e)
    return errors[0] if errors else None


# An empty owner record is one whose writer met a full disk (or a kill) between making it and
# filling it; a writer fills its own within microseconds, so one empty for this long is left over.
EMPTY_RECORD_AGE_S = 10.0


def _stale_owners(path: Path) -> list[tuple[Path, dict | None]]:
    """Owner records of temps of `path` whose owner no longer runs: (record's path, record), the
    record None for an empty one left over (it names no process, and no temp was made after it)."""
    import re
    import time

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
            st = e.stat(follow_symlinks=False)
            if st.st_size == 0:
                if time.time() - st.st_mtime > EMPTY_RECORD_AGE_S:
                    out.append((Path(e.path), None))
                continue
            rec = loads_json(read_input(e.path, "owner record"), e.path)
        except (InputError, OSError):  # not one of ours: too large, not JSON, gone meanwhile
            continue
        if (
            isinstance(rec, dict)
            and rec.get("tool") == "sdfbench"
            and rec.get("token") == m.group(1)
            and rec.get("target") == path.name
            and not _alive(rec)
        ):
            out.append((Path(e.path), rec))
    return out


def remove_stale_temps(path: Path) -> None:
    """Remove the temps of `path` left by a writer that was killed (its owner record says so).  A
    folder swap interrupted between its two renames (no ``RENAME_EXCHANGE``) left the old set
    aside and nothing at `path`: it is put back first.  A temp that still cannot be removed keeps
    its record for the next run."""
    for owner, rec in _stale_owners(path):
        stem = str(owner)[: -len(".owner")]
        if rec is not None:
            old = Path(stem + ".old")
            if old.is_dir() and not old.is_symlink() and not (path.exists() or path.is_symlink()):
                os.rename(old, path)  # the old set back where it was
            if _remove_temps(stem) is not None:
                continue
        owner.unlink(missing_ok=True)


MARKER = (
    ".sdfbench-output"  # in every folder sdfbench writes as a whole (report, bench --out, --png)
)


def check_folder_target(path: str | os.PathLike, what: str = "--out") -> Path:
    """`path` as an output folder, or `InputError` naming `what`: it must be new, empty, or one
    that sdfbench wrote (holding `MARKER`), never a symlink or a file.  Checked before any work.
    ``.`` and ``..`` name the folder they are (the swap then works on its real name)."""
    text = os.fspath(path)
    if not text.strip():
        raise InputError(what, "", "an empty path is not an output folder")
    check_path_length(text, what)
    path = Path(text)
    if path.name in ("", ".", ".."):
        path = real_path(path)
    if path.is_symlink():
        raise InputError(what, "", f"{text} is a symbolic link; refusing to write through it")
    if path.exists():
        if not path.is_dir():
            raise InputError(what, "", f"{text} exists and is not a folder; refusing to replace it")
        if _immutable(path):
            raise InputError(what, "", f"{text} is {_IMMUTABLE}; it cannot be replaced")
        cwd = real_path(os.getcwd())
        if cwd.is_relative_to(real_path(path)):
            raise InputError(
                what,
                "",
                f"{text} is the working folder (or holds it): a folder output is "
                "swapped in whole, which the working folder cannot be; give a folder inside it",
            )
        if any(path.iterdir()) and not (path / MARKER).is_file():
            raise InputError(
                what,
                "",
                f"{text} holds files that sdfbench did not write (no {MARKER}); "
                "give a new or empty folder",
            )
    check_parent(real_path(path), what)  # the parent: a folder we can write in
    return path


def _written(folder: Path) -> set[str] | None:
    """The files (relative paths) sdfbench wrote into `folder` last time, from its marker; None
    where the marker lists none (a folder written before markers held the list)."""
    m = folder / MARKER
    try:
        rec = loads_json(read_input(m, "output marker"), str(m)) if not m.is_symlink() else None
    except InputError:  # missing, damaged or not a file: nothing is taken for sdfbench's
        return None
    if isinstance(rec, dict) and isinstance(rec.get("written"), list):
        return {str(f) for f in rec["written"] if isinstance(f, str)}
    return None


def _entries(folder: Path) -> tuple[list[str], list[str]]:
    """(every entry of `folder` at any depth that is not a folder: files, links, FIFOs; every
    folder in it that holds nothing), as sorted relative paths; links are never followed."""
    entries, empty = [], []

    def walk(d: str, rel: str) -> None:
        with os.scandir(d) as it:
            inside = list(it)
        if not inside and rel:
            empty.append(rel)
        for e in inside:
            r = os.path.join(rel, e.name)
            if e.is_dir(follow_symlinks=False):
                walk(e.path, r)
            else:
                entries.append(r)

    walk(os.fspath(folder), "")
    return sorted(entries), sorted(empty)


def _carry(src: Path, dst: Path) -> None:
    """Put the old set's entry `src` into the new set at `dst`: a hard link (the same file, of
    any kind, however large), else a copy (an immutable file cannot be linked)."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst, follow_symlinks=False)
    except OSError:
        shutil.copy2(src, dst, follow_symlinks=False)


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
    if err in (
        errno.EINVAL,
        errno.ENOSYS,
        errno.ENOTSUP,
        errno.EXDEV,
        getattr(errno, "EOPNOTSUPP", errno.ENOTSUP),
    ):
        return False
    raise OSError(err, os.strerror(err), str(a))


@contextlib.contextmanager
def atomic_folder(
    path: str | os.PathLike, *, keep: bool = False, what: str = "--out"
) -> Iterator[Path]:
    """Build a folder's new contents in a sibling temp folder, then swap it in: a reader sees the
    old set or the new one at every instant, never a mix and never nothing (``RENAME_EXCHANGE``;
    where the filesystem lacks it, two renames, and the next run puts back an old set that a kill
    between them left aside).

    Entries of the old folder that sdfbench did not write there (its marker lists what it wrote)
    are carried into the new set, the command's own inputs among them: a user's notes, scene file
    or empty folders in a report folder are never lost.  ``keep``: carry every old file the new set
    does not replace (outputs that add files to a folder, as ``--png``).  An OSError on the way (a
    full disk) names the output (the file in it), not the temp."""
    path = check_folder_target(path, what)
    with _parents_made(path), _naming(path):
        remove_stale_temps(path)
        with _owned_temp(path, ".tmpdir") as tmp:
            tmp.mkdir()
            os.chmod(tmp, 0o777 & ~_umask())
            yield tmp
            written = set(_entries(tmp)[0])
            if path.is_dir():
                written |= _carry_old_set(path, tmp, written, keep)
            (tmp / MARKER).write_text(
                json.dumps(
                    {
                        "tool": "sdfbench",
                        "note": "written by sdfbench: the next run "
                        "replaces the files listed here and keeps every other",
                        "written": sorted(written),
                    },
                    indent=0,
                )
                + "\n",
                encoding="utf-8",
            )
            check_folder_target(path, what)  # still ours (no link or user's folder put there)
            if not path.exists():
                os.rename(tmp, path)
            elif not _exchange(tmp, path):
                old = Path(str(tmp)[: -len(".tmpdir")] + ".old")
                os.rename(
                    path, old
                )  # a kill here leaves the old set aside: the next run puts it back
                os.rename(tmp, path)
            # the old set, at `tmp` after the exchange or at `old`, goes with the owner record


def _carry_old_set(path: Path, tmp: Path, written: set[str], keep: bool) -> set[str]:
    """Carry into the new set `tmp` what the old set `path` holds that sdfbench did not write
    (every entry, with ``keep``, that the new set does not replace), and the old set's empty
    folders (sdfbench writes none: they are the user's); the carried files that are sdfbench's."""
    ours = _written(path)
    files, empty = _entries(path)
    kept = set()
    for rel in files:
        if rel == MARKER or rel in written:
            continue
        # a folder whose marker lists nothing (written before markers did): nothing counts as
        # sdfbench's, so nothing is dropped
        mine = ours is not None and rel in ours
        if mine and not keep:
            continue
        _carry(path / rel, tmp / rel)
        if mine:
            kept.add(rel)  # kept (--png), still sdfbench's
    for rel in empty:
        if not (tmp / rel).exists():
            (tmp / rel).mkdir(parents=True)
            shutil.copystat(path / rel, tmp / rel, follow_symlinks=False)
    return kept


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write `text` as UTF-8, whatever the locale; the bytes of a file name that were not UTF-8
    (lone surrogates, which no encoding writes) as their escapes."""
    write_bytes(path, undecodable_escaped(text).encode("utf-8"))


def json_text(obj) -> str:
    """`obj` as the indented JSON of sdfbench's files (numpy scalars and arrays converted)."""
    return json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n"


def write_json(path: str | os.PathLike, obj) -> None:
    write_text(path, json_text(obj))


def npz_bytes(arrays: dict, *, compressed: bool = False) -> bytes:
    """The bytes of an ``.npz`` of `arrays` (loadable with ``allow_pickle=False``)."""
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **arrays)
    return buf.getvalue()


def write_npz(path: str | os.PathLike, arrays: dict, *, compressed: bool = False) -> None:
    """Write a ``.npz`` atomically (loadable with ``allow_pickle=False``)."""
    write_bytes(path, npz_bytes(arrays, compressed=compressed))


@contextlib.contextmanager
def atomic_files(*paths: str | os.PathLike, what: str = "output") -> Iterator[list[Path]]:
    """Temp paths beside each of `paths`; when the block succeeds each is renamed onto its path,
    all or none, for an update of several files that belong together (a golden reference and its
    manifest).  Every target is checked, and every old file kept aside (a hard link, which an
    immutable file refuses), before the first rename; a rename that fails puts back the ones
    before it.  (A kill between two renames leaves the new first beside the old second: readers
    of such a pair check one against the other, as the golden manifest's hashes do.)"""
    targets = [check_file_target(p, what) for p in paths]
    with contextlib.ExitStack() as stack:
        for p in targets:
            stack.enter_context(_parents_made(p))
            stack.enter_context(_naming(p))
            remove_stale_temps(p)
        temps = [stack.enter_context(_owned_temp(p, ".tmp")) for p in targets]
        olds = [stack.enter_context(_owned_temp(p, ".old")) for p in targets]
        for t in temps:
            t.touch()
            os.chmod(t, 0o666 & ~_umask())
        yield temps
        for t, p in zip(temps, targets):
            with open(t, "rb+") as fh:
                os.fsync(fh.fileno())
            check_file_target(p, what)
        for p, old in zip(targets, olds):
            if p.exists():
                os.link(p, old)
        done = 0
        try:
            for t, p in zip(temps, targets):
                os.replace(t, p)
                done += 1
        except BaseException:
            for p, old in zip(targets[:done], olds):
                if old.exists():
                    os.replace(old, p)
                else:
                    p.unlink(missing_ok=True)
            raise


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
    lock = path.with_name(path.name + ".lock")
    try:
        fh = open(lock, "a", encoding="utf-8")
    except OSError as e:  # a folder or an unwritable file where the lock should be
        raise InputError(
            str(lock),
            "",
            f"cannot be opened as a lock file ({e.strerror or e}); it is sdfbench's "
            "and holds nothing: remove it",
        ) from None
    with fh:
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
    if safe == name and len(name) <= NAME_STEM_MAX:
        return name
    import hashlib

    return f"{safe[:NAME_STEM_MAX]}~{hashlib.sha256(name.encode()).hexdigest()[:8]}"


# A file-name stem made from a scene name is at most this long (plus ``~`` and 8 hex digits): the
# files named after it (``<stem>.<method>.depth.png``) and their temps (`TEMP_EXTRA` more) stay
# within NAME_MAX, 255 bytes on Linux filesystems.
NAME_STEM_MAX = 120
# What sdfbench adds to an output's name for its temp and owner files (`_temp_path`):
# ``.<name>.sdfbench-<16 hex>.tmpdir``.
TEMP_EXTRA = len(".") + len(".sdfbench-") + 16 + len(".tmpdir")


def check_path_length(text: str, what: str) -> None:
    """`InputError` naming `what` where `text`, or the temp sdfbench writes beside it, would be a
    path the system refuses as too long: a component over NAME_MAX bytes (255 on Linux
    filesystems) or the whole over PATH_MAX (4096), rather than an OSError after the work."""
    name_max, path_max = 255, 4096
    try:
        name_max = os.pathconf(_existing_ancestor(Path(text)), "PC_NAME_MAX")
    except (OSError, ValueError):
        pass
    parts = Path(text).parts
    long = [p for p in parts if len(os.fsencode(p)) > name_max]
    if long:
        raise InputError(
            what,
            "",
            f"a path component is {len(os.fsencode(long[0]))} bytes ({long[0][:40]}...); "
            f"this filesystem allows {name_max}",
        )
    if parts and len(os.fsencode(parts[-1])) + TEMP_EXTRA > name_max:
        raise InputError(
            what,
            "",
            f"the name {parts[-1][:40]}... is {len(os.fsencode(parts[-1]))} bytes: sdfbench "
            f"writes it through a temp {TEMP_EXTRA} bytes longer, and this filesystem allows "
            f"{name_max}; give a name of at most {name_max - TEMP_EXTRA} bytes",
        )
    full = len(os.fsencode(os.path.abspath(text))) + TEMP_EXTRA
    if full > path_max:
        raise InputError(
            what,
            "",
            f"the path is {full - TEMP_EXTRA} bytes (with its temp, {full}); the system "
            f"allows {path_max}",
        )


def _existing_ancestor(path: Path) -> Path:
    for p in [path, *path.parents]:
        try:
            if p.is_dir():
                return p
        except OSError:
            continue
    return Path(".")


def safe_name(name: str) -> str:
    """A file-name-safe form of a scene name: letters, digits, '-', '_', '.'; never a path.

    Scene names are user text: this keeps them from escaping an output folder ('../x', '/etc')."""
    import re

    s = re.sub(r"\.{2,}", ".", re.sub(r"[^A-Za-z0-9_.-]+", "_", name)).strip("._") or "scene"
    return s[:100]


# ---- inputs: regular files of bounded size, checked before they are read ----------------------
#
# Every file sdfbench reads for a user (a scene, a sweep, a results or table file, a texture image,
# a mesh, a frame) is checked first: it must be a regular file (a FIFO would hang the read, a
# device such as /dev/zero would never end), and no larger than its kind's limit, counted while
# reading as well (a procfs file says size 0 and can be any length).  JSON nesting is bounded by
# Python's recursion (a deeper document is refused, never a RecursionError).

MiB = 1 << 20
MAX_PIXELS = (
    64 * 1024 * 1024
)  # a frame's pixels at most (a camera size, --size, a frame file's arrays)
MAX_SIDE = 16384  # and on a side
INPUT_LIMITS = {  # bytes, by kind of input
    "scene file": 16 * MiB,  # a 100,000-blob scene written out is about 5 MB
    "sweep file": 1 * MiB,
    "results file": 256 * MiB,  # results.json / table.json / stress.json of a large bench
    "texture image": 64 * MiB,  # the compressed file; its decoded size is checked apart
    "mesh file": 256 * MiB,
    "GLSL file": 1 * MiB,  # a map or a raymarcher: source text
    "frame file": 4096 * MiB,  # an 8192x8192 float64 frame with its optional arrays, inflated
    "owner record": 4096,  # a temp's owner record is a few hundred bytes; a larger file is not one
    "output marker": 16 * MiB,  # a folder output's list of the files sdfbench wrote
}


def check_input_file(path: str | os.PathLike, what: str, key: str = "") -> Path:
    """`path` as an input of kind `what` (a key of `INPUT_LIMITS`), or `InputError` naming it:
    missing, a folder, not a regular file, or over the kind's limit."""
    import stat

    src = os.fspath(path)
    try:
        st = os.stat(src)
    except FileNotFoundError:
        raise InputError(src, key, f"no such {what}") from None
    except OSError as e:
        raise InputError(src, key, f"cannot read: {e.strerror or e}") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(src, key, f"is a folder, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(
            src,
            key,
            f"not a regular file (a device, FIFO or socket): refusing to read it as a {what}",
        )
    limit = INPUT_LIMITS[what]
    if st.st_size > limit:
        raise InputError(
            src,
            key,
            f"is {st.st_size / MiB:.1f} MiB; a {what} may be at most {limit / MiB:.0f} MiB",
        )
    return Path(src)


def check_input_folder(path: str | os.PathLike, what: str) -> Path:
    """`path` as a folder to read from, or `InputError` naming `what` (the flag): missing, not a
    folder, or one that the system will not open (a loop of links, no permission), in its words."""
    import stat

    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputError(what, "", f"no such folder: {os.fspath(path)}") from None
    except OSError as e:
        raise InputError(what, "", f"{os.fspath(path)}: {e.strerror}") from None
    if not stat.S_ISDIR(st.st_mode):
        raise InputError(what, "", f"{os.fspath(path)} is not a folder")
    return Path(path)


def read_input(path: str | os.PathLike, what: str, key: str = "") -> bytes:
    """The bytes of an input file of kind `what`, checked first (`check_input_file`) and read no
    further than its limit."""
    p = check_input_file(path, what, key)
    limit = INPUT_LIMITS[what]
    try:
        with open(p, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as e:
        raise InputError(str(path), key, f"cannot read: {e.strerror or e}") from None
    if len(data) > limit:
        raise InputError(
            str(path), key, f"holds more than {limit / MiB:.0f} MiB; a {what} may be at most that"
        )
    return data


def loads_json(text: str | bytes, src: str, key: str = ""):
    """JSON from user or cache data: `InputError` for text that is not JSON or nests too deeply."""
    try:
        return json.loads(text)
    except RecursionError:
        raise InputError(src, key, "JSON nested too deeply to read") from None
    except UnicodeDecodeError:
        raise InputError(src, key, "not UTF-8 text") from None
    except ValueError as e:
        raise InputError(src, key, f"not JSON ({e})") from None


def npz_headers(
    path: str | os.PathLike, what: str = "frame file", *, max_pixels: int | None = None
) -> dict:
    """{array name: (shape, dtype)} of an ``.npz`` read from the members' headers alone, nothing
    inflated; `InputError` for a file that is not a bounded regular file, not a zip of ``.npy``
    members, holds an object (pickled) array, declares an image of more than `max_pixels` pixels,
    or declares more bytes in all than the kind's limit (`INPUT_LIMITS`): an npz bomb (a 1.5 MB
    file declaring 20000x20000 float32) is refused before any allocation."""
    import zipfile

    src = os.fspath(path)
    check_input_file(path, what)
    out, total = {}, 0
    try:
        with zipfile.ZipFile(src) as z:
            for info in z.infolist():
                if not info.filename.endswith(".npy"):
                    continue
                with z.open(info) as fh:
                    fmt = np.lib.format
                    version = fmt.read_magic(fh)
                    read = (
                        fmt.read_array_header_1_0
                        if version == (1, 0)
                        else fmt.read_array_header_2_0
                    )
                    shape, fortran, dtype = read(fh, max_header_size=10000)
                name = info.filename[:-4]
                if dtype.hasobject:
                    raise InputError(
                        src, name, "holds pickled (object) data, which is never loaded"
                    )
                if max_pixels is not None and len(shape) >= 2 and shape[0] * shape[1] > max_pixels:
                    raise InputError(
                        src, name, f"declares {shape[1]}x{shape[0]} pixels, more than {max_pixels}"
                    )
                total += int(np.prod(shape, dtype=object)) * dtype.itemsize
                out[name] = (tuple(shape), dtype)
    except InputError:
        raise
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as e:
        raise InputError(src, "", f"not a readable .npz {what} ({type(e).__name__}: {e})") from None
    limit = INPUT_LIMITS[what]
    if total > limit:
        raise InputError(
            src,
            "",
            f"its arrays declare {total / MiB:.0f} MiB in all; a {what} may hold at most "
            f"{limit / MiB:.0f} MiB",
        )
    return out
