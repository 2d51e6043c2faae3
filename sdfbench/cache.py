"""Result cache in `sdfbench.paths.cache_dir()` ($SDFBENCH_CACHE, else the user cache folder):
entries keyed by the scene hash, the parameters, the sdfbench version and the device, written
atomically, so a re-run reuses what is still valid and never reads a half-written entry."""

from __future__ import annotations

import hashlib
import json

from . import fileio, paths
from .frame import Frame
from .versions import __version__



def key(**parts) -> str:
    blob = json.dumps({**parts, "sdfbench": __version__}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def frame(k: str, compute) -> Frame:
    p = paths.cache_dir() / f"{k}.npz"
    if p.exists():
        try:
            return Frame.load(p)
        except Exception:  # noqa: BLE001 (a damaged entry is recomputed)
            p.unlink(missing_ok=True)
    fr = compute()
    fr.save(p)
    return fr


def data(k: str, compute):
    p = paths.cache_dir() / f"{k}.json"
    if p.exists():
        try:
            return json.loads(p.read_text())
        except ValueError:
            p.unlink(missing_ok=True)
    d = compute()
    fileio.write_json(p, d)
    return json.loads(fileio.dumps(d))
