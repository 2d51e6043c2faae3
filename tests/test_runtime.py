"""OpenCL runtime: explicit device selection (never the interactive prompt) and build failures
that show the numbered source and the build log."""

import pytest

from sdfbench import clrt
from sdfbench.errors import DeviceError, InputError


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


BUILTINS_PROBE = """
__kernel void probe(__global const float* a, __global const float* b, __global float* out) {
    const int i = get_global_id(0);
    const float16 x = vload16(i, a), y = vload16(i, b);
    const float s = a[16 * i], t = b[16 * i];
    const float sn = isnan(s) ? 0 : s, tn = isnan(t) ? 0 : t;  // min/max of a NaN are undefined
    float r[16];
    int m[16];
    vstore16(fmin(x, y) + 2 * fmax(x, 0.5f), 0, r);
    vstore16(isnan(x) * 3 + isfinite(y) * 5 + (x < y), 0, m);
    __global float* o = out + 128 * i;
    for (int j = 0; j < 16; ++j) { o[j] = r[j]; o[16 + j] = m[j]; }
    vstore16(select(x, y, isnan(x) | (y > x)), 2, o);
    vstore16(sqrt(fabs(x)) + floor(y) - clamp(x, -1.0f, 1.0f), 3, o);
    vstore16(mix(x, y, 0.25f) + min(isnan(x) ? 0 : x, y) - max(isnan(y) ? 1 : y, 2.0f), 4, o);
    vstore16((float16)(any(isnan(x)), all(x == x), isnan(s), isfinite(t), fmin(s, t), fmax(s, t),
                       sqrt(fabs(s)), clamp(s, 0.0f, 1.0f), min(sn, tn), max(sn, tn), mix(s, t, 0.5f),
                       floor(t), fabs(t), dot((float3)(s, t, 1), (float3)(t, s, 2)), 0, 0), 5, o);
    for (int j = 0; j < 32; ++j) o[96 + j] = 0;
}
"""


def test_inline_builtins_match_the_opencl_builtins():
    """kernels/builtins.cl (PoCL CPU) against PoCL's own builtins, bit for bit, on NaN, +-inf,
    +-0, denormals and ordinary values."""
    import numpy as np
    import pyopencl as cl
    rt = clrt.runtime()
    if not rt.inline_builtins:
        pytest.skip("builtins.cl is active on PoCL's CPU device only")
    special = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, 1e-40, -1e-40, 1.0, -1.0, 0.5, -2.5, 3.7,
                        1e30, -1e30, 2.0, 0.25], np.float32)
    rng = np.random.default_rng(0)
    a = np.concatenate([np.repeat(special, 16), rng.normal(0, 3, 256)]).astype(np.float32)
    b = np.concatenate([np.tile(special, 16), rng.normal(0, 3, 256)]).astype(np.float32)
    n = a.size // 16
    outs = []
    for prg in (rt.build(BUILTINS_PROBE), cl.Program(rt.ctx, BUILTINS_PROBE).build()):
        out = rt.empty(4 * 128 * n)
        cl.Kernel(prg, "probe")(rt.queue, (n,), None, rt.buffer(a), rt.buffer(b), out)
        host = np.empty(128 * n, np.float32)
        cl.enqueue_copy(rt.queue, host, out)
        outs.append(host)
    inline, library = outs
    assert np.array_equal(inline.view(np.uint32), library.view(np.uint32)) or np.array_equal(
        inline, library, equal_nan=True), np.flatnonzero(~((inline == library) | (np.isnan(inline) & np.isnan(library))))
