"""The pytest accuracy checks: every bundled scene x every method its [expect] table names,
rendered at the golden size and compared with the golden reference.  A user adds a scene file
with an [expect] table and gets a checked test with no code."""

import warnings

import pytest
from conftest import SCENES, require

import sdfbench
from sdfbench.compare.metrics import compare
from sdfbench.compare.testing import check_bounds
from sdfbench.methods import METHODS
from sdfbench.scene.model import expectation
from sdfbench.truth import golden

# Declared expectations a method is known to miss: strict xfail, so the suite shows the failure
# and notices when it is fixed.  (scene, method): why.


class SlackWarning(UserWarning):
    """A tolerance far above what is measured (and above the reference's own error)."""


def _cases():
    """(scene, method, backend) of every [expect.M] table: each backend of M, judged by
    [expect.M] with [expect.M.B] over it (`expectation`)."""
    for p in SCENES:
        sc = sdfbench.load(p)
        for method in sc.expect:
            for backend in METHODS[method].backends or [None]:
                if METHODS[method].needs_on(backend) not in sc.supports:
                    continue  # not run: this backend cannot run the scene (a GLSL map in OpenCL)
                why = expectation(sc, method, backend)["known_limit"]  # [expect.M(.B)] known_limit
                marks = [pytest.mark.xfail(reason=why, strict=True)] if why else []
                name = f"{p.stem}-{method}" + (
                    f"-{backend}" if backend not in (None, "opencl") else ""
                )
                yield pytest.param(p, method, backend, id=name, marks=marks)


@pytest.mark.parametrize("path,method,backend", list(_cases()))
def test_accuracy(path, method, backend, render_cache, sdf_reference, sdf_assert_close):
    sc = sdfbench.load(path)
    part = backend and METHODS[method].backend(backend).part
    if part:
        require(part)
    ref = sdf_reference(sc, strict=True)  # the golden reference; stale or missing fails
    # features below the mesh's resolution are no reason to skip: the depth is certified from f
    # itself, pixels where the mesh lost the feature are left out (truth 3), and a reference
    # certified on too few pixels makes the depth checks "cannot judge"
    exp = expectation(sc, method, backend)
    for key, why in exp["not_judged"].items():
        print(f"{key}: not judged: {why}")
    test = render_cache(sc, method, size=golden.golden_size(sc), **exp["params"])
    checks = check_bounds(compare(test, ref), exp["bounds"])
    print("\n".join(c.line() for c in checks))
    if any(c.outcome == "fail" for c in checks):
        sdf_assert_close(test, ref, {c.key: c.bound for c in checks if c.outcome == "fail"})
    for c in checks:  # a slack bound warns unless the scene says why it is slack
        if c.slack and c.key not in exp["slack"]:
            warnings.warn(SlackWarning(f"{sc.name} {method} {backend}: {c.line()}"), stacklevel=2)
        elif c.slack:
            print(f"slack, as declared: {exp['slack'][c.key]}")
    cannot = [c for c in checks if c.outcome in ("cannot judge", "no data")]
    if cannot:
        pytest.skip("; ".join(c.line() for c in cannot))
