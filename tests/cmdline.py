"""The command line as the tests drive it: `main()` in this process, its exit status and output."""

from __future__ import annotations

from conftest import ROOT

from sdfbench.cli.main import main

SPHERE = str(ROOT / "scenes" / "sphere.toml")


def cli(*argv) -> int:
    return main([str(a) for a in argv])


def run(capsys, *argv) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of one command."""
    rc = cli(*argv)
    out, err = capsys.readouterr()
    return rc, out, err


def refused(capsys, *argv, words: str = "") -> str:
    """The command is refused as bad input: exit 2, one line on stderr naming `words`; the line."""
    rc, _, err = run(capsys, *argv)
    lines = err.strip().splitlines()
    assert rc == 2, (argv, rc, err[-500:])
    assert len(lines) == 1 and lines[0].startswith("sdfbench: error: "), lines
    assert words in lines[0], lines[0]
    return lines[0]
