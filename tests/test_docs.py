"""docs/scenes.md documents what the code accepts: every node type with every one of its keys,
every method parameter with its flag and default; the docs' code runs as written; and every file
that the tree's code and docs cite is in the tree."""

import re
import shutil
import subprocess
from pathlib import PurePosixPath

import pytest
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


# A cited Markdown or source file: a path of word characters, dots and dashes ending in one of
# these suffixes, not inside a longer path or a URL (no word, dot, slash, colon or dash before it).
CITATION = re.compile(r"(?<![\w./:-])((?:[\w.-]+/)*[\w-]+(?:\.[\w-]+)*\.(?:md|py|cl|sh))(?![\w/-])")
CITING = (".py", ".md", ".cl", ".toml")


def _tree() -> set[str]:
    """The checkout's files, as git sees them: tracked and not deleted, or new and not ignored."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout: the tree's files are not known")
    out = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return {f for f in out.split("\0") if f and (ROOT / f).is_file()}


# A Markdown link's target, relative to the page (a URL or an anchor alone is not a file).
LINK = re.compile(r"\]\(([^)\s#]+)(?:#[^)\s]*)?\)")


def _normal(path: PurePosixPath) -> str | None:
    """`path` with its ``.`` and ``..`` resolved; None where it climbs out of the tree."""
    parts: list[str] = []
    for part in path.parts:
        if part == "..":
            if not parts:
                return None
            parts.pop()
        elif part != ".":
            parts.append(part)
    return "/".join(parts)


def _resolves(cited: str, citing: str, tree: set[str]) -> bool:
    """A citation names a file of the tree: from the root, from the citing file's folder, or as
    the tail of a path (``kernels/shadow.cl``, ``scenes.md``: a folder the context names)."""
    here = PurePosixPath(citing).parent
    if any(_normal(p) in tree for p in (PurePosixPath(cited), here / cited)):
        return True
    return any(f.endswith("/" + cited) for f in tree)


def _links_to(target: str, page: str, tree: set[str]) -> bool:
    """A Markdown link resolves from the page's folder, as a reader's browser resolves it: to a
    file, or to a folder of the tree."""
    if re.match(r"[a-z][a-z0-9+.-]*:", target):  # https:, mailto:
        return True
    path = _normal(PurePosixPath(page).parent / target)
    return path is not None and (path in tree or any(f.startswith(path + "/") for f in tree))


def test_every_cited_file_is_in_the_tree():
    """A comment, docstring or page that cites a Markdown or source file the tree does not have
    (a design note outside the repository, a removed script, a moved page) fails, with where."""
    tree = _tree()
    missing = []
    for f in sorted(tree):
        if not f.endswith(CITING) or f == "tests/test_docs.py":  # its examples cite missing files
            continue
        text = (ROOT / f).read_text(encoding="utf-8")
        for m in CITATION.finditer(text):
            if not _resolves(m.group(1), f, tree):
                missing.append(f"{f}:{text.count(chr(10), 0, m.start()) + 1}: {m.group(1)}")
        for m in LINK.finditer(text) if f.endswith(".md") else ():
            if not _links_to(m.group(1), f, tree):
                line = text.count(chr(10), 0, m.start()) + 1
                missing.append(f"{f}:{line}: link ({m.group(1)}) from {PurePosixPath(f).parent}/")
    assert not missing, "cited files the tree does not have:\n" + "\n".join(missing)


@pytest.mark.parametrize(
    "cited, found",
    [
        ("docs/design.md", True),
        ("design.md", True),  # from docs/, or the tail of docs/design.md
        ("kernels/shadow.cl", True),
        ("../README.md", True),
        ("DESIGN.md", False),
        ("docs/nothing.md", False),
        ("benchmarks/blob_code.py", False),
        ("../../README.md", False),
    ],
)
def test_citation_resolution(cited, found):
    tree = {"README.md", "docs/design.md", "sdfbench/trace/kernels/shadow.cl"}
    assert _resolves(cited, "docs/page.md", tree) is found


@pytest.mark.parametrize(
    "target, found",
    [
        ("design.md", True),
        ("../README.md", True),
        ("../docs", True),
        ("https://example.org/x.md", True),
        ("docs/design.md", False),  # from docs/: docs/docs/design.md
        ("screens/top.png", False),
    ],
)
def test_markdown_links_resolve_from_the_page(target, found):
    tree = {"README.md", "docs/design.md"}
    assert _links_to(target, "docs/page.md", tree) is found


def test_citation_pattern():
    """Paths are found in prose, code and links; URLs, globs, module names and data files are not
    citations of the tree's files."""
    text = (
        "see DESIGN.md's table, (docs/design.md, Frame file), [x](../README.md), `common.cl`; "
        "not https://github.com/a/b/blob/main/x.md, kernels/*.cl, test_*.py, sdfbench.report.html, "
        "rays.npz or in.toml"
    )
    found = [m.group(1) for m in CITATION.finditer(text)]
    assert found == ["DESIGN.md", "docs/design.md", "../README.md", "common.cl"]


def test_the_glsl_walkthrough_runs_as_written(tmp_path, monkeypatch, capsys):
    """docs/glsl.md from an empty folder: its files from its blocks (each block's first comment
    names its file), its shell steps, the verdict it reports for the relative eps (the depth
    check fails), then the fix and the pytest test it shows, run by pytest with the plugin."""
    import re
    import subprocess
    import sys

    from conftest import require

    from sdfbench.cli.main import main

    require("gl")
    text = (ROOT / "docs" / "glsl.md").read_text()
    monkeypatch.chdir(tmp_path)
    for body in re.findall(r"```(?:glsl|toml)\n(.*?)```", text, re.S):
        name = re.match(r"(?://|#) (\S+)", body).group(1)
        (tmp_path / name).write_text(body)
    for line in re.search(r"```sh\n(.*?)```", text, re.S).group(1).strip().splitlines():
        assert main(line.split()[1:]) == 0, line
    compare = capsys.readouterr().out
    p99 = float(re.search(r"depth_interior +p50 \S+ +p95 \S+ +p99 (\S+)", compare).group(1))
    assert p99 > 7.1e-4  # the relative eps fails the bound, as the page says
    march = tmp_path / "march.glsl"
    march.write_text(march.read_text().replace("d < 0.001 * t", "d < 1e-4"))  # the fix
    (tmp_path / "test_mine.py").write_text(re.search(r"```python\n(.*?)```", text, re.S).group(1))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "-p",
            "no:xdist",
            "test_mine.py",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0 and "1 passed" in r.stdout, r.stdout[-2000:] + r.stderr[-2000:]
