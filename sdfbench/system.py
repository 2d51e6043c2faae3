"""The optional system parts: what sdfbench uses when the system has it, and does without.

Each part comes from the operating system (Debian packages), not from pip, so a plain install may
lack it.  This module is the one place that knows them: whether each is here, its version, and
the one line that says how to install it.  Commands leave out the rows a missing part would give,
with that line; tests skip with it, and fail under ``CI=true`` (where ``.ci/run`` installs every
part); ``sdfbench doctor`` lists them all.

``SDFBENCH_WITHOUT`` (comma-separated keys of `PARTS`, or ``all``) makes parts count as missing,
to see what a machine without them gets.
"""

from __future__ import annotations

import glob
import importlib.util
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path

MIN_LLVM = 16  # Dr.Jit's LLVM backend aborts with libLLVM 14 and 15 ("Cannot select ... fminimum")
PROBE_TIMEOUT_S = 30  # a probe that runs a program (a version, a GL context) ends by then


@dataclass(frozen=True)
class Status:
    """What a probe found of one part.

    Attributes
    ----------
    key : str
        The part's key in `PARTS`.
    present : bool
    version : str or None
        Its version (or, for GL, the renderer and the GL version), where it has one.
    detail : str
        Where it was found, or why it is missing.
    """

    key: str
    present: bool
    version: str | None
    detail: str

    @property
    def part(self) -> Part:
        return PARTS[self.key]

    def line(self) -> str:
        """One line: what is missing, what it is for and how to install it (or what was found)."""
        p = self.part
        if self.present:
            return f"{p.title}: {self.version or 'present'} ({self.detail})"
        return f"{p.title} is missing ({self.detail}): {p.install}; without it {p.without}"


@dataclass(frozen=True)
class Part:
    """One optional system part.

    Attributes
    ----------
    key : str
    title : str
        What it is, in a few words.
    install : str
        How to install it (Debian's packages, and the pip extra that goes with it).
    without : str
        What is left out where it is missing.
    probe : callable
        ``probe() -> (present, version, detail)``.
    """

    key: str
    title: str
    install: str
    without: str
    probe: object


def find_libllvm() -> str | None:
    """``$DRJIT_LIBLLVM_PATH`` (None where it names no file), else the newest ``libLLVM`` of
    version >= `MIN_LLVM` in the system's library folders, else None."""
    env = os.environ.get("DRJIT_LIBLLVM_PATH")
    if env:
        return env if os.path.isfile(env) else None
    found = []
    for pattern in (
        "/usr/lib/x86_64-linux-gnu/libLLVM*.so*",
        "/usr/lib/aarch64-linux-gnu/libLLVM*.so*",
        "/usr/lib/llvm-*/lib/libLLVM*.so*",
        "/usr/lib64/libLLVM*.so*",
        "/usr/local/lib/libLLVM*.so*",
    ):
        for p in glob.glob(pattern):
            m = re.search(r"libLLVM[-.]?(\d+)", os.path.basename(p)) or re.search(r"llvm-(\d+)", p)
            if m and int(m.group(1)) >= MIN_LLVM and os.path.isfile(p):
                found.append((int(m.group(1)), p))
    return max(found)[1] if found else None


def oclgrind_icd() -> str | None:
    """The path of Oclgrind's ICD library (``liboclgrind-rt-icd.so``), or None: beside the
    ``oclgrind`` program's prefix (Debian puts it in /usr/lib/oclgrind/)."""
    exe = shutil.which("oclgrind")
    if exe is None:
        return None
    root = Path(exe).resolve().parent.parent
    for lib in (
        "lib/oclgrind",
        "lib",
        "lib64",
        "lib/x86_64-linux-gnu",
        "lib/x86_64-linux-gnu/oclgrind",
    ):
        p = root / lib / "liboclgrind-rt-icd.so"
        if p.is_file():
            return str(p)
    return None


def chromium() -> str | None:
    """The path of a Chromium (or Chrome) program, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        exe = shutil.which(name)
        if exe:
            return exe
    return None


def _first_line(args: list[str]) -> str | None:
    """The first line a program prints (its version), or None where it fails or hangs."""
    try:
        r = subprocess.run(args, capture_output=True, text=True, timeout=PROBE_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired):
        return None
    lines = (r.stdout or r.stderr).strip().splitlines()
    return lines[0].strip() if lines else None


def _probe_mitsuba():
    missing = [m for m in ("mitsuba", "drjit") if importlib.util.find_spec(m) is None]
    lib = find_libllvm()
    if missing:
        packages = " and ".join(missing) + (" packages are" if len(missing) > 1 else " package is")
        return False, None, f"the {packages} not installed"
    if lib is None:
        where = os.environ.get("DRJIT_LIBLLVM_PATH")
        return (
            False,
            None,
            (
                f"DRJIT_LIBLLVM_PATH names no file: {where}"
                if where
                else f"no libLLVM >= {MIN_LLVM} found"
            ),
        )
    from importlib.metadata import version

    return True, f"mitsuba {version('mitsuba')}, {os.path.basename(lib)}", lib


def _probe_oclgrind():
    icd = oclgrind_icd()
    if icd is None:
        found = shutil.which("oclgrind")
        return (
            False,
            None,
            ("no liboclgrind-rt-icd.so beside " + found) if found else "no oclgrind program",
        )
    return True, _first_line(["oclgrind", "--version"]), icd


def _probe_chromium():
    exe = chromium()
    if exe is None:
        return False, None, "no chromium program"
    return True, _first_line([exe, "--version"]), exe


def _probe_gl():
    if importlib.util.find_spec("moderngl") is None:
        return False, None, "the moderngl package is not installed"
    from . import gl

    ok, info = gl.probe()
    if not ok:
        return False, None, info
    return True, f"{info['renderer']}, OpenGL {info['version']}", info["vendor_file"] or "EGL"


def _probe_meshlab():
    if importlib.util.find_spec("pymeshlab") is None:
        return False, None, "the pymeshlab package is not installed"
    # imported apart: its wheel loads Qt and the system's libGL.so.1, and a failure (or a crash)
    # there must not take this process with it
    try:
        r = subprocess.run(
            [sys.executable, "-c", "import pymeshlab"],
            capture_output=True,
            text=True,
            timeout=PROBE_TIMEOUT_S,
        )
    except (OSError, subprocess.TimeoutExpired) as e:
        return False, None, f"importing pymeshlab: {e}"
    if r.returncode != 0:
        lines = r.stderr.strip().splitlines() or [f"exit status {r.returncode}"]
        return False, None, f"importing pymeshlab: {lines[-1].strip()}"
    from importlib.metadata import version

    return True, f"pymeshlab {version('pymeshlab')}", "libGL.so.1"


PARTS: dict[str, Part] = {
    p.key: p
    for p in (
        Part(
            "mitsuba",
            "libLLVM >= 16 for the Mitsuba peer",
            'apt-get install libllvm19 and pip install "sdfbench[peers]"',
            "the mitsuba method and its Table 1 column are left out",
            _probe_mitsuba,
        ),
        Part(
            "oclgrind",
            "Oclgrind, a second OpenCL implementation",
            "apt-get install oclgrind",
            "the tests do not run every kernel under Oclgrind",
            _probe_oclgrind,
        ),
        Part(
            "chromium",
            "Chromium, the report in a browser",
            "apt-get install chromium",
            "the tests do not open the report in a browser",
            _probe_chromium,
        ),
        Part(
            "gl",
            "EGL and Mesa for the GLSL backend",
            'apt-get install libegl1 libgl1-mesa-dri libgl1 and pip install "sdfbench[glsl]"',
            "the GLSL backend's rows are left out",
            _probe_gl,
        ),
        Part(
            "meshlab",
            "libGL for pymeshlab's mesh measures",
            'apt-get install libgl1 and pip install "sdfbench[measures]"',
            "references built here leave out the meshes' Hausdorff distance",
            _probe_meshlab,
        ),
    )
}


def _without() -> set[str]:
    raw = {w.strip() for w in os.environ.get("SDFBENCH_WITHOUT", "").split(",") if w.strip()}
    return set(PARTS) if "all" in raw else raw


@cache
def _probed(key: str, without: frozenset) -> Status:
    if key in without:
        return Status(key, False, None, "SDFBENCH_WITHOUT names it")
    present, version, detail = PARTS[key].probe()
    return Status(key, bool(present), version, detail)


def status(key: str) -> Status:
    """The part `key` of `PARTS`: probed once per process (and per ``SDFBENCH_WITHOUT``)."""
    if key not in PARTS:
        raise KeyError(f"unknown optional part {key!r} (known: {', '.join(PARTS)})")
    return _probed(key, frozenset(_without()))


def statuses() -> list[Status]:
    """Every part's `Status`, in `PARTS` order."""
    return [status(k) for k in PARTS]


def first_missing(keys) -> Status | None:
    """The `Status` of the first of the parts `keys` that is missing here, or None."""
    return next((s for s in map(status, keys) if not s.present), None)


def in_ci() -> bool:
    """Under ``CI=true`` every part must be here (`.ci/run` installs them)."""
    return os.environ.get("CI") == "true"


def doctor_lines() -> list[str]:
    """``sdfbench doctor``'s table: one line a part, then where the Python is."""
    rows = [
        (
            s.part.title,
            "present" if s.present else "missing",
            (s.version or "-") if s.present else s.detail,
            "" if s.present else s.part.install,
        )
        for s in statuses()
    ]
    head = ("part", "status", "version (or why it is missing)", "how to install")
    w = [max(len(r[i]) for r in [*rows, head]) for i in range(3)]
    out = ["  ".join(f"{h:<{n}}" for h, n in zip(head, w)) + "  " + head[3]]
    out += [f"{a:<{w[0]}}  {b:<{w[1]}}  {c:<{w[2]}}  {d}".rstrip() for a, b, c, d in rows]
    out.append(
        f"(python {sys.version.split()[0]} at {sys.executable}; SDFBENCH_WITHOUT "
        f"{os.environ.get('SDFBENCH_WITHOUT') or 'unset'})"
    )
    return out
