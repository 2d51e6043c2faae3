"""The `compare --json` key paths (docs/design.md, Metrics), shared by the scene checker and the
metrics."""

STATS = ("p50", "p95", "p99", "max", "mean")
DEPTH_GROUPS = ("depth", "depth_voxels", "depth_interior", "depth_silhouette")

UPPER_BOUNDED = frozenset(
    [f"{g}.{s}" for g in DEPTH_GROUPS for s in STATS]
    + [f"normal_deg.{s}" for s in ("p50", "p95", "p99", "max")]
    + ["mask.false_hit", "mask.false_miss", "mask.mismatch_fraction", "stepped_through"]
    + [f"steps.{s}" for s in ("mean", "p50", "p99", "max")]
    + [f"uv.texels.{s}" for s in ("p50", "p99", "max")]
    + ["shadow.disagreement", "shadow.false_lit"]
)
ALL = UPPER_BOUNDED | {"mask.iou", "color.psnr", "color.ssim", "shadow.agreement", "shadow.acne"}


# The metrics of a lit scene's shading (shadows, texture coordinates, colour): a backend that
# renders geometry only (the method table's ``lit``) is not judged on them.
LIT_GROUPS = ("color", "shadow", "uv")


def is_lit(key: str) -> bool:
    return key.split(".")[0] in LIT_GROUPS


def bound_key_error(key: str) -> str | None:
    """Why `key` cannot take an upper bound (None where it can): an unknown key with the nearest
    valid one, a group rather than a value, or a higher-is-better metric."""
    if key in UPPER_BOUNDED:
        return None
    import difflib

    if key in ALL:
        return "not a metric that takes an upper bound (higher is better; bound mask.mismatch_fraction instead)"
    groups = {k.split(".")[0] for k in UPPER_BOUNDED if "." in k}
    if key in groups:
        members = sorted(k for k in UPPER_BOUNDED if k.startswith(key + "."))
        return f"a group of metrics, not one; bound one of {', '.join(members)}"
    near = difflib.get_close_matches(key, sorted(UPPER_BOUNDED), n=1, cutoff=0.5)
    return (
        f"not a compare metric that takes an upper bound{f' (did you mean {near[0]!r}?)' if near else ''}; "
        f"valid keys: {', '.join(sorted(UPPER_BOUNDED))}"
    )
