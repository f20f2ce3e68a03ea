"""Real-time factor of the full visual-servoing scenario (issue 8; target >= 10x real time).

Scenario ``humanoid-visual-servoing`` as bundled: DART humanoid + ISS at 1 kHz (RK4), the
law-3 controller and the planner at 1 kHz, camera at 30 Hz (slave stepped at 1 kHz),
Perturbation FMUs at 100 Hz (humanoid) and 10 Hz (ISS), Simple Orbit FMU at 10 Hz.
Run on one core (``taskset -c 0`` if available) with ``python benchmarks/bench_visual_servoing.py
[stop_time]``. Prints the real-time factor and where the wall time goes: every slave's
``do_step`` and feedthrough ``update_outputs`` are timed, the rest is the master (gather,
histories, recording).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from onorbit_cosim.api import execute, prepare

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "onorbit_cosim/scenarios/humanoid-visual-servoing.yaml"


def main(stop_time: float = 2.0, law: int = 3) -> None:
    os.chdir(ROOT)  # the scenario's model paths are relative to the repository root
    built, master = prepare(SCENARIO, [f"master.stop_time={stop_time}", f"ctrl.law={law}"])
    spent: dict[str, float] = defaultdict(float)
    calls: dict[str, int] = defaultdict(int)

    def timed(name, fn, what):
        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent[(name, what)] += time.perf_counter() - t0
                calls[(name, what)] += 1
        return wrapper

    for name, s in built.slaves.items():
        s.do_step = timed(name, s.do_step, "do_step")
        s.update_outputs = timed(name, s.update_outputs, "update_outputs")
    with tempfile.TemporaryDirectory() as out:
        res = execute(built, master, Path(out))
    sm = res.summary
    wall = sm["run_wall_time"]
    print(f"humanoid-visual-servoing, law {law}: {sm['simulated_time']:.2f} s simulated in "
          f"{wall:.2f} s wall: real-time factor {sm['real_time_factor']:.3f} "
          f"(target >= 10)")
    print(f"per 1 ms step: {wall / sm['simulated_time']:.3f} ms wall")
    total = sum(spent.values())
    print(f"{'slave':10s} {'call':15s} {'calls':>7s} {'total s':>8s} {'us/call':>8s} {'share':>6s}")
    for (name, what), s in sorted(spent.items(), key=lambda kv: -kv[1]):
        n = calls[(name, what)]
        print(f"{name:10s} {what:15s} {n:7d} {s:8.3f} {1e6 * s / n:8.1f} {s / wall:6.1%}")
    print(f"{'master':10s} {'(rest)':15s} {'':7s} {wall - total:8.3f} {'':8s} "
          f"{(wall - total) / wall:6.1%}")


if __name__ == "__main__":
    main(*(float(a) for a in sys.argv[1:2]))
