"""Environment and devices: what a command takes from the environment (the OpenCL device, the
worker count, the cache folder, HOME) is checked before any work as its flags are, and refused in
one line (exit 2) with nothing made; a cache that cannot be written is skipped with one warning."""

from __future__ import annotations

from pathlib import Path

import pytest
from cmdline import SPHERE, refused, run
from conftest import ROOT

from sdfbench.cli.main import main as cli_main

# -- devices ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv",
    [
        ["bench", SPHERE, "--size", "8x6", "--out", "{t}/b"],
        ["report", SPHERE, "--out", "{t}/r"],
        ["table", SPHERE, "--size", "8x6", "--plot", "{t}/p.png"],
        ["render", SPHERE, "--out", "{t}/f.npz"],
        ["grid", SPHERE, "--res", "16", "--out", "{t}/g.npz"],
    ],
)
def test_a_bad_device_is_refused_before_any_work(tmp_path, monkeypatch, capsys, argv):
    """Before: SDFBENCH_DEVICE=garbage failed after work had started (a cache entry written, an
    empty parent folder left), `table --device nonexistent` printed a progress line first."""
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("SDFBENCH_DEVICE", "garbage")
    (tmp_path / "t").mkdir()
    args = [str(a).format(t=tmp_path / "t") for a in argv]
    rc = cli_main(args)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "no OpenCL device matches 'garbage'" in err[0], err
    assert "SDFBENCH_DEVICE:" in err[0], err  # the error names where the name came from
    assert not list((tmp_path / "t").iterdir()) and not (tmp_path / "cache").exists()


@pytest.mark.parametrize("spec", [" ", "", "\t"])
def test_blank_device_names_are_refused(tmp_path, capsys, spec):
    refused(
        capsys, "render", SPHERE, "--out", tmp_path / "o.npz", "--device", spec, words="--device"
    )


@pytest.mark.parametrize("command", ["bench", "report"])
def test_an_unknown_device_is_refused_before_the_run(tmp_path, capsys, command, monkeypatch):
    """report --device X once ran its speed section on the default device and labelled it X."""
    import sdfbench.bench.sweep as sweep

    monkeypatch.setattr(sweep, "run_bench", lambda *a, **k: pytest.fail("the run started"))
    refused(
        capsys,
        command,
        SPHERE,
        "--device",
        "no-such-device",
        "--out",
        tmp_path / "o",
        words="--device",
    )


# -- the cache -------------------------------------------------------------------------------------


def test_an_unwritable_cache_is_skipped_with_one_warning(tmp_path, capsys, monkeypatch):
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setenv("SDFBENCH_CACHE", str(blocker / "cache"))
    # the scene's frames go through the cache; the sweeps are read (--from) to keep this quick
    rc, _, err = run(
        capsys,
        "report",
        ROOT / "scenes" / "torus.toml",
        "--out",
        tmp_path / "r",
        "--from",
        ROOT / "tests" / "data" / "report",
        "--width",
        "160",
    )
    assert rc == 0, err
    warnings = [l for l in err.splitlines() if "cache" in l and "warning" in l]
    assert len(warnings) == 1, err


# -- every command through every refusal of its environment ---------------------------------------
# the commands that run kernels (the device) or have workers (the job count), each output below
# folders that do not exist yet: a refusal makes none of them
WITH_DEVICE = {
    "render": ["render", SPHERE, "--size", "8x6", "--out", "{t}/new/deeper/f.npz"],
    "render --png": ["render", SPHERE, "--size", "8x6", "--out", "{t}/f.npz", "--png", "{t}/new/p"],
    "grid": ["grid", SPHERE, "--res", "16", "--out", "{t}/new/deeper/g.npz"],
    "table": ["table", SPHERE, "--res", "16", "--iters", "5", "--plot", "{t}/new/deeper/t.png"],
    "bench": ["bench", SPHERE, "--quick", "--size", "8x6", "--out", "{t}/new/deeper/b"],
    "report": ["report", SPHERE, "--out", "{t}/new/deeper/rep"],
    "stress": ["stress", "--json"],
}
WITH_JOBS = ("report", "stress")
WITH_SHADER_TIMEOUT = ("render", "table", "bench", "report")
ENVIRONMENTS = [
    *(
        (cmd, env)
        for cmd in WITH_DEVICE
        for env in (
            {"SDFBENCH_DEVICE": "garbage"},
            {"PYOPENCL_CTX": "garbage"},
            {"SDFBENCH_DEVICE": "9:9"},
        )
    ),
    *(
        (cmd, env)
        for cmd in WITH_JOBS
        for env in (
            {"SDFBENCH_JOBS": "0"},
            {"SDFBENCH_JOBS": "abc"},
            {"SDFBENCH_JOBS": ""},
            {"SDFBENCH_JOBS": "100000"},
            # the reported hang: a bad device met in the worker pool's result thread
            {"SDFBENCH_JOBS": "2", "SDFBENCH_DEVICE": "garbage"},
        )
    ),
    *(
        (cmd, {"SDFBENCH_SHADER_TIMEOUT": v})
        for cmd in WITH_SHADER_TIMEOUT
        for v in ("abc", "-1", "0", "inf", "nan")
    ),
]


@pytest.mark.parametrize(
    "cmd,env",
    ENVIRONMENTS,
    ids=[f"{c}-{' '.join(f'{k}={v}' for k, v in e.items())}" for c, e in ENVIRONMENTS],
)
def test_every_command_refuses_a_bad_environment_before_any_work(
    tmp_path, monkeypatch, capsys, time_limit, cmd, env
):
    """Before: `stress` with SDFBENCH_JOBS 2 and a bad device raised TypeError in the worker
    pool's result thread and hung; `report --out new/deeper/rep` with a bad SDFBENCH_JOBS made
    `new/deeper` before it refused.  Now each is one line, exit 2, and nothing is made: no
    folder, no cache, no temp."""
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("SDFBENCH_DEVICE", raising=False)
    monkeypatch.delenv("PYOPENCL_CTX", raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    (tmp_path / "t").mkdir()
    bad_jobs = env.get("SDFBENCH_JOBS", "2") != "2"
    if "SDFBENCH_SHADER_TIMEOUT" in env:
        words = "SDFBENCH_SHADER_TIMEOUT: expected a number of seconds > 0"
    else:
        words = "SDFBENCH_JOBS" if bad_jobs else "no OpenCL device matches"
    refused(capsys, *[a.format(t=tmp_path / "t") for a in WITH_DEVICE[cmd]], words=words)
    assert not list((tmp_path / "t").iterdir()) and not (tmp_path / "cache").exists()


MAIN = "import sys; from sdfbench.cli import main; sys.exit(main(sys.argv[1:]))"


# -- HOME: containers often run with one that cannot be written ------------------------------------
def _home_env(home) -> dict:
    """This process's environment with HOME `home` and no cache folder named anywhere else: every
    cache (sdfbench's, PoCL's, pyopencl's through pytools) would go below HOME."""
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith(("XDG_", "POCL_", "PYOPENCL"))}
    env.pop("SDFBENCH_CACHE", None)
    env["HOME"] = str(home)
    return env


def test_a_home_that_holds_no_cache_still_finds_the_device(tmp_path):
    """Before: HOME naming a file ended `render` in "device error: no OpenCL device found" (PoCL
    cannot make its kernel cache) and, past that, "internal error: NotADirectoryError" (pyopencl's
    cache through pytools).  Now the frame is made, and nothing is said.  In a process of its own:
    PoCL reads its cache folder once, when it starts."""
    import subprocess
    import sys

    home = tmp_path / "home"
    home.write_text("a file, not a folder")
    out = tmp_path / "f.npz"
    p = subprocess.run(
        [sys.executable, "-c", MAIN, "render", SPHERE, "--size", "8x6", "--out", str(out)],
        env=_home_env(home),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0 and not p.stderr, p.stderr
    assert out.is_file()


@pytest.mark.parametrize("home_is", ["a file", "immutable", "a folder"])
def test_opencl_caches_go_where_they_can_be_written(tmp_path, monkeypatch, home_is):
    """PoCL's kernel cache is moved (to sdfbench's cache folder, else a temporary one) only where
    HOME's cannot be made, and pyopencl's own caches are turned off there; a usable HOME keeps
    both where they were."""
    import os

    from sdfbench import paths

    home = tmp_path / "home"
    if home_is == "a file":
        home.write_text("x")
    else:
        home.mkdir()
    if home_is == "immutable":
        _immutable_or_skip(home)
    for k in ("XDG_CACHE_HOME", "POCL_CACHE_DIR", "PYOPENCL_NO_CACHE", "SDFBENCH_CACHE"):
        monkeypatch.setenv(k, "")  # recorded, so that each is restored after the test
        monkeypatch.delenv(k)
    monkeypatch.setenv("HOME", str(home))
    try:
        paths.place_opencl_caches.__wrapped__()
        usable = home_is == "a folder"
        pocl = os.environ.get("POCL_CACHE_DIR")
        if usable:
            assert pocl is None and "PYOPENCL_NO_CACHE" not in os.environ
        else:
            assert pocl and paths.writable(Path(pocl)) and not Path(pocl).is_relative_to(home)
            assert os.environ["PYOPENCL_NO_CACHE"] == "1"
    finally:
        if home_is == "immutable":
            _chattr("-i", home)


def _chattr(flag: str, path) -> bool:
    import subprocess

    try:
        return subprocess.run(["chattr", flag, str(path)], capture_output=True).returncode == 0
    except FileNotFoundError:
        return False


def _immutable_or_skip(path) -> None:
    import os

    if os.geteuid() != 0:
        pytest.skip("making a folder immutable (chattr +i) needs root")
    if not _chattr("+i", path):
        pytest.skip(f"chattr +i is not supported on the file system of {path}")
