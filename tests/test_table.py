"""`sdfbench table`: the JSON contract, and accuracy that improves with iterations."""

import json

from sdfbench.cli.main import main


def test_table_json_and_trend(scenes, capsys, tmp_path):
    plot = tmp_path / "t.png"
    rc = main(
        [
            "table",
            scenes["blobs"].path,
            "--res",
            "32,48",
            "--iters",
            "3,20",
            "--size",
            "96x72",
            "--repeats",
            "1",
            "--json",
            "--plot",
            str(plot),
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    d = json.loads(out)
    assert d["scene"] == "blobs" and d["size"] == [96, 72] and len(d["cells"]) == 4
    assert d["accuracy_size"] == [96, 72]  # judged at the size it is timed at
    for c in d["cells"]:
        for k in (
            "res",
            "iters",
            "preprocess_ms",
            "ms",
            "fps",
            "mrays",
            "depth_p50",
            "depth_p99",
            "normal_p99_deg",
            "false_hit",
            "false_miss",
            "mismatch",
            "stepped_through",
            "adequate",
        ):
            assert k in c
    by = {(c["res"], c["iters"]): c for c in d["cells"]}
    # three fixed steps leave most rays far from the surface (BUDGET): more iterations, fewer errors
    for r in (32, 48):
        assert by[(r, 20)]["mismatch"] < by[(r, 3)]["mismatch"]
    assert plot.stat().st_size > 1000


def test_table_bad_list(capsys, scenes):
    assert main(["table", scenes["blobs"].path, "--res", "64,x"]) == 2
    assert "--res" in capsys.readouterr().err


def test_table_judge_size(capsys, scenes):
    """`--judge-size` judges on the same camera at another size; a malformed size is refused by name."""
    rc = main(
        [
            "table",
            scenes["blobs"].path,
            "--res",
            "32",
            "--iters",
            "10",
            "--size",
            "96x72",
            "--judge-size",
            "48x36",
            "--repeats",
            "1",
            "--json",
        ]
    )
    d = json.loads(capsys.readouterr().out)
    assert rc == 0 and d["size"] == [96, 72] and d["accuracy_size"] == [48, 36]
    assert main(["table", scenes["blobs"].path, "--judge-size", "48by36"]) == 2
    assert "--judge-size" in capsys.readouterr().err
