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
    check_path_length(text, what)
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
    record = {
        "tool": "sdfbench",
        "token": token,
        "target": path.name,
        "kind": kind,
        "pid": os.getpid(),
        "start": _process_start(os.getpid()),
    }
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
            rec = loads_json(read_input(e.path, "owner record"), e.path)
        except InputError:  # not one of ours: too large, not JSON, not a regular file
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
    aside and nothing at `path`: it is put back first."""
    for owner, _rec in _stale_owners(path):
        stem = str(owner)[: -len(".owner")]
        old = Path(stem + ".old")
        if old.is_dir() and not old.is_symlink() and not (path.exists() or path.is_symlink()):
            os.rename(old, path)  # the old set back where it was
        for kind in (".tmp", ".tmpdir", ".old"):
            _remove_path(Path(stem + kind))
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
        path = Path(os.path.realpath(path))
    if path.is_symlink():
        raise InputError(what, "", f"{text} is a symbolic link; refusing to write through it")
    if path.exists():
        if not path.is_dir():
            raise InputError(what, "", f"{text} exists and is not a folder; refusing to replace it")
        if path == Path(os.getcwd()).resolve() or Path(os.getcwd()).resolve().is_relative_to(
            path.resolve()
        ):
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
    parent = path.resolve().parent
    check_file_target(parent / f".{path.name}.probe", what)  # the parent: a folder we can write in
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


def _files(folder: Path) -> list[str]:
    return sorted(
        str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file() or p.is_symlink()
    )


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
            + "\n"
        )
        check_folder_target(
            path, what
        )  # still ours (nothing put a link or a user's folder there meanwhile)
        if not path.exists():
            os.rename(tmp, path)
        elif not _exchange(tmp, path):
            old = Path(str(tmp)[: -len(".tmpdir")] + ".old")
            os.rename(
                path, old
            )  # a kill here leaves the old set at `old`: remove_stale_temps restores it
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
    lock = path.with_name(path.name + ".lock")
    try:
        fh = open(lock, "a")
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
