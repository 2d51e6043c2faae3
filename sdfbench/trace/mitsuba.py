"""The Mitsuba 3 peer (the method table's ``mitsuba``): Mitsuba's ``sdfgrid`` shape on a grid of the
scene, ray cast with ``Scene.ray_intersect`` on sdfbench's own rays, in this process, with Dr.Jit's
LLVM backend (``llvm_ad_rgb``: JIT-compiled, multi-threaded on the CPU).

Mitsuba finds the root of the grid's trilinear interpolant and does not refine on f, so the grid
sets its accuracy: ``mitsuba_field = "sampled"`` (the default) holds the scene's f at the samples
(its zero set is f's where f is trilinear-like), ``"danielsson"`` the signed distance the ``grid``
method reads (`distance.vector_transform`).  Mitsuba 3.9's ``sdfgrid`` wants the grid's x and z
sizes equal: the shorter axis is extended by more samples of the same field (f evaluated there, or
the transform of the extended occupancy), never by a constant.  Its data is read in (z, y, x)
order and spans its unit cube corner to corner, which ``to_world`` maps onto the samples' box;
`tests/test_mitsuba.py` checks both on a box of three different half sizes against the closed form.

Dr.Jit needs libLLVM 16 or later (14 and 15 abort: "Cannot select ... fminimum"): `system.find_libllvm`
takes ``DRJIT_LIBLLVM_PATH``, else the newest libLLVM >= 16 on the system (Debian: ``libllvm19``),
set before the first ``set_variant``.  Where Mitsuba or such a libLLVM is missing, `available`
says what to install in one line and the method is skipped, never a crash.

Mitsuba runs in one worker process, started on first use and kept for the process's life (a
``spawn`` pool of one): with Dr.Jit loaded beside PoCL in the test suite's process, a later,
unrelated test died of a segmentation fault; the worker keeps Dr.Jit's libLLVM 19 out of the
process that builds OpenCL programs.  The rays, the grid and every timing are the worker's, on
the same machine, side by side with the other methods, and its first call's JIT is reported apart.
"""

from __future__ import annotations

import os
import time

import numpy as np

from ..errors import InputError
from ..frame import HIT, MISS, Frame
from ..scene import sampling
from ..system import MIN_LLVM, PARTS, find_libllvm, status

VARIANT = "llvm_ad_rgb"
_STATE: dict = {}  # this process's: the worker pool, and the worker's answer to `available`
_HERE: dict = {}  # the worker's own: whether the variant is set


def _in_worker(fn, *args, **kw):
    """fn(*args, **kw) in the worker process (module docstring); here, inside a daemonic process
    (a dask or multiprocessing worker, which may have no children: it is a process apart already)."""
    import multiprocessing as mp

    if mp.current_process().daemon:
        return fn(*args, **kw)
    return _worker().apply(fn, args, kw)


def _worker():
    """The process that runs Mitsuba: a spawn pool of one, made once."""
    pool = _STATE.get("pool")
    if pool is None:
        import atexit
        import multiprocessing as mp

        pool = _STATE["pool"] = mp.get_context("spawn").Pool(1)
        atexit.register(pool.terminate)  # before the interpreter tears its modules down
    return pool


def available() -> tuple[bool, str]:
    """(True, versions) where Mitsuba's LLVM variant runs here, else (False, one line: why, and
    what to install).  The system part first (`sdfbench.system`: the package and a libLLVM >= 16),
    then the worker, which sets the variant; once per process."""
    if "ok" not in _STATE:
        st = status("mitsuba")
        ok, why = (
            _in_worker(_available_here)
            if st.present
            else (False, f"the Mitsuba peer is skipped: {st.line()}")
        )
        _STATE.update(ok=ok, why=why)
    return _STATE["ok"], _STATE["why"]


def _available_here() -> tuple[bool, str]:
    """`available`, in the worker: sets the variant."""
    if "ok" in _HERE:
        return _HERE["ok"], _HERE["why"]
    lib = find_libllvm()
    try:
        import importlib.util

        if importlib.util.find_spec("mitsuba") is None:
            raise ImportError("the mitsuba package is not installed")
        if lib is None:
            raise ImportError(f"no libLLVM >= {MIN_LLVM} found (DRJIT_LIBLLVM_PATH names none)")
        os.environ["DRJIT_LIBLLVM_PATH"] = lib  # read by Dr.Jit at its first LLVM use
        import drjit as dr
        import mitsuba as mi

        mi.set_variant(VARIANT)
        ok, why = (
            True,
            f"mitsuba {mi.__version__}, drjit {dr.__version__}, {VARIANT}, {os.path.basename(lib)}",
        )
    except Exception as e:  # noqa: BLE001 (any failure: the peer is skipped with the reason)
        ok, why = (
            False,
            f"the Mitsuba peer is skipped: {e}; install it with {PARTS['mitsuba'].install}",
        )
    _HERE.update(ok=ok, why=why)
    return ok, why


def peer_grid(
    scene, res: int, field: str = "sampled", device=None
) -> tuple[np.ndarray, np.ndarray, float]:
    """(values (nx, ny, nz) float32, origin (3,), h): the scene's grid at `res` (its sampling grid)
    with the shorter of x and z extended to the longer by samples of the same field."""
    g = sampling.sampling_grid(scene.bounds, res)
    nx, ny, nz = g.shape
    n = max(nx, nz)
    shape = (n, ny, n)
    origin = g.origin - g.h * np.array([(n - nx) // 2, 0, (n - nz) // 2], float)
    grid = sampling.Grid(origin, g.h, shape)
    sampling.check_memory(grid.count * 32, f"a {'x'.join(map(str, shape))} Mitsuba grid")
    from . import runtime as clrt
    from .distance import sample_on_device, vector_transform

    # the scene's OpenCL f, as the grid method samples it (numpy took 20 s at res 256 on blobs, 1.8 s here)
    f = sample_on_device(scene, grid, clrt.runtime(device))
    if field == "sampled":
        vals = f
    elif field == "danielsson":
        inside = f < 0
        if not inside.any() or inside.all():
            raise InputError(
                scene.path,
                "shape",
                f"the grid at res {res} is {'empty' if not inside.any() else 'full'}",
            )
        vals, _ = vector_transform(inside, grid.h, clrt.runtime(device))
    else:
        raise InputError(
            "--mitsuba-field", "", f"unknown field {field!r} (known: sampled, danielsson)"
        )
    return np.asarray(vals, np.float32), origin, grid.h


def render_mitsuba(
    scene,
    *,
    size=None,
    res: int = 64,
    mitsuba_field: str = "sampled",
    repeats: int = 5,
    t_max: float | None = None,
    device=None,
) -> Frame:
    """The peer's frame: Mitsuba's ``sdfgrid`` of the scene on the camera's rays (float32, from the
    eye), its hits' t as depth and its shading normals; timed as the median of `repeats` warm
    calls (``dr.eval`` and ``dr.sync_thread``: Dr.Jit launches asynchronously), the first call
    (JIT compile, or Dr.Jit's disk cache) reported apart.  No steps and no ``t_end``.  Runs in the
    worker process (module docstring); `InputError` where Mitsuba cannot run here."""
    ok, why = available()
    if not ok:
        raise InputError("--method", "mitsuba", why)
    return _in_worker(
        _render_here,
        scene,
        size=size,
        res=res,
        mitsuba_field=mitsuba_field,
        repeats=repeats,
        t_max=t_max,
        device=device,
    )


def _render_here(scene, *, size, res, mitsuba_field, repeats, t_max, device) -> Frame:
    """`render_mitsuba`, in the worker."""
    ok, why = _available_here()
    if not ok:
        raise InputError("--method", "mitsuba", why)
    import drjit as dr
    import mitsuba as mi

    t0 = time.perf_counter()
    key = (scene.hash, res, mitsuba_field, device)
    if (
        _STATE.get("grid", (None,))[0] != key
    ):  # the last grid is kept: Table 1 times and judges it at two sizes
        _STATE["grid"] = (key, peer_grid(scene, res, mitsuba_field, device))
    vals, origin, h = _STATE["grid"][1]
    grid_ms = (time.perf_counter() - t0) * 1e3
    extent = h * (np.array(vals.shape) - 1)  # sdfgrid spans its unit cube corner to corner
    to_world = mi.ScalarTransform4f().translate(origin.tolist()).scale(extent.tolist())
    shape = mi.load_dict(
        {
            "type": "sdfgrid",
            "grid": mi.TensorXf(np.ascontiguousarray(np.transpose(vals, (2, 1, 0)))[..., None]),
            "to_world": to_world,
        }
    )
    msc = mi.load_dict({"type": "scene", "shape": shape})
    cam = scene.camera.with_size(size) if size else scene.camera
    W, H = cam.size
    o, d = cam.rays(np.float64)
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    tm = float(t_max if t_max is not None else scene.render.get("t_max", 1e30))
    ray = mi.Ray3f(
        mi.Point3f(*(mi.Float(o[:, k].astype(np.float32)) for k in range(3))),
        mi.Vector3f(*(mi.Float(d[:, k].astype(np.float32)) for k in range(3))),
    )
    ray.maxt = mi.Float(np.full(len(o), tm, np.float32))

    def cast():
        t = time.perf_counter()
        si = msc.ray_intersect(ray)
        dr.eval(si.t, si.n)
        dr.sync_thread()
        return si, (time.perf_counter() - t) * 1e3

    si, first_ms = cast()
    _, second_ms = cast()
    times = [cast()[1] for _ in range(repeats)]
    t = np.array(si.t, np.float64)
    n = np.stack([np.array(c, np.float64) for c in (si.n.x, si.n.y, si.n.z)], -1)
    hit = np.isfinite(t) & (t < tm) & np.array(si.is_valid(), bool)
    ln = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where(hit[:, None] & (ln > 0), n / np.maximum(ln, 1e-30), 0.0)
    n = np.where((np.sum(n * d, -1) > 0)[:, None], -n, n)  # outward: against the ray at a first hit
    from ..versions import library_versions

    q1, med, q3 = np.percentile(times, [25, 50, 75])
    meta = {
        "scene": scene.name,
        "scene_hash": scene.hash,
        "method": "mitsuba",
        "size": [W, H],
        "params": {"res": res, "mitsuba_field": mitsuba_field},
        "peer": {
            "kind": "mitsuba",
            "about": why,
            "field": mitsuba_field,
            "grid_shape": list(vals.shape),
            "spacing": h,
        },
        "device": {"device": f"Dr.Jit {VARIANT} (CPU)"},
        "versions": library_versions(),
        "timings": {
            "kernel_ms": float(med),
            "kernel_iqr_ms": float(q3 - q1),
            "first_call_ms": first_ms,
            "second_call_ms": second_ms,
            "grid_ms": grid_ms,
            "repeats": repeats,
        },
    }
    return Frame(
        depth=np.where(hit, t, np.inf).reshape(H, W).astype(np.float32),
        status=np.where(hit, HIT, MISS).reshape(H, W).astype(np.uint8),
        normal=n.reshape(H, W, 3).astype(np.float32),
        steps=np.zeros((H, W), np.int32),
        meta=meta,
    )
