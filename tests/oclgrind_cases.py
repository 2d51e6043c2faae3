"""Every kernel on Oclgrind (tests/test_oclgrind.py runs this file in subprocesses).

Oclgrind is an OpenCL simulator that checks every memory access: an invalid read or write, a data
race (``OCLGRIND_DATA_RACES=1``) or a use of an uninitialised value (``OCLGRIND_UNINITIALIZED=1``)
is printed on stderr.  Each case below runs twice in this process, on Oclgrind (the portable
source: builtins.cl is active on PoCL's CPU device only) and on PoCL's CPU device as users run it
(its default build, whose inline builtins are tested against PoCL's library forms and the portable
kernels elsewhere; the same programs the rest of the suite builds, so PoCL's kernel cache serves
both).  Oclgrind's stderr is captured per case (file descriptor 2, where its C++ library
writes), and the outputs of the two devices are compared, statuses exactly and depths within
eps.  The kernels each case
launched are recorded (pyopencl's launch calls are wrapped), so the test can fail on a kernel in
``trace/kernels/*.cl`` that no case runs.

Why a subprocess: ocl-icd reads ``OCL_ICD_VENDORS`` once per process and the runtime keeps one
context per device, so an Oclgrind mode (an environment variable read when its context is made)
needs a process of its own.  Oclgrind sees only the portable source: the inline-builtins code that
PoCL runs (``builtins.cl``, the AVX2 forms in ``distance.cl``) is guarded by the tests against
PoCL's library builtins and the portable form on PoCL (tests/test_runtime.py, tests/test_distance.py,
tests/test_tracers.py::test_portable_packet_form_matches).

    python tests/oclgrind_cases.py OUT.json [--oclgrind-only] CASE [CASE ...]

writes one JSON record per case to OUT.json as each case ends (so a case that crashes Oclgrind is
named by its absence).
"""

from __future__ import annotations

import json
import os
import re
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"
KERNELS = ROOT / "sdfbench" / "trace" / "kernels"

# Oclgrind's messages: each starts unindented; these are the ones that name a defect
ERROR_LINE = re.compile(
    r"^(Invalid (read|write)|Data race|Uninitiali[sz]ed|Controlflow depends|Oclgrind.*error|"
    r"Work-group divergence|Unaligned|Integer overflow|Out-of-bounds)",
    re.I,
)


def all_kernels() -> set[str]:
    """Every ``__kernel`` in trace/kernels/*.cl."""
    return {
        m.group(1)
        for p in KERNELS.glob("*.cl")
        for m in re.finditer(r"__kernel\s+void\s+(\w+)", p.read_text())
    }


# ---- the cases: name -> (function(device) -> {output: array}, depth tolerance) --------------


def _scene(name, **texture):
    """A bundled scene by name, or a scene from its dict (``ROD``)."""
    import sdfbench
    from sdfbench.scene import model

    s = (
        model.from_dict(name, source="oclgrind_cases.py")
        if isinstance(name, dict)
        else sdfbench.load(SCENES / f"{name}.toml")
    )
    if texture:
        s = replace(s, texture=replace(s.texture, **texture))
    return s


def _frame(scene: str, method: str, size, **params):
    def run(device):
        from sdfbench import trace

        f = trace.render(_scene(scene), method, size=size, device=device, **params)
        return {"status": f.status, "depth": f.depth, "normal": f.normal, **f.extra}

    return run


def _lit(scene: str, method: str, size, texture=None, **params):
    def run(device):
        from sdfbench import trace

        f = trace.render(
            _scene(scene, **(texture or {})), method, size=size, device=device, **params
        )
        return {"status": f.status, "depth": f.depth, **f.extra}

    return run


def _transform(scene: str, res: int, **kw):
    def run(device):
        from sdfbench.trace.distance import distance_grid

        g = distance_grid(_scene(scene), res, device=device, **kw)
        out = {"inside": g.inside, "distance": g.distance}
        if (
            g.channels is not None
        ):  # textures.CHANNEL_NAMES: the helper point, then the fallback flag
            out["helper"], out["fallback"] = g.channels[..., :3], g.channels[..., 3]
        return out

    return run


def _probes(scene: str, precision: str = "float"):
    def run(device):
        from sdfbench.trace.probes import eval_cl, segment_cl

        s = _scene(scene)
        rng = np.random.default_rng(7)
        lo, hi = np.asarray(s.bounds[0]), np.asarray(s.bounds[1])
        pts = lo + rng.random((37, 3)) * (hi - lo)
        f, d = eval_cl(s, pts, precision=precision, device=device)
        v = rng.normal(size=(37, 3))
        seg = np.column_stack([pts, v / np.linalg.norm(v, axis=1)[:, None], rng.random(37) * 0.5])
        return {
            "f": f,
            "d": d,
            "segment": segment_cl(s, seg, device=device),
            "ball": segment_cl(s, seg, ball=True, device=device),
        }

    return run


def _host_rays(scene: str, method: str, size, **params):
    """`_frame` with the rays read from the host's buffer (ray_mode 0, a far scene's path): the
    bundled scenes are near, so their kernels make their rays."""

    def run(device):
        from sdfbench.trace import tracer

        made = tracer.ray_mode
        tracer.ray_mode = lambda scene, p: 0
        try:
            return _frame(scene, method, size, **params)(device)
        finally:
            tracer.ray_mode = made

    return run


def _made_rays(scene: str, size, lanes: int = 1):
    def run(device):
        from sdfbench.trace.probes import kernel_rays

        return {"rays": kernel_rays(_scene(scene), size, 50.0, lanes=lanes, device=device)}

    return run


GRID = {"res": 16, "iters": 20}
# a long box: its grid at res 40 is (14, 13, 40), so dt_pass's lanes along z are 3 groups of 16
ROD = {
    "camera": {"eye": [0, 0, -3], "target": [0, 0, 0], "size": [8, 8]},
    "shape": {"type": "box", "half_size": [0.2, 0.15, 1.0]},
}
ODD, ODD2 = (13, 7), (17, 11)
EPS = 1e-4  # the bundled scenes' eps
CASES = {
    # analytic tracers, scalar
    "sphere-scalar": (_frame("sphere", "sphere", ODD), EPS),
    "sphere-1x1": (_frame("sphere", "sphere", (1, 1)), EPS),
    "sphere-double": (_frame("sphere", "sphere", ODD, precision="double"), EPS),
    "relaxed-fixed": (_frame("blobs", "relaxed", ODD), EPS),
    "relaxed-planar": (_frame("blobs", "relaxed", ODD, relax_rule="planar", omega=1.9), EPS),
    "landing-sphere": (_frame("blobs", "sphere", ODD, landing="secant"), EPS),
    "landing-relaxed": (_frame("blobs", "relaxed", ODD, landing="secant"), EPS),
    "segment-scalar": (_frame("blobs", "segment", ODD), EPS),
    "segment-ball": (_frame("blobs", "segment", ODD, seg_bound="ball"), EPS),
    "linear": (_frame("thin-plate", "linear", ODD), EPS),
    "smooth-displace": (_frame("smooth-displace", "sphere", ODD), EPS),
    "csg": (_frame("csg", "sphere", ODD), EPS),
    # packet forms, at sizes that are not multiples of a tile
    "sphere-x8": (_frame("sphere", "sphere", ODD, lanes=8), EPS),
    "sphere-x16": (_frame("sphere", "sphere", ODD2, lanes=16), EPS),
    "segment-x8": (_frame("blobs", "segment", ODD2, lanes=8), EPS),
    "segment-x16": (_frame("blobs", "segment", ODD, lanes=16), EPS),
    "blob-field-x16": (_frame("blob-field", "sphere", ODD, lanes=16), EPS),
    # the grid tracer: every form, sampler and transform
    "grid-scalar": (_frame("sphere", "grid", ODD, **GRID), EPS),
    "grid-image": (_frame("sphere", "grid", ODD, sampler="image", **GRID), EPS),
    "grid-x8": (_frame("sphere", "grid", ODD, lanes=8, **GRID), EPS),
    "grid-x16": (_frame("sphere", "grid", ODD2, lanes=16, **GRID), EPS),
    "grid-blobs-x8": (_frame("blobs", "grid", ODD2, lanes=8, **GRID), EPS),
    "grid-blobs-x16": (_frame("blobs", "grid", ODD, lanes=16, resumes=4, **GRID), EPS),
    "grid-exact": (_frame("blobs", "grid", ODD, transform="exact", **GRID), EPS),
    "grid-sampled": (_frame("blobs", "grid", ODD, transform="sampled", **GRID), EPS),
    "grid-mesh-x16": (_frame("icosahedron", "grid", ODD, lanes=16, **GRID), EPS),
    "grid-mesh": (_frame("icosahedron", "grid", ODD, **GRID), EPS),
    # distance transforms and grid sampling on their own
    "transform-danielsson": (_transform("blobs", 16), 0.0),
    # sizes off Runtime.nd_range's work-groups, so every transform kernel runs a padded range
    "transform-paper": (_transform("blobs", 13, variant="paper"), 0.0),
    "transform-padded": (_transform(ROD, 40), 0.0),
    "transform-particle": (
        _transform("textured-particle", 11),
        0.0,
    ),  # 48 flows, 12 of them converge
    # shading: the shadow pass of every method (scalar and packet), shade and texture passes
    "lit-sphere": (_lit("textured-spheres", "sphere", ODD), EPS),
    "lit-sphere-x16": (_lit("textured-spheres", "sphere", ODD, lanes=16), EPS),
    "lit-relaxed": (_lit("textured-blobs", "relaxed", ODD), EPS),
    "lit-segment": (_lit("textured-blobs", "segment", ODD), EPS),
    "lit-segment-x8": (_lit("textured-blobs", "segment", ODD2, lanes=8), EPS),
    "lit-linear": (_lit("textured-blobs", "linear", ODD), EPS),
    "lit-grid": (_lit("textured-blobs", "grid", ODD, **GRID), EPS),
    "lit-grid-x16": (_lit("textured-planar", "grid", ODD, lanes=16, **GRID), EPS),
    # the channels' flow is compared in transform-particle; here their lookup, on a res-9 grid (27
    # flows, a padded range; every hit reads a fell-back sample there, as at res 12), and the flow
    # per hit on 11x5 (10 of its 11 hits converge: their uv is compared)
    "particle-precomputed": (_lit("textured-particle", "sphere", ODD, texture={"res": 9}), EPS),
    "particle-per-hit": (
        _lit("textured-particle", "sphere", (11, 5), texture={"precompute": False}),
        EPS,
    ),
    "morph-texture": (_lit("textured-morph", "sphere", ODD), EPS),
    # the scene code outside a tracer
    "probes": (_probes("blobs"), 0.0),
    # the camera rays: made in the kernels (every case above), read from the host's buffer (a far
    # scene's path), and as the kernels make them (the test against the host's rays)
    "host-rays": (_host_rays("sphere", "sphere", ODD), EPS),
    "host-rays-x16": (_host_rays("blobs", "grid", ODD2, lanes=16, **GRID), EPS),
    "made-rays": (_made_rays("torus", ODD), 0.0),
    "made-rays-x16": (_made_rays("torus", ODD2, lanes=16), 0.0),
}

EXACT = {
    "status",
    "inside",
    "shadow",
    "uv_fallback",
    "fallback",
}  # compared exactly; depth within eps
# float outputs: the two devices round differently (contraction, library functions); colours to
# 1/255 (a display level), uv modulo 1 (u = 0 and 1 are one seam), None: depth's rule
CLOSE = {
    "rays": 1e-6,
    "distance": 1e-5,
    "f": 1e-5,
    "d": 1e-5,
    "segment": 1e-4,
    "ball": 1e-4,
    "normal": 2e-3,
    "t_end": None,
    "color": 1 / 255,
    "uv": 2e-3,
    "helper": 2e-3,
}
# a fallback's helper point is the one nearest where the flow's budget ran out: far from the flow's
# end, it amplifies rounding (2e-3 at one voxel of transform-particle at res 12 between PoCL's and
# Oclgrind's builds), so outputs made from it are not compared where both devices fell back (the
# flags are)
FELL_BACK = {"uv": "uv_fallback", "color": "uv_fallback", "helper": "fallback"}


def compare(a: dict, b: dict, depth_tol: float) -> dict:
    """Pixels (elements) that differ between the Oclgrind and PoCL outputs, per output."""
    out = {}
    for k in sorted(set(a) | set(b)):
        if k not in a or k not in b:
            out[k] = "missing on one device"
            continue
        x, y = np.asarray(a[k]), np.asarray(b[k])
        if x.shape != y.shape:
            out[k] = f"shapes {x.shape} and {y.shape}"
            continue
        if k in EXACT or x.dtype.kind in "bui" and k not in CLOSE:
            bad = x != y
        else:
            tol = depth_tol if k in ("depth", "t_end") or CLOSE.get(k) is None else CLOSE[k]
            xf, yf = x.astype(np.float64), y.astype(np.float64)
            both_inf = np.isinf(xf) & np.isinf(yf) & (np.sign(xf) == np.sign(yf))
            # within the tolerance plus float32 rounding of the value
            slack = tol + 8 * np.finfo(np.float32).eps * np.abs(np.where(np.isfinite(yf), yf, 0))
            with np.errstate(invalid="ignore"):
                diff = np.abs(xf - yf)
                if k == "uv":
                    diff = np.minimum(diff, 1 - diff)
                bad = ~both_inf & ~(diff <= slack) & ~(np.isnan(xf) & np.isnan(yf))
        if (
            "status" in a
            and np.asarray(a[k]).shape[:2] == np.asarray(a["status"]).shape
            and bad.ndim > 2
        ):
            bad = bad.reshape(bad.shape[:2] + (-1,)).any(-1)
        flag = FELL_BACK.get(k)
        if flag in a and flag in b:
            both = (np.asarray(a[flag]) != 0) & (np.asarray(b[flag]) != 0)
            bad = bad & ~(both[..., None] if bad.ndim > both.ndim else both)
        n = int(np.sum(bad))
        if n:
            out[k] = n
    return out


class _Launches:
    """Records the function name of every kernel pyopencl launches (both ways sdfbench launches)."""

    def __init__(self):
        import pyopencl as cl

        self.names: set[str] = set()
        call, nd = cl.Kernel.__call__, cl.enqueue_nd_range_kernel

        def kernel_call(kernel, *a, **kw):
            self.names.add(kernel.function_name)
            return call(kernel, *a, **kw)

        def enqueue(queue, kernel, *a, **kw):
            self.names.add(kernel.function_name)
            return nd(queue, kernel, *a, **kw)

        cl.Kernel.__call__ = kernel_call
        cl.enqueue_nd_range_kernel = enqueue


def _oclgrind_run(fn):
    """fn('Oclgrind') with file descriptor 2 captured: (result or None, error text, stderr text)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            try:
                res, err = fn("Oclgrind"), None
            except Exception as e:  # reported as the case's failure
                res, err = None, f"{type(e).__name__}: {e}"
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        text = tmp.read().decode(errors="replace")
    return res, err, text


def run_case(name: str, launches: _Launches, oclgrind_only: bool) -> dict:
    fn, tol = CASES[name]
    launches.names.clear()
    got, err, text = _oclgrind_run(fn)
    messages = [l for l in text.splitlines() if ERROR_LINE.match(l)]
    rec = {
        "case": name,
        "kernels": sorted(launches.names),
        "errors": len(messages),
        "error_kinds": sorted(
            {re.sub(r"\s*(of size \d+\s*)?(at|to) .*$", "", m) for m in messages}
        ),
        "excerpt": text[:1500] if messages else "",
        "exception": err,
        "differ": None,
    }
    if got is not None and not oclgrind_only:
        try:
            ref = fn("pocl")
        except Exception as e:
            rec["exception"] = f"on PoCL: {type(e).__name__}: {e}"
        else:
            rec["differ"] = compare(got, ref, tol)
            rec["hits"] = [
                int(np.sum(np.asarray(d["status"]) == 1)) if "status" in d else None
                for d in (got, ref)
            ]
    return rec


def main(argv: list[str]) -> int:
    out = Path(argv[0])
    oclgrind_only = "--oclgrind-only" in argv
    names = [a for a in argv[1:] if not a.startswith("--")] or list(CASES)
    launches = _Launches()
    records = []
    for name in names:
        records.append(run_case(name, launches, oclgrind_only))
        tmp = out.with_suffix(".part")
        tmp.write_text(json.dumps(records, indent=1))
        os.replace(tmp, out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
