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

from . import clrt, params as P
from .distance import distance_grid
from .errors import InputError
from .scene import Scene
from .tracers import Trace, check_lanes, output_buffers, scene_program, trace_scalars

_GRIDS: dict = {}


def cached_grid(scene: Scene, res: int, transform: str, device=None, cube=False):
    """Distance grid cached per (scene hash, res, method, cube, device) for this process."""
    key = (scene.hash, res, transform, cube, device)
    if key not in _GRIDS:
        _GRIDS[key] = distance_grid(scene, res, method=transform, cube=cube, device=device)
    return _GRIDS[key]


def prepare_grid(scene: Scene, *, size=None, device=None, grid=None, **overrides) -> Trace:
    import pyopencl as cl
    p = P.resolve("grid", scene.render, overrides)
    if p["precision"] != "float":
        raise InputError("--precision", "", "the grid tracer runs in float (its grid is float32)")
    size = tuple(size or scene.camera.size)
    rt = clrt.runtime(device)
    g = grid or cached_grid(scene, p["res"], p["transform"], device)
    t = time.perf_counter()
    lanes = p["lanes"]
    check_lanes(scene, lanes, p["precision"])
    if lanes != 1 and p["sampler"] != "buffer":
        raise InputError("--lanes", "", "the packet form reads the grid from a buffer; use --sampler buffer")
    files = ("trace.cl", "grid.cl", "packet.cl") if lanes != 1 else ("trace.cl", "grid.cl")
    prg, pbuf = scene_program(rt, scene, "float", *files, need="grid", packet=lanes if lanes != 1 else 0)
    build_ms = (time.perf_counter() - t) * 1e3
    t = time.perf_counter()
    nx, ny, nz = g.distance.shape
    if p["sampler"] == "image":
        if not rt.device.image_support:
            raise InputError("--sampler", "", f"{rt.name} has no image support; use --sampler buffer")
        fmt = cl.ImageFormat(cl.channel_order.R, cl.channel_type.FLOAT)
        src = cl.Image(rt.ctx, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, fmt,
                       shape=(nz, ny, nx), hostbuf=np.ascontiguousarray(g.distance, np.float32))
        kernel = cl.Kernel(prg, "trace_grid_image")
    else:
        src = rt.buffer(np.ascontiguousarray(g.distance, np.float32))
        kernel = cl.Kernel(prg, "trace_grid_packet" if lanes != 1 else "trace_grid_buffer")
    rt.queue.finish()
    upload_ms = (time.perf_counter() - t) * 1e3
    bufs, scalars = trace_scalars(scene, {**p, "max_steps": p["iters"]}, size, np.float32)
    out = output_buffers(rt, size)
    o = g.origin.astype(np.float32)
    args = ([pbuf] + [rt.buffer(b) for b in bufs] + scalars
            + [out["depth"], out["status"], out["normal"], out["steps"]]
            + [o[0], o[1], o[2], np.float32(g.spacing), np.int32(nx), np.int32(ny), np.int32(nz),
               np.int32(p["iters"]), np.float32(p["correction"]), np.float32(p["delta"]),
               np.float32(p["grid_eps"]), np.int32(p["refine_iters"]), np.int32(p["resumes"]), src])
    tr = Trace(scene, "grid", p, rt, size, kernel, args, out, build_ms, lanes)
    pre = g.meta["timings"]
    tr.grid, tr.upload_ms = g, upload_ms
    tr.preprocess_ms = (pre["sampling_s"] + pre["transform_s"]) * 1e3 + upload_ms  # sampling + transform + upload
    return tr
