"""Recording cost per recorded row, in microseconds (Recorder.sample + its share of the
part-file writes), for a few slave widths.

Times are process CPU time (time.process_time), steadier than wall time on a shared
machine. Each configuration is one slave with ``ports`` output ports of ``size`` elements, sampled
``rows`` times (every call records: no interval). The figure is the wall time of all the
``sample`` calls plus ``close`` divided by the number of rows, so it includes the Parquet
writes. Also printed: the cost of the master's non-finite check of that slave's outputs
(one call per slave step). The ``C`` columns: the same through the master's compiled loops
in C (``master_loop.c``, which write a recorded row themselves where the recorder has an
interval: ``Recorder.skip_slot``; here one call of its ``tick`` per row, with the interval
one tick; and its scan of the outputs for NaN and inf), where the helper is available.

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


def one_c(ports: int, size: int, rows: int) -> float | None:
    """:func:`one` through ``master_loop.c``'s ``tick`` (a record operation per call)."""
    from onorbit_cosim.cosim.master_loop import tick_function

    tick = tick_function()
    if tick is None:
        return None
    s = Wide("w", ports, size)
    s.setup_experiment(0.0, 1.0)
    s.enter_initialization_mode()
    folder = Path(tempfile.mkdtemp(prefix="bench-rec-"))
    try:
        rec = Recorder(folder, {"w": s}, [("w", f"p{i}") for i in range(ports)],
                       interval_ticks=1)
        rec.open()
        ops = ((5, "w", rec.skip_slot("w"), 0, 0),)
        ctx = (rec, {}, None, False)
        t0 = time.process_time()
        for k in range(rows):
            tick(ops, (k * 1e-3,), k, ctx)
        rec.close()
        return (time.process_time() - t0) / rows * 1e6
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def check_cost_c(ports: int, size: int, n: int = 20000) -> float | None:
    """The finite check of :func:`check_cost` in ``master_loop.c`` (one ``tick`` call)."""
    from onorbit_cosim.cosim.master import Master, _FiniteCheck, _Ops
    from onorbit_cosim.cosim.master_loop import tick_function

    tick = tick_function()
    if tick is None:
        return None
    s = Wide("w", ports, size)
    m = Master({"w": s}, [])
    m.initialize()
    ops = ((6, ("w",), (_Ops(m, None, {"w": _FiniteCheck(s)}).check("w"),)),)
    ctx = (None, {}, None, False)
    t0 = time.process_time()
    for k in range(n):
        tick(ops, (0.0,), k, ctx)
    return (time.process_time() - t0) / n * 1e6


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
    print(f"{'ports x size':>14} {'width':>6} {'us/row':>8} {'C us/row':>9} "
          f"{'check us/step':>14} {'C check':>8}")

    def fmt(x, w):
        return f"{x:{w}.2f}" if x is not None else f"{'-':>{w}}"

    for ports, size in CONFIGS:
        best = min(one(ports, size, a.rows) for _ in range(a.repeat))
        rows_c = [one_c(ports, size, a.rows) for _ in range(a.repeat)]
        best_c = None if rows_c[0] is None else min(rows_c)
        c, cc = check_cost(ports, size), check_cost_c(ports, size)
        print(f"{ports:>6} x {size:<5} {ports * size:6d} {best:8.2f} {fmt(best_c, 9)} "
              f"{fmt(c, 14)} {fmt(cc, 8)}")


if __name__ == "__main__":
    main()
