"""Wyvill soft objects (blobs): the kernel C, the local Lipschitz bound (Hart 1996), the cell lists
that let large blob sets be evaluated through a point's cell only, and the float64 evaluator.

The OpenCL form of the same computation is written by `sdfbench.codegen.writer.CLWriter.blobs`
from the same tables (`blob_table`, `blob_cells`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .. import tolerances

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
WYVILL_SLOPE = float(
    wyvill_slope(WYVILL_PEAK)
)  # max |C'| on [0, 1]: L of C(|p - c| / R) times R, about 1.5836


def blob_table(centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(n, 8) float64 per blob: cx, cy, cz, R, (R + rcap)^2, slope / R, 1 / R^2, 1 / R.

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
    tab[:, 7] = 1.0 / radii  # the segment bound's u = r / R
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
    offset, count : (cells,) int into `index` (blob numbers, C order of cells); far : (cells,) float64.
    Memory is the lists' (no cells x blobs matrix is kept: `listed` recomputes membership).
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

    def locate(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """p (N, 3) float64 -> cell number (N,) int (-1 outside the box) and the far term (N,)."""
        outside = ((p < self.lo) | (p > self.hi)).any(-1)
        ijk = self._ijk(p)
        cell = np.where(outside, -1, (ijk[:, 0] * self.n[1] + ijk[:, 1]) * self.n[2] + ijk[:, 2])
        box = np.sqrt((np.maximum(np.maximum(self.lo - p, p - self.hi), 0.0) ** 2).sum(-1))
        return cell, np.where(outside, box + self.rcap, self.far[np.maximum(cell, 0)])

    def _ijk(self, p):
        return np.clip(
            np.floor((p - self.lo) * (1.0 / self.size)).astype(np.int64), 0, np.array(self.n) - 1
        )

    @functools.cached_property
    def padded(self) -> np.ndarray:
        """(cells + 1, longest list) int32: each cell's blob numbers, padded with -1; the last row
        (cell -1, outside the box) is empty.  Lets numpy gather a point's list without a loop."""
        k = max(int(self.count.max()), 1)
        out = np.full((len(self.count) + 1, k), -1, np.int32)
        rows = np.repeat(np.arange(len(self.count)), self.count)
        cols = np.arange(len(self.index)) - np.repeat(self.offset, self.count)
        out[rows, cols] = self.index
        return out

    def listed(
        self, p: np.ndarray, cell: np.ndarray, centers: np.ndarray, grown2: np.ndarray
    ) -> np.ndarray:
        """(N, blobs) bool: whether each blob is in the list of each point's cell (False outside
        the box): the same box-distance test that built the lists, recomputed for these points."""
        c0 = self.lo + self.size * self._ijk(p)  # (N, 3) the cells' low corners
        gap = np.maximum(
            np.maximum(
                c0[:, None, :] - centers[None], centers[None] - (c0[:, None, :] + self.size)
            ),
            0.0,
        )
        return ((gap**2).sum(-1) < grown2[None]) & (cell[:, None] >= 0)


BLOB_CELLS_MAX = 32  # cells per axis at most (memory of the lists)
BLOB_FAR_NONE = 1e30  # a cell that lists every blob has no unlisted blob to be near
BLOB_CHUNK_ENTRIES = (
    1 << 24
)  # cells x blobs computed at once when building the lists (128 MB float64)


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
    n_cells = int(np.prod(n))
    edges = [lo[axis] + size * np.arange(n[axis]) for axis in range(3)]
    unlisted = np.full(n_cells, np.inf)
    cells_of, blobs_of = [], []
    step = max(1, BLOB_CHUNK_ENTRIES // n_cells)
    for s in range(0, n_blobs, step):  # blobs in chunks: memory cells x chunk, whatever the count
        c = centers[s : s + step]
        d2 = 0.0  # squared distance from each cell box to each centre, separable per axis
        for axis in range(3):
            e0 = edges[axis]
            gap = np.maximum(
                np.maximum(e0[:, None] - c[None, :, axis], c[None, :, axis] - (e0[:, None] + size)),
                0.0,
            )
            shape = [1, 1, 1, len(c)]
            shape[axis] = n[axis]
            d2 = d2 + (gap**2).reshape(shape)
        d2 = np.broadcast_to(d2, n + (len(c),)).reshape(n_cells, len(c))
        member = d2 < grown[None, s : s + step] ** 2
        ci, bi = np.nonzero(member)
        cells_of.append(ci)
        blobs_of.append(bi + s)
        unlisted = np.minimum(unlisted, np.where(member, np.inf, d2).min(1))
    ci, bi = np.concatenate(cells_of), np.concatenate(blobs_of)
    order = np.lexsort((bi, ci))  # by cell, then blob number: the lists in C order of cells
    index = bi[order]
    count = np.bincount(ci, minlength=n_cells)
    offset = np.concatenate([[0], np.cumsum(count)[:-1]])
    # rounded down a little so that the float32 copy in the kernels' parameters stays a lower bound
    far = np.where(np.isfinite(unlisted), (np.sqrt(unlisted) - rcap) * (1 - 1e-6), BLOB_FAR_NONE)
    return BlobCells(lo, lo + size * np.array(n), size, rcap, n, offset, count, far, index)


BLOB_CELLS_MIN = 100  # blobs from which the kernels go through cell lists (README, Blobs)


def blob_cells(centers: np.ndarray, radii: np.ndarray) -> BlobCells | None:
    """The cell lists of a blob set, or None below BLOB_CELLS_MIN blobs, where one loop over all of
    them is faster (cached: the numpy evaluator asks on every call)."""
    if len(centers) < BLOB_CELLS_MIN:
        return None
    key = np.ascontiguousarray(np.column_stack([centers, radii]), np.float64)
    return _blob_cells(key.tobytes(), len(centers))


def peak_slope(umin, umax):
    """max |C'(u)| over [umin, umax] (arrays): |C'| rises to its peak at WYVILL_PEAK, then falls
    to 0 at u = 1, so the maximum is the peak's if it lies in the range, else the nearer end's."""
    top = np.where(
        umax < WYVILL_PEAK, wyvill_slope(np.minimum(umax, 1.0)), wyvill_slope(np.minimum(umin, 1.0))
    )
    return np.where(
        umin >= 1.0, 0.0, np.where((umin <= WYVILL_PEAK) & (WYVILL_PEAK <= umax), WYVILL_SLOPE, top)
    )


def segment_lipschitz(centers, radii, x, y, z, vx, vy, vz, s, ball):
    """The segment tracing bound of a blob set (Galin et al. 2020): lambda >= |d f / du| on the
    segment p + u v, u in [0, s].

    Per blob, |d C(|q - c| / R) / du| <= |C'(r / R)| / R |v|, with r over the distances from c that
    the segment spans: [distance from c to the segment, the farther end's].  With `ball`, r spans
    [r0 - s |v|, r0 + s |v|] instead: the ball of radius s |v| about p, which holds the segment.
    A blob whose support the segment (or ball) does not reach adds exactly 0, so where the set has
    cell lists and s |v| <= rcap, the sum runs over p's cell list (every blob within R + rcap of
    p); elsewhere over every blob (float64, the truth the kernels' cell-list sums are tested against).

    x, y, z, vx, vy, vz, s : arrays of one shape (or numbers), float64; ball : bool.
    Returns lambda, float64 of their broadcast shape.
    """
    shape = np.broadcast(x, y, z, vx, vy, vz, s).shape
    flat = [
        np.broadcast_to(np.asarray(a, float), shape).reshape(-1, 1)
        for a in (x, y, z, vx, vy, vz, s)
    ]
    pts = np.hstack(flat[:3])
    vv = flat[3] ** 2 + flat[4] ** 2 + flat[5] ** 2  # (n, 1)
    lam = np.zeros(pts.shape[0])
    cells = blob_cells(centers, radii)
    short = (
        np.zeros(len(lam), bool)
        if cells is None
        else (flat[6][:, 0] * np.sqrt(vv[:, 0]) <= cells.rcap)
    )
    if short.any():  # through each point's cell list: (n, longest list) terms instead of (n, blobs)
        rows = np.flatnonzero(short)
        cell, _ = cells.locate(pts[rows])
        pad = cells.padded
        chunk = max(1, 4_000_000 // pad.shape[1])
        for a in range(0, len(rows), chunk):
            r = rows[a : a + chunk]
            ids = pad[
                cell[a : a + chunk]
            ]  # cell -1 (outside the box: no support within rcap) reads the empty row
            k = np.maximum(ids, 0)
            term = _segment_terms(
                centers[k], radii[k], pts[r], [f[r] for f in flat[3:6]], flat[6][r], vv[r], ball
            )
            lam[r] = np.where(ids >= 0, term, 0.0).sum(-1)
    rows = np.flatnonzero(~short)
    chunk = max(1, 4_000_000 // max(1, len(centers)))
    for a in range(0, len(rows), chunk):
        r = rows[a : a + chunk]
        lam[r] = _segment_terms(
            centers[None], radii[None], pts[r], [f[r] for f in flat[3:6]], flat[6][r], vv[r], ball
        ).sum(-1)
    return (lam * np.sqrt(vv[:, 0])).reshape(shape)


def _segment_terms(c, radii, p, v, sl, vv, ball):
    """(n, k) max |C'(r / R)| / R per blob over the distances r the segment (or ball) spans:
    c (n or 1, k, 3) centres, radii (n or 1, k), p (n, 3), v three (n, 1), sl and vv (n, 1)."""
    wx, wy, wz = p[:, 0:1] - c[..., 0], p[:, 1:2] - c[..., 1], p[:, 2:3] - c[..., 2]  # (n, k)
    r0 = np.sqrt(wx * wx + wy * wy + wz * wz)
    if ball:
        reach = sl * np.sqrt(vv)
        rmin, rmax = np.maximum(r0 - reach, 0.0), r0 + reach
    else:
        wv = wx * v[0] + wy * v[1] + wz * v[2]
        u = np.clip(-wv / np.where(vv > 0, vv, 1.0), 0.0, sl)  # the segment's closest point to c
        rmin = np.sqrt(np.maximum(r0 * r0 + u * (2 * wv + u * vv), 0.0))
        rmax = np.maximum(r0, np.sqrt(np.maximum(r0 * r0 + sl * (2 * wv + sl * vv), 0.0)))
    return peak_slope(rmin / radii, rmax / radii) / radii


def _blob_bound(f, lip, dnear, rcap):
    local = np.minimum(rcap, np.abs(f) / np.maximum(lip, tolerances.TINY_LIPSCHITZ))
    return np.where(f > 0, np.maximum(dnear, local), -local)


def evaluate(centers, radii, threshold, x, y, z):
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
        grown2 = (radii + rcap) ** 2
    a, b, c = WYVILL
    if (
        cells is not None
    ):  # through each point's cell list only: the same terms, a fraction of the work
        pad = cells.padded
        chunk = max(1, 4_000_000 // pad.shape[1])
        for s in range(0, p.shape[0], chunk):
            q = p[s : s + chunk]
            ids = pad[cell[s : s + chunk]]  # cell -1 reads the empty last row
            valid = ids >= 0
            t = tab[np.maximum(ids, 0)]  # (n, k, 8)
            r2 = ((q[:, None, :] - t[..., :3]) ** 2).sum(-1)
            near = valid & (r2 < t[..., 4])
            r = np.sqrt(np.where(near, r2, 0.0))
            u2 = r2 * t[..., 6]
            cval = np.where(near & (u2 < 1.0), 1.0 + u2 * (a + u2 * (b + u2 * c)), 0.0)
            f[s : s + chunk] -= cval.sum(-1)
            lip[s : s + chunk] = np.where(near, t[..., 5], 0.0).sum(-1)
            dnear[s : s + chunk] = np.where(near, r - t[..., 3], np.inf).min(-1)
            far2[s : s + chunk] = np.where(valid & ~near, r2, np.inf).min(-1)
        dnear = np.minimum(np.minimum(dnear, np.sqrt(far2) - rcap), cell_far)
        d = _blob_bound(f, lip, dnear, rcap)
        shape = np.broadcast(x, y, z).shape
        return f.reshape(shape), d.reshape(shape)
    chunk = max(1, 4_000_000 // max(1, len(centers)))
    for s in range(0, p.shape[0], chunk):
        q = p[s : s + chunk]
        listed = True if cells is None else cells.listed(q, cell[s : s + chunk], tab[:, :3], grown2)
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
