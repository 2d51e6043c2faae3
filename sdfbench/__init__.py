"""sdfbench: how accurate and how fast is your sphere tracing?

The Python API (see README.md)::

    import sdfbench
    scene = sdfbench.load("scenes/sphere.toml")
    frame = sdfbench.render(scene, "sphere", eps=1e-4)       # -> Frame

A tour, in the order of the data flow (docs/design.md, Stages and data flow); each stage imports
only the ones above it and the shared leaves, never the ones below (``tests/test_layout.py``
enforces it):

``scene/``
    A TOML file becomes a validated `Scene`: the schema and its checkers, the node registry
    (`scene.nodes`: one frozen dataclass per node type, owning its math, bounds, feature sizes and
    loading), method parameters, the camera, grid sampling and the numpy float64 evaluator.
``codegen/``
    The scene's node tree written as OpenCL C: only the nodes it uses, only numbers.
``trace/``
    The OpenCL runtime, programs and their declared kernel arguments, the analytic tracers
    (sphere, relaxed, linear), the grid tracer and the distance transforms; ``trace/kernels/*.cl``.
``truth/``
    Ground truth that shares no code with the tracers: marching cubes + Embree, closed forms, the
    golden references.  It imports ``scene/`` and the leaves only.
``compare/``
    Metrics of a test frame against a reference, and the checks; any renderer's frame will do.
``bench/``
    Speed/accuracy sweeps with Embree side by side, the method's Table 1, the stability cases.
``report/``
    The HTML report and its images.
``cli/``
    ``sdfbench`` and its ordered command table.

Shared leaves: `frame` (the one currency), `methods` (the method table: what each method is),
`errors`, `fileio` (atomic writes, output checks), `paths` (every location), `tolerances`,
`stats`, `metric_keys`, `cache`, `versions`.
"""

from .errors import DeviceError, InputError
from .frame import Frame
from .scene.model import Scene, load
from .versions import __version__


def render(scene, method="sphere", **kw):
    """Trace a frame with one of the OpenCL tracers (see `sdfbench.trace.prepare`)."""
    from .trace import render as _render

    return _render(scene, method, **kw)


__all__ = ["DeviceError", "Frame", "InputError", "Scene", "load", "render", "__version__"]
