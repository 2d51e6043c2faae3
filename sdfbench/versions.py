"""Library versions and the machine, recorded in every Frame's meta and every benchmark."""

from __future__ import annotations

import os
import platform
from functools import lru_cache
from importlib import metadata

__version__ = "0.2.0"

_LIBS = (
    "numpy",
    "scipy",
    "pyopencl",
    "pocl-binary-distribution",
    "scikit-image",
    "trimesh",
    "embreex",
    "pymeshlab",
    "libigl",
    "edt",
)


@lru_cache(maxsize=1)
def library_versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "sdfbench": __version__}
    for name in _LIBS:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


@lru_cache(maxsize=1)
def code_hash() -> str:
    """SHA-256 (24 hex digits) of the package's own source (Python, OpenCL, templates): part of
    the key of what the report caches from its inputs (sections, plots), so that editing how a
    page is drawn redraws it, where the version stays the same between such changes."""
    import hashlib

    from .paths import _package_dir

    root = _package_dir("sdfbench")
    h = hashlib.sha256()
    for f in sorted(p for ext in ("py", "cl", "html") for p in root.rglob(f"*.{ext}")):
        h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:24]


def cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo", encoding="utf-8", errors="replace"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def usable_cores() -> int:
    """The cores this process may run on: its CPU affinity where the system has one, else every
    core (the default of Embree's threads and of the worker processes)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def source_revision() -> dict | None:
    """{"commit", "dirty"} of the git checkout the package runs from (an editable install), or
    None (an installed wheel, no git): which code produced a report."""
    import subprocess

    from .paths import checkout_root

    top = checkout_root()
    if top is None:
        return None
    try:
        commit = subprocess.run(
            ["git", "-C", str(top), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = (
            subprocess.run(
                ["git", "-C", str(top), "status", "--porcelain", "--untracked-files=no"],
                capture_output=True,
                text=True,
                timeout=10,
                check=True,
            ).stdout.strip()
            != ""
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": dirty}
