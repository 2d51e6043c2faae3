"""Distance grids (docs/design.md, Distance grid file): the scene sampled over its sampling domain,
occupancy f < 0, and a signed sample-to-sample distance by one of three methods.

- ``danielsson``: vector propagation (Danielsson 1980) on the device: every voxel carries the
  integer vector to its nearest voxel of the other class, passed slice by slice along +-x, +-z
  and +-y, each voxel taking the best of the 3 x 3 voxels of the previous slice;
- ``exact``: the same quantity exactly (scipy's EDT, two calls);
- ``sampled``: the scene's own distance bound d at the samples.

``--variant paper`` runs the method's simplified window instead: one forward raster pass with the
three neighbours -x, -y, -z and one backward pass with +x, +y, +z.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .. import fileio
from ..codegen.emit import emit_scene
from ..errors import InputError
from ..scene import sampling
from ..scene.model import Scene
from . import runtime as clrt
from .programs import program_source
from .tracer import kernel_files

METHODS = ("danielsson", "exact", "sampled")
VARIANTS = ("full", "paper")


@dataclass
class DistanceGrid:
    """distance : (nx, ny, nz) float32; inside : same shape bool; origin (3,) float64; spacing h."""

    distance: np.ndarray
    inside: np.ndarray
    origin: np.ndarray
    spacing: float
    meta: dict = field(default_factory=dict)
    channels: np.ndarray | None = None  # (nx, ny, nz, C) float32: a particle texture's helper point

    def describe(self) -> dict:
        """The grid a frame was traced on, for its ``meta``: shape, origin, spacing, transform."""
        return {
            "shape": list(self.distance.shape),
            "origin": [float(v) for v in self.origin],
            "spacing": float(self.spacing),
            "method": self.meta.get("method"),
            "variant": self.meta.get("variant"),
        }

    def save(self, path) -> None:
        arrays = {
            "distance": self.distance.astype(np.float32),
            "inside": self.inside,
            "origin": np.asarray(self.origin, np.float64),
            "spacing": np.float64(self.spacing),
            "meta": np.array(fileio.dumps({"format_version": 1, **self.meta})),
        }
        if self.channels is not None:
            arrays["channels"] = self.channels.astype(np.float32)
        fileio.write_npz(path, arrays)


def grid_bytes(shape, method: str) -> int:
    """Host + device bytes a distance grid of `shape` needs (checked before allocating)."""
    n = int(np.prod(shape))
    per = 4 + 1 + 4  # samples (float32), occupancy, distance
    if method == "danielsson":
        # two padded layouts of 3 shorts + a class byte, and the device's result (kept by the
        # runtime for the next transform of this size: Runtime.scratch)
        per += 2 * 7 * padded_voxels(shape) / n + 4
    elif method == "exact":
        per += 2 * 8 + 8  # scipy's float64 outputs and its index workspace
    return int(n * per)


def _program(rt, scene: Scene):
    code = emit_scene(scene.opencl_shape)
    prg = rt.build(
        program_source(code, *kernel_files(1))
    )  # an unlit scene's grid tracer builds the same
    return prg, rt.buffer(code.params.astype(np.float32))


def sample_on_device(scene: Scene, grid: sampling.Grid, rt) -> np.ndarray:
    """f (float32, (nx, ny, nz)) at the grid samples, evaluated by the scene's OpenCL code (a
    scene with a GLSL map: its own f, in float64 on GL, rounded once)."""
    import pyopencl as cl

    if scene.user_maps:
        return sampling.sample(scene.f, grid).astype(np.float32)

    prg, pbuf = _program(rt, scene)
    out = rt.empty(grid.count * 4)
    nx, ny, nz = grid.shape
    rt.launch(
        cl.Kernel(prg, "sample_grid"),
        (nx, ny, nz),
        pbuf,
        np.float32(grid.origin[0]),
        np.float32(grid.origin[1]),
        np.float32(grid.origin[2]),
        np.float32(grid.h),
        np.int32(nx),
        np.int32(ny),
        np.int32(nz),
        out,
    ).wait()
    host = np.empty(grid.shape, np.float32)
    cl.enqueue_copy(rt.queue, host, out)
    return host


LANES = 16  # voxels per work-item in dt_pass (distance.cl)


def _lane_pitch(n: int) -> int:
    """Padded length of the lane axis: one pad voxel each side, the data rounded up to 16 lanes."""
    return -(-n // LANES) * LANES + 2


def padded_voxels(shape) -> int:
    """Voxels in the larger of the two padded layouts of the full transform (distance.cl)."""
    nx, ny, nz = shape
    return max((nx + 2) * (ny + 2) * _lane_pitch(nz), (nx + 2) * (nz + 2) * _lane_pitch(ny))


def vector_transform(
    inside: np.ndarray, h: float, rt, *, variant: str = "full", breakdown: dict | None = None
) -> tuple[np.ndarray, float]:
    """Signed Danielsson distance (float32, inside's shape) and its kernel time in ms.

    inside : (nx, ny, nz) bool.  ``full``: raster passes +-x, +-z (layout x, z, y), then +-y
    (layout x, y, z), each slice from the 3 x 3 voxels of the previous one (distance.cl).
    breakdown : if given, filled with the kernel ms of each stage (``dt_load``, ``pass +x``, ...)
    and ``gaps``, the idle time between consecutive launches (benchmarks/transform.py --breakdown).
    """
    import pyopencl as cl

    prg = rt.build(cl_source())
    k = {
        name: cl.Kernel(prg, name)
        for name in (
            "dt_init",
            "dt_paper_plane",
            "dt_signed",
            "dt_pass",
            "dt_load",
            "dt_swap",
            "dt_finish",
        )
    }
    nx, ny, nz = inside.shape
    n = inside.size
    q, i32 = rt.queue, np.int32
    occ = rt.buffer(inside.astype(np.uint8))
    host = np.empty(inside.shape, np.float32)
    events = []  # (stage, event), in launch order
    if variant == "paper":
        out, vout, vin = rt.empty(4 * n), rt.empty(8 * n), rt.empty(8 * n)
        for v, feature in ((vout, 1), (vin, 0)):
            events.append(("dt_init", rt.launch(k["dt_init"], (n,), occ, i32(feature), i32(n), v)))
            for direction in (1, -1):
                planes = (
                    range(0, nx + ny + nz - 2) if direction > 0 else range(nx + ny + nz - 3, -1, -1)
                )
                for kk in planes:
                    events.append(
                        (
                            "dt_paper_plane",
                            rt.launch(
                                k["dt_paper_plane"],
                                (nx, ny),
                                v,
                                i32(nx),
                                i32(ny),
                                i32(nz),
                                i32(kk),
                                i32(direction),
                            ),
                        )
                    )
        events.append(
            (
                "dt_signed",
                rt.launch(k["dt_signed"], (n,), occ, vout, vin, np.float32(h), i32(n), out),
            )
        )
        cl.enqueue_copy(q, host, out)
    else:
        cap = padded_voxels(inside.shape)
        m2, k2 = _lane_pitch(nz), _lane_pitch(ny)

        def passes(axis, vp, vr, vl, cls, n_pass, n_rows, pitch, sa, sr):
            # one launch a slice, each taking only its slice index anew: pyopencl's kernel call sets
            # every argument and costs 40-60 us, longer than a 128^3 slice's kernel (measured)
            kp, groups = k["dt_pass"], (pitch - 2) // LANES
            size, local = rt.nd_range((groups, n_rows))
            for direction in (1, -1):
                stage = f"pass {'+' if direction > 0 else '-'}{axis}"
                kp.set_args(vp, vr, vl, cls, i32(sa), i32(sr), i32(0), i32(direction), i32(groups))
                slices = range(2, n_pass + 1) if direction > 0 else range(n_pass - 1, 0, -1)
                for (
                    s
                ) in slices:  # padded slice index; the first slice of each pass has no predecessor
                    kp.set_arg(6, i32(s))
                    events.append((stage, cl.enqueue_nd_range_kernel(q, kp, size, local)))

        # per layout vx, vy, vz (short) and the class (char), then the result
        with rt.scratch(*(2 * [2 * cap, 2 * cap, 2 * cap, cap]), 4 * n) as bufs:
            xzy, xyz, out = bufs[:4], bufs[4:8], bufs[8]
            vx, vy, vz, cls = xzy
            events.append(
                (
                    "dt_load",
                    rt.launch(
                        k["dt_load"],
                        (nz + 2, nx + 2),
                        occ,
                        *xzy,
                        i32(nx),
                        i32(ny),
                        i32(nz),
                        i32(k2),
                    ),
                )
            )
            passes("x", vx, vz, vy, cls, nx, nz, k2, (nz + 2) * k2, k2)  # along x, rows z, lanes y
            passes("z", vz, vx, vy, cls, nz, nx, k2, k2, (nz + 2) * k2)  # along z, rows x, lanes y
            events.append(
                (
                    "dt_swap",
                    rt.launch(
                        k["dt_swap"],
                        (m2, ny + 2, nx + 2),
                        *xzy,
                        *xyz,
                        i32(nz),
                        i32(ny),
                        i32(k2),
                        i32(m2),
                    ),
                )
            )
            vx, vy, vz, cls = xyz
            passes("y", vy, vx, vz, cls, ny, nx, m2, m2, (ny + 2) * m2)  # along y, rows x, lanes z
            events.append(
                (
                    "dt_finish",
                    rt.launch(
                        k["dt_finish"],
                        (nz, ny, nx),
                        *xyz,
                        i32(ny),
                        i32(nz),
                        i32(m2),
                        np.float32(h),
                        out,
                    ),
                )
            )
            cl.enqueue_copy(q, host, out)
    q.finish()
    times = [(stage, clrt.event_ms(e)) for stage, e in events]
    if breakdown is not None:
        for stage, ms in times:
            breakdown[stage] = breakdown.get(stage, 0.0) + ms
        info = cl.profiling_info
        ends = [e.get_profiling_info(info.END) for _, e in events]
        starts = [e.get_profiling_info(info.START) for _, e in events]
        breakdown["gaps"] = sum(max(b - a, 0) for a, b in zip(ends[:-1], starts[1:])) * 1e-6
    return host, sum(ms for _, ms in times)


def cl_source() -> str:
    from .. import paths

    return paths.kernel_text("distance.cl")


def exact_transform(inside: np.ndarray, h: float) -> np.ndarray:
    """distance_transform_edt(~inside) * h - distance_transform_edt(inside) * h (scipy)."""
    from scipy.ndimage import distance_transform_edt

    return (distance_transform_edt(~inside) * h - distance_transform_edt(inside) * h).astype(
        np.float32
    )


def edt_signed(inside: np.ndarray, h: float, threads: int | None = None) -> np.ndarray:
    """The same signed quantity with the `edt` package (the speed peer), signed against signed,
    on `threads` (default: the cores this process may use, as the tracers' device does)."""
    import edt

    from ..versions import usable_cores

    threads = threads or usable_cores()
    a = inside.astype(np.uint8)
    return (
        edt.edt(1 - a, anisotropy=(h, h, h), parallel=threads)
        - edt.edt(a, anisotropy=(h, h, h), parallel=threads)
    ).astype(np.float32)


def distance_grid(
    scene: Scene,
    res: int,
    *,
    method: str = "danielsson",
    variant: str = "full",
    cube: bool = False,
    device=None,
) -> DistanceGrid:
    """Build the distance grid file's content; refuses (InputError) a grid that will not fit."""
    if method not in METHODS:
        raise InputError(
            "--method", "", f"unknown distance method {method!r} (known: {', '.join(METHODS)})"
        )
    grid = sampling.sampling_grid(scene.bounds, res, cube=cube)
    sampling.check_memory(
        grid_bytes(grid.shape, method), f"a {'x'.join(map(str, grid.shape))} {method} grid"
    )
    rt = clrt.runtime(device)
    # the programs first, timed apart (a first build costs far more than sampling a small grid;
    # the runtime keeps them, so the timed passes below build nothing)
    tb = time.perf_counter()
    if method != "sampled":
        _program(rt, scene)
    if method == "danielsson":
        rt.build(cl_source())
    t0 = time.perf_counter()
    if method == "sampled":
        f, d = scene.fd(_points(grid))
        vals, dist = f.astype(np.float32), d.astype(np.float32)
    else:
        vals = sample_on_device(scene, grid, rt)
    t1 = time.perf_counter()
    inside = vals < 0
    if not inside.any() or inside.all():
        raise InputError(
            scene.path,
            "shape",
            f"the grid at res {res} is {'empty' if not inside.any() else 'full'}: "
            "no inside/outside boundary to measure distance to",
        )
    kernel_ms = None
    if method == "danielsson":
        dist, kernel_ms = vector_transform(inside, grid.h, rt, variant=variant)
    elif method == "exact":
        dist = exact_transform(inside, grid.h)
    t2 = time.perf_counter()
    channels = None
    if (
        scene.texture is not None and scene.texture.type == "particle"
    ):  # the method's extra channels
        from ..scene.textures import CHANNEL_NAMES
        from .particle import build_channels

        channels = build_channels(scene, rt, grid).values
    meta = {
        "method": method,
        "variant": variant if method == "danielsson" else None,
        "res": res,
        "cube": cube,
        "shape": list(grid.shape),
        "scene": scene.name,
        "scene_hash": scene.hash,
        "device": rt.name,
        "timings": {
            "build_s": t0 - tb,
            "sampling_s": t1 - t0,
            "transform_s": t2 - t1,
            "transform_kernel_ms": kernel_ms,
        },
    }
    if channels is not None:
        meta["channels"] = list(CHANNEL_NAMES)
        meta["timings"]["channels_s"] = time.perf_counter() - t2
    return DistanceGrid(dist, inside, grid.origin, grid.h, meta, channels)


def _points(grid: sampling.Grid) -> np.ndarray:
    ax = grid.axes()
    return np.stack(np.meshgrid(*ax, indexing="ij"), -1)
