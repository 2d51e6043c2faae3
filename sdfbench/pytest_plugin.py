"""sdfbench's pytest plugin (entry point ``pytest11``, loaded wherever sdfbench is installed):
certified references and frame assertions for users' own test suites.

Fixtures
--------
``sdf_reference(scene, size=None, strict=False)``
    The certified mesh reference (a `Frame`) of a scene (a `Scene`, or the path of a scene file)
    at `size` (default: the golden size): the golden reference where it is valid for that size,
    else one built at the scene's default resolution and kept in the result cache.  With
    ``strict=True`` only a valid golden reference will do (a project's own accuracy checks: a
    stale one fails, naming the command that rebuilds it).
``sdf_render_shader(scene, shader, size=None)``
    A user's GLSL raymarcher (a file defining ``bool trace(vec3 ro, vec3 rd, float tmin, float
    tmax, out float t, out vec3 n, out int steps)``) rendered over the scene's rays, the scene's
    map in scope: the `Frame` to judge (docs/glsl.md).  Skips where GL is missing.
``sdf_assert_close(test, reference, bounds)``
    `sdfbench.compare.testing.assert_frame_close`; when it fails, the two frames' depth and
    normal images and the depth-error heatmap are written to a folder named after the test under
    ``--sdfbench-failures`` (default ``sdfbench-failures/`` in pytest's rootdir), and the
    assertion names it.

Nothing is imported from sdfbench until a fixture is used, so the plugin costs nothing in test
suites that do not use it.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DEFAULT_FOLDER = "sdfbench-failures"


def pytest_addoption(parser):
    parser.addoption(
        "--sdfbench-failures",
        default=None,
        metavar="DIR",
        help=f"where sdf_assert_close writes the images of a failing comparison "
        f"(default: {DEFAULT_FOLDER}/ in the rootdir)",
    )


@pytest.fixture(scope="session")
def sdf_reference():
    from .scene.model import Scene, load
    from .truth import golden

    built: dict = {}

    def get(scene, size=None, strict: bool = False):
        sc = scene if isinstance(scene, Scene) else load(scene)
        size = tuple(size) if size is not None else golden.golden_size(sc)
        key = (sc.hash, size, strict)
        if key not in built:
            if strict:
                if size != golden.golden_size(sc):
                    raise ValueError(
                        f"strict: {sc.name!r} has a golden reference at {golden.golden_size(sc)} only"
                    )
                try:
                    built[key] = golden.load_golden(sc)
                except (FileNotFoundError, golden.StaleReference) as e:
                    pytest.fail(str(e))  # never used, never silently rebuilt
            else:
                built[key] = golden.best_reference(sc, size)[0]
        return built[key]

    return get


@pytest.fixture(scope="session")
def sdf_render_shader():
    from .scene.model import Scene, load
    from .system import status
    from .truth import golden

    def render(scene, shader, size=None):
        st = status("gl")
        if not st.present:
            pytest.skip(st.line())
        from .trace import render as trace_render

        sc = scene if isinstance(scene, Scene) else load(scene)
        return trace_render(sc, "shader", shader=str(shader), size=size or golden.golden_size(sc))

    return render


def _failure_folder(request) -> Path:
    base = (
        request.config.getoption("--sdfbench-failures")
        or Path(request.config.rootpath) / DEFAULT_FOLDER
    )
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", request.node.nodeid).strip("_")[:150] or "test"
    return Path(base) / name


@pytest.fixture
def sdf_assert_close(request):
    from .compare.testing import assert_frame_close

    def check(test, reference, bounds):
        try:
            return assert_frame_close(test, reference, bounds)
        except AssertionError as e:
            folder = _failure_folder(request)
            written = _write_failure(folder, test, reference)
            raise AssertionError(f"{e}\n(images in {folder})" if written else str(e)) from None

    return check


def _write_failure(folder: Path, test, reference) -> bool:
    """The frames' images and the depth-error heatmap in `folder`; False when the frames cannot
    be drawn (an invalid frame: the assertion's message already says why)."""
    from .compare.metrics import pixel_errors, reference_voxel
    from .errors import InputError
    from .report import images

    try:
        err = pixel_errors(test, reference)[0] / reference_voxel(reference)
    except (InputError, ValueError):
        return False
    folder.mkdir(parents=True, exist_ok=True)
    images.write_frame_pngs(test, folder, "test")
    images.write_frame_pngs(reference, folder, "reference")
    (folder / "depth_error.png").write_bytes(
        images.error_png(err, "|t - t_ref| (voxels)", folder.name)
    )
    # the hit masks' difference, which the depth error cannot show (it is NaN off the common hits):
    # false hits red, false misses blue, the test's BUDGET / INSIDE / INVALID in their colours
    (folder / "mask_difference.png").write_bytes(
        images.rgb_png(images.mask_overlay(test, reference))
    )
    return True
