"""The mesh reference: the scene's float64 f sampled on a grid, meshed by marching cubes
(scikit-image), ray cast with Embree (embreex), with a per-pixel error bound and a certificate.

Time split in ``meta["timings"]``: sampling, marching cubes, BVH build, ray cast.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import DeviceError, InputError
from ..frame import (
    CERTIFIED,
    DISAGREE,
    EXACT,
    HIT,
    INSIDE,
    MESH_ONLY,
    MISS,
    NO_HIT,
    TRUTH_NAMES,
    Frame,
)
from ..pinhole import clip_to_bounds  # the tracers clip the same way (trace/rays.py)
from ..scene import lighting, sampling, textures
from ..scene.model import Scene
from ..stats import stats
from ..versions import library_versions, usable_cores
from . import certify, closed_form, lipschitz


def _stats4(a: np.ndarray) -> dict:
    return stats(a, ("p50", "p99", "max", "mean"))


MIN_RES, MAX_RES = 128, 512
FEATURE_SAMPLES = 4  # default resolution puts this many samples across the smallest feature

# Numerical constants of the mesh reference (used here only; tolerances.py holds the shared ones).
# Exact zeros of f at the samples leave holes in marching cubes: they are moved outside by this
# fraction of a voxel, far below any error the reference reports.
ZERO_NUDGE_VOXELS = 1e-12
# Central differences of the float64 f for gradients: a step of this fraction of a voxel sits
# between float64 rounding (f ~ 1, 1e-16 / 1e-3 h) and curvature error (h^2 1e-6).
GRADIENT_STEP_VOXELS = 1e-3
# The first-order error estimate |f| / |grad f . d| is inf where the ray is tangent: below this
# fraction of |grad f| the slope counts as zero.
GRAZING_SLOPE = 1e-9
# Newton projection of mesh vertices onto f = 0 (mesh_measures) counts as landed when |f| is
# below this fraction of max(1, h): a millionth of a voxel at the coarsest scale.
ON_SURFACE_F = 1e-6
TINY = 1e-300  # a floor under norms, so a zero vector divides to 0, not NaN


@dataclass
class Mesh:
    """Triangle mesh in world coordinates with outward winding.

    vertices : (V, 3) float64; faces : (F, 3) int32; grid : the sampling grid it came from.
    """

    vertices: np.ndarray
    faces: np.ndarray
    grid: sampling.Grid
    info: dict

    def face_normals(self) -> np.ndarray:
        v = self.vertices[self.faces]
        n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        return n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), TINY)


def smallest_feature(scene: Scene) -> float:
    """The smallest length a primitive of the scene is made of (radius, half-size, thickness x 2)."""
    return scene.smallest_feature


def default_res(scene: Scene) -> int:
    """Samples along the longest axis so the smallest feature gets FEATURE_SAMPLES samples."""
    ext = float(np.max(scene.bounds[1] - scene.bounds[0]))
    feat = smallest_feature(scene)
    want = (
        math.ceil(FEATURE_SAMPLES * ext / feat) + 1 + 2 * sampling.PAD
        if math.isfinite(feat)
        else 256
    )
    return int(np.clip(want, MIN_RES, MAX_RES))


def exact_mesh(scene: Scene) -> Mesh | None:
    """The scene's own triangle mesh when its root is a plain mesh node: then Embree on it is the
    exact reference (no marching-cubes error)."""
    from ..scene.nodes import MeshNode

    root = scene.shape
    if not isinstance(root, MeshNode) or root.transform is not None or root.unsafe_bound_scale != 1:
        return None
    v, f = root.mesh
    _, origin, h = root.sdf
    mesh = Mesh(v, f.astype(np.int32), sampling.Grid(origin, h, root.sdf[0].shape), {})
    mesh.info = {
        "res": None,
        "exact": True,
        "h": h,
        "vertices": len(v),
        "faces": len(f),
        "smallest_feature_resolved": 0.0,
        **_topology(mesh),
        "timings": {"sampling_s": 0.0, "marching_cubes_s": 0.0},
    }
    return mesh


def build_mesh(scene: Scene, res: int, *, cube: bool = False) -> Mesh:
    """Sample f, run marching cubes, orient the mesh outward, check it is closed."""
    from skimage.measure import marching_cubes

    if "numpy" not in scene.supports:
        raise InputError(
            scene.path,
            "shape",
            "has no numpy evaluator (mesh nodes: use Embree on the mesh itself)",
        )
    grid = sampling.sampling_grid(scene.bounds, res, cube=cube)
    sampling.check_memory(
        grid.count * 8 * 3, f"a {'x'.join(map(str, grid.shape))} float64 sample grid"
    )
    t0 = time.perf_counter()
    vals = sampling.sample(scene.f, grid)
    t1 = time.perf_counter()
    # exact zeros at the level can leave holes: nudge them to the outside by a tiny amount
    zeros = int(np.count_nonzero(vals == 0))
    vals[vals == 0] = ZERO_NUDGE_VOXELS * grid.h
    if not (vals.min() < 0 < vals.max()):
        raise InputError(scene.path, "shape", f"no surface inside the sampling domain at res {res}")
    verts, faces, _, _ = marching_cubes(vals, level=0.0, spacing=(grid.h,) * 3)
    verts = verts + grid.origin  # skimage adds no origin
    faces = faces.astype(np.int32)
    t2 = time.perf_counter()
    mesh = Mesh(verts, faces, grid, {})
    # orientation: f < 0 inside; outward normals must point along grad f at the face centres
    c = verts[faces].mean(1)
    sample_idx = np.linspace(0, len(faces) - 1, min(len(faces), 2000)).astype(int)
    g = _gradient(scene, c[sample_idx], grid.h * GRADIENT_STEP_VOXELS)
    agree = np.sum(np.sum(g * mesh.face_normals()[sample_idx], -1) > 0)
    if agree < len(sample_idx) / 2:
        mesh.faces = faces[:, ::-1].copy()
    mesh.info = {
        "res": res,
        "grid_shape": list(grid.shape),
        "h": grid.h,
        "origin": grid.origin.tolist(),
        "vertices": len(verts),
        "faces": len(faces),
        "zeros_nudged": zeros,
        "smallest_feature_resolved": 2 * grid.h,
        **_topology(mesh),
        "timings": {"sampling_s": t1 - t0, "marching_cubes_s": t2 - t1},
    }
    return mesh


MESHES_KEPT_BYTES = 256 * 2**20  # the meshes a process keeps for reuse (mesh_of), oldest dropped
_MESHES: OrderedDict = OrderedDict()  # (scene hash, res, cube) -> Mesh, the newest last
_MESHES_LOCK = threading.Lock()  # bench cells may run in threads (an executor)
_BUILDING: dict = {}  # (scene hash, res, cube) -> the lock its one builder holds while it builds


def mesh_of(scene: Scene, res: int, *, cube: bool = False) -> Mesh:
    """`build_mesh`, built once per scene and resolution in a process: a report's and a test
    session's references, goldens and bench cells of one scene share its build (the sphere's
    res-128 mesh was built 13 times in the suite, 1.5 s each).  Threads that ask for the same mesh
    at once wait for one build.  Its ``info["timings"]`` are that build's.  Meshes are kept while
    they total under `MESHES_KEPT_BYTES`; callers only read them."""
    key = (scene.hash, int(res), bool(cube))
    with _MESHES_LOCK:
        mesh = _MESHES.get(key)
        if mesh is not None:
            _keep(key, mesh)
            return mesh
        building = _BUILDING.setdefault(key, threading.Lock())
    with building:  # the first thread builds; the others wait here, then find its mesh
        with _MESHES_LOCK:
            mesh = _MESHES.get(key)
        if mesh is None:  # the first thread (or the next, after a build that raised)
            mesh = build_mesh(scene, res, cube=cube)
        with _MESHES_LOCK:  # kept and the build lock dropped at once: no thread sees neither
            _keep(key, mesh)
            if _BUILDING.get(key) is building:
                del _BUILDING[key]
    return mesh


def _keep(key, mesh: Mesh) -> None:
    """`mesh` as the newest of `_MESHES`, the oldest dropped past `MESHES_KEPT_BYTES` (the newest
    always kept); the caller holds `_MESHES_LOCK`."""
    _MESHES[key] = mesh
    _MESHES.move_to_end(key)
    while (
        len(_MESHES) > 1
        and sum(m.vertices.nbytes + m.faces.nbytes for m in _MESHES.values()) > MESHES_KEPT_BYTES
    ):
        _MESHES.popitem(last=False)


def _topology(mesh: Mesh) -> dict:
    """Closed and outward? Counts edges used once (open boundary) and checks the signed volume."""
    f = mesh.faces
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    boundary = int(np.sum(counts == 1))
    v = mesh.vertices[f]
    volume = float(np.sum(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2]))) / 6)
    return {
        "watertight": boundary == 0 and bool(np.all(counts == 2)),
        "open_boundary_edges": boundary,
        "nonmanifold_edges": int(np.sum(counts > 2)),
        "signed_volume": volume,
        "outward": volume > 0,
    }


def _gradient(scene: Scene, p: np.ndarray, h: float) -> np.ndarray:
    """Central-difference gradient of the float64 f at points (n, 3)."""
    g = np.empty_like(p)
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        g[:, i] = (scene.f(p + e) - scene.f(p - e)) / (2 * h)
    return g


class Caster:
    """Embree (embreex) ray caster over a mesh, split over threads (embreex releases the GIL).

    Attributes
    ----------
    threads : int
        The threads each `cast` splits its rays over: by default the cores this process may use
        (`versions.usable_cores`), as the tracers' CPU device uses every core, so that a speed
        ratio against Embree compares the same cores.
    build_s : float
        Seconds the BVH build took.
    """

    def __init__(self, mesh: Mesh, *, threads: int | None = None):
        self.threads = int(threads) if threads is not None else usable_cores()
        if self.threads < 1:
            raise ValueError(f"Caster: threads must be >= 1, got {threads!r}")
        try:
            from embreex import mesh_construction, rtcore_scene
        except ImportError as e:
            raise DeviceError(
                f"embreex is not importable ({e}); the mesh reference needs it"
            ) from None
        t = time.perf_counter()
        self.scene = rtcore_scene.EmbreeScene()
        # embree operates on float32 values
        mesh_construction.TriangleMesh(self.scene, mesh.vertices.astype(np.float32), mesh.faces)
        self.scene.run(
            np.zeros((1, 3), np.float32), np.array([[0, 0, 1]], np.float32), output=1
        )  # builds the BVH
        self.build_s = time.perf_counter() - t

    def cast(self, o: np.ndarray, d: np.ndarray, tfar: np.ndarray):
        """(t, primID) for rays (n, 3) float32 up to tfar (n,); t = inf and -1 on a miss; the rays
        split over `threads` threads (no more threads than rays)."""
        n = len(o)
        threads = max(1, min(self.threads, n))
        t = np.full(n, np.inf, np.float32)
        prim = np.full(n, -1, np.int32)

        def run(s, e):
            r = self.scene.run(o[s:e], d[s:e], dists=tfar[s:e].copy(), output=1)
            ok = r["primID"] >= 0
            t[s:e][ok] = r["tfar"][ok]
            prim[s:e] = r["primID"]

        bounds = np.linspace(0, n, threads + 1).astype(int)
        ths = [
            threading.Thread(target=run, args=(bounds[i], bounds[i + 1])) for i in range(threads)
        ]
        for th in ths:
            th.start()
        for th in ths:
            th.join()
        return t, prim


def face_distance(scene: Scene, mesh: Mesh, faces: np.ndarray) -> np.ndarray:
    """(len(faces),) float64: the measured distance of each triangle to the true surface, the
    largest first-order distance |f| / |grad f| at its three vertices and its centre."""
    v = mesh.vertices[mesh.faces[faces]]
    p = np.concatenate([v, v.mean(1, keepdims=True)], 1).reshape(-1, 3)
    return _surface_distance(scene, p, mesh.grid.h).reshape(len(faces), 4).max(1)


def _surface_distance(scene: Scene, p: np.ndarray, h: float) -> np.ndarray:
    g = _gradient(scene, p, h * GRADIENT_STEP_VOXELS)
    return np.abs(scene.f(p)) / np.maximum(np.linalg.norm(g, axis=-1), TINY)


# Peak host memory of a mesh reference per pixel, measured (/usr/bin/time's maximum RSS of
# `reference` at two sizes, the difference over the pixels): 898 bytes on the sphere, 990 on blobs
# (the rays, Embree's hits and the certification's float64 brackets); rounded up.
REFERENCE_BYTES_PER_PIXEL = 1100


@dataclass(frozen=True)
class MeshHits:
    """Embree's first hits on a mesh for a camera's n = W x H rays, row-major (`cast_mesh`):
    what a mesh renderer sees, before the true f is consulted.

    Attributes
    ----------
    o, d : (n, 3) float64
        The rays' origins and unit directions.
    t0, t1 : (n,) float64
        Each ray's entry into and exit from the bounds (t_max applied).
    inbounds : (n,) bool
        The rays that meet the bounds.
    t_mesh : (n,) float64
        The mesh hit's ray parameter: +inf on a miss or INSIDE; the entry where `entry_hit`.
    status : (n,) uint8
        MISS, HIT or INSIDE (a back face first from inside the solid).
    prim : (n,) int32
        The hit triangle, -1 on a miss.
    normal_face : (n, 3) float64
        The hit triangle's unit normal; 0 where `status` is not HIT.
    entry_hit : (n,) bool
        A back face first after entering from outside: the bounds cut the solid, the hit is
        at the entry.
    size : (int, int)
        (W, H) of the image the rays fill.
    cast_s : float
        Seconds Embree's cast took.
    caster : Caster
        The caster it came from (its BVH, reused by the shadow rays).
    """

    o: np.ndarray
    d: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    inbounds: np.ndarray
    t_mesh: np.ndarray
    status: np.ndarray
    prim: np.ndarray
    normal_face: np.ndarray
    entry_hit: np.ndarray
    size: tuple[int, int]
    cast_s: float
    caster: Caster

    @property
    def bvh_build_s(self) -> float:
        """Seconds the caster's BVH build took."""
        return self.caster.build_s

    @cached_property
    def on_mesh(self) -> np.ndarray:
        """(n,) bool: the rays that hit a triangle (HIT, not at the bounds' entry)."""
        return (self.status == HIT) & ~self.entry_hit

    @cached_property
    def points(self) -> np.ndarray:
        """(n, 3) float64: the hit points o + t_mesh d; the origin where there is no hit."""
        return self.o + np.where(np.isfinite(self.t_mesh), self.t_mesh, 0.0)[:, None] * self.d

    def image(self, a: np.ndarray) -> np.ndarray:
        """Per-ray values (n, ...) as an image (H, W, ...)."""
        W, H = self.size
        return a.reshape(H, W, *a.shape[1:])


def cast_mesh(
    scene: Scene, mesh: Mesh, size=None, t_max: float | None = None, caster: Caster | None = None
) -> MeshHits:
    """Embree on the mesh for the camera's rays at `size`, without the true f: what a mesh
    renderer sees.  `caster`: one built for `mesh` already (its BVH is reused)."""
    cam = scene.camera.with_size(size)
    W, H = cam.size
    o, d = cam.rays()
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    t0, t1, ok = clip_to_bounds(scene.bounds, o, d)
    t1 = np.minimum(t1, t_max or scene.render.get("t_max", 100.0))
    caster = caster or Caster(mesh)
    start = o + t0[:, None] * d  # Embree has no tnear: start the rays at the bounds
    tc = time.perf_counter()
    t, prim = caster.cast(
        start.astype(np.float32),
        d.astype(np.float32),
        np.where(ok, np.maximum(t1 - t0, 0), 0).astype(np.float32),
    )
    cast_s = time.perf_counter() - tc
    hitmask = ok & (prim >= 0)
    depth = np.full(W * H, np.inf)
    depth[hitmask] = t0[hitmask] + t[hitmask]
    status = np.full(W * H, MISS, np.uint8)
    nface = np.zeros((W * H, 3))
    nface[hitmask] = mesh.face_normals()[prim[hitmask]]
    back = hitmask & (np.sum(nface * d, -1) > 0)
    status[hitmask] = HIT
    # a back face first: the ray starts inside the solid (INSIDE); if it entered the bounds from
    # outside, the surface is cut by the bounds and the tracers call the entry point a hit
    from_outside = back & (t0 > 0)
    status[back & ~from_outside] = INSIDE
    depth[back & ~from_outside] = np.inf
    depth[from_outside] = t0[from_outside]
    nface[status != HIT] = 0
    return MeshHits(
        o, d, t0, t1, ok, depth, status, prim, nface, from_outside, (W, H), cast_s, caster
    )


def footprint(scene: Scene, t: np.ndarray, H: int) -> np.ndarray:
    """A pixel's width at distance t (kernels/texture.cl's formula): t x 2 tan(fov / 2) / H."""
    return np.where(np.isfinite(t), t, 1.0) * 2 * math.tan(math.radians(scene.camera.fov_y) / 2) / H


SHADOW_MESH_OFFSET = 4  # occlusion rays start this many times the local mesh error off the mesh
SHADOW_MESH_FLOOR = 0.1  # ... and at least this fraction of a voxel (the triangles' size)
TERMINATOR_SINE = math.sin(math.radians(2.0))  # |n . l| below this: the terminator band, not judged


def mesh_shadows(
    scene: Scene, hits: MeshHits, e_pix: np.ndarray, normal: np.ndarray, hit: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray]:
    """The reference's shadow mask: Embree occlusion rays from each mesh hit (the depth_mesh
    point) along the face normal, offset by SHADOW_MESH_OFFSET x the local mesh error (the
    certified point may lie that far below the mesh, which would shadow it by its own triangles)
    and at least SHADOW_MESH_FLOOR voxels, toward each light up to the bounds' exit or a point light.
    A hit whose true normal faces away (n . l <= 0) is in shadow, the tracers' rule.

    Returns (shadow, judged), (H, W, n_lights) uint8 0 / 1 and bool: judged where the pixel is a
    hit, not on the terminator band (|n . l| < TERMINATOR_SINE: a normal error flips it) and not
    on a shadow boundary (a 4-neighbour of another value: a pixel straddles it).
    """
    from scipy.ndimage import binary_dilation, binary_erosion

    W, H = hits.size
    k = np.flatnonzero(hit)
    xm = hits.points[k]
    off = np.maximum(SHADOW_MESH_OFFSET * e_pix[k], SHADOW_MESH_FLOOR * h)
    nface = hits.normal_face[k]
    nf = np.where(np.any(nface != 0, -1, keepdims=True), nface, normal[k])
    start = xm + off[:, None] * nf
    shadow = np.zeros((W * H, len(scene.lights)), np.uint8)
    judged = np.zeros((W * H, len(scene.lights)), bool)
    for i, light in enumerate(scene.lights):
        l = light.direction(start)
        t0, t1, ok = clip_to_bounds(scene.bounds, start, l)
        reach = np.where(ok, t1, 0.0)
        if light.type == "point":
            reach = np.minimum(reach, np.linalg.norm(np.asarray(light.position) - start, axis=-1))
        _, prim = hits.caster.cast(
            start.astype(np.float32), l.astype(np.float32), np.maximum(reach, 0).astype(np.float32)
        )
        ndl = np.sum(normal[k] * light.direction(xm), -1)
        shadow[k, i] = ((ndl <= 0) | (prim >= 0)).astype(np.uint8)
        img = shadow[:, i].reshape(H, W).astype(bool)
        hitimg = hit.reshape(H, W)
        edge = (binary_dilation(img & hitimg) & binary_dilation(~img & hitimg)) | (
            hitimg & ~binary_erosion(hitimg, border_value=1)
        )
        judged[k, i] = np.abs(ndl) >= TERMINATOR_SINE
        judged[:, i] &= ~edge.ravel()
    return shadow.reshape(H, W, -1), judged.reshape(H, W, -1)


def mesh_method_frame(scene: Scene, mesh: Mesh, size=None, caster: Caster | None = None) -> Frame:
    """The mesh as a renderer (bench's ``mesh`` method): Embree's hit on the marching-cubes mesh
    and the triangle's normal, to be judged against a fixed certified reference (certifying its
    own hits would make it judge itself)."""
    hits = cast_mesh(scene, mesh, size, caster=caster)
    W, H = hits.size
    return Frame(
        depth=hits.image(hits.t_mesh).astype(np.float32),
        status=hits.image(hits.status),
        normal=hits.image(hits.normal_face).astype(np.float32),
        steps=np.zeros((H, W), np.int32),
        meta={
            "scene": scene.name,
            "scene_hash": scene.hash,
            "method": "mesh",
            "params": {"res": mesh.info["res"]},
            "size": [W, H],
            "voxel": mesh.grid.h,
        },
    )


def reference_frame(
    scene: Scene,
    res: int | None = None,
    *,
    size=None,
    mesh: Mesh | None = None,
    t_max: float | None = None,
) -> Frame:
    """Render the mesh reference frame with certified depth (docs/design.md, Truth classes: depth
    float64, depth_mesh, normal_face, truth, depth_error_bound; `certify`).

    In phases: Embree's hits on the mesh (`cast_mesh`); their certification against the float64
    f (`_certify_hits`); the certified surface's status, normals and depth
    (`_certified_surface`); the shading of a lit scene (`_shade`); what was done (`_meta`)."""
    W, H = size or scene.camera.size
    sampling.check_memory(
        W * H * REFERENCE_BYTES_PER_PIXEL,
        f"a {W}x{H} certified reference",
        flag="--size",
        fix="give a smaller --size (the reference is certified per pixel)",
    )
    declared = lipschitz.check_declared(scene)  # a user's map: its constant checked, then trusted
    res = res or default_res(scene)
    mesh = mesh or exact_mesh(scene) or mesh_of(scene, res)
    exact = bool(mesh.info.get("exact"))
    hits = cast_mesh(scene, mesh, size, t_max)
    W, H = hits.size
    tc = time.perf_counter()
    cert, e_face, first_order = _certify_hits(scene, mesh, hits, exact)
    certify_s = time.perf_counter() - tc
    hit, status, normal, depth = _certified_surface(scene, hits, cert, exact, mesh.grid.h)
    frame = Frame(
        depth=hits.image(depth),
        status=hits.image(status),
        normal=hits.image(normal).astype(np.float32),
        steps=np.zeros((H, W), np.int32),
        extra={
            "normal_face": hits.image(hits.normal_face).astype(np.float32),
            "depth_mesh": hits.image(hits.t_mesh).astype(np.float32),
            "truth": hits.image(cert.truth),
            "depth_error_bound": hits.image(cert.bound).astype(np.float32),
        },
    )
    if scene.lights:  # Embree's shadows, then the tracers' shading from the certified surface
        _shade(scene, frame, hits, cert, hit, normal, e_face, mesh.grid.h)
    # float32 rounds: the stored bound must still hold for the stored float64 depth
    b32 = frame.extra["depth_error_bound"]
    low = b32 < hits.image(cert.bound)
    b32[low] = np.nextafter(b32[low], np.float32(np.inf))
    frame.meta = _meta(scene, mesh, hits, cert, res, first_order, certify_s)
    frame.meta["certificate"] = (
        {
            "kind": "exact_mesh",
            "smallest_feature_resolved": 0.0,
            "smallest_feature_in_scene": 0.0,
            "features_unresolved": False,
            "note": "Embree on the scene's own mesh: exact up to float32",
        }
        if exact
        else certificate(scene, frame, size=size)
    )
    if declared:  # "certified given L = 1 (sampled max 0.97)"
        frame.meta["certificate"].update(lipschitz=declared, given=lipschitz.describe(declared))
    if "uv" in frame.extra:
        frame.meta["uv_texels"] = scene.texture.texels
    return frame


def _certify_hits(
    scene: Scene, mesh: Mesh, hits: MeshHits, exact: bool
) -> tuple[certify.Certified, np.ndarray, dict]:
    """`reference_frame`'s certification: (the certified depths, each ray's measured mesh error
    (n,) float64, the first-order estimate's record).  On an exact mesh Embree's hit is the truth
    (up to its float32) and the mesh error 0."""
    n = len(hits.t_mesh)
    status, t_mesh = hits.status, hits.t_mesh
    if exact:
        hit = status == HIT
        cert = certify.Certified(
            np.where(hit, t_mesh, np.inf),
            np.zeros(n),
            np.where(hit, EXACT, NO_HIT).astype(np.uint8),
            np.zeros(n, np.int64),
            {},
        )
        return cert, np.zeros(n), {}
    # the mesh's measured distance to the true surface: its triangle's, or at the hit if farther
    on = hits.on_mesh
    e_face = np.zeros(n)
    faces, inv = np.unique(hits.prim[on], return_inverse=True)
    e_face[on] = face_distance(scene, mesh, faces)[inv]
    e_face[on] = np.maximum(e_face[on], _surface_distance(scene, hits.points[on], mesh.grid.h))
    cert = certify.certify(
        scene,
        hits.o,
        hits.d,
        hits.t0,
        hits.t1,
        hits.inbounds & (status != INSIDE),
        np.where(status == INSIDE, np.inf, t_mesh),
        hits.normal_face,
        e_face,
    )
    first_order = _first_order_safety(scene, hits.o, hits.d, t_mesh, cert, mesh.grid.h)
    return cert, e_face, first_order


def _certified_surface(
    scene: Scene, hits: MeshHits, cert: certify.Certified, exact: bool, h: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The certified root's (hit (n,) bool, status (n,) uint8, unit normal (n, 3) float64, depth
    (n,) float64): HIT where f's first hit is known or the mesh's is all there is; the normal
    f's gradient there (the triangle's on an exact mesh).  Widens ``cert.bound`` by the reach of
    f's rounding."""
    o, d = hits.o, hits.d
    hit = (hits.status == HIT) | (
        np.isin(cert.truth, (CERTIFIED, DISAGREE)) & np.isfinite(cert.depth)
    )
    status = np.where(hit, HIT, np.where(hits.status == HIT, MISS, hits.status)).astype(np.uint8)
    x = o[hit] + cert.depth[hit, None] * d[hit]
    g = hits.normal_face[hit] if exact else _gradient(scene, x, h * GRADIENT_STEP_VOXELS)
    gn = np.linalg.norm(g, axis=-1, keepdims=True)
    normal = np.zeros((len(o), 3))
    normal[hit] = np.where(gn > 0, g / np.maximum(gn, TINY), -d[hit])
    depth = np.where(hit, cert.depth, np.inf)
    if not exact:  # the bracket holds the root of the rounded f: widen it by the rounding's reach
        c1 = (cert.truth[hit] == CERTIFIED) & (cert.bound[hit] > 0)
        idx = np.flatnonzero(hit)[c1]
        cert.bound[idx] += certify.rounding_margin(x[c1], np.sum(g[c1] * d[idx], -1))
    return hit, status, normal, depth


def _shade(
    scene: Scene,
    frame: Frame,
    hits: MeshHits,
    cert: certify.Certified,
    hit: np.ndarray,
    normal: np.ndarray,
    e_face: np.ndarray,
    h: float,
) -> None:
    """A lit scene's ``shadow``, ``shadow_judged`` (Embree's occlusion rays), the textures'
    ``uv`` and ``uv_fallback`` where they have them, and ``color`` (the tracers' shading code from
    the certified depth and true normals) into ``frame.extra``."""
    frame.extra["shadow"], frame.extra["shadow_judged"] = mesh_shadows(
        scene, hits, e_face, normal, hit, h
    )
    albedo = _albedo(scene, frame, hits, cert, hit, normal) if scene.textured else None
    frame.extra["color"] = lighting.shade_frame(scene, frame, albedo)


def _albedo(
    scene: Scene,
    frame: Frame,
    hits: MeshHits,
    cert: certify.Certified,
    hit: np.ndarray,
    normal: np.ndarray,
) -> np.ndarray:
    """(H, W, 3) float64: the textures' numpy float64 albedo at the certified points with true
    normals (the particle texture's exact flow, not its channels); ``uv`` (and ``uv_fallback``)
    into ``frame.extra`` where the texture has them."""
    from ..scene.evaluate import NumpyMath

    W, H = hits.size
    o, d = hits.o, hits.d
    xh = np.where(hit[:, None], o + np.where(hit, cert.depth, 0.0)[:, None] * d, 0.0)
    albedo = np.zeros((W * H, 3))
    if scene.texture is not None and scene.texture.type == "particle":
        albedo[hit], uv, fb = textures.exact_albedo(scene.texture, scene.f, xh[hit])
        frame.extra["uv_fallback"] = np.zeros((H, W), bool)
        frame.extra["uv_fallback"].reshape(-1)[hit] = fb
    else:
        with np.errstate(invalid="ignore", divide="ignore"):  # off the hits the normal is 0
            alb = scene.shape.albedo(
                NumpyMath,
                tuple(xh.T),
                tuple(xh.T),
                tuple(normal.T),
                footprint(scene, cert.depth, H),
                tuple(scene.bounds),
                scene.texture,
            )
        albedo[hit] = np.stack(np.broadcast_arrays(*alb), -1)[hit]
        if textures.uv_texture(scene.shape, scene.texture):  # planar: (u, v) at the points
            uv = np.stack(
                np.broadcast_arrays(*scene.texture.uv(NumpyMath, *scene.bounds, *xh.T)[:2]), -1
            )[hit]
    if textures.uv_texture(scene.shape, scene.texture):
        frame.extra["uv"] = np.zeros((H, W, 2), np.float32)
        frame.extra["uv"].reshape(-1, 2)[hit] = uv
    return albedo.reshape(H, W, 3)


def _meta(
    scene: Scene,
    mesh: Mesh,
    hits: MeshHits,
    cert: certify.Certified,
    res: int,
    first_order: dict,
    certify_s: float,
) -> dict:
    """A reference frame's ``meta`` but its certificate: the mesh, the counts per truth class and
    why, the evaluations of f a ray took, the timings of each phase."""
    W, H = hits.size
    counts = np.bincount(cert.truth, minlength=len(TRUTH_NAMES))
    ev = cert.evaluations[hits.inbounds]
    timings = {
        **mesh.info["timings"],
        "bvh_build_s": hits.bvh_build_s,
        "ray_cast_s": hits.cast_s,
        "rays_per_s": W * H / hits.cast_s if hits.cast_s > 0 else None,
        "certify_s": certify_s,
    }
    return {
        "scene": scene.name,
        "scene_hash": scene.hash,
        "method": "mesh",
        "reference_algorithm": REFERENCE_ALGORITHM,
        "params": {"res": res},
        "size": [W, H],
        "voxel": mesh.grid.h,
        "camera": {k: getattr(scene.camera, k) for k in ("eye", "target", "up", "fov_y")},
        "mesh": {k: v for k, v in mesh.info.items() if k != "timings"},
        "truth": {
            "counts": {n: int(c) for n, c in zip(TRUTH_NAMES, counts)},
            "reasons": cert.reasons,
            "evaluations_per_ray": {
                "mean": float(ev.mean()) if ev.size else 0.0,
                "p99": float(np.percentile(ev, 99)) if ev.size else 0.0,
                "max": int(ev.max()) if ev.size else 0,
            },
            "first_order_estimate": first_order,
        },
        "unsafe_bounds": scene.unsafe,
        "versions": library_versions(),
        "timings": timings,
    }


# Bumped whenever the reference's algorithm changes what it stores: golden references and cached
# ones built by another version are stale.
REFERENCE_ALGORITHM = 4  # 3: a root f brackets is certified wherever the mesh hit (lost features);
#                           4: the marches cover the ray by segments too (segment-bounded scenes)


def _first_order_safety(scene, o, d, t_mesh, cert, h) -> dict:
    """How the old first-order estimate |f| / |grad f . d| at the mesh hit fares as an error bar
    of the mesh's depth: on certified pixels, the fraction where it covers |t_mesh - t_true|; on
    mesh-only pixels, its statistics (the only error bar they have)."""
    out = {}
    meshed = np.isfinite(t_mesh)  # a lost feature's pixel is certified with no mesh hit to estimate
    for name, sel in (
        ("certified", (cert.truth == CERTIFIED) & meshed),
        ("mesh_only", (cert.truth == MESH_ONLY) & meshed),
    ):
        if not sel.any():
            continue
        x = o[sel] + t_mesh[sel, None] * d[sel]
        g = _gradient(scene, x, h * GRADIENT_STEP_VOXELS)
        with np.errstate(divide="ignore", invalid="ignore"):
            est = np.abs(scene.f(x)) / np.abs(np.sum(g * d[sel], -1))
        if name == "certified":
            err = np.abs(t_mesh[sel] - cert.depth[sel])
            out[name] = {
                "covers_fraction": float(np.mean(est >= err)),
                "pixels": int(sel.sum()),
                "estimate_over_error_median": float(np.median(est[err > 0] / err[err > 0]))
                if np.any(err > 0)
                else None,
            }
        else:
            out[name] = {**_stats4(est), "pixels": int(sel.sum())}
    return out


def certificate(scene: Scene, frame: Frame, *, size=None) -> dict:
    """How far the reference is from the truth: counts per truth class, and where the scene has a
    closed form, the certified depth against it (relative error, and whether the bound holds)."""
    h = frame.meta["voxel"]
    truth = frame.extra["truth"]
    cert = {
        "kind": "certified",
        "smallest_feature_resolved": 2 * h,
        "smallest_feature_in_scene": smallest_feature(scene),
        "certified_fraction": float(np.mean(truth[frame.hit] == CERTIFIED))
        if frame.hit.any()
        else None,
    }
    cert["features_unresolved"] = bool(
        cert["smallest_feature_in_scene"] < cert["smallest_feature_resolved"]
    )
    cam = scene.camera.with_size(size)
    o, d = cam.rays()
    t_cf = closed_form.first_hit(scene.shape, o, d, bounds=scene.bounds)
    if t_cf is None:
        return cert
    ok = truth == CERTIFIED
    both = ok & np.isfinite(t_cf)
    err = np.abs(frame.depth[both] - t_cf[both])
    b = frame.extra["depth_error_bound"][both].astype(float)
    mesh_err = np.abs(
        frame.extra["depth_mesh"][frame.hit & np.isfinite(t_cf)]
        - t_cf[frame.hit & np.isfinite(t_cf)]
    )
    cert.update(
        {
            "kind": "closed_form",
            "error": _stats4(err),
            "relative_error_max": float((err / t_cf[both]).max()) if err.size else None,
            "mask_mismatch": int(np.sum((frame.hit != np.isfinite(t_cf)) & (truth != DISAGREE))),
            "bound_covers_fraction": float(np.mean(b >= err)) if err.size else None,
            "mesh_error": _stats4(mesh_err),
            "mesh_error_voxels": _stats4(mesh_err / h),
        }
    )
    return cert


def _hausdorff(mesh: Mesh, coarse: Mesh, samples: int) -> dict:
    """`mesh_measures`' two-sided Hausdorff distance, or {"unavailable": why}."""
    from ..system import status

    part = status("meshlab")  # pymeshlab, and the system's libGL.so.1 that it loads
    if not part.present:
        return {"unavailable": part.line()}
    try:
        import pymeshlab

        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(mesh.vertices, mesh.faces))
        ms.add_mesh(pymeshlab.Mesh(coarse.vertices, coarse.faces))
        kw = dict(
            savesample=False,
            samplevert=True,
            sampleedge=True,
            samplefauxedge=False,
            sampleface=True,
            samplenum=samples,
            maxdist=pymeshlab.PercentageValue(100),
        )
        a = ms.get_hausdorff_distance(sampledmesh=0, targetmesh=1, **kw)
        b = ms.get_hausdorff_distance(sampledmesh=1, targetmesh=0, **kw)
    except Exception as e:  # noqa: BLE001 (a library failure: say which, go on)
        return {"unavailable": f"pymeshlab: {type(e).__name__}: {e}"}
    return {
        "max": max(a["max"], b["max"]),
        "mean": (a["mean"] + b["mean"]) / 2,
        "coarse_res": coarse.info["res"],
        "samples": samples,
    }


def mesh_measures(
    scene: Scene, mesh: Mesh, coarse: Mesh, *, samples: int = 20000, seed: int = 0
) -> dict:
    """Mesh-level error bars, each from a library that shares no code with the ray cast:

    - ``hausdorff``: two-sided Hausdorff distance between the meshes at res and res/2
      (pymeshlab; every parameter explicit: vertices, edges and faces sampled, `samples` points,
      no distance cut-off, since its defaults sample 8 points a face and drop far samples);
    - ``surface_to_mesh``: libigl's signed distance (pseudonormal sign) from points on the true
      surface (mesh vertices projected onto f = 0 by two Newton steps on the float64 f) to the mesh.

    A library that cannot be imported is named with the reason, and its measure left out
    (pymeshlab is the ``measures`` extra: it is 280 MB, and the bundled scenes' goldens carry
    their measures).
    """
    out: dict = {"hausdorff": _hausdorff(mesh, coarse, samples)}
    try:
        import igl

        rng = np.random.default_rng(seed)
        idx = rng.choice(len(mesh.vertices), size=min(samples, len(mesh.vertices)), replace=False)
        x = mesh.vertices[idx]
        for _ in range(2):  # Newton onto f = 0
            g = _gradient(scene, x, mesh.grid.h * GRADIENT_STEP_VOXELS)
            x = x - (scene.f(x) / np.maximum((g * g).sum(-1), TINY))[:, None] * g
        s = igl.signed_distance(
            x, mesh.vertices, mesh.faces, sign_type=igl.SIGNED_DISTANCE_TYPE_PSEUDONORMAL
        )[0]
        ok = np.abs(scene.f(x)) < ON_SURFACE_F * max(1.0, mesh.grid.h)
        out["surface_to_mesh"] = {
            **_stats4(np.abs(s[ok])),
            "points": int(ok.sum()),
            "voxels_max": float(np.abs(s[ok]).max() / mesh.grid.h) if ok.any() else None,
        }
    except Exception as e:  # noqa: BLE001
        out["surface_to_mesh"] = {"unavailable": f"libigl: {type(e).__name__}: {e}"}
    return out
