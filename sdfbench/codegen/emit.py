"""Scene tree -> OpenCL C: only the nodes the scene uses, inlined as straight-line code, with
large parameter sets (blob centres) in a buffer.  Fixed kernel code lives in
``sdfbench/trace/kernels/*.cl``; `sdfbench.trace.programs` puts the two together."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..scene.nodes import Node
from ..scene.textures import uv_texture
from .writer import CLWriter


@dataclass(frozen=True)
class SceneCode:
    """The generated part of a program.

    Attributes
    ----------
    source : str
        OpenCL C defining ``scene_fd(x, y, z, P, *f, *d)``, SCENE_SEGMENT and SCENE_SEG_REACH, and
        where SCENE_SEGMENT is 1 ``scene_fd_seg(x, y, z, vx, vy, vz, s, ball, P)``.
    packet_source : str
        ``scene_fd_packet``: the same tree in ``floatN`` lanes, or "" (no packet form asked for).
        It needs ``kernels/lanes.cl`` before it (the program assembly puts it there).
    params : (n,) float64
        The parameter buffer ``P`` the code indexes (at least one element, so it can be bound).
    node_types : tuple of str
        The node types the code contains (and nothing else).
    packet_lanes : int
        N of the packet form's ``floatN`` (0: none).
    gradient : bool
        Whether the sources also define ``scene_fg`` (and ``scene_fg_packet``): f and its gradient
        in one evaluation (`Node.fgrad`), which the kernels' normals use (SCENE_GRADIENT).
    """

    source: str
    packet_source: str
    params: np.ndarray
    node_types: tuple
    packet_lanes: int = 0
    gradient: bool = False


def _lane_macros(lane: str) -> tuple[str, str]:
    """(#define lines, #undef lines) of the lane type's helpers.  TI: the lane type of integers and
    masks; ALL_LANES: the lanes whose result is wanted (a packet's active lanes: the blob cell loop
    visits only their cells)."""
    vec = lane.startswith("float") and lane[5:].isdigit()
    ints = (
        f"#define TI int{lane[5:]}\n#define TO_TI(v) convert_int{lane[5:]}(v)\n#define ALL_LANES lanes\n"
        "#define PICK(m, v) pick_firstL(m, v)\n#define GRID_TRILINEAR grid_trilinearL\n"
        if vec
        else "#define TI int\n#define TO_TI(v) ((int)(v))\n#define ALL_LANES 1\n#define PICK(m, v) (v)\n"
        "#define GRID_TRILINEAR grid_trilinear\n"
    )
    return (
        ints + f"#define T {lane}\n",
        "#undef T\n#undef TI\n#undef TO_TI\n#undef ALL_LANES\n#undef PICK\n#undef GRID_TRILINEAR\n",
    )


def _function(
    root: Node, name: str, lane: str, double: bool, texture=None, shading=None
) -> tuple[str, list]:
    """``name`` (f and d at a point), where the tree has an analytic gradient (`Node.has_gradient`)
    ``scene_fg`` + the rest of ``name`` (f and grad f), for a segment-bounded tree, ``name`` + ``_seg`` (the
    segment bound, `Node.segment_lipschitz`), and with `texture` = (the scene's Texture or None, lo,
    hi) ``scene_albedo`` (`Node.albedo`: the nodes' textures over the scene's)
    (the texture pass's, scalar only), sharing one parameter buffer."""
    vec = lane.startswith("float") and lane[5:].isdigit()
    w = CLWriter(double=double, lane="T", packet=vec)
    f, d = root.fd(w, w.var("x"), w.var("y"), w.var("z"))
    body = "\n    ".join(w.lines)
    mask = "const TI lanes, " if vec else ""
    head, tail = _lane_macros(lane)
    out = (
        head
        + f"SDF_INLINE void {name}(const T x, const T y, const T z, __global const real* P, {mask}\n"
        f"                     T* f_out, T* d_out) {{\n"
        f"    {body}\n"
        f"    *f_out = {w.operand(f)};\n"
        f"    *d_out = {w.operand(d)};\n"
        f"}}\n"
    )
    if root.has_gradient:  # the normals' gradient in one evaluation (`Node.fgrad`), else 6 of f
        w.lines = []
        fg, g = root.fgrad(w, w.var("x"), w.var("y"), w.var("z"))
        body = "\n    ".join(w.lines)
        out += (
            f"SDF_INLINE void {name.replace('scene_fd', 'scene_fg')}(const T x, const T y, const T z, __global const real* P, {mask}\n"
            f"                     T* f_out, T* gx, T* gy, T* gz) {{\n"
            f"    {body}\n"
            f"    *f_out = {w.operand(fg)};\n"
            + "".join(f"    *{c} = {w.operand(v)};\n" for c, v in zip(("gx", "gy", "gz"), g))
            + "}\n"
        )
    if root.segment_bounded:
        w.lines = []
        lam = root.segment_lipschitz(
            w, *(w.var(v) for v in ("x", "y", "z", "vx", "vy", "vz", "s", "ball"))
        )
        body = "\n    ".join(w.lines)
        out += (
            f"SDF_INLINE T {name}_seg(const T x, const T y, const T z, const T vx, const T vy, const T vz,\n"
            f"                     const T s, const int ball, __global const real* P, {mask.rstrip(', ')}) {{\n"
            f"    {body}\n"
            f"    return {w.operand(lam)};\n"
            f"}}\n"
        ).replace(", )", ")")
    if texture is not None:
        tex, lo, hi = texture
        w.lines = []
        xyz = tuple(w.var(v) for v in ("x", "y", "z"))
        rgb = root.albedo(
            w,
            xyz,
            xyz,
            tuple(w.var(v) for v in ("nx", "ny", "nz")),
            w.var("footprint"),
            (lo, hi),
            tex,
        )
        body = "\n    ".join(w.lines)
        out += (
            "SDF_INLINE void scene_albedo(const real x, const real y, const real z, const real nx, const real ny,\n"
            "                         const real nz, const real footprint, __global const real* P,\n"
            "                         real* r, real* g, real* b) {\n"
            f"    {body}\n"
            + "".join(f"    *{c} = {w.operand(v)};\n" for c, v in zip("rgb", rgb))
            + "}\n"
        )
    if texture is not None and uv_texture(root, texture[0]):  # the scene's texture has (u, v)
        tex, lo, hi = texture
        w.lines = []
        u, v, fb = tex.uv(w, lo, hi, *(w.var(c) for c in ("x", "y", "z")))
        body = "\n    ".join(w.lines)
        out += (
            "SDF_INLINE int scene_uv(const real x, const real y, const real z, __global const real* P,\n"
            "                        real* u, real* v) {\n"
            f"    {body}\n    *u = {w.operand(u)};\n    *v = {w.operand(v)};\n    return {w.operand(fb)};\n}}\n"
        )
        w.lines = []
        rgb = tex.pattern(w, w.var("u"), w.var("v"))
        body = "\n    ".join(w.lines)
        out += (
            "SDF_INLINE void scene_pattern(const real u, const real v, __global const real* P,\n"
            "                             real* r, real* g, real* b) {\n"
            f"    {body}\n"
            + "".join(f"    *{c} = {w.operand(x)};\n" for c, x in zip("rgb", rgb))
            + "}\n"
        )
    if shading is not None:  # the shading pass's scene_shade (lighting.shade_point)
        from ..scene.lighting import shade_point

        lights, material = shading
        w.lines = []
        v = lambda *names: tuple(w.var(x) for x in names)
        lit = [w.let(f"(sh[{i}] != 1) ? 1 : 0") for i in range(len(lights))]
        rgb = shade_point(
            w,
            lights,
            material,
            v("px", "py", "pz"),
            v("nx", "ny", "nz"),
            v("vx", "vy", "vz"),
            lit,
            v("ar", "ag", "ab"),
        )
        body = "\n    ".join(w.lines)
        out += (
            "SDF_INLINE void scene_shade(const real px, const real py, const real pz, const real nx, const real ny,\n"
            "                        const real nz, const real vx, const real vy, const real vz, const real ar,\n"
            "                        const real ag, const real ab, __global const uchar* sh,\n"
            "                        real* r, real* g, real* b) {\n"
            f"    {body}\n"
            + "".join(f"    *{c} = {w.operand(x)};\n" for c, x in zip("rgb", rgb))
            + "}\n"
        )
    return out + tail, w.params


def _segment_header(root: Node, texture=None) -> str:
    """SCENE_SEGMENT: whether the tree has a segment bound (else segment tracing is sphere
    tracing, with no bound evaluated); SCENE_SEG_REACH: the longest segment it may be asked about;
    SCENE_TEXTURED: scene_albedo is defined; SCENE_UV: scene_uv and scene_pattern are."""
    reach = root.segment_reach
    return (
        f"#define SCENE_SEGMENT {int(root.segment_bounded)}\n"
        f"#define SCENE_TEXTURED {int(texture is not None)}\n"
        f"#define SCENE_UV {int(texture is not None and uv_texture(root, texture[0]))}\n"
        f"#define SCENE_SEG_REACH {CLWriter().literal(reach) if math.isfinite(reach) else 'INFINITY'}\n"
    )


def emit_scene(
    root: Node,
    *,
    double: bool = False,
    lane: str = "real",
    packet: int = 0,
    texture=None,
    shading=None,
) -> SceneCode:
    """Emit ``scene_fd`` for `root` in lane type `lane` (``real``: one ray per work-item).

    The source is made of the node tree's numbers and the registry's type names only: no user text
    (scene name, description, file names) ever enters it, so a scene cannot inject code and two
    scenes that differ only in their text build the same program.

    With ``packet=N`` (8 or 16) also ``scene_fd_packet``: the same tree in ``floatN`` lanes (N rays
    per work-item), where SEL is a lane-wise ``select`` and ANY is ``any()`` of the lane mask.
    With `texture` = (`sdfbench.scene.textures.Texture`, lo, hi): also ``scene_albedo`` (and where
    the scene's texture has (u, v), `uv_texture`, ``scene_uv`` and ``scene_pattern``); with
    `shading` = (lights, material): also ``scene_shade``.
    """
    types = tuple(sorted({n.TYPE for n in root.walk()}))
    src, params = _function(root, "scene_fd", lane, double, texture, shading)
    src = (
        f"// generated by sdfbench; node types: {', '.join(types)}\n"
        + _segment_header(root, texture)
        + src
    )
    packet_src = ""
    if packet:
        if double:
            raise ValueError("the packet form is float only")
        packet_src, packet_params = _function(root, "scene_fd_packet", f"float{int(packet)}", False)
        # the packet code indexes the scalar form's buffer, so its own must be a prefix of it (an
        # empty one is the placeholder zeros(1))
        packet_params = np.asarray(packet_params)
        if (packet_params.size > 1 or packet_params.any()) and not np.array_equal(
            np.asarray(params)[: packet_params.size], packet_params
        ):
            raise AssertionError("the packet form's parameter buffer is not the scalar form's")
    params = np.asarray(params, dtype=np.float64)
    return SceneCode(
        source=src,
        packet_source=packet_src,
        params=params,
        node_types=types,
        packet_lanes=int(packet),
        gradient=root.has_gradient,
    )
