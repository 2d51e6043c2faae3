"""sdfbench: how accurate and how fast is your sphere tracing?

The Python API (see README.md)::

    import sdfbench
    scene = sdfbench.load("scenes/sphere.toml")
    frame = sdfbench.render(scene, "sphere", eps=1e-4)       # -> Frame
"""

from .errors import DeviceError, InputError
from .frame import Frame
from .scene.model import Scene, load
from .versions import __version__


def render(scene, method="sphere", **kw):
    """Trace a frame with one of the OpenCL tracers (see `sdfbench.tracers.prepare`)."""
    from .trace import render as _render
    return _render(scene, method, **kw)


__all__ = ["DeviceError", "Frame", "InputError", "Scene", "load", "render", "__version__"]
