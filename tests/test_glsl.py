"""The GLSL backend (sdfbench/gl.py, sdfbench/trace/glsl.py, sdfbench/codegen/glsl.py): the same
algorithms as the OpenCL kernels, so every bundled scene gives the same statuses on both; the GL
runtime's chunks, timers and time limit; compile errors that name the node; what is refused.
Skipped with the optional part's line where EGL and Mesa are missing (fails under CI=true)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SCENE_IDS, require

from sdfbench import gl, trace
from sdfbench.cli.main import main
from sdfbench.errors import DeviceError, InputError
from sdfbench.scene import model as S
from sdfbench.trace import glsl as tglsl


@pytest.fixture(scope="module", autouse=True)
def gl_here():
    require("gl")


# Every bundled scene, both tracers of both backends, at a small size: statuses are decided by
# the same tests on the same numbers, so they agree but for rounding at a decision's edge.
# Step counts agree where the march does; regula falsi's count (the grid's refinement, landing)
# depends on the last bits, and PoCL contracts a*b + c into a fused multiply-add, which
# llvmpipe's compute shaders never do.
SIZE = (64, 48)
STATUS_AGREEMENT = 0.999  # pixels of the same status, at least
SPHERE_STEPS_AGREEMENT = 0.99  # sphere tracing: pixels of the same step count, at least
GRID_STEPS_MEAN_RTOL = 0.03  # the grid tracer: mean step counts within this part of each other


@pytest.mark.parametrize("method", ["sphere", "grid"])
@pytest.mark.parametrize("name", SCENE_IDS)
def test_every_scene_gives_both_backends_the_same_statuses(scenes, name, method):
    sc = scenes[name]
    from sdfbench.methods import METHODS

    m = METHODS[method]
    if m.needs_on("glsl") not in sc.supports:  # a mesh: GLSL refuses what OpenCL does
        with pytest.raises(InputError, match="mesh: method grid only"):
            trace.render(sc, method, size=SIZE, backend="glsl")
        return
    if m.needs_on("opencl") not in sc.supports:  # a GLSL map: OpenCL's analytic tracers cannot
        with pytest.raises(InputError, match="cannot render"):
            trace.render(sc, method, size=SIZE)
        assert trace.render(sc, method, size=SIZE, backend="glsl").hit.any()
        return
    kw = {"res": 48} if method == "grid" else {}
    a = trace.render(sc, method, size=SIZE, **kw)
    b = trace.render(sc, method, size=SIZE, backend="glsl", **kw)
    assert b.meta["params"]["backend"] == "glsl" and b.meta["device"]["backend"] == "glsl"
    same = float((a.status == b.status).mean())
    # a GLSL map's OpenCL grid refines on the map's samples, not on the map: other f, near alike
    agreement = 0.99 if sc.user_maps else STATUS_AGREEMENT
    assert same >= agreement, (same, a.status_counts(), b.status_counts())
    if sc.user_maps:
        return
    both = a.hit & b.hit
    eps = a.meta["params"]["eps"]
    if both.any():  # hits within a step's tolerance of each other, normals alike
        t = np.abs(a.depth[both] - b.depth[both])
        assert np.percentile(t, 99) <= 2 * eps * max(1.0, float(np.abs(a.depth[both]).max()))
        cos = np.clip((a.normal[both] * b.normal[both]).sum(-1), -1, 1)
        assert np.percentile(np.degrees(np.arccos(cos)), 99) < 0.5
    if method == "sphere":
        steps = float((a.steps == b.steps).mean())
        assert steps >= SPHERE_STEPS_AGREEMENT, steps
    else:
        ma, mb = a.steps.mean(), b.steps.mean()
        assert abs(ma - mb) <= GRID_STEPS_MEAN_RTOL * ma, (ma, mb)


def test_the_image_sampler_and_central_normals_agree_too(scenes):
    sc = scenes["blobs"]  # its nodes all have the gradient
    a = trace.render(sc, "grid", size=SIZE, sampler="image")
    b = trace.render(sc, "grid", size=SIZE, sampler="image", backend="glsl")
    assert (a.status == b.status).mean() >= STATUS_AGREEMENT
    a = trace.render(sc, "sphere", size=SIZE, normals="central")
    b = trace.render(sc, "sphere", size=SIZE, normals="central", backend="glsl")
    g = trace.render(sc, "sphere", size=SIZE, backend="glsl")
    both = a.hit & b.hit
    cos = np.clip((a.normal[both] * b.normal[both]).sum(-1), -1, 1)
    assert np.percentile(np.degrees(np.arccos(cos)), 99) < 0.5
    # central differences are not the gradient: the two normals differ (a little) somewhere
    assert np.abs(g.normal[both] - b.normal[both]).max() > 0


def test_a_frame_in_chunks_of_rows_is_the_frame_in_one(scenes, monkeypatch):
    """7 rows a chunk (not a multiple of the 8-row work-group): the same frame bit for bit."""
    sc = scenes["csg"]
    whole = trace.render(sc, "sphere", size=(37, 29), backend="glsl")
    monkeypatch.setattr(tglsl, "CHUNK_ROWS", 7)
    parts = trace.render(sc, "sphere", size=(37, 29), backend="glsl")
    for k in ("depth", "status", "normal", "steps"):
        assert np.array_equal(getattr(whole, k), getattr(parts, k)), k


def _rows_program(size, chunk_rows=None, loop=""):
    src = f"""#version 450
layout(local_size_x = {gl.LOCAL[0]}, local_size_y = {gl.LOCAL[1]}) in;
layout(std430, binding = 4) buffer O {{ int o[]; }};
uniform int sdfb_row0, sdfb_rows, nx;
void main() {{
    const int x = int(gl_GlobalInvocationID.x), yl = int(gl_GlobalInvocationID.y);
    if (x >= nx || yl >= sdfb_rows) return;
    int v = (yl + sdfb_row0) * 1000 + x;
    {loop}
    o[yl * nx + x] = v;
}}
"""
    return gl.Program(
        "rows",
        src,
        size,
        uniforms={"nx": size[0]},
        outputs={"o": gl.Output(4, "i4")},
        chunk_rows=chunk_rows,
    )


@pytest.mark.parametrize("chunk_rows", [None, 1, 5, 8, 13])
def test_every_item_is_written_once_whatever_the_chunks(chunk_rows):
    w = gl.worker()
    h = w.prepare(_rows_program((21, 37), chunk_rows))
    r = w.run(h, warmup=1, repeats=2)
    w.release(h)
    y, x = np.mgrid[0:37, 0:21]
    assert np.array_equal(r.outputs["o"], y * 1000 + x)
    assert len(r.rounds_ms) == 3 and all(ms >= 0 for ms in r.rounds_ms)


def test_kernel_time_comes_from_gl_timer_queries(scenes):
    tr = trace.prepare(scenes["blobs"], "sphere", size=(160, 120), backend="glsl")
    times = tr.time(repeats=3, warmup=1)
    fr = tr.run()
    t = fr.meta["timings"]
    assert len(times) == 3 and all(ms > 0 for ms in times)
    assert t["kernel_ms"] > 0 and t["first_dispatch_ms"] > 0 and t["build_ms"] > 0
    assert t["kernel_ms"] < 1e3 * 60  # milliseconds, not nanoseconds
    assert "llvmpipe" in fr.meta["device"]["gl_renderer"] or fr.meta["device"]["gl_renderer"]


def test_a_shader_that_does_not_end_in_time_is_stopped_and_says_so():
    """A dispatch of minutes (llvmpipe's loop limiter ends a loop after 65535 iterations, so the
    work is many invocations of a long loop that the compiler cannot fold): the worker is killed
    at the limit, nothing is left behind, and the next use starts a new worker."""
    import os

    w = gl.worker()
    pid = w.proc.pid
    body = "v = v * 1664525 + o[(v >> 8) & 63]; " * 8
    h = w.prepare(
        _rows_program((1024, 1024), loop=f"for (int i = 0; i < 60000; ++i) {{ {body}o[x] = v; }}")
    )
    with pytest.raises(gl.GLTimeout, match="the long loop: no answer from GL in 2 s"):
        w.run(h, timeout=2, name="the long loop")
    assert not w.alive()
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # the worker is gone, not left behind
    assert gl.worker().alive()


def test_a_trace_that_llvmpipes_loop_limiter_would_cut_short_is_refused(scenes):
    from sdfbench.methods import METHODS
    from sdfbench.scene.params import resolve

    sc = scenes["blob-field"]  # 400 blobs: each evaluation walks a cell list
    n = tglsl.loop_iterations(
        sc, METHODS["sphere"], resolve("sphere", sc.render, {"max_steps": 4096})
    )
    assert n > tglsl.LLVMPIPE_LOOP_LIMIT
    if "llvmpipe" not in gl.info()["renderer"]:
        pytest.skip("a GPU's GL driver has no loop limiter")
    with pytest.raises(InputError, match="loop limiter") as e:
        trace.prepare(sc, "sphere", size=(8, 8), backend="glsl", max_steps=4096)
    assert e.value.source == "--max-steps"


def test_generated_code_that_does_not_compile_names_the_node(scenes, monkeypatch):
    from sdfbench.codegen import glsl as cg

    monkeypatch.setattr(cg.GLSLWriter, "sqrt", lambda self, a: self.call("sqrtt", a))
    with pytest.raises(DeviceError) as e:
        trace.render(scenes["csg"], "sphere", size=(8, 8), backend="glsl")
    msg = str(e.value)
    assert "an sdfbench bug" in msg and "generated line" in msg
    assert "(from shape.children[0].children[0] (box))" in msg, msg


def test_what_the_glsl_backend_does_not_take_is_refused(scenes, capsys, tmp_path):
    sc = scenes["sphere"]
    for kw, key in (({"lanes": 16}, "--lanes"), ({"precision": "double"}, "--precision")):
        with pytest.raises(InputError, match="the glsl backend of sphere takes") as e:
            trace.prepare(sc, "sphere", backend="glsl", **kw)
        assert e.value.source == key
    out = str(tmp_path / "f.npz")
    assert main(["render", "sphere", "--method", "segment", "--backend", "glsl", "--out", out]) == 2
    assert "not a parameter of method 'segment'" in capsys.readouterr().err
    bad = {
        "camera": {"eye": [0, 0, -3], "target": [0, 0, 0], "size": [8, 8]},
        "shape": {"type": "sphere", "radius": 1.0},
        "expect": {"sphere": {"glsl": {"params": {"lanes": 16}}}},
    }
    with pytest.raises(InputError, match="takes lanes 1 only") as e:
        S.from_dict(bad, source="s.toml")
    assert e.value.key == "expect.sphere.glsl.params.lanes"


def test_without_gl_the_backend_says_what_to_install(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("SDFBENCH_WITHOUT", "gl")
    out = tmp_path / "f.npz"
    assert main(["render", "sphere", "--backend", "glsl", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "libegl1 libgl1-mesa-dri libgl1" in err and not out.exists()


def test_the_standalone_map_is_the_scene_distance(scenes, rng):
    """`sdfbench glsl SCENE`: the pasted function, compiled in a shader of our own, gives the
    scene's d at random points (to float32 rounding)."""
    from sdfbench.codegen.glsl import standalone_map

    sc = scenes["smooth-displace"]
    text = standalone_map(sc.shape, "my_map")
    lo, hi = sc.bounds
    p = rng.uniform(lo, hi, size=(500, 3)).astype(np.float32)
    src = f"""#version 450
layout(local_size_x = {gl.LOCAL[0]}, local_size_y = {gl.LOCAL[1]}) in;
layout(std430, binding = 2) readonly buffer I {{ float pts[]; }};
layout(std430, binding = 4) writeonly buffer O {{ float o[]; }};
uniform int sdfb_row0, sdfb_rows;
{text}
void main() {{
    const int i = int(gl_GlobalInvocationID.x);
    if (i >= 500 || gl_GlobalInvocationID.y > 0u) return;
    o[i] = my_map(vec3(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]));
}}
"""
    w = gl.worker()
    h = w.prepare(
        gl.Program(
            "standalone",
            src,
            (500, 1),
            row_buffers={2: p.reshape(1, 500, 3)},
            outputs={"o": gl.Output(4, "f4")},
        )
    )
    d = w.run(h).outputs["o"].ravel()
    w.release(h)
    _, d_np = sc.fd(p.astype(np.float64))
    assert np.abs(d - d_np).max() <= 1e-5 * (1 + np.abs(d_np).max())
    assert main(["glsl", "blob-field"]) == 2  # its cell lists are too many for constants
