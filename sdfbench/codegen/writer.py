"""The OpenCL C backend of the node math (`sdfbench.scene.evaluate` is the numpy one).

The OpenCL side is written in one lane type (``T`` in the source): ``real`` for the scalar
kernels, or a vector type such as ``float8`` for a packet of rays per work-item.  The emitted code
therefore avoids ``if`` on values: comparisons go through the ``SEL`` macro and loops through the
backend, so the same tree can be emitted for either form.  Only numbers reach the source: every
constant goes through `CLWriter.literal`, which accepts finite floats alone.
"""

from __future__ import annotations

import math

import numpy as np

from .. import tolerances
from ..scene.blobs import WYVILL, WYVILL_PEAK, WYVILL_SLOPE, blob_cells, blob_table


class Sym:
    """A value in emitted OpenCL source: a temp variable name or a literal."""

    __slots__ = ("code", "w")

    def __init__(self, code: str, w: "CLWriter"):
        self.code = code
        self.w = w

    def _bin(self, op, other, swap=False):
        a, b = self.code, self.w.operand(other)
        if swap:
            a, b = b, a
        return self.w.let(f"{a} {op} {b}")

    __add__ = lambda s, o: s._bin("+", o)
    __radd__ = lambda s, o: s._bin("+", o, True)
    __sub__ = lambda s, o: s._bin("-", o)
    __rsub__ = lambda s, o: s._bin("-", o, True)
    __mul__ = lambda s, o: s._bin("*", o)
    __rmul__ = lambda s, o: s._bin("*", o, True)
    __truediv__ = lambda s, o: s._bin("/", o)
    __rtruediv__ = lambda s, o: s._bin("/", o, True)

    def __neg__(self):
        return self.w.let(f"-{self.code}")

    def __str__(self):
        return self.code


BLOB_CHUNK = 32  # blobs of one cull mask (kernels/lanes.cl's BLOB_CHUNK)
BLOB_CULL_MARGIN = 2.0**-8  # the cull test's R^2 grown by this part: far beyond float rounding


def _blob_cull_table(centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(chunks, 4, BLOB_CHUNK) float64: each chunk's centres' x, y, z and the squared radius of
    the cull test, R^2 (1 + BLOB_CULL_MARGIN), so that float rounding of |p - c|^2 / R^2 (a few
    ulps) cannot bring a point of the box inside a blob the test leaves out.  Padding has a
    squared radius of -1 (listed only where the box holds a NaN; the loop stops there)."""
    n = len(centers)
    rows = np.zeros((-(-n // BLOB_CHUNK) * BLOB_CHUNK, 4))
    rows[:, 3] = -1.0
    rows[:n, :3], rows[:n, 3] = centers, radii**2 * (1 + BLOB_CULL_MARGIN)
    return rows.reshape(-1, BLOB_CHUNK, 4).transpose(0, 2, 1)


POW_CHAIN_MAX = 1024  # pow by squaring up to this exponent (at most 2 log2 of it products)


class CLWriter:
    """OpenCL C backend: records one statement per operation into `lines`.

    Parameters
    ----------
    double : bool
        Literals without the ``f`` suffix (the program is built with ``-D SDF_DOUBLE``).
    lane : str
        The lane type name used for every temporary (``T``).
    packet : bool
        The code is the packet form (``T`` a ``floatN``, `kernels/lanes.cl` before it): the blob
        gradient's loop may skip the blobs that no lane's point can reach (`blob_fgrad`).
    """

    def __init__(self, *, double: bool = False, lane: str = "T", packet: bool = False):
        self.double = double
        self.lane = lane
        self.packet = packet
        self.lines: list[str] = []
        self._params: list[
            np.ndarray
        ] = []  # the parameter buffer in pieces (large node data: blobs)
        self._offsets: dict[
            bytes, int
        ] = {}  # data put before: scene_fd and scene_seg share one copy
        self.n_params = 0
        self._n = 0

    # -- plumbing ------------------------------------------------------------------------
    def literal(self, v: float) -> str:
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f"non-finite constant {v} in emitted code")
        s = repr(v)
        if "e" not in s and "." not in s:
            s += ".0"
        s = s if self.double else s + "f"
        return f"({s})" if v < 0 else s

    def put(self, values) -> int:
        """Append `values` (any shape, flattened) to the parameter buffer; their offset in it."""
        a = np.asarray(values, np.float64).ravel()
        key = a.tobytes()
        if key in self._offsets:
            return self._offsets[key]
        off = self._offsets[key] = self.n_params
        self._params.append(a)
        self.n_params += a.size
        return off

    @property
    def params(self) -> np.ndarray:
        """(n,) float64: the parameter buffer the emitted code indexes (at least one element)."""
        return np.concatenate(self._params) if self._params else np.zeros(1)

    def operand(self, v) -> str:
        return v.code if isinstance(v, Sym) else self.literal(v)

    def _fresh(self) -> int:
        """A new index for generated names (t<i>, bs<i>, ir<i>, ...): no two share one."""
        self._n += 1
        return self._n - 1

    def let(self, expr: str) -> Sym:
        name = f"t{self._fresh()}"
        self.lines.append(f"const {self.lane} {name} = {expr};")
        return Sym(name, self)

    def var(self, name: str) -> Sym:
        return Sym(name, self)

    def call(self, fn, *args) -> Sym:
        return self.let(f"{fn}({', '.join(self.operand(a) for a in args)})")

    # -- the math namespace ----------------------------------------------------------------
    def sqrt(self, a):
        return self.call("sqrt", a)

    # the language's names of the functions whose names differ between dialects
    NAMES = {"abs": "fabs", "atan2": "atan2", "min": "fmin", "max": "fmax"}

    def abs(self, a):
        return self.call(self.NAMES["abs"], a)

    def floor(self, a):
        return self.call("floor", a)

    def log2(self, a):
        return self.call("log2", a)

    def atan2(self, a, b):
        return self.call(self.NAMES["atan2"], a, b)

    def acos(self, a):
        return self.call("acos", a)

    def pow(self, a, b):
        """a^b; for a whole constant b in 1..POW_CHAIN_MAX (Blinn-Phong's shininess) a chain of
        squarings and products (PoCL's pow is a library call: the shading pass of textured-spheres,
        shininess 24, at 1280x1024 took 28 ms with it)."""
        if isinstance(b, (int, float)) and float(b).is_integer() and 1 <= b <= POW_CHAIN_MAX:
            k, out, sq = int(b), None, a
            while k:
                if k & 1:
                    out = (
                        sq if out is None else self.let(f"{self.operand(out)} * {self.operand(sq)}")
                    )
                k >>= 1
                if k:
                    sq = self.let(f"{self.operand(sq)} * {self.operand(sq)}")
            return out
        return self.call("pow", a, b)

    def less(self, a, b):
        """a < b as 1 or 0, in the lane type (SEL: a lane mask in the packet form)."""
        return self.let(f"SEL({self.operand(a)} < {self.operand(b)}, 1, 0)")

    def select(self, c, a, b):
        """a where c is not 0, else b (c from `less`), lane by lane in the packet form."""
        return self.let(f"SEL({self.operand(c)} != 0, {self.operand(a)}, {self.operand(b)})")

    def table(self, values, index):
        """values[index]: the table in the parameter buffer, read at a whole-number index (scalar
        code only: a gather per lane has no packet form here)."""
        off = self.put(np.asarray(values, np.float64))
        return self.let(f"P[{off} + (int)({self.operand(index)})]")

    def image(self, img, u, v):
        """(r, g, b): bilinear read of a linear RGB image (h, w, 3) put in the parameter buffer
        (common.cl's image_bilinear, the formula of `sdfbench.scene.evaluate.image_bilinear`)."""
        h, w, _ = img.shape
        off = self.put(img)
        i = self._fresh()
        self.lines.append(f"real ir{i}, ig{i}, ib{i};")
        self.lines.append(
            f"image_bilinear(P + {off}, {w}, {h}, {self.operand(u)}, {self.operand(v)}, &ir{i}, &ig{i}, &ib{i});"
        )
        return Sym(f"ir{i}", self), Sym(f"ig{i}", self), Sym(f"ib{i}", self)

    def particle_flow(self, center, radius, x, y, z):
        """(qx, qy, qz, fallback): particle.cl's flow from (x, y, z) to the sphere helper (scalar
        code: the texture pass of a particle texture with precompute = false)."""
        from ..scene.textures import particle_grad_h

        i = self._fresh()
        L = self.literal
        args = ", ".join(
            [self.operand(v) for v in (x, y, z)]
            + [L(c) for c in center]
            + [L(radius), L(particle_grad_h(self.double, radius))]
        )
        self.lines.append(f"real qx{i}, qy{i}, qz{i};")
        self.lines.append(f"const int qf{i} = particle_flow({args}, P, &qx{i}, &qy{i}, &qz{i});")
        return tuple(Sym(f"{c}{i}", self) for c in ("qx", "qy", "qz", "qf"))

    def sin(self, a):
        return self.call("sin", a)

    def user_map(self, node, x, y, z):
        """OpenCL cannot run a user's GLSL: its programs take the scene's samples instead
        (`sdfbench.scene.model.Scene.opencl_shape`)."""
        raise NotImplementedError(f"OpenCL cannot run the GLSL map {node.file}")

    def clamp(self, a, lo, hi):
        return self.call("clamp", a, lo, hi)

    def min(self, *args):
        out = args[0]
        for a in args[1:]:
            out = self.call(self.NAMES["min"], out, a)
        return out

    def max(self, *args):
        out = args[0]
        for a in args[1:]:
            out = self.call(self.NAMES["max"], out, a)
        return out

    def _blob_loop(self, centers, radii, cf, xo, yo, zo, terms, i, cull=False):
        """Statements that run `terms(mask)` (one blob's, its table row in q) over every blob, or
        (from BLOB_CELLS_MIN blobs) over the point's cell list (`_blob_cell_loop`, mask "in").
        With `cull` in the packet form, over the blobs whose support reaches the box of the lanes'
        points (`_blob_cull_loop`): for terms that are exactly zero outside a blob's support."""
        tab = blob_table(centers, radii)
        cells = blob_cells(centers, radii)
        if cells is None:
            off = self.put(tab)
            if cull:  # its table in the scalar form too: both forms index one parameter buffer
                soff = self.put(_blob_cull_table(centers, radii))
                if self.packet:
                    return self._blob_cull_loop(len(centers), off, soff, xo, yo, zo, terms(""))
            return [
                f"for (int k = 0; k < {len(centers)}; ++k) {{",
                f"    __global const real* q = P + {off} + 8 * k;",
                *terms(""),
                "}",
            ]
        return self._blob_cell_loop(cells, tab, cf, xo, yo, zo, self.literal, terms("in"), i)

    def _blob_cull_loop(self, n, off, soff, xo, yo, zo, terms):
        """Statements: the box of the lanes' points (`lane_minL`, `lane_maxL`), then the terms of
        each of the `n` blobs (table rows at `off`) that `blob_box_bits` lists for it from the cull
        table at `soff` (`_blob_cull_table`), in the blobs' order."""
        box = ", ".join(
            f"{b}{a} = lane_{f}L(ALL_LANES, {v})"
            for b, f in (("l", "min"), ("h", "max"))
            for a, v in zip("xyz", (xo, yo, zo))
        )
        return [
            "{",
            f"    const float {box};",
            f"    for (int c = 0; c < {n}; c += BLOB_CHUNK) {{",
            f"        uint bits = blob_box_bits(P + {soff} + 4 * c, {-(-n // 8) * 8} - c, lx, ly, lz, hx, hy, hz);",
            "        while (bits) {  // the listed blobs in their order",
            "            const int k = c + lowest_bit(bits);",
            "            bits &= bits - 1;",
            f"            if (k >= {n}) break;",
            f"            __global const real* q = P + {off} + 8 * k;",
            *("    " + t for t in terms),
            "        }",
            "    }",
            "}",
        ]

    def _blob_cell_loop(self, cells, tab, cf, xo, yo, zo, L, terms, i):
        """Statements: the point's cell (-1 outside the box), then each distinct cell's list."""
        coff = self.put(np.column_stack([cells.offset, cells.count, cells.far]))
        # each cell's blobs' rows of the table, copied in list order: no indirection
        ioff = self.put(tab[cells.index] if len(cells.index) else [0.0])
        cell, todo = f"bk{i}", f"bt{i}"
        lo, hi, inv = [L(v) for v in cells.lo], [L(v) for v in cells.hi], L(1.0 / cells.size)
        _, n1, n2 = cells.n
        T = self.lane
        out = " | ".join(f"({v} < {l}) | ({v} > {h})" for v, l, h in zip((xo, yo, zo), lo, hi))
        gap = " + ".join(f"sq{i}_{k} * sq{i}_{k}" for k in range(3))
        return [
            f"TI {cell};",
            "{",
            f"    const TI outside = {out};",
            # clamped in float, before the conversion: fmax/fmin return 0 for a NaN, and a NaN or an
            # infinity converted to int is undefined (LLVM: poison, which reached a load's index)
            *(
                f"    const TI c{k} = TO_TI(floor(fmin(fmax(({v} - {l}) * {inv}, {L(0.0)}), {L(nk - 1)})));"
                for k, (v, l, nk) in enumerate(zip((xo, yo, zo), lo, cells.n))
            ),
            f"    {cell} = outside ? (TI)(-1) : (c0 * {n1} + c1) * {n2} + c2;",
            *(
                f"    const {T} sq{i}_{k} = fmax(fmax({l} - {v}, {v} - {h}), {L(0.0)});"
                for k, (v, l, h) in enumerate(zip((xo, yo, zo), lo, hi))
            ),
            f"    {cf} = sqrt({gap}) + {L(cells.rcap)};  // outside the box: no blob within the distance to it",
            "}",
            f"TI {todo} = ALL_LANES;",
            f"while (ANY({todo})) {{  // once per distinct cell among the lanes",
            f"    const int cc = PICK({todo}, {cell});",
            f"    const TI in = {todo} & ({cell} == cc);",
            f"    {todo} &= ~in;",
            "    if (cc < 0) continue;",
            f"    __global const real* cl = P + {coff} + 3 * cc;",
            f"    {cf} = SEL(in, cl[2], {cf});",
            "    const int first = (int)cl[0], count = (int)cl[1];",
            "    for (int j = first; j < first + count; ++j) {",
            f"        __global const real* q = P + {ioff} + 8 * j;",
            *terms,
            "    }",
            "}",
        ]

    def grid_lookup(self, vals, origin, h, x, y, z):
        """Trilinear read of a sampled field stored in the parameter buffer (`grid_trilinear`)."""
        off = self.put(vals)
        nx, ny, nz = vals.shape
        o = [self.literal(v) for v in origin]
        args = ", ".join(self.operand(v) for v in (x, y, z))
        return self.let(
            f"GRID_TRILINEAR(P + {off}, {nx}, {ny}, {nz}, {o[0]}, {o[1]}, {o[2]}, {self.literal(h)}, {args})"
        )

    def blobs(self, centers, radii, threshold, x, y, z):
        """Wyvill blobs: one loop over all of them, or (from BLOB_CELLS_MIN blobs) over the list
        of the point's cell (`BlobCells`).  Lanes of a packet in one cell share its list (the common
        case in a 4 x 4 tile); a packet over several cells takes each distinct cell in turn with the
        other lanes masked, so every lane computes what the scalar code does."""
        rcap = float(radii.max())
        i = self._fresh()
        s, lip, dn, far, cf = f"bs{i}", f"bl{i}", f"bn{i}", f"bf{i}", f"bc{i}"
        L = self.literal
        a, b, c = (L(v) for v in WYVILL)
        xo, yo, zo = (self.operand(v) for v in (x, y, z))
        T = self.lane
        # One radius (every bundled blob set): the near and the far blobs' distances are both
        # sqrt(r2) - R, so the least of them is the square root of the least r2 of all (sqrt and
        # the subtraction are monotonic): one sqrt after the loop in place of one a near blob.
        one_radius = bool(np.all(radii == rcap))

        # one blob's terms: q its table row, `mask` the lanes it counts for ("": all).  The far
        # test is written per case: ~ is a lane not on -1/0 masks but not on a scalar's 1/0, while
        # mask & ~nr is right for both (mask is 1 or -1 where set)
        def terms(mask):
            m = f"{mask} & " if mask else ""
            if one_radius:
                least = (
                    f"        {far} = SEL({mask}, fmin({far}, r2), {far});"
                    if mask
                    else f"        {far} = fmin({far}, r2);"
                )
            else:
                least = (
                    f"        {far} = SEL({m}~nr, fmin({far}, r2), {far});"
                    if mask
                    else f"        {far} = SEL(nr, {far}, fmin({far}, r2));"
                )
            return [
                f"        const {T} dx = {xo} - q[0], dy = {yo} - q[1], dz = {zo} - q[2];",
                f"        const {T} r2 = dx * dx + dy * dy + dz * dz;",
                f"        const TI nr = {m}(r2 < q[4]);  // near: inside the support grown by rcap",
                least,
                "        if (ANY(nr)) {",
                f"            const {T} u2 = r2 * q[6];",
                f"            {s} += SEL(nr & (u2 < 1), 1 + u2 * ({a} + u2 * ({b} + u2 * {c})), 0);",
                f"            {lip} += SEL(nr, q[5], 0);",
                *(
                    []
                    if one_radius
                    else [f"            {dn} = SEL(nr, fmin({dn}, sqrt(r2) - q[3]), {dn});"]
                ),
                "        }",
            ]

        self.lines.append(
            f"{T} {s} = 0, {lip} = 0, {'' if one_radius else f'{dn} = INFINITY, '}{far} = INFINITY, {cf} = INFINITY;"
        )
        self.lines += self._blob_loop(centers, radii, cf, xo, yo, zo, terms, i)
        nearest = (
            f"sqrt({far}) - {L(rcap)}" if one_radius else f"fmin({dn}, sqrt({far}) - {L(rcap)})"
        )
        dn2 = self.let(f"fmin({nearest}, {cf})")
        f = self.let(f"{L(threshold)} - {s}")
        local = self.let(
            f"fmin({L(rcap)}, fabs({f}) / fmax({lip}, {L(tolerances.TINY_LIPSCHITZ)}))"
        )
        d = self.let(f"SEL({f} > 0, fmax({dn2}, {local}), -{local})")
        return f, d

    def blob_fgrad(self, centers, radii, threshold, x, y, z):
        """(f, (df/dx, df/dy, df/dz)) of `blobs` in one pass over the same blobs (the point's
        cell list holds every blob whose support reaches its cell): f = threshold - sum_i C(u_i^2)
        with u_i^2 = |p - c_i|^2 / R_i^2, so grad f = -2 sum_i C'(u_i^2) (p - c_i) / R_i^2, with
        C'(u^2) = a + u^2 (2b + 3c u^2).  f adds the same terms in the same order as `blobs`."""
        i = self._fresh()
        s, gx, gy, gz, cf = f"gs{i}", f"gx{i}", f"gy{i}", f"gz{i}", f"gc{i}"
        L = self.literal
        a, b, c = WYVILL
        xo, yo, zo = (self.operand(v) for v in (x, y, z))
        T = self.lane

        def terms(mask):
            m = f"{mask} & " if mask else ""
            return [
                f"        const {T} dx = {xo} - q[0], dy = {yo} - q[1], dz = {zo} - q[2];",
                f"        const {T} u2 = (dx * dx + dy * dy + dz * dz) * q[6];",
                f"        const TI on = {m}(u2 < 1);",
                "        if (ANY(on)) {",
                f"            {s} += SEL(on, 1 + u2 * ({L(a)} + u2 * ({L(b)} + u2 * {L(c)})), 0);",
                f"            const {T} k = SEL(on, ({L(a)} + u2 * ({L(2 * b)} + u2 * {L(3 * c)})) * q[6], 0);",
                f"            {gx} += k * dx; {gy} += k * dy; {gz} += k * dz;",
                "        }",
            ]

        self.lines.append(f"{T} {s} = 0, {gx} = 0, {gy} = 0, {gz} = 0, {cf} = INFINITY;")
        self.lines += self._blob_loop(centers, radii, cf, xo, yo, zo, terms, i, cull=True)
        f = self.let(f"{L(threshold)} - {s}")
        return f, tuple(self.let(f"-2 * {g}") for g in (gx, gy, gz))

    def blob_segment(self, centers, radii, x, y, z, vx, vy, vz, s, ball):
        """The segment bound of a blob set (`sdfbench.scene.blobs.segment_lipschitz`, the same
        formulas): a loop over the blobs, or over the point's cell list (the tracer keeps s within
        `Node.segment_reach`, so the list holds every blob the segment can reach).  `ball` is a
        scalar of the kernel (uniform over lanes), so its branch is a plain ``if``."""
        i = self._fresh()
        lam, cf, vv, reach = f"bg{i}", f"bc{i}", f"bv{i}", f"br{i}"
        L = self.literal
        a2, b4, c6 = (
            L(k * v) for k, v in zip((2, 4, 6), WYVILL)
        )  # C'(u) = u (2a + u^2 (4b + 6c u^2))
        xo, yo, zo, vxo, vyo, vzo, so, bo = (
            self.operand(v) for v in (x, y, z, vx, vy, vz, s, ball)
        )
        T = self.lane
        peak, top = L(WYVILL_PEAK), L(WYVILL_SLOPE)

        def terms(mask):
            m = f"{mask} & " if mask else ""
            return [
                f"        const {T} wx = {xo} - q[0], wy = {yo} - q[1], wz = {zo} - q[2];",
                f"        const {T} r2 = wx * wx + wy * wy + wz * wz, rr = q[3] + {reach};",
                f"        if (ANY({m}(r2 < rr * rr))) {{  // the blob's support can meet the segment",
                f"            const {T} r0 = sqrt(r2);",
                f"            {T} lo, hi;",
                f"            if ({bo}) {{ lo = fmax(r0 - {reach}, {L(0.0)}); hi = r0 + {reach}; }}",
                "            else {",
                f"                const {T} wv = wx * {vxo} + wy * {vyo} + wz * {vzo};",
                f"                const {T} u = clamp(-wv / {vv}, {L(0.0)}, {so});",
                f"                lo = sqrt(fmax(r2 + u * (2 * wv + u * {vv}), {L(0.0)}));",
                f"                hi = fmax(r0, sqrt(fmax(r2 + {so} * (2 * wv + {so} * {vv}), {L(0.0)})));",
                "            }",
                f"            const {T} umin = lo * q[7], umax = hi * q[7];",
                f"            const {T} ue = SEL(umax < {peak}, fmin(umax, {L(1.0)}), umin), ue2 = ue * ue;",
                f"            const {T} sl = SEL((umin <= {peak}) & ({peak} <= umax), {top}, fabs(ue * ({a2} + ue2 * ({b4} + ue2 * {c6}))));",
                f"            {lam} += SEL({m}(umin < 1), sl * q[7], 0);",
                "        }",
            ]

        self.lines.append(f"{T} {lam} = 0, {cf} = INFINITY;")
        self.lines.append(
            f"const {T} {vv} = fmax({vxo} * {vxo} + {vyo} * {vyo} + {vzo} * {vzo}, {L(1e-30)}), "
            f"{reach} = {so} * sqrt({vv});"
        )
        self.lines += self._blob_loop(centers, radii, cf, xo, yo, zo, terms, i)
        return self.let(f"{lam} * sqrt({vv})")
