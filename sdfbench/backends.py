"""The two backends that every node's math is written against.

A node writes its function once, in terms of a small math namespace `m` (``m.sqrt``, ``m.min``,
``m.max``, ``m.abs``, ``m.clamp``, ``m.sin``) and of the coordinates ``x, y, z``.  With
`NumpyMath` the coordinates are float64 arrays and the result is the numpy evaluator; with
`CLWriter` they are symbols and the result is OpenCL C source.  One definition, two backends, so
the evaluator the tests trust and the kernel the tracers run cannot drift apart in their formulas
(the tests still compare them numerically, float32 against float64).

The OpenCL side is written in one lane type (``T`` in the source): ``real`` for the scalar
kernels, or a vector type such as ``float8`` for a packet of rays per work-item.  The emitted code
therefore avoids ``if`` on values: comparisons go through the ``SEL`` macro and loops through the
backend, so the same tree can be emitted for either form.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from . import tolerances

# Wyvill soft-object kernel C(r) = 1 - 4/9 r^6 + 17/9 r^4 - 22/9 r^2 for r < 1, else 0.
WYVILL = (-22.0 / 9.0, 17.0 / 9.0, -4.0 / 9.0)


def wyvill_slope(u):
    """|C'(u)| = |2 a u + 4 b u^3 + 6 c u^5| (numbers or arrays)."""
    a, b, c = WYVILL
    return abs(2 * a * u + 4 * b * u**3 + 6 * c * u**5)


def _wyvill_peak() -> float:
    """The u in [0, 1] where |C'(u)| is largest: a root of C''(u) = 2a + 12 b u^2 + 30 c u^4."""
    a, b, c = WYVILL
    roots = np.roots([30 * c, 12 * b, 2 * a])
    return float(min(math.sqrt(x.real) for x in roots if abs(x.imag) < 1e-12 and 0 <= x.real <= 1))


WYVILL_PEAK = _wyvill_peak()  # about 0.5035
WYVILL_SLOPE = float(wyvill_slope(WYVILL_PEAK))  # max |C'| on [0, 1]: L of C(|p - c| / R) times R, about 1.5836


class NumpyMath:
    """float64 numpy backend: coordinates are arrays of one shape."""

    sqrt = staticmethod(np.sqrt)
    abs = staticmethod(np.abs)
    sin = staticmethod(np.sin)
    clamp = staticmethod(np.clip)

    @staticmethod
    def min(*args):
        out = args[0]
        for a in args[1:]:
            out = np.minimum(out, a)
        return out

    @staticmethod
    def max(*args):
        out = args[0]
        for a in args[1:]:
            out = np.maximum(out, a)
        return out

    @staticmethod
    def blobs(centers, radii, threshold, x, y, z):
        """Wyvill soft objects: (f, d) with d the local Lipschitz bound (`blob_table`), its far
        term through the cell lists (`blob_cells`)."""
        p = np.stack(np.broadcast_arrays(x, y, z), axis=-1).reshape(-1, 3)
        tab = blob_table(centers, radii)
        cells = blob_cells(centers, radii)
        rcap = float(radii.max())
        f = np.full(p.shape[0], float(threshold))
        lip = np.zeros(p.shape[0])
        dnear = np.full(p.shape[0], np.inf)
        far2 = np.full(p.shape[0], np.inf)
        if cells is None:  # every blob listed everywhere: the far term over all of them
            cell, cell_far = np.zeros(p.shape[0], int), np.full(p.shape[0], np.inf)
        else:
            cell, cell_far = cells.locate(p)
        a, b, c = WYVILL
        chunk = max(1, 4_000_000 // max(1, len(centers)))
        for s in range(0, p.shape[0], chunk):
            q = p[s : s + chunk]
            listed = (True if cells is None else
                      np.where(cell[s : s + chunk, None] >= 0, cells.member[np.maximum(cell[s : s + chunk], 0)], False))
            r2 = ((q[:, None, :] - tab[None, :, :3]) ** 2).sum(-1)  # (n, blobs)
            near = r2 < tab[:, 4]  # every near blob is listed (its grown support meets the cell)
            r = np.sqrt(np.where(near, r2, 0.0))
            u2 = r2 * tab[:, 6]
            cval = np.where(near & (u2 < 1.0), 1.0 + u2 * (a + u2 * (b + u2 * c)), 0.0)
            f[s : s + chunk] -= cval.sum(-1)
            lip[s : s + chunk] = np.where(near, tab[:, 5], 0.0).sum(-1)
            dnear[s : s + chunk] = np.where(near, r - tab[:, 3], np.inf).min(-1)
            far2[s : s + chunk] = np.where(listed & ~near, r2, np.inf).min(-1)
        dnear = np.minimum(np.minimum(dnear, np.sqrt(far2) - rcap), cell_far)
        d = _blob_bound(f, lip, dnear, rcap)
        shape = np.broadcast(x, y, z).shape
        return f.reshape(shape), d.reshape(shape)


def _numpy_grid_lookup(vals, origin, h, x, y, z):
    """Trilinear interpolation of vals (nx, ny, nz) at world points (clamped to the grid)."""
    from scipy.ndimage import map_coordinates
    shape = np.broadcast(x, y, z).shape
    u = [((np.broadcast_to(c, shape) - o) / h).ravel() for c, o in zip((x, y, z), origin)]
    u = [np.clip(c, 0, n - 1) for c, n in zip(u, vals.shape)]
    return map_coordinates(vals, u, order=1, mode="nearest").reshape(shape)


NumpyMath.grid_lookup = staticmethod(_numpy_grid_lookup)


def blob_table(centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(n, 8) float64 per blob: cx, cy, cz, R, (R + rcap)^2, slope / R, 1 / R^2, 0.

    The local bound at p (Hart 1996): a blob is *near* when |p - c| < R + rcap (rcap = the
    largest radius, the largest step the local bound takes).  Only near blobs can affect f within
    the step ball, so L = sum of slope / R over near blobs and the step is min(rcap, |f| / L); outside
    every support the step may also be the distance to the nearest support sphere, which for far
    blobs is bounded below by sqrt(min r^2) - rcap without a square root per blob.
    """
    rcap = float(radii.max())
    n = len(centers)
    tab = np.zeros((n, 8))
    tab[:, :3] = centers
    tab[:, 3] = radii
    tab[:, 4] = (radii + rcap) ** 2
    tab[:, 5] = WYVILL_SLOPE / radii
    tab[:, 6] = 1.0 / radii**2
    return tab


@dataclass(frozen=True)
class BlobCells:
    """Cell lists of a blob set: a uniform grid over the box `lo`..`hi` that holds every blob's
    support grown by rcap, and for each cell the blobs whose grown support meets it.

    A point's near blobs (|p - c| < R + rcap: all that f and the local bound need) are all in its
    cell's list, so evaluating the list gives exactly f, L and the near distance of evaluating all
    blobs.  The far term (a lower bound on the distance to the support of every other blob) becomes:
    sqrt(min r^2 over the list's far blobs) - rcap, and for the blobs not listed the cell's
    precomputed `far` = (distance from the cell to the nearest unlisted centre) - rcap; outside the
    box, where no blob reaches, the distance to the box + rcap.

    lo, hi : (3,) float64; size : cell edge; rcap : the largest radius; n : (3,) cells per axis;
    offset, count : (cells,) int into `index` (blob numbers, C order of cells); far : (cells,) float64;
    member : (cells, blobs) bool.
    """

    lo: np.ndarray
    hi: np.ndarray
    size: float
    rcap: float
    n: tuple
    offset: np.ndarray
    count: np.ndarray
    far: np.ndarray
    index: np.ndarray
    member: np.ndarray

    def locate(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """p (N, 3) float64 -> cell number (N,) int (-1 outside the box) and the far term (N,)."""
        outside = ((p < self.lo) | (p > self.hi)).any(-1)
        ijk = np.clip(np.floor((p - self.lo) * (1.0 / self.size)).astype(np.int64), 0, np.array(self.n) - 1)
        cell = np.where(outside, -1, (ijk[:, 0] * self.n[1] + ijk[:, 1]) * self.n[2] + ijk[:, 2])
        box = np.sqrt((np.maximum(np.maximum(self.lo - p, p - self.hi), 0.0) ** 2).sum(-1))
        return cell, np.where(outside, box + self.rcap, self.far[np.maximum(cell, 0)])


BLOB_CELLS_MAX = 32  # cells per axis at most (memory of the lists and of the membership test)
BLOB_FAR_NONE = 1e30  # a cell that lists every blob has no unlisted blob to be near


@functools.lru_cache(maxsize=16)
def _blob_cells(key: bytes, n_blobs: int) -> BlobCells:
    arr = np.frombuffer(key, np.float64).reshape(n_blobs, 4)
    centers, radii = arr[:, :3], arr[:, 3]
    rcap = float(radii.max())
    grown = radii + rcap
    lo, hi = (centers - grown[:, None]).min(0), (centers + grown[:, None]).max(0)
    # cell edge rcap (a grown support spans at most 5 cells per axis), fewer cells if the box is large
    size = max(rcap, float((hi - lo).max()) / BLOB_CELLS_MAX)
    n = tuple(int(v) for v in np.maximum(np.ceil((hi - lo) / size), 1).astype(int))
    # squared distance from each cell box to each centre, separable per axis: (nx, ny, nz, blobs)
    d2 = 0.0
    for axis in range(3):
        e0 = lo[axis] + size * np.arange(n[axis])
        gap = np.maximum(np.maximum(e0[:, None] - centers[None, :, axis], centers[None, :, axis] - (e0[:, None] + size)), 0.0)
        shape = [1, 1, 1, len(centers)]
        shape[axis] = n[axis]
        d2 = d2 + (gap**2).reshape(shape)
    d2 = np.broadcast_to(d2, n + (len(centers),)).reshape(-1, len(centers))
    member = d2 < grown[None, :] ** 2
    count = member.sum(1)
    offset = np.concatenate([[0], np.cumsum(count)[:-1]])
    index = np.nonzero(member)[1]
    unlisted = np.where(member, np.inf, d2).min(1)
    # rounded down a little so that the float32 copy in the kernels' parameters stays a lower bound
    far = np.where(np.isfinite(unlisted), (np.sqrt(unlisted) - rcap) * (1 - 1e-6), BLOB_FAR_NONE)
    return BlobCells(lo, lo + size * np.array(n), size, rcap, n, offset, count, far, index, member)


BLOB_CELLS_MIN = 100  # blobs from which the kernels go through cell lists (README, Blobs)


def blob_cells(centers: np.ndarray, radii: np.ndarray) -> BlobCells | None:
    """The cell lists of a blob set, or None below BLOB_CELLS_MIN blobs, where one loop over all of
    them is faster (cached: the numpy evaluator asks on every call)."""
    if len(centers) < BLOB_CELLS_MIN:
        return None
    key = np.ascontiguousarray(np.column_stack([centers, radii]), np.float64)
    return _blob_cells(key.tobytes(), len(centers))


def _blob_bound(f, lip, dnear, rcap):
    local = np.minimum(rcap, np.abs(f) / np.maximum(lip, tolerances.TINY_LIPSCHITZ))
    return np.where(f > 0, np.maximum(dnear, local), -local)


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


class CLWriter:
    """OpenCL C backend: records one statement per operation into `lines`.

    Parameters
    ----------
    double : bool
        Literals without the ``f`` suffix (the program is built with ``-D SDF_DOUBLE``).
    lane : str
        The lane type name used for every temporary (``T``).
    """

    def __init__(self, *, double: bool = False, lane: str = "T"):
        self.double = double
        self.lane = lane
        self.lines: list[str] = []
        self.params: list[float] = []  # the parameter buffer (large node data: blobs)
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

    def operand(self, v) -> str:
        return v.code if isinstance(v, Sym) else self.literal(v)

    def let(self, expr: str) -> Sym:
        name = f"t{self._n}"
        self._n += 1
        self.lines.append(f"const {self.lane} {name} = {expr};")
        return Sym(name, self)

    def var(self, name: str) -> Sym:
        return Sym(name, self)

    def call(self, fn, *args) -> Sym:
        return self.let(f"{fn}({', '.join(self.operand(a) for a in args)})")

    # -- the math namespace ----------------------------------------------------------------
    def sqrt(self, a):
        return self.call("sqrt", a)

    def abs(self, a):
        return self.call("fabs", a)

    def sin(self, a):
        return self.call("sin", a)

    def clamp(self, a, lo, hi):
        return self.call("clamp", a, lo, hi)

    def min(self, *args):
        out = args[0]
        for a in args[1:]:
            out = self.call("fmin", out, a)
        return out

    def max(self, *args):
        out = args[0]
        for a in args[1:]:
            out = self.call("fmax", out, a)
        return out

    def _blob_cell_loop(self, cells, tab, cf, xo, yo, zo, L, terms, i):
        """Statements: the point's cell (-1 outside the box), then each distinct cell's list."""
        coff = len(self.params)
        self.params.extend(np.column_stack([cells.offset, cells.count, cells.far]).ravel().tolist())
        ioff = len(self.params)  # each cell's blobs' rows of the table, copied in list order: no indirection
        self.params.extend(tab[cells.index].ravel().tolist() or [0.0])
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
            *(f"    const TI c{k} = TO_TI(floor(fmin(fmax(({v} - {l}) * {inv}, {L(0.0)}), {L(nk - 1)})));"
              for k, (v, l, nk) in enumerate(zip((xo, yo, zo), lo, cells.n))),
            f"    {cell} = outside ? (TI)(-1) : (c0 * {n1} + c1) * {n2} + c2;",
            *(f"    const {T} sq{i}_{k} = fmax(fmax({l} - {v}, {v} - {h}), {L(0.0)});"
              for k, (v, l, h) in enumerate(zip((xo, yo, zo), lo, hi))),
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
        off = len(self.params)
        self.params.extend(np.asarray(vals, float).ravel().tolist())
        nx, ny, nz = vals.shape
        o = [self.literal(v) for v in origin]
        args = ", ".join(self.operand(v) for v in (x, y, z))
        return self.let(f"GRID_TRILINEAR(P + {off}, {nx}, {ny}, {nz}, {o[0]}, {o[1]}, {o[2]}, {self.literal(h)}, {args})")

    def blobs(self, centers, radii, threshold, x, y, z):
        """Wyvill blobs: one loop over all of them, or (from BLOB_CELLS_MIN blobs) over the list
        of the point's cell (`BlobCells`).  Lanes of a packet in one cell share its list (the common
        case in a 4 x 4 tile); a packet over several cells takes each distinct cell in turn with the
        other lanes masked, so every lane computes what the scalar code does."""
        tab = blob_table(centers, radii)
        cells = blob_cells(centers, radii)
        rcap = float(radii.max())
        i = self._n
        self._n += 1
        s, lip, dn, far, cf = f"bs{i}", f"bl{i}", f"bn{i}", f"bf{i}", f"bc{i}"
        L = self.literal
        a, b, c = (L(v) for v in WYVILL)
        xo, yo, zo = (self.operand(v) for v in (x, y, z))
        T = self.lane
        # one blob's terms: q its table row, `mask` the lanes it counts for ("": all).  The far
        # test is written per case: ~ is a lane not on -1/0 masks but not on a scalar's 1/0, while
        # mask & ~nr is right for both (mask is 1 or -1 where set)
        def terms(mask):
            m = f"{mask} & " if mask else ""
            return [
                f"        const {T} dx = {xo} - q[0], dy = {yo} - q[1], dz = {zo} - q[2];",
                f"        const {T} r2 = dx * dx + dy * dy + dz * dz;",
                f"        const TI nr = {m}(r2 < q[4]);  // near: inside the support grown by rcap",
                f"        {far} = SEL({m}~nr, fmin({far}, r2), {far});" if mask else
                f"        {far} = SEL(nr, {far}, fmin({far}, r2));",
                "        if (ANY(nr)) {",
                f"            const {T} u2 = r2 * q[6];",
                f"            {s} += SEL(nr & (u2 < 1), 1 + u2 * ({a} + u2 * ({b} + u2 * {c})), 0);",
                f"            {lip} += SEL(nr, q[5], 0);",
                f"            {dn} = SEL(nr, fmin({dn}, sqrt(r2) - q[3]), {dn});",
                "        }",
            ]
        self.lines.append(f"{T} {s} = 0, {lip} = 0, {dn} = INFINITY, {far} = INFINITY, {cf} = INFINITY;")
        if cells is None:
            off = len(self.params)
            self.params.extend(tab.ravel().tolist())
            self.lines += [f"for (int k = 0; k < {len(centers)}; ++k) {{",
                           f"    __global const real* q = P + {off} + 8 * k;", *terms(""), "}"]
        else:
            self.lines += self._blob_cell_loop(cells, tab, cf, xo, yo, zo, L, terms("in"), i)
        dn2 = self.let(f"fmin(fmin({dn}, sqrt({far}) - {L(rcap)}), {cf})")
        f = self.let(f"{L(threshold)} - {s}")
        local = self.let(f"fmin({L(rcap)}, fabs({f}) / fmax({lip}, {L(tolerances.TINY_LIPSCHITZ)}))")
        d = self.let(f"SEL({f} > 0, fmax({dn2}, {local}), -{local})")
        return f, d
