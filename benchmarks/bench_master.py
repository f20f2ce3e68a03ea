"""Master overhead per slave per communication step, with trivial slaves, in microseconds.

What is measured, for each configuration (a chain of N slaves, one algorithm, one or two
rates):

- ``master``: the CPU time of :meth:`Master.run` (no recorder, no progress callback), after
  the slaves are built and :meth:`Master.initialize` has run (neither is timed);
- ``bare``: the CPU time of replaying the master's own slave calls: every ``do_step`` and
  ``update_outputs`` call of a master run of the same length, logged once (in order, with
  its arguments; a multi-rate run's deferred feedthrough refreshes included), replayed
  as ``for f, args in log: f(*args)`` on slaves initialised by a master of the same wiring
  and options. No copies, no records, no checks: what the slaves alone cost. (The replay
  loop's own ~0.1 us per call counts as slave time: the overhead is, if anything, that much
  too small.)

Each is timed for a run of S steps and one of 2S steps, the four runs interleaved in
one repeat (master S, bare S, master 2S, bare 2S, the bare run first in every other repeat;
``gc.collect()`` before each), ``--repeat`` repeats. With k(S) the slave-steps
(``do_step`` calls) of a run of S steps:

    master   = (master(2S) - master(S)) / (k(2S) - k(S))   marginal, us per slave-step
    bare     = (bare(2S) - bare(S)) / (k(2S) - k(S))        marginal, us per slave-step
    overhead = median over the repeats of (master - bare)  (target, issue 16: <= 5 us
               per slave-step), each repeat's from its own four runs
    fixed    = (master(S) - k(S) master) - (bare(S) - k(S) bare)             us per run

``master``, ``bare`` and ``fixed`` are from the best (smallest) time of each of the four
runs over the repeats. The overhead is paired instead: a master run and its bare replay are
a fraction of a second apart, so they meet the machine at the same speed, while the best
master and the best bare run of seven repeats may come from minutes when the machine (a
shared virtual one: the same loop took 0.83 s and 1.5 s in one minute here) ran at
different speeds (``python integ``, N = 50, from best-of times: -12.9 and +19.4 us per
slave-step in one run; paired, in the next sitting: -0.9 to +2.4). ``fixed`` is what a run of the
master costs once, whatever its length, beyond the slaves: the multi-rate plan's trace and
compilation (``_MultiRatePlan.build``), the single-rate loop's lists, the finite checks,
the check at t0. It is printed in its own column and is not part of the overhead per
slave-step. ``noise``: half the interquartile range of the repeats' overheads (the
machine's noise in the figure). ``upd``:
``update_outputs`` calls per slave-step (the feedthrough refreshes the master makes,
counted as slave time). One untimed master run of each configuration comes first (imports,
the FMU's unzip, first calls); S is chosen so that the marginal part of the master's run
of S steps takes about ``--budget`` s of CPU (from two more untimed runs of s0 and 3 s0
steps), at least 20 steps and 1000 slave-steps, and long enough that the marginal part is
at least twice the fixed cost (N = 50 multi-rate: the plan's build): many short repeats,
so that the best of them falls in a quiet moment of a shared machine. Where the slaves
are expensive (``python integ``: about 65 us per slave-step) the overhead is a small
difference of two large figures, and the slaves' own run-to-run variation (up to 10 us per
slave-step, and in a busy minute 30 us, even paired) shows in it as scatter of either sign:
those rows are context (marked so, and left out of the target's verdict); the master's
overhead with such slaves is the ``python no-op`` chain's, the same slaves with an empty
step.

CPU time of this process (``time.process_time``), not wall time: the figures are meant to
be read on a shared machine, where wall time counts the other processes' work too. The
differences of best-of times still carry the machine's noise: compare figures of one run.

Chains:

- ``python gain``: a library ``constant`` followed by N-1 library ``gain`` blocks (direct
  feedthrough, refreshed at every communication point);
- ``python no-op``: N library ``integrator`` blocks whose ``step`` does nothing
  (:class:`NoOpIntegrator`): no feedthrough, the master's work of ``python integ`` with a
  slave cost of about 0.2-0.3 us per slave-step;
- ``python integ``: N library ``integrator`` blocks (no feedthrough; each one RK4 step),
  context only;
- ``fmu gain``: N C ``Gain`` FMUs (FMI 2, 3-vectors, direct feedthrough) through FmuSlave;
- ``fmu dahlquist``: N C ``Dahlquist`` FMUs (FMI 2, no feedthrough) through FmuSlave.

The N instances of one FMU share one loaded copy of its library (the FMU is unzipped once
per process, :func:`onorbit_cosim.cosim.fmu_archive.extracted`; ``dlopen`` of the same
path returns the same handle): the header prints the number of distinct library handles.

Each chain runs on one rate (all slaves at 1 ms) with held inputs (``ex`` 0: the master's
single-rate loop, ``_run_single_rate``) and with first-order extrapolation (``ex`` 1, the
scenario files' default: the single-rate loop for extrapolated links, ``_run_extrapolated``,
lines through the last two samples of each source), and, in the rows marked ``multi``, with
the last slave at 2 ms, held inputs (the compiled multi-rate plan, ``_MultiRatePlan``:
the general loop's histories and deferred feedthrough refreshes replayed once over the 2 ms
hyperperiod) and first-order extrapolation (the same plan, its histories and lines in C).
The ``loop`` column names the loop that ran (``Master.loop``: ``held``, ``extrap``,
``multi`` or ``general``).

Run: ``python benchmarks/bench_master.py [--quick] [--profile] [--compare]`` (needs
``make fmus``); ``--quick`` (a smoke run of about a minute): N = 2 and 10, 3 repeats, half
the budget. The compiled loops run each tick in one call into C (``master_loop.c``; the
``loop`` column says ``C``); ``--compare`` adds a row per configuration for their Python
versions (``Master.native_ticks = False``), whose master runs alternate with the C ones in
every repeat (the same bare runs): the figures of the two side by side.
``--profile`` prints the cProfile summary of the largest overhead's master run (2S steps).
No assertion: this script only prints figures.
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import io
import os
import pstats
import statistics
import sys
import time
from fractions import Fraction
from pathlib import Path

from onorbit_cosim.cosim.graph import Connection
from onorbit_cosim.cosim.library import Constant, Gain, Integrator
from onorbit_cosim.cosim.master import Master, MasterOptions

REPO = Path(__file__).resolve().parents[1]
FMU_DIR = REPO / "build" / "fmus" / "fmi2"
TARGET_US = 5.0  # issue 16, target 4
H = 1e-3  # the step [s] (stop times: Fraction(steps, 1000), exact)


def make_chain(kind: str, n: int):
    """(slaves, connections) of a chain of n trivial slaves."""
    if kind == "python gain":
        slaves = {"s0": Constant("s0", value=[1.0])}
        slaves.update({f"s{i}": Gain(f"s{i}", k=1.0) for i in range(1, n)})
        port_in, port_out = "u", "y"
    elif kind == "python integ":
        slaves = {f"s{i}": Integrator(f"s{i}", k=-1.0, x0=[1.0]) for i in range(n)}
        port_in, port_out = "u", "y"
    elif kind == "python no-op":
        slaves = {f"s{i}": NoOpIntegrator(f"s{i}", k=-1.0, x0=[1.0]) for i in range(n)}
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


class NoOpIntegrator(Integrator):
    """The ``python integ`` chain's slave with an empty ``step``: the same ports, sizes, no
    feedthrough and life-cycle (``do_step`` as the base class makes it), so the same work
    for the master, whose copies, calls, checks and records do not depend on what a step
    computes, at 0.2-0.3 us per slave-step instead of the RK4 step's 65."""

    def step(self, t, h):
        pass


#: chains whose rows are context, not the target's verdict (see the module docstring)
CONTEXT_ONLY = ("python integ",)

_CHAINS: dict = {}


def chain(kind: str, n: int):
    """make_chain's slaves and connections, built once per (kind, n): a Master
    re-initialises them (FmuSlave instantiates again after ``free``)."""
    key = (kind, n)
    if key not in _CHAINS:
        _CHAINS.clear()
        _CHAINS[key] = make_chain(kind, n)
    return _CHAINS[key]


MASTER = Master  # the class measured (a comparison script may put another one here)


def _master(kind: str, n: int, steps: int, algorithm: str, multi: bool,
            extrapolation: int = 0, native: bool = True) -> Master:
    slaves, conns = chain(kind, n)
    opts = MasterOptions(algorithm=algorithm, step=H, stop_time=Fraction(steps, 1000),
                         slave_steps={f"s{n - 1}": 2 * H} if multi else {},
                         extrapolation=extrapolation)
    master = MASTER(slaves, conns, opts)
    master.native_ticks = native  # False: the compiled loops' Python versions
    master.initialize()
    return master


def time_master(kind: str, n: int, steps: int, algorithm: str, profile: bool = False,
                multi: bool = False, extrapolation: int = 0, native: bool = True):
    """(CPU time of Master.run, feedthrough slaves, profile or None, the master)."""
    master = _master(kind, n, steps, algorithm, multi, extrapolation, native)
    prof = cProfile.Profile() if profile else None
    gc.collect()
    t0 = time.process_time()
    if prof:
        prof.enable()
    master.run()
    if prof:
        prof.disable()
    cpu = time.process_time() - t0
    ft = set(master.ft_order)
    master.terminate()
    return cpu, ft, prof, master


def call_log(kind: str, n: int, steps: int, algorithm: str, multi: bool,
             extrapolation: int = 0) -> list:
    """The slave calls of a master run, in order: ``[(bound method, args)]`` for every
    ``do_step`` and ``update_outputs`` the master made (the calls are logged by wrappers;
    the run itself is not timed)."""
    master = _master(kind, n, steps, algorithm, multi, extrapolation)
    log: list = []
    for s in master.slaves.values():
        step, update = s.do_step, s.update_outputs

        def logged_step(t, h, f=step):
            log.append((f, (t, h)))
            return f(t, h)

        def logged_update(t, f=update):
            log.append((f, (t,)))
            return f(t)

        s.do_step, s.update_outputs = logged_step, logged_update
    try:
        master.run()
    finally:
        for s in master.slaves.values():  # the class's methods again
            del s.do_step, s.update_outputs
        master.terminate()
    return log


def time_bare(kind: str, n: int, steps: int, algorithm: str, multi: bool, log: list,
              extrapolation: int = 0) -> float:
    """CPU time of the slave calls of the master's run (``log``, :func:`call_log`) without
    any coupling work, on slaves initialised by a master of the same wiring and options."""
    master = _master(kind, n, steps, algorithm, multi, extrapolation)  # the same buffers
    gc.collect()
    t0 = time.process_time()
    for f, args in log:
        f(*args)
    cpu = time.process_time() - t0
    master.terminate()
    return cpu


def loop_of(m) -> str:
    """The loop a master ran (``Master.loop``, `` C`` where its ticks ran in C:
    ``Master.native``; a master without that attribute: ``multi`` or ``?``)."""
    loop = getattr(m, "loop", None)
    if loop is None:
        return "multi" if getattr(m, "planned", False) else "?"
    return ({"extrapolated": "extrap", "multi-rate": "multi"}.get(loop, loop)
            + (" C" if getattr(m, "native", False) else ""))


def measure(kind: str, n: int, algorithm: str, multi: bool, repeat: int, budget: float,
            extrapolation: int = 0, natives=(True,)):
    """[(S, master us, bare us, overhead us per slave-step, fixed us per run, noise us per
    slave-step, update_outputs calls per slave-step, loop)] per entry of ``natives`` (True:
    the compiled loops' ticks in C where available, False: their Python versions; their
    master runs alternate in each repeat); see the module docstring."""
    s0 = max(20, 400 // n)  # >= 12 ticks: a multi-rate plan traces the same ticks for all
    ex = extrapolation
    time_master(kind, n, s0, algorithm, multi=multi, extrapolation=ex)  # warm-up (untimed)
    short, _, _, m = time_master(kind, n, s0, algorithm, multi=multi, extrapolation=ex)
    long, _, _, _ = time_master(kind, n, 3 * s0, algorithm, multi=multi, extrapolation=ex)
    per_step = (long - short) / (2 * s0)  # marginal CPU s per step, roughly
    if per_step < 0.05 * short / s0:
        # the difference is noise (a fast loop on a busy machine): the mean cost per step,
        # fixed cost included, bounds it from above (else the step count below explodes:
        # 30 million steps and 12 GB of call logs were seen once)
        per_step = short / s0
    fixed = max(0.0, short - s0 * per_step)  # and the fixed cost per run, roughly
    # >= 1000 slave-steps, and a marginal part of at least twice the fixed cost; at most
    # 2e6 slave calls per call log
    steps = max(20, -(-1000 // n), int(budget / per_step), int(2 * fixed / per_step))
    steps = min(steps, 1_000_000 // n)
    steps += steps & 1  # even: the slow slave's steps halve exactly
    logs = {length: call_log(kind, n, length, algorithm, multi, ex)
            for length in (steps, 2 * steps)}
    runs: dict[tuple[str, int], list[float]] = {}
    loops = {}
    for i in range(repeat):
        for length in (steps, 2 * steps):
            # the bare replay before the masters in every other repeat: a machine that
            # speeds up or slows down during a repeat then favours neither
            order = ["b", *natives] if i % 2 else [*natives, "b"]
            for who in order:
                if who == "b":
                    cpu = time_bare(kind, n, length, algorithm, multi, logs[length], ex)
                else:
                    cpu, _, _, m = time_master(kind, n, length, algorithm, multi=multi,
                                               extrapolation=ex, native=who)
                    loops[who] = loop_of(m)
                runs.setdefault((who, length), []).append(cpu)
    best = {k: min(v) for k, v in runs.items()}

    def n_steps(log):
        return sum(1 for _, args in log if len(args) == 2)

    k1, k2 = n_steps(logs[steps]), n_steps(logs[2 * steps])  # slave-steps of the runs
    updates = (len(logs[2 * steps]) - k2) / k2
    b_us = (best[("b", 2 * steps)] - best[("b", steps)]) / (k2 - k1) * 1e6
    out = []
    for native in natives:
        m_us = (best[(native, 2 * steps)] - best[(native, steps)]) / (k2 - k1) * 1e6
        fixed = ((best[(native, steps)] - k1 * m_us * 1e-6)
                 - (best[("b", steps)] - k1 * b_us * 1e-6))
        # the overhead of each repeat from its own four runs (paired: the master and the
        # bare replay a fraction of a second apart, at the same speed of the machine),
        # then the median over the repeats; the noise: half their interquartile range
        paired = sorted(
            ((runs[(native, 2 * steps)][i] - runs[(native, steps)][i])
             - (runs[("b", 2 * steps)][i] - runs[("b", steps)][i])) / (k2 - k1) * 1e6
            for i in range(repeat))
        over = statistics.median(paired)
        q1, _, q3 = statistics.quantiles(paired, n=4) if repeat > 1 else (over, over, over)
        out.append((steps, m_us, b_us, over, fixed * 1e6, (q3 - q1) / 2, updates,
                    loops[native]))
    return out


def library_handles(kind: str, n: int = 3) -> int | None:
    """Distinct shared-library handles of n instances of one FMU (None: not an FMU)."""
    if not kind.startswith("fmu"):
        return None
    m = _master(kind, n, 10, "jacobi", False)
    handles = {s._lib._handle for s in m.slaves.values()}
    m.terminate()
    return len(handles)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs (a smoke run)")
    ap.add_argument("--repeat", type=int, default=None,
                    help="repeats (default 7, --quick 3)")
    ap.add_argument("--budget", type=float, default=None,
                    help="CPU s of the master's run of S steps (default 0.03, --quick 0.015)")
    ap.add_argument("--configs", default="single0,multi0,single1,multi1",
                    help="rates and extrapolation orders (default: all four rows)")
    ap.add_argument("--profile", action="store_true", help="cProfile the largest overhead")
    ap.add_argument("--sizes", default=None, help="chain lengths N (default 2,10,50; "
                    "--quick 2,10)")
    ap.add_argument("--kinds", default=None,
                    help="comma-separated chains (default: all; e.g. 'fmu gain')")
    ap.add_argument("--compare", action="store_true",
                    help="also the compiled loops' Python versions (Master.native_ticks "
                    "False), their runs alternating with the C ones: a row each")
    args = ap.parse_args(argv)
    natives = (True, False) if args.compare else (True,)
    repeat = args.repeat or (3 if args.quick else 7)
    budget = args.budget or (0.015 if args.quick else 0.03)
    sizes = [int(x) for x in (args.sizes or ("2,10" if args.quick else "2,10,50")).split(",")]
    configs = [(c.strip()[:-1] == "multi", int(c.strip()[-1]))
               for c in args.configs.split(",") if c.strip()]
    kinds = ["python gain", "python no-op", "python integ"]
    if (FMU_DIR / "Gain.fmu").is_file() and (FMU_DIR / "Dahlquist.fmu").is_file():
        kinds += ["fmu gain", "fmu dahlquist"]
    else:
        print(f"(no C FMUs in {FMU_DIR}: run `make fmus`; FMU rows skipped)")
    if args.kinds:
        kinds = [k.strip() for k in args.kinds.split(",") if k.strip() in kinds]
    print(f"master overhead per slave per step [us CPU]: marginal (runs of S and 2S steps), "
          f"median of {repeat} paired repeats; target <= {TARGET_US:g} us; load average "
          + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    for kind in kinds:
        h = library_handles(kind)
        if h is not None:
            print(f"  {kind}: 3 instances share {h} loaded library cop{'y' if h == 1 else 'ies'}")
    print()
    head = (f"{'slaves':14s} {'algorithm':13s} {'rates':6s} {'ex':>2s} {'loop':9s} "
            f"{'N':>3s} {'S':>6s} "
            f"{'master':>8s} {'bare':>8s} {'overhead':>9s} {'fixed/run':>10s} {'noise':>6s} "
            f"{'upd':>5s}  ok")
    print(head)
    print(f"{'':14s} {'':13s} {'':6s} {'':>2s} {'':9s} {'':>3s} {'steps':>6s} {'us':>8s} "
          f"{'us':>8s} "
          f"{'us':>9s} {'us':>10s} {'us':>6s} {'/step':>5s}")
    print("-" * len(head))
    worst = None
    per_kind: dict[str, list[float]] = {}
    for kind in kinds:
        for algorithm in ("jacobi", "gauss-seidel"):
            for multi, ex in configs:
                for n in sizes:
                    rows = measure(kind, n, algorithm, multi, repeat, budget, ex, natives)
                    for native, row in zip(natives, rows, strict=True):
                        steps, m_us, b_us, over, fixed, noise, upd, loop = row
                        print(f"{kind:14s} {algorithm:13s} "
                              f"{'multi' if multi else 'single':6s} {ex:2d} {loop:9s} "
                              f"{n:3d} {steps:6d} {m_us:8.2f} {b_us:8.2f} {over:9.2f} "
                              f"{fixed:10.0f} {noise:6.2f} {upd:5.2f}  "
                              f"{'yes' if over <= TARGET_US else 'NO'}"
                              f"{' (context)' if kind in CONTEXT_ONLY else ''}")
                        sys.stdout.flush()
                        if not native or kind in CONTEXT_ONLY:  # (comparison only)
                            continue
                        per_kind.setdefault(kind, []).append(over)
                        if worst is None or over > worst[0]:
                            worst = (over, kind, algorithm, n, steps, multi, ex)
    if per_kind:
        print("\nmedian overhead per chain [us per slave-step]: " + ", ".join(
            f"{k} {statistics.median(v):.2f}" for k, v in per_kind.items()))
    if worst is not None:
        print(f"target 4 (issue 16): largest overhead {worst[0]:.2f} us per slave-step "
              f"({worst[1]}, {worst[2]}, {'multi' if worst[5] else 'single'}-rate, "
              f"extrapolation {worst[6]}, N = {worst[3]}); target <= {TARGET_US:g} us: "
              f"{'holds' if worst[0] <= TARGET_US else 'does not hold'}")
    if args.profile and worst is not None:
        over, kind, algorithm, n, steps, multi, ex = worst
        print(f"\ncProfile of the largest overhead ({kind}, {algorithm}, N = {n}, "
              f"{2 * steps} steps):")
        _, _, prof, _ = time_master(kind, n, 2 * steps, algorithm, profile=True, multi=multi,
                                    extrapolation=ex)
        out = io.StringIO()
        pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(15)
        print(out.getvalue())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
