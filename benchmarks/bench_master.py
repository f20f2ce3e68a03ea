"""Master overhead per slave per communication step, with trivial slaves, in microseconds.

For each configuration a chain of N slaves is stepped by :class:`Master` (no recorder) and,
separately, by a bare loop that makes exactly the slave calls the master makes
(``do_step`` for every slave, ``update_outputs`` for every direct-feedthrough slave) but
does no coupling. Then

    total    = CPU time of Master.run / (N * steps)
    slaves   = CPU time of the bare loop / (N * steps)
    overhead = total - slaves          (target, issue 16: <= 5 us per slave-step)

CPU time of this process (``time.process_time``), not wall time: the figures are meant to
be read on a shared machine, where wall time counts the other processes' work too.

Chains:

- ``python gain``: a library ``constant`` followed by N-1 library ``gain`` blocks (direct
  feedthrough, refreshed at every communication point);
- ``python integ``: N library ``integrator`` blocks (no feedthrough; each one RK4 step);
- ``fmu gain``: N C ``Gain`` FMUs (FMI 2, 3-vectors, direct feedthrough) through FmuSlave;
- ``fmu dahlquist``: N C ``Dahlquist`` FMUs (FMI 2, no feedthrough) through FmuSlave.

Each chain runs on one rate (all slaves at 1 ms: the master's single-rate loop) and, in the
rows marked ``multi``, with the last slave at 2 ms (the compiled multi-rate plan,
``_MultiRatePlan``: the general loop's histories and deferred feedthrough refreshes replayed
once over the 2 ms hyperperiod); its bare loop steps that slave every other millisecond.

Run: ``python benchmarks/bench_master.py [--quick] [--profile]`` (needs ``make fmus``).
``--profile`` prints the cProfile summary of the slowest configuration's master run.
Timings are the best of ``--repeat`` runs. No assertion: this script only prints figures.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time
from pathlib import Path

from onorbit_cosim.cosim.graph import Connection
from onorbit_cosim.cosim.library import Constant, Gain, Integrator
from onorbit_cosim.cosim.master import Master, MasterOptions

REPO = Path(__file__).resolve().parents[1]
FMU_DIR = REPO / "build" / "fmus" / "fmi2"
TARGET_US = 5.0  # issue 16, target 4
H = 1e-3


def make_chain(kind: str, n: int):
    """(slaves, connections) of a chain of n trivial slaves."""
    if kind == "python gain":
        slaves = {"s0": Constant("s0", value=[1.0])}
        slaves.update({f"s{i}": Gain(f"s{i}", k=1.0) for i in range(1, n)})
        port_in, port_out = "u", "y"
    elif kind == "python integ":
        slaves = {f"s{i}": Integrator(f"s{i}", k=-1.0, x0=[1.0]) for i in range(n)}
        port_in, port_out = "u", "y"
    elif kind == "fmu gain":
        from onorbit_cosim.cosim.fmu import FmuSlave

        slaves = {f"s{i}": FmuSlave(f"s{i}", FMU_DIR / "Gain.fmu", k=1.0) for i in range(n)}
        port_in, port_out = "u", "y"
    elif kind == "fmu dahlquist":
        from onorbit_cosim.cosim.fmu import FmuSlave

        slaves = {f"s{i}": FmuSlave(f"s{i}", FMU_DIR / "Dahlquist.fmu", k=-1.0)
                  for i in range(n)}
        port_in, port_out = "u", "x"
    else:
        raise ValueError(kind)
    conns = [Connection(f"s{i}", port_out, f"s{i + 1}", port_in) for i in range(n - 1)]
    return slaves, conns


def time_master(kind: str, n: int, steps: int, algorithm: str, profile: bool = False,
                multi: bool = False):
    slaves, conns = make_chain(kind, n)
    opts = MasterOptions(algorithm=algorithm, step=H, stop_time=steps * H,
                         slave_steps={f"s{n - 1}": 2 * H} if multi else {})
    master = Master(slaves, conns, opts)
    master.initialize()
    prof = cProfile.Profile() if profile else None
    t0 = time.process_time()
    if prof:
        prof.enable()
    master.run()
    if prof:
        prof.disable()
    wall = time.process_time() - t0
    ft = set(master.ft_order)
    master.terminate()
    return wall, ft, prof


def time_bare(kind: str, n: int, steps: int, feedthrough: set[str],
              multi: bool = False) -> float:
    """The slave calls of the same run without any coupling work."""
    slaves, conns = make_chain(kind, n)
    master = Master(slaves, conns, MasterOptions(step=H, stop_time=steps * H))
    master.initialize()  # the same life-cycle and buffers
    calls = [(s.do_step, s.update_outputs if name in feedthrough else None)
             for name, s in slaves.items()]
    slow = calls.pop() if multi else None
    t = 0.0
    t0 = time.process_time()
    for k in range(steps):
        for step, update in calls:
            if update is not None:
                update(t)
            step(t, H)
        if slow is not None and not k & 1:
            if slow[1] is not None:
                slow[1](t)
            slow[0](t, 2 * H)
        t += H
    wall = time.process_time() - t0
    master.terminate()
    return wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    ap.add_argument("--profile", action="store_true", help="cProfile the slowest case")
    ap.add_argument("--sizes", default="2,10,50", help="chain lengths N")
    args = ap.parse_args(argv)
    sizes = [int(x) for x in args.sizes.split(",")]
    work = 4_000 if args.quick else 20_000  # slave-steps per measurement
    kinds = ["python gain", "python integ"]
    if (FMU_DIR / "Gain.fmu").is_file() and (FMU_DIR / "Dahlquist.fmu").is_file():
        kinds += ["fmu gain", "fmu dahlquist"]
    else:
        print(f"(no C FMUs in {FMU_DIR}: run `make fmus`; FMU rows skipped)")
    print(f"master overhead per slave per step [us CPU], best of {args.repeat}; "
          f"target <= {TARGET_US:g} us\n")
    head = (f"{'slaves':14s} {'algorithm':13s} {'rates':6s} {'N':>3s} {'steps':>6s} "
            f"{'total':>8s} {'slaves':>8s} {'overhead':>9s}  ok")
    print(head)
    print("-" * len(head))
    worst = None
    for kind in kinds:
        for algorithm in ("jacobi", "gauss-seidel"):
            for multi in (False, True):
                for n in sizes:
                    steps = max(50, work // n)
                    best_m = best_b = float("inf")
                    for _ in range(args.repeat):
                        wall, ft, _ = time_master(kind, n, steps, algorithm, multi=multi)
                        best_m = min(best_m, wall)
                        best_b = min(best_b, time_bare(kind, n, steps, ft, multi=multi))
                    # slave-steps: the slow slave of a multi-rate chain steps every other ms
                    scale = 1e6 / (n * steps - (steps // 2 if multi else 0))
                    total, own = best_m * scale, best_b * scale
                    over = total - own
                    print(f"{kind:14s} {algorithm:13s} {'multi' if multi else 'single':6s} "
                          f"{n:3d} {steps:6d} {total:8.2f} {own:8.2f} {over:9.2f}  "
                          f"{'yes' if over <= TARGET_US else 'NO'}")
                    sys.stdout.flush()
                    if worst is None or over > worst[0]:
                        worst = (over, kind, algorithm, n, steps, multi)
    if worst is not None:
        print(f"\ntarget 4 (issue 16): largest overhead {worst[0]:.2f} us per slave-step "
              f"({worst[1]}, {worst[2]}, {'multi' if worst[5] else 'single'}-rate, "
              f"N = {worst[3]}); target <= {TARGET_US:g} us: "
              f"{'holds' if worst[0] <= TARGET_US else 'does not hold'}")
    if args.profile and worst is not None:
        over, kind, algorithm, n, steps, multi = worst
        print(f"\ncProfile of the largest overhead ({kind}, {algorithm}, N = {n}):")
        _, _, prof = time_master(kind, n, steps, algorithm, profile=True, multi=multi)
        out = io.StringIO()
        pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(15)
        print(out.getvalue())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
