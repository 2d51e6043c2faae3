"""Accuracy checks for pytest and for users' own tests: bounds on compare metrics, judged
against the reference's own error (docs/design.md, Principles: ground truth has error bars)."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import InputError
from ..frame import Frame
from .metrics import Metrics, compare

SLACK_FACTOR = 10.0  # a bound this many times above the measured value (and above the
#                      reference's own error) is reported as slack
MIN_CERTIFIED = 0.99  # a check judges only a reference certified on this much of its hits (and the pixels it leaves out)
# the checks that the uncertified pixels can hide a fault from (every metric leaves them out)
JUDGED_ON_CERTIFIED = ("depth", "normal_deg", "mask", "stepped_through")


@dataclass
class Check:
    key: str
    value: float | None
    bound: float
    outcome: str  # "pass", "fail", "cannot judge", "no data"
    note: str = ""
    slack: bool = False

    def line(self) -> str:
        v = "-" if self.value is None else f"{self.value:.4g}"
        s = f"{self.key} = {v} (bound {self.bound:.4g}): {self.outcome}"
        return s + (f"; {self.note}" if self.note else "")


def reference_error_for(key: str, m: Metrics) -> float | None:
    """The reference's own error in the units of metric `key` (None: not comparable)."""
    p99 = m.get("reference_error.p99")
    if p99 is None:
        return None
    if key.startswith("depth_voxels"):
        return p99 / m.get("voxel")
    if key.startswith("depth"):
        return p99
    return None


def _poorly_certified(m: Metrics) -> bool:
    cf = m.get("reference_error").get("certified_fraction")
    return cf is not None and cf < MIN_CERTIFIED


def check_bounds(m: Metrics, bounds: dict[str, float]) -> list[Check]:
    """Each bound judged against the metrics; `InputError` (key ``bounds``) for a key that takes
    no upper bound (a misspelling, with the nearest valid key; a group; a higher-is-better metric)."""
    from ..metric_keys import bound_key_error

    for key, bound in bounds.items():
        why = bound_key_error(key)
        if why:
            raise InputError("bounds", key, why)
        if isinstance(bound, bool) or not isinstance(bound, (int, float)) or not bound >= 0:
            raise InputError("bounds", key, f"a bound is a number >= 0, got {bound!r}")
    out = []
    for key, bound in bounds.items():
        v = m.get(key)
        ref_err = reference_error_for(key, m)
        if v is None:
            out.append(Check(key, None, bound, "no data", "no pixel is HIT in both frames"))
        elif m.get("reference_error").get("unknown") and key.startswith("depth"):
            out.append(
                Check(
                    key,
                    v,
                    bound,
                    "pass" if v <= bound else "fail",
                    "the reference's own error is unknown (a frame without depth_error_bound): "
                    "this judges against it as if it were exact",
                )
            )
        elif key.startswith(JUDGED_ON_CERTIFIED) and _poorly_certified(m):
            re = m.get("reference_error")
            out.append(
                Check(
                    key,
                    v,
                    bound,
                    "cannot judge",
                    f"only {re['certified_fraction']:.2%} of the reference's hits (and the pixels it "
                    f"leaves out) are certified ({re['uncertified']} are not): a fault may lie among them",
                )
            )
        elif ref_err is not None and bound < ref_err:
            out.append(
                Check(
                    key,
                    v,
                    bound,
                    "cannot judge",
                    f"the bound is below the reference's own error {ref_err:.4g}",
                )
            )
        elif v > bound:
            out.append(Check(key, v, bound, "fail"))
        else:
            slack = bound > SLACK_FACTOR * max(v, 1e-300) and (ref_err is None or bound > ref_err)
            out.append(
                Check(
                    key,
                    v,
                    bound,
                    "pass",
                    (
                        f"slack: bound is {bound / v:.3g}x the measured value"
                        if v > 0
                        else "slack: measured 0"
                    )
                    if slack
                    else "",
                    slack,
                )
            )
    return out


def assert_frame_close(test: Frame, reference: Frame, bounds: dict[str, float]) -> Metrics:
    """Assert that `test` is within `bounds` ({compare key path: upper bound}) of `reference`.

    Raises AssertionError naming each failing metric with its value and bound.  A bound below
    the reference's own error cannot be judged, and a bound on no data (no pixel HIT in both)
    judges nothing: both raise too, rather than passing silently.  So does an invalid frame (a
    non-finite depth or normal where a pixel is HIT, a status outside 0..4: `Frame.check`).
    Returns the metrics.
    """
    try:
        m = compare(test, reference)
    except InputError as e:
        raise AssertionError(f"cannot compare: {e.line()}") from None
    checks = check_bounds(m, bounds)
    bad = [c for c in checks if c.outcome in ("fail", "cannot judge", "no data")]
    if bad:
        raise AssertionError("; ".join(c.line() for c in bad))
    return m
