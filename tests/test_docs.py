"""docs/scenes.md documents what the code accepts: every node type with every one of its keys,
every method parameter with its flag and default."""

import re

from conftest import ROOT

from sdfbench.scene import nodes
from sdfbench.scene import params as P

DOC = (ROOT / "docs" / "scenes.md").read_text()


def _rows(section: str) -> dict:
    """First-column code word -> the row's text, in the tables under `section`."""
    part = DOC.split(section, 1)[1].split("\n## ", 1)[0]
    return {
        m.group(1): line for line in part.splitlines() if (m := re.match(r"\| `(\w+)` \|", line))
    }


def test_every_node_type_and_key_is_documented():
    rows = {**_rows("## Primitives"), **_rows("## Operators")}
    assert set(rows) == set(nodes.NODE_TYPES), set(rows) ^ set(nodes.NODE_TYPES)
    for t, cls in nodes.NODE_TYPES.items():
        for key in cls.FIELDS:
            assert f"`{key}" in rows[t], f"{t}.{key} is not documented"
    common = _rows("## Keys every node takes")
    assert set(common) == set(nodes.COMMON_KEYS)


def test_every_method_parameter_is_documented_with_flag_and_default():
    rows = _rows("## Method parameters")
    assert set(rows) == set(P.PARAMS), set(rows) ^ set(P.PARAMS)
    for name, p in P.PARAMS.items():
        cells = [c.strip() for c in rows[name].split("|")]
        assert cells[2] == f"`{p.flag}`", name
        doc = cells[3]
        assert (
            (float(doc) == p.default) if isinstance(p.default, float) else doc == str(p.default)
        ), (name, doc)


def test_the_foreign_frame_walkthrough_runs_as_written(tmp_path, monkeypatch):
    """docs/foreign-frames.md: its shell step through the CLI, its Python blocks as they are."""
    import re

    from sdfbench.cli.main import main

    text = (ROOT / "docs" / "foreign-frames.md").read_text()
    monkeypatch.chdir(tmp_path)  # an empty folder: the bundled scene resolves by name
    sh = re.search(r"```sh\n(.*?)```", text, re.S).group(1).split()
    assert sh[0] == "sdfbench" and main(sh[1:]) == 0
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 2
    for code in blocks:
        exec(compile(code, "foreign-frames.md", "exec"), {})
