"""Scene nodes: frozen dataclasses, one per node type, in one registry (`NODE_TYPES`).

Each node type declares, in one place:

- ``FIELDS``: its TOML keys and their checkers (the schema);
- ``local_fd(m, x, y, z)``: its function, written once against a math backend (`evaluate`, `sdfbench.codegen.writer`),
  which yields both the numpy float64 evaluator and the OpenCL emitter;
- ``local_bounds()``: an axis-aligned box that holds its solid (f <= 0);
- ``local_lipschitz``: the Lipschitz constant L of its function f;
- ``feature_sizes()``: the lengths its solid is made of (a sphere's diameter, a box's thinnest
  side), from which the reference resolution is derived; () for a node with none of its own;
- ``load_values()``: what loading does beyond checking ``FIELDS`` (defaults: nothing);
- ``SUPPORTS``: which paths can render it (``analytic`` OpenCL, ``glsl`` (analytic GLSL), ``numpy``,
  ``grid``).

The registry test fails for a node type that lacks any of them.

Every node yields two values at a point: **f**, the implicit function (continuous; f < 0 inside,
its zero set is the surface; used for refinement, normals and meshing), and **d**, a safe distance
bound (same sign as f, |d| <= distance to the surface; the sphere-tracing step).  For exact SDF
primitives d = f.  Where L is applied:

- primitives are exact distances (L = 1);
- union / intersection / difference take min / max of the children's f (L = max of theirs) and of
  their d (min / max of safe bounds is a safe bound of the CSG result);
- smooth_union divides each child by its L first (k is a distance), then takes the polynomial
  smooth minimum, which is 1-Lipschitz; d = f;
- morph blends the children's own f (not divided by L, which would move the surface):
  f = (1 - w) f_a + w f_b, L = (1 - w) L_a + w L_b, d = f / L;
- displace adds noise to the child's f / L: L = 1 + amplitude * frequency * NOISE_SLOPE, d = f / L;
- blobs: f = threshold - sum C(|p - c_i| / R_i) and d is a *local* bound (Hart 1996): only blobs
  whose support meets the step ball count towards L, and outside every support the step is the
  distance to the nearest support sphere;
- a transform (scale, then rotate, then translate) maps p to local q; f and d are multiplied by the
  smallest scale, which keeps L and keeps d safe under non-uniform scale;
- ``unsafe_bound_scale`` multiplies d only (deliberately wrong bounds for the stability cases).

Segment tracing (Galin et al. 2020) asks a third value, ``segment_lipschitz``: a bound on f's slope
along the segment ahead of a point.  Blobs compute it from the range of |C'| over the distances
the segment spans; min / max operators take the largest of their children's, smooth_union the
largest of the children's divided by their L, morph blends them like f, displace adds the
noise's slope; a transform maps the segment.  Every other node is an exact distance and answers
its constant L, which emits no code.
"""

from __future__ import annotations

import math
from contextlib import nullcontext
from dataclasses import dataclass, field, fields
from functools import cached_property
from pathlib import Path
from typing import ClassVar

import numpy as np

from ..errors import InputError, SdfbenchWarning
from . import schema as S
from .blobs import WYVILL_PEAK, WYVILL_SLOPE, blob_cells, wyvill_slope
from .schema import Field

INF = math.inf
# Rotation-matrix entries and normal lengths this close to 0 or 1 are rounding of exact values
# (a 90-degree turn gives cos = 6e-17): emitted code drops such terms, a unit normal is kept as given.
ROUNDING = 1e-15

NODE_TYPES: dict[str, type["Node"]] = {}


def register(cls):
    NODE_TYPES[cls.TYPE] = cls
    return cls


@dataclass(frozen=True)
class Transform:
    """Scale, then rotate, then translate: world p = R (s * q) + t."""

    translate: tuple = (0.0, 0.0, 0.0)
    axis: tuple = (0.0, 1.0, 0.0)
    degrees: float = 0.0
    scale: tuple = (1.0, 1.0, 1.0)

    @cached_property
    def matrix(self) -> np.ndarray:
        """(3, 3) float64 rotation R (Rodrigues)."""
        a = np.asarray(self.axis, float)
        a = a / np.linalg.norm(a)
        th = math.radians(self.degrees)
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * (K @ K)

    @property
    def min_scale(self) -> float:
        return min(self.scale)

    def to_local(self, m, x, y, z):
        """World point -> local point q = R^T (p - t) / s, skipping zero terms in emitted code."""
        return self.dir_to_local(*(v - t if t else v for v, t in zip((x, y, z), self.translate)))

    def dir_to_local(self, x, y, z):
        """World vector -> local R^T v / s (a point without the translation: segment tracing maps
        the ray's direction with it)."""
        out = _mat_vec(self.matrix.T, (x, y, z)) if self.degrees % 360 else (x, y, z)
        return tuple(o / s if s != 1 else o for o, s in zip(out, self.scale))

    def grad_to_world(self, gx, gy, gz):
        """A local gradient -> the world gradient of `Node.fd`'s f, min_scale * f(q(p)):
        min_scale * R (g / s) (q = R^T (p - t) / s), skipping zero terms in emitted code."""
        k = self.min_scale
        v = tuple(g * (k / s) if k != s else g for g, s in zip((gx, gy, gz), self.scale))
        return _mat_vec(self.matrix, v) if self.degrees % 360 else v

    def box_to_world(self, lo, hi):
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            return np.full(3, -INF), np.full(3, INF)
        corners = np.array(
            [
                [lo[0] if i & 1 else hi[0], lo[1] if i & 2 else hi[1], lo[2] if i & 4 else hi[2]]
                for i in range(8)
            ]
        )
        w = (self.matrix @ (corners * np.asarray(self.scale)).T).T + np.asarray(self.translate)
        return w.min(0), w.max(0)


def _mat_vec(M: np.ndarray, v) -> tuple:
    """M v for a (3, 3) float matrix and three values (numbers or emitted ones), each row's terms
    in order and those with |M_ij| <= ROUNDING left out (no multiply by a rotation's zeros)."""
    out = []
    for row in M:
        terms = [(c, x) for c, x in zip(row, v) if abs(c) > ROUNDING]
        acc = terms[0][1] * terms[0][0]
        for c, x in terms[1:]:
            acc = acc + x * c
        out.append(acc)
    return tuple(out)


def _transform_check(raw, key, src):
    """The transform keys of any node -> Transform or None."""
    t = S.vec3(raw["translate"], f"{key}.translate", src) if "translate" in raw else (0.0, 0.0, 0.0)
    axis, deg = (0.0, 1.0, 0.0), 0.0
    if "rotate" in raw:
        rot = S.check_table(
            S.table(raw["rotate"], f"{key}.rotate", src),
            {"axis": Field(S.vec3_nonzero), "degrees": Field(S.number)},
            f"{key}.rotate",
            src,
        )
        axis, deg = rot["axis"], rot["degrees"]
    s = S.scale(raw["scale"], f"{key}.scale", src) if "scale" in raw else (1.0, 1.0, 1.0)
    if t == (0.0, 0.0, 0.0) and deg % 360 == 0 and s == (1.0, 1.0, 1.0):
        return None
    return Transform(translate=t, axis=axis, degrees=deg, scale=s)


def _emitting(m, node):
    """A code writer's record of the node its lines come from (`GLSLWriter.origin`, for compile
    errors that name the node), where the backend keeps one; else nothing."""
    enter = getattr(m, "origin", None)
    return enter(node) if enter is not None else nullcontext()


COMMON_KEYS = ("type", "translate", "rotate", "scale", "unsafe_bound_scale", "texture")


@dataclass(frozen=True, kw_only=True)
class Node:
    """Base of every node: the transform and the bound scale, applied around `local_fd`."""

    transform: Transform | None = None
    unsafe_bound_scale: float = 1.0
    texture: object = None  # textures.Texture of this subtree (a lit scene's), or None

    TYPE: ClassVar[str] = ""
    FIELDS: ClassVar[dict[str, Field]] = {}
    ARITY: ClassVar[tuple[int, int]] = (0, 0)  # (min, max) children
    SUPPORTS: ClassVar[frozenset] = frozenset({"analytic", "numpy", "grid", "glsl"})
    children: ClassVar[tuple] = ()  # operators make this a field

    # -- what every type provides -------------------------------------------------------------
    def local_fd(self, m, x, y, z):
        raise NotImplementedError

    def local_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    @property
    def local_lipschitz(self) -> float:
        return 1.0

    def feature_sizes(self) -> tuple:
        """The lengths (local units) the node's own solid is made of; () when it has none."""
        raise NotImplementedError

    @classmethod
    def load_values(cls, values: dict, key: str, src: str, base_dir) -> dict:
        """The checked ``FIELDS`` values -> the constructor's keywords (a hook for node types whose
        keys need more than a checker: blobs drawn at random, a mesh file resolved and read)."""
        return values

    # -- derived -------------------------------------------------------------------------------
    def smallest_feature(self) -> float:
        """The smallest feature length in the tree below (world units; inf when there is none)."""
        s = self.transform.min_scale if self.transform else 1.0
        own = [s * v for v in self.feature_sizes()]
        return min(own + [c.smallest_feature() for c in self.children] + [math.inf])

    def fd(self, m, x, y, z):
        """(f, d) at world points, with the transform and the bound scale applied."""
        with _emitting(m, self):
            return self._fd(m, x, y, z)

    def _fd(self, m, x, y, z):
        tr = self.transform
        if tr is not None:
            x, y, z = tr.to_local(m, x, y, z)
        f, d = self.local_fd(m, x, y, z)
        if tr is not None and tr.min_scale != 1:
            f, d = (
                (f * tr.min_scale, f * tr.min_scale)
                if d is f
                else (f * tr.min_scale, d * tr.min_scale)
            )
        if self.unsafe_bound_scale != 1:
            d = d * self.unsafe_bound_scale
        return f, d

    # -- the analytic gradient (the normals) -------------------------------------------------
    def local_fgrad(self, m, x, y, z):
        """(f, (df/dx, df/dy, df/dz)) in local units, for the types that have it in closed form
        (`has_gradient`); the kernels take the others' normals by central differences of f."""
        raise NotImplementedError

    @cached_property
    def has_gradient(self) -> bool:
        """Whether the tree below has `fgrad`: this type defines `local_fgrad`, and so does every
        node below it."""
        own = type(self).local_fgrad is not Node.local_fgrad
        return own and all(c.has_gradient for c in self.children)

    def fgrad(self, m, x, y, z):
        """(f, grad f) at world points, f as `fd` gives it, the transform applied."""
        with _emitting(m, self):
            return self._fgrad(m, x, y, z)

    def _fgrad(self, m, x, y, z):
        tr = self.transform
        if tr is not None:
            x, y, z = tr.to_local(m, x, y, z)
        f, g = self.local_fgrad(m, x, y, z)
        if tr is not None:
            g = tr.grad_to_world(*g)
            if tr.min_scale != 1:
                f = f * tr.min_scale
        return f, g

    # -- segment tracing (Galin et al. 2020) --------------------------------------------------
    @cached_property
    def segment_bounded(self) -> bool:
        """Whether a node below has a Lipschitz bound that depends on where it is asked (blobs).
        Elsewhere the segment bound is the constant `lipschitz`: segment tracing is sphere tracing."""
        return any(isinstance(n, Blobs) for n in self.walk())

    def local_segment_lipschitz(self, m, x, y, z, vx, vy, vz, s, ball):
        return self.local_lipschitz  # overridden by blobs and by the operators that combine bounds

    def segment_lipschitz(self, m, x, y, z, vx, vy, vz, s, ball):
        """A bound lambda >= |d f / du| on the segment p + u v, u in [0, s], of world points.

        v is the ray's unit direction (world units); with `ball` true, lambda bounds |grad f| over
        the ball of radius s about p instead (the plain ball bound segment tracing is compared
        with: it holds along any ray from p).  A transform maps p and v to local units (the segment
        stays a segment, p + u R^T v / s) and multiplies lambda by the smallest scale, as it does f.
        A python float where nothing below is `segment_bounded`, so no code is emitted for it.
        """
        if not self.segment_bounded:
            return self.lipschitz
        tr = self.transform
        if tr is not None:
            x, y, z = tr.to_local(m, x, y, z)
            vx, vy, vz = tr.dir_to_local(vx, vy, vz)
        lam = self.local_segment_lipschitz(m, x, y, z, vx, vy, vz, s, ball)
        if tr is not None and tr.min_scale != 1:
            lam = lam * tr.min_scale
        if self.unsafe_bound_scale != 1:  # the step |f| / lambda is scaled like d
            lam = lam / self.unsafe_bound_scale
        return lam

    @cached_property
    def segment_reach(self) -> float:
        """The longest segment (world units) `segment_lipschitz` may be asked about: blob cell lists
        hold the blobs within rcap of their cell, so beyond rcap a blob could be missed (inf: no limit)."""
        s = self.transform.min_scale if self.transform else 1.0
        own = self.local_segment_reach() if isinstance(self, Blobs) else math.inf
        return s * min([own] + [c.segment_reach for c in self.children])

    # -- textures (a lit scene's albedo) ---------------------------------------------------
    def albedo(self, m, q, world, n, footprint, box, inherited):
        """(r, g, b) of the texture that applies at a point: this node's own, else `inherited`
        (white where none does); an operator's from the child that decides f (`combine_albedo`).
        q: the point in this node's parent's coordinates; world, n, footprint: the hit's world
        point, normal and pixel footprint (textures are world-space); box: the scene bounds."""
        tex = self.texture or inherited
        if not self.children:
            return (
                tex.albedo(m, *box, *world, *n, footprint) if tex is not None else (1.0, 1.0, 1.0)
            )
        if self.transform is not None:
            q = self.transform.to_local(m, *q)
        rgbs = [c.albedo(m, q, world, n, footprint, box, tex) for c in self.children]
        return self.combine_albedo(m, q, rgbs)

    def combine_albedo(self, m, q, rgbs):
        return rgbs[0]  # one child (displace): its texture

    @cached_property
    def textured(self) -> bool:
        return any(n.texture is not None for n in self.walk())

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = self.local_bounds()
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        if self.transform is not None:
            lo, hi = self.transform.box_to_world(lo, hi)
        return lo, hi

    @property
    def lipschitz(self) -> float:
        """Lipschitz constant of f in world units (a transform keeps it: f is rescaled by min s)."""
        return self.local_lipschitz

    def walk(self):
        yield self
        for c in self.children:
            yield from c.walk()

    def params(self) -> dict:
        """The node's own parameters (not children), as plain data for hashing and reports."""
        out = {}
        for fl in fields(self):
            if fl.name in ("children",) or (fl.name == "texture" and self.texture is None):
                continue  # no texture: the hash of an untextured tree stays what it was
            v = getattr(self, fl.name)
            if fl.name == "texture":
                v = v.to_data()
            if isinstance(v, Transform):
                v = {
                    "translate": v.translate,
                    "axis": v.axis,
                    "degrees": v.degrees,
                    "scale": v.scale,
                }
            out[fl.name] = v
        return out

    def to_data(self) -> dict:
        d = {"type": self.TYPE, **self.params()}
        if self.children:
            d["children"] = [c.to_data() for c in self.children]
        return d


def _sphere_sdf(m, x, y, z, r):
    return m.sqrt(x * x + y * y + z * z) - r


def _shift(x, y, z, c):
    return tuple(v - ci if ci else v for v, ci in zip((x, y, z), c))


# ---------------------------------------------------------------------------------- primitives
@register
@dataclass(frozen=True)
class Sphere(Node):
    radius: float
    center: tuple = (0.0, 0.0, 0.0)
    TYPE = "sphere"
    FIELDS = {"radius": Field(S.positive), "center": Field(S.vec3, (0.0, 0.0, 0.0))}

    def local_fd(self, m, x, y, z):
        f = _sphere_sdf(m, *_shift(x, y, z, self.center), self.radius)
        return f, f

    def local_fgrad(self, m, x, y, z):
        q = _shift(x, y, z, self.center)
        r = m.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2])
        return r - self.radius, tuple(v / r for v in q)

    def feature_sizes(self):
        return (2 * self.radius,)

    def local_bounds(self):
        c = np.asarray(self.center)
        return c - self.radius, c + self.radius


@register
@dataclass(frozen=True)
class Box(Node):
    half_size: tuple
    center: tuple = (0.0, 0.0, 0.0)
    TYPE = "box"
    FIELDS = {"half_size": Field(S.vec3_positive), "center": Field(S.vec3, (0.0, 0.0, 0.0))}

    def local_fd(self, m, x, y, z):
        qx, qy, qz = (m.abs(v) - h for v, h in zip(_shift(x, y, z, self.center), self.half_size))
        ox, oy, oz = m.max(qx, 0.0), m.max(qy, 0.0), m.max(qz, 0.0)
        f = m.sqrt(ox * ox + oy * oy + oz * oz) + m.min(m.max(qx, qy, qz), 0.0)
        return f, f

    def feature_sizes(self):
        return (2 * min(self.half_size),)

    def local_bounds(self):
        c, h = np.asarray(self.center), np.asarray(self.half_size)
        return c - h, c + h


@register
@dataclass(frozen=True)
class Torus(Node):
    major: float
    minor: float
    TYPE = "torus"
    FIELDS = {"major": Field(S.positive), "minor": Field(S.positive)}

    def local_fd(self, m, x, y, z):
        qx = m.sqrt(x * x + z * z) - self.major
        f = m.sqrt(qx * qx + y * y) - self.minor
        return f, f

    def feature_sizes(self):
        return (2 * self.minor,)

    def local_bounds(self):
        R, r = self.major, self.minor
        return np.array([-R - r, -r, -R - r]), np.array([R + r, r, R + r])


@register
@dataclass(frozen=True)
class Cylinder(Node):
    radius: float
    half_height: float
    TYPE = "cylinder"
    FIELDS = {"radius": Field(S.positive), "half_height": Field(S.positive)}

    def local_fd(self, m, x, y, z):
        dx = m.sqrt(x * x + z * z) - self.radius
        dy = m.abs(y) - self.half_height
        ox, oy = m.max(dx, 0.0), m.max(dy, 0.0)
        f = m.min(m.max(dx, dy), 0.0) + m.sqrt(ox * ox + oy * oy)
        return f, f

    def feature_sizes(self):
        return (2 * min(self.radius, self.half_height),)

    def local_bounds(self):
        r, h = self.radius, self.half_height
        return np.array([-r, -h, -r]), np.array([r, h, r])


@register
@dataclass(frozen=True)
class Capsule(Node):
    a: tuple
    b: tuple
    radius: float
    TYPE = "capsule"
    FIELDS = {"a": Field(S.vec3), "b": Field(S.vec3), "radius": Field(S.positive)}

    def local_fd(self, m, x, y, z):
        ba = np.subtract(self.b, self.a)
        bb = float(ba @ ba)
        px, py, pz = _shift(x, y, z, self.a)
        if bb == 0:
            f = _sphere_sdf(m, px, py, pz, self.radius)
            return f, f
        h = m.clamp((px * ba[0] + py * ba[1] + pz * ba[2]) / bb, 0.0, 1.0)
        f = _sphere_sdf(m, px - h * ba[0], py - h * ba[1], pz - h * ba[2], self.radius)
        return f, f

    def feature_sizes(self):
        return (2 * self.radius,)

    def local_bounds(self):
        a, b = np.asarray(self.a), np.asarray(self.b)
        return np.minimum(a, b) - self.radius, np.maximum(a, b) + self.radius


@register
@dataclass(frozen=True)
class Plane(Node):
    """f = dot(p, n) - offset with n normalised at load (offset divided by |n| too)."""

    normal: tuple
    offset: float = 0.0
    TYPE = "plane"
    FIELDS = {"normal": Field(S.vec3_nonzero), "offset": Field(S.number, 0.0)}

    def __post_init__(self):
        n = math.sqrt(sum(v * v for v in self.normal))
        if abs(n - 1) > ROUNDING:
            object.__setattr__(self, "normal", tuple(v / n for v in self.normal))
            object.__setattr__(self, "offset", self.offset / n)

    def local_fd(self, m, x, y, z):
        nx, ny, nz = self.normal
        terms = [v * c for v, c in ((x, nx), (y, ny), (z, nz)) if c != 0]
        f = terms[0]
        for t in terms[1:]:
            f = f + t
        f = f - self.offset
        return f, f

    def feature_sizes(self):
        return ()  # unbounded: the scene's [bounds] give the scale

    def local_bounds(self):
        return np.full(3, -INF), np.full(3, INF)


def _blob_random(v, key, src):
    r = S.check_table(
        S.table(v, key, src),
        {
            "count": Field(S.integer(1, 100_000)),
            "seed": Field(S.integer(0)),
            "extent": Field(S.positive),
            "radius": Field(S.positive),
        },
        key,
        src,
    )
    return r


def _vec3_list(v, key, src):
    if not isinstance(v, list) or not v:
        raise InputError(src, key, f"expected a non-empty list of [x, y, z], got {v!r}")
    if len(v) > 100_000:
        raise InputError(src, key, f"{len(v)} entries; at most 100000")
    return tuple(S.vec3(c, f"{key}[{i}]", src) for i, c in enumerate(v))


def _radius_or_list(v, key, src):
    if isinstance(v, list):
        return tuple(S.positive(r, f"{key}[{i}]", src) for i, r in enumerate(v))
    return S.positive(v, key, src)


@register
@dataclass(frozen=True)
class Blobs(Node):
    """Wyvill soft objects: f = threshold - sum_i C(|p - c_i| / R_i), local Lipschitz bound."""

    centers: tuple
    radius: tuple
    threshold: float = 0.5
    TYPE = "blobs"
    FIELDS = {
        "centers": Field(_vec3_list, None),
        "radius": Field(_radius_or_list, None),
        "threshold": Field(S.in_range(0, 1, lo_open=True, hi_open=True), 0.5),
        "random": Field(_blob_random, None),
    }

    @classmethod
    def load_values(cls, v: dict, key: str, src: str, base_dir) -> dict:
        """`random` drawn into centres (``numpy.random.default_rng(seed)``, uniform in the cube), or
        the given centres and radii checked against each other."""
        rnd = v.pop("random")
        if rnd is not None:
            if v["centers"] is not None or v["radius"] is not None:
                raise InputError(
                    src, f"{key}.random", "give either random or centers/radius, not both"
                )
            rng = np.random.default_rng(rnd["seed"])
            c = rng.uniform(-rnd["extent"], rnd["extent"], size=(rnd["count"], 3))
            return {
                "centers": tuple(map(tuple, c.tolist())),
                "radius": rnd["radius"],
                "threshold": v["threshold"],
            }
        if v["centers"] is None:
            raise InputError(src, f"{key}.centers", "required key is missing (or give random)")
        if v["radius"] is None:
            raise InputError(src, f"{key}.radius", "required key is missing")
        if isinstance(v["radius"], tuple) and len(v["radius"]) != len(v["centers"]):
            raise InputError(
                src, f"{key}.radius", f"{len(v['radius'])} radii for {len(v['centers'])} centers"
            )
        return v

    @cached_property
    def centers_array(self) -> np.ndarray:
        return np.asarray(self.centers, float).reshape(-1, 3)

    @cached_property
    def radii_array(self) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.radius, float), (len(self.centers),)).copy()

    def local_fd(self, m, x, y, z):
        return m.blobs(self.centers_array, self.radii_array, self.threshold, x, y, z)

    def local_fgrad(self, m, x, y, z):
        return m.blob_fgrad(self.centers_array, self.radii_array, self.threshold, x, y, z)

    def local_segment_lipschitz(self, m, x, y, z, vx, vy, vz, s, ball):
        return m.blob_segment(self.centers_array, self.radii_array, x, y, z, vx, vy, vz, s, ball)

    def local_segment_reach(self) -> float:
        return (
            float(self.radii_array.max())
            if blob_cells(self.centers_array, self.radii_array)
            else math.inf
        )

    def feature_sizes(self):
        return (float(self.radii_array.min()),)  # a blob's solid is about its radius across

    def local_bounds(self):
        c, r = self.centers_array, self.radii_array[:, None]
        return (c - r).min(0), (c + r).max(0)

    @cached_property
    def local_lipschitz(self) -> float:
        """Global L of f, bounded per cell: |grad f| <= sum_i |C'(|p - c_i| / R_i)| / R_i, and over
        a cell each term is at most max |C'| over the cell's range of distances to c_i.  The largest
        cell sum bounds L; it is far tighter than summing slope / R over overlapping blobs (which
        ignores where each |C'| peaks).  Only parents that normalise f by L use it (smooth_union,
        displace, morph); the tracer steps by the local bound d."""
        lo, hi = self.local_bounds()
        # cells x blobs bounded so a field of hundreds of blobs costs about a second
        n = int(np.clip((BLOB_LIPSCHITZ_WORK / len(self.centers)) ** (1 / 3), 16, 48))
        edges = [np.linspace(lo[i], hi[i], n + 1) for i in range(3)]
        g = np.meshgrid(*[e[:-1] for e in edges], indexing="ij")
        cell_lo = np.stack([x.ravel() for x in g], -1)
        cell_hi = cell_lo + (hi - lo) / n
        total = np.zeros(len(cell_lo))
        for ci, R in zip(self.centers_array, self.radii_array):
            near = np.clip(ci, cell_lo, cell_hi)
            far = np.where(np.abs(cell_lo - ci) > np.abs(cell_hi - ci), cell_lo, cell_hi)
            u0 = np.linalg.norm(near - ci, axis=-1) / R
            u1 = np.minimum(np.linalg.norm(far - ci, axis=-1) / R, 1.0)
            m = np.where(
                (u0 <= WYVILL_PEAK) & (WYVILL_PEAK <= u1),
                WYVILL_SLOPE,
                np.maximum(wyvill_slope(u0), wyvill_slope(u1)),
            )
            total += np.where(u0 < 1.0, m / R, 0.0)
        return float(total.max())


BLOB_LIPSCHITZ_WORK = 5_000_000  # cells x blobs for the blob Lipschitz bound


# ----------------------------------------------------------------------------------- operators
@dataclass(frozen=True)
class Operator(Node):
    children: tuple
    ARITY = (1, 1024)

    @property
    def local_lipschitz(self) -> float:
        return max(c.lipschitz for c in self.children)

    def child_fds(self, m, x, y, z):
        return [c.fd(m, x, y, z) for c in self.children]

    def child_lambdas(self, m, *ray):
        """The children's segment bounds (`Node.segment_lipschitz`), in their own f's units."""
        return [c.segment_lipschitz(m, *ray) for c in self.children]

    def local_segment_lipschitz(self, m, *ray):
        """min / max of functions: the largest of their bounds (union, intersection, difference)."""
        return _largest(m, self.child_lambdas(m, *ray))

    def feature_sizes(self):
        return ()  # the children's features are the tree's


def _largest(m, values):
    """max of bounds, folded where they are all numbers (constants emit no code)."""
    consts = [v for v in values if isinstance(v, float | int)]
    syms = [v for v in values if not isinstance(v, float | int)]
    if not syms:
        return max(consts)
    return m.max(*syms, max(consts)) if consts else m.max(*syms)


def _pick(m, fs, rgbs, smaller: bool):
    """The tuple (an albedo, a gradient) of the child with the smallest (or largest) f."""
    best_f, best = fs[0], rgbs[0]
    for f, rgb in zip(fs[1:], rgbs[1:]):
        take = m.less(f, best_f) if smaller else m.less(best_f, f)
        best = tuple(m.select(take, a, b) for a, b in zip(rgb, best))
        best_f = m.min(best_f, f) if smaller else m.max(best_f, f)
    return best


def _pick_fgrad(m, fgs, smaller: bool):
    """(min or max of the children's f, the gradient of the child that gives it) from their
    (f, grad f) pairs: a union's or an intersection's `local_fgrad`."""
    fs = [f for f, _ in fgs]
    return (m.min if smaller else m.max)(*fs), _pick(m, fs, [g for _, g in fgs], smaller)


def _combine(op, fds):
    """op over the children's f and over their d (computed once where every d is its f)."""
    f = op(*[f for f, _ in fds])
    if all(d is fc for fc, d in fds):
        return f, f
    return f, op(*[d for _, d in fds])


def _negate(fd):
    f, d = fd
    nf = -f
    return (nf, nf) if d is f else (nf, -d)


@register
@dataclass(frozen=True)
class Union(Operator):
    TYPE = "union"

    def local_fd(self, m, x, y, z):
        return _combine(m.min, self.child_fds(m, x, y, z))

    def local_fgrad(self, m, x, y, z):
        return _pick_fgrad(m, [c.fgrad(m, x, y, z) for c in self.children], smaller=True)

    def combine_albedo(self, m, q, rgbs):
        return _pick(m, [f for f, _ in self.child_fds(m, *q)], rgbs, smaller=True)

    def local_bounds(self):
        bs = [c.bounds() for c in self.children]
        return np.min([b[0] for b in bs], 0), np.max([b[1] for b in bs], 0)


@register
@dataclass(frozen=True)
class Intersection(Operator):
    TYPE = "intersection"

    def local_fd(self, m, x, y, z):
        return _combine(m.max, self.child_fds(m, x, y, z))

    def local_fgrad(self, m, x, y, z):
        return _pick_fgrad(m, [c.fgrad(m, x, y, z) for c in self.children], smaller=False)

    def combine_albedo(self, m, q, rgbs):
        return _pick(m, [f for f, _ in self.child_fds(m, *q)], rgbs, smaller=False)

    def local_bounds(self):
        bs = [c.bounds() for c in self.children]
        return np.max([b[0] for b in bs], 0), np.min([b[1] for b in bs], 0)


@register
@dataclass(frozen=True)
class Difference(Operator):
    """The first child minus the others: max(f_0, -f_1, ...)."""

    TYPE = "difference"
    ARITY = (2, 1024)

    def local_fd(self, m, x, y, z):
        fds = self.child_fds(m, x, y, z)
        return _combine(m.max, [fds[0]] + [_negate(fd) for fd in fds[1:]])

    def combine_albedo(self, m, q, rgbs):
        fs = [f for f, _ in self.child_fds(m, *q)]
        return _pick(m, [fs[0]] + [-f for f in fs[1:]], rgbs, smaller=False)

    def local_bounds(self):
        return self.children[0].bounds()


def _smin(m, a, b, k):
    h = m.max(k - m.abs(a - b), 0.0) / k
    return m.min(a, b) - h * h * (k * 0.25)


@register
@dataclass(frozen=True)
class SmoothUnion(Operator):
    """Polynomial smooth minimum of the children's f / L; lies up to k/4 below their min."""

    k: float = 0.1
    TYPE = "smooth_union"
    ARITY = (2, 1024)
    FIELDS = {"k": Field(S.positive, 0.1)}

    def local_fd(self, m, x, y, z):
        gs = [
            f / c.lipschitz if c.lipschitz != 1 else f
            for (f, _), c in zip(self.child_fds(m, x, y, z), self.children)
        ]
        f = gs[0]
        for g in gs[1:]:
            f = _smin(m, f, g, self.k)
        return f, f

    @property
    def local_lipschitz(self) -> float:
        return 1.0

    def combine_albedo(self, m, q, rgbs):
        """Blended by the smooth minimum's own weight: s = clamp(1/2 + (g - f) / 2k, 0, 1) of the
        running minimum f against the next child g (1: f's colour alone, far below g)."""
        gs = [
            f / c.lipschitz if c.lipschitz != 1 else f
            for (f, _), c in zip(self.child_fds(m, *q), self.children)
        ]
        f, rgb = gs[0], rgbs[0]
        for g, rgb_g in zip(gs[1:], rgbs[1:]):
            s = m.clamp((g - f) * (0.5 / self.k) + 0.5, 0.0, 1.0)
            rgb = tuple(b + (a - b) * s for a, b in zip(rgb, rgb_g))
            f = _smin(m, f, g, self.k)
        return rgb

    def local_segment_lipschitz(self, m, *ray):
        """smin's partial derivatives are >= 0 and sum to 1: the largest of the children's f / L bounds."""
        lams = [
            lam / c.lipschitz if c.lipschitz != 1 else lam
            for lam, c in zip(self.child_lambdas(m, *ray), self.children)
        ]
        return _largest(m, lams)

    def local_bounds(self):
        bs = [c.bounds() for c in self.children]
        pad = self.k / 4 * (len(self.children) - 1)
        return np.min([b[0] for b in bs], 0) - pad, np.max([b[1] for b in bs], 0) + pad


@register
@dataclass(frozen=True)
class Morph(Operator):
    """(1 - w) f_a + w f_b of the children's own f; L = (1 - w) L_a + w L_b, d = f / L."""

    weight: float = 0.5
    TYPE = "morph"
    ARITY = (2, 2)
    FIELDS = {"weight": Field(S.in_range(0, 1))}

    def local_fd(self, m, x, y, z):
        (fa, _), (fb, _) = self.child_fds(m, x, y, z)
        w = self.weight
        f = fa * (1 - w) + fb * w
        return f, f / self.local_lipschitz

    @property
    def local_lipschitz(self) -> float:
        a, b = self.children
        return (1 - self.weight) * a.lipschitz + self.weight * b.lipschitz

    def local_segment_lipschitz(self, m, *ray):
        la, lb = self.child_lambdas(m, *ray)
        return la * (1 - self.weight) + lb * self.weight

    def combine_albedo(self, m, q, rgbs):
        return tuple(
            a * (1 - self.weight) + b * self.weight for a, b in zip(*rgbs)
        )  # blended by the weight

    def local_bounds(self):  # f < 0 needs f_a < 0 or f_b < 0
        bs = [c.bounds() for c in self.children]
        return np.min([b[0] for b in bs], 0), np.max([b[1] for b in bs], 0)


# Displacement noise: a fixed sum of sines n(q) = sum_i w_i sin(m_i k_i . q + phi_i), unit k_i,
# sum w_i = 1 so |n| <= 1, and |grad n| <= sum w_i m_i = NOISE_SLOPE.  Band-limited and the same
# in numpy and OpenCL to float precision (no integer hashing to keep in step).
_NOISE = [
    ((0.36, 0.48, 0.8), 1.0, 0.3, 0.25),
    ((-0.6, 0.8, 0.0), 1.3, 1.7, 0.2),
    ((0.0, -0.6, 0.8), 1.7, 2.9, 0.2),
    ((0.8, 0.0, -0.6), 2.1, 4.1, 0.15),
    ((0.48, -0.8, -0.36), 2.9, 5.3, 0.12),
    ((-0.64, -0.48, 0.6), 3.7, 0.9, 0.08),
]
NOISE_SLOPE = sum(w * mult for _, mult, _, w in _NOISE)


def noise(m, x, y, z):
    out = 0.0
    for (kx, ky, kz), mult, phase, w in _NOISE:
        arg = x * (kx * mult) + y * (ky * mult) + z * (kz * mult) + phase
        out = m.sin(arg) * w + out
    return out


@register
@dataclass(frozen=True)
class Displace(Operator):
    amplitude: float = 0.05
    frequency: float = 4.0
    TYPE = "displace"
    ARITY = (1, 1)
    FIELDS = {"amplitude": Field(S.positive), "frequency": Field(S.positive)}

    def local_fd(self, m, x, y, z):
        ((fc, _),) = self.child_fds(m, x, y, z)
        c = self.children[0]
        g = fc / c.lipschitz if c.lipschitz != 1 else fc
        q = self.frequency
        f = g + noise(m, x * q, y * q, z * q) * self.amplitude
        return f, f / self.local_lipschitz

    @property
    def local_lipschitz(self) -> float:
        return 1.0 + self.amplitude * self.frequency * NOISE_SLOPE

    def local_segment_lipschitz(self, m, *ray):
        (lam,), c = self.child_lambdas(m, *ray), self.children[0]
        return (
            lam / c.lipschitz if c.lipschitz != 1 else lam
        ) + self.amplitude * self.frequency * NOISE_SLOPE

    def local_bounds(self):
        lo, hi = self.children[0].bounds()
        return lo - self.amplitude, hi + self.amplitude


@register
@dataclass(frozen=True)
class MeshNode(Node):
    """A triangle mesh: f is libigl's signed distance to it (pseudonormal sign), sampled once on a
    grid of `sdf_res` samples along the longest axis and read back with trilinear interpolation
    (in numpy and in OpenCL alike).  The grid tracer refines on that sampled f; Embree on the mesh
    itself is the exact reference.  `file` holds the resolved path (for messages) and `content` the
    file's bytes, read once at load: the node needs no file system after that (a benchmark worker
    on another machine gets the mesh with the scene), and the scene hash uses the content."""

    file: str
    sdf_res: int = 96
    content: bytes = field(default=b"", repr=False)
    TYPE = "mesh"
    SUPPORTS = frozenset({"grid", "numpy"})
    FIELDS = {"file": Field(S.string), "sdf_res": Field(S.integer(16, 512), 96)}

    @classmethod
    def load_values(cls, values: dict, key: str, src: str, base_dir) -> dict:
        """`file` resolved against the scene file's folder, and read: it must hold triangles."""
        from ..fileio import read_input, real_path

        path = real_path(Path(base_dir) / values["file"])
        try:
            content = read_input(
                path, "mesh file"
            )  # a regular file of bounded size, or the reason why not
        except InputError as e:
            raise InputError(src, f"{key}.file", f"{path}: {e.message}") from None
        try:
            m = _read_mesh(content, path.suffix)
            if len(m.faces) == 0:
                raise ValueError("no triangles")
        except ModuleNotFoundError:  # trimesh guesses a text encoding for bytes it cannot decode
            raise InputError(
                src,
                f"{key}.file",
                f"{path.name} is not a {path.suffix or 'mesh'} file trimesh can read "
                "(binary data where text was expected?)",
            ) from None
        except Exception as e:  # noqa: BLE001 (any reader failure is bad input here)
            raise InputError(src, f"{key}.file", f"not a triangle mesh: {e}") from None
        _check_mesh(m, src, f"{key}.file")
        return {**values, "file": str(path), "content": content}

    def feature_sizes(self):
        return ()  # its reference is the mesh itself (exact), not a sampled one

    @cached_property
    def mesh(self):
        m = _read_mesh(self.content, Path(self.file).suffix)
        return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)

    @cached_property
    def sdf(self):
        """(values (nx, ny, nz) float64, origin (3,), h): the sampled signed distance."""
        import igl

        from .sampling import check_memory, sample, sampling_grid

        v, f = self.mesh
        lo, hi = v.min(0), v.max(0)
        g = sampling_grid(np.stack([lo, hi]), self.sdf_res)
        check_memory(
            g.count * 8,
            f"the mesh's {'x'.join(map(str, g.shape))} float64 signed-distance grid",
            flag=f"{self.file}: sdf_res",
            fix="give the mesh node a lower sdf_res",
        )

        def dist(
            p,
        ):  # in slabs: libigl's outputs (distance, face, closest point, normal) are 64 bytes a point
            d = igl.signed_distance(
                p.reshape(-1, 3), v, f, sign_type=igl.SIGNED_DISTANCE_TYPE_PSEUDONORMAL
            )[0]
            return d.reshape(p.shape[:-1])

        return sample(dist, g, block_bytes=256 << 20), g.origin, g.h

    def params(self) -> dict:
        """The file's content hash, not its path: the scene hash must not depend on the checkout."""
        import hashlib

        out = super().params()
        del out["content"]
        out["file"] = "sha256:" + hashlib.sha256(self.content).hexdigest()
        return out

    def local_fd(self, m, x, y, z):
        vals, origin, h = self.sdf
        f = m.grid_lookup(vals, origin, h, x, y, z)
        return f, f / self.local_lipschitz

    @property
    def local_lipschitz(self) -> float:
        """Trilinear interpolation of samples of a 1-Lipschitz distance keeps each partial
        derivative within [-1, 1] (a convex combination of finite differences), so |grad| <= sqrt 3."""
        return math.sqrt(3.0)

    def local_bounds(self):
        v, _ = self.mesh
        return v.min(0), v.max(0)


class MeshWarning(SdfbenchWarning):
    """A mesh the signed distance may get wrong (open or non-manifold): traced, with a warning."""


def _check_mesh(m, src: str, key: str) -> None:
    """trimesh's checks: inside-out winding is an error (its signed distance is negated: every
    surface pixel would be INVALID); open or non-manifold meshes are warned about (the sign of the
    distance is unreliable near their holes and seams)."""
    import warnings

    if m.is_winding_consistent and m.is_watertight and m.volume < 0:
        raise InputError(
            src, key, f"the faces are wound inward (volume {m.volume:.3g} < 0): flip their order"
        )
    problems = [
        w
        for w, bad in (
            ("open (not watertight)", not m.is_watertight),
            ("inconsistently wound", not m.is_winding_consistent),
        )
        if bad
    ]
    if problems:
        warnings.warn(
            MeshWarning(
                f"{src}: {key}: the mesh is {' and '.join(problems)}: its signed distance, "
                "and so the grid tracer, may be wrong near the defects"
            ),
            stacklevel=2,
        )


def _read_mesh(content: bytes, suffix: str):
    """A trimesh mesh from a file's bytes (the type from its suffix)."""
    import io

    import trimesh

    return trimesh.load(io.BytesIO(content), file_type=suffix.lstrip(".").lower(), force="mesh")


def _uniform_pins(v, key, src):
    """``uniforms = { iTime = 0.0, iResolution = [640, 480, 1] }``: name -> number or list."""
    out = {}
    for name, val in S.table(v, key, src).items():
        if isinstance(val, list):
            out[name] = tuple(S.number(x, f"{key}.{name}[{i}]", src) for i, x in enumerate(val))
        else:
            out[name] = S.number(val, f"{key}.{name}", src)
    return tuple(sorted(out.items()))


@register
@dataclass(frozen=True)
class GLSLMap(Node):
    """A user's GLSL map: a file beside the scene defining ``float map(vec3 p)`` (or a vec2 or
    vec4 map whose ``.x`` is the distance), read once at load and checked (`sdfbench.scene.glsl`).

    The GLSL backend traces it as written, in float32; the numpy side (the truth) evaluates its
    float64 rewrite on GL (`sdfbench.scene.glsl.evaluate_double`); OpenCL cannot run GLSL, so the
    OpenCL grid method reads the scene's samples (`Scene.opencl_shape`).  ``lipschitz`` is the
    declared constant L of map (1: a true distance), checked by sampling before certification;
    the step is map / L.  ``feature_size`` (optional) is the smallest feature, from which the
    grid and mesh resolutions derive."""

    file: str
    declared: float = 1.0
    uniforms: tuple = ()
    feature_size: float | None = None
    content: bytes = field(default=b"", repr=False)
    TYPE = "glsl"
    SUPPORTS = frozenset({"numpy", "grid", "glsl"})
    FIELDS = {
        "file": Field(S.string),
        "lipschitz": Field(S.positive, 1.0),
        "uniforms": Field(_uniform_pins, ()),
        "feature_size": Field(S.positive, None),
    }

    @classmethod
    def load_values(cls, values: dict, key: str, src: str, base_dir) -> dict:
        """`file` resolved against the scene file's folder, read, and checked as a map file."""
        from ..fileio import read_input, real_path
        from .glsl import UserGLSL

        path = real_path(Path(base_dir) / values["file"])
        try:
            content = read_input(path, "GLSL file")
        except InputError as e:
            raise InputError(src, f"{key}.file", f"{path}: {e.message}") from None
        try:
            text = content.decode("utf-8")
        except UnicodeDecodeError as e:
            raise InputError(
                str(path), f"byte {e.start}", "is not UTF-8 text (a GLSL file is text)"
            ) from None
        UserGLSL(text, str(path), "u", "map", dict(values["uniforms"]), f"{src}: {key}.uniforms")
        return {
            "file": str(path),
            "declared": values["lipschitz"],
            "uniforms": values["uniforms"],
            "feature_size": values["feature_size"],
            "content": content,
        }

    @cached_property
    def user(self):
        """The file checked and renamed (`sdfbench.scene.glsl.UserGLSL`), its prefix from its
        content and pins: two nodes of one file and pins share one copy of its functions."""
        import hashlib

        from .glsl import UserGLSL

        h = hashlib.sha256(self.content + repr(self.uniforms).encode()).hexdigest()[:8]
        return UserGLSL(
            self.content.decode("utf-8"), self.file, f"u{h}", "map", dict(self.uniforms)
        )

    def params(self) -> dict:
        """The file's content hash, not its path (the scene hash must not depend on where)."""
        import hashlib

        out = super().params()
        del out["content"]
        out["file"] = "sha256:" + hashlib.sha256(self.content).hexdigest()
        return out

    def local_fd(self, m, x, y, z):
        f = m.user_map(self, x, y, z)
        return (f, f) if self.declared == 1 else (f, f / self.declared)

    @property
    def local_lipschitz(self) -> float:
        return self.declared

    def feature_sizes(self):
        return (self.feature_size,) if self.feature_size else ()

    def local_bounds(self):
        return np.full(3, -INF), np.full(
            3, INF
        )  # a map has no bounds of its own: [bounds] give them


class SampledField(Node):
    """The scene's f sampled on a grid and read back trilinearly: what OpenCL runs of a scene it
    cannot write (a GLSL map), as it does a mesh's signed distance.  Not a scene node type."""

    TYPE = "sampled"
    SUPPORTS = frozenset({"grid", "numpy"})

    def __init__(self, values: np.ndarray, origin: np.ndarray, h: float, lipschitz: float):
        object.__setattr__(self, "transform", None)
        object.__setattr__(self, "unsafe_bound_scale", 1.0)
        object.__setattr__(self, "texture", None)
        self._field = (values, origin, h)
        self._L = lipschitz

    def local_fd(self, m, x, y, z):
        vals, origin, h = self._field
        f = m.grid_lookup(vals, origin, h, x, y, z)
        return f, f / self.local_lipschitz

    @property
    def local_lipschitz(self) -> float:
        """Trilinear samples of an L-Lipschitz f: each partial within L, so |grad| <= sqrt(3) L."""
        return math.sqrt(3.0) * self._L

    def feature_sizes(self):
        return ()

    def local_bounds(self):
        vals, origin, h = self._field
        return origin, origin + h * (np.array(vals.shape) - 1)


def supports(root: Node) -> frozenset:
    out = frozenset({"analytic", "numpy", "grid", "glsl"})
    for n in root.walk():
        out &= n.SUPPORTS
    return out
