"""The node registry: every type has what it declares; OpenCL evaluates what numpy evaluates;
each Lipschitz constant is safe and not far too loose; each distance bound is safe."""

import numpy as np
import pytest
from conftest import SCENE_IDS, require

import sdfbench
from sdfbench import tolerances
from sdfbench.codegen.writer import CLWriter
from sdfbench.scene import model as S
from sdfbench.scene import nodes
from sdfbench.scene.evaluate import NumpyMath
from sdfbench.trace import probes

CAM = {"eye": [0, 0, -3], "target": [0, 0, 0], "size": [8, 8]}

# One sample per node type (the test below fails when a type is added without one).
SAMPLES = {
    "sphere": {"type": "sphere", "radius": 0.7, "center": [0.1, 0, 0]},
    "box": {
        "type": "box",
        "half_size": [0.5, 0.3, 0.2],
        "rotate": {"axis": [1, 1, 0], "degrees": 30},
    },
    "torus": {"type": "torus", "major": 0.6, "minor": 0.2},
    "cylinder": {"type": "cylinder", "radius": 0.4, "half_height": 0.5},
    "capsule": {"type": "capsule", "a": [-0.5, 0, 0], "b": [0.5, 0.2, 0], "radius": 0.2},
    "plane": {"type": "plane", "normal": [0.2, 1, 0.1], "offset": 0.1},
    "blobs": {
        "type": "blobs",
        "threshold": 0.4,
        "random": {"count": 30, "seed": 3, "extent": 0.6, "radius": 0.35},
    },
    "union": {
        "type": "union",
        "children": [
            {"type": "sphere", "radius": 0.5, "center": [0.3, 0, 0]},
            {"type": "box", "half_size": [0.3, 0.3, 0.3], "center": [-0.3, 0, 0]},
        ],
    },
    "intersection": {
        "type": "intersection",
        "children": [
            {"type": "sphere", "radius": 0.6},
            {"type": "box", "half_size": [0.5, 0.5, 0.5]},
        ],
    },
    "difference": {
        "type": "difference",
        "children": [
            {"type": "box", "half_size": [0.5, 0.5, 0.5]},
            {"type": "sphere", "radius": 0.6},
        ],
    },
    "smooth_union": {
        "type": "smooth_union",
        "k": 0.3,
        "children": [
            {"type": "sphere", "radius": 0.4, "center": [0.3, 0, 0]},
            {"type": "sphere", "radius": 0.4, "center": [-0.3, 0, 0]},
        ],
    },
    "morph": {
        "type": "morph",
        "weight": 0.3,
        "children": [
            {"type": "torus", "major": 0.6, "minor": 0.2},
            {"type": "sphere", "radius": 0.5, "scale": [1, 2, 1]},
        ],
    },
    "displace": {
        "type": "displace",
        "amplitude": 0.05,
        "frequency": 5.0,
        "children": [{"type": "sphere", "radius": 0.6}],
    },
}
GRID_ONLY = {"mesh"}
USER_GLSL = {"glsl"}  # a user's GLSL map: tests/test_user_glsl.py
# a second sample where a type's code has a path of its own: blobs of several radii (the emitted
# distance bound takes one square root after the loop where they share one, `CLWriter.blobs`)
VARIANTS = {
    "blobs-radii": {
        "type": "blobs",
        "threshold": 0.4,
        "radius": [0.3, 0.45, 0.25, 0.5, 0.35, 0.4, 0.3, 0.55],
        "centers": [
            [0.3, 0, 0],
            [-0.3, 0.1, 0],
            [0, 0.35, 0.1],
            [0.1, -0.3, -0.2],
            [0.5, 0.4, 0.3],
            [-0.5, -0.4, 0.2],
            [0, 0, 0.5],
            [0.2, 0.1, -0.5],
        ],
    },
}


def sample_scene(t):
    raw = {"camera": CAM, "shape": {**SAMPLES, **VARIANTS}[t]}
    if t == "plane":
        raw["bounds"] = {"min": [-1, -1, -1], "max": [1, 1, 1]}
    return S.from_dict(raw, source=f"sample-{t}")


def test_every_type_has_a_sample_and_declares_its_paths():
    assert set(SAMPLES) | GRID_ONLY | USER_GLSL == set(nodes.NODE_TYPES)
    for t, cls in nodes.NODE_TYPES.items():
        assert cls.TYPE == t and isinstance(cls.FIELDS, dict)
        # every type owns its knowledge: function, bounds, feature sizes, loading (no type -> lambda
        # table elsewhere, so a new primitive cannot silently lack a feature size)
        for hook in ("local_fd", "local_bounds", "feature_sizes"):
            assert getattr(cls, hook) is not getattr(nodes.Node, hook), (t, hook)
        assert callable(cls.load_values)
        if t in SAMPLES:
            sc = sample_scene(t)
            feats = sc.shape.feature_sizes()
            assert isinstance(feats, tuple) and all(v > 0 for v in feats), t
        if "analytic" in cls.SUPPORTS:
            sc = sample_scene(t)
            f, d = sc.shape.fd(NumpyMath, np.zeros(3), np.zeros(3), np.zeros(3))  # numpy evaluator
            assert f.shape == (3,) and np.all(np.isfinite(f))
            w = CLWriter()
            sc.shape.fd(w, w.var("x"), w.var("y"), w.var("z"))  # OpenCL emitter
            assert w.lines
        else:
            assert "grid" in cls.SUPPORTS


def test_code_holds_only_the_scene_nodes(scenes):
    from sdfbench.codegen.emit import emit_scene

    src = emit_scene(scenes["sphere"].shape).source
    assert "sqrt" in src and "for (" not in src and "sin(" not in src  # no blob loop, no noise
    src = emit_scene(scenes["blobs"].shape).source
    assert "for (int k" in src and "sin(" not in src


def _points(sc, rng, n=4000):
    lo, hi = sc.bounds
    ext = hi - lo
    return rng.uniform(lo - 0.2 * ext, hi + 0.2 * ext, size=(n, 3))


def _all_scenes(scenes):
    out = dict(scenes)
    out.update({f"sample-{t}": sample_scene(t) for t in [*SAMPLES, *VARIANTS]})
    return out


@pytest.mark.parametrize("name", SCENE_IDS + [f"sample-{t}" for t in [*SAMPLES, *VARIANTS]])
def test_opencl_matches_numpy(scenes, name, rng):
    sc = _all_scenes(scenes)[name]
    if sc.user_maps:  # test_user_glsl.py: OpenCL reads its samples
        pytest.skip("OpenCL runs a GLSL map's float64 samples (Scene.opencl_shape), not the map")
    p = _points(sc, rng, 2000 if "field" in name else 8000)
    f_np, d_np = sc.fd(p)
    scale = float(np.max(sc.bounds[1] - sc.bounds[0]))
    f32, d32 = probes.eval_cl(sc, p, precision="float")
    tol = tolerances.EVAL_F32_RTOL * (1 + np.abs(f_np)) * max(1.0, scale)
    assert np.all(np.abs(f32 - f_np) <= tol), np.abs(f32 - f_np).max()
    assert np.all(
        np.abs(d32 - d_np) <= tolerances.EVAL_F32_RTOL * (1 + np.abs(d_np)) * max(1.0, scale)
    )
    f64, d64 = probes.eval_cl(sc, p, precision="double")
    assert np.allclose(f64, f_np, rtol=1e-10, atol=1e-12) and np.allclose(
        d64, d_np, rtol=1e-10, atol=1e-12
    )


@pytest.mark.parametrize("name", SCENE_IDS + [f"sample-{t}" for t in [*SAMPLES, *VARIANTS]])
def test_glsl_matches_numpy(scenes, name, rng):
    """The third backend of the node math (`sdfbench.codegen.glsl`): f, d and, where the tree
    has one, the analytic gradient at the same points, to float32's rounding."""
    require("gl")
    from sdfbench.trace.glsl import eval_glsl

    sc = _all_scenes(scenes)[name]
    p = _points(sc, rng, 2000 if "field" in name else 8000)
    f_np, d_np = sc.fd(p)
    scale = float(np.max(sc.bounds[1] - sc.bounds[0]))
    f, d, g = eval_glsl(sc, p)
    assert np.all(
        np.abs(f - f_np) <= tolerances.EVAL_F32_RTOL * (1 + np.abs(f_np)) * max(1.0, scale)
    )
    assert np.all(
        np.abs(d - d_np) <= tolerances.EVAL_F32_RTOL * (1 + np.abs(d_np)) * max(1.0, scale)
    )
    assert (g is not None) == sc.shape.has_gradient
    if g is not None:  # against central differences of numpy's float64 f
        h = 1e-6 * max(1.0, scale)
        g_np = np.stack([(sc.f(p + h * e) - sc.f(p - h * e)) / (2 * h) for e in np.eye(3)], -1)
        assert np.allclose(g, g_np, rtol=1e-3, atol=1e-3 * np.abs(g_np).max())


@pytest.mark.parametrize("t", sorted(SAMPLES))
def test_lipschitz_constant_safe_and_tight(t, rng):
    sc = sample_scene(t)
    L = sc.shape.lipschitz
    p = _points(sc, rng, 20000)
    q = _points(sc, rng, 20000)
    fa, fb = sc.f(p), sc.f(q)
    slope = np.abs(fa - fb) / np.linalg.norm(p - q, axis=-1)
    assert slope.max() <= L * (1 + tolerances.LIPSCHITZ_SAFETY_RTOL), f"slope {slope.max()} > L {L}"
    # tight: the largest |grad f| (central differences at many points of the box) reaches L/2.
    # Exact SDFs have |grad f| = 1 almost everywhere.  Blobs peak inside the cluster, where
    # neighbouring blobs' slopes add up; at the surface they are lower (the local bound's job).
    x = _points(sc, rng, 100_000)
    h = 1e-6
    g = np.stack([(sc.f(x + h * e) - sc.f(x - h * e)) / (2 * h) for e in np.eye(3)], -1)
    top = np.linalg.norm(g, axis=-1).max()
    assert top >= tolerances.LIPSCHITZ_TIGHT_FRACTION * L, (
        f"max |grad f| {top:.3g} < L/2 = {L / 2:.3g}"
    )


def _bound_violations(sc, rng, n=3000, k=24):
    """Points q within |d(p)| of p where f changes sign: a safe bound has none."""
    p = _points(sc, rng, n)
    f, d = sc.fd(p)
    dirs = rng.normal(size=(n, k, 3))
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    radius = np.abs(d)[:, None, None] * rng.uniform(0, 1, size=(n, k, 1)) ** (1 / 3) * (1 - 1e-9)
    fq = sc.f(p[:, None, :] + dirs * radius)
    return int(np.sum(np.sign(fq) * np.sign(f)[:, None] < 0))


@pytest.mark.parametrize("name", SCENE_IDS + [f"sample-{t}" for t in [*SAMPLES, *VARIANTS]])
def test_distance_bound_is_safe(scenes, name, rng):
    sc = _all_scenes(scenes)[name]
    if sc.user_maps:  # its f runs on GL
        require("gl")
    assert _bound_violations(sc, rng, n=800 if "field" in name else 3000) == 0


def test_unsafe_bound_scale_is_caught_by_the_safety_check(rng):
    sc = S.from_dict(
        {"camera": CAM, "shape": {"type": "sphere", "radius": 0.5, "unsafe_bound_scale": 3.0}}
    )
    assert sc.unsafe
    assert _bound_violations(sc, rng) > 0


def test_blob_local_bound_beats_the_global_one(scenes, rng):
    """The local bound's steps are many times longer than f / L_global near a field of blobs."""
    sc = scenes["blob-field"]
    p = _points(sc, rng, 2000)
    f, d = sc.fd(p)
    out = f > 0
    L_global = sum(nodes.WYVILL_SLOPE / r for r in sc.shape.radii_array)
    assert np.median(d[out] / (f[out] / L_global)) > 20


def test_blob_cell_lists_give_the_same_field(scenes, rng, monkeypatch):
    """From BLOB_CELLS_MIN blobs the evaluators go through cell lists: f must be exactly that of
    the loop over every blob, and the bound never looser (a lower bound on the far blobs'
    distance), inside the cells, on their faces and outside the box; the sphere tracer's steps,
    which is what the far term is for, about the same."""
    from sdfbench.scene import blobs as backends

    sc = scenes["blob-field"]
    blobs = sc.shape
    cells = backends.blob_cells(blobs.centers_array, blobs.radii_array)
    assert cells is not None and cells.count.mean() < len(blobs.centers) / 10
    lo, hi = cells.lo, cells.hi
    p = rng.uniform(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo), size=(3000, 3))
    p[:500, 0] = lo[0] + cells.size * rng.integers(0, cells.n[0], 500)  # on cell faces
    f_cells, d_cells = sc.fd(p)
    steps_cells = sdfbench.render(sc, "sphere", size=(48, 36)).steps.mean()
    monkeypatch.setattr(backends, "BLOB_CELLS_MIN", 10**9)
    assert backends.blob_cells(blobs.centers_array, blobs.radii_array) is None
    f_all, d_all = sc.fd(p)
    steps_all = sdfbench.render(sc, "sphere", size=(48, 36)).steps.mean()
    assert np.array_equal(f_cells, f_all)
    # the cell lists sum the near blobs' slopes in another order: equal to float64 rounding
    assert np.all(d_cells <= d_all + 1e-12 * np.abs(d_all))
    # at these points the median is 0.81 (the far term is shorter in empty space and outside the
    # box), but the rays step where the near blobs bound them: the same steps within 2%
    assert np.median(d_cells / d_all) > 0.5
    assert abs(steps_cells / steps_all - 1) < 0.02, (steps_cells, steps_all)


GRADIENT_TREE = {
    "type": "union",
    "rotate": {"axis": [1, 2, 0.5], "degrees": 40},
    "scale": [1.0, 0.7, 1.3],
    "translate": [0.1, 0, 0],
    "children": [
        SAMPLES["blobs"],
        {
            "type": "intersection",
            "children": [
                {"type": "sphere", "radius": 0.5, "center": [0.6, 0.2, 0]},
                {"type": "sphere", "radius": 0.45, "center": [0.8, 0.2, 0], "scale": [1, 1.5, 1]},
            ],
        },
    ],
}


@pytest.mark.parametrize(
    "kw, tol",
    [
        ({"precision": "double"}, 1e-6),
        ({}, 2e-5),
        ({"lanes": 16}, 2e-5),
        ({"backend": "glsl"}, 2e-5),
    ],
    ids=["double", "float", "lanes16", "glsl"],
)
def test_analytic_normals_are_the_gradient(kw, tol):
    """Where every node of a tree has a closed-form gradient (`Node.has_gradient`: blobs, spheres,
    union, intersection, under rotation and non-uniform scale), the kernels' normals are it: the
    unit gradient of numpy's float64 f by central differences at each hit (independent of the
    emitted code), to float32's rounding (`tol`, radians).  A missing rotation, scale or sign
    would be off by far more."""
    from sdfbench.trace import render

    if kw.get("backend") == "glsl":
        require("gl")
    sc = S.from_dict(
        {
            "camera": {"eye": [0, 0.5, -3], "target": [0, 0, 0], "size": [40, 30]},
            "shape": GRADIENT_TREE,
        }
    )
    assert (
        sc.shape.has_gradient
        and not S.from_dict({"camera": CAM, "shape": SAMPLES["smooth_union"]}).shape.has_gradient
    )  # the others: six evaluations of f
    fr = render(sc, "sphere", **kw)
    o, d = sc.camera.rays()
    p = (o + fr.depth[..., None].astype(float) * d)[fr.hit]
    h = 1e-6
    g = np.stack([(sc.f(p + h * e) - sc.f(p - h * e)) / (2 * h) for e in np.eye(3)], -1)
    g /= np.linalg.norm(g, axis=-1, keepdims=True)
    assert fr.hit.sum() > 200
    err = np.linalg.norm(fr.normal[fr.hit] - g, axis=-1)  # the chord: the angle in radians
    assert err.max() < tol, f"normal error max {err.max():.3g} rad"


# each work-item: 16 points, their f from scene_fL (from scene_fg_packet where the tree has its
# gradient) and from scene_fd_packet
F_IN_LANES = """
__kernel void f_in_lanes(__global const real* P, __global const float* x, __global const float* y,
                         __global const float* z, __global float* f_alone, __global float* f_fd) {
    const int i = get_global_id(0);
    const floatL px = vloadL(i, x), py = vloadL(i, y), pz = vloadL(i, z);
    floatL f, d;
    scene_fd_packet(px, py, pz, P, (intL)(-1), &f, &d);
    vstoreL(scene_fL(px, py, pz, P, (intL)(-1)), i, f_alone);
    vstoreL(f, i, f_fd);
}
"""


# each work-item: a packet of 16 points, its f and gradient from scene_fg_packet (whose blob loop
# visits only the blobs whose support reaches the box of the masked lanes' points) and, lane by
# lane, from the scalar scene_fg (every blob)
FG_IN_LANES = """
__kernel void fg_in_lanes(__global const real* P, __global const float* x, __global const float* y,
                          __global const float* z, __global const int* mask, __global float* packet,
                          __global float* scalar, const int packets) {
    const int i = get_global_id(0), n = packets * LANES;
    if (i >= packets) return;  // the runtime pads the range
    floatL f, gx, gy, gz;
    scene_fg_packet(vloadL(i, x), vloadL(i, y), vloadL(i, z), P, vloadL(i, mask), &f, &gx, &gy, &gz);
    vstoreL(f, i, packet); vstoreL(gx, i, packet + n); vstoreL(gy, i, packet + 2 * n); vstoreL(gz, i, packet + 3 * n);
    for (int j = LANES * i; j < LANES * i + LANES; ++j) {
        real sf, sx, sy, sz;
        scene_fg(x[j], y[j], z[j], P, &sf, &sx, &sy, &sz);
        scalar[j] = sf; scalar[n + j] = sx; scalar[2 * n + j] = sy; scalar[3 * n + j] = sz;
    }
}
"""


@pytest.mark.parametrize("lanes", [8, 16])
def test_blob_cull_in_lanes_is_exact(lanes):
    """The packet form's f and gradient skip the blobs whose support misses the box of the
    masked lanes' points (`CLWriter._blob_cull_loop`).  A skipped blob adds exactly nothing, so
    they must be the scalar code's (every blob, in order) bit for bit, where a cull test that
    rounding can cross would drop a blob's last terms, which float32 sees down to 1 - u^2 of
    about 2e-4 (C(u^2) goes as 0.56 (1 - u^2)^2 to the support's edge): packets of 8 and 16 points
    spread from 1e-4 to 1 around a point, packets in a small cap of one blob's support from 1e-6
    to 3e-3 of its radius inside its edge (a few lanes just outside), and lanes outside the mask
    far away, NaN or infinite (which must not widen or poison the box: their values are not
    compared).  A cull radius^2 0.4% short of the support's fails it."""
    import pyopencl as cl

    from sdfbench.codegen.emit import emit_scene
    from sdfbench.methods import TRACER_FILES
    from sdfbench.trace import programs
    from sdfbench.trace import runtime as clrt

    sc = S.from_dict({"camera": CAM, "shape": GRADIENT_TREE})
    blobs = sc.shape.children[0]
    rng = np.random.default_rng(11)
    lo, hi = sc.bounds
    packets = []
    for spread in (1e-4, 1e-2, 0.1, 1.0):  # a packet's points around a point of the bounds
        c = rng.uniform(lo, hi, (64, 1, 3))
        packets.append(c + rng.normal(0, spread, (64, lanes, 3)))
    # on the edge of a blob's support, in its local frame, mapped to the tree's frame: the blobs
    # sit under the union's rotation, scale and translation
    # (a packet's lanes on one blob's edge, in a cap of about 0.01 rad: a box that small lists few
    # blobs)
    k = np.repeat(rng.integers(0, len(blobs.centers_array), (64, 1)), lanes, 1)
    u = rng.normal(size=(64, 1, 3)) + rng.normal(0, 0.01, (64, lanes, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    depth = 10 ** rng.uniform(-6, -2.5, (64, 1)) * rng.uniform(
        -0.2, 1, (64, lanes)
    )  # a packet's depth inside
    edge = blobs.centers_array[k] + u * (blobs.radii_array[k] * (1 - depth))[..., None]
    tr = sc.shape.transform  # world p = R (s q) + t
    packets.append((edge * np.asarray(tr.scale)) @ tr.matrix.T + np.asarray(tr.translate))
    p = np.concatenate(packets).astype(np.float32)
    mask = np.where(rng.random(p.shape[:2]) < 0.8, -1, 0).astype(np.int32)
    off = mask == 0
    p[off] = rng.choice(
        np.array([[50.0, 50, 50], [np.nan] * 3, [np.inf, -np.inf, 0]], np.float32), off.sum()
    )
    p = p.reshape(-1, 3)
    rt = clrt.runtime()
    code = emit_scene(sc.shape, packet=lanes)
    prg = rt.build(
        programs.program_source(code, *TRACER_FILES, "packet.cl") + FG_IN_LANES,
        ("-D", f"LANES={lanes}"),
    )
    n = len(p)
    out = [rt.empty(4 * n * 4) for _ in range(2)]
    rt.launch(
        cl.Kernel(prg, "fg_in_lanes"),
        (n // lanes,),
        rt.buffer(code.params.astype(np.float32)),
        *(rt.buffer(np.ascontiguousarray(p[:, j])) for j in range(3)),
        rt.buffer(mask.ravel()),
        *out,
        np.int32(n // lanes),
    ).wait()
    packet, scalar = (np.empty((4, n), np.float32) for _ in range(2))
    for host, dev in zip((packet, scalar), out):
        cl.enqueue_copy(rt.queue, host, dev)
    on = mask.ravel() != 0
    assert np.array_equal(packet[:, on].view(np.uint32), scalar[:, on].view(np.uint32))
    assert (
        np.abs(scalar[0, on] - sc.f(p[on].astype(np.float64))).max() < 1e-5
    )  # and it is the tree's f


@pytest.mark.parametrize("name", ["blob-field", "gradient-tree"])
def test_f_alone_in_lanes_is_the_f_of_fd(scenes, name):
    """The packet kernels' f alone (probes, regula falsi) comes from the gradient's evaluation
    where the tree has one, whose blob loop skips the blobs beyond their support: it must be the
    f of scene_fd_packet bit for bit (and numpy's float64 f to float32's rounding), over the
    bounds and near the surface, with the blob cell lists (blob-field) and without them (the tree's
    blobs, under a union, an intersection of spheres and a transform)."""
    import pyopencl as cl

    from sdfbench.codegen.emit import emit_scene
    from sdfbench.methods import TRACER_FILES
    from sdfbench.trace import programs
    from sdfbench.trace import runtime as clrt

    sc = scenes.get(name) or S.from_dict({"camera": CAM, "shape": GRADIENT_TREE})
    assert sc.shape.has_gradient
    rng = np.random.default_rng(7)
    lo, hi = sc.bounds
    p = rng.uniform(lo, hi, (4096, 3))
    f64 = sc.f(p)
    p = np.concatenate(
        [p, p[np.argsort(np.abs(f64))[:1024]] + rng.normal(0, 1e-3, (1024, 3))]
    ).astype(np.float32)
    rt = clrt.runtime()
    code = emit_scene(sc.shape, packet=16)
    src = programs.program_source(code, *TRACER_FILES, "packet.cl") + F_IN_LANES
    prg = rt.build(src, ("-D", "LANES=16"))
    out = [rt.empty(len(p) * 4) for _ in range(2)]
    rt.launch(
        cl.Kernel(prg, "f_in_lanes"),
        (len(p) // 16,),
        rt.buffer(code.params.astype(np.float32)),
        *(rt.buffer(np.ascontiguousarray(p[:, k])) for k in range(3)),
        *out,
    ).wait()
    alone, fd = (np.empty(len(p), np.float32) for _ in range(2))
    for host, dev in zip((alone, fd), out):
        cl.enqueue_copy(rt.queue, host, dev)
    assert np.array_equal(alone.view(np.uint32), fd.view(np.uint32))
    assert np.abs(alone - sc.f(p.astype(np.float64))).max() < 1e-5
