"""The GL runtime: compute shaders on a headless EGL context, in a worker process.

A shared leaf: the GLSL backend of the tracers (`sdfbench.trace.glsl`) and the float64
evaluation of a user's GLSL map (`sdfbench.scene.glsl`) both run here, and neither imports the
other.

Why a worker process: a shader that never ends hangs the thread that dispatched it, and GL has
no way to stop it.  The context lives in a process of its own (``spawn``), every wait for it has
a time limit, and past the limit the worker is killed and a `GLTimeout` raised: a hung dispatch
ends the command, never hangs it.  The worker is started on first use and kept for the process.

Work is a `Program`: a compute shader over a 2D grid of items (pixels, or points in rows), with
read-only storage buffers, optional 3D textures, uniforms, and outputs.  It runs in chunks of
rows so that no storage block exceeds the context's limit (``GL_MAX_SHADER_STORAGE_BLOCK_SIZE``)
nor a dispatch its group count.  Kernel time comes from GL timer queries: two ``GL_TIMESTAMP``
counters around each chunk's dispatch (``glQueryCounter``); llvmpipe answers ``GL_TIME_ELAPSED``
with zero for compute dispatches, where the timestamps bracket the work on every driver.

The context: Mesa's llvmpipe by default (its EGL vendor file, ``50_mesa.json``, is named
whatever other vendor is installed), another EGL vendor where ``--gl-device`` or
``SDFBENCH_GL_DEVICE`` names one (``nvidia``, a vendor file's path, or ``system`` for EGL's own
choice).  ``LP_NUM_THREADS`` sets llvmpipe's threads.
"""

from __future__ import annotations

import glob
import os
import time
from dataclasses import dataclass, field

import numpy as np

from .errors import DeviceError, InputError

LOCAL = (8, 8)  # a work-group's items: 8 x 8 pixels trace coherent rays
GL_REQUIRE = 450  # OpenGL 4.5 core: compute shaders and storage buffers (macOS stops at 4.1)
START_TIMEOUT_S = 60  # starting the worker and making its context
DEFAULT_TIMEOUT_S = 60  # one compile, or one round of a program's dispatches
VENDOR_DIRS = (
    "/usr/share/glvnd/egl_vendor.d",
    "/etc/glvnd/egl_vendor.d",
    "/usr/local/share/glvnd/egl_vendor.d",
    "/usr/local/nvidia/share/glvnd/egl_vendor.d",
)
MESA_VENDOR = "50_mesa.json"
KEPT_PROGRAMS = 8  # prepared programs a worker keeps (their buffers and outputs) at most


USER_TIMEOUT_S = 30  # users' GLSL: a compile or one dispatch ends by then (--shader-timeout)


def seconds(text: str, key: str) -> float:
    """`text` as a time limit in seconds, finite and > 0; else an `InputError` naming `key`."""
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not v > 0 or v == float("inf"):
        raise InputError(key, "", f"expected a number of seconds > 0, got {text!r}")
    return v


def user_timeout() -> float:
    """The time limit of a user's GLSL (a map or a raymarcher) in a compile or one dispatch:
    ``$SDFBENCH_SHADER_TIMEOUT`` (what ``--shader-timeout`` sets), else `USER_TIMEOUT_S`."""
    v = os.environ.get("SDFBENCH_SHADER_TIMEOUT")
    return seconds(v, "SDFBENCH_SHADER_TIMEOUT") if v else float(USER_TIMEOUT_S)


class GLError(DeviceError):
    """GL could not do the work (no context, a driver failure, a worker that died): exit 1."""


class GLTimeout(GLError):
    """A GL wait ran past its limit: the worker was stopped (exit 1)."""


class GLCompileError(GLError):
    """A shader that does not compile; `log` holds the compiler's words, `source` the shader."""

    def __init__(self, name: str, log: str, source: str):
        self.name, self.log, self.source = name, log, source
        super().__init__(f"{name}: GLSL compile failed:\n{log.strip()}")


def vendor_files() -> list[str]:
    """The EGL vendor files (glvnd's JSON) of this machine."""
    return sorted({p for d in VENDOR_DIRS for p in glob.glob(os.path.join(d, "*.json"))})


def device_spec(spec: str | None = None) -> str:
    """The GL device asked for: `spec`, else ``$SDFBENCH_GL_DEVICE``, else ``mesa``."""
    if spec is not None and not spec.strip():
        raise InputError(
            "--gl-device", "", "a blank GL device; give mesa, system, a vendor name or file"
        )
    return (spec or os.environ.get("SDFBENCH_GL_DEVICE") or "mesa").strip()


def vendor_file(spec: str | None = None) -> str | None:
    """The EGL vendor file the context is made with (None: EGL's own choice, or a variable the
    user set); `InputError` where `spec` names none of this machine's."""
    spec = device_spec(spec)
    if spec == "system":
        return None
    if spec.endswith(".json"):
        if not os.path.isfile(spec):
            raise InputError("--gl-device", "", f"{spec}: no such EGL vendor file")
        return spec
    files = vendor_files()
    if spec == "mesa" and os.environ.get("__EGL_VENDOR_LIBRARY_FILENAMES"):
        return None  # the user's own choice of vendor stands
    found = [f for f in files if spec.lower() in os.path.basename(f).lower()]
    if not found:
        if spec == "mesa":
            return None  # no glvnd vendor files (a non-glvnd EGL): whatever EGL gives
        known = ", ".join(os.path.basename(f) for f in files) or "none"
        raise InputError(
            "--gl-device", "", f"no EGL vendor file matches {spec!r} (this machine's: {known})"
        )
    return found[0]


# -- the parent's side ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Output:
    """One output of a `Program`: `components` values of `dtype` per item."""

    binding: int
    dtype: str  # "f4", "i4", "f8"
    components: int = 1


@dataclass
class Program:
    """A compute shader over ``(nx, ny)`` items, ready to send to a worker.

    Attributes
    ----------
    name : str
        What it is, for messages (``"sphere tracer, GLSL, scene torus"``).
    source : str
        The whole shader, ``#version`` first.  It must declare ``uniform int sdfb_row0`` and
        ``uniform int sdfb_rows`` (the chunk's first row and its rows: item (x, y) is
        ``gl_GlobalInvocationID.xy + (0, sdfb_row0)``, and an invocation whose
        ``gl_GlobalInvocationID.y`` is ``sdfb_rows`` or more does nothing), and write output ``k``
        of item (x, y) at ``(y - sdfb_row0) * nx + x`` of its chunk's buffer.
    size : (nx, ny)
        Items along x and y (a frame's W and H).
    buffers : dict of int to ndarray
        Read-only storage buffers by binding, whole.
    row_buffers : dict of int to ndarray
        Read-only storage buffers by binding, (ny, nx, ...) arrays sliced into each chunk's rows.
    textures : dict of str to ndarray
        3D float textures by sampler uniform name: (nx, ny, nz) float32, read with linear
        filtering and clamped, texel (i, j, k) at texture coordinate ((k, j, i) + 0.5) / (nz, ny, nx).
    uniforms : dict
        Uniform values by name (uniforms the compiler removed are skipped).
    outputs : dict of str to Output
    chunk_rows : int or None
        At most this many rows a chunk (None: as many as the limits allow).
    local : (int, int)
        The work-group size the shader declares (its ``local_size_x``, ``local_size_y``).
    """

    name: str
    source: str
    size: tuple
    buffers: dict = field(default_factory=dict)
    row_buffers: dict = field(default_factory=dict)
    textures: dict = field(default_factory=dict)
    uniforms: dict = field(default_factory=dict)
    outputs: dict = field(default_factory=dict)
    chunk_rows: int | None = None
    local: tuple = LOCAL  # the shader's local_size_x, local_size_y

    def bytes_per_row(self) -> int:
        nx = self.size[0]
        out = sum(nx * o.components * np.dtype(o.dtype).itemsize for o in self.outputs.values())
        return out + sum(a[0].nbytes for a in self.row_buffers.values())


@dataclass(frozen=True)
class Run:
    """What `Worker.run` gives back.

    Attributes
    ----------
    outputs : dict of str to ndarray
        Each output, (ny, nx) or (ny, nx, components), of the last round.
    rounds_ms : list of float
        Kernel milliseconds of each round (the chunks' timestamp differences summed), the warm-up
        rounds first.
    compile_ms : float
        Compiling and linking the shader (0 where the worker had it).
    upload_ms, read_ms : float
        Host time of the uploads and of reading the outputs back.
    """

    outputs: dict
    rounds_ms: list
    compile_ms: float
    upload_ms: float
    read_ms: float


class Worker:
    """A worker process holding one GL context (module docstring)."""

    def __init__(self, spec: str | None = None):
        import socket
        import subprocess
        import sys
        from multiprocessing.connection import Connection

        self.spec = device_spec(spec)
        self.vendor = vendor_file(self.spec)
        env = dict(os.environ)
        if self.vendor:
            env["__EGL_VENDOR_LIBRARY_FILENAMES"] = self.vendor
        # the worker imports what this process imports (this sdfbench, wherever it was found)
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
        mine, theirs = socket.socketpair()
        # a plain process, not multiprocessing's spawn: that runs the caller's main module again
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-c",
                "import sys; from sdfbench.gl import _serve_fd; _serve_fd(int(sys.argv[1]))",
                str(theirs.fileno()),
            ],
            pass_fds=(theirs.fileno(),),
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        theirs.close()
        self.conn = Connection(mine.detach())
        self._ids = 0
        _register_exit()
        self.info = self._ask(("info",), START_TIMEOUT_S, "starting the GL worker")
        self.info["vendor_file"] = self.vendor

    def alive(self) -> bool:
        return self.proc.poll() is None

    def _ask(self, msg, timeout: float, what: str):
        """Send `msg`, wait for the answer at most `timeout` seconds per step (the worker answers
        ("step",) after each round of a run, which restarts the clock)."""
        if not self.alive():
            raise GLError(f"the GL worker is not running (exit code {self.proc.returncode})")
        try:
            self.conn.send(msg)
            while True:
                if not self.conn.poll(timeout):
                    self.stop()
                    raise GLTimeout(
                        f"{what}: no answer from GL in {timeout:g} s; the GL worker was "
                        "stopped (a shader that does not end, or a driver that hangs)"
                    )
                kind, *rest = self.conn.recv()
                if kind != "step":
                    break
        except (EOFError, OSError, BrokenPipeError):
            try:
                code = self.proc.wait(5)
            except Exception:  # noqa: BLE001 (still running: stop() kills it)
                code = None
            self.stop()
            raise GLError(f"{what}: the GL worker died (exit code {code})") from None
        if kind == "ok":
            return rest[0]
        if kind == "compile":
            raise GLCompileError(what, rest[0], msg[1].source if msg[0] == "prepare" else "")
        raise GLError(f"{what}: {rest[0]}")

    def prepare(self, prog: Program, timeout: float = DEFAULT_TIMEOUT_S) -> int:
        """Compile `prog` and upload its inputs in the worker; a handle for `run`."""
        self._ids += 1
        self._ask(("prepare", prog, self._ids), timeout, prog.name)
        return self._ids

    def run(
        self,
        handle: int,
        *,
        warmup: int = 0,
        repeats: int = 1,
        read: bool = True,
        timeout: float = DEFAULT_TIMEOUT_S,
        name: str = "GL program",
    ) -> Run:
        """`warmup` + `repeats` rounds of a prepared program's dispatches; the outputs of the
        last round where `read`.  `timeout` bounds each round."""
        return self._ask(("run", handle, warmup, repeats, read), timeout, name)

    def release(self, handle: int) -> None:
        if self.alive():
            try:
                self._ask(("release", handle), DEFAULT_TIMEOUT_S, "releasing a GL program")
            except GLError:
                pass

    def stop(self) -> None:
        """End the worker (kill where it does not answer) and forget it."""
        if self.alive():
            self.proc.kill()
        self.proc.wait()
        self.conn.close()
        if _WORKERS.get(self.spec) is self:
            del _WORKERS[self.spec]


_WORKERS: dict[str, Worker] = {}
_FAILED: dict[str, str] = {}  # spec -> why its worker could not start (asked once per process)


def worker(spec: str | None = None) -> Worker:
    """The GL worker of a device spec (one per process; started on first use)."""
    spec = device_spec(spec)
    w = _WORKERS.get(spec)
    if w is not None and w.alive():
        return w
    if spec in _FAILED:
        raise GLError(_FAILED[spec])
    try:
        w = _WORKERS[spec] = Worker(spec)
    except GLError as e:
        _FAILED[spec] = str(e)
        raise
    return w


def probe(spec: str | None = None) -> tuple[bool, dict | str]:
    """(True, the context's info) where a GL 4.5 context can be made here, else (False, why)."""
    try:
        return True, dict(worker(spec).info)
    except (GLError, InputError) as e:
        return False, str(e).splitlines()[0]


def info(spec: str | None = None) -> dict:
    """The GL device's description for results and reports: renderer, version, vendor, vendor
    file, llvmpipe's threads, the storage-block limit, fp64."""
    return dict(worker(spec).info)


def _register_exit() -> None:
    """Stop every worker when this process ends (a worker in a hung dispatch would not see its
    connection close)."""
    if not _EXIT:
        import atexit

        atexit.register(lambda: [w.stop() for w in list(_WORKERS.values())])
        _EXIT.append(True)


_EXIT: list = []


# -- the worker's side ----------------------------------------------------------------------------
def _serve_fd(fd: int) -> None:  # pragma: no cover (runs in the worker process)
    from multiprocessing.connection import Connection

    _serve(Connection(fd))


def _serve(conn) -> None:  # pragma: no cover (runs in the worker process)
    import ctypes.util

    if (
        ctypes.util.find_library("GL") is None
    ):  # no libGL.so.1 (Debian's libgl1): EGL's entry points
        os.environ.setdefault("GLCONTEXT_LINUX_LIBGL", "libEGL.so.1")
    state, failed = None, None
    try:
        state = _Context()
    except Exception as e:  # noqa: BLE001 (any failure to make a context: every answer says why)
        why = str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__
        failed = (
            f"no OpenGL {GL_REQUIRE // 100}.{GL_REQUIRE % 100 // 10} context through EGL: {why}"
        )
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if state is None:
            conn.send(("error", failed))
            continue
        try:
            if msg[0] == "info":
                conn.send(("ok", state.info()))
            elif msg[0] == "prepare":
                state.prepare(msg[1], msg[2])
                conn.send(("ok", None))
            elif msg[0] == "run":
                conn.send(("ok", state.run(conn, *msg[1:])))
            elif msg[0] == "release":
                state.programs.pop(msg[1], None)
                conn.send(("ok", None))
        except _CompileFailed as e:
            conn.send(("compile", str(e)))
        except Exception as e:  # noqa: BLE001 (the parent raises it as a GLError)
            conn.send(("error", f"{type(e).__name__}: {e}"))


class _CompileFailed(Exception):
    pass


class _Context:  # pragma: no cover (runs in the worker process)
    """The worker's GL context, its compiled shaders and its prepared programs."""

    def __init__(self):
        import moderngl

        self.mgl = moderngl
        self.ctx = moderngl.create_context(standalone=True, backend="egl", require=GL_REQUIRE)
        self.shaders: dict = {}  # source -> compute shader (compiled once a process)
        self.programs: dict = {}  # handle -> prepared state
        self._timer()

    def _timer(self):
        """glQueryCounter and glGetQueryObjectui64v through EGL (moderngl has TIME_ELAPSED only)."""
        import ctypes

        egl = ctypes.CDLL("libEGL.so.1")
        egl.eglGetProcAddress.restype = ctypes.c_void_p
        egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]

        def fn(name, *argt):
            p = egl.eglGetProcAddress(name.encode())
            if not p:
                raise RuntimeError(f"no {name} in this GL")
            return ctypes.CFUNCTYPE(None, *argt)(p)

        self._c = ctypes
        self._gen = fn("glGenQueries", ctypes.c_int, ctypes.POINTER(ctypes.c_uint))
        self._counter = fn("glQueryCounter", ctypes.c_uint, ctypes.c_uint)
        self._result = fn(
            "glGetQueryObjectui64v", ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_uint64)
        )
        self._queries = (ctypes.c_uint * 2)()
        self._gen(2, self._queries)

    def _timestamp_ns(self, i: int) -> int:
        v = self._c.c_uint64()
        self._result(self._queries[i], 0x8866, self._c.byref(v))  # GL_QUERY_RESULT
        return v.value

    def info(self) -> dict:
        c = self.ctx
        renderer = c.info["GL_RENDERER"]
        return {
            "renderer": renderer,
            "version": c.info["GL_VERSION"],
            "vendor": c.info["GL_VENDOR"],
            "threads": (
                os.environ.get("LP_NUM_THREADS") or f"{os.cpu_count()} (llvmpipe's default)"
            )
            if "llvmpipe" in renderer
            else None,
            "max_block_bytes": int(c.info["GL_MAX_SHADER_STORAGE_BLOCK_SIZE"]),
            "max_groups": tuple(int(v) for v in c.info["GL_MAX_COMPUTE_WORK_GROUP_COUNT"]),
            "fp64": "GL_ARB_gpu_shader_fp64" in c.extensions,
        }

    def prepare(self, prog: Program, handle: int) -> None:
        t = time.perf_counter()
        cs = self.shaders.get(prog.source)
        if cs is None:
            try:
                cs = self.ctx.compute_shader(prog.source)
            except self.mgl.Error as e:
                raise _CompileFailed(str(e)) from None
            self.shaders[prog.source] = cs
        compile_ms = (time.perf_counter() - t) * 1e3
        t = time.perf_counter()
        nx, ny = prog.size
        info = self.info()
        per_row = max(prog.bytes_per_row(), 1)
        rows = min(
            ny,
            max(1, info["max_block_bytes"] // per_row),
            prog.local[1] * info["max_groups"][1],
            prog.chunk_rows or ny,
        )
        if nx > prog.local[0] * info["max_groups"][0]:
            raise RuntimeError(
                f"{nx} items a row exceed the dispatch's {prog.local[0] * info['max_groups'][0]}"
            )
        whole = {
            b: self.ctx.buffer(np.ascontiguousarray(a).tobytes() or b"\0\0\0\0")
            for b, a in prog.buffers.items()
        }
        textures = {}
        for unit, (name, a) in enumerate(prog.textures.items()):
            a = np.ascontiguousarray(a, np.float32)
            tex = self.ctx.texture3d(a.shape[::-1], 1, a.tobytes(), dtype="f4")
            tex.filter = (self.mgl.LINEAR, self.mgl.LINEAR)
            tex.repeat_x = tex.repeat_y = tex.repeat_z = False
            textures[name] = (unit, tex)
        chunks = []
        for y0 in range(0, ny, rows):
            n = min(rows, ny - y0)
            ins = {
                b: self.ctx.buffer(np.ascontiguousarray(a[y0 : y0 + n]).tobytes())
                for b, a in prog.row_buffers.items()
            }
            outs = {
                k: self.ctx.buffer(
                    reserve=max(4, n * nx * o.components * np.dtype(o.dtype).itemsize)
                )
                for k, o in prog.outputs.items()
            }
            chunks.append((y0, n, ins, outs))
        while len(self.programs) >= KEPT_PROGRAMS:
            self.programs.pop(next(iter(self.programs)))
        self.programs[handle] = (
            prog,
            cs,
            whole,
            textures,
            chunks,
            compile_ms,
            (time.perf_counter() - t) * 1e3,
        )

    def run(self, conn, handle: int, warmup: int, repeats: int, read: bool) -> Run:
        prog, cs, whole, textures, chunks, compile_ms, upload_ms = self.programs[handle]
        names = set(cs)
        for k, v in prog.uniforms.items():
            if k in names:
                n = getattr(cs[k], "array_length", 1)
                # an array whose last elements are unused is shortened by the compiler
                cs[k] = tuple(v[:n]) if isinstance(v, tuple) and n > 1 and len(v) > n else v
        for name, (unit, tex) in textures.items():
            tex.use(unit)
            if name in names:
                cs[name] = unit
        for b, buf in whole.items():
            buf.bind_to_storage_buffer(b)
        nx = prog.size[0]
        gx = -(-nx // prog.local[0])
        rounds = []
        for r in range(warmup + repeats):
            ns = 0
            for y0, n, ins, outs in chunks:
                for b, buf in ins.items():
                    buf.bind_to_storage_buffer(b)
                for k, buf in outs.items():
                    buf.bind_to_storage_buffer(prog.outputs[k].binding)
                if "sdfb_row0" in names:
                    cs["sdfb_row0"] = y0
                if "sdfb_rows" in names:
                    cs["sdfb_rows"] = n
                self._counter(self._queries[0], 0x8E28)  # GL_TIMESTAMP
                cs.run(gx, -(-n // prog.local[1]), 1)
                self._counter(self._queries[1], 0x8E28)
                ns += self._timestamp_ns(1) - self._timestamp_ns(0)
            rounds.append(ns * 1e-6)
            if r + 1 < warmup + repeats:
                conn.send(("step",))  # the parent's time limit restarts for the next round
        t = time.perf_counter()
        outputs = {}
        if read:
            for k, o in prog.outputs.items():
                parts = [
                    np.frombuffer(outs[k].read(), o.dtype)[: n * nx * o.components]
                    for _, n, _, outs in chunks
                ]
                a = np.concatenate(parts).reshape(prog.size[1], nx, o.components)
                outputs[k] = a[..., 0] if o.components == 1 else a
        return Run(outputs, rounds, compile_ms, upload_ms, (time.perf_counter() - t) * 1e3)
