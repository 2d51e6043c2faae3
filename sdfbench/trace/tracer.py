"""`Trace`: a prepared render behind one interface for every tracer (program, arguments, output
buffers), and the plumbing every tracer shares (common arguments, outputs, frame metadata)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .. import tolerances
from ..errors import InputError
from ..frame import HIT, Frame
from ..methods import TRACER_FILES, Method
from ..scene.model import Scene
from ..scene.textures import uv_texture
from ..versions import library_versions
from . import runtime as clrt
from .rays import RAY_STRIDE, ray_buffer

# Pixels (x, y) one work-item traces, by lanes: packet.cl's two packets of TILE_X x LANES / TILE_X
PACKET_TILE = {1: (1, 1), 8: (4, 4), 16: (4, 8)}


def packet_grid(size, lanes: int) -> tuple[int, int]:
    """The global size of a packet kernel at frame `size` (W, H): one work-item a PACKET_TILE."""
    (W, H), (tx, ty) = size, PACKET_TILE[lanes]
    return -(-W // tx), -(-H // ty)


@dataclass
class Trace:
    """A prepared render: program, kernel arguments and output buffers.

    `prep` holds what the method's preparation measured (``preprocess_ms``, ``upload_ms``: the
    entries `Method.records` names), `grid` the distance grid it traced (or None).
    """

    scene: Scene
    method: Method
    params: dict
    rt: clrt.Runtime
    size: tuple
    kernel: object
    args: list
    outputs: dict
    build_ms: float
    lanes: int = 1  # rays per packet (1: scalar); a work-item traces PACKET_TILE[lanes] pixels
    prep: dict = field(default_factory=dict)
    grid: object = None
    passes: dict = field(
        default_factory=dict
    )  # name -> PixelPass after the primary kernel (shadow, texture)

    def launch(self):
        if self.lanes == 1:
            return self.rt.launch(self.kernel, self.size, *self.args)
        return self.kernel(
            self.rt.queue, packet_grid(self.size, self.lanes), self.rt.packet_local_size, *self.args
        )

    def time(self, repeats: int = 5, warmup: int = 1) -> list[float]:
        """Kernel milliseconds of `repeats` launches after `warmup` (profiling events)."""
        for _ in range(warmup):
            self.launch().wait()
        return [clrt.event_ms(self.launch()) for _ in range(repeats)]

    def time_pass(self, name: str, repeats: int = 5, warmup: int = 1) -> list[float]:
        """Kernel milliseconds of a pass (``shadow``, ``texture``), after one primary launch it reads."""
        self.launch().wait()
        ps = self.passes[name]
        for _ in range(warmup):
            ps.time_ms(self.rt, self.size)
        return [ps.time_ms(self.rt, self.size) for _ in range(repeats)]

    def run(self) -> Frame:
        t = time.perf_counter()
        kernel_ms = clrt.event_ms(self.launch())
        pass_ms = {f"{name}_ms": ps.time_ms(self.rt, self.size) for name, ps in self.passes.items()}
        frame = self.read()
        frame.meta["timings"] = {
            "kernel_ms": kernel_ms,
            "build_ms": self.build_ms,
            "host_ms": (time.perf_counter() - t) * 1e3,
            **self.prep,
            **pass_ms,
        }
        return frame

    def read(self) -> Frame:
        import pyopencl as cl

        W, H = self.size
        real = np.float64 if self.params.get("precision") == "double" else np.float32
        host = {
            "depth": np.empty((H, W), real),
            "status": np.empty((H, W), np.uint8),
            "normal": np.empty((H, W, 3), np.float32),
            "steps": np.empty((H, W), np.int32),
            "t_end": np.empty((H, W), real),
        }
        for k, a in host.items():
            cl.enqueue_copy(self.rt.queue, a, self.outputs[k])
        self.rt.queue.finish()
        frame = primary_frame(
            self.scene, self.method.name, self.params, self.size, host, self.rt.info(), self.grid
        )
        got = {k: v for ps in self.passes.values() for k, v in ps.read(self.rt).items()}
        if "shadow" in got:
            shadow, steps = got["shadow"], got["shadow_steps"]
            frame.extra["shadow"] = shadow
            counts = np.bincount(
                shadow[frame.hit].ravel(), minlength=3
            )  # over the hits, every light
            frame.meta["shadows"] = {
                "lit": int(counts[0]),
                "shadow": int(counts[1]),
                "undecided": int(counts[2]),
                "steps_mean": float(steps[host["status"] == HIT].mean())
                if frame.hit.any()
                else 0.0,
                "steps_total": int(steps.sum()),
            }
        for k in ("uv", "uv_fallback"):  # the texture pass, where the scene's texture has (u, v)
            if k in got:
                frame.extra[k] = got[k]
        if "uv" in got:
            frame.meta["uv_texels"] = self.scene.texture.texels
        if "uv_fallback" in got:
            frame.meta["uv_fallback"] = int(got["uv_fallback"][frame.hit].sum())
        if "color" in got:  # the shading pass: lighting.shade_point in OpenCL
            frame.extra["color"] = got["color"]
        return frame


@dataclass
class PixelPass:
    """Kernels after the primary one (the shadow rays, the texture, the shading), launched in order,
    reading the primary kernel's status, normals and t_hit: `launches` holds (kernel, args, global
    size, local size), a global size of None being one work-item per pixel."""

    launches: list
    outputs: dict  # name -> (buffer, host shape, dtype)

    def launch(self, rt, size) -> list:
        """Enqueue every kernel of the pass; their events."""
        return [
            rt.launch(k, size, *args) if g is None else k(rt.queue, g, local, *args)
            for k, args, g, local in self.launches
        ]

    def time_ms(self, rt, size) -> float:
        """Kernel milliseconds of one run of the pass (its kernels' profiling events, summed)."""
        return sum(clrt.event_ms(e) for e in self.launch(rt, size))

    def read(self, rt) -> dict:
        import pyopencl as cl

        out = {k: np.empty(shape, dtype) for k, (_, shape, dtype) in self.outputs.items()}
        for k, (buf, _, _) in self.outputs.items():
            cl.enqueue_copy(rt.queue, out[k], buf)
        rt.queue.finish()
        return out


def _kernel(
    prg, kernel: str, groups: tuple, pool: dict, p: dict, real, size=None, local=None
) -> tuple:
    """(kernel, args, global size, local size) of one launch, its arguments taken by name from `pool`."""
    import pyopencl as cl

    from .programs import ARGS, kernel_args

    names = {a.name for g in groups for a in ARGS[g]}
    return (
        cl.Kernel(prg, kernel),
        kernel_args(groups, {k: v for k, v in pool.items() if k in names}, p, real),
        size,
        local,
    )


def _pass(prg, kernel: str, groups: tuple, pool: dict, p: dict, real, outputs: dict) -> PixelPass:
    return PixelPass([_kernel(prg, kernel, groups, pool, p, real)], outputs)


def _packet_shadow(
    rt,
    prg,
    method: Method,
    pool: dict,
    values: dict,
    p: dict,
    size,
    lanes: int,
    real,
    outputs: dict,
) -> PixelPass:
    """The shadow pass of a packet form: for each light, its shadow rays (the OpenCL backend's ``shadow_rays``),
    traced by the method's primary packet kernel into scratch outputs, then resolved into the mask
    (kernels/shadow.cl)."""
    W, H = size
    n = W * H
    scratch = {
        "rays": rt.empty(RAY_STRIDE_BYTES[real] * n),
        "depth": rt.empty(4 * n),
        "status": rt.empty(n),
        "normal": rt.empty(12 * n),
        "steps": rt.empty(4 * n),
        "t_end": rt.empty(4 * n),
        "t_hit": rt.empty(4 * n),
    }
    grid = packet_grid(size, lanes)
    ocl = method.backend("opencl")
    kernel, groups = ocl.shadow_rays
    launches = []
    for i in range(pool["n_lights"]):
        launches.append(
            _kernel(
                prg, kernel, groups, {**pool, "light": i, "shadow_rays": scratch["rays"]}, p, real
            )
        )
        launches.append(
            _kernel(
                prg,
                ocl.packet_kernel,
                ocl.args,
                {**values, **scratch, "ray_mode": 0},
                p,
                real,
                grid,
                rt.packet_local_size,
            )
        )  # the shadow rays: read from the scratch buffer
        launches.append(
            _kernel(
                prg,
                "shadow_resolve",
                ("SHADOW_RESOLVE_ARGS",),
                {**pool, "light": i, "sh_status": scratch["status"], "sh_steps": scratch["steps"]},
                p,
                real,
            )
        )
    return PixelPass(launches, outputs)


RAY_STRIDE_BYTES = {np.float32: 4 * RAY_STRIDE, np.float64: 8 * RAY_STRIDE}
LIGHT_STRIDE = 4  # kernels/shadow.cl: type (0 directional, 1 point), then to_light or position


def light_rows(scene: Scene) -> np.ndarray:
    """(n_lights, LIGHT_STRIDE) float64 of the scene's lights, as the shadow pass reads them."""
    return np.array(
        [
            [
                0.0 if l.type == "directional" else 1.0,
                *(l.to_light if l.type == "directional" else l.position),
            ]
            for l in scene.lights
        ],
        np.float64,
    ).reshape(-1, LIGHT_STRIDE)


def pixel_passes(
    rt,
    prg,
    scene: Scene,
    method: Method,
    p: dict,
    values: dict,
    outputs: dict,
    size,
    real,
    lanes: int = 1,
) -> dict:
    """The passes of a lit scene after the primary kernel (none for an unlit one), in order:
    ``shadow`` (kernels/shadow.cl; a packet form's with its packet kernel, `_packet_shadow`), for a
    textured scene ``texture`` (kernels/texture.cl), then
    ``shade`` (kernels/shade.cl), their arguments from the primary kernel's `values` and `outputs`
    and the method parameters `p`."""
    if not scene.lights:
        return {}
    W, H = size
    n = len(scene.lights)
    sh, st = rt.empty(W * H * n), rt.empty(4 * W * H)
    pool = {
        **values,
        "box": rt.buffer(scene.bounds.ravel().astype(real)),
        "lights": rt.buffer(light_rows(scene).astype(real)),
        "n_lights": n,
        "status": outputs["status"],
        "normal": outputs["normal"],
        "t_hit": outputs["t_hit"],
        "shadow": sh,
        "shadow_steps": st,
        "shadow_offset": p.get("shadow_offset", 0.0),
        "shadow_fixed": p.get("shadow_rule", "doubling"),
    }
    read = {"shadow": (sh, (H, W, n), np.uint8), "shadow_steps": (st, (H, W), np.int32)}
    ocl = method.backend("opencl")
    packet = lanes != 1 and ocl.shadow_rays is not None
    out = {
        "shadow": (
            _packet_shadow(rt, prg, method, pool, values, p, size, lanes, real, read)
            if packet
            else _pass(prg, ocl.shadow_kernel, ocl.shadow_args, pool, p, real, read)
        )
    }
    alb = rt.empty(12 * W * H if scene.textured else 4)
    if scene.textured:
        uv = uv_texture(scene.shape, scene.texture)
        uvb, fbb = rt.empty(8 * W * H if uv else 4), rt.empty(W * H if uv else 4)
        read = {"albedo": (alb, (H, W, 3), np.float32)}
        if uv:  # the frame's uv (and uv_fallback for the particle flow)
            read["uv"] = (uvb, (H, W, 2), np.float32)
            if scene.texture.type == "particle":
                read["uv_fallback"] = (fbb, (H, W), np.bool_)
        out["texture"] = _pass(
            prg,
            "texture_pass",
            ("TEXTURE_ARGS",),
            {**pool, "albedo": alb, "uv": uvb, "uv_fallback": fbb},
            p,
            real,
            read,
        )
    col = rt.empty(12 * W * H)
    out["shade"] = _pass(
        prg,
        "shade_pass",
        ("SHADE_ARGS",),
        {**pool, "albedo": alb, "color": col},
        p,
        real,
        {"color": (col, (H, W, 3), np.float32)},
    )
    return out


def primary_frame(
    scene: Scene, method: str, params: dict, size, host: dict, device: dict, grid=None
) -> Frame:
    """The `Frame` of a tracer's primary rays from its outputs `host` (depth, status, normal,
    steps, t_end), whichever backend traced them; `device` describes the device."""
    host = dict(host)
    meta = frame_meta(scene, method, params, size, None)
    meta["device"] = device
    meta["rays"] = "kernel" if ray_mode(scene, params) else "host"  # made in the kernel, or read
    if grid is not None:
        meta["grid"] = grid.describe()
    t_end = host.pop("t_end")
    if params.get("landing", "off") != "off":  # a landed hit's t_end is its bracket's outside end
        hit = host["status"] == HIT
        fallback = int(np.sum(hit & (t_end == host["depth"])))
        meta["landing"] = {"landed": int(hit.sum()) - fallback, "fallback": fallback}
    return Frame(**host, meta=meta, extra={"t_end": t_end})


def frame_meta(scene: Scene, method: str, params: dict, size, rt: clrt.Runtime | None) -> dict:
    return {
        "scene": scene.name,
        "scene_hash": scene.hash,
        "method": method,
        "params": params,
        "size": list(size),
        "device": rt.info() if rt else None,
        "unsafe_bounds": scene.unsafe,
        "versions": library_versions(),
    }


def common_values(rt: clrt.Runtime, scene: Scene, p: dict, size, real) -> tuple[dict, dict]:
    """(values, outputs): the values of the common arguments (`programs.ARGS`) that no parameter
    carries, by name, and the output buffers among them."""
    W, H = size
    n = W * H
    b = np.dtype(real).itemsize  # depth and t_end in the trace's precision
    out = {
        "depth": rt.empty(b * n),
        "status": rt.empty(n),
        "normal": rt.empty(12 * n),
        "steps": rt.empty(4 * n),
        "t_end": rt.empty(b * n),
        "t_hit": rt.empty(4 * n),
    }
    mode = ray_mode(scene, p)
    values = {
        "cam": rt.buffer(
            scene.camera.with_size(size).cl_args(scene.bounds, p["t_max"]).astype(real)
        ),
        "rays": rt.empty(4) if mode else rt.buffer(ray_buffer(scene, size, p["t_max"], real)),
        "ray_mode": mode,
        "eps_rel": p.get("eps_mode") == "relative",
        "h_normal": normal_step(scene, p.get("precision", "float")),
        **out,
    }
    return values, out


# The kernels make their camera rays (common.cl's make_ray: no ray buffer read) where the entries'
# rounding is far below what the trace resolves: RAY_ROUNDINGS roundings of the largest coordinate
# (the eye's or the bounds'), at most 1/RAY_EPS_SHARE of eps and 2^-RAY_FEATURE_BITS of the smallest
# feature.  Elsewhere (a far scene) the host's float64 entries, rounded once, are read.
RAY_ROUNDINGS = 8  # measured: entries and t0 within 4.7 of the kernels (tests/test_tracers.py)
RAY_EPS_SHARE = 16
RAY_FEATURE_BITS = 16


def ray_mode(scene: Scene, p: dict) -> int:
    """1 where the kernels make the camera rays of `scene` with parameters `p` themselves, 0 where
    they read the host's (`RAY_ROUNDINGS`); a frame's ``meta["rays"]`` says which."""
    spacing = (
        FLOAT64_EPS if p.get("precision") == "double" else FLOAT32_EPS
    ) / 2  # the unit roundoff
    reach = max(float(np.abs(scene.camera.eye).max()), float(np.abs(scene.bounds).max()))
    err = RAY_ROUNDINGS * spacing * reach
    eps = p.get("eps", np.inf)
    if p.get("eps_mode") == "relative":  # eps t: at the bounds' nearest point, the smallest t
        eps *= float(
            np.linalg.norm(
                np.maximum(
                    np.maximum(
                        scene.bounds[0] - scene.camera.eye, scene.camera.eye - scene.bounds[1]
                    ),
                    0,
                )
            )
        )
    return int(err <= eps / RAY_EPS_SHARE and err <= feature_size(scene) * 2.0**-RAY_FEATURE_BITS)


def feature_size(scene: Scene) -> float:
    """The scene's smallest feature, or its bounds' thinnest side where that is smaller (a mesh
    has no feature of its own)."""
    return min(scene.smallest_feature, float((scene.bounds[1] - scene.bounds[0]).min()))


def normal_step(scene: Scene, precision: str) -> float:
    """The normals' central-difference step before the kernels' float-spacing floor
    (`tolerances.NORMAL_H_ROOT`)."""
    return tolerances.NORMAL_H_ROOT[precision] * feature_size(scene)


# A float resolves a coordinate of magnitude R to R * 2^-23 (float32) or R * 2^-52 (float64); a
# feature spanning fewer than this many such steps is not traced but rounded (a unit sphere at 1e7
# falls below float32's spacing there, an eye at 1e17 below float64's).
FEATURE_ULPS = 8
FLOAT32_EPS = 2.0**-23
FLOAT64_EPS = 2.0**-52


def check_precision(scene: Scene, precision: str, method: Method) -> None:
    """Refuse, with the numbers, a trace whose rays cannot resolve the scene's smallest feature
    (`FEATURE_ULPS` steps across it): the entries into the bounds are computed in float64 from the
    eye (any precision), and a float32 trace marches at coordinates up to the bounds' largest."""
    feature = feature_size(scene)
    eye = float(np.abs(scene.camera.eye).max())
    if eye * FLOAT64_EPS * FEATURE_ULPS > feature:
        raise InputError(
            scene.path,
            "camera.eye",
            f"float64 spacing at the eye's |x| = {eye:.3g} is "
            f"{eye * FLOAT64_EPS:.3g}, too coarse for the smallest feature {feature:.3g} (it needs "
            f"{FEATURE_ULPS} steps across): the rays' entries cannot be placed; move the eye closer",
        )
    if precision != "float":
        return
    reach = float(np.abs(scene.bounds).max())
    step = reach * FLOAT32_EPS
    if step * FEATURE_ULPS > feature:
        fix = (
            "--precision double (or move the scene near the origin)"
            if "precision" in method.params and method.preparation is None
            else "an analytic method with --precision double, or a scene near the origin"
        )
        raise InputError(
            scene.path,
            "shape",
            f"float32 spacing at |x| = {reach:.3g} is {step:.3g}, too coarse for the "
            f"smallest feature {feature:.3g} (it needs {FEATURE_ULPS} steps across): trace with {fix}",
        )


def kernel_files(lanes: int, scene: Scene | None = None) -> tuple:
    """The kernel files of a tracer program: every tracer's files (`methods.TRACER_FILES`), so
    that one program of a scene, precision and lane count serves every method (a report renders
    each scene by all of them: one build, not one for the analytic kernels and one for the grid's),
    with the packet kernels' file for lanes 8 and 16, and for a lit scene the passes' (after
    trace.cl: grid.cl's shadow kernel needs shadow.cl)."""
    files = TRACER_FILES + (("packet.cl",) if lanes != 1 else ())
    if scene is not None and scene.lights:
        flow = (
            scene.texture is not None
            and scene.texture.type == "particle"
            and not scene.texture.precompute
        )
        files = (
            ("trace.cl", "shadow.cl")
            + (("particle.cl",) if flow else ())
            + (("texture.cl",) if scene.textured else ())
            + ("shade.cl",)
            + files
        )
    return tuple(dict.fromkeys(files))
