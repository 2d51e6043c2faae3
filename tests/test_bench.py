"""`sdfbench bench`: the JSON contract, the frontier, a slowdown caught by --baseline, executors."""

import json
import shutil
from concurrent.futures import ThreadPoolExecutor

import pytest
from conftest import ROOT

import sdfbench
from sdfbench.bench import sweep as bench
from sdfbench.cli.main import main
from sdfbench.methods import METHODS, available
from sdfbench.truth import golden
from sdfbench.versions import usable_cores


def _run(scene, capsys, tmp_path, *extra):
    rc = main(["bench", scene, "--quick", "--json", "--size", "48x36", "--repeats", "2", *extra])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    return json.loads(cap.out), cap.err


def test_bench_json_contract(scenes, capsys, tmp_path):
    d, _ = _run(scenes["sphere"].path, capsys, tmp_path, "--out", str(tmp_path / "b"))
    assert {"environment", "results", "pareto"} <= set(d)
    # every method that can run here (the Mitsuba peer needs an optional system part)
    # (a method that needs a user's file runs where a scene's [expect] names one)
    assert {r["method"] for r in d["results"]} == {
        m for m in METHODS if available(m) and not METHODS[m].requires
    }
    for r in d["results"]:
        for k in (
            "scene",
            "method",
            "params",
            "kernel_ms",
            "kernel_iqr_ms",
            "repeats",
            "host_ms",
            "preprocess_ms",
            "mrays",
            "metrics",
            "vs_embree",
            "embree_threads",
        ) + (("vs_mitsuba",) if available("mitsuba") else ()):
            assert k in r
        assert r["repeats"] == 2 and r["kernel_ms"] > 0
        # Embree on the cores the tracers' CPU device gets, not a fixed two threads
        assert r["embree_threads"] == d["environment"]["embree_threads"] == usable_cores()
    front = d["pareto"]["sphere"]
    assert front and all(0 <= i < len(d["results"]) for i in front)
    # no frontier point is dominated by another eligible point
    for i in front:
        a = d["results"][i]
        for b in d["results"]:
            if b is a or b["metrics"]["mask"]["mismatch_fraction"] > bench.MASK_TARGET:
                continue
            assert not (b["kernel_ms"] < a["kernel_ms"] and bench.error_of(b) < bench.error_of(a))
    assert (tmp_path / "b" / "results.json").exists() and (tmp_path / "b" / "results.csv").exists()
    assert (tmp_path / "b" / "pareto_sphere.png").stat().st_size > 1000


def test_baseline_reports_a_slowdown(scenes, capsys, tmp_path):
    d, _ = _run(scenes["sphere"].path, capsys, tmp_path)
    old = json.loads(json.dumps(d))
    for r in old["results"]:  # the baseline was 10x faster: the new run is a deliberate slowdown
        r["kernel_ms"] /= 10
        r["kernel_iqr_ms"] = 0.0
    p = tmp_path / "old.json"
    p.write_text(json.dumps(old))
    _, err = _run(scenes["sphere"].path, capsys, tmp_path, "--baseline", str(p))
    assert "slower" in err and "changes against the baseline" in err


def test_cells_run_through_an_executor(scenes):
    with ThreadPoolExecutor(max_workers=1) as ex:
        d = bench.run_bench(
            [scenes["torus"]], quick=True, size=(32, 24), repeats=1, executor=ex, progress=False
        )
    assert len(d["results"]) == len(bench.configurations(scenes["torus"], True))


def test_report_command(scenes, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))
    canned = (
        tmp_path / "canned"
    )  # the stability section from canned cases (test_stress runs them live)
    canned.mkdir()
    shutil.copy(ROOT / "tests" / "data" / "report" / "stress.json", canned)
    assert (
        main(["report", scenes["torus"].path, "--from", str(canned), "--out", str(tmp_path / "r")])
        == 0
    )
    assert "report:" in capsys.readouterr().out and (tmp_path / "r" / "index.html").exists()
    html = (tmp_path / "r" / "index.html").read_text()
    # a scene the user names gets its speed section, with its frame size and how it was chosen
    import re

    assert "No sweep results" not in html and "<h3>torus" in html
    m = re.search(
        r"<h3>torus <span class=\"muted\">at (\d+)x(\d+)</span></h3>\s*<p class=\"muted\">Frame size chosen",
        html,
    )
    assert m and int(m.group(1)) in [
        golden.scaled_size(scenes["torus"], w)[0] for w in bench.SPEED_WIDTHS
    ]
    # the verdict: generated from the measurements, one sentence per method measured
    verdict = html[html.index('id="verdict"') : html.index('id="matrix"')]
    assert '<td class="l">torus</td>' in verdict
    from sdfbench.methods import label

    for m in METHODS:  # every method and backend that ran
        for b in METHODS[m].backends or [None]:
            if available(m, b) and not METHODS[m].requires:
                assert f"<li>{label(m, b)}: " in verdict, (m, b)


def test_quick_preset_runs_the_mesh_scene(scenes, capsys, tmp_path):
    """`sdfbench bench scenes/*.toml --quick` must get through every bundled scene, the mesh scene
    (grid only, its 16-lane cells reading the mesh node's sampled distance lane by lane) included."""
    cells = bench.configurations(scenes["icosahedron"], True)
    assert any(p.get("lanes") == 16 for m, p in cells if m == "grid")
    d, _ = _run(scenes["icosahedron"].path, capsys, tmp_path)
    assert {r["method"] for r in d["results"]} == {"grid", "mesh"} | (
        {"mitsuba"} if available("mitsuba") else set()
    )


def test_a_dask_cluster_gives_the_serial_results(scenes, tmp_path, monkeypatch):
    """Two worker processes (each builds its own OpenCL context; the scenes travel with the
    tasks, the mesh scene's file content included): every result but the timings equals the
    serial run's."""
    distributed = pytest.importorskip(
        "distributed", reason="the cluster extra (dask, distributed) is not installed"
    )
    monkeypatch.setenv("SDFBENCH_CACHE", str(tmp_path / "cache"))  # workers inherit it
    # the mesh scene from a copy whose mesh file is gone before the run: the content travels
    src = scenes["icosahedron"]
    shutil.copytree(
        src.base_dir, tmp_path / "scenes", ignore=shutil.ignore_patterns("*.py", "__pycache__")
    )
    mesh_scene = sdfbench.load(tmp_path / "scenes" / "icosahedron.toml")
    shutil.rmtree(tmp_path / "scenes" / "meshes")
    chosen = [scenes["torus"], mesh_scene]
    # a cell of each kind of preparation (analytic at both lane counts, the grid, the mesh), not
    # the whole quick preset: each worker compiles what it runs, cold
    sweep = {
        "sphere": {"eps": [1e-3], "lanes": [1, 16]},
        "grid": {"res": [32], "iters": [10]},
        "mesh": {"res": [32]},
    }
    kw = dict(quick=True, size=(24, 18), repeats=1, progress=False, sweep=sweep)
    serial = bench.run_bench(chosen, **kw)
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            worker_dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        assert len(client.scheduler_info()["workers"]) == 2
        clustered = bench.run_bench(chosen, executor=client, **kw)
    assert bench.results_without_timings(clustered) == bench.results_without_timings(serial)
    assert len(serial["results"]) > 5


def test_tessellation_trade(scenes, monkeypatch):
    """The mesh alone swept over resolutions, judged against the certified depth: its error falls
    with the resolution (as h^2 on the sphere: allow 2.5x per doubling), triangles and memory grow,
    and each tracer gets the first resolution whose error is at most its own; a resolution that
    does not fit in memory is left out with the numbers, before anything is allocated."""
    import warnings

    from sdfbench.bench import tessellation

    sc = scenes["sphere"]
    data = bench.run_bench(
        [sc],
        quick=True,
        repeats=1,
        progress=False,
        sweep={"mesh": {"res": [32, 64, 128]}, "sphere": {"eps": [1e-3]}},
    )
    t = tessellation.trade(data["results"], "sphere")
    errs = [m["error"] for m in t["mesh"]]
    assert [m["res"] for m in t["mesh"]] == [32, 64, 128]
    assert errs[0] > 2.5 * errs[1] > 2.5 * 2.5 * errs[2]
    assert t["mesh"][0]["triangles"] < t["mesh"][1]["triangles"] < t["mesh"][2]["triangles"]
    (sphere,) = t["tracers"]
    match = sphere["mesh"]
    assert match is None or (
        match["error"] <= sphere["error"]
        and all(m["error"] > sphere["error"] for m in t["mesh"] if m["res"] < match["res"])
    )
    assert tessellation.trade_png(t, "sphere")[:4] == b"\x89PNG"
    monkeypatch.setattr(bench.sampling, "available_bytes", lambda: 2**30)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        cfg = bench.configurations(sc, True, {"mesh": {"res": [64, 512]}})
    assert cfg == [("mesh", {"res": 64})]
    assert any("mesh res 512" in str(x.message) and "GiB" in str(x.message) for x in w)


def test_speed_size_states_how_it_was_chosen(scenes):
    """size="auto": a candidate frame of the camera's aspect, the launch's fixed cost measured, and
    `met` true exactly when that cost is within the target share of the chosen frame's kernel time."""
    sc = scenes["sphere"]
    size, how = bench.speed_size(sc, repeats=3)
    assert list(size) == how["tried"][-1]["size"] and how["overhead_ms"] > 0
    assert [t["size"][0] for t in how["tried"]] == [
        golden.scaled_size(sc, w)[0] for w in bench.SPEED_WIDTHS
    ][: len(how["tried"])]
    assert how["met"] == (how["tried"][-1]["share"] <= bench.OVERHEAD_SHARE)
    assert all(t["share"] > bench.OVERHEAD_SHARE for t in how["tried"][:-1])
