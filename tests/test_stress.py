"""The stability cases (sdfbench.bench.stress): every declared expectation holds (each guarantee
and each known break), and `sdfbench stress` exits 1 on a surprise."""

import json

import pytest
from conftest import require

from sdfbench import fileio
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
    if e.part:  # a GLSL expectation: its rows need GL
        require(e.part)
    assert e.judged(rows_of(e.case))["outcome"] == "as expected", (e.case, e.method, e.shows)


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


@pytest.mark.xdist_group("stress-bounds")
def test_a_predicate_that_raises_is_a_bug_not_a_surprise(monkeypatch, capsys):
    """A predicate's KeyError (its rows lack what it reads: our bug) is exit 1 with the
    expectation and the error named, its traceback under --debug; never a "surprise"."""
    monkeypatch.setattr(
        stress, "run_cases", lambda progress=True, jobs=1: {"bounds": rows_of("bounds")}
    )
    buggy = stress.Expect("bounds", "sphere", "reads a key no row has", lambda rs: rs[0]["nope"])
    monkeypatch.setattr(stress, "EXPECT", [buggy])
    assert main(["stress"]) == 1
    cap = capsys.readouterr()
    assert "surprise" not in cap.out + cap.err
    assert "internal error: ExpectationError" in cap.err and "reads a key no row has" in cap.err
    assert "KeyError: 'nope'" in cap.err
    with pytest.raises(stress.ExpectationError) as raised:
        main(["--debug", "stress"])
    assert isinstance(raised.value.__cause__, KeyError)


def test_the_json_reads_back_and_names_the_surprises():
    """`StressResult`: the one record the command and the report print; its JSON reads back."""
    cases = {"bounds": rows_of("bounds")}
    result = stress.StressResult.judged(cases)
    assert result.rows == rows_of("bounds") and len(result.expectations) == len(stress.EXPECT)
    back = stress.StressResult.from_json(json.loads(fileio.dumps(result.to_json())))
    assert back.to_json() == json.loads(fileio.dumps(result.to_json()))
    # the other cases did not run here: their expectations are surprises, and only theirs
    assert {e["case"] for e in result.surprises} == set(stress.CASES) - {"bounds"}
    for bad in ({"rows": {}, "expectations": []}, {"rows": []}, {"rows": [], "expectations": [{}]}):
        with pytest.raises((KeyError, TypeError)):
            stress.StressResult.from_json(bad)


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
