"""Programs and their arguments: the kernel files put together with the scene's generated code,
and every kernel argument declared once.

A program is ``builtins.cl`` (added by the runtime), then a generated header, then ``common.cl``,
the scene's ``scene_fd`` (and ``scene_fd_packet`` after ``lanes.cl`` for the packet form), then
the method's kernel files.  The header defines, from their one Python definition each:

- ``ST_MISS`` ... ``ST_INVALID``: `sdfbench.frame`'s status codes;
- ``CAM_*``: the offsets of the camera buffer (`sdfbench.scene.camera.CL_LAYOUT`);
- ``NORMAL_H_ULPS``: `sdfbench.tolerances`' floor of the normals' difference step;
- ``SCENE_GRADIENT`` (from the scene's code): 1 where the normals are the analytic gradient
  (``scene_fg``, `Node.fgrad`), 0 where they are central differences of f;
- ``PARTICLE_*``: the particle flow's budget and thresholds (`sdfbench.scene.textures.PARTICLE_CL`);
- ``TRACE_ARGS``, ``GRID_ARGS``, ...: the argument groups of `ARGS`, which the kernels' signatures
  name (``__kernel void trace_relaxed(TRACE_ARGS, RELAXED_ARGS)``).

`kernel_args` sets a kernel's arguments by name from the same declarations, so a signature and
the values passed to it cannot drift apart (as pyopencl's own ``VectorArg`` / ``ScalarArg`` do).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import frame, paths, tolerances
from ..codegen.emit import SceneCode, emit_scene
from ..errors import InputError
from ..scene import textures
from ..scene.camera import CL_LAYOUT, CL_SIZE
from ..scene.model import Scene
from .rays import RAY_STRIDE


@dataclass(frozen=True)
class Arg:
    """One kernel argument.

    name : the C name; ctype : its declared type (``real`` follows the program's precision);
    param : the method parameter whose value it carries, if any (else the preparing code passes it
    by `name`); doc : where its value comes from, in words.
    """

    name: str
    ctype: str
    param: str | None = None
    doc: str = ""
    choices: tuple = ()  # a parameter with these values goes to the kernel as its index

    def declarator(self) -> str:
        return f"{self.ctype} {self.name}"

    def convert(self, value, real):
        """The value as the kernel wants it: scalars in their C type, buffers and images as they are."""
        if "*" in self.ctype or "image" in self.ctype:
            return value
        if self.choices:
            return np.int32(self.choices.index(value))
        kind = self.ctype.split()[-1]
        return {"real": real, "float": np.float32, "int": np.int32}[kind](value)


_COMMON = (
    Arg(
        "P",
        "__global const real*",
        doc="the scene's parameter buffer (blob tables, sampled fields)",
    ),
    Arg(
        "cam",
        "__global const real*",
        doc="Camera.cl_args, laid out by CL_LAYOUT (the kernels read W and H)",
    ),
    Arg(
        "rays",
        "__global const real*",
        doc="rays.ray_buffer: per pixel the entry into the bounds (float64 on the host), t_max applied; read where ray_mode is 0",
    ),
    Arg(
        "ray_mode",
        "const int",
        doc="rays.ray_mode: 1 the kernel makes its camera rays (common.cl's make_ray), 0 it reads `rays`",
    ),
    Arg("eps", "const real", "eps"),
    Arg("eps_rel", "const int", doc="eps_mode == 'relative'"),
    Arg("max_steps", "const int", "max_steps", "the grid tracer passes iters"),
    Arg(
        "h_normal",
        "const real",
        doc="tolerances.normal_step: the central-difference step of the scene",
    ),
    Arg(
        "depth",
        "__global real*",
        doc="output (H, W): float64 in a double trace (a far scene's t keeps its precision)",
    ),
    Arg("status", "__global uchar*", doc="output (H, W)"),
    Arg("normal", "__global float*", doc="output (H, W, 3)"),
    Arg("steps", "__global int*", doc="output (H, W)"),
    Arg(
        "t_end",
        "__global real*",
        doc="output (H, W): the last t known outside the surface, in the trace's precision",
    ),
    Arg(
        "t_hit",
        "__global float*",
        doc="output (H, W): a hit's t from its entry (the shadow pass starts there)",
    ),
)

ARGS: dict[str, tuple[Arg, ...]] = {
    "TRACE_ARGS": _COMMON,
    "LAND_ARGS": (
        Arg("landing", "const int", "landing", "landing == 'secant'", choices=("off", "secant")),
    ),
    "RELAXED_ARGS": (
        Arg("omega", "const real", "omega"),
        Arg(
            "planar",
            "const int",
            "relax_rule",
            "relax_rule == 'planar'",
            choices=("fixed", "planar"),
        ),
    ),
    "SEGMENT_ARGS": (
        Arg("kappa", "const real", "kappa"),
        Arg(
            "seg_ball", "const int", "seg_bound", "seg_bound == 'ball'", choices=("segment", "ball")
        ),
    ),
    "LINEAR_ARGS": (
        Arg("dt", "const real", "dt"),
        Arg("refine_iters", "const int", "refine_iters"),
    ),
    "GRID_PARAMS": (
        Arg("ox", "const float", doc="grid origin x"),
        Arg("oy", "const float", doc="grid origin y"),
        Arg("oz", "const float", doc="grid origin z"),
        Arg("h", "const float", doc="grid spacing"),
        Arg("nx", "const int", doc="grid samples along x"),
        Arg("ny", "const int", doc="along y"),
        Arg("nz", "const int", doc="along z"),
        Arg("iters", "const int", "iters"),
        Arg("corr", "const float", "correction", "voxels"),
        Arg("delta", "const float", "delta", "voxels"),
        Arg("grid_eps", "const float", "grid_eps", "voxels"),
        Arg("refine_iters", "const int", "refine_iters"),
        Arg("resumes", "const int", "resumes"),
    ),
    "GRID_ARGS": (),  # _COMMON + GRID_PARAMS, set below
    "GRID_BUFFER": (
        Arg("g", "__global const float*", doc="the distance grid (nx, ny, nz), C order"),
    ),
    "GRID_IMAGE": (
        Arg("img", "read_only image3d_t", doc="the distance grid as a 3D image (z, y, x)"),
    ),
}


ARGS["GRID_ARGS"] = _COMMON + ARGS["GRID_PARAMS"]
# The passes after the primary kernel (kernels/shadow.cl, texture.cl): its hits in, one result out.
_PASS_IN = (
    Arg("P", "__global const real*", doc="the scene's parameter buffer"),
    Arg("cam", "__global const real*", doc="Camera.cl_args (W and H)"),
    Arg("rays", "__global const real*", doc="rays.ray_buffer (each hit's entry and direction)"),
    Arg(
        "ray_mode",
        "const int",
        doc="the primary kernel's: 1 the rays are made from cam, 0 read from `rays`",
    ),
    Arg("status", "__global const uchar*", doc="the primary kernel's status"),
    Arg("normal", "__global const float*", doc="the primary kernel's normals"),
    Arg("t_hit", "__global const float*", doc="the primary kernel's hits, t from the entry"),
)
ARGS["SHADOW_ARGS"] = _PASS_IN + (
    Arg(
        "box",
        "__global const real*",
        doc="the scene bounds lo[3], hi[3]: shadow rays end where they leave them",
    ),
    Arg(
        "lights",
        "__global const real*",
        doc="the lights, LIGHT_STRIDE per light (tracer.light_rows)",
    ),
    Arg("n_lights", "const int", doc="how many"),
    Arg("eps", "const real", "eps"),
    Arg("max_steps", "const int", "max_steps", "the budget of each shadow ray"),
    Arg("shadow_offset", "const real", "shadow_offset", "in eps"),
    Arg(
        "shadow_fixed",
        "const int",
        "shadow_rule",
        "shadow_rule == 'fixed'",
        choices=("doubling", "fixed"),
    ),
    Arg("shadow", "__global uchar*", doc="output (H, W, n_lights): 0 lit, 1 shadow, 2 undecided"),
    Arg("shadow_steps", "__global int*", doc="output (H, W): the shadow rays' evaluations"),
)
ARGS["GRID_SHADOW"] = (
    Arg("shadow_resumes", "const int", "shadow_resumes", "passes after the first"),
)
ARGS["SHADOW_RAYS_ARGS"] = (
    Arg("light", "const int", doc="which light"),
    Arg(
        "shadow_rays",
        "__global real*",
        doc="output: the light's shadow rays, rays.ray_buffer's layout",
    ),
)
ARGS["SHADOW_RESOLVE_ARGS"] = (
    Arg("cam", "__global const real*", doc="Camera.cl_args (W and H)"),
    Arg("light", "const int", doc="which light"),
    Arg("n_lights", "const int", doc="how many"),
    Arg("sh_status", "__global const uchar*", doc="the shadow rays' status from the packet kernel"),
    Arg("sh_steps", "__global const int*", doc="their evaluations"),
    Arg(
        "shadow",
        "__global uchar*",
        doc="the mask (H, W, n_lights), SH_TRACED where the ray was traced",
    ),
    Arg("shadow_steps", "__global int*", doc="(H, W): the shadow rays' evaluations, summed"),
)
ARGS["TEXTURE_ARGS"] = _PASS_IN + (
    Arg(
        "albedo",
        "__global float*",
        doc="output (H, W, 3): the texture's linear RGB (0 off the hits)",
    ),
    Arg(
        "uv",
        "__global float*",
        doc="output (H, W, 2) where the scene's texture has (u, v) (SCENE_UV)",
    ),
    Arg("uv_fallback", "__global uchar*", doc="output (H, W) with uv: the particle flow fell back"),
)
ARGS["PARTICLE_ARGS"] = (
    Arg("P", "__global const real*", doc="the scene's parameter buffer"),
    Arg("pts", "__global const real*", doc="(n, 3) points to flow from"),
    Arg("n", "const int", doc="how many"),
    Arg("helper", "__global const real*", doc="the sphere helper: centre[3], radius"),
    Arg("h", "const real", doc="the central-difference step of grad f"),
    Arg("q", "__global real*", doc="output (n, 3): the helper point each flow reaches"),
    Arg(
        "fallback",
        "__global uchar*",
        doc="output (n,): 1 where the flow fell back (textures.particle_flow)",
    ),
)
ARGS["SHADE_ARGS"] = _PASS_IN + (
    Arg("n_lights", "const int", doc="how many"),
    Arg("shadow", "__global const uchar*", doc="the shadow pass's mask (H, W, n_lights)"),
    Arg(
        "albedo",
        "__global const float*",
        doc="the texture pass's albedo (read where the scene is textured)",
    ),
    Arg("color", "__global float*", doc="output (H, W, 3): linear RGB (lighting.shade_point)"),
)


# Numbers of the march loops that the OpenCL and the GLSL kernels share, defined here once
# (``#define NAME`` in OpenCL, ``#define SDFB_NAME`` in GLSL).
KERNEL_CONSTANTS = {
    "GRID_PROBES": 4,  # the grid tracer's overshoot probes after its fixed iterations
    "LAND_REACH": 4,  # landing: Newton's step doubled, at most this many eps R / |n . d|
    "LAND_TOL_DIV": 16,  # landing: regula falsi to eps / this
    "LAND_ITERS": 24,  # landing: regula falsi evaluations at most
    "RAY_STRIDE": RAY_STRIDE,  # reals a ray in the host's ray buffer (rays.ray_buffer)
    "NORMAL_H_ULPS": tolerances.NORMAL_H_ULPS,  # the normals' difference step, in float spacings
}


def constant_defines(prefix: str = "") -> list[str]:
    """``#define`` lines of the status codes, the camera layout and `KERNEL_CONSTANTS`, each
    name after `prefix` (GLSL's ``SDFB_``)."""
    lines = [f"#define {prefix}ST_{name} {code}" for code, name in enumerate(frame.STATUS_NAMES)]
    lines += [f"#define {prefix}CAM_{name.upper()} {off}" for name, (off, _) in CL_LAYOUT.items()]
    lines += [f"#define {prefix}CAM_SIZE {CL_SIZE}"]
    return lines + [f"#define {prefix}{k} {v}" for k, v in KERNEL_CONSTANTS.items()]


def program_header() -> str:
    """``#define`` lines for the status codes, the camera layout, the shared constants, the
    particle flow's and the argument groups."""
    lines = constant_defines()
    lines += [f"#define PARTICLE_{k} {v!r}" for k, v in textures.PARTICLE_CL.items()]
    lines += [
        f"#define {group} {', '.join(a.declarator() for a in args)}" for group, args in ARGS.items()
    ]
    return "\n".join(lines) + "\n"


def program_source(code: SceneCode, *files: str, normals: str = "gradient") -> str:
    """The header, common.cl, the generated scene code (its packet form after lanes.cl), then the
    named kernel files.  The normals are the analytic gradient where the scene has one and
    `normals` is ``"gradient"``, else central differences of f (SCENE_GRADIENT 0)."""
    parts = [
        program_header(),
        f"#define SCENE_GRADIENT {int(code.gradient and normals == 'gradient')}\n",
        paths.kernel_text("common.cl"),
        code.source,
    ]
    if code.packet_source:
        parts += [
            PACKET_PRELUDE.format(lanes=code.packet_lanes),
            paths.kernel_text("lanes.cl"),
            code.packet_source,
            PACKET_EPILOGUE,
        ]
    parts += [paths.kernel_text(f) for f in files]
    return "\n".join(parts)


# The packet form's SEL/ANY are lane-wise; the scalar ones come back after it.
PACKET_PRELUDE = (
    "#undef SEL\n#undef ANY\n#define SEL(c, a, b) select((T)(b), (T)(a), (c))\n#define ANY(c) any(c)\n"
    "#ifndef LANES\n#define LANES {lanes}\n#endif\n"
)
PACKET_EPILOGUE = (
    "#undef SEL\n#undef ANY\n#define SEL(c, a, b) ((c) ? (a) : (b))\n#define ANY(c) (c)\n"
)


def scene_program(
    rt,
    scene: Scene,
    precision: str,
    *files: str,
    packet: int = 0,
    need: str | None = "analytic",
    shading: bool = True,
    normals: str = "gradient",
):
    """(program, params buffer) for a scene: the generated scene code plus the kernel files.
    `normals`: the ``normals`` parameter (`program_source`).
    `need`: the path the scene must support (``analytic`` for the tracers, ``grid``).  A particle
    texture's channels must be built (`sdfbench.trace.particle.with_channels`).  `shading`: emit the
    lit scene's texture and shading code (not for programs of f alone, `sdfbench.trace.probes`)."""
    double = precision == "double"
    if double and not rt.has_double:
        raise InputError("--precision", "", f"double needs cl_khr_fp64, which {rt.name} lacks")
    if need and need not in scene.supports:
        raise InputError(
            scene.path,
            "shape",
            f"has a node that the {need} path cannot render (mesh: method grid only)",
        )
    code = emit_scene(
        scene.opencl_shape,  # a GLSL map's scene: its samples (OpenCL cannot run GLSL)
        double=double,
        packet=packet,
        texture=(scene.texture, *scene.bounds) if shading and scene.textured else None,
        shading=(scene.lights, scene.material) if shading and scene.lights else None,
    )
    opts = (("-D", "SDF_DOUBLE") if double else ()) + (("-D", f"LANES={packet}") if packet else ())
    prg = rt.build(program_source(code, *files, normals=normals), opts)
    return prg, rt.buffer(code.params.astype(np.float64 if double else np.float32))


def kernel_args(groups: tuple[str, ...], values: dict, params: dict, real) -> list:
    """The argument list of a kernel whose signature is `groups`: each argument from `values` by
    name, else from the method parameter it carries.

    A missing value, or a value the signature does not take, is an error: the declaration and the
    caller are checked against each other on every launch preparation."""
    decl = [a for g in groups for a in ARGS[g]]
    names = {a.name for a in decl}
    missing = [
        a.name for a in decl if a.name not in values and (a.param is None or a.param not in params)
    ]
    extra = [n for n in values if n not in names]
    if missing or extra:
        raise TypeError(
            f"kernel arguments {groups}: missing {missing}, not in the signature {extra}"
        )
    return [a.convert(values[a.name] if a.name in values else params[a.param], real) for a in decl]
