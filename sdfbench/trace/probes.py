"""The scene's OpenCL code evaluated outside a tracer, for the tests: f and d at given points, and
and the segment bound, to compare with the numpy float64 evaluator and camera."""

from __future__ import annotations

import numpy as np

from ..scene.model import Scene
from . import runtime as clrt
from .programs import scene_program


def eval_cl(scene: Scene, points: np.ndarray, *, precision: str = "float", device=None):
    """(f, d) of the scene at points (n, 3) evaluated by the OpenCL code."""
    import pyopencl as cl

    rt = clrt.runtime(device)
    rtype = np.float64 if precision == "double" else np.float32
    prg, pbuf = scene_program(rt, scene, precision, need=None, shading=False)
    pts = np.ascontiguousarray(points, dtype=rtype)
    n = len(pts)
    fb, db = rt.empty(n * pts.itemsize), rt.empty(n * pts.itemsize)
    rt.launch(cl.Kernel(prg, "eval_fd"), (n,), pbuf, rt.buffer(pts), np.int32(n), fb, db).wait()
    f, d = np.empty(n, rtype), np.empty(n, rtype)
    cl.enqueue_copy(rt.queue, f, fb)
    cl.enqueue_copy(rt.queue, d, db)
    return f, d


def segment_cl(
    scene: Scene, segments: np.ndarray, *, ball: bool = False, precision: str = "float", device=None
):
    """The segment bound (`Node.segment_lipschitz`) of a segment-bounded scene at segments (n, 7):
    x, y, z, vx, vy, vz, s, evaluated by the OpenCL code."""
    import pyopencl as cl

    rt = clrt.runtime(device)
    rtype = np.float64 if precision == "double" else np.float32
    prg, pbuf = scene_program(rt, scene, precision, "trace.cl", need=None, shading=False)
    seg = np.ascontiguousarray(segments, dtype=rtype)
    n = len(seg)
    out = rt.empty(n * seg.itemsize)
    rt.launch(
        cl.Kernel(prg, "eval_seg"), (n,), pbuf, rt.buffer(seg), np.int32(n), np.int32(ball), out
    ).wait()
    lam = np.empty(n, rtype)
    cl.enqueue_copy(rt.queue, lam, out)
    return lam
