"""Certified depth: the true first root of f on each ray, found in float64 from the mesh hit, with
a bound (docs/design.md, Truth classes).

Per ray, vectorised over all rays with numpy and the scene's float64 evaluator (never the OpenCL
code), in three stages:

1. **No earlier root.** A march on the scene's safe bound d (Lipschitz: no root within |d| of a
   point) from the ray's entry into the bounds to the start ``a`` of a bracket around the mesh hit:
   the balls it steps by cover [entry, a], so f has no root there.  A march that runs out of budget
   (grazing rays crawl) certifies nothing.  Rays the mesh missed are marched to their exit.
   Where the scene has a segment bound (blobs: lambda >= |df/du| on the segment ahead), each
   point covers min(s, f / lambda) ahead when that is longer than its ball (`march`'s `seg`):
   fewer evaluations, the same depths (`python benchmarks/certify_cost.py blobs` counts both).
2. **A bracket.** ``[a, b]`` around the mesh hit, as wide as the hit triangle's measured distance
   to the true surface (|f| / |grad f| at its vertices, centre and the hit point) divided by
   |n . d|, grown by `SAFETY`; it is scanned at `SCAN_SAMPLES` points for the first sign change
   (a sliver thinner than the scan's spacing inside the bracket is the one thing not ruled out).
3. **A root.** Illinois regula falsi in float64 on the first sign change, to `ROOT_REL` relative;
   the depth is the final bracket's midpoint.
4. **Nothing before it.** The scan's samples prove a sign change, not that none came earlier (a
   sliver of the solid thinner than their spacing, as where a ray clips a box's edge, hides
   between two samples with f > 0).  So the balls march on from the bracket's start until they
   reach within `GAP_REL` of the root: the first root then lies in [root - GAP_REL, bracket end],
   and the bound is that interval's reach from the depth, rounded up.  Balls that stall short of
   it (the march converges on a sliver or a tangency) certify nothing: class 2.  Only a Lipschitz
   bound is known, so each factor 10 of the gap costs about 2.3 / q ball steps, q = |grad f . d| / L.

A march that converges (d below `CONVERGED_REL` relative) before the bracket is probed just ahead
at geometrically growing distances: a sign change within `GAP_REL` of where it converged is f's
first root (class 1, wherever the mesh put its hit: a feature the mesh lost is still f's);
none is a stall or a sliver (class 2).  Class 3 is left only where a sign change proves a root
before the mesh's hit (or where the mesh has none) but the balls could not rule out an earlier
one.  The cost is counted per ray in evaluations of f (`Certified.evaluations`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..frame import CERTIFIED, DISAGREE, MESH_ONLY, NO_HIT

SAFETY = 4.0  # the bracket is this many times the mesh's measured distance to the surface
MIN_COS = 0.02  # |n . d| floor in the bracket width (about 89 degrees)
WIDTH_FLOOR_REL = 1e-9  # bracket half-width floor, relative to max(1, t)
SCAN_SAMPLES = 16  # samples of the bracket in the search for its first sign change
MARCH_BUDGET = 4096  # ball steps before a march counts as stalled
OMEGA = 1.8  # over-relaxation of the marches (kept only where successive balls overlap)
KAPPA = (
    2.0  # segment marches: the next segment is this many times the last step (Galin et al. 2020)
)
CONVERGED_REL = 1e-10  # a march whose ball radius falls below this (x max(1, t)) has converged
PROBES = 40  # probes ahead of a converged march: CONVERGED_REL * 2^k (x max(1, t)), k < PROBES
ROOT_REL = 1e-12  # Illinois stops at this bracket width (x max(1, t))
GAP_STALL_REL = (
    1e-15  # the gap march's balls below this (x max(1, t)): stuck on a sliver or tangency
)
GAP_REL = 1e-9  # the balls must reach this close (x max(1, t)) to the root's bracket: the
#                        certified bound; closer costs log(1 / GAP_REL) / q more ball steps
#                        (q = |grad f . d| / L), since only a Lipschitz bound is known
ROOT_ITERS = 200
REACH = 9  # a root found within this many bracket widths of the mesh hit is the mesh's
#                        surface (the two scans reach 9 widths); farther, f's first hit is elsewhere


EVAL_NOISE = 64 * np.finfo(float).eps  # float64 f's rounding, relative to max(1, |x|): a few dozen
#                                       roundings of terms the size of the coordinates


def rounding_margin(x: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """(n,) the depth uncertainty that float64 rounding of f leaves at root points x (n, 3):
    the noise of f (`EVAL_NOISE` x max(1, |x|)) over the slope |grad f . d| there; added to a
    bracket's half-width, the bound holds for the root of the exact f, not of its rounded value."""
    with np.errstate(divide="ignore"):
        return EVAL_NOISE * np.maximum(1.0, np.linalg.norm(x, axis=-1)) / np.abs(slope)


@dataclass
class Certified:
    """The certified depth of n rays.

    Attributes
    ----------
    depth : (n,) float64
        f's first root where certified (class 1) or found elsewhere (class 3); +inf for no hit;
        the mesh hit for class 2.
    bound : (n,) float64
        |depth - first root| <= bound for class 1; NaN for classes 2 and 3; 0 for class 0.
    truth : (n,) uint8
        The truth class (`NO_HIT` .. `EXACT`).
    evaluations : (n,) int64
        Evaluations of f (or of f and d together) spent on the ray.
    reasons : dict of str -> int
        Counts of why rays were not certified (``stalled``, ``no_bracket``, ``lost_feature``,
        ``root_elsewhere``; ``unsafe_bound`` for scenes whose bound is wrong on purpose).
    """

    depth: np.ndarray
    bound: np.ndarray
    truth: np.ndarray
    evaluations: np.ndarray
    reasons: dict


def _scale(t):
    return np.maximum(1.0, np.abs(t))


def march(
    fd,
    o,
    d,
    t,
    t_stop,
    budget=MARCH_BUDGET,
    converged=CONVERGED_REL,
    omega=OMEGA,
    seg=None,
    seg_reach=np.inf,
):
    """Sphere trace on the safe bound in float64 from `t` toward `t_stop` (rays (n, 3), t (n,)).

    With `seg` (a callable: points (n, 3), unit directions (n, 3), lengths s (n,) -> lambda (n,),
    a bound on |d f / du| over the segment p + u d, u in [0, s]), each point also covers the
    segment ahead up to min(s, f / lambda) (Galin et al. 2020: f > 0 there since f falls no faster
    than lambda), when that is longer than its ball; the next segment is `KAPPA` times the step,
    and never longer than `seg_reach` (blob cell lists: `Node.segment_reach`).
    Near a root a short segment's lambda is close to the slope |grad f . d| itself, so the gap to
    the root shrinks by about 1 - |grad f . d| / lambda a step where the ball shrinks it by only
    1 - q.  Each lambda counts as an evaluation.

    Over-relaxed (Keinert et al. 2014) and still safe: a step of `omega` times the ball's radius is
    kept only where the next point's ball overlaps the last one's (so their union covers the ray
    between them) and f > 0 there; else the march goes back to the plain step and stays plain.
    Where the bound is loose (q = |grad f . d| / L small: blobs, grazing rays) the balls shrink
    slowly toward a root and nearly every relaxed step holds (about `omega` times fewer steps);
    where it is tight the first overshoot costs one evaluation.

    Returns
    -------
    t : (n,) float64
        Where each march ended: `t_stop` when its balls reached it, else the last point it kept.
    outcome : (n,) int8
        0 reached `t_stop` (no root on [t, t_stop]); 1 converged (the bound fell below
        `converged` x max(1, t)); 2 out of budget (stalled); 3 met f <= 0 (at its start, or by rounding).
    evals : (n,) int64
    """
    n = len(t)
    t = np.array(t, float)  # each ray's next point
    t_ok = t.copy()  # its last kept point: the balls cover [start, t_ok + r_ok]
    r_ok = np.zeros(n)
    relaxed = np.zeros(n, bool)  # the next point is an over-relaxed step from t_ok
    w = np.full(n, float(omega))
    outcome = np.full(n, 2, np.int8)
    evals = np.zeros(n, np.int64)
    seg_len = np.minimum(np.maximum(t_stop - t, 0.0), seg_reach)
    act = np.flatnonzero(t < t_stop)
    outcome[t >= t_stop] = 0
    for _ in range(budget):
        if not act.size:
            break
        ta, stop = t[act], t_stop[act]
        p = o[act] + ta[:, None] * d[act]
        f, ball = fd(p)
        evals[act] += 1
        b = ball  # the point's reach ahead: its ball, or the segment's step where that is longer
        if seg is not None:
            lam = seg(p, d[act], seg_len[act])
            evals[act] += 1
            with np.errstate(divide="ignore", invalid="ignore"):
                ahead = np.where(
                    (lam >= 0) & (f > 0), np.minimum(seg_len[act], f / lam), 0.0
                )  # NaN: none
            b = np.maximum(ball, ahead)
        back = relaxed[act] & ~((f > 0) & (r_ok[act] + ball >= ta - t_ok[act]))  # NaN fails too
        inside = ~back & ~(f > 0)  # NaN counts as inside: it certifies nothing
        conv = ~back & ~inside & (b < converged * _scale(ta))
        keep = ~back & ~inside
        t_ok[act[keep]], r_ok[act[keep]] = ta[keep], b[keep]
        w[act[back]] = 1.0
        plain = t_ok[act] + r_ok[act]
        reached = (keep & ~conv & (ta + b >= stop)) | (back & (plain >= stop))
        nxt = np.where(back, plain, ta + w[act] * b)
        t[act] = np.where(reached, stop, np.where(inside | conv, ta, np.minimum(nxt, stop)))
        relaxed[act] = keep & ~conv & (w[act] > 1)
        if seg is not None:  # the next segment: KAPPA times this step, no farther than the stop
            seg_len[act] = np.minimum(
                np.minimum(KAPPA * np.where(back, r_ok[act], b), np.maximum(stop - t[act], 0.0)),
                seg_reach,
            )
        outcome[act[inside]] = 3
        outcome[act[conv]] = 1
        outcome[act[reached]] = 0
        act = act[~(inside | conv | reached)]
    return t, outcome, evals


def first_sign_change(f, o, d, ts):
    """The first pair of samples ``ts`` (n, k) along each ray with f > 0 then f <= 0.

    Returns (lo, hi, f_lo, f_hi, found): (n,) each; ``found`` False where no sample has f <= 0
    (then lo = hi = the last sample).  k evaluations per ray.
    """
    n, k = ts.shape
    fs = f(o[:, None, :] + ts[..., None] * d[:, None, :])
    neg = ~(fs > 0)
    found = neg.any(1)
    j = np.where(found, np.argmax(neg, 1), k - 1)
    i = np.maximum(j - 1, 0)
    r = np.arange(n)
    return ts[r, i], ts[r, j], fs[r, i], fs[r, j], found


def illinois(f, o, d, lo, hi, flo, fhi):
    """Illinois regula falsi on brackets with f(lo) > 0 >= f(hi), in float64, until the width is
    below `ROOT_REL` relative.  Returns (lo, hi, evals): the final brackets and evaluations per ray."""
    lo, hi, flo, fhi = (np.array(a, float) for a in (lo, hi, flo, fhi))
    side = np.zeros(len(lo), np.int8)
    evals = np.zeros(len(lo), np.int64)
    act = np.flatnonzero((hi - lo > ROOT_REL * _scale(hi)) & (fhi != 0))
    for _ in range(ROOT_ITERS):
        if not act.size:
            break
        a, b, fa, fb = lo[act], hi[act], flo[act], fhi[act]
        c = (a * fb - b * fa) / (fb - fa)
        c = np.where((c > a) & (c < b), c, 0.5 * (a + b))  # rounding or a flat f: bisect
        fc = f(o[act] + c[:, None] * d[act])
        evals[act] += 1
        pos = fc > 0
        s = side[act]
        # Illinois: halve the stale end's value when the same end moves twice in a row
        fhi[act] = np.where(pos, np.where(s == 1, fb / 2, fb), fc)
        flo[act] = np.where(pos, fc, np.where(s == -1, fa / 2, fa))
        lo[act] = np.where(pos, c, a)
        hi[act] = np.where(pos, b, c)
        side[act] = np.where(pos, 1, -1)
        w = hi[act] - lo[act]
        act = act[(w > ROOT_REL * _scale(hi[act])) & (fc != 0)]
    zero = fhi == 0  # landed on the root itself
    lo[zero] = hi[zero]
    return lo, hi, evals


def certify(scene, o, d, t0, t1, inbounds, t_mesh, n_face, e_face, segment=None):
    """Certified depth of rays (docs/design.md, Truth classes 0-3; class 4 is the caller's).

    Parameters
    ----------
    scene : Scene
        Its float64 ``f`` and ``fd`` are used; a scene with an unsafe bound certifies nothing.
    o, d : (n, 3) float64
        Ray origins and unit directions.
    t0, t1 : (n,) float64
        The ray's entry into and exit from the bounds (t_max applied).
    inbounds : (n,) bool
        Rays that meet the bounds at all.
    t_mesh : (n,) float64
        Embree's hit on the mesh (+inf where it missed, or where the ray starts INSIDE).
    n_face : (n, 3) float64
        The hit triangle's unit normal (anything where it missed).
    e_face : (n,) float64
        The hit triangle's measured distance to the true surface (anything where it missed).
    segment : bool, optional
        March on the scene's segment bound as well as its ball (`march`'s `seg`); the default:
        where the scene has one (blobs: `Node.segment_bounded`).  False gives the ball-only march.

    The stages of the module's docstring, each a function filling in the `Certified` record:
    `_march_from_entry` (1), `_scan_brackets` (2), `_probe_converged` (a march that converged),
    `_root_and_gap` (3 and 4).
    """
    n = len(t0)
    cert = Certified(
        depth=np.where(np.isfinite(t_mesh), t_mesh, np.inf),
        bound=np.full(n, np.nan),
        truth=np.full(n, NO_HIT, np.uint8),
        evaluations=np.zeros(n, np.int64),
        reasons={
            "stalled": 0,
            "no_bracket": 0,
            "sliver_or_tangent": 0,
            "lost_feature": 0,
            "root_elsewhere": 0,
            "recovered": 0,
        },
    )
    cert.bound[~inbounds & ~np.isfinite(t_mesh)] = 0.0
    if scene.unsafe:  # the bound is wrong on purpose: the march would certify what is false
        cert.truth[np.isfinite(t_mesh)] = MESH_ONLY
        cert.reasons["unsafe_bound"] = int(np.isfinite(t_mesh).sum())
        return cert
    rays = _Rays(scene, o, d, t0, t1, inbounds, t_mesh, n_face, e_face, segment, cert)
    reached, conv, t_conv = _march_from_entry(rays)
    brackets = _scan_brackets(rays, reached)
    if conv.size:
        brackets = brackets.joined(_probe_converged(rays, conv, t_conv))
    if brackets.rays.size:
        _root_and_gap(rays, brackets)
    # the mesh's depth where nothing is certified, and where the mesh missed a root f has
    keep = (cert.truth == MESH_ONLY) | ((cert.truth == DISAGREE) & ~rays.hit)
    cert.depth[keep] = t_mesh[keep]
    cert.bound[cert.truth == MESH_ONLY] = np.nan
    return cert


class _Rays:
    """`certify`'s rays and what it works with from stage to stage: the scene's float64 f and its
    safe bound, the brackets around the mesh hits, and the `Certified` record being filled in.

    Attributes
    ----------
    hit : (n,) bool
        The mesh hits inside the bounds.
    w : (n,) float64
        The half-width of each mesh hit's bracket.
    a, b : (n,) float64
        Each mesh hit's bracket [a, b]; the exit t1 where the mesh missed.
    """

    def __init__(self, scene, o, d, t0, t1, inbounds, t_mesh, n_face, e_face, segment, cert):
        self.f, self.fd = scene.f, scene.fd
        self.o, self.d, self.t0, self.t1, self.t_mesh = o, d, t0, t1, t_mesh
        self.inbounds, self.cert = inbounds, cert
        self.seg, self.reach = None, scene.shape.segment_reach
        if scene.shape.segment_bounded if segment is None else segment:
            from ..scene.evaluate import NumpyMath

            self.seg = lambda p, v, s: scene.shape.segment_lipschitz(
                NumpyMath, *p.T, *v.T, s, False
            )
        # over-relaxing the segment's step saves nothing (blobs: 46.7 evaluations a ray with OMEGA,
        # 44.7 without; benchmarks/certify_cost.py): the segment bound is tight where balls are not
        self.omega = OMEGA if self.seg is None else 1.0
        self.hit = np.isfinite(t_mesh) & inbounds
        cos = np.abs(np.sum(n_face * d, -1))
        tm = np.where(self.hit, t_mesh, 0.0)
        w = SAFETY * np.where(self.hit, e_face, 0) / np.maximum(cos, MIN_COS)
        self.w = w + WIDTH_FLOOR_REL * _scale(tm)
        self.a = np.where(self.hit, np.maximum(tm - self.w, t0), t1)
        self.b = np.where(self.hit, np.minimum(tm + self.w, t1), t1)

    def march(self, rays, start, stop, **kw):
        """`march` of the rays of indices `rays` from `start` to `stop` on the scene's bounds,
        its evaluations counted; (t, outcome)."""
        t, outcome, ev = march(
            self.fd,
            self.o[rays],
            self.d[rays],
            start,
            stop,
            omega=self.omega,
            seg=self.seg,
            seg_reach=self.reach,
            **kw,
        )
        self.cert.evaluations[rays] += ev
        return t, outcome

    def first_sign_change(self, rays, ts):
        """`first_sign_change` of f along the rays of indices `rays` at samples `ts` (len(rays),
        k), its k evaluations a ray counted."""
        self.cert.evaluations[rays] += ts.shape[1]
        return first_sign_change(self.f, self.o[rays], self.d[rays], ts)


@dataclass
class _Brackets:
    """Rays (indices) with a sign change of f in [lo, hi] (f_lo > 0 >= f_hi); the balls have ruled
    out any root in [entry, free], and `gap_march` says whether [free, lo] is still to march."""

    rays: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    flo: np.ndarray
    fhi: np.ndarray
    free: np.ndarray
    gap_march: np.ndarray

    def joined(self, other: _Brackets) -> _Brackets:
        return _Brackets(
            *(np.concatenate([getattr(self, k.name), getattr(other, k.name)]) for k in fields(self))
        )


def _march_from_entry(rays: _Rays):
    """Stage 1: the march from the entry to the bracket's start (mesh hits) or to the exit
    (misses).  Classifies the misses it reaches (no hit), the stalls (mesh only) and the rays
    that start in the solid (hit at the entry); returns the mesh hits it reached (indices), the
    rays whose march converged short of the bracket (indices) and where (t)."""
    c, hit = rays.cert, rays.hit
    idx = np.flatnonzero(rays.inbounds)
    tm, out = rays.march(idx, rays.t0[idx], rays.a[idx])
    reached = idx[out == 0]
    stalled = idx[out == 2]
    at_start = idx[out == 3]  # f <= 0 at the entry: a solid cut by the bounds, hit at the entry
    miss_ok = reached[~hit[reached]]
    c.truth[miss_ok] = NO_HIT
    c.bound[miss_ok] = 0.0
    c.depth[miss_ok] = np.inf
    c.truth[stalled] = MESH_ONLY
    c.reasons["stalled"] += len(stalled)
    c.bound[stalled] = np.nan
    # f <= 0 at the entry in float64: the ray hits there, whatever the mesh says (f defines the
    # surface; the mesh only seeds the search); `recovered` counts where the mesh disagreed
    c.depth[at_start] = tm[out == 3]
    c.bound[at_start] = 0.0
    near = hit[at_start] & (np.abs(tm[out == 3] - rays.t_mesh[at_start]) <= rays.w[at_start])
    c.truth[at_start] = CERTIFIED
    c.reasons["recovered"] = int(np.sum(~near))
    return reached[hit[reached]], idx[out == 1], tm[out == 1]


def _scan_brackets(rays: _Rays, brk: np.ndarray) -> _Brackets:
    """Stage 2: the brackets of the mesh hits `brk` (indices) scanned for their first sign change
    (then once more behind it, 8x as wide); those without one are mesh only."""
    a, b, t1 = rays.a, rays.b, rays.t1
    k = np.linspace(0.0, 1.0, SCAN_SAMPLES + 1)
    lo, hi, flo, fhi, found = rays.first_sign_change(brk, a[brk, None] + k * (b - a)[brk, None])
    again = np.flatnonzero(~found)
    if again.size:
        r = brk[again]
        b2 = np.minimum(b[r] + 8 * (b[r] - a[r]), t1[r])
        l2, h2, fl2, fh2, found2 = rays.first_sign_change(
            r, b[r, None] + k[1:] * (b2 - b[r])[:, None]
        )
        lo[again], hi[again], flo[again], fhi[again], found[again] = l2, h2, fl2, fh2, found2
        lo[again[~found2]] = b[r[~found2]]  # no f <= 0 up to b2: nothing to bracket
    nob = brk[~found]
    rays.cert.truth[nob] = MESH_ONLY
    rays.cert.reasons["no_bracket"] += len(nob)
    brk = brk[found]
    # [entry, a] is certified root-free; the gap to the root is marched in `_root_and_gap`
    return _Brackets(
        brk, lo[found], hi[found], flo[found], fhi[found], a[brk], np.ones(len(brk), bool)
    )


def _probe_converged(rays: _Rays, conv: np.ndarray, tc: np.ndarray) -> _Brackets:
    """A march that converged at `tc` (rays `conv`, indices): probed just ahead for the sign change
    of the root it converged to; none is a stall (mesh only)."""
    steps = CONVERGED_REL * np.exp2(np.arange(PROBES))
    ts = np.minimum(tc[:, None] + steps * _scale(tc)[:, None], rays.t1[conv, None])
    pl, ph, pfl, pfh, pf = rays.first_sign_change(conv, np.concatenate([tc[:, None], ts], 1))
    rays.cert.truth[conv[~pf]] = MESH_ONLY
    rays.cert.reasons["stalled"] += int(np.sum(~pf))
    # converged: the balls reach no further than tc, and there is no gap to march
    return _Brackets(
        conv[pf], pl[pf], ph[pf], pfl[pf], pfh[pf], tc[pf], np.zeros(int(pf.sum()), bool)
    )


def _root_and_gap(rays: _Rays, br: _Brackets) -> None:
    """Stages 3 and 4: the root in float64 in each bracket, then the balls must reach within
    GAP_REL of it (a sliver the scan stepped over, or a tangency, stops them short: then nothing
    is certified); each ray's truth class from what was covered."""
    c, brk, hit, t_mesh = rays.cert, br.rays, rays.hit, rays.t_mesh
    rl, rh, ev = illinois(rays.f, rays.o[brk], rays.d[brk], br.lo, br.hi, br.flo, br.fhi)
    c.evaluations[brk] += ev
    t = 0.5 * (rl + rh)
    c.depth[brk] = t
    g = rl - GAP_REL * _scale(rl)
    todo = br.gap_march & (br.free < g)
    covered = ~br.gap_march & (br.free >= g) | br.gap_march & ~todo
    if todo.any():
        # a ball shrinks to q x its distance to the root: stopping at CONVERGED_REL would end
        # short of GAP_REL wherever q < 0.1; only a stall far below it is a sliver
        _, gout = rays.march(brk[todo], br.free[todo], g[todo], converged=GAP_STALL_REL)
        covered[todo] = gout == 0
    c.bound[brk] = np.nextafter(t - g + np.spacing(t), np.inf)  # the root in [g, rh]: rounded up
    near = np.abs(t - t_mesh[brk]) <= REACH * np.maximum(rays.w[brk], rays.b[brk] - rays.a[brk])
    # covered: the balls rule out any root before the bracket, which holds a sign change: t is
    # f's first root, certified whether or not the mesh put its hit there (a thin feature the
    # marching cubes lost, a root the mesh placed elsewhere): f defines the surface
    ok = covered
    c.reasons["recovered"] += int(np.sum(covered & ~(hit[brk] & near)))
    # not covered, the sign change still proves a root no later than t: where the mesh has
    # none, or only after it, f's first hit is elsewhere all the same (class 3)
    surely_elsewhere = ~hit[brk] | (~near & (t < t_mesh[brk]))
    c.truth[brk] = np.where(ok, CERTIFIED, np.where(surely_elsewhere, DISAGREE, MESH_ONLY))
    c.reasons["sliver_or_tangent"] += int(np.sum(~covered & ~surely_elsewhere))
    lost = brk[~ok & surely_elsewhere]
    c.bound[lost] = np.nan
    c.reasons["lost_feature"] += int(np.sum(~hit[lost]))
    c.reasons["root_elsewhere"] += int(np.sum(hit[lost]))
