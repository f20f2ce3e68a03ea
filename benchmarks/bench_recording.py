"""Recording cost per recorded row, in microseconds (Recorder.sample + its share of the
part-file writes), for a few slave widths.

Times are process CPU time (time.process_time), steadier than wall time on a shared
machine. Each configuration is one slave with ``ports`` output ports of ``size`` elements, sampled
``rows`` times (every call records: no interval). The figure is the wall time of all the
``sample`` calls plus ``close`` divided by the number of rows, so it includes the Parquet
writes. Also printed: the cost of the master's non-finite check of that slave's outputs
(one call per slave step).

Run: ``python benchmarks/bench_recording.py [--rows N] [--repeat R]``. No assertion: this
script only prints figures.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from onorbit_cosim.cosim.results import Recorder
from onorbit_cosim.cosim.slave import Port, Slave

CONFIGS = [(1, 1), (4, 3), (12, 7), (30, 10)]  # (ports, size)


class Wide(Slave):
    def __init__(self, name, ports, size):
        self.n_ports, self.size = ports, size
        super().__init__(name)

    def ports(self):
        return [Port(f"p{i}", "output", self.size, "m") for i in range(self.n_ports)]


def one(ports: int, size: int, rows: int) -> float:
    s = Wide("w", ports, size)
    s.setup_experiment(0.0, 1.0)
    s.enter_initialization_mode()
    folder = Path(tempfile.mkdtemp(prefix="bench-rec-"))
    try:
        rec = Recorder(folder, {"w": s}, [("w", f"p{i}") for i in range(ports)])
        rec.open()
        sample = rec.sample
        t0 = time.process_time()
        for k in range(rows):
            sample("w", k, k * 1e-3)
        rec.close()
        return (time.process_time() - t0) / rows * 1e6
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def check_cost(ports: int, size: int, n: int = 20000) -> float | None:
    try:
        from onorbit_cosim.cosim.master import _FiniteCheck
    except ImportError:
        return None
    s = Wide("w", ports, size)
    s.setup_experiment(0.0, 1.0)
    s.enter_initialization_mode()
    chk = _FiniteCheck(s)
    t0 = time.process_time()
    for _ in range(n):
        chk.ok()
    return (time.process_time() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=50000)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    print(f"{'ports x size':>14} {'width':>6} {'us/row':>8} {'check us/step':>14}")
    for ports, size in CONFIGS:
        best = min(one(ports, size, a.rows) for _ in range(a.repeat))
        c = check_cost(ports, size)
        cs = f"{c:14.2f}" if c is not None else f"{'-':>14}"
        print(f"{ports:>6} x {size:<5} {ports * size:6d} {best:8.2f} {cs}")


if __name__ == "__main__":
    main()
