"""OpenCL runtime: explicit device selection (never the interactive prompt) and build failures
that show the numbered source and the build log."""

import numpy as np
import pytest

from sdfbench import trace as tracers
from sdfbench.errors import DeviceError, InputError
from sdfbench.trace import runtime as clrt


def test_device_selection(monkeypatch):
    default = clrt.select_device()
    assert "portable computing language" in default.platform.name.lower()
    assert clrt.select_device("0:0") is not None and clrt.select_device("0") is not None
    assert clrt.describe(clrt.select_device("pocl")) == clrt.describe(default)
    monkeypatch.setenv("PYOPENCL_CTX", "0:0")
    assert clrt.select_device() is not None
    with pytest.raises(InputError, match="no OpenCL device matches"):
        clrt.select_device("no-such-vendor")


def test_build_failure_shows_numbered_source_and_log():
    rt = clrt.runtime()
    src = "__kernel void broken(__global float* a) {\n    a[0] = undefined_name;\n}\n"
    with pytest.raises(DeviceError) as e:
        rt.build(src)
    text = str(e.value)
    assert "    2 |     a[0] = undefined_name;" in text
    assert "undefined_name" in text.split("--- source ---")[0]  # the compiler's log names it


# N lanes (floatN): every builtin that builtins.cl replaces, on vectors and on scalars; each
# work-item writes 8 N floats.  sin is PoCL's library call in both builds (builtins.cl only splits
# its float16 form in halves).
BUILTINS_PROBE = """
__kernel void probe(__global const float* a, __global const float* b, __global float* out) {
    const int i = get_global_id(0);
    const floatN x = vloadN(i, a), y = vloadN(i, b);
    const float s = a[N * i], t = b[N * i];
    const float sn = isnan(s) ? 0 : s, tn = isnan(t) ? 0 : t;  // min/max of a NaN are undefined
    float r[N];
    int m[N];
    vstoreN(fmin(x, y) + 2 * fmax(x, 0.5f), 0, r);
    vstoreN(isnan(x) * 3 + isfinite(y) * 5 + (x < y), 0, m);
    __global float* o = out + 8 * N * i;
    for (int j = 0; j < N; ++j) { o[j] = r[j]; o[N + j] = m[j]; }
    vstoreN(select(x, y, isnan(x) | (y > x)), 2, o);
    vstoreN(sqrt(fabs(x)) + floor(y) - clamp(x, -1.0f, 1.0f) + sin(isfinite(x) ? x : 0), 3, o);
    vstoreN(mix(x, y, 0.25f) + min(isnan(x) ? 0 : x, y) - max(isnan(y) ? 1 : y, 2.0f), 4, o);
    const float sc[16] = {any(isnan(x)), all(x == x), isnan(s), isfinite(t), fmin(s, t), fmax(s, t),
                          sqrt(fabs(s)), clamp(s, 0.0f, 1.0f), min(sn, tn), max(sn, tn), mix(s, t, 0.5f),
                          floor(t), fabs(t), dot((float3)(s, t, 1), (float3)(t, s, 2)), sin(tn), 0};
    for (int j = 0; j < 16; ++j) o[5 * N + j] = sc[j];
    for (int j = 5 * N + 16; j < 8 * N; ++j) o[j] = 0;
}
"""


def _probe(lanes: int) -> str:
    return (
        BUILTINS_PROBE.replace("floatN", f"float{lanes}")
        .replace("vloadN", f"vload{lanes}")
        .replace("vstoreN", f"vstore{lanes}")
        .replace("N", str(lanes))
    )


@pytest.mark.parametrize("lanes", [8, 16])
def test_inline_builtins_match_the_opencl_builtins(lanes):
    """kernels/builtins.cl (PoCL CPU) against PoCL's own builtins, bit for bit, on NaN, +-inf,
    +-0, denormals and ordinary values."""
    import numpy as np
    import pyopencl as cl

    rt = clrt.runtime()
    if not rt.inline_builtins:
        pytest.skip("builtins.cl is active on PoCL's CPU device only")
    special = np.array(
        [
            np.nan,
            np.inf,
            -np.inf,
            0.0,
            -0.0,
            1e-40,
            -1e-40,
            1.0,
            -1.0,
            0.5,
            -2.5,
            3.7,
            1e30,
            -1e30,
            2.0,
            0.25,
        ],
        np.float32,
    )
    rng = np.random.default_rng(0)
    a = np.concatenate([np.repeat(special, 16), rng.normal(0, 3, 256)]).astype(np.float32)
    b = np.concatenate([np.tile(special, 16), rng.normal(0, 3, 256)]).astype(np.float32)
    n = a.size // lanes
    src = _probe(lanes)
    if lanes == 16 and not rt.pocl_avx512:
        # PoCL 3.0 compiling for a target without AVX-512 (here a Zen 4 EPYC taken for znver3) turns
        # library calls with float16 arguments into no kernel at all (warm kernel cache), or into
        # one that crashes (cold cache): a 512-bit vector changes the call's ABI.  There is no
        # reference to compare with; builtins.cl's own 16-lane build is checked by the tracer tests
        pytest.skip(
            f"PoCL's target {rt.pocl_target} has no AVX-512: its float16 library calls cannot be built"
        )
    library_prg = cl.Program(rt.ctx, src).build()
    outs = []
    for prg in (rt.build(src), library_prg):
        out = rt.empty(4 * 8 * lanes * n)
        cl.Kernel(prg, "probe")(rt.queue, (n,), None, rt.buffer(a), rt.buffer(b), out)
        host = np.empty(8 * lanes * n, np.float32)
        cl.enqueue_copy(rt.queue, host, out)
        outs.append(host)
    inline, library = outs
    assert np.array_equal(inline.view(np.uint32), library.view(np.uint32)) or np.array_equal(
        inline, library, equal_nan=True
    ), np.flatnonzero(~((inline == library) | (np.isnan(inline) & np.isnan(library))))


def _outputs_on_poisoned_buffers(monkeypatch, scene, pattern: int) -> dict:
    """The transforms' and tracers' outputs with every buffer the runtime allocates filled with
    the byte `pattern` first."""
    import pyopencl as cl

    from sdfbench.trace.distance import vector_transform

    rt = clrt.runtime()
    fresh = clrt.Runtime.empty

    def poisoned(self, nbytes):
        buf = fresh(self, nbytes)
        cl.enqueue_fill_buffer(self.queue, buf, np.uint8(pattern), 0, buf.size).wait()
        return buf

    monkeypatch.setattr(clrt.Runtime, "empty", poisoned)
    rt.kept.clear()  # scratch buffers kept from earlier transforms hold another pattern
    inside = np.zeros((9, 20, 13), bool)
    inside[2:7, 3:15, 4:10] = True
    inside[4, 8, 6] = False
    out = {v: vector_transform(inside, 0.5, rt, variant=v)[0] for v in ("full", "paper")}
    for method, lanes in (("sphere", 1), ("sphere", 16), ("grid", 1), ("grid", 8), ("segment", 16)):
        f = tracers.render(
            scene, method, size=(13, 7), lanes=lanes, **({"res": 24} if method == "grid" else {})
        )
        out.update({(method, lanes, k): v for k, v in f.arrays().items() if k != "meta"})
    rt.kept.clear()
    monkeypatch.undo()
    return out


def test_no_kernel_reads_memory_no_kernel_wrote(monkeypatch, scenes):
    """Fresh device buffers hold anything on a GPU (PoCL happens to hand out zeroed pages): the
    transforms (both variants), the tracers (scalar and packet) and the shadow, texture and
    shading passes of a lit scene give the same bits whether every buffer starts as 0x00 or 0xFF.
    Oclgrind's uninitialised-value mode cannot judge this: it reports dt_pass and dt_paper_plane
    even where the host wrote every buffer first (tests/test_oclgrind.py)."""
    zero = _outputs_on_poisoned_buffers(monkeypatch, scenes["textured-blobs"], 0x00)
    ones = _outputs_on_poisoned_buffers(monkeypatch, scenes["textured-blobs"], 0xFF)
    assert zero.keys() == ones.keys() and ("sphere", 16, "shadow") in zero
    for k in zero:
        np.testing.assert_array_equal(zero[k], ones[k], err_msg=str(k))


def test_gpu_run_exits_at_once_without_its_device(tmp_path):
    """benchmarks/gpu_run.py (the prepared GPU run) on a machine without the device it asks for:
    status 3 and a JSON saying so, within seconds (it runs fully on PoCL with --device pocl)."""
    import json
    import subprocess
    import sys
    import time

    from conftest import ROOT

    out = tmp_path / "gpu.json"
    t = time.monotonic()
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "gpu_run.py"),
            str(out),
            "--device",
            "no-such-gpu",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 3, r.stderr
    assert time.monotonic() - t < 30
    assert "no OpenCL device matches" in json.loads(out.read_text())["error"]


def test_one_work_group_size_per_kernel():
    """nd_range: the first axis padded to a multiple of its work-group extent, the others as
    they are; on PoCL's CPU device one fixed work-group of up to 16 along the first axis (so a
    kernel is compiled once, not once per frame size), the driver's choice elsewhere.  That the
    padded work-items touch nothing is Oclgrind's check (tests/test_oclgrind.py: 13x7 frames,
    the (14, 13, 40) and 13^3 grids)."""
    rt = clrt.runtime(None)
    for size, first in [
        ((13, 7), 16),
        ((1024, 1024), 16),
        ((1,), 1),
        ((3, 5, 2), 4),
        ((5, 1), 8),
        ((17,), 16),
    ]:
        g, local = rt.nd_range(size)
        assert g[0] % first == 0 and 0 <= g[0] - size[0] < first and g[1:] == size[1:], (size, g)
        assert local == ((first,) + (1,) * (len(size) - 1) if rt.pocl_cpu else None), (size, local)
    # two frame sizes, one compiled work-group: the kernels see the same local size
    for size in [(13, 7), (40, 24), (64, 48)]:
        assert rt.nd_range(size)[1] == rt.nd_range((13, 7))[1]


def test_zero_elements_run_nothing(scenes):
    """OpenCL 1.2 has neither an empty buffer nor an empty range: every device entry given no
    elements (points to evaluate, segments to bound, samples to flow) returns empty arrays of
    its shapes, and launches nothing."""
    from sdfbench.trace import particle, probes

    f, d = probes.eval_cl(scenes["blobs"], np.zeros((0, 3)))
    assert f.shape == d.shape == (0,)
    assert probes.segment_cl(scenes["blobs"], np.zeros((0, 7))).shape == (0,)
    q, fell = particle.device_flow(
        scenes["textured-particle"], np.zeros((0, 3)), clrt.runtime(None)
    )
    assert q.shape == (0, 3) and fell.shape == (0,)
