"""The `compare --json` key paths (DESIGN.md), shared by the scene checker and the metrics."""

STATS = ("p50", "p95", "p99", "max", "mean")
DEPTH_GROUPS = ("depth", "depth_voxels", "depth_interior", "depth_silhouette")

UPPER_BOUNDED = frozenset(
    [f"{g}.{s}" for g in DEPTH_GROUPS for s in STATS]
    + [f"normal_deg.{s}" for s in ("p50", "p95", "p99", "max")]
    + ["mask.false_hit", "mask.false_miss", "mask.mismatch_fraction", "stepped_through"]
    + [f"steps.{s}" for s in ("mean", "p50", "p99", "max")]
    + [f"uv.texels.{s}" for s in ("p50", "p99", "max")]
)
ALL = UPPER_BOUNDED | {"mask.iou", "color.psnr", "color.ssim", "shadow.agreement", "shadow.acne"}
