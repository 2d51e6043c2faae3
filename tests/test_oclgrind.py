"""Every kernel on a second OpenCL implementation: Oclgrind, a simulator that checks every memory
access (tests/oclgrind_cases.py holds the cases and says how they run).

Each case must show zero Oclgrind errors (invalid reads and writes, and data races: the checked
run sets ``OCLGRIND_DATA_RACES=1``) and PoCL's statuses exactly, depth within eps, PoCL running
its default build (what users run, and the programs the rest of the suite builds: PoCL's kernel
cache serves both).  Oclgrind sees the portable source: the inline-builtins code PoCL runs by
default (``builtins.cl``, the AVX2 forms in ``distance.cl``) is guarded by the tests against PoCL's
library builtins and against the portable form on PoCL.

``OCLGRIND_UNINITIALIZED=1`` runs apart, on the cases where Oclgrind 21.10 can run it: with it,
Oclgrind segfaults on every packet kernel and every lit scene (its own crash: a kernel cannot
legitimately crash a simulator); it marks the upper half of every 16-wide vector as
uninitialised (a three-line kernel that loads a host-initialised short16 and converts ``.hi``
is reported), which floods ``dt_pass`` and everything traced on its result; and it reports
``dt_paper_plane``'s reads of what ``dt_init`` wrote (not where the buffers were host-written
first).  Whether a kernel reads memory that no kernel wrote is tested on PoCL instead
(tests/test_runtime.py, test_no_kernel_reads_memory_no_kernel_wrote: every buffer filled with
0x00 and then 0xFF, the same bits out).

Oclgrind 21.10 also computes the integer ``min``, ``max`` and ``clamp`` of a vector and a scalar
wrongly (garbage lanes; ``min(int16, (int16)(n))`` is right): the kernels broadcast the scalar.

Run alone with ``pytest -m oclgrind``.  Skipped with one line where Oclgrind is not installed
(Debian: ``apt-get install oclgrind``), except under ``CI=true``, where that fails.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import require  # noqa: E402
from oclgrind_cases import CASES, all_kernels  # noqa: E402

from sdfbench.system import oclgrind_icd  # noqa: E402

pytestmark = [
    pytest.mark.oclgrind,
    pytest.mark.xdist_group("oclgrind"),
]  # one worker: the fixture runs once

# the cases Oclgrind 21.10's uninitialised-value mode runs without crashing and without its
# 16-wide false positive (the module docstring): the scalar tracers, the grids without Danielsson
UNINIT_CASES = [
    c
    for c in CASES
    if not any(k in c for k in ("-x8", "-x16", "lit-", "particle", "morph"))
    and c
    not in (
        "grid-scalar",
        "grid-image",
        "grid-mesh",
        "transform-danielsson",
        "transform-paper",
        "transform-padded",
    )
]


def _run(out: Path, cases: list, env: dict, oclgrind_only: bool) -> subprocess.Popen:
    args = [sys.executable, str(Path(__file__).with_name("oclgrind_cases.py")), str(out)]
    return subprocess.Popen(
        args + (["--oclgrind-only"] if oclgrind_only else []) + cases,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{"checked": {case: record}, "uninit": {case: record}}: the checked run (both devices,
    invalid accesses and races) in two processes, the uninitialised mode (Oclgrind only) in a
    third, side by side."""
    require("oclgrind")
    icd = oclgrind_icd()
    tmp = tmp_path_factory.mktemp("oclgrind")
    (tmp / "vendors").mkdir()
    (tmp / "vendors" / "oclgrind.icd").write_text(icd + "\n")
    env = {
        **os.environ,
        "OCL_ICD_VENDORS": str(tmp / "vendors"),
        "OCLGRIND_MAX_ERRORS": "1000000",
    }  # its default stops reporting after 1000, for the process
    names = list(CASES)
    jobs = {
        ("checked", i): (
            _run(tmp / f"checked{i}.json", names[i::2], {**env, "OCLGRIND_DATA_RACES": "1"}, False),
            tmp / f"checked{i}.json",
        )
        for i in range(2)
    }
    jobs[("uninit", 0)] = (
        _run(tmp / "uninit.json", UNINIT_CASES, {**env, "OCLGRIND_UNINITIALIZED": "1"}, True),
        tmp / "uninit.json",
    )
    out = {"checked": {}, "uninit": {}}
    for (mode, _), (proc, path) in jobs.items():
        _, err = proc.communicate(timeout=600)
        recs = json.loads(path.read_text()) if path.exists() else []
        out[mode].update({r["case"]: r for r in recs})
        if proc.returncode != 0:  # a crash: the cases it did not reach say so
            out[mode]["_crash"] = f"exit {proc.returncode}: {err[-2000:]}"
    return out


def _explain(rec: dict) -> str:
    return (
        f"{rec['case']}: {rec['errors']} Oclgrind errors {rec['error_kinds']}, outputs differing from "
        f"PoCL {rec['differ']}, exception {rec['exception']}, hits (Oclgrind, PoCL) {rec.get('hits')}\n"
        f"{rec['excerpt']}"
    )


@pytest.mark.parametrize("case", list(CASES))
def test_clean_and_equal_to_pocl(runs, case):
    rec = runs["checked"].get(case)
    assert rec is not None, f"{case} did not run: {runs['checked'].get('_crash')}"
    assert rec["exception"] is None, _explain(rec)
    assert rec["errors"] == 0, _explain(rec)
    assert rec["differ"] == {}, _explain(rec)


@pytest.mark.parametrize("case", UNINIT_CASES)
def test_no_uninitialised_values(runs, case):
    rec = runs["uninit"].get(case)
    assert rec is not None, f"{case} did not run: {runs['uninit'].get('_crash')}"
    assert rec["exception"] is None and rec["errors"] == 0, _explain(rec)


def test_every_kernel_is_run(runs):
    seen = {k for case, rec in runs["checked"].items() if case in CASES for k in rec["kernels"]}
    never = sorted(all_kernels() - seen)
    assert not never, (
        f"kernels no Oclgrind case runs (add a case to tests/oclgrind_cases.py): {never}"
    )
    assert len(all_kernels()) >= 28  # the scan finds the kernel files (28 kernels when written)
