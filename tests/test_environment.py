"""Environment and devices: what a command takes from the environment (the OpenCL device, the
worker count, the cache folder, HOME) is checked before any work as its flags are, and refused in
one line (exit 2) with nothing made; a cache that cannot be written is skipped with one warning."""

from __future__ import annotations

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
