"""The analytic OpenCL tracers (sphere, relaxed, linear) behind one interface returning `Frame`.

`prepare()` builds the program and the buffers once; `Trace.run()` renders a frame and
`Trace.time()` measures kernel time from OpenCL profiling events (for benchmarks).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from . import clrt, params as P, tolerances
from .codegen import emit_scene, program_source
from .errors import InputError
from .frame import Frame
from .scene import Scene
from .versions import library_versions

KERNELS = {"sphere": "trace_sphere", "relaxed": "trace_relaxed", "linear": "trace_linear"}


def scene_program(rt: clrt.Runtime, scene: Scene, precision: str, *files: str, packet: bool = False,
                  need: str | None = "analytic"):
    """(program, params buffer) for a scene: the generated scene code plus the kernel files.
    `need`: the path the scene must support (``analytic`` for the tracers, ``grid``)."""
    double = precision == "double"
    if double and not rt.has_double:
        raise InputError("--precision", "", f"double needs cl_khr_fp64, which {rt.name} lacks")
    if need and need not in scene.supports:
        raise InputError(scene.path, "shape", f"has a node that the {need} path cannot render (mesh: method grid only)")
    code = emit_scene(scene.shape, double=double, packet=packet)
    opts = (("-D", "SDF_DOUBLE") if double else ()) + (("-D", f"LANES={packet}") if packet else ())
    prg = rt.build(program_source(code, *files), opts)
    return prg, rt.buffer(code.params.astype(np.float64 if double else np.float32))


# Pixels (x, y) one work-item traces, by lanes: packet.cl's two packets of TILE_X x LANES / TILE_X
PACKET_TILE = {1: (1, 1), 8: (4, 4), 16: (4, 8)}


@dataclass
class Trace:
    """A prepared render: program, kernel arguments and output buffers."""

    scene: Scene
    method: str
    params: dict
    rt: clrt.Runtime
    size: tuple
    kernel: object
    args: list
    outputs: dict
    build_ms: float
    lanes: int = 1  # rays per packet (1: scalar); a work-item traces PACKET_TILE[lanes] pixels

    def launch(self):
        W, H = self.size
        tx, ty = PACKET_TILE[self.lanes]
        local = self.rt.packet_local_size if self.lanes != 1 else None
        return self.kernel(self.rt.queue, (-(-W // tx), -(-H // ty)), local, *self.args)

    def time(self, repeats: int = 5, warmup: int = 1) -> list[float]:
        """Kernel milliseconds of `repeats` launches after `warmup` (profiling events)."""
        for _ in range(warmup):
            self.launch().wait()
        return [clrt.event_ms(self.launch()) for _ in range(repeats)]

    def run(self) -> Frame:
        t = time.perf_counter()
        kernel_ms = clrt.event_ms(self.launch())
        frame = self.read()
        frame.meta["timings"] = {"kernel_ms": kernel_ms, "build_ms": self.build_ms,
                                 "host_ms": (time.perf_counter() - t) * 1e3}
        return frame

    def read(self) -> Frame:
        import pyopencl as cl
        W, H = self.size
        host = {"depth": np.empty((H, W), np.float32), "status": np.empty((H, W), np.uint8),
                "normal": np.empty((H, W, 3), np.float32), "steps": np.empty((H, W), np.int32)}
        for k, a in host.items():
            cl.enqueue_copy(self.rt.queue, a, self.outputs[k])
        self.rt.queue.finish()
        return Frame(**host, meta=frame_meta(self.scene, self.method, self.params, self.size, self.rt))


def check_lanes(scene: Scene, lanes: int, precision: str) -> None:
    if lanes != 1 and precision != "float":
        raise InputError("--lanes", "", "the packet form runs in float only")


def frame_meta(scene: Scene, method: str, params: dict, size, rt: clrt.Runtime | None) -> dict:
    return {"scene": scene.name, "scene_hash": scene.hash, "method": method, "params": params,
            "size": list(size), "device": rt.info() if rt else None,
            "unsafe_bounds": scene.unsafe, "versions": library_versions()}


def output_buffers(rt: clrt.Runtime, size) -> dict:
    W, H = size
    n = W * H
    return {"depth": rt.empty(4 * n), "status": rt.empty(n), "normal": rt.empty(12 * n),
            "steps": rt.empty(4 * n)}


def trace_scalars(scene: Scene, p: dict, size, rtype) -> tuple[list, list]:
    """Buffers and scalars every tracer takes: camera, bounds, eps, budget, normal step."""
    cam = scene.camera.with_size(size)
    prec = p.get("precision", "float")
    return [cam.cl_args().astype(rtype), scene.bounds.ravel().astype(rtype)], [
        rtype(p.get("eps", P.PARAMS["eps"].default)), np.int32(p.get("eps_mode") == "relative"),
        np.int32(p.get("max_steps", 1)), rtype(p["t_max"]),
        rtype(tolerances.NORMAL_H_REL[prec]), rtype(tolerances.NORMAL_H_MIN[prec])]


def prepare(scene: Scene, method: str = "sphere", *, size=None, device: str | None = None,
            **overrides) -> Trace:
    """Build the program and buffers for one method on one scene.

    Parameters
    ----------
    scene : Scene
    method : {"sphere", "relaxed", "linear", "grid"}
    size : (W, H), optional
        Overrides the camera's size.
    device : str, optional
        See `clrt.select_device`.
    **overrides
        Method parameters (``eps``, ``max_steps``, ...), over the scene's ``[render]`` table.
    """
    if method == "grid":
        from .grid_tracer import prepare_grid
        return prepare_grid(scene, size=size, device=device, **overrides)
    if method not in KERNELS:
        raise InputError("--method", "", f"unknown method {method!r} (known: {', '.join(P.TRACER_METHODS)})")
    p = P.resolve(method, scene.render, overrides)
    size = tuple(size or scene.camera.size)
    rt = clrt.runtime(device)
    lanes = p.get("lanes", 1)
    check_lanes(scene, lanes, p["precision"])
    t = time.perf_counter()
    files = ("trace.cl", "grid.cl", "packet.cl") if lanes != 1 else ("trace.cl",)
    prg, pbuf = scene_program(rt, scene, p["precision"], *files, packet=lanes if lanes != 1 else 0)
    build_ms = (time.perf_counter() - t) * 1e3
    rtype = np.float64 if p["precision"] == "double" else np.float32
    bufs, scalars = trace_scalars(scene, p, size, rtype)
    extra = {"sphere": [], "relaxed": [rtype(p.get("omega", 1))],
             "linear": [rtype(p.get("dt", 0)), np.int32(p.get("refine_iters", 0))]}[method]
    out = output_buffers(rt, size)
    args = ([pbuf] + [rt.buffer(b) for b in bufs] + scalars
            + [out["depth"], out["status"], out["normal"], out["steps"]] + extra)
    import pyopencl as cl
    name = "trace_sphere_packet" if lanes != 1 else KERNELS[method]
    kernel = cl.Kernel(prg, name)  # a fresh kernel object: its arguments are ours
    return Trace(scene, method, p, rt, size, kernel, args, out, build_ms, lanes)


def render(scene: Scene, method: str = "sphere", **kw) -> Frame:
    """Trace one frame (see `prepare` for the arguments)."""
    return prepare(scene, method, **kw).run()


def eval_cl(scene: Scene, points: np.ndarray, *, precision: str = "float", device=None):
    """(f, d) of the scene at points (n, 3) evaluated by the OpenCL code (for the tests)."""
    import pyopencl as cl
    rt = clrt.runtime(device)
    rtype = np.float64 if precision == "double" else np.float32
    prg, pbuf = scene_program(rt, scene, precision, need=None)
    pts = np.ascontiguousarray(points, dtype=rtype)
    n = len(pts)
    fb, db = rt.empty(n * pts.itemsize), rt.empty(n * pts.itemsize)
    cl.Kernel(prg, "eval_fd")(rt.queue, (n,), None, pbuf, rt.buffer(pts), np.int32(n), fb, db).wait()
    f, d = np.empty(n, rtype), np.empty(n, rtype)
    cl.enqueue_copy(rt.queue, f, fb)
    cl.enqueue_copy(rt.queue, d, db)
    return f, d


def camera_dirs_cl(scene: Scene, *, precision: str = "float", device=None) -> np.ndarray:
    """(H, W, 3) ray directions computed by the OpenCL camera code."""
    import pyopencl as cl
    rt = clrt.runtime(device)
    rtype = np.float64 if precision == "double" else np.float32
    prg, _ = scene_program(rt, scene, precision, need=None)
    W, H = scene.camera.size
    out = rt.empty(W * H * 3 * np.dtype(rtype).itemsize)
    cl.Kernel(prg, "camera_rays")(rt.queue, (W, H), None, rt.buffer(scene.camera.cl_args().astype(rtype)), out).wait()
    host = np.empty((H, W, 3), rtype)
    cl.enqueue_copy(rt.queue, host, out)
    return host
