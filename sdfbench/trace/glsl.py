"""The GLSL backend of the sphere and grid tracers (``--backend glsl``): the same algorithms and
parameters as the OpenCL kernels, as compute shaders on the GL runtime (`sdfbench.gl`), behind the
same interface as `sdfbench.trace.tracer.Trace`, returning the same `Frame`.

A program is ``#version 450`` and a header (the shared constants of `programs.KERNEL_CONSTANTS`,
the status codes and camera layout, prefixed ``SDFB_``), ``kernels/scene.glsl``, the scene's
generated code (`sdfbench.codegen.glsl`), ``kernels/common.glsl`` and the method's shader
(``sphere.glsl``, ``grid.glsl``).  Each part starts with ``#line 1 N`` so that a compiler message
``N:LINE(COL)`` names the part and its line; in the generated part, the node it came from.

GLSL renders geometry: a lit scene's shadows, textures and shading are OpenCL's (the method
table's ``lit``), and the lit checks are not judged for this backend.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field

import numpy as np

from .. import gl, paths
from ..codegen.glsl import GLSLCode, GLSLUnsupported, emit_glsl
from ..errors import DeviceError, InputError
from ..frame import Frame
from ..methods import Method
from ..scene import params as P
from ..scene.model import Scene
from .programs import KERNEL_CONSTANTS, constant_defines
from .rays import RAY_STRIDE, ray_buffer
from .tracer import check_precision, normal_step, primary_frame, ray_mode

# Storage-buffer bindings of the programs (the header's SDFB_BIND_*).
BIND = {
    "P": 0,
    "CAM": 1,
    "RAYS": 2,
    "GRID": 3,
    "DEPTH": 4,
    "STATUS": 5,
    "NORMAL": 6,
    "STEPS": 7,
    "T_END": 8,
}
OUTPUTS = {
    "depth": gl.Output(BIND["DEPTH"], "f4"),
    "status": gl.Output(BIND["STATUS"], "i4"),
    "normal": gl.Output(BIND["NORMAL"], "f4", 4),
    "steps": gl.Output(BIND["STEPS"], "i4"),
    "t_end": gl.Output(BIND["T_END"], "f4"),
}
EVAL_ROW = 1024  # points a row of an evaluation program's item grid
TRACER_LOCAL = gl.LOCAL  # a tracer's work-group: pixels along x and y
CHUNK_ROWS = None  # rows a tracer's chunk at most (None: the GL limits'; tests make it small)
# llvmpipe ends an invocation's loops after this many iterations of them all (Mesa's loop limiter,
# LP_MAX_TGSI_LOOP_ITERATIONS, shared by every loop of a shader): past it a tracer's frame would
# be silently wrong, so a trace that may loop longer is refused there.
LLVMPIPE_LOOP_LIMIT = 65535


PART_LINES = 100_000  # part i of a program starts at line i * PART_LINES + 1 (`#line`)


@dataclass(frozen=True)
class Source:
    """A whole GLSL program and its parts, for messages: `parts` lists (name, the user's file or
    None) in order, part i (from 1) numbered from line ``i * PART_LINES + 1`` (compilers report
    the line; Mesa drops ``#line``'s source-string number); the generated scene code is the part
    named ``scene``."""

    text: str
    parts: tuple
    code: GLSLCode

    def part(self, line: int):
        """(name, user file or None, the line within the part) of a compiler's line number."""
        i, local = divmod(line, PART_LINES)
        if not 1 <= i <= len(self.parts):
            return "header", None, line
        return (*self.parts[i - 1], local)

    def where(self, line: int) -> str:
        """The part and line a compiler's line number names; in the generated code, the node."""
        name, user, local = self.part(line)
        if user is not None:
            return f"{user.path}:{local}"
        if name != "scene":
            return f"{name} line {local}"
        node = self.code.node_at(local)
        return f"generated line {local}" + (f" (from {node})" if node else "")


def program_source(
    scene: Scene,
    main: str,
    *,
    normals: str = "gradient",
    common: bool = True,
    defines: dict | None = None,
    raymarcher=None,
) -> Source:
    """The GLSL program of `scene` with the shader file `main` (``kernels/<main>``); `common`:
    with ``common.glsl`` (the tracers' shared steps); `raymarcher`: a user's trace file
    (`sdfbench.scene.glsl.UserGLSL`), after the scene's map (``sdfb_map``, its d)."""
    try:
        code = emit_glsl(scene.shape)
    except GLSLUnsupported as e:
        raise InputError(scene.path, "shape", f"the GLSL backend cannot write it: {e}") from None
    header = [
        "#version 450",
        f"layout(local_size_x = {TRACER_LOCAL[0]}, local_size_y = {TRACER_LOCAL[1]}) in;",
    ]
    header += constant_defines("SDFB_")
    header += [f"#define SDFB_BIND_{k} {v}" for k, v in BIND.items()]
    defs = {"SDFB_GRADIENT": int(code.gradient and normals == "gradient"), **(defines or {})}
    header += [f"#define {k} {v}" for k, v in defs.items()]
    header += [
        "uniform int sdfb_row0, sdfb_rows;  // the chunk's first row and its rows (gl.Program)"
    ]
    parts = [("scene.glsl", None, paths.kernel_text("scene.glsl"))]
    parts += [
        (u.path, u, u.float_source) for u in code.users
    ]  # the users' maps, before their calls
    parts.append(("scene", None, code.source))
    if common:
        parts.append(("common.glsl", None, paths.kernel_text("common.glsl")))
    if raymarcher is not None:
        parts.append(("map", None, MAP_WRAPPER))
        parts.append((raymarcher.path, raymarcher, raymarcher.float_source))
    parts.append((main, None, paths.kernel_text(main)))
    text = "\n".join(header) + "\n"
    for i, (_, _, body) in enumerate(parts, 1):
        text += f"#line {i * PART_LINES + 1}\n{body}\n"
    return Source(text, tuple((name, user) for name, user, _ in parts), code)


# The scene's map as a raymarcher sees it: its distance bound d (`float map(vec3 p)` in the
# user's file is renamed to this).
MAP_WRAPPER = "float sdfb_map(const vec3 p) { float f, d; sdfb_scene_fd(p, f, d); return d; }"


# a compiler's place in its log: Mesa's "0:LINE(COL)", NVIDIA's "0(LINE)"
_PLACE = re.compile(r"\b\d+:(\d+)\(\d+\)|\b\d+\((\d+)\)")


def compile_message(src: Source, log: str) -> str:
    """The compiler's log with each place named by its part and line, and in the generated
    code by the node that emitted the line."""
    return _PLACE.sub(lambda m: src.where(int(m.group(1) or m.group(2))), log.strip())


def loop_iterations(scene: Scene, method: Method, p: dict) -> int:
    """An upper bound on the loop iterations of one invocation of `method`'s shader with
    parameters `p`: its own loops, and for each evaluation of f a blob cell list's (the longest
    list; a blob set below the cell-list size is written out, no loop)."""
    from ..scene.blobs import blob_cells
    from ..scene.nodes import Blobs

    lists = [
        blob_cells(n.centers_array, n.radii_array)
        for n in scene.shape.walk()
        if isinstance(n, Blobs)
    ]
    per_eval = sum(int(c.count.max()) + 1 for c in lists if c is not None)
    normals = 6  # central differences at most
    K = KERNEL_CONSTANTS
    if method.preparation == "grid":
        passes = int(p["resumes"]) + 1
        own = passes * (int(p["iters"]) + K["GRID_PROBES"] + 1) + int(p["refine_iters"])
        evals = passes * (1 + K["GRID_PROBES"]) + int(p["refine_iters"]) + 1 + normals
    else:
        own = int(p["max_steps"]) + K["LAND_ITERS"]
        evals = 1 + int(p["max_steps"]) + 3 + K["LAND_ITERS"] + normals
    return own + evals * per_eval


def check_loop_limit(scene: Scene, method: Method, p: dict, w: gl.Worker) -> None:
    """`InputError` where llvmpipe's loop limiter could cut the trace short (`LLVMPIPE_LOOP_LIMIT`)."""
    if "llvmpipe" not in w.info["renderer"]:
        return
    n = loop_iterations(scene, method, p)
    if n > LLVMPIPE_LOOP_LIMIT:
        flag = "--iters" if method.preparation == "grid" else "--max-steps"
        raise InputError(
            flag,
            "",
            f"on {scene.name} the {method.name} shader may loop {n} times a "
            f"ray, and llvmpipe stops every shader's loops after {LLVMPIPE_LOOP_LIMIT} "
            "in all (Mesa's loop limiter): give fewer steps, or a GPU's GL driver "
            "(--gl-device)",
        )


def gl_worker(gl_device=None) -> gl.Worker:
    """The GL worker, or `DeviceError` with the optional part's line (what to install) where GL
    is missing here."""
    from ..system import status

    st = status("gl")
    if not st.present:
        raise DeviceError(st.line())
    return gl.worker(gl_device)


def _compile(
    w: gl.Worker, prog: gl.Program, src: Source, timeout: float = gl.DEFAULT_TIMEOUT_S
) -> int:
    """The program prepared in the worker.  A compile error in a user's file is bad input (exit 2:
    one ``FILE:LINE: message`` an error); elsewhere it is our bug (exit 1, the generated line and
    the node it came from)."""
    try:
        return w.prepare(prog, timeout=timeout)
    except gl.GLCompileError as e:
        users = []
        for m in re.finditer(r"[^\n]*\berror\b[^\n]*", e.log):
            place = _PLACE.search(m.group())
            if place:
                name, user, local = src.part(int(place.group(1) or place.group(2)))
                if user is not None:
                    msg = m.group()[m.group().index("error") :].strip()
                    users.append((user, f"{user.path}:{local}: {msg}"))
        if users:
            raise InputError(
                users[0][0].path, "", "does not compile: " + "; ".join(line for _, line in users)
            ) from None
        raise DeviceError(
            f"{prog.name}: the generated GLSL did not compile (an sdfbench bug):\n"
            f"{compile_message(src, e.log)}"
        ) from None


@dataclass
class GLTrace:
    """A prepared GLSL render: the program in the GL worker, `Trace`'s interface.

    `prep` holds what the preparation measured (a grid's ``preprocess_ms``, ``upload_ms``),
    `grid` the distance grid it traces (or None).
    """

    scene: Scene
    method: Method
    params: dict
    size: tuple
    worker: gl.Worker
    handle: int
    build_ms: float
    prep: dict = field(default_factory=dict)
    grid: object = None
    passes: dict = field(default_factory=dict)  # none: GLSL renders geometry only
    lanes: int = 1
    first_ms: float | None = None  # the first dispatch's kernel time (llvmpipe compiles there)
    timeout: float = gl.DEFAULT_TIMEOUT_S  # seconds a dispatch may take (users' GLSL: theirs)

    @property
    def name(self) -> str:
        return f"{self.method.name} tracer (GLSL) on {self.scene.name}"

    def _run(self, warmup: int, repeats: int, read: bool) -> gl.Run:
        r = self.worker.run(
            self.handle,
            warmup=warmup,
            repeats=repeats,
            read=read,
            name=self.name,
            timeout=self.timeout,
        )
        if self.first_ms is None:
            self.first_ms = r.rounds_ms[0]
        return r

    def time(self, repeats: int = 5, warmup: int = 1) -> list[float]:
        """Kernel milliseconds of `repeats` dispatches after `warmup` (GL timestamp queries)."""
        return self._run(warmup, repeats, read=False).rounds_ms[warmup:]

    def run(self) -> Frame:
        t = time.perf_counter()
        first = self.first_ms is None
        r = self._run(1 if first else 0, 1, read=True)
        frame = self.read(r)
        frame.meta["timings"] = {
            "kernel_ms": r.rounds_ms[-1],
            "first_dispatch_ms": self.first_ms,
            "build_ms": self.build_ms,
            "read_ms": r.read_ms,
            "host_ms": (time.perf_counter() - t) * 1e3,
            **self.prep,
        }
        return frame

    def read(self, r: gl.Run | None = None) -> Frame:
        """The frame of run `r` (None: one more dispatch, its outputs read)."""
        if r is None:
            r = self._run(0, 1, read=True)
        host = {
            "depth": r.outputs["depth"],
            "status": r.outputs["status"].astype(np.uint8),
            "normal": np.ascontiguousarray(r.outputs["normal"][..., :3]),
            "steps": r.outputs["steps"],
            "t_end": r.outputs["t_end"],
        }
        return primary_frame(
            self.scene,
            self.method.name,
            self.params,
            self.size,
            host,
            device_info(self.worker),
            self.grid,
        )


def device_info(w: gl.Worker) -> dict:
    """The GL device as a frame's and a result's ``device`` (the OpenCL runtime's keys where they
    mean the same)."""
    i = w.info
    return {
        "device": f"GL / {i['renderer']}",
        "backend": "glsl",
        "gl_renderer": i["renderer"],
        "gl_version": i["version"],
        "gl_vendor": i["vendor"],
        "egl_vendor_file": i["vendor_file"],
        "llvmpipe_threads": i["threads"],
    }


def camera_uniform(scene: Scene, size, t_max: float) -> tuple:
    """The camera buffer (`Camera.cl_args`, CL_LAYOUT) as the uniform array ``sdfb_cam``: a
    uniform is the same for every invocation (read once), where a storage buffer's element is
    loaded per invocation (on llvmpipe the rays' set-up took 11 of a frame's 38 ms that way)."""
    return tuple(float(v) for v in scene.camera.with_size(size).cl_args(scene.bounds, t_max))


def _uniforms(scene: Scene, p: dict) -> dict:
    return {
        "sdfb_ray_mode": ray_mode(scene, p),
        "sdfb_eps": float(p["eps"]),
        "sdfb_eps_rel": int(p.get("eps_mode") == "relative"),
        "sdfb_max_steps": int(p.get("max_steps", 0)),
        "sdfb_h_normal": float(normal_step(scene, "float")),
        "sdfb_landing": int(p.get("landing", "off") != "off"),
    }


def prepare_glsl(
    scene: Scene, method: Method, *, size=None, device=None, gl_device=None, **overrides
) -> GLTrace:
    """A GLSL tracer of `method` on `scene` (`device`: the OpenCL device that builds a grid)."""
    p = P.resolve(method.name, scene.render, overrides)
    P.check_applicable(method.name, p)
    size = tuple(size or scene.camera.size)
    W, H = size
    check_precision(scene, "float", method)
    need = method.needs_on("glsl")
    if need not in scene.supports:
        raise InputError(
            scene.path,
            "shape",
            f"has a node that the {need} path cannot render (mesh: method grid only)",
        )
    w = gl_worker(gl_device)
    check_loop_limit(scene, method, p, w)
    shader = method.backend("glsl").shader
    buffers = {}
    uniforms = {**_uniforms(scene, p), "sdfb_cam": camera_uniform(scene, size, p["t_max"])}
    row_buffers, textures, prep, grid, defines = {}, {}, {}, None, {}
    if uniforms["sdfb_ray_mode"]:
        buffers[BIND["RAYS"]] = np.zeros(1, np.float32)
    else:
        row_buffers[BIND["RAYS"]] = ray_buffer(scene, size, p["t_max"], np.float32).reshape(
            H, W, RAY_STRIDE
        )
    if method.preparation == "grid":
        from .grid import cached_grid

        grid = cached_grid(scene, p["res"], p["transform"], device)
        image = p["sampler"] == "image"
        defines["SDFB_SAMPLER_IMAGE"] = int(image)
        dist = np.ascontiguousarray(grid.distance, np.float32)
        if image:
            textures["sdfb_grid_tex"] = dist
        else:
            buffers[BIND["GRID"]] = dist
        uniforms.update(
            sdfb_grid_o=tuple(float(v) for v in grid.origin),
            sdfb_grid_h=float(grid.spacing),
            sdfb_grid_n=tuple(int(n) for n in dist.shape),
            sdfb_iters=int(p["iters"]),
            sdfb_corr=float(p["correction"]),
            sdfb_delta=float(p["delta"]),
            sdfb_grid_eps=float(p["grid_eps"]),
            sdfb_refine_iters=int(p["refine_iters"]),
            sdfb_resumes=int(p["resumes"]),
        )
        pre = grid.meta["timings"]
        prep = {"preprocess_ms": (pre["sampling_s"] + pre["transform_s"]) * 1e3}
    t = time.perf_counter()
    src = program_source(scene, shader, normals=p["normals"], defines=defines)
    buffers[BIND["P"]] = src.code.params.astype(np.float32)
    prog = gl.Program(
        f"{method.name} tracer (GLSL) on {scene.name}",
        src.text,
        size,
        buffers=buffers,
        row_buffers=row_buffers,
        textures=textures,
        uniforms=uniforms,
        outputs=OUTPUTS,
        chunk_rows=CHUNK_ROWS,
        local=TRACER_LOCAL,
    )
    limit = gl.user_timeout() if scene.user_maps else gl.DEFAULT_TIMEOUT_S  # users' code: theirs
    handle = _compile(w, prog, src, timeout=limit)
    build_ms = (time.perf_counter() - t) * 1e3
    if method.preparation == "grid":
        prep["upload_ms"] = build_ms  # the grid travels with the program
        prep["preprocess_ms"] += build_ms
    return GLTrace(scene, method, p, size, w, handle, build_ms, prep=prep, grid=grid, timeout=limit)


def eval_glsl(scene: Scene, points: np.ndarray, *, gl_device=None) -> tuple:
    """(f, d, grad f or None) of the scene at points (n, 3), float32, by the generated GLSL: for
    the tests against numpy and OpenCL."""
    pts = np.asarray(points, np.float32).reshape(-1, 3)
    n = len(pts)
    nx = min(max(n, 1), EVAL_ROW)
    ny = max(1, -(-n // nx))
    rows = np.zeros((ny * nx, 3), np.float32)
    rows[:n] = pts
    src = program_source(scene, "eval.glsl", common=False)
    outs = {
        "f": gl.Output(BIND["DEPTH"], "f4"),
        "d": gl.Output(BIND["STATUS"], "f4"),
        "g": gl.Output(BIND["NORMAL"], "f4", 3),
    }
    prog = gl.Program(
        f"f and d of {scene.name} (GLSL)",
        src.text,
        (nx, ny),
        buffers={BIND["P"]: src.code.params.astype(np.float32)},
        row_buffers={BIND["RAYS"]: rows.reshape(ny, nx, 3)},
        uniforms={"sdfb_nx": nx},
        outputs=outs,
        local=TRACER_LOCAL,
    )
    w = gl_worker(gl_device)
    limit = gl.user_timeout() if scene.user_maps else gl.DEFAULT_TIMEOUT_S
    handle = _compile(w, prog, src, timeout=limit)
    try:
        r = w.run(handle, name=prog.name, timeout=limit)
    finally:
        w.release(handle)
    f, d = r.outputs["f"].ravel()[:n], r.outputs["d"].ravel()[:n]
    g = r.outputs["g"].reshape(-1, 3)[:n] if src.code.gradient else None
    return f, d, g


def raymarcher(path: str, key: str = "--shader"):
    """A user's raymarcher file read and checked (`sdfbench.scene.glsl.UserGLSL`, entry trace,
    the scene's map in scope as ``map``)."""
    import hashlib

    from ..fileio import read_input, real_path
    from ..scene.glsl import UserGLSL

    if not path:
        raise InputError(
            key,
            "",
            "give the raymarcher's file (--shader march.glsl, or [expect.shader].params.shader)",
        )
    p = str(real_path(path))
    content = read_input(p, "GLSL file", key)
    try:
        text = content.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(p, f"byte {e.start}", "is not UTF-8 text (a GLSL file is text)") from None
    prefix = "r" + hashlib.sha256(content).hexdigest()[:8]
    return UserGLSL(text, p, prefix, "trace", outside={"map": "sdfb_map"})


def prepare_shader(
    scene: Scene, method: Method, *, size=None, device=None, gl_device=None, **overrides
) -> GLTrace:
    """A user's raymarcher (`raymarcher`) as a method, over the scene's rays."""
    p = P.resolve(method.name, scene.render, overrides)
    size = tuple(size or scene.camera.size)
    W, H = size
    user = raymarcher(p.get("shader"))
    if "glsl" not in scene.supports:
        raise InputError(
            scene.path, "shape", "has a node that GLSL cannot run (mesh: method grid only)"
        )
    w = gl_worker(gl_device)
    src = program_source(
        scene,
        method.backend("glsl").shader,
        raymarcher=user,
        defines={"SDFB_USER_TRACE": user.entry_name},
    )
    buffers = {BIND["P"]: src.code.params.astype(np.float32)}
    row_buffers = {
        BIND["RAYS"]: ray_buffer(scene, size, p["t_max"], np.float32).reshape(H, W, RAY_STRIDE)
    }
    uniforms = {
        "sdfb_cam": camera_uniform(scene, size, p["t_max"]),
        "sdfb_ray_mode": 0,
        "sdfb_eps": 0.0,
        "sdfb_eps_rel": 0,
        "sdfb_max_steps": 0,
        "sdfb_h_normal": 0.0,
    }
    prog = gl.Program(
        f"{user.path} on {scene.name}",
        src.text,
        size,
        buffers=buffers,
        row_buffers=row_buffers,
        uniforms=uniforms,
        outputs=OUTPUTS,
        chunk_rows=CHUNK_ROWS,
        local=TRACER_LOCAL,
    )
    t = time.perf_counter()
    handle = _compile(w, prog, src, timeout=gl.user_timeout())
    return ShaderTrace(
        scene,
        method,
        {**p, "shader": user.path},
        size,
        w,
        handle,
        (time.perf_counter() - t) * 1e3,
        user=user,
        interval=_intervals(scene, size, p["t_max"]),
        timeout=gl.user_timeout(),
    )


def _intervals(scene: Scene, size, t_max: float) -> tuple:
    """(tmin, tmax) (H, W) float64 of every ray: its entry into the bounds and its exit, from the
    eye (tmin > tmax where it misses them)."""
    W, H = size
    r = ray_buffer(scene, size, t_max, np.float64).reshape(H, W, RAY_STRIDE)
    return r[..., 6], r[..., 6] + r[..., 7]


@dataclass
class ShaderTrace(GLTrace):
    """A user's raymarcher prepared: its frame checked as a foreign one is (t within each ray's
    [tmin, tmax], unit normals), naming the user's file."""

    user: object = None
    interval: tuple = ()

    @property
    def name(self) -> str:
        return f"{self.user.path} on {self.scene.name}"

    def read(self, r: gl.Run | None = None) -> Frame:
        frame = super().read(r)
        lo, hi = self.interval
        hit = frame.hit
        t = frame.depth.astype(np.float64)
        tol = 1e-5 * np.maximum(1.0, np.abs(hi))  # float32's rounding of the ray's t
        out = hit & ((t < lo - tol) | (t > hi + tol))
        if out.any():
            y, x = np.argwhere(out)[0]
            raise InputError(
                self.user.path,
                "trace",
                f"returned t outside [tmin, tmax] at "
                f"{int(out.sum())} pixels (first at row {y}, column {x}: t = {t[y, x]:.6g}, "
                f"[{lo[y, x]:.6g}, {hi[y, x]:.6g}]): t is the distance from ro along rd",
            )
        return frame.check(self.user.path)
