"""`Frame`: the one currency between renderers and consumers (DESIGN.md, Frame file)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import fileio
from .errors import InputError

FORMAT_VERSION = 1
MISS, HIT, BUDGET, INSIDE, INVALID = range(5)
STATUS_NAMES = ("MISS", "HIT", "BUDGET", "INSIDE", "INVALID")


@dataclass
class Frame:
    """A rendered frame.

    Attributes
    ----------
    depth : (H, W) float32
        Ray parameter t of the first hit; +inf where there is none.
    status : (H, W) uint8
        MISS, HIT, BUDGET, INSIDE or INVALID (0..4).
    normal : (H, W, 3) float32
        Unit outward normal of the smooth surface; 0 where there is no hit.
    steps : (H, W) int32
        Evaluations of f or of the grid on the primary ray (normals excluded); 0 for meshes.
    meta : dict
        JSON-able information: format_version, scene, method, parameters, device, timings.
    extra : dict of str -> ndarray
        Optional arrays: ``normal_face`` (H, W, 3) float32, ``depth_error_bound`` (H, W) float32.
    """

    depth: np.ndarray
    status: np.ndarray
    normal: np.ndarray
    steps: np.ndarray
    meta: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    @property
    def hit(self) -> np.ndarray:
        return self.status == HIT

    @property
    def shape(self) -> tuple[int, int]:
        return self.depth.shape

    def status_counts(self) -> dict[str, int]:
        c = np.bincount(self.status.ravel(), minlength=len(STATUS_NAMES))
        return {n: int(c[i]) for i, n in enumerate(STATUS_NAMES)}

    def arrays(self) -> dict[str, np.ndarray]:
        meta = {"format_version": FORMAT_VERSION, **self.meta}
        out = {"depth": self.depth.astype(np.float32), "hit": self.hit,
               "status": self.status.astype(np.uint8), "normal": self.normal.astype(np.float32),
               "steps": self.steps.astype(np.int32), "meta": np.array(fileio.dumps(meta))}
        out.update({k: v for k, v in self.extra.items()})
        return out

    def save(self, path: str | Path) -> None:
        """Write the Frame file atomically."""
        fileio.write_npz(path, self.arrays())

    @classmethod
    def load(cls, path: str | Path) -> "Frame":
        """Read a Frame file (ours or another renderer's), checking keys, dtypes and shapes."""
        src = str(path)
        try:
            z = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            raise InputError(src, "", "no such frame file") from None
        except Exception as e:  # noqa: BLE001
            raise InputError(src, "", f"not a readable .npz frame file ({e})") from None
        with z:
            for k in ("depth", "status", "normal"):
                if k not in z:
                    raise InputError(src, k, "required array is missing")
            depth = z["depth"].astype(np.float32)
            if depth.ndim != 2:
                raise InputError(src, "depth", f"expected shape (H, W), got {depth.shape}")
            H, W = depth.shape
            status = z["status"]
            if status.shape != (H, W) or status.dtype.kind not in "ui" or status.max(initial=0) > 4:
                raise InputError(src, "status", "expected (H, W) integers 0..4")
            normal = z["normal"].astype(np.float32)
            if normal.shape != (H, W, 3):
                raise InputError(src, "normal", f"expected shape ({H}, {W}, 3), got {normal.shape}")
            steps = z["steps"].astype(np.int32) if "steps" in z else np.zeros((H, W), np.int32)
            meta = {}
            if "meta" in z:
                try:
                    meta = json.loads(str(z["meta"][()]))
                except ValueError:
                    raise InputError(src, "meta", "not JSON") from None
            extra = {k: z[k] for k in ("normal_face", "depth_error_bound") if k in z}
        return cls(depth=depth, status=status.astype(np.uint8), normal=normal, steps=steps,
                   meta=meta, extra=extra)
