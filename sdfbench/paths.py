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
    return resources.files("sdfbench.trace").joinpath("kernels", name).read_text()


def template_text(name: str) -> str:
    """The text of ``report/templates/<name>``."""
    return resources.files("sdfbench.report").joinpath("templates", name).read_text()


def cache_dir() -> Path:
    """``$SDFBENCH_CACHE``, else the user cache folder (read at each call, so tests may set it)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("sdfbench", appauthor=False))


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
