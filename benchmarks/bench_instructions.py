"""Instructions and simulated cache misses per 1 ms step of the visual-servoing scenario, by
library: the figures of issue 16's target 1 that a busy machine does not move.

Why: on the shared virtual machines this project is measured on, CPU time per step changes
up to 2x between sittings and by tens of percent within a minute (the same Python loop took
0.83 s and 1.51 s in one minute), so a cut of a few percent is hard to see in seconds.
Instruction counts are the same from run to run whatever else the machine does, and
valgrind's cache simulation says which code waits on the caches rather than computes.

What: ``humanoid-visual-servoing`` as bundled (``make demo``'s scenario), run twice under
``valgrind --tool=callgrind --cache-sim=yes``, for ``--short`` and ``--long`` simulated
seconds, collecting only inside the master's compiled tick (``tick`` in
``onorbit_cosim/cosim/master_loop.c``: every slave call, copy, check and record of a step;
not the set-up, not the writing of the results at the end, and the recorder's wall-time
flushes are off, ``ONORBIT_FLUSH_SECONDS``, since valgrind runs some 50x slower). The
difference of the two runs divided by the difference of their steps is the cost of a step
in the steady state (one-time work of the first ticks, such as a first camera frame's
set-up, cancels). Per shared object (DART, OpenCV, the Python interpreter, each generated
library, the FMUs' binaries, ...):

- ``Ir``: instructions executed per step;
- ``I1mr``: instruction fetches that missed the simulated first-level instruction cache;
- ``D1mr``, ``D1mw``: data reads and writes that missed the first-level data cache;
- ``LLm``: misses of the simulated last level (all three kinds); ``--ll 524288,8,64``
  sizes it as one core's second-level cache, so that it counts what the run fetches from
  beyond that cache.

Valgrind simulates two levels only (the first-level caches and the last level, sized as
this CPU reports them, or as ``--ll`` says); by default the second-level cache of a real
core (512 kB here) is not in the model: a first-level miss costs an L2 hit when the code or
data is still there, and an L3 or memory access when the other slaves of the step evicted
it. ``--ll 524288,8,64`` models that second level as the last one instead (this CPU's
8 MB L3 is then not modelled). A library with many ``I1mr`` per step for its
``Ir`` is bound by fetching its own code (straight-line generated code larger than the
instruction cache: the control law), not by its arithmetic.

Run: ``python benchmarks/bench_instructions.py [--short 0.2] [--long 0.6]`` (about 10 min
on this machine class for the defaults; needs ``valgrind``, from Debian's package: without
it the script says so and exits 0). No assertion: this script only prints figures.
"""

from __future__ import annotations

import argparse
import collections
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = "onorbit_cosim/scenarios/humanoid-visual-servoing.yaml"
EVENTS = ("Ir", "I1mr", "D1mr", "D1mw", "ILmr", "DLmr", "DLmw")
H = 1e-3  # the scenario's master step [s]

RUN = f"""
import sys, tempfile
from pathlib import Path
from onorbit_cosim.api import execute
from onorbit_cosim.scenario import prepare
built, master = prepare(Path({SCENARIO!r}), ["master.stop_time=" + sys.argv[1]])
with tempfile.TemporaryDirectory() as out:
    execute(built, master, Path(out))
"""


def callgrind(stop: float, out: Path, ll: str | None = None) -> Path:
    """Run the scenario for ``stop`` simulated seconds under callgrind (``ll``: valgrind's
    ``--LL=size,associativity,line`` for the simulated last level); its output file."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg",
               ONORBIT_FLUSH_SECONDS="1e9", OPENBLAS_NUM_THREADS="1")
    dest = out / f"callgrind.{stop:g}"
    cmd = ["valgrind", "--tool=callgrind", "--cache-sim=yes", "--collect-atstart=no",
           "--toggle-collect=tick", f"--callgrind-out-file={dest}",
           *([f"--LL={ll}"] if ll else []), sys.executable, "-c", RUN, f"{stop:g}"]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    if proc.returncode != 0 or not dest.is_file() or dest.stat().st_size == 0:
        sys.exit(f"valgrind run of {stop:g} s failed (exit {proc.returncode}):\n"
                 + proc.stderr[-2000:])
    return dest


def per_object(path: Path) -> dict[str, list[int]]:
    """Self cost of every shared object (the events of :data:`EVENTS`), read from the
    callgrind output file itself: each cost line counts for the object of the last ``ob=``
    line, except the line after a ``calls=`` line (the inclusive cost of a call, counted
    where it is spent). (``callgrind_annotate``'s table is per file and function name: two
    objects with a function of the same name, the FMUs' ``fmi2SetReal`` or the generated
    libraries' CasADi helpers, share one row there, under one object's name.)"""
    costs: dict[str, list[int]] = collections.defaultdict(lambda: [0] * len(EVENTS))
    names: dict[str, str] = {}  # compressed object names: "(id) name" once, then "(id)"
    cols: list[int] = []
    obj, after_call = "???", False
    with open(path) as f:
        for line in f:
            c = line[:1]
            if c.isdigit() or c in "+-*":
                if after_call:  # the inclusive cost of the call above
                    after_call = False
                    continue
                vals = line.split()[1:]
                row = costs[obj]
                for i, j in enumerate(cols):
                    if j < len(vals):
                        row[i] += int(vals[j])
            elif line.startswith("calls="):
                after_call = True
            elif line.startswith(("ob=", "cob=")):
                key, val = line.rstrip("\n").split("=", 1)
                if val.startswith("("):
                    ref, _, name = val[1:].partition(")")
                    if name.strip():
                        names[ref] = name.strip()
                    val = names.get(ref, "???")
                if key == "ob":
                    obj = Path(val).name
            elif line.startswith("events:"):
                have = line.split()[1:]
                cols = [have.index(e) for e in EVENTS]
    return costs


def label(obj: str) -> str:
    """A short name for a shared object (the hash of a generated library dropped)."""
    stem = obj.split(".cpython")[0].split(".abi3")[0].split(".so")[0]
    if stem.startswith("libpython"):
        return "libpython"
    if stem in ("libc", "libm", "glibc"):
        return "glibc (libc, libm)"
    parts = stem.split("_")
    if len(parts) > 1 and len(parts[-1]) >= 16 and all(c in "0123456789abcdef"
                                                       for c in parts[-1]):
        stem = "_".join(parts[:-1])
    return stem


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--short", type=float, default=0.2, help="simulated s of the short run")
    ap.add_argument("--long", type=float, default=0.6, help="simulated s of the long run")
    ap.add_argument("--top", type=int, default=20, help="rows of the table")
    ap.add_argument("--ll", default=None, metavar="SIZE,ASSOC,LINE",
                    help="the simulated last level (valgrind's --LL), e.g. 524288,8,64: a "
                    "core's 512 kB second level, so that LLm counts what the run fetches "
                    "from beyond it (default: this CPU's last level)")
    args = ap.parse_args()
    if not shutil.which("valgrind"):
        print("valgrind is not installed (Debian: apt-get install valgrind): nothing measured")
        return 0
    steps = round((args.long - args.short) / H)
    if steps < 1:
        sys.exit("--long must be longer than --short")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        short = per_object(callgrind(args.short, Path(tmp), args.ll))
        long = per_object(callgrind(args.long, Path(tmp), args.ll))
        wall = time.perf_counter() - t0
    step: dict[str, list[float]] = collections.defaultdict(lambda: [0.0] * len(EVENTS))
    for k in long:
        row = step[label(k)]
        for i, (a, b) in enumerate(zip(long[k], short.get(k, [0] * len(EVENTS)), strict=True)):
            row[i] += (a - b) / steps
    total = [sum(v[i] for v in step.values()) for i in range(len(EVENTS))]
    print(f"{SCENARIO}: per 1 ms step inside the master's ticks, steady state "
          f"(runs of {args.short:g} and {args.long:g} s, {steps} steps apart; valgrind "
          f"{wall:.0f} s; last level {args.ll or 'as this CPU reports it'})")
    head = (f"{'library':32s} {'Ir':>9s} {'share':>6s} {'I1mr':>7s} {'D1mr':>7s} "
            f"{'D1mw':>7s} {'LLm':>6s} {'I1mr/kIr':>9s}")
    print(head)
    print("-" * len(head))
    rows = sorted(step.items(), key=lambda kv: -kv[1][0])
    for obj, v in rows[:args.top]:
        ir, i1, d1r, d1w = v[0], v[1], v[2], v[3]
        ll = v[4] + v[5] + v[6]
        print(f"{obj[:32]:32s} {ir:9.0f} {100 * ir / total[0]:5.1f}% {i1:7.0f} "
              f"{d1r:7.0f} {d1w:7.0f} {ll:6.1f} {1e3 * i1 / ir if ir > 0 else 0:9.1f}")
    rest = rows[args.top:]
    if rest:
        print(f"{'(' + str(len(rest)) + ' more)':32s} {sum(v[0] for _, v in rest):9.0f}")
    print(f"{'total':32s} {total[0]:9.0f} {100.0:5.1f}% {total[1]:7.0f} {total[2]:7.0f} "
          f"{total[3]:7.0f} {total[4] + total[5] + total[6]:6.1f} "
          f"{1e3 * total[1] / total[0]:9.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
