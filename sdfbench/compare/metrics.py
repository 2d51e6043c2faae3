"""Comparing a test frame with a reference frame: the `compare --json` metrics (docs/design.md,
Metrics).

Formulas (all over pixels of one image, H x W):

- ``depth``: statistics of |t_test - t_ref| over pixels HIT in both where the reference's depth
  is certified (it has a finite bound), scene units;
  ``depth_voxels``: the same divided by the reference voxel h;
- ``depth_silhouette`` / ``depth_interior``: the same split by whether the pixel lies within one
  pixel (8-neighbourhood) of a reference depth discontinuity: a neighbour with a different hit
  state or with |t - t_nbr| > SILHOUETTE_JUMP_VOXELS * h + SILHOUETTE_JUMP_REL * t;
- ``normal_deg``: angle between the unit normals, degrees, over pixels HIT in both;
- ``mask``: false_hit = test HIT, reference not; false_miss = reference HIT, test not;
  mismatch_fraction = (false_hit + false_miss) / (H W); iou = |both| / |either|;
- ``stepped_through``: fraction of reference hits where the test went through the surface: its
  hit, or its ``t_end`` where it has no hit, lies beyond the reference's hit by more than the
  larger of the test's eps / |n . d| (d from the camera in the reference's meta) and the
  reference's bound (without that camera or the test's eps, a foreign frame: 2 h + the bound;
  ``stepped_through_rule`` says which); ``stalled``: the fraction whose non-hit (MISS, BUDGET)
  ended short of it.  A test without ``t_end`` has both null (its non-hits are unknown), never a
  count; ``stepped_through_hits`` counts its hits past the reference all the same;
- ``steps``: mean, p50, p99, max of the test's evaluations per ray, over the rays that evaluated
  f at all (a ray that misses the bounds costs nothing and is left out; `render` prints the same);
- ``reference_error``: p99 and max of the reference's depth_error_bound over its certified pixels
  HIT in both (a finite bound), ``certified_fraction``: the reference's certified hits over all
  its hits and the pixels it leaves out (truth 2 and 3: whether it hits there is not known), and
  the count of ``uncertified`` ones (every metric leaves those out: nothing is known there); the
  checks of depth, normals, mask and stepped-through say "cannot judge" below 99%;
- ``mesh_error``: the statistics of ``depth`` for the reference's own mesh, |depth_mesh - depth|,
  over the same certified pixels: what a mesh renderer at the reference's resolution would score;
- pixels of truth class 3 (the mesh and f disagree on the first surface: ``pixels.excluded``) and
  class 2 (nothing certified, so not even the hit state is known: ``pixels.uncertain``) are left
  out of every metric, the mask included; ``status``: counts per status.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import pinhole
from ..errors import InputError
from ..frame import BUDGET, DISAGREE, MESH_ONLY, MISS, Frame
from ..stats import stats

SILHOUETTE_JUMP_VOXELS = 4.0
SILHOUETTE_JUMP_REL = 0.01


def silhouette_mask(ref: Frame, h: float) -> np.ndarray:
    """(H, W) bool: pixels within one pixel of a reference depth discontinuity."""
    hit = ref.hit
    t = np.where(hit, ref.depth.astype(float), 0.0)
    H, W = hit.shape
    pad_t = np.pad(t, 1, mode="edge")
    pad_h = np.pad(hit, 1, mode="edge")
    out = np.zeros((H, W), bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dx == dy == 0:
                continue
            nt = pad_t[1 + dy : 1 + dy + H, 1 + dx : 1 + dx + W]
            nh = pad_h[1 + dy : 1 + dy + H, 1 + dx : 1 + dx + W]
            jump = np.abs(t - nt) > SILHOUETTE_JUMP_VOXELS * h + SILHOUETTE_JUMP_REL * np.abs(t)
            out |= (nh != hit) | (hit & nh & jump)
    return out


@dataclass
class Metrics:
    data: dict

    def to_dict(self) -> dict:
        return self.data

    def get(self, path: str):
        """A metric by its dotted key path, e.g. ``"depth_voxels.p99"``."""
        v = self.data
        for part in path.split("."):
            if v is None:  # a group the frames do not have (shadows of an unlit scene): no data
                return None
            v = v[part]
        return v

    def table(self) -> str:
        """Human-readable summary."""
        d = self.data
        lines = []

        def row(name, s, unit=""):
            vals = "  ".join(f"{k} {_fmt(v)}" for k, v in s.items())
            lines.append(f"{name:<18}{vals}{unit}")

        for g in ("depth", "depth_voxels", "depth_interior", "depth_silhouette"):
            row(g, d[g], "" if g == "depth_voxels" else "  (scene units)" if g == "depth" else "")
        row("normal_deg", d["normal_deg"])
        m = d["mask"]
        lines.append(
            f"{'mask':<18}false_hit {m['false_hit']}  false_miss {m['false_miss']}  "
            f"mismatch {m['mismatch_fraction']:.4%}  iou {_fmt(m['iou'])}"
        )
        if d["stepped_through"] is None:
            lines.append(
                f"{'stepped_through':<18}{d['stepped_through_hits']} hits past the reference; "
                "non-hits unknown (the frame has no t_end)"
            )
        else:
            lines.append(
                f"{'stepped_through':<18}{d['stepped_through']:.4%} ({d['stepped_through_count']} px)  "
                f"stalled {d['stalled']:.4%} ({d['stalled_count']} px)"
            )
        row("steps", d["steps"])
        row(
            "reference_error",
            {k: d["reference_error"][k] for k in ("p99", "max")},
            "  (scene units)",
        )
        if d["mesh_error"] is not None:
            row(
                "mesh_error",
                {k: d["mesh_error"][k] for k in ("p50", "p99", "max")},
                "  (the reference's own mesh)",
            )
        st = d["status"]
        lines.append(
            f"{'status test':<18}" + "  ".join(f"{k} {v}" for k, v in st["test"].items() if v)
        )
        lines.append(
            f"{'status reference':<18}"
            + "  ".join(f"{k} {v}" for k, v in st["reference"].items() if v)
        )
        return "\n".join(lines)


def _fmt(v):
    return "-" if v is None else f"{v:.4g}"


def pixel_errors(test: Frame, ref: Frame) -> tuple[np.ndarray, np.ndarray]:
    """The per-pixel errors every metric, heatmap and check is built from (one formula each).

    Returns
    -------
    depth : (H, W) float64
        |t_test - t_ref| in scene units where both hit, NaN elsewhere.
    normal_deg : (H, W) float64
        The angle between the two normals in degrees where both hit, NaN elsewhere.
    """
    both = test.hit & ref.hit
    with np.errstate(invalid="ignore"):  # inf - inf off the common hits, masked
        depth = np.where(both, np.abs(test.depth.astype(float) - ref.depth.astype(float)), np.nan)
    cos = np.clip(np.sum(test.normal.astype(float) * ref.normal.astype(float), -1), -1, 1)
    return depth, np.where(both, np.degrees(np.arccos(cos)), np.nan)


def reference_voxel(ref: Frame, voxel: float | None = None, src: str = "reference") -> float:
    """The length that depth errors are counted in voxels of: `voxel` if given, else the
    reference's own (its ``meta``), else `InputError` (a foreign reference names none: give it)."""
    h = voxel if voxel is not None else ref.meta.get("voxel")
    if h is None:
        raise InputError(
            src,
            "meta.voxel",
            "the reference names no voxel size (a foreign frame?); give --voxel H",
        )
    if isinstance(h, bool) or not isinstance(h, (int, float)) or not np.isfinite(h) or h <= 0:
        raise InputError(
            src,
            "meta.voxel" if voxel is None else "--voxel",
            f"expected a positive number, got {h!r}",
        )
    return float(h)


def check_pair(test: Frame, ref: Frame, test_src: str = "test", ref_src: str = "reference") -> None:
    """`InputError` unless both frames are valid (`Frame.check`) and of one scene and size."""
    test.check(test_src)
    ref.check(ref_src)
    if test.shape != ref.shape:
        (h, w), (rh, rw) = test.shape, ref.shape
        raise InputError(
            test_src,
            "depth",
            f"frame is {w}x{h}, the reference {rw}x{rh}: render the test with "
            f"--size {rw}x{rh} (in Python: size=({rw}, {rh})), or build the reference with --size {w}x{h} "
            f"(sdf_reference(scene, size=({w}, {h})))",
        )
    a, b = test.meta.get("scene_hash"), ref.meta.get("scene_hash")
    if a and b and a != b:
        raise InputError(
            test_src,
            "meta.scene_hash",
            f"frame of scene {test.meta.get('scene', '?')!r} ({a}), "
            f"the reference of {ref.meta.get('scene', '?')!r} ({b}): compare frames of one scene "
            "(rebuild the reference with `sdfbench reference SCENE`)",
        )


MIN_COS = 1e-3  # |n . d| floor in eps / |n . d| (a ray exactly along the surface)


def _through_tolerance(
    test: Frame, ref: Frame, h: float, bound: np.ndarray
) -> tuple[np.ndarray, str]:
    """How far past the reference's hit a test may end and not have stepped through: the larger
    of the test's eps / |n . d| (eps * t for eps_mode relative) and the reference's bound, with
    d from the camera the reference records; without that camera or the test's eps (a foreign
    frame), 2 h + the bound."""
    cam, params = ref.meta.get("camera"), test.meta.get("params") or {}
    eps = params.get("eps")
    # the test frame's own depth quantisation: one spacing of its depth's dtype (and its t_end's) at
    # the reference's t: a unit sphere 1e4 away stored in float32 is quantised to about 1e-3, far
    # above eps, and the closed form rounded to float32 was flagged on 1284 pixels without it
    t_ref = np.where(np.isfinite(ref.depth), np.abs(ref.depth.astype(float)), 0.0)
    t_end = test.extra.get("t_end")
    coarsest = max(
        (np.dtype(a.dtype) for a in (test.depth, t_end) if a is not None and a.dtype.kind == "f"),
        key=lambda dt: np.finfo(dt).eps,
        default=np.dtype(np.float64),
    )
    bound = bound + np.spacing(t_ref.astype(coarsest)).astype(float)
    if not cam or not isinstance(eps, (int, float)) or isinstance(eps, bool):
        return 2 * h + bound, "2 h + reference bound + the test's depth quantisation"
    H, W = ref.shape
    d = pinhole.directions(cam["eye"], cam["target"], cam["up"], cam["fov_y"], (W, H))
    cos = np.abs(np.sum(ref.normal.astype(float) * d, -1))
    with np.errstate(invalid="ignore"):
        e = (
            eps * np.where(np.isfinite(ref.depth), ref.depth, 0)
            if params.get("eps_mode") == "relative"
            else eps
        )
    return np.maximum(
        e / np.maximum(cos, MIN_COS), bound
    ), "max(eps / |n.d|, reference bound + the test's depth quantisation)"


def _through_and_stalled(test: Frame, ref: Frame, rh, th, ahead, tol):
    """(stepped through, stalled) masks over the reference's hits (docs/design.md, Metrics): a hit
    past the reference's by more than `tol`, or a non-hit whose t_end is; a non-hit (MISS, BUDGET)
    that ended short of it.  Without the test's t_end its non-hits are unknown: (None, None)."""
    beyond_hit = rh & th & (np.where(rh & th, ahead, 0) > tol)
    if "t_end" not in test.extra:
        return None, None
    non = rh & ~th & ((test.status == MISS) | (test.status == BUDGET))
    with np.errstate(invalid="ignore"):
        past = test.extra["t_end"].astype(float) - ref.depth.astype(float) > tol
    return beyond_hit | (non & past), non & ~past


def shadow_metrics(test: Frame, ref: Frame, both: np.ndarray) -> dict | None:
    """The test's shadow mask against the reference's (Embree occlusion) over the pixels hit in
    both where the reference judges its own (`shadow_judged`: off shadow boundaries and the
    terminator band), every light pooled: agreement (undecided counts as disagreement), acne (lit
    in the reference, in shadow in the test, over the reference's lit pixels), undecided.  None
    unless both frames carry shadows."""
    a, b, j = test.extra.get("shadow"), ref.extra.get("shadow"), ref.extra.get("shadow_judged")
    if a is None or b is None or j is None or a.shape != b.shape:
        return None
    m = j & both[..., None]
    n = int(m.sum())
    lit = m & (b == 0)
    # the upper-bounded forms ([expect] bounds): disagreement = 1 - agreement (undecided counts),
    # false_lit = lit in the test where the reference is in shadow (a march that stepped over an
    # occluder: the wrong answer, not a missing one), both over the judged pixels
    return {
        "disagreement": float(np.mean(a[m] != b[m])) if n else None,
        "false_lit": float(np.sum(m & (b == 1) & (a == 0)) / n) if n else None,
        "agreement": float(np.mean(a[m] == b[m])) if n else None,
        "judged": n,
        "acne": float(np.sum(lit & (a == 1)) / max(int(lit.sum()), 1)) if lit.any() else None,
        "undecided": int(np.sum(both[..., None] & (a == 2))),
    }


def uv_metrics(test: Frame, ref: Frame, both: np.ndarray) -> dict | None:
    """The test's texture coordinates against the reference's over the pixels hit in both where
    neither fell back (`uv_fallback`): each pixel's error is the larger of |du| (the shorter way
    round: u wraps) and |dv|, in uv units and in texels of the reference's texture (meta
    ``uv_texels``, its image's width and height or the checker's squares); and the fallback counts
    over the pixels hit in both.  None unless both frames carry uv."""
    a, b = test.extra.get("uv"), ref.extra.get("uv")
    if a is None or b is None:
        return None
    fa = test.extra.get("uv_fallback", np.zeros(test.shape, bool))
    fb = ref.extra.get("uv_fallback", np.zeros(ref.shape, bool))
    m = both & ~fa & ~fb
    d = np.abs(a[m].astype(np.float64) - b[m])
    d[:, 0] = np.minimum(d[:, 0], 1.0 - d[:, 0])
    w, h = ref.meta.get("uv_texels") or (1, 1)
    return {
        "uv": stats(d.max(-1), ("p50", "p99", "max")),
        "texels": stats(np.maximum(d[:, 0] * w, d[:, 1] * h), ("p50", "p99", "max")),
        "pixels": int(m.sum()),
        "fallback_test": int(np.sum(both & fa)),
        "fallback_reference": int(np.sum(both & fb)),
    }


def color_metrics(test: Frame, ref: Frame, both: np.ndarray) -> dict | None:
    """PSNR and SSIM (scikit-image, linear RGB, data_range 1) of the test's `color` against the
    reference's over the pixels hit in both; None unless both frames are shaded.  SSIM is the mean
    of its map over those pixels (its 7 x 7 windows reach the background at silhouettes)."""
    a, b = test.extra.get("color"), ref.extra.get("color")
    if a is None or b is None or not both.any():
        return None
    from skimage.metrics import structural_similarity

    a, b = a.astype(np.float64), b.astype(np.float64)
    mse = float(np.mean((a[both] - b[both]) ** 2))
    _, smap = structural_similarity(a, b, channel_axis=-1, data_range=1.0, full=True)
    return {
        "psnr": 10 * math.log10(1.0 / mse) if mse > 0 else None,
        "identical": mse == 0,
        "ssim": float(smap[both].mean()),
        "pixels": int(both.sum()),
    }


def compare(test: Frame, ref: Frame, *, voxel: float | None = None) -> Metrics:
    """Metrics of `test` against `ref`: frames of one scene and size (`check_pair`), voxel size
    from `voxel` or the reference (`reference_voxel`).  A reference without `depth_error_bound`
    (a foreign frame) has an unknown error: ``reference_error`` is None then, never 0."""
    check_pair(test, ref)
    h = reference_voxel(ref, voxel)
    # a pixel where f's first hit and the mesh's disagree (truth 3), or where nothing is certified
    # (truth 2: whether the reference hits there is not known either), is left out of every metric
    truth = ref.extra.get("truth")
    judged = (
        ~np.isin(truth, (MESH_ONLY, DISAGREE)) if truth is not None else np.ones(ref.shape, bool)
    )
    th, rh = test.hit & judged, ref.hit & judged
    both = th & rh
    err, ang = pixel_errors(test, ref)
    with np.errstate(invalid="ignore"):  # inf - inf off the common hits, masked below
        ahead = test.depth.astype(float) - ref.depth.astype(float)
    sil = silhouette_mask(ref, h)
    known = "depth_error_bound" in ref.extra
    bound = ref.extra["depth_error_bound"].astype(float) if known else np.zeros(ref.shape)
    # depth is judged where the reference's depth has a bound (all pixels of a reference without one)
    certified = both & np.isfinite(bound)
    # the reference's hits, the pixels left out (classes 2 and 3) among them: what could be judged
    ref_all = ref.hit | (~judged)
    ref_certified = ref.hit & judged & np.isfinite(bound)
    tol, rule = _through_tolerance(test, ref, h, np.where(np.isfinite(bound), bound, 0))
    through, stalled = _through_and_stalled(test, ref, rh, th, ahead, tol)
    n_ref = max(int(rh.sum()), 1)
    fh, fm = int(np.sum(th & ~rh)), int(np.sum(~th & rh))
    either = int(np.sum(th | rh))
    mesh = ref.extra.get("depth_mesh")
    with np.errstate(invalid="ignore"):  # inf - inf off the hits, masked
        mesh_err = (
            np.abs(mesh.astype(float) - ref.depth.astype(float))[certified]
            if mesh is not None
            else None
        )
    data = {
        "depth": stats(err[certified]),
        "depth_voxels": stats(err[certified] / h),
        "depth_interior": stats(err[certified & ~sil]),
        "depth_silhouette": stats(err[certified & sil]),
        "normal_deg": stats(ang[both], ("p50", "p95", "p99", "max")),
        "mask": {
            "false_hit": fh,
            "false_miss": fm,
            "mismatch_fraction": (fh + fm) / th.size,
            "iou": (int(both.sum()) / either) if either else None,
        },
        "stepped_through": None if through is None else int(through.sum()) / n_ref,
        "stepped_through_count": None if through is None else int(through.sum()),
        "stalled": None if stalled is None else int(stalled.sum()) / n_ref,
        "stalled_count": None if stalled is None else int(stalled.sum()),
        "stepped_through_hits": int(np.sum(both & (np.where(both, ahead, 0) > tol))),
        "stepped_through_rule": rule,
        "budget_count": int(np.sum(test.status == BUDGET)),
        "status": {"test": test.status_counts(), "reference": ref.status_counts()},
        "steps": stats(
            test.steps[test.steps > 0] if np.any(test.steps > 0) else np.zeros(0),
            ("mean", "p50", "p99", "max"),
        ),
        "reference_error": _reference_error(bound[certified], ref_all, ref_certified)
        if known
        else {
            "p99": None,
            "max": None,
            "certified_fraction": None,
            "uncertified": None,
            "unknown": True,
        },
        "mesh_error": stats(mesh_err) if mesh_err is not None else None,
        "color": color_metrics(test, ref, both),
        "shadow": shadow_metrics(test, ref, both),
        "uv": uv_metrics(test, ref, both),
        "voxel": h,
        "pixels": {
            "both_hit": int(both.sum()),
            "silhouette": int(np.sum(both & sil)),
            "excluded": int(np.sum(truth == DISAGREE)) if truth is not None else 0,
            "uncertain": int(np.sum(truth == MESH_ONLY)) if truth is not None else 0,
        },
    }
    return Metrics(data)


def _reference_error(rb: np.ndarray, ref_all: np.ndarray, ref_certified: np.ndarray) -> dict:
    """``reference_error`` of a reference with bounds: their p99 and max over the judged pixels
    (`rb`), and the fraction of the reference's hits (`ref_all`) that are certified."""
    return {
        "p99": stats(rb, ("p99",))["p99"],
        "max": stats(rb, ("max",))["max"],
        "certified_fraction": int(ref_certified.sum()) / max(int(ref_all.sum()), 1),
        "uncertified": int(np.sum(ref_all & ~ref_certified)),
    }
