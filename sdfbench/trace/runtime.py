"""OpenCL runtime: device selection (never the interactive prompt), one context and profiling
queue per device, program builds cached per source, build failures shown with numbered source."""

from __future__ import annotations

import hashlib
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from ..errors import DeviceError, InputError

_RUNTIMES: dict[str, "Runtime"] = {}
WORK_GROUP_FIRST = (
    16  # work-items along the first axis of a work-group on PoCL's CPU device (Runtime.nd_range)
)


def _cl():
    from ..paths import place_opencl_caches

    place_opencl_caches()  # before pyopencl and PoCL first look for their caches
    try:
        import pyopencl as cl
    except ImportError as e:  # surfaces when used, not at import of sdfbench
        raise DeviceError(
            f"pyopencl is not importable ({e}); install sdfbench's dependencies"
        ) from None
    return cl


def list_devices() -> list[tuple[str, object]]:
    """[("p:d", device)] for every OpenCL device found."""
    cl = _cl()
    try:
        plats = cl.get_platforms()
    except cl.Error as e:
        raise DeviceError(
            f"no OpenCL platform found ({e}); pocl-binary-distribution provides one"
        ) from None
    return [(f"{i}:{j}", d) for i, p in enumerate(plats) for j, d in enumerate(p.get_devices())]


def describe(dev) -> str:
    return f"{dev.platform.name.strip()} / {dev.name.strip()}"


def select_device(spec: str | None = None):
    """The device named by `spec`, ``$SDFBENCH_DEVICE`` or ``$PYOPENCL_CTX``, else PoCL's CPU.

    `spec` is ``"p"`` or ``"p:d"`` (platform and device indices, as PYOPENCL_CTX), or a
    case-insensitive substring of "platform / device" (``"pocl"``, ``"nvidia"``).
    """
    cl = _cl()
    if spec is not None and not spec.strip():
        raise InputError(
            "--device", "", "a blank device name matches every device; give an index or a name"
        )
    source = "--device"  # an error names where the spec came from
    if not spec:
        for var in ("SDFBENCH_DEVICE", "PYOPENCL_CTX"):
            if os.environ.get(var):
                spec, source = os.environ[var], var
                break
    spec = (spec or "").strip()
    devs = list_devices()
    if not devs:
        raise DeviceError("no OpenCL device found; pocl-binary-distribution provides a CPU one")
    if not spec:
        for _, d in devs:
            if (
                "portable computing language" in d.platform.name.lower()
                and d.type & cl.device_type.CPU
            ):
                return d
        return devs[0][1]
    for key, d in devs:
        if key == spec or (":" not in spec and key.split(":")[0] == spec):
            return d
    for _, d in devs:  # names, plus the platform's version and vendor ("PoCL", "NVIDIA")
        words = f"{describe(d)} {d.platform.version} {d.platform.vendor} {d.vendor}".lower()
        if spec.lower() in words:
            return d
    known = "; ".join(f"{k} {describe(d)}" for k, d in devs)
    raise InputError(source, "", f"no OpenCL device matches {spec!r} (available: {known})")


@dataclass
class Runtime:
    device: object
    ctx: object
    queue: object
    programs: dict = field(default_factory=dict)
    kept: dict = field(default_factory=dict)  # scratch buffers between calls (`scratch`)

    @property
    def name(self) -> str:
        return describe(self.device)

    @property
    def has_double(self) -> bool:
        return "cl_khr_fp64" in self.device.extensions

    @property
    def pocl_cpu(self) -> bool:
        cl = _cl()
        return "portable computing language" in self.device.platform.name.lower() and bool(
            self.device.type & cl.device_type.CPU
        )

    @property
    def inline_builtins(self) -> bool:
        """Whether programs are built with kernels/builtins.cl active: on PoCL's CPU device, whose
        binary distribution leaves OpenCL builtins as calls; ``SDFBENCH_INLINE_BUILTINS=0`` turns it
        off to measure the difference."""
        return self.pocl_cpu and os.environ.get("SDFBENCH_INLINE_BUILTINS", "1") != "0"

    @property
    def pocl_target(self) -> str | None:
        """The CPU that PoCL compiles for (its LLVM's name, from the device's version string, e.g.
        ``znver3``), or None off PoCL's CPU device.  PoCL 3.0's LLVM 14 may name an older CPU than
        the one it runs on (a Zen 4 EPYC is compiled for as znver3: no AVX-512)."""
        if not self.pocl_cpu:
            return None
        return self.device.version.strip().rsplit("-", 1)[-1]

    @property
    def pocl_avx512(self) -> bool:
        """Whether PoCL's target has AVX-512 (float16 is then one register, and library calls with
        float16 arguments keep their ABI)."""
        t = self.pocl_target or ""
        return any(
            k in t
            for k in (
                "avx512",
                "knl",
                "knm",
                "skylake-avx512",
                "cascadelake",
                "cooperlake",
                "cannonlake",
                "icelake",
                "tigerlake",
                "rocketlake",
                "sapphirerapids",
                "graniterapids",
                "emeraldrapids",
                "znver4",
                "znver5",
            )
        )

    @property
    def packet_local_size(self):
        """Work-group size of the packet kernels: one work-item on PoCL's CPU device, whose
        work-group function keeps every work-item's private arrays on one thread's stack (a
        heavy packet kernel overflowed it at the default size: a segfault, measured), and where
        a work-item of 32 rays is work enough; the driver's choice elsewhere."""
        return (1, 1) if self.pocl_cpu else None

    def nd_range(self, size) -> tuple[tuple[int, ...], tuple[int, ...] | None]:
        """(global size, local size) of a kernel run one work-item per element of `size` (its
        extents: the kernel checks them, and the work-items past them return).

        The first axis is rounded up to a multiple of its work-group extent on every device, so
        every implementation runs the same padded range (Oclgrind checks that the padding reads
        and writes nothing).  On PoCL's CPU device the work-group is fixed: along the first axis
        the power of two at or above its length, at most 16; 1 along the others.  PoCL compiles
        a kernel anew for each work-group size it runs, and the size it picks itself divides the
        global size, so every frame or grid size was another compile (0.3-1.3 s; the suite made
        853 compiles of its 517 kernels).  16 work-items keep its vectorising of the first axis, and the
        tracers ran as fast as at PoCL's own sizes (measured at 640x512 and 1024^2).  Elsewhere
        the driver chooses."""
        size = tuple(int(n) for n in size)
        first = min(WORK_GROUP_FIRST, 1 << max(size[0] - 1, 0).bit_length())
        grid = (-(-size[0] // first) * first, *size[1:])
        return grid, ((first,) + (1,) * (len(size) - 1) if self.pocl_cpu else None)

    def launch(self, kernel, size, *args):
        """Enqueue `kernel` with one work-item per element of `size` (`nd_range`); its event.  An
        empty `size` (a zero extent: no points to flow, none to evaluate) runs nothing and gives
        a marker event, where OpenCL 1.2 refuses a zero global size."""
        if 0 in tuple(int(n) for n in size):
            return _cl().enqueue_marker(self.queue)
        return kernel(self.queue, *self.nd_range(size), *args)

    def info(self) -> dict:
        d = self.device
        return {
            "device": self.name,
            "device_version": d.version.strip(),
            "driver": d.driver_version.strip(),
            "compute_units": d.max_compute_units,
            "image_support": bool(d.image_support),
            "fp64": self.has_double,
            "inline_builtins": self.inline_builtins,
            "pocl_target": self.pocl_target,
        }

    def build(self, source: str, options: tuple[str, ...] = ()):
        """Build (or fetch from this runtime's cache) a program; on failure raise `DeviceError`
        carrying the build log and the numbered source.  Every program starts with builtins.cl."""
        cl = _cl()
        from .. import paths

        prelude = (
            paths.kernel_text("builtins.cl") + "\n#line 1\n"
        )  # the log's line numbers stay the caller's
        if self.inline_builtins:
            options = tuple(options) + ("-D", "SDF_INLINE_BUILTINS")
        # no compiler warnings: PoCL's clang prints their count straight to stderr ("148 warnings
        # generated", float16 ABI notes on CPUs without AVX-512); errors and the log still come
        options = tuple(options) + ("-w",)
        key = hashlib.sha256((source + "\0" + " ".join(options)).encode()).hexdigest()
        prg = self.programs.get(key)
        if prg is None:
            t = time.perf_counter()
            try:
                prg = cl.Program(self.ctx, prelude + source).build(options=list(options))
            except cl.RuntimeError as e:
                numbered = "\n".join(f"{i + 1:5d} | {l}" for i, l in enumerate(source.splitlines()))
                raise DeviceError(
                    f"OpenCL build failed on {self.name}:\n{e}\n--- source ---\n{numbered}"
                ) from None
            prg.build_seconds = time.perf_counter() - t
            self.programs[key] = prg
        return prg

    def buffer(self, array: np.ndarray):
        """A read-only device copy of `array`; of an empty one, a 1-byte buffer (OpenCL has no
        empty buffer, and a kernel given no elements reads none)."""
        cl = _cl()
        if np.asarray(array).nbytes == 0:
            return self.empty(1)
        return cl.Buffer(
            self.ctx,
            cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
            hostbuf=np.ascontiguousarray(array),
        )

    def empty(self, nbytes: int):
        cl = _cl()
        return cl.Buffer(self.ctx, cl.mem_flags.READ_WRITE, max(1, int(nbytes)))

    @contextmanager
    def scratch(self, *sizes: int):
        """Device buffers of these byte sizes for one computation, kept afterwards for the next
        one of the same sizes (one set is kept; a call that finds none, or runs beside another,
        allocates its own).  Why: fresh memory on PoCL's CPU device is paged in at first touch,
        4 KiB at a time; the 256^3 distance transform's 310 MB took it 100 ms more when fresh."""
        key = tuple(int(n) for n in sizes)
        bufs = self.kept.pop(key, None)
        if bufs is None:
            self.kept.clear()  # a set of another size goes first: the peak is one set, as estimated
            bufs = [self.empty(n) for n in key]
        try:
            yield bufs
        finally:
            self.kept.clear()
            self.kept[key] = bufs


def runtime(spec: str | None = None) -> Runtime:
    """The shared runtime of a device (one context and queue per device per process)."""
    cl = _cl()
    dev = select_device(spec)
    key = describe(dev) + str(dev.int_ptr)
    rt = _RUNTIMES.get(key)
    if rt is None:
        ctx = cl.Context([dev])
        q = cl.CommandQueue(ctx, properties=cl.command_queue_properties.PROFILING_ENABLE)
        rt = _RUNTIMES[key] = Runtime(dev, ctx, q)
    return rt


def event_ms(ev) -> float:
    """Kernel time of a finished event from OpenCL profiling counters, in milliseconds (through
    get_profiling_info: pyopencl's ``ev.profile`` attributes cost 2.4 us an event, 2 ms of a
    128^3 distance transform's 765)."""
    cl = _cl()
    ev.wait()
    info = cl.profiling_info
    return (ev.get_profiling_info(info.END) - ev.get_profiling_info(info.START)) * 1e-6
