"""Shared fixtures: the bundled scenes, and renders cached for the session (PoCL compiles a
program in about half a second, so tests share built programs and frames)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import sdfbench
from sdfbench import system
from sdfbench import trace as tracers

ROOT = Path(__file__).resolve().parent.parent
# the tests' result cache: the checkout's (ignored by git), unless the caller names one
os.environ.setdefault("SDFBENCH_CACHE", str(ROOT / ".sdfbench-cache"))
# untimed work in this process: pytest-xdist's workers already keep the cores busy (the worker
# pool itself: tests/test_report.py::test_untimed_work_in_worker_processes)
os.environ.setdefault("SDFBENCH_JOBS", "1")
SCENES = sorted((ROOT / "scenes").glob("*.toml"))
SCENE_IDS = [p.stem for p in SCENES]


def require(part: str, module: bool = False) -> None:
    """Skip with the optional system part's one line where it is missing (`sdfbench.system`), or
    fail with it under CI=true, where .ci/run installs every part; `module`: called while the
    test module is collected (its session fixtures need the part)."""
    st = system.status(part)
    if st.present:
        return
    if system.in_ci():
        pytest.fail(st.line(), pytrace=False)
    pytest.skip(st.line(), allow_module_level=module)


@pytest.fixture(scope="session")
def scenes() -> dict:
    return {p.stem: sdfbench.load(p) for p in SCENES}


@pytest.fixture(scope="session")
def render_cache():
    cache = {}

    def get(scene, method, size=None, **params):
        key = (scene.hash, method, size, tuple(sorted(params.items())))
        if key not in cache:
            cache[key] = tracers.render(scene, method, size=size, **params)
        return cache[key]

    return get


def write_scene(tmp_path: Path, text: str, name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def time_limit():
    """A hang fails the test, as an exception where the test waits, instead of hanging the suite
    (60 s: what runs under it takes seconds)."""
    import signal

    def expired(signum, frame):
        raise TimeoutError("ran past the test's time limit")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(60)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)
