"""The grid tracer (``render --method grid``): the method's fixed-iteration sphere tracing on a
distance grid, behind the same `Trace` interface as the analytic tracers.

The conservative correction: sample-to-sample distances overestimate the distance to the surface
by up to about a voxel, and their trilinear interpolant can overestimate further, so each step is
``max(d_grid - correction * h, 0)`` (``correction`` in voxels, default 1; 0 turns it off).  The
overshoot past the last point is ``(correction + delta) * h``.

Grazing rays: a ray that passes within about a voxel of a surface without meeting it stalls there
(its steps are d_grid - correction * h <= 0), and the probes past it find no inside point.  The
method ends it as a MISS, even where the ray goes on to hit something behind; ``resumes = N`` lets
such a ray march again from its last probe, up to N times (each pass `iters` grid reads more).
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import InputError
from ..methods import Method
from ..scene import params as P
from ..scene.model import Scene
from . import runtime as clrt
from .analytic import check_lanes
from .distance import distance_grid
from .particle import with_channels
from .programs import kernel_args, scene_program
from .tracer import Trace, check_precision, common_values, kernel_files, pixel_passes

# How each sampler reads the grid: its kernel and the argument group that carries the grid.
SAMPLERS = {
    "buffer": ("trace_grid_buffer", "GRID_BUFFER"),
    "image": ("trace_grid_image", "GRID_IMAGE"),
}

_GRIDS: dict = {}


def cached_grid(scene: Scene, res: int, transform: str, device=None, cube=False):
    """Distance grid cached per (scene hash, res, method, cube, device) for this process."""
    key = (scene.hash, res, transform, cube, device)
    if key not in _GRIDS:
        _GRIDS[key] = distance_grid(scene, res, method=transform, cube=cube, device=device)
    return _GRIDS[key]


def _image(rt, distance: np.ndarray):
    """The grid as a read-only 3D float image (z, y, x), through `pyopencl.create_image` (the form
    pyopencl asks for: its non-descriptor `Image` constructor is deprecated)."""
    import pyopencl as cl

    nx, ny, nz = distance.shape
    fmt = cl.ImageFormat(cl.channel_order.R, cl.channel_type.FLOAT)
    return cl.create_image(
        rt.ctx,
        cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
        fmt,
        shape=(nz, ny, nx),
        hostbuf=np.ascontiguousarray(distance, np.float32),
    )


def prepare_grid(
    scene: Scene, method: Method, *, size=None, device=None, grid=None, **overrides
) -> Trace:
    import pyopencl as cl

    p = P.resolve(method.name, scene.render, overrides)
    if p["precision"] != "float":
        raise InputError("--precision", "", "the grid tracer runs in float (its grid is float32)")
    size = tuple(size or scene.camera.size)
    rt = clrt.runtime(device)
    g = grid or cached_grid(scene, p["res"], p["transform"], device)
    scene = with_channels(scene, rt)  # a particle texture's precomputed channels (the method)
    t = time.perf_counter()
    lanes = p["lanes"]
    check_lanes(lanes, p["precision"], method)
    check_precision(scene, p["precision"], method)
    if lanes != 1 and p["sampler"] != "buffer":
        raise InputError(
            "--lanes", "", "the packet form reads the grid from a buffer; use --sampler buffer"
        )
    prg, pbuf = scene_program(
        rt,
        scene,
        "float",
        *kernel_files(lanes, scene),
        need=method.needs,
        packet=lanes if lanes != 1 else 0,
        normals=p["normals"],
    )
    build_ms = (time.perf_counter() - t) * 1e3
    t = time.perf_counter()
    name, source_group = SAMPLERS[p["sampler"]]
    if p["sampler"] == "image":
        if not rt.device.image_support:
            raise InputError(
                "--sampler", "", f"{rt.name} has no image support; use --sampler buffer"
            )
        source = {"img": _image(rt, g.distance)}
    else:
        source = {"g": rt.buffer(np.ascontiguousarray(g.distance, np.float32))}
        name = method.backend("opencl").packet_kernel if lanes != 1 else name
    rt.queue.finish()
    upload_ms = (time.perf_counter() - t) * 1e3
    values, out = common_values(rt, scene, p, size, np.float32)
    nx, ny, nz = g.distance.shape
    o = g.origin
    values.update(
        P=pbuf,
        max_steps=p["iters"],
        ox=o[0],
        oy=o[1],
        oz=o[2],
        h=g.spacing,
        nx=nx,
        ny=ny,
        nz=nz,
        **source,
    )
    args = kernel_args(("GRID_ARGS", source_group), values, p, np.float32)
    gbuf = source.get("g")
    if (
        scene.lights and gbuf is None
    ):  # the shadow pass reads the grid from a buffer, whichever the sampler
        gbuf = rt.buffer(np.ascontiguousarray(g.distance, np.float32))
    passes = pixel_passes(
        rt, prg, scene, method, p, {**values, "g": gbuf}, out, size, np.float32, lanes
    )
    pre = g.meta["timings"]
    prep = {
        "upload_ms": upload_ms,  # sampling + transform + upload
        "preprocess_ms": (pre["sampling_s"] + pre["transform_s"]) * 1e3 + upload_ms,
    }
    return Trace(
        scene,
        method,
        p,
        rt,
        size,
        cl.Kernel(prg, name),
        args,
        out,
        build_ms,
        lanes,
        prep=prep,
        grid=g,
        passes=passes,
    )
