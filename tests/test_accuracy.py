"""The pytest accuracy checks: every bundled scene x every method its [expect] table names,
rendered at the golden size and compared with the golden reference.  A user adds a scene file
with an [expect] table and gets a checked test with no code."""

import warnings
from pathlib import Path

import pytest

import sdfbench
from sdfbench.report import images
from sdfbench.truth import golden
from sdfbench.compare.metrics import compare, pixel_errors
from sdfbench.compare.testing import check_bounds
from conftest import SCENES

OUT = Path(__file__).resolve().parent.parent / "test-output"


# Declared expectations a method is known to miss: strict xfail, so the suite shows the failure
# and notices when it is fixed.  (scene, method): why.


class SlackWarning(UserWarning):
    """A tolerance far above what is measured (and above the reference's own error)."""


def _cases():
    for p in SCENES:
        sc = sdfbench.load(p)
        for method in sc.expect:
            why = sc.expect[method]["known_limit"]  # the scene's own [expect.M] known_limit
            marks = [pytest.mark.xfail(reason=why, strict=True)] if why else []
            yield pytest.param(p, method, id=f"{p.stem}-{method}", marks=marks)


def _dump(name, test, ref):
    OUT.mkdir(exist_ok=True)
    images.write_frame_pngs(test, OUT, f"{name}.test")
    images.write_frame_pngs(ref, OUT, f"{name}.reference")
    err = pixel_errors(test, ref)[0] / ref.meta["voxel"]
    (OUT / f"{name}.depth_error.png").write_bytes(images.error_png(err, "|t - t_ref| (voxels)", name))
    return OUT


@pytest.mark.parametrize("path,method", list(_cases()))
def test_accuracy(path, method, render_cache):
    sc = sdfbench.load(path)
    try:
        ref = golden.load_golden(sc)
    except golden.StaleReference as e:
        pytest.fail(str(e))  # never used, never silently skipped
    cert = ref.meta["certificate"]
    if cert.get("features_unresolved"):
        pytest.skip(f"reference cannot judge: features of {cert['smallest_feature_in_scene']:.3g} "
                    f"below its resolution {cert['smallest_feature_resolved']:.3g}")
    exp = sc.expect[method]
    test = render_cache(sc, method, size=golden.golden_size(sc), **exp["params"])
    checks = check_bounds(compare(test, ref), exp["bounds"])
    report = "\n".join(c.line() for c in checks)
    print(report)
    bad = [c for c in checks if c.outcome == "fail"]
    if bad:
        out = _dump(f"{sc.name}-{method}", test, ref)
        pytest.fail(f"{sc.name} {method}:\n{report}\n(images in {out})")
    for c in checks:
        if c.slack:
            warnings.warn(SlackWarning(f"{sc.name} {method}: {c.line()}"))
    cannot = [c for c in checks if c.outcome in ("cannot judge", "no data")]
    if cannot:
        pytest.skip("; ".join(c.line() for c in cannot))
