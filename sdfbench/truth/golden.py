"""Golden references: one mesh-reference Frame per scene at a test-friendly size, and a manifest,
in `sdfbench.paths.golden_dir()` (a checkout's ``reference/``, else the cache) and shipped with the
package.  Written only by `sdfbench golden` (`build_golden`)."""

from __future__ import annotations

import json
from pathlib import Path


from .. import fileio, paths
from ..frame import Frame
from .reference import build_mesh, default_res, exact_mesh, mesh_measures, reference_frame
from ..scene.model import Scene

GOLDEN_WIDTH = 160
GOLDEN_MAX_RES = 256


class StaleReference(Exception):
    """The golden reference was built for another version of the scene (hash differs)."""


def golden_size(scene: Scene) -> tuple[int, int]:
    W, H = scene.camera.size
    w = min(W, GOLDEN_WIDTH)
    return (w, max(1, round(H * w / W)))


def golden_res(scene: Scene) -> int:
    return min(default_res(scene), GOLDEN_MAX_RES)


def _manifest_path(folder: Path) -> Path:
    return folder / "manifest.json"


def read_manifest(folder: Path) -> dict:
    p = _manifest_path(folder)
    return json.loads(p.read_text()) if p.exists() else {}


def build_golden(scene: Scene, folder: Path | None = None) -> Frame:
    """Rebuild one golden reference and its manifest entry (atomic writes) in `folder`, by default
    `sdfbench.paths.golden_dir()`."""
    folder = Path(folder) if folder is not None else paths.golden_dir()
    res = golden_res(scene)
    mesh = exact_mesh(scene) or build_mesh(scene, res)
    fr = reference_frame(scene, res, size=golden_size(scene), mesh=mesh)
    if not mesh.info.get("exact"):
        fr.meta["mesh_measures"] = mesh_measures(scene, mesh, build_mesh(scene, res // 2))
    name = fileio.safe_name(scene.name)
    buf_path = folder / f"{name}.npz"
    fileio.write_npz(buf_path, fr.arrays(), compressed=True)
    man = read_manifest(folder)
    man[scene.name] = {"file": buf_path.name, "scene_hash": scene.hash, "res": fr.meta["params"]["res"],
                       "size": fr.meta["size"], "voxel": fr.meta["voxel"], "versions": fr.meta["versions"],
                       "mesh": fr.meta["mesh"], "certificate": fr.meta["certificate"],
                       "mesh_measures": fr.meta.get("mesh_measures", {})}
    fileio.write_json(_manifest_path(folder), dict(sorted(man.items())))
    return fr


def best_reference(scene: Scene, size) -> tuple[Frame, str]:
    """(frame, kind): the golden reference when `size` is its size and it is valid ("golden"),
    else a mesh reference at the scene's default resolution, built once and kept in the result
    cache ("fresh")."""
    from .. import cache
    size = tuple(size)
    if size == golden_size(scene):
        try:
            return load_golden(scene), "golden"
        except (FileNotFoundError, StaleReference):
            pass
    k = cache.key(kind="reference", scene=scene.hash, size=list(size))
    return cache.frame(k, lambda: reference_frame(scene, default_res(scene), size=size)), "fresh"


def load_golden(scene: Scene, folder: Path | None = None) -> Frame:
    """The golden reference of `scene` from `folder`, by default the first of
    `sdfbench.paths.reference_dirs()` that has one; `StaleReference` if the scene changed since it
    was built, FileNotFoundError if there is none."""
    folders = [Path(folder)] if folder is not None else paths.reference_dirs()
    entry = None
    for folder in folders:
        entry = read_manifest(folder).get(scene.name)
        if entry is not None:
            break
    if entry is None:
        raise FileNotFoundError(f"no golden reference for {scene.name!r} in {', '.join(map(str, folders))}; "
                                f"run `sdfbench golden {scene.path}`")
    if entry["scene_hash"] != scene.hash:
        raise StaleReference(f"golden reference of {scene.name!r} is stale (scene hash {scene.hash}, "
                             f"reference built for {entry['scene_hash']}); run `sdfbench golden {scene.path}`")
    return Frame.load(folder / entry["file"])
