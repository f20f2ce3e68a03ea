"""Run every benchmark script in this folder and print its figures (`make bench`).

Benchmarks are measurements, not tests: they print numbers (and the targets of the issues
they belong to) and never fail on a slow machine.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    scripts = sorted(p for p in HERE.glob("bench_*.py"))
    only = sys.argv[1:]
    failed = []
    for script in scripts:
        if only and not any(o in script.stem for o in only):
            continue
        print(f"\n=== {script.name} ===", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.call([sys.executable, str(script)], cwd=HERE.parent)
        print(f"--- {script.name}: {time.perf_counter() - t0:.1f} s, exit {rc}", flush=True)
        if rc != 0:
            failed.append(script.name)
    if failed:
        print(f"\nbenchmarks that did not run through: {failed}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
