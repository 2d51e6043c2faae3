"""Golden references: one mesh-reference Frame per scene at a test-friendly size, and a manifest,
in `sdfbench.paths.golden_dir()` (a checkout's ``reference/``, else the cache) and shipped with the
package.  Written only by `sdfbench golden` (`build_golden`)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .. import fileio, paths
from ..errors import InputError
from ..frame import Frame
from ..scene.model import Scene
from .reference import (
    REFERENCE_ALGORITHM,
    default_res,
    exact_mesh,
    mesh_measures,
    mesh_of,
    reference_frame,
)

GOLDEN_MAX_RES = 256


class StaleReference(Exception):
    """The golden reference was built for another version of the scene (hash differs)."""


class DamagedReference(StaleReference):
    """A golden reference or its manifest cannot be read (truncated, not JSON, a bad zip member);
    its message names the command that rebuilds it.  A kind of StaleReference: not to be used."""


def scaled_size(scene: Scene, width: int) -> tuple[int, int]:
    """The scene's camera size scaled to `width` pixels across (never up)."""
    W, H = scene.camera.size
    w = min(W, width)
    return (w, max(1, round(H * w / W)))


def golden_size(scene: Scene) -> tuple[int, int]:
    """The size of a scene's golden reference: its camera's (what the user wrote), the one default
    size of render, rays, reference and sdf_reference, so their outputs compare as they are."""
    return tuple(scene.camera.size)


def golden_res(scene: Scene) -> int:
    return min(default_res(scene), GOLDEN_MAX_RES)


def _manifest_path(folder: Path) -> Path:
    return folder / "manifest.json"


def read_manifest(folder: Path) -> dict:
    """The manifest of `folder` ({} if there is none); `DamagedReference` if it is not readable JSON."""
    p = _manifest_path(folder)
    if not os.path.lexists(p):
        return {}
    try:
        man = fileio.loads_json(fileio.read_input(p, "results file"), str(p))
        if not isinstance(man, dict):
            raise ValueError("not a JSON object")
        for name, entry in man.items():
            if not (
                isinstance(entry, dict)
                and isinstance(entry.get("file"), str)
                and isinstance(entry.get("scene_hash"), str)
            ):
                raise ValueError(
                    f"the entry of {name!r} is not an object with a file and a scene_hash"
                )
        return man
    except InputError as e:
        raise DamagedReference(f"{p}: {e.message}; rebuild it with `sdfbench golden`") from None
    except (ValueError, UnicodeDecodeError) as e:
        raise DamagedReference(f"{p} is damaged ({e}); `sdfbench golden` rebuilds it") from None


def _manifest_entry(scene: Scene, fr: Frame, file: str, sha256: str) -> dict:
    return {
        "file": file,
        "sha256": sha256,
        "scene_hash": scene.hash,
        "res": fr.meta["params"]["res"],
        "size": fr.meta["size"],
        "voxel": fr.meta["voxel"],
        "versions": fr.meta["versions"],
        "mesh": fr.meta["mesh"],
        "certificate": fr.meta["certificate"],
        "mesh_measures": fr.meta.get("mesh_measures", {}),
    }


def _rebuilt_manifest(folder: Path) -> dict:
    """A manifest made anew from the reference files of `folder` (each carries its scene's name
    and hash in its meta); damaged files are left out (their scenes are rebuilt when asked for)."""
    man = {}
    for f in sorted(folder.glob("*.npz")):
        try:
            fr = Frame.load(f)
            man[fr.meta["scene"]] = {
                "file": f.name,
                "sha256": _sha256(f),
                "scene_hash": fr.meta["scene_hash"],
                **{k: fr.meta.get(k) for k in ("size", "voxel", "versions", "mesh", "certificate")},
                "res": fr.meta.get("params", {}).get("res"),
                "mesh_measures": fr.meta.get("mesh_measures", {}),
            }
        except (InputError, KeyError):
            continue
    return man


def build_golden(scene: Scene, folder: Path | None = None) -> Frame:
    """Rebuild one golden reference and its manifest entry in `folder`, by default
    `sdfbench.paths.golden_dir()`.  The reference file is written atomically; the manifest is
    read, changed and written under a lock (concurrent runs lose no entry), and made anew from
    the reference files when it is damaged."""
    folder = Path(folder) if folder is not None else paths.golden_dir()
    check_targets([scene], folder)
    res = golden_res(scene)
    mesh = exact_mesh(scene) or mesh_of(scene, res)
    fr = reference_frame(scene, res, size=golden_size(scene), mesh=mesh)
    if not mesh.info.get("exact"):
        fr.meta["mesh_measures"] = mesh_measures(scene, mesh, mesh_of(scene, res // 2))
    return record_golden(scene, fr, folder)


def _golden_file(scene: Scene, folder: Path) -> Path:
    return folder / f"{fileio.unique_name(scene.name)}.npz"


def check_targets(scenes: list[Scene], folder: Path | None = None) -> None:
    """`InputError` before any reference is built where `build_golden` could not replace a file
    it writes for `scenes` (each reference file and the manifest): a folder that cannot be
    written in, an immutable file, something that is not a regular file."""
    folder = Path(folder) if folder is not None else paths.golden_dir()
    mp = _manifest_path(folder)
    if os.path.lexists(mp) and not os.path.isfile(mp) or os.path.islink(mp):
        raise InputError(
            str(mp),
            "",
            "is not a regular file; the golden manifest is a file that `sdfbench golden` "
            "writes: move it away and run `sdfbench golden` again (it rebuilds the manifest from the "
            "reference files)",
        )
    for p in [mp, *(_golden_file(sc, folder) for sc in scenes)]:
        fileio.check_file_target(p, "golden")


def record_golden(scene: Scene, fr: Frame, folder: Path) -> Frame:
    """Write `fr` as the golden reference of `scene` in `folder` (its file named by
    `fileio.unique_name`) and enter it in the manifest under the manifest's lock: the two are
    replaced together or not at all (`fileio.atomic_files`), so that the manifest's hash always
    names the reference file beside it."""
    check_targets([scene], folder)
    path = _golden_file(scene, folder)
    mp = _manifest_path(folder)
    with fileio.locked(mp):
        try:
            man = read_manifest(folder)
        except DamagedReference:
            man = _rebuilt_manifest(folder)
        with fileio.atomic_files(path, mp) as (npz_tmp, manifest_tmp):
            npz_tmp.write_bytes(fileio.npz_bytes(fr.arrays(), compressed=True))
            man[scene.name] = _manifest_entry(scene, fr, path.name, _sha256(npz_tmp))
            manifest_tmp.write_text(fileio.json_text(dict(sorted(man.items()))), encoding="utf-8")
    fr.meta["golden_file"] = str(path)
    return fr


def best_reference(scene: Scene, size) -> tuple[Frame, str]:
    """(frame, kind): the golden reference when `size` is its size and it is valid ("golden"),
    else a mesh reference at the golden resolution, built once and kept in the result cache
    ("fresh").  The depth is certified from f itself, so the mesh only seeds the brackets (and
    tells lost features apart): a finer one would cost more and certify no better."""
    from .. import cache

    size = tuple(size)
    if size == golden_size(scene):
        try:
            return load_golden(scene), "golden"
        except DamagedReference as e:  # said, then a fresh one is built instead
            print(f"sdfbench: warning: {e}; building a fresh reference instead", file=sys.stderr)
        except (
            FileNotFoundError,
            StaleReference,
        ):  # none for this scene, or for another version of it
            pass
    k = cache.key("reference", [scene], size=list(size), algorithm=REFERENCE_ALGORITHM)
    return cache.frame(k, lambda: reference_frame(scene, golden_res(scene), size=size)), "fresh"


def load_golden(scene: Scene, folder: Path | None = None) -> Frame:
    """The golden reference of `scene` from `folder`, by default the first of
    `sdfbench.paths.reference_dirs()` that has one.

    Raises FileNotFoundError if there is none, `StaleReference` if the scene changed since it was
    built (the manifest's hash or the frame's own ``scene_hash`` differs), `DamagedReference` if
    the manifest or the file cannot be read; each names ``sdfbench golden SCENE`` as the fix."""
    fix = f"run `sdfbench golden {scene.path}`"
    folders = [Path(folder)] if folder is not None else paths.reference_dirs()
    entry = None
    for folder in folders:
        try:
            entry = read_manifest(folder).get(scene.name)
        except DamagedReference as e:
            raise DamagedReference(f"{e}: {fix}") from None
        if entry is not None:
            break
    if entry is None:
        raise FileNotFoundError(
            f"no golden reference for {scene.name!r} in {', '.join(map(str, folders))}; {fix}"
        )
    if entry.get("scene_hash") != scene.hash:
        raise StaleReference(
            f"golden reference of {scene.name!r} is stale (scene hash {scene.hash}, "
            f"reference built for {entry.get('scene_hash')}); {fix}"
        )
    path = folder / Path(entry["file"]).name  # a file of this folder, whatever the manifest says
    try:
        fr = Frame.load(path)
    except InputError as e:
        raise DamagedReference(
            f"golden reference of {scene.name!r} is damaged ({e.line()}); {fix}"
        ) from None
    if entry.get("sha256") != _sha256(path):
        raise DamagedReference(
            f"golden reference {path} is not the file its manifest recorded (its SHA-256 "
            f"differs{'' if entry.get('sha256') else ': the manifest records none'}): changed "
            f"or damaged since `sdfbench golden` wrote it; {fix}"
        )
    if fr.meta.get("reference_algorithm") != REFERENCE_ALGORITHM:
        raise StaleReference(
            f"golden reference of {scene.name!r} was built by reference algorithm "
            f"{fr.meta.get('reference_algorithm', 1)}, this sdfbench builds {REFERENCE_ALGORITHM} "
            f"(certified depth); {fix}"
        )
    if fr.meta.get("scene_hash") != scene.hash:
        raise StaleReference(
            f"golden file {path} holds scene {fr.meta.get('scene')!r} ({fr.meta.get('scene_hash')}), "
            f"not {scene.name!r} ({scene.hash}); {fix}"
        )
    fr.meta["golden_sha256"] = entry[
        "sha256"
    ]  # which golden: what a report section cached from it names
    return fr


def _sha256(path: Path) -> str:
    """The SHA-256 of a reference file, read in blocks (an input already checked by Frame.load)."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
