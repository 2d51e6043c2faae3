"""The stability cases (sdfbench.bench.stress): every declared expectation holds (each guarantee
and each known break), and `sdfbench stress` exits 1 on a surprise."""

import pytest

from sdfbench.bench import stress
from sdfbench.cli.main import main

_ROWS: dict = {}  # case -> its rows, computed once in each worker that runs the case's tests


def rows_of(case: str) -> list[dict]:
    if case not in _ROWS:
        _ROWS[case] = stress.run_case(case)
    return _ROWS[case]


def _on_its_case(e):
    """A test of case `e.case`, on the worker that runs that case (pytest-xdist's loadgroup): each
    case is computed once in the suite, and the cases are spread over the workers."""
    return pytest.param(
        e,
        marks=pytest.mark.xdist_group(f"stress-{e.case}"),
        id=f"{e.case}-{e.method}-{e.shows[:40]}",
    )


@pytest.mark.parametrize("e", [_on_its_case(e) for e in stress.EXPECT])
def test_expectation(e):
    judged = stress.judge({e.case: rows_of(e.case)})
    r = next(
        r for r in judged if (r["case"], r["method"], r["shows"]) == (e.case, e.method, e.shows)
    )
    assert r["outcome"] == "as expected", (e.case, e.method, e.shows)


def test_every_case_has_an_expectation_beyond_valid_outputs():
    cases = {e.case for e in stress.EXPECT if not e.shows.startswith("valid outputs")}
    assert cases == set(stress.CASES), set(stress.CASES) - cases


@pytest.mark.xdist_group("stress-bounds")
def test_a_surprise_fails_the_command(monkeypatch, capsys):
    """An expected break that does not happen is a surprise too: exit 1, named in the summary
    (on the bounds case, whose expectations hold four known breaks)."""
    monkeypatch.setattr(
        stress, "run_cases", lambda progress=True, jobs=1: {"bounds": rows_of("bounds")}
    )
    monkeypatch.setattr(stress, "EXPECT", [e for e in stress.EXPECT if e.case == "bounds"])
    assert main(["stress"]) == 0
    out = capsys.readouterr().out
    assert "0 surprises" in out and "known break" in out
    broken = [
        stress.Expect("bounds", "sphere", "misses the sphere (wrongly declared)", lambda rs: False)
    ]
    monkeypatch.setattr(stress, "EXPECT", stress.EXPECT + broken)
    assert main(["stress"]) == 1
    assert "1 surprise" in capsys.readouterr().out


def test_frozen_regressions():
    """Past failures replayed from their frozen floats: the hit never lies beyond the closed form."""
    from regressions import FROZEN

    import sdfbench
    from sdfbench.scene import model as S
    from sdfbench.truth.closed_form import first_hit

    for case in FROZEN:
        sc = S.from_dict(
            {
                "camera": {"eye": case["eye"], "target": case["target"], "size": [1, 1]},
                "shape": case["shape"],
            },
            source="frozen",
        )
        fr = sdfbench.render(sc, case["method"], **case["params"])
        o, d = sc.camera.rays()
        t = first_hit(sc.shape, o, d)[0, 0]
        assert fr.hit[0, 0], case["what"]
        assert fr.depth[0, 0] - t <= 4e-6 * t, (case["what"], float(fr.depth[0, 0] - t))
