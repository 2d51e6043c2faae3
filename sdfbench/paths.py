"""Every place sdfbench reads or writes, in one module (docs/design.md, "Files, places and user
text").

Package data is found through `importlib.resources`, never through the checkout's root, so an
installed wheel and an editable checkout behave alike:

- ``sdfbench.scenes`` (the repository's top-level ``scenes/``): the bundled scene files;
- ``sdfbench.references`` (the repository's ``reference/``): the golden references;
- ``sdfbench.trace/kernels/*.cl`` and ``sdfbench.report/templates/*.html``.

Caches go to ``$SDFBENCH_CACHE``, else the user cache folder (platformdirs).  `sdfbench golden`
writes ``reference/`` only in a checkout (an editable install, where the references' folder sits
beside ``pyproject.toml``); elsewhere it builds the references into the cache, which is read first.
"""

from __future__ import annotations

import functools
import os
from importlib import resources
from pathlib import Path

CACHE_ENV = "SDFBENCH_CACHE"


def _package_dir(package: str) -> Path:
    return Path(str(resources.files(package)))


def scenes_dir() -> Path:
    """The bundled scene files' folder."""
    return _package_dir("sdfbench.scenes")


def bundled_scenes() -> list[Path]:
    """The bundled scene files (the default of every command without a scene argument)."""
    return sorted(scenes_dir().glob("*.toml"))


def bundled_scene(stem: str) -> Path:
    return scenes_dir() / f"{stem}.toml"


def package_text(package: str, name: str) -> str:
    """The text of a data file `name` of `package` (``sdfbench.scene``'s ``double.glsl``)."""
    return resources.files(package).joinpath(name).read_text(encoding="utf-8")


def kernel_text(name: str) -> str:
    """The text of ``trace/kernels/<name>`` (OpenCL source)."""
    return resources.files("sdfbench.trace").joinpath("kernels", name).read_text(encoding="utf-8")


def template_text(name: str) -> str:
    """The text of ``report/templates/<name>``."""
    return (
        resources.files("sdfbench.report").joinpath("templates", name).read_text(encoding="utf-8")
    )


def cache_dir() -> Path:
    """``$SDFBENCH_CACHE``, else the user cache folder (read at each call, so tests may set it)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("sdfbench", appauthor=False))


def writable(folder: Path) -> bool:
    """Whether `folder` is, or can be made as, a folder this process writes in (its nearest
    existing ancestor is a folder it may write in), without making anything."""
    for p in [folder, *folder.parents]:
        if p.exists():
            return p.is_dir() and os.access(p, os.W_OK | os.X_OK)
        if p.is_symlink():  # a dangling link or a loop on the way
            return False
    return False


@functools.cache  # once: pyopencl is imported once
def place_opencl_caches() -> None:
    """Run before pyopencl is first imported.  PoCL finds no device at all where it cannot make
    its kernel cache (``$POCL_CACHE_DIR``, else ``$XDG_CACHE_HOME/pocl`` or ``~/.cache/pocl``:
    a HOME that is a file or read-only, as containers often have): there it is moved to
    sdfbench's cache folder, or a temporary one removed at exit.  pyopencl's own caches (through
    pytools, in the user cache folder) are turned off where that folder cannot be made, rather
    than failing at the first kernel; PoCL's cache does their work."""
    import platformdirs

    if "POCL_CACHE_DIR" not in os.environ:
        xdg = os.environ.get("XDG_CACHE_HOME")
        default = Path(xdg) if xdg else Path(os.path.expanduser("~")) / ".cache"
        if not writable(default / "pocl"):
            os.environ["POCL_CACHE_DIR"] = str(_usable_cache_dir("pocl"))
    if not writable(Path(platformdirs.user_cache_dir("pytools", "pytools"))):
        os.environ.setdefault("PYOPENCL_NO_CACHE", "1")


def _usable_cache_dir(name: str) -> Path:
    """``<cache_dir()>/<name>`` where that can be made, else a temporary folder (removed at exit)."""
    folder = cache_dir() / name
    if writable(folder):
        return folder
    import atexit
    import shutil
    import tempfile

    tmp = tempfile.mkdtemp(prefix=f"sdfbench-{name}-")
    atexit.register(shutil.rmtree, tmp, True)
    return Path(tmp)


def packaged_references() -> Path:
    """The golden references shipped with the package."""
    return _package_dir("sdfbench.references")


def checkout_root() -> Path | None:
    """The git checkout the package runs from (an editable install: the folder holding
    ``pyproject.toml`` and ``.git`` above the package), or None (an installed wheel)."""
    top = _package_dir("sdfbench").parent
    return top if (top / "pyproject.toml").is_file() and (top / ".git").exists() else None


def checkout_references() -> Path | None:
    """``reference/`` of a checkout (the packaged folder, when it is a writable folder beside
    ``pyproject.toml``), else None."""
    d = packaged_references()
    if (d.parent / "pyproject.toml").is_file() and d.name == "reference" and os.access(d, os.W_OK):
        return d
    return None


def golden_dir() -> Path:
    """Where `sdfbench golden` writes: the checkout's ``reference/``, else the cache's."""
    return checkout_references() or cache_dir() / "references"


def reference_dirs() -> list[Path]:
    """Where golden references are looked for, first match wins: the folder `golden` writes,
    then (when that is the cache) the packaged references."""
    out = [golden_dir()]
    if out[0] != packaged_references():
        out.append(packaged_references())
    return out


def default_report_dir() -> Path:
    """``reports/latest`` under the current folder (in a checkout: the repository's ``reports/``)."""
    return Path("reports") / "latest"
