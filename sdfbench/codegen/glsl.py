"""The GLSL dialect of the code writer: the scene's node tree as a GLSL function, from the same
nodes that the OpenCL backend (`sdfbench.codegen.writer.CLWriter`) and numpy evaluate.

GLSL runs here one ray per invocation in float32, so the dialect is scalar code: no lane types,
no masks.  It differs from the OpenCL one in its names (``abs``, ``min``, ``max``, ``atan``),
its literals (no ``f`` suffix), its parameters (a storage buffer ``sdfb_P`` indexed by offset;
GLSL has no pointers) and its blob sets: below ``BLOB_CELLS_MIN`` blobs each blob is written out
with its numbers as literals (a loop over a buffer of the same blobs ran 3-8 times slower on
llvmpipe: `benchmarks` has the measurement), from there a loop over the point's cell list.

Every generated global name starts with ``sdfb_`` (``SDFB_`` for macros), so that a user's GLSL
pasted beside it cannot clash.  Each emitted line remembers the node it came from, so that a
compile error names the node (`GLSLCode.origin`).
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from .. import tolerances
from ..scene.blobs import WYVILL, blob_cells, blob_table
from ..scene.nodes import Node
from .writer import CLWriter, Sym


class GLSLUnsupported(NotImplementedError):
    """A node feature the GLSL dialect does not write (textures, segment bounds)."""


class _Lines(list):
    """Emitted lines that record, beside each, the node path the writer was in (`origins`)."""

    def __init__(self, writer):
        super().__init__()
        self.writer = writer
        self.origins: list[str] = []

    def append(self, line):
        super().append(line)
        self.origins.append(self.writer.current)

    def __iadd__(self, lines):
        for line in lines:
            self.append(line)
        return self


def node_paths(root: Node, key: str = "shape") -> dict[int, str]:
    """id(node) -> its key path in the scene file (``shape.children[1]``) and type."""
    out = {id(root): f"{key} ({root.TYPE})"}
    for i, c in enumerate(root.children):
        out.update(node_paths(c, f"{key}.children[{i}]"))
    return out


class GLSLWriter(CLWriter):
    """GLSL backend of the node math (scalar float code; the parameters in ``sdfb_P``)."""

    def __init__(self, paths: dict[int, str] | None = None):
        super().__init__(double=False, lane="float", packet=False)
        self.paths = paths or {}
        self.user_sources: dict = {}  # prefix -> UserGLSL of the scene's glsl nodes
        self.current = ""
        self.lines = _Lines(self)

    @contextmanager
    def origin(self, node: Node):
        """Lines emitted inside come from `node` (`Node.fd` and `Node.fgrad` enter it)."""
        outer = self.current
        self.current = self.paths.get(id(node), node.TYPE)
        try:
            yield
        finally:
            self.current = outer

    def literal(self, v: float) -> str:
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f"non-finite constant {v} in emitted code")
        s = repr(v)
        if "e" not in s and "." not in s:
            s += ".0"
        return f"({s})" if v < 0 or s.startswith("-") else s

    NAMES = {"abs": "abs", "atan2": "atan", "min": "min", "max": "max"}

    def less(self, a, b):
        return self.let(f"({self.operand(a)} < {self.operand(b)}) ? 1.0 : 0.0")

    def select(self, c, a, b):
        return self.let(f"({self.operand(c)} != 0.0) ? {self.operand(a)} : {self.operand(b)}")

    def table(self, values, index):
        off = self.put(np.asarray(values, np.float64))
        return self.let(f"sdfb_P[{off} + int({self.operand(index)})]")

    def image(self, img, u, v):
        raise GLSLUnsupported(
            "textures are not written in GLSL (the GLSL backend renders geometry)"
        )

    def particle_flow(self, center, radius, x, y, z):
        raise GLSLUnsupported(
            "textures are not written in GLSL (the GLSL backend renders geometry)"
        )

    def user_map(self, node, x, y, z):
        """A user's map (`sdfbench.scene.nodes.GLSLMap`): its renamed function called, its text
        kept once a file and pins (`user_sources`) to go before the scene's code."""
        user = node.user
        self.user_sources.setdefault(user.prefix, user)
        p = ", ".join(self.operand(v) for v in (x, y, z))
        return self.let(user.distance_call(f"vec3({p})"))

    def blob_segment(self, *args):
        raise GLSLUnsupported(
            "segment bounds are not written in GLSL (segment tracing is OpenCL's)"
        )

    def grid_lookup(self, vals, origin, h, x, y, z):
        off = self.put(vals)
        nx, ny, nz = vals.shape
        o = ", ".join(self.literal(v) for v in origin)
        p = ", ".join(self.operand(v) for v in (x, y, z))
        return self.let(
            f"sdfb_grid_trilinear({off}, ivec3({nx}, {ny}, {nz}), vec3({o}), "
            f"{self.literal(h)}, vec3({p}))"
        )

    # -- blobs ---------------------------------------------------------------------------------
    def _blob_rows(self, centers, radii, x, y, z, terms, i):
        """Statements running ``terms(q)`` for every blob that can count at the point, q(k) naming
        the k-th entry of the blob's `blob_table` row: each blob written out with literals, or
        (from BLOB_CELLS_MIN blobs) a loop over the point's cell list in the buffer.  The second
        value is the cell list's far term (an expression; ``sdfb_INF`` without lists)."""
        tab = blob_table(centers, radii)
        cells = blob_cells(centers, radii)
        if cells is None:
            out = []
            for row in tab:
                out += ["{", *terms(lambda k, row=row: self.literal(row[k])), "}"]
            return out, "sdfb_INF"
        L = self.literal
        coff = self.put(np.column_stack([cells.offset, cells.count, cells.far]))
        ioff = self.put(tab[cells.index] if len(cells.index) else [0.0])  # rows in list order
        _, n1, n2 = cells.n
        lo, hi = (
            f"vec3({', '.join(L(v) for v in cells.lo)})",
            f"vec3({', '.join(L(v) for v in cells.hi)})",
        )
        nmax = f"vec3({', '.join(L(n - 1) for n in cells.n)})"
        p, cf, cell = f"bp{i}", f"bc{i}", f"bk{i}"
        lines = [
            f"const vec3 {p} = vec3({', '.join(self.operand(v) for v in (x, y, z))});",
            f"float {cf};",
            f"int {cell} = -1;",
            "{",
            # a NaN point is outside (an int of NaN is undefined: it must not index the lists)
            f"    const bool out_ = any(lessThan({p}, {lo})) || any(greaterThan({p}, {hi})) "
            f"|| any(isnan({p}));",
            f"    const ivec3 c_ = ivec3(floor(clamp(({p} - {lo}) * {L(1.0 / cells.size)}, vec3(0.0), {nmax})));",
            f"    if (!out_) {cell} = (c_.x * {n1} + c_.y) * {n2} + c_.z;",
            f"    const vec3 g_ = max(max({lo} - {p}, {p} - {hi}), vec3(0.0));",
            f"    {cf} = sqrt(g_.x * g_.x + g_.y * g_.y + g_.z * g_.z) + {L(cells.rcap)};",
            "}",
            f"if ({cell} >= 0) {{",
            f"    const int cl_ = {coff} + 3 * {cell};",
            f"    {cf} = sdfb_P[cl_ + 2];",
            "    const int first_ = int(sdfb_P[cl_]), count_ = int(sdfb_P[cl_ + 1]);",
            "    for (int j_ = first_; j_ < first_ + count_; ++j_) {",
            f"        const int q_ = {ioff} + 8 * j_;",
            *("        " + t for t in terms(lambda k: f"sdfb_P[q_ + {k}]")),
            "    }",
            "}",
        ]
        return lines, cf

    def blobs(self, centers, radii, threshold, x, y, z):
        """`CLWriter.blobs` in scalar GLSL: f = threshold - sum C, the local bound d."""
        rcap = float(radii.max())
        i = self._fresh()
        s, lip, dn, far = f"bs{i}", f"bl{i}", f"bn{i}", f"bf{i}"
        L = self.literal
        a, b, c = (L(v) for v in WYVILL)
        xo, yo, zo = (self.operand(v) for v in (x, y, z))
        one_radius = bool(np.all(radii == rcap))

        def terms(q):
            least = (
                f"{far} = min({far}, r2_);"
                if one_radius
                else f"if (!(r2_ < {q(4)})) {far} = min({far}, r2_);"
            )
            return [
                f"const float dx_ = {xo} - {q(0)}, dy_ = {yo} - {q(1)}, dz_ = {zo} - {q(2)};",
                "const float r2_ = dx_ * dx_ + dy_ * dy_ + dz_ * dz_;",
                least,
                f"if (r2_ < {q(4)}) {{  // near: inside the support grown by rcap",
                f"    const float u2_ = r2_ * {q(6)};",
                f"    if (u2_ < 1.0) {s} += 1.0 + u2_ * ({a} + u2_ * ({b} + u2_ * {c}));",
                f"    {lip} += {q(5)};",
                *([] if one_radius else [f"    {dn} = min({dn}, sqrt(r2_) - {q(3)});"]),
                "}",
            ]

        self.lines.append(f"float {s} = 0.0, {lip} = 0.0, {dn} = sdfb_INF, {far} = sdfb_INF;")
        body, cf = self._blob_rows(radii=radii, centers=centers, x=x, y=y, z=z, terms=terms, i=i)
        self.lines += body
        nearest = (
            f"sqrt({far}) - {L(rcap)}" if one_radius else f"min({dn}, sqrt({far}) - {L(rcap)})"
        )
        dn2 = self.let(f"min({nearest}, {cf})")
        f = self.let(f"{L(threshold)} - {s}")
        local = self.let(f"min({L(rcap)}, abs({f}) / max({lip}, {L(tolerances.TINY_LIPSCHITZ)}))")
        d = self.let(f"({f} > 0.0) ? max({dn2}, {local}) : -{local}")
        return f, d

    def blob_fgrad(self, centers, radii, threshold, x, y, z):
        """`CLWriter.blob_fgrad` in scalar GLSL: f and grad f in one pass over the same blobs."""
        i = self._fresh()
        s, gx, gy, gz = f"gs{i}", f"gx{i}", f"gy{i}", f"gz{i}"
        L = self.literal
        a, b, c = WYVILL
        xo, yo, zo = (self.operand(v) for v in (x, y, z))

        def terms(q):
            return [
                f"const float dx_ = {xo} - {q(0)}, dy_ = {yo} - {q(1)}, dz_ = {zo} - {q(2)};",
                f"const float u2_ = (dx_ * dx_ + dy_ * dy_ + dz_ * dz_) * {q(6)};",
                "if (u2_ < 1.0) {",
                f"    {s} += 1.0 + u2_ * ({L(a)} + u2_ * ({L(b)} + u2_ * {L(c)}));",
                f"    const float k_ = ({L(a)} + u2_ * ({L(2 * b)} + u2_ * {L(3 * c)})) * {q(6)};",
                f"    {gx} += k_ * dx_; {gy} += k_ * dy_; {gz} += k_ * dz_;",
                "}",
            ]

        self.lines.append(f"float {s} = 0.0, {gx} = 0.0, {gy} = 0.0, {gz} = 0.0;")
        body, _ = self._blob_rows(centers, radii, x, y, z, terms, i)
        self.lines += body
        f = self.let(f"{L(threshold)} - {s}")
        return f, tuple(self.let(f"-2.0 * {g}") for g in (gx, gy, gz))


@dataclass(frozen=True)
class GLSLCode:
    """A scene's generated GLSL.

    Attributes
    ----------
    source : str
        GLSL defining ``void sdfb_scene_fd(vec3 p, out float f, out float d)`` and, where the tree
        has its gradient, ``void sdfb_scene_fg(vec3 p, out float f, out vec3 g)``.  It reads
        ``sdfb_P`` (declared before it: `params` as a storage buffer, or as constants) and needs
        ``sdfb_INF`` and, for a mesh node, ``sdfb_grid_trilinear``.
    params : (n,) float64
        The values of ``sdfb_P`` (at least one).
    node_types : tuple of str
    gradient : bool
    origin : tuple of str
        For each line of `source`, the node path it came from ("" for the function's frame).
    users : tuple of sdfbench.scene.glsl.UserGLSL
        The users' maps the code calls: each one's ``float_source`` goes before `source`.
    """

    source: str
    params: np.ndarray
    node_types: tuple
    gradient: bool
    origin: tuple
    users: tuple = ()

    def node_at(self, line: int) -> str:
        """The node path of `source`'s line `line` (1-based), or ""."""
        return self.origin[line - 1] if 0 < line <= len(self.origin) else ""


def _function(w: GLSLWriter, head: str, body_of, tail_of) -> tuple[list[str], list[str]]:
    """The lines of one generated function and the node path of each."""
    w.lines = _Lines(w)
    result = body_of()
    lines, origins = [head], [""]
    lines += ["    " + l for l in w.lines]
    origins += w.lines.origins
    for t in tail_of(result):
        lines.append("    " + t)
        origins.append("")
    lines.append("}")
    origins.append("")
    return lines, origins


def emit_glsl(root: Node) -> GLSLCode:
    """``sdfb_scene_fd`` (and ``sdfb_scene_fg``) of `root` in GLSL: only the nodes it uses, only
    numbers (no user text enters the source); textures and segment bounds are OpenCL's."""
    w = GLSLWriter(node_paths(root))
    p = w.var("p.x"), w.var("p.y"), w.var("p.z")
    lines, origins = _function(
        w,
        "void sdfb_scene_fd(const vec3 p, out float f, out float d) {",
        lambda: root.fd(w, *p),
        lambda fd: [f"f = {w.operand(fd[0])};", f"d = {w.operand(fd[1])};"],
    )
    if root.has_gradient:
        more, where = _function(
            w,
            "void sdfb_scene_fg(const vec3 p, out float f, out vec3 g) {",
            lambda: root.fgrad(w, *p),
            lambda fg: [
                f"f = {w.operand(fg[0])};",
                f"g = vec3({', '.join(w.operand(v) for v in fg[1])});",
            ],
        )
        lines += more
        origins += where
    types = tuple(sorted({n.TYPE for n in root.walk()}))
    head = [f"// generated by sdfbench; node types: {', '.join(types)}"]
    return GLSLCode(
        users=tuple(w.user_sources.values()),
        source="\n".join(head + lines) + "\n",
        params=np.asarray(w.params, np.float64),
        node_types=types,
        gradient=root.has_gradient,
        origin=tuple([""] + origins),
    )


STANDALONE_MAX_PARAMS = 16384  # numbers a pasted shader holds as constants at most


def standalone_map(root: Node, name: str = "map") -> str:
    """`root` as one self-contained GLSL text to paste into a shader: ``float map(vec3 p)`` (the
    scene's safe distance bound d, what a sphere tracer steps by) and ``float map_f(vec3 p)``
    (the implicit function f), their numbers as constants.  `GLSLUnsupported` where the scene's
    numbers are too many for constants (blob cell lists, a mesh's sampled distance) or a node
    has no GLSL form."""
    if any(n.TYPE == "mesh" for n in root.walk()):
        raise GLSLUnsupported(
            "a mesh node's sampled distance is a table too large for a shader's "
            "constants (the GLSL backend reads it from a buffer)"
        )
    code = emit_glsl(root)
    if code.params.size > STANDALONE_MAX_PARAMS:
        raise GLSLUnsupported(
            f"its {code.params.size} numbers (blob cell lists) are too many for a "
            f"shader's constants (at most {STANDALONE_MAX_PARAMS}); the GLSL "
            "backend reads them from a buffer"
        )
    w = GLSLWriter()
    values = ", ".join(w.literal(float(np.float32(v))) for v in code.params)
    n = code.params.size
    return "\n".join(
        [
            f"// {name}(p): the distance bound of an sdfbench scene (node types: "
            f"{', '.join(code.node_types)}), generated by sdfbench.",
            "// Paste it into a shader; every other name starts with sdfb_.",
            "const float sdfb_INF = uintBitsToFloat(0x7F800000u);",
            f"const float sdfb_P[{n}] = float[{n}]({values});",
            code.source.rstrip(),
            f"float {name}(vec3 p) {{ float f, d; sdfb_scene_fd(p, f, d); return d; }}",
            f"float {name}_f(vec3 p) {{ float f, d; sdfb_scene_fd(p, f, d); return f; }}",
            "",
        ]
    )


__all__ = [
    "GLSLCode",
    "GLSLUnsupported",
    "GLSLWriter",
    "Sym",
    "emit_glsl",
    "node_paths",
    "standalone_map",
]
