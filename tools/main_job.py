"""The main job as a new user runs it: README's first command in a fresh clone of this checkout's
HEAD, with a new venv and empty pip, sdfbench and PoCL caches; then the same report again (the
re-run).  Prints the install's and the report's seconds, the report's own phases (its page's "time
taken" line: the untimed work first, then scenes, Table 1, speed/accuracy), the re-run's seconds and the report folder's size.

    python tools/main_job.py                  # one run, in a temporary folder
    python tools/main_job.py --runs 3 --jobs 1

Run it with nothing else on the machine: it measures wall time (nothing here is a timed test).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from sdfbench.bench.timing import command_ms

ROOT = Path(__file__).resolve().parent.parent


def _timed(cmd: str, cwd: Path, env: dict) -> float:
    """Seconds of the shell command `cmd`; its failure ends the run with its stderr."""
    try:
        return command_ms(cmd, cwd=cwd, env=env) / 1e3
    except subprocess.CalledProcessError as e:
        sys.exit(f"`{cmd}` exited {e.returncode}:\n{e.stderr}")


def one_run(folder: Path, jobs: int | None) -> dict:
    clone = folder / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    env = {
        **os.environ,
        "SDFBENCH_CACHE": str(folder / "cache"),
        "POCL_CACHE_DIR": str(folder / "pocl"),
        "PIP_CACHE_DIR": str(folder / "pip"),
    }
    if jobs:
        env["SDFBENCH_JOBS"] = str(jobs)
    install = _timed("python3 -m venv .venv && .venv/bin/pip install -q -e .", clone, env)
    report = _timed(".venv/bin/sdfbench report", clone, env)
    out = clone / "reports" / "latest"
    phases = re.search(
        r'time taken</th><td class="l">(.*?) \(cached', (out / "index.html").read_text()
    )
    rerun = _timed(".venv/bin/sdfbench report", clone, env)
    return {
        "install_s": install,
        "report_s": report,
        "total_s": install + report,
        "rerun_s": rerun,
        "phases": phases.group(1) if phases else "-",
        "bytes": sum(p.stat().st_size for p in out.rglob("*") if p.is_file()),
        "files": sum(1 for p in out.rglob("*") if p.is_file()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--jobs", type=int, help="SDFBENCH_JOBS for the report (default: the cores)")
    args = ap.parse_args()
    for i in range(args.runs):
        folder = Path(tempfile.mkdtemp(prefix="sdfbench-main-job-"))
        try:
            r = one_run(folder, args.jobs)
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        print(
            f"run {i + 1}: install {r['install_s']:.0f} s, report {r['report_s']:.0f} s, total "
            f"{r['total_s']:.0f} s; re-run {r['rerun_s']:.1f} s; folder {r['bytes'] / 1e6:.2f} MB in "
            f"{r['files']} files\n  the report's phases: {r['phases']}",
            flush=True,
        )


if __name__ == "__main__":
    main()
