"""Tracing: the OpenCL runtime, programs and their arguments, the analytic and grid tracers, and
the distance transforms.  `prepare` and `render` are the entry points; the method table
(`sdfbench.methods`) says which tracer, kernel and preparation a method uses."""

from __future__ import annotations

from ..errors import InputError
from ..frame import Frame
from ..methods import METHODS, TRACERS
from .tracer import Trace

# Peak host memory of a trace per pixel, measured (/usr/bin/time's maximum RSS of `render` at
# two sizes, the difference over the pixels): 146 bytes on the sphere, 199 on textured-planar (lit:
# colour, shadows, uv), with the rays, the outputs and their host copies; rounded up.
RENDER_BYTES_PER_PIXEL = 220


def prepare(
    scene,
    method: str = "sphere",
    *,
    size=None,
    device: str | None = None,
    gl_device: str | None = None,
    **overrides,
) -> Trace:
    """Build the program and buffers for one method on one scene.

    Parameters
    ----------
    scene : Scene
    method : str
        A tracer of the method table (`sdfbench.methods.TRACERS`).
    size : (W, H), optional
        Overrides the camera's size.
    device : str, optional
        The OpenCL device: see `sdfbench.trace.runtime.select_device`.
    gl_device : str, optional
        The GL device of ``backend = "glsl"``: see `sdfbench.gl.vendor_file`.
    **overrides
        Method parameters (``eps``, ``max_steps``, ...), over the scene's ``[render]`` table.
    """
    if method not in TRACERS:
        raise InputError("--method", "", f"unknown method {method!r} (known: {', '.join(TRACERS)})")
    m = METHODS[method]
    W, H = size or scene.camera.size
    from ..scene.sampling import check_memory

    check_memory(
        W * H * RENDER_BYTES_PER_PIXEL,
        f"a {W}x{H} frame",
        flag="--size",
        fix="give a smaller --size",
    )
    from ..scene.params import check_applicable, resolve

    p = resolve(method, scene.render, overrides)
    check_applicable(method, p)
    backend = p.get("backend") or next(iter(m.backends))  # a method of one backend: that one
    if m.backend(backend).shader == "shader.glsl":  # a user's raymarcher
        from .glsl import prepare_shader as prep
    elif backend == "glsl":
        from .glsl import prepare_glsl as prep
    elif m.preparation == "grid":
        from .grid import prepare_grid as prep
    else:
        from .analytic import prepare_analytic as prep
    return prep(
        scene,
        m,
        size=size,
        device=device,
        **({"gl_device": gl_device} if backend == "glsl" else {}),
        **overrides,
    )


def render(scene, method: str = "sphere", **kw) -> Frame:
    """Trace one frame (see `prepare` for the arguments)."""
    return prepare(scene, method, **kw).run()


__all__ = ["Trace", "prepare", "render"]
