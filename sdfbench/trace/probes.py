"""The scene's OpenCL code evaluated outside a tracer, for the tests: f and d at given points,
the segment bound and the kernels' camera rays, to compare with the numpy float64 evaluator and
camera."""

from __future__ import annotations

import numpy as np

from ..scene.model import Scene
from . import runtime as clrt
from .programs import scene_program
from .rays import RAY_STRIDE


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


def kernel_rays(
    scene: Scene, size, t_max: float, precision: str = "float", lanes: int = 1, device=None
) -> np.ndarray:
    """(H * W * RAY_STRIDE,) the camera rays as the kernels make them (ray_mode 1: common.cl's
    make_ray, or with `lanes` 8 or 16 packet.cl's packet_make_rays), in `ray_buffer`'s layout:
    what the tests hold against `ray_buffer`'s float64 rays."""
    import pyopencl as cl

    from ..methods import TRACER_FILES

    rt = clrt.runtime(device)
    real = np.float64 if precision == "double" else np.float32
    # packet.cl needs the tracers' files before it
    files = (*TRACER_FILES, "packet.cl", "rays.cl") if lanes != 1 else ("rays.cl",)
    prg, _ = scene_program(
        rt, scene, precision, *files, packet=lanes if lanes != 1 else 0, need=None, shading=False
    )
    W, H = size
    cam = rt.buffer(scene.camera.with_size(size).cl_args(scene.bounds, t_max).astype(real))
    out = np.empty(W * H * RAY_STRIDE, real)
    buf = rt.empty(out.nbytes)  # every pixel is written
    if lanes == 1:
        rt.launch(cl.Kernel(prg, "camera_rays"), (W, H), cam, buf)
    else:
        cl.Kernel(prg, "camera_rays_packet")(
            rt.queue, (-(-W // 4), -(-H // (lanes // 4))), rt.packet_local_size, cam, buf
        )
    cl.enqueue_copy(rt.queue, out, buf)
    rt.queue.finish()
    return out
