"""`Frame`: the one currency between renderers and consumers (docs/design.md, Frame file)."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import fileio
from .errors import InputError

FORMAT_VERSION = 1
MISS, HIT, BUDGET, INSIDE, INVALID = range(5)
STATUS_NAMES = ("MISS", "HIT", "BUDGET", "INSIDE", "INVALID")
# A mesh reference's `truth` per pixel (docs/design.md, Truth classes): no hit; certified depth;
# the mesh's depth only (not certified); f's first hit and the mesh's disagree; the mesh is the
# surface.
NO_HIT, CERTIFIED, MESH_ONLY, DISAGREE, EXACT = range(5)
TRUTH_NAMES = ("no_hit", "certified", "mesh_only", "disagree", "exact")


@dataclass
class Frame:
    """A rendered frame.

    Attributes
    ----------
    depth : (H, W) float32, or float64 in mesh references (certified depth)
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
        Optional arrays, by the table `OPTIONAL` (t_end, color, shadow, uv, uv_fallback, and for mesh
        references normal_face, depth_mesh, truth, depth_error_bound); nothing else.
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
        out = {
            "depth": self.depth.astype(_depth_dtype(self.depth)),
            "hit": self.hit,
            "status": self.status.astype(np.uint8),
            "normal": self.normal.astype(np.float32),
            "steps": self.steps.astype(np.int32),
            "meta": np.array(fileio.dumps(meta)),
        }
        out.update(
            {
                k: np.asarray(v).astype(_kept_dtype(k, np.asarray(v))) if k in OPTIONAL else v
                for k, v in self.extra.items()
            }
        )
        return out

    def save(self, path: str | Path) -> None:
        """Write the Frame file atomically."""
        fileio.write_npz(path, self.arrays())

    def check(self, src: str = "frame") -> "Frame":
        """`InputError` (naming `src` and the key) unless every array has its dtype kind, shape and
        range (docs/design.md, Frame file): status 0..4; depth real, finite and >= 0 where HIT,
        >= 0 or +inf elsewhere; normals finite where HIT; steps >= 0.  Returns the frame."""
        H, W = self.shape
        if self.status.shape != (H, W):
            raise InputError(src, "status", f"expected shape {(H, W)}, got {self.status.shape}")
        hit = self.hit
        depth = self.depth
        bad = (hit & ~np.isfinite(depth)) | ~(depth >= 0)  # NaN fails >= 0; +inf passes it
        if bad.any():
            y, x = np.argwhere(bad)[0]
            raise InputError(
                src,
                "depth",
                f"{int(bad.sum())} pixels out of range (first at row {y}, column {x}: "
                f"{depth[y, x]!r}, status {STATUS_NAMES[self.status[y, x]]}); a hit needs a finite t >= 0, "
                "a non-hit t >= 0 or +inf",
            )
        if self.normal.shape != (H, W, 3):
            raise InputError(src, "normal", f"expected shape {(H, W, 3)}, got {self.normal.shape}")
        if not np.isfinite(self.normal[hit]).all():
            raise InputError(src, "normal", "non-finite normal on a HIT pixel")
        from .tolerances import NORMAL_UNIT_TOL

        length = np.linalg.norm(self.normal[hit].astype(np.float64), axis=-1)
        off = np.abs(length - 1) > NORMAL_UNIT_TOL
        if off.any():
            y, x = np.argwhere(hit)[np.argmax(off)]
            raise InputError(
                src,
                "normal",
                f"{int(off.sum())} HIT pixels have normals that are not unit within "
                f"{NORMAL_UNIT_TOL:g} (lengths {length[off].min():.6g}..{length[off].max():.6g}; first at "
                f"row {y}, column {x}: {np.linalg.norm(self.normal[y, x]):.6g}): store unit normals, "
                "n / np.linalg.norm(n, axis=-1, keepdims=True), in float32",
            )
        if self.steps.shape != (H, W):
            raise InputError(src, "steps", f"expected shape {(H, W)}, got {self.steps.shape}")
        if (self.steps < 0).any():
            raise InputError(src, "steps", "negative step counts")
        for k, a in self.extra.items():
            if k not in OPTIONAL:
                raise InputError(
                    src, k, f"not a Frame key (known optional ones: {', '.join(OPTIONAL)})"
                )
            tail = OPTIONAL[k][0]
            if (
                a.shape[:2] != (H, W)
                or (tail is None and a.ndim != 3)
                or (tail is not None and a.shape[2:] != tail)
            ):
                want = f"({H}, {W}, n)" if tail is None else str((H, W) + tail)
                raise InputError(src, k, f"expected shape {want}, got {a.shape}")
        self._check_truth(src)
        return self

    def _check_truth(self, src: str) -> None:
        """A mesh reference's classes are 0..4, and where it says certified or exact its error
        bound is a finite number >= 0: a NaN or infinite bound there is a damaged file (judged as
        it is, every depth metric would be left out), refused naming the key."""
        truth, bound = self.extra.get("truth"), self.extra.get("depth_error_bound")
        if truth is None:
            return
        if (truth > EXACT).any():
            raise InputError(
                src,
                "truth",
                f"classes are 0..{EXACT} ({', '.join(TRUTH_NAMES)}); got {truth.max()}",
            )
        if bound is None:
            return
        with np.errstate(invalid="ignore"):
            bad = np.isin(truth, (CERTIFIED, EXACT)) & ~(np.isfinite(bound) & (bound >= 0))
        if bad.any():
            y, x = np.argwhere(bad)[0]
            raise InputError(
                src,
                "depth_error_bound",
                f"{int(bad.sum())} pixels that `truth` says are {TRUTH_NAMES[truth[y, x]]} have no "
                f"finite bound >= 0 (first at row {y}, column {x}: {bound[y, x]!r}): the reference "
                "is damaged; rebuild it (`sdfbench reference`)",
            )

    @classmethod
    def load(cls, path: str | Path) -> "Frame":
        """Read a Frame file (ours or another renderer's), checking keys, dtypes, shapes and value
        ranges (`check`); a frame with ``hit`` and no ``status`` gets its status from ``hit``."""
        src = str(path)
        # the members' headers first: a regular file of bounded size, no object arrays, no image
        # over MAX_PIXELS, the declared bytes bounded, before anything is inflated
        headers = fileio.npz_headers(path, "frame file", max_pixels=fileio.MAX_PIXELS)
        try:
            z = np.load(path, allow_pickle=False)
        except Exception as e:  # noqa: BLE001
            raise InputError(
                src, "", f"not a readable .npz frame file ({type(e).__name__}: {e})"
            ) from None
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise InputError(
                src, "", "a single array (.npy), not a .npz frame file with depth, status, normal"
            )
        with z:
            read = functools.partial(_member, z, src)
            for k in ("depth", "normal"):
                if k not in z:
                    raise InputError(src, k, "required array is missing")
            depth = _read_depth(read, src)
            status = _read_status(z, read, headers, src)
            normal = _read_normal(read, src)
            steps = read("steps", "iu", 2) if "steps" in z else np.zeros(depth.shape, np.int32)
            meta = _read_meta(read, src) if "meta" in z else {}
            extra = {
                k: (a := read(k, kinds)).astype(_kept_dtype(k, a))
                for k, (_, kinds, _) in OPTIONAL.items()
                if k in z
            }
        with np.errstate(invalid="ignore"):
            fr = cls(
                depth=depth.astype(_depth_dtype(depth)),
                status=status.astype(np.uint8),
                normal=normal.astype(np.float32),
                steps=steps.astype(np.int32),
                meta=meta,
                extra=extra,
            )
        return fr.check(src)


def _member(z, src: str, key: str, kinds: str, ndim: int | None = None) -> np.ndarray:
    """Member `key` of the open npz `z` (file `src`): of a dtype kind in `kinds`, with `ndim`
    dimensions where given; else `InputError` naming the file and the key."""
    try:
        a = z[key]
    except Exception as e:  # noqa: BLE001 (a damaged member: CRC, truncation, pickled object)
        raise InputError(src, key, f"cannot be read ({type(e).__name__}: {e})") from None
    if a.dtype.kind not in kinds:
        raise InputError(src, key, f"expected {_KIND_WORDS[kinds]}, got dtype {a.dtype}")
    if ndim is not None and a.ndim != ndim:
        raise InputError(src, key, f"expected {ndim} dimensions, got shape {a.shape}")
    return a


def _read_depth(read, src: str) -> np.ndarray:
    """A frame file's ``depth``: a non-empty 2-D array of at least 32 bits."""
    depth = read("depth", "fiu", 2)
    if depth.size == 0:
        raise InputError(src, "depth", "empty frame")
    if depth.dtype.itemsize < 4:
        raise InputError(
            src,
            "depth",
            f"dtype {depth.dtype}: a {8 * depth.dtype.itemsize}-bit depth is "
            "quantised coarser than the errors being judged (float16: 1e-3 relative); store "
            "float32 or float64 t",
        )
    return depth


def _read_status(z, read, headers: dict, src: str) -> np.ndarray:
    """A frame file's ``status`` codes, or a status made from its ``hit`` mask (a foreign frame
    may have only that)."""
    if "status" in headers and headers["status"][1] == np.bool_:  # from the header: read once
        raise InputError(
            src,
            "status",
            "a bool array: status holds the codes 0..4 "
            f"({', '.join(f'{i} {n}' for i, n in enumerate(STATUS_NAMES))}); give a bool "
            "mask as `hit` instead",
        )
    if "status" in z:
        status = read("status", "iu", 2)
        if status.size and (status.min() < 0 or status.max() > INVALID):
            raise InputError(
                src,
                "status",
                f"values {status.min()}..{status.max()}; expected 0..4 "
                f"({', '.join(f'{i} {n}' for i, n in enumerate(STATUS_NAMES))})",
            )
        return status
    if "hit" in z:  # a foreign frame with a mask only (bool, or integers 0 and 1)
        hit = read("hit", "biu", 2)
        if hit.dtype.kind != "b" and hit.size and not np.isin(hit, (0, 1)).all():
            raise InputError(
                src,
                "hit",
                f"integer values {hit.min()}..{hit.max()}; a hit mask holds 0 and 1 (or booleans)",
            )
        return np.where(hit.astype(bool), HIT, MISS)
    raise InputError(src, "status", "required array is missing (or give a bool `hit` mask)")


def _read_normal(read, src: str) -> np.ndarray:
    """A frame file's ``normal``: floating point of at least 32 bits (never renormalised)."""
    normal = read("normal", "fiu", 3)
    if normal.dtype.kind in "iu" or normal.dtype.itemsize < 4:
        raise InputError(
            src,
            "normal",
            f"dtype {normal.dtype}: an {'8-bit' if normal.dtype.itemsize == 1 else 'integer or half-float'} "
            "dump of normals is not unit to 1e-3; decode it (8-bit: n / 127.5 - 1), renormalise "
            "(n / np.linalg.norm(n, axis=-1, keepdims=True)) and store float32: sdfbench never "
            "renormalises silently",
        )
    return normal


def _read_meta(read, src: str) -> dict:
    """A frame file's ``meta``: a JSON object in a string array (bounded nesting)."""
    m = read("meta", "US")
    meta = fileio.loads_json(str(m[()] if m.ndim == 0 else m), src, "meta")
    if not isinstance(meta, dict):
        raise InputError(src, "meta", f"expected a JSON object, got {type(meta).__name__}")
    return meta


# Optional arrays a Frame file may carry: name -> (shape after (H, W), accepted dtype kinds).
# Optional arrays of a Frame file (docs/design.md, Frame file), the one table `load`, `check` and
# `arrays` read: name -> (shape after (H, W): None for any one trailing axis, accepted dtype kinds,
# the dtype it is kept in).
OPTIONAL = {
    "t_end": ((), "fiu", np.float32),  # last ray parameter known to be outside
    "color": ((3,), "fiu", np.float32),  # shaded linear RGB
    "shadow": (None, "iu", np.uint8),  # per light: 0 lit, 1 shadow, 2 undecided
    "uv": ((2,), "fiu", np.float32),  # texture coordinates
    "uv_fallback": ((), "b", np.bool_),  # uv from the nearest helper point
    "normal_face": ((3,), "fiu", np.float32),  # mesh references: the triangle's normal
    "depth_mesh": ((), "fiu", np.float32),  # mesh references: Embree's hit on the mesh
    "shadow_judged": (None, "b", np.bool_),  # lit references, per light: hit, off the shadow
    # boundary and off the terminator band
    "truth": ((), "iu", np.uint8),  # mesh references: certification class
    "depth_error_bound": ((), "fiu", np.float32),  # mesh references: the depth's error bound
}


def _kept_dtype(key: str, a: np.ndarray):
    """The dtype an optional array is kept in: the table's, except that t_end, like depth, stays
    float64 where it is float64 (a double trace)."""
    return _depth_dtype(a) if key == "t_end" else OPTIONAL[key][2]


def _depth_dtype(depth: np.ndarray):
    """float64 stays float64 (certified references); every other depth is kept as float32."""
    return np.float64 if depth.dtype == np.float64 else np.float32


_KIND_WORDS = {
    "fiu": "real numbers",
    "iu": "integers",
    "b": "booleans",
    "biu": "booleans or 0 and 1",
    "US": "a JSON string",
}
