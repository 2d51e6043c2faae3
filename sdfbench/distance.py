"""Distance grids (DESIGN.md, distance grid file): the scene sampled over its sampling domain,
occupancy f < 0, and a signed sample-to-sample distance by one of three methods.

- ``danielsson``: vector propagation (Danielsson 1980) on the device: every voxel carries the
  integer vector to its nearest feature voxel, passed along lines in both directions of each
  axis (a forward and a reverse sub-scan per axis), the axis passes repeated `rounds` times;
- ``exact``: the same quantity exactly (scipy's EDT, two calls);
- ``sampled``: the scene's own distance bound d at the samples.

``--variant paper`` runs the method's simplified window instead: one forward raster pass with the
three neighbours -x, -y, -z and one backward pass with +x, +y, +z.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import clrt, fileio, sampling
from .codegen import emit_scene, program_source
from .errors import InputError
from .scene import Scene

METHODS = ("danielsson", "exact", "sampled")
VARIANTS = ("full", "paper")
DANIELSSON_ROUNDS = 1


@dataclass
class DistanceGrid:
    """distance : (nx, ny, nz) float32; inside : same shape bool; origin (3,) float64; spacing h."""

    distance: np.ndarray
    inside: np.ndarray
    origin: np.ndarray
    spacing: float
    meta: dict = field(default_factory=dict)

    def save(self, path) -> None:
        fileio.write_npz(path, {"distance": self.distance.astype(np.float32), "inside": self.inside,
                                "origin": np.asarray(self.origin, np.float64),
                                "spacing": np.float64(self.spacing),
                                "meta": np.array(fileio.dumps({"format_version": 1, **self.meta}))})


def grid_bytes(shape, method: str) -> int:
    """Host + device bytes a distance grid of `shape` needs (checked before allocating)."""
    n = int(np.prod(shape))
    per = 4 + 1 + 4  # samples (float32), occupancy, distance
    if method == "danielsson":
        per += 2 * 8  # two short4 vector fields on the device
    elif method == "exact":
        per += 2 * 8 + 8  # scipy's float64 outputs and its index workspace
    return n * per


def _program(rt, scene: Scene):
    code = emit_scene(scene.shape, title=f"{scene.name} ({scene.hash})")
    prg = rt.build(program_source(code, "trace.cl", "grid.cl"))
    return prg, rt.buffer(code.params.astype(np.float32))


def sample_on_device(scene: Scene, grid: sampling.Grid, rt) -> np.ndarray:
    """f (float32, (nx, ny, nz)) at the grid samples, evaluated by the scene's OpenCL code."""
    import pyopencl as cl
    prg, pbuf = _program(rt, scene)
    out = rt.empty(grid.count * 4)
    nx, ny, nz = grid.shape
    cl.Kernel(prg, "sample_grid")(rt.queue, (nx, ny, nz), None, pbuf, np.float32(grid.origin[0]),
                                  np.float32(grid.origin[1]), np.float32(grid.origin[2]),
                                  np.float32(grid.h), np.int32(ny), np.int32(nz), out).wait()
    host = np.empty(grid.shape, np.float32)
    cl.enqueue_copy(rt.queue, host, out)
    return host


def vector_transform(inside: np.ndarray, h: float, rt, *, variant: str = "full",
                     rounds: int = DANIELSSON_ROUNDS) -> tuple[np.ndarray, float]:
    """Signed Danielsson distance (float32, inside's shape) and its kernel time in ms."""
    import pyopencl as cl
    prg = rt.build(cl_source())
    nx, ny, nz = inside.shape
    n = inside.size
    occ = rt.buffer(inside.astype(np.uint8))
    k = {name: cl.Kernel(prg, name) for name in
         ("dt_init", "dt_slice", "dt_paper_plane", "dt_signed", "dt_fill", "dt_signed1")}
    q = rt.queue
    events = []
    out = rt.empty(4 * n)
    if variant == "paper":
        vout, vin = rt.empty(8 * n), rt.empty(8 * n)
        for v, feature in ((vout, 1), (vin, 0)):
            events.append(k["dt_init"](q, (n,), None, occ, np.int32(feature), v))
            for direction in (1, -1):
                planes = range(0, nx + ny + nz - 2) if direction > 0 else range(nx + ny + nz - 3, -1, -1)
                for kk in planes:
                    events.append(k["dt_paper_plane"](q, (nx, ny), None, v, np.int32(nx), np.int32(ny),
                                                      np.int32(nz), np.int32(kk), np.int32(direction)))
        events.append(k["dt_signed"](q, (n,), None, occ, vout, vin, np.float32(h), out))
    else:
        v = rt.empty(8 * n)
        events.append(k["dt_fill"](q, (n,), None, v))
        shape, strides = (nx, ny, nz), (ny * nz, nz, 1)
        unit = [np.array(tuple(int(i == j) for j in range(3)) + (0,), dtype=cl.cltypes.short4) for i in range(3)]
        for _ in range(rounds):
            for axis in (0, 1, 2):
                a1, a2 = [i for i in range(3) if i != axis]
                for direction in (1, -1):
                    slices = range(1, shape[axis]) if direction > 0 else range(shape[axis] - 2, -1, -1)
                    for s in slices:
                        events.append(k["dt_slice"](
                            q, (shape[a1], shape[a2]), None, v, occ, np.int32(shape[a1]), np.int32(shape[a2]),
                            np.int32(strides[axis]), np.int32(strides[a1]), np.int32(strides[a2]),
                            np.int32(s), np.int32(direction), unit[axis], unit[a1], unit[a2]))
        events.append(k["dt_signed1"](q, (n,), None, occ, v, np.float32(h), out))
    host = np.empty(inside.shape, np.float32)
    cl.enqueue_copy(q, host, out)
    q.finish()
    return host, sum(clrt.event_ms(e) for e in events)


def cl_source() -> str:
    from .codegen import kernel_file
    return kernel_file("distance.cl")


def exact_transform(inside: np.ndarray, h: float) -> np.ndarray:
    """distance_transform_edt(~inside) * h - distance_transform_edt(inside) * h (scipy)."""
    from scipy.ndimage import distance_transform_edt
    return (distance_transform_edt(~inside) * h - distance_transform_edt(inside) * h).astype(np.float32)


def edt_signed(inside: np.ndarray, h: float, threads: int = 2) -> np.ndarray:
    """The same signed quantity with the `edt` package (the speed peer), signed against signed."""
    import edt
    a = inside.astype(np.uint8)
    return (edt.edt(1 - a, anisotropy=(h, h, h), parallel=threads)
            - edt.edt(a, anisotropy=(h, h, h), parallel=threads)).astype(np.float32)


def distance_grid(scene: Scene, res: int, *, method: str = "danielsson", variant: str = "full",
                  cube: bool = False, device=None) -> DistanceGrid:
    """Build the distance grid file's content; refuses (InputError) a grid that will not fit."""
    if method not in METHODS:
        raise InputError("--method", "", f"unknown distance method {method!r} (known: {', '.join(METHODS)})")
    grid = sampling.sampling_grid(scene.bounds, res, cube=cube)
    sampling.check_memory(grid_bytes(grid.shape, method), f"a {'x'.join(map(str, grid.shape))} {method} grid")
    rt = clrt.runtime(device)
    t0 = time.perf_counter()
    if method == "sampled":
        f, d = scene.fd(_points(grid))
        vals, dist = f.astype(np.float32), d.astype(np.float32)
    else:
        vals = sample_on_device(scene, grid, rt)
    t1 = time.perf_counter()
    inside = vals < 0
    if not inside.any() or inside.all():
        raise InputError(scene.path, "shape", f"the grid at res {res} is {'empty' if not inside.any() else 'full'}: "
                                              "no inside/outside boundary to measure distance to")
    kernel_ms = None
    if method == "danielsson":
        dist, kernel_ms = vector_transform(inside, grid.h, rt, variant=variant)
    elif method == "exact":
        dist = exact_transform(inside, grid.h)
    t2 = time.perf_counter()
    meta = {"method": method, "variant": variant if method == "danielsson" else None, "res": res,
            "cube": cube, "shape": list(grid.shape), "scene": scene.name, "scene_hash": scene.hash,
            "device": rt.name, "timings": {"sampling_s": t1 - t0, "transform_s": t2 - t1,
                                           "transform_kernel_ms": kernel_ms}}
    return DistanceGrid(dist, inside, grid.origin, grid.h, meta)


def _points(grid: sampling.Grid) -> np.ndarray:
    ax = grid.axes()
    return np.stack(np.meshgrid(*ax, indexing="ij"), -1)
