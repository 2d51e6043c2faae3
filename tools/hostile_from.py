"""Hostile `report --from` files: every key of the canned results (the first row of each list),
set in turn to each of a few hostile values, read as `report --from` reads it (the format check,
then `check_given`).  Each must be refused as bad input (InputError) or accepted; anything else
(a crash) is counted and printed.

    python tools/hostile_from.py          # about 5 minutes on 2 cores
"""

from __future__ import annotations

import copy
import json
import tempfile
from pathlib import Path

from sdfbench.bench import sweep as bench
from sdfbench.bench.stress import StressResult
from sdfbench.bench.table import format_table
from sdfbench.cli.args import load_results
from sdfbench.errors import InputError
from sdfbench.report.html import check_given

CANNED = Path(__file__).resolve().parent.parent / "tests" / "data" / "report"
USE = {
    "results.json": bench.check_results,
    "table.json": format_table,
    "stress.json": StressResult.from_json,
}
VALUES = [None, "x", [], {}, -1, 10**9, [1], 1e308]


def paths(d, pre=()):
    """Every key path of `d`, lists entered at their first element (the environment left out)."""
    if isinstance(d, dict):
        for k, v in d.items():
            yield pre + (k,)
            if k != "environment":
                yield from paths(v, pre + (k,))
    elif isinstance(d, list) and d:
        yield pre + (0,)
        yield from paths(d[0], pre + (0,))


def main() -> None:
    counts = {"refused": 0, "accepted": 0}
    crashes = []
    for name, use in USE.items():
        data = json.loads((CANNED / name).read_text())
        for p in paths(data):
            for v in VALUES:
                d = copy.deepcopy(data)
                o = d
                for k in p[:-1]:
                    o = o[k]
                o[p[-1]] = v
                with tempfile.TemporaryDirectory() as t:
                    f = Path(t) / name
                    f.write_text(json.dumps(d))
                    try:
                        check_given({name: load_results(f, use, name)}, {name: f})
                        counts["accepted"] += 1
                    except InputError:
                        counts["refused"] += 1
                    except Exception as e:  # noqa: BLE001 (what this counts)
                        crashes.append((name, p, v, f"{type(e).__name__}: {e}"[:100]))
    print(
        f"{sum(counts.values()) + len(crashes)} files: {counts['refused']} refused, {counts['accepted']} accepted, "
        f"{len(crashes)} crashed"
    )
    for c in crashes:
        print(*c)


if __name__ == "__main__":
    main()
