"""Run every benchmark script in this folder and print its figures (`make bench`).

Benchmarks are measurements, not tests: they print numbers (and the targets of the issues
they belong to) and never fail on a slow machine. Each script's output is shown as it runs;
at the end, every line that states whether an issue's target holds ("... holds" / "... does
not hold") is printed again under its script's name: the targets of one `make bench` run in
one place.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
_VERDICT = re.compile(r"\b(holds|does not hold)\b")


def _run(script: Path) -> tuple[int, list[str]]:
    """Run one benchmark, echoing its output; return its exit code and its verdict lines."""
    verdicts = []
    with subprocess.Popen([sys.executable, str(script)], cwd=HERE.parent, text=True,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, bufsize=1) as proc:
        for line in proc.stdout:
            print(line, end="", flush=True)
            if _VERDICT.search(line):
                verdicts.append(line.strip())
    return proc.returncode, verdicts


def main() -> int:
    scripts = sorted(p for p in HERE.glob("bench_*.py"))
    only = sys.argv[1:]
    failed = []
    targets: dict[str, list[str]] = {}
    for script in scripts:
        if only and not any(o in script.stem for o in only):
            continue
        print(f"\n=== {script.name} ===", flush=True)
        t0 = time.perf_counter()
        rc, verdicts = _run(script)
        if verdicts:
            targets[script.name] = verdicts
        print(f"--- {script.name}: {time.perf_counter() - t0:.1f} s, exit {rc}", flush=True)
        if rc != 0:
            failed.append(script.name)
    if targets:
        print("\n=== targets of this run ===")
        for name, lines in targets.items():
            print(name)
            for line in lines:
                print(f"  {line}")
    if failed:
        print(f"\nbenchmarks that did not run through: {failed}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
