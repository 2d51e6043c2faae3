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
