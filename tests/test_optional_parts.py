"""The optional system parts (`sdfbench.system`): one place knows them, `sdfbench doctor` lists
them, and the suite's rule holds for each: where a part is missing the contract tests still pass
and the part's own tests skip with its one line (they fail under CI=true instead)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from conftest import ROOT

from sdfbench import system
from sdfbench.cli.main import main


def test_every_part_has_a_title_an_install_line_and_a_probe():
    for key, part in system.PARTS.items():
        assert part.key == key and part.title and part.install and part.without
        st = system.status(key)
        assert st.key == key and isinstance(st.present, bool) and st.detail
        line = st.line()
        assert "\n" not in line and part.title in line
        if not st.present:  # the missing line says how to install it and what is left out
            assert part.install in line and part.without in line
    with pytest.raises(KeyError, match="known: mitsuba"):
        system.status("nothing")


@pytest.mark.parametrize("key", list(system.PARTS))
def test_sdfbench_without_makes_a_part_missing(key, monkeypatch):
    monkeypatch.setenv("SDFBENCH_WITHOUT", key)
    st = system.status(key)
    assert not st.present and "SDFBENCH_WITHOUT" in st.detail
    others = [k for k in system.PARTS if k != key]
    assert all("SDFBENCH_WITHOUT" not in system.status(k).detail for k in others)


def test_a_libllvm_path_naming_no_file_makes_the_mitsuba_part_missing(tmp_path, monkeypatch):
    missing = tmp_path / "no-such-libLLVM.so"
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", str(missing))
    assert system.find_libllvm() is None
    present, _, detail = system.PARTS["mitsuba"].probe()  # probed anew (`status` keeps its first)
    assert not present and (str(missing) in detail or "package" in detail)


def test_doctor_lists_every_part_and_exits_0(capsys, monkeypatch):
    monkeypatch.setenv("SDFBENCH_WITHOUT", "all")
    assert main(["doctor"]) == 0
    out = capsys.readouterr().out.splitlines()
    for part in system.PARTS.values():  # one line a part: missing, and how to install it
        (line,) = [l for l in out if l.startswith(part.title)]
        assert "missing" in line and part.install in line
    assert main(["doctor", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["part"] for r in rows] == list(system.PARTS)
    assert all(not r["present"] and r["install"] for r in rows)


# The contracts that hold with or without a part (bench's JSON, the progress lines), and every
# module that needs one: run with every part made missing, outside CI.
CONTRACTS = [
    "tests/test_bench.py::test_bench_json_contract",
    "tests/test_cli_contracts.py::test_progress_is_one_line_per_phase_off_a_terminal",
]
PART_MODULES = [
    "tests/test_mitsuba.py",
    "tests/test_oclgrind.py",
    "tests/test_browser.py",
    "tests/test_glsl.py",
    "tests/test_user_glsl.py",
    # the tests of every bundled scene or case take the GLSL ones only where GL is here
    "tests/test_nodes.py::test_distance_bound_is_safe[glsl-boxes]",
    "tests/test_reference.py::test_meshes_closed_and_outward[glsl-boxes]",
    "tests/test_reference.py::test_mesh_measures_with_and_without_pymeshlab",
]


def test_without_any_part_the_contracts_pass_and_the_parts_tests_skip(tmp_path):
    env = {
        **os.environ,
        "SDFBENCH_WITHOUT": "all",
        "DRJIT_LIBLLVM_PATH": str(tmp_path / "no-such-libLLVM.so"),
    }
    env.pop("CI", None)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-n",
            "0",
            "-rs",
            "-p",
            "no:cacheprovider",
            *CONTRACTS,
            *PART_MODULES,
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    out = r.stdout
    assert r.returncode == 0, out[-3000:] + r.stderr[-2000:]
    summary = out.strip().splitlines()[-1]
    assert f"{len(CONTRACTS)} passed" in summary and "failed" not in summary, summary
    skipped = [l for l in out.splitlines() if l.startswith("SKIPPED")]
    for key in system.PARTS:  # each module's skip names its part
        assert any(system.PARTS[key].install in l for l in skipped), (key, skipped)
