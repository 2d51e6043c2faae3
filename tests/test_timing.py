"""The timing module every benchmark uses (`sdfbench.bench.timing`): its statistics, the order it
runs workloads in, its paired ratios (in this process and through resident processes), and the
benchmark and tool scripts' use of it.  No assertion here depends on how fast the machine is."""

import ast
import importlib
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

from sdfbench.bench import timing

SCRIPTS = sorted([*(ROOT / "benchmarks").glob("*.py"), *(ROOT / "tools").glob("*.py")])


def test_median_and_iqr_are_numpys():
    t = timing.Timing((4.0, 1.0, 3.0, 2.0))
    assert timing.quartiles(t.samples) == (1.75, 2.5, 3.25)  # linear percentiles of 1, 2, 3, 4
    assert t.median == 2.5 and t.iqr == 1.5
    assert t.to_dict() == {"median_ms": 2.5, "iqr_ms": 1.5, "repeats": 4}
    v = tuple(np.random.default_rng(3).lognormal(1.0, 0.5, 37))
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    t = timing.Timing(v)
    assert t.median == med and t.iqr == q3 - q1
    with pytest.raises(ValueError):
        timing.Timing(())


def test_rotation_starts_each_round_one_later():
    assert timing.rotation(3, 4) == [[0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 1, 2]]
    assert timing.rotation(2, 3) == [[0, 1], [1, 0], [0, 1]]  # for two: who goes first alternates


def test_interleaved_warms_up_then_runs_in_rotated_rounds():
    log = []

    def fake(name, ms):
        def measure():
            log.append(name)
            return ms + len(log)  # distinct samples, in call order

        return measure

    got = timing.interleaved([fake("a", 0), fake("b", 100), fake("c", 200)], repeats=3, warmup=2)
    assert log == [*"aabbcc", *"abc", *"bca", *"cab"]
    assert [t.samples for t in got] == [(7, 12, 14), (108, 110, 115), (209, 211, 213)]
    named = timing.interleaved({"x": fake("x", 0), "y": fake("y", 0)}, repeats=2, warmup=0)
    assert list(named) == ["x", "y"] and all(len(t.samples) == 2 for t in named.values())
    with pytest.raises(ValueError):
        timing.interleaved([fake("a", 0)], repeats=0)


def test_paired_ratio_cancels_a_drift_that_separate_runs_do_not():
    """Two fake workloads, b 1.25 times a, on a machine that slows down by half its speed every
    two calls: each pair shares the slowdown, so every paired ratio is 1.25, while the medians of
    a run of a and then a run of b are 1.5x apart."""
    calls = []

    def work(cost):
        def measure():
            calls.append(cost)
            return cost * (1 + 0.5 * ((len(calls) - 1) // 2))

        return measure

    a, b = work(1.0), work(1.25)
    r = timing.paired_ratio(a, b, pairs=9, warmup=1)
    assert calls[:2] == [1.0, 1.25] and len(calls) == 20
    assert r.ratios == pytest.approx([1.25] * 9, rel=1e-12)
    assert (r.q1, r.median, r.q3) == pytest.approx((1.25, 1.25, 1.25), rel=1e-12)
    assert str(r) == "1.250x (IQR 1.250-1.250, 9 pairs)"
    calls.clear()
    (sa,) = timing.interleaved([a], repeats=9, warmup=1)
    (sb,) = timing.interleaved([b], repeats=9, warmup=1)
    assert sb.median / sa.median > 1.5  # what pairing removes
    with pytest.raises(ValueError):
        timing.Ratio(timing.Timing((1.0,)), timing.Timing((1.0, 2.0)))


# a fake workload in its own process: a batch of n runs "takes" COST x n ms
RESIDENT = """
import os, sys
COST = float(sys.argv[1])
READY = os.getcwd() + " " + os.environ["WHO"]
def measure(n):
    return COST * n
"""


def test_residents_take_turns_and_give_their_known_ratio(tmp_path):
    env = {**timing.checkout_env(tmp_path), "WHO": "old"}
    with (
        timing.Resident(RESIDENT, ["2.0"], env=env, cwd=tmp_path) as old,
        timing.Resident(RESIDENT, ["5.0"], env={**env, "WHO": "new"}, cwd=tmp_path) as new,
    ):
        assert old.ready == f"{tmp_path} old" and new.ready == f"{tmp_path} new"
        r = timing.paired_ratio(old.batch(3), new.batch(3), pairs=4)
    assert r.a.samples == (6.0,) * 4 and r.b.samples == (15.0,) * 4 and r.median == 2.5
    assert old.proc.returncode == 0 and new.proc.returncode == 0
    with pytest.raises(RuntimeError, match="exited"):
        timing.Resident("raise SystemExit(3)")


def test_command_ms_times_a_command_and_reports_its_failure():
    assert timing.command_ms([sys.executable, "-c", "pass"]) > 0
    with pytest.raises(subprocess.CalledProcessError) as e:
        timing.command_ms(f"{sys.executable} -c 'import sys; sys.exit(\"no\")'")
    assert e.value.returncode == 1 and "no" in e.value.stderr


def _imports(tree):
    """(module, names imported from it, the local names they are bound to) of each import of
    sdfbench in `tree`."""
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("sdfbench"):
            yield (
                node.module,
                [a.name for a in node.names],
                [a.asname or a.name for a in node.names],
            )
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("sdfbench"):
                    yield a.name, [], [a.asname or a.name.split(".")[0]]


@pytest.mark.parametrize("path", SCRIPTS, ids=[f"{p.parent.name}/{p.name}" for p in SCRIPTS])
def test_scripts_state_their_command_and_time_through_the_module(path):
    """Every script in benchmarks/ and tools/ has a docstring that names the command running it,
    reads no clock of its own (`timing` does), and imports only public names of sdfbench that
    exist."""
    text = path.read_text()
    tree = ast.parse(text)
    doc = ast.get_docstring(tree) or ""
    assert f"{path.parent.name}/{path.name}" in doc, "the docstring names no command"
    for clock in ("perf_counter", "process_time", "monotonic"):
        assert clock not in text, f"reads the clock ({clock}): time through sdfbench.bench.timing"
    bound = set()
    for module, names, local in _imports(tree):
        mod = importlib.import_module(module)
        assert not any(part.startswith("_") for part in module.split(".")), module
        for n in names:
            assert not n.startswith("_"), f"imports the private {module}.{n}"
            assert hasattr(mod, n) or importlib.util.find_spec(f"{module}.{n}"), f"{module}.{n}"
        bound.update(local)
    private = {
        f"{node.value.id}.{node.attr}"
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute)
        and isinstance(node.value, ast.Name)
        and node.value.id in bound
        and node.attr.startswith("_")
        and not node.attr.startswith("__")
    }
    assert not private, f"uses private names of sdfbench: {sorted(private)}"
