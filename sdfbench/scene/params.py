"""The method parameters: one table (checker, default, help, flag) that drives the command-line
flags, the scene's ``[render]``, ``[expect.M].params`` and ``[sweep]`` checks, and the defaults.
Which method takes which parameter is the method table's (`sdfbench.methods`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from ..errors import InputError
from ..methods import get as get_method
from ..methods import not_applicable
from . import schema as S


def _lanes(v, key, src):
    v = S.integer(1, 16)(v, key, src)
    if v not in (1, 8, 16):
        raise InputError(src, key, f"must be 1, 8 or 16, got {v}")
    return v


_lanes.options = (1, 8, 16)


@dataclass(frozen=True)
class Param:
    check: Callable
    default: Any
    doc: str
    flag: str  # command-line flag


PARAMS: dict[str, Param] = {
    "eps": Param(
        S.positive, 1e-4, "hit when d(p) < eps (scene units), or eps * t if relative", "--eps"
    ),
    "eps_mode": Param(
        S.choice("absolute", "relative"), "absolute", "absolute or relative eps", "--eps-mode"
    ),
    "max_steps": Param(S.integer(1, 1_000_000), 256, "marching step budget per ray", "--max-steps"),
    "t_max": Param(S.positive, 100.0, "rays end (MISS) beyond this t", "--t-max"),
    "omega": Param(
        S.in_range(1.0, 2.0, hi_open=True),
        1.6,
        "over-relaxation factor (relaxed; the largest one with relax_rule planar)",
        "--omega",
    ),
    "relax_rule": Param(
        S.choice("fixed", "planar"),
        "fixed",
        "relaxed: the step factor: fixed omega, back to 1 for good after a failed step (Keinert "
        "et al. 2014, the method as published), or planar: 2 / (1 + beta) x PLANAR_SAFETY, beta the "
        "rate d fell along the ray over the last step (Balint and Valasek 2018), at most omega",
        "--relax-rule",
    ),
    "landing": Param(
        S.choice("off", "secant"),
        "off",
        "sphere, relaxed: after d < eps, land on the true surface: twice Newton's step on f along the "
        "ray, within 4 eps R / |n.d|, must change f's sign, then regula falsi to eps / 16 (else the "
        "plain hit is kept, a fallback); off: the method as published (scalar kernels only)",
        "--landing",
    ),
    "kappa": Param(
        S.in_range(1.0, 100.0, lo_open=True),
        2.0,
        "segment: the next segment is kappa times the last step (Galin et al. 2020)",
        "--kappa",
    ),
    "seg_bound": Param(
        S.choice("segment", "ball"),
        "segment",
        "segment: lambda bounds f's slope over the segment ahead (the method), or over the ball of "
        "the segment's length about the point (ball: the same per-blob |C'| ranges without the "
        "segment's geometry, for comparison)",
        "--seg-bound",
    ),
    "shadow_offset": Param(
        S.nonnegative,
        2.0,
        "lit scenes: shadow rays start shadow_offset x eps along the normal, doubled until the bound "
        "clears 2 eps (kernels/shadow.cl); 0: from the hit itself (self-shadow acne)",
        "--shadow-offset",
    ),
    "shadow_rule": Param(
        S.choice("doubling", "fixed"),
        "doubling",
        "lit scenes: doubling (the start offset doubles until the bound clears 2 eps) or fixed "
        "(shadow_offset x eps as it is: acne where the bound is looser than the distance)",
        "--shadow-rule",
    ),
    "dt": Param(S.positive, 0.01, "fixed step of linear search (scene units)", "--dt"),
    "refine_iters": Param(
        S.integer(1, 200), 24, "root refinement iterations (Illinois)", "--refine-iters"
    ),
    "precision": Param(S.choice("float", "double"), "float", "kernel arithmetic", "--precision"),
    "res": Param(S.integer(8, 1024), 64, "grid samples along the longest axis", "--res"),
    "iters": Param(
        S.integer(1, 10_000), 10, "fixed sphere-tracing iterations on the grid", "--iters"
    ),
    "sampler": Param(
        S.choice("buffer", "image"),
        "buffer",
        "grid reads: manual trilinear or 3D image",
        "--sampler",
    ),
    "correction": Param(
        S.nonnegative, 1.0, "conservative grid correction, in voxels (0: off)", "--correction"
    ),
    "delta": Param(S.positive, 0.5, "overshoot past the grid surface, in voxels", "--delta"),
    "grid_eps": Param(
        S.nonnegative,
        0.0,
        "grid tracer: stop early when d < grid_eps voxels (0: fixed iterations)",
        "--grid-eps",
    ),
    "resumes": Param(
        S.integer(0, 64),
        0,
        "grid tracer: when the overshoot finds no inside point (a grazing ray), march again from the "
        "last probe, up to this many times (0: the method's MISS)",
        "--resumes",
    ),
    "shadow_resumes": Param(
        S.integer(0, 64),
        4,
        "grid tracer, lit scenes: a shadow ray whose iterations end without a decision marches "
        "again from where it stopped, up to this many times (then: undecided)",
        "--shadow-resumes",
    ),
    "lanes": Param(
        _lanes,
        1,
        "rays per work-item: 1 (scalar), 8 or 16 (packet form in floatN lanes; sphere, segment and grid, float)",
        "--lanes",
    ),
    "transform": Param(
        S.choice("danielsson", "exact", "sampled"),
        "danielsson",
        "distance transform of the grid",
        "--transform",
    ),
    "backend": Param(
        S.choice("opencl", "glsl"),
        "opencl",
        "the API the tracer runs on: OpenCL (pyopencl) or GLSL compute shaders (GL through EGL; "
        "sphere and grid)",
        "--backend",
    ),
    "normals": Param(
        S.choice("gradient", "central"),
        "gradient",
        "normals: the analytic gradient where every node has one (else central differences), "
        "or central differences of f always (the Shadertoy habit)",
        "--normals",
    ),
    "shader": Param(
        S.string,
        None,
        "shader: the user's GLSL raymarcher, a file defining bool trace(vec3 ro, vec3 rd, float tmin, "
        "float tmax, out float t, out vec3 n, out int steps) with the scene's map in scope",
        "--shader",
    ),
    "mitsuba_field": Param(
        S.choice("sampled", "danielsson"),
        "sampled",
        "the Mitsuba peer's grid: the scene's f at the samples, or the Danielsson distance the grid method reads",
        "--mitsuba-field",
    ),
}


def resolve(method: str, *layers: dict) -> dict:
    """The method's full parameter set: defaults, overridden by each layer in turn (keys the
    method does not take are ignored, so one ``[render]`` table can serve every method)."""
    out = {k: PARAMS[k].default for k in get_method(method).params}
    for layer in layers:
        for k, v in (layer or {}).items():
            if k in out and v is not None:
                out[k] = v
    return out


def check_params(raw: dict, method: str | None, key: str, src: str) -> dict:
    """Check a table of parameters (for `method`, or for any method if None)."""
    allowed = get_method(method).params if method else tuple(PARAMS)
    S.table(raw, key, src)
    out = {}
    for k, v in raw.items():
        if k not in allowed:
            who = f"method {method!r}" if method else "any method"
            raise InputError(
                src, f"{key}.{k}", f"not a parameter of {who} (known: {', '.join(allowed)})"
            )
        out[k] = PARAMS[k].check(v, f"{key}.{k}", src)
    refused = not_applicable(method, out) if method else None
    if refused:
        raise InputError(src, f"{key}.{refused[0]}", refused[1])
    return out


def check_applicable(method: str, p: dict) -> None:
    """`InputError` naming the flag where the resolved parameters `p` do not apply to the
    method's backend (``--lanes 16`` with ``--backend glsl``)."""
    refused = not_applicable(method, p)
    if refused:
        raise InputError(PARAMS[refused[0]].flag, "", refused[1])
