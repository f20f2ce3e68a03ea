"""Resident memory over a long run: the 850 s ETS-VII scenario (issue "1 kHz loop", target 5:
flat resident memory after warm-up).

Runs ``ets7-gravity-gradient`` to its stop time (``--stop`` for a longer run, e.g. 3600: one
simulated hour) with recording on (into a temporary folder), samples the process's resident
set size (``VmRSS`` of ``/proc/self/status``) every ``--every`` simulated seconds, and
prints RSS before the run, at its start, after the warm-up (``--warmup`` simulated seconds,
default the first quarter of the run: caches, compiled code, the first part files; the
Recorder writes one part of each slave into memory before the run, since the first part
file of a run otherwise took about 6 MB for good at a simulated time that depended on the
machine's speed, often after the warm-up: results.py, ``_Group.warm_up``; since then the
850 s run is flat to within about 1 MB after its warm-up, a simulated hour to 0.2 MB/h),
at the end of the stepping loop, the growth per simulated hour from a least-squares line
through the samples of the stepping loop after the warm-up, and whether it is flat (target:
within +-5 MB per simulated hour). Also printed: RSS after ``execute`` returned, which holds
the results read back for the scenario's metrics (the returned ``Result``'s tables, about 28
kB per simulated second here): memory of the answer, not growth of the run, so it is kept
out of the trend, and the Recorder's part-file writes (CPU ms per flush). Linux only. No
assertion: this script only prints figures.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

#: |trend| below this [MB per simulated hour] counts as flat
FLAT_MB_PER_H = 5.0


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="ets7-gravity-gradient")
    ap.add_argument("--stop", type=float, default=None, help="master.stop_time [s]")
    ap.add_argument("--until", type=float, default=None, help="stop earlier [s]")
    ap.add_argument("--every", type=float, default=10.0, help="sampling interval [s sim]")
    ap.add_argument("--warmup", type=float, default=None,
                    help="warm-up [s sim] (default: the first quarter of the run)")
    args = ap.parse_args()
    from onorbit_cosim.api import execute
    from onorbit_cosim.cosim import results
    from onorbit_cosim.scenario import prepare

    samples: list[tuple[float, float]] = []
    overrides = [] if args.stop is None else [f"master.stop_time={args.stop}"]
    built, master = prepare(args.scenario, overrides)
    start_rss = rss_mb()
    next_t = [0.0]

    def progress(t, stats):
        if t >= next_t[0]:
            samples.append((t, rss_mb()))
            next_t[0] = t + args.every

    master_run = master.run
    end = {}

    def run(*a, **k):  # the last sample at the end of the stepping loop itself
        try:
            return master_run(*a, **k)
        finally:
            end["t"] = float(master.t0) + master.stats.simulated_time
            end["rss"] = rss_mb()

    master.run = run
    flush_cpu = [0.0, 0]
    flush = results._Group.flush

    def timed_flush(self):
        c0, rows = time.process_time(), self.rows
        try:
            return flush(self)
        finally:
            if self.rows != rows:  # a part file was written
                flush_cpu[0] += time.process_time() - c0
                flush_cpu[1] += 1

    results._Group.flush = timed_flush
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        res = execute(built, master, Path(out), until=args.until, progress=progress)
        wall = time.perf_counter() - t0
        after = rss_mb()
    results._Group.flush = flush
    samples.append((end["t"], end["rss"]))
    ts = np.array([s[0] for s in samples])
    rs = np.array([s[1] for s in samples])
    if args.warmup is None:  # a quarter of the run: the allocators' first steps fall in it
        args.warmup = 0.25 * (ts[-1] - ts[0]) + ts[0]
    warm = ts >= args.warmup
    jumps = np.diff(rs)
    k = int(np.argmax(np.abs(jumps))) if jumps.size else 0
    print(f"{args.scenario}: {res.summary['simulated_time']:.0f} s simulated in {wall:.0f} s "
          f"wall, {len(samples)} RSS samples; {flush_cpu[1]} part-file flushes, "
          f"{1e3 * flush_cpu[0] / max(flush_cpu[1], 1):.2f} ms CPU each")
    print(f"RSS before the run {start_rss:.1f} MB; at t = {ts[0]:.0f} s {rs[0]:.1f} MB; "
          f"end of the run (t = {ts[-1]:.0f} s) {rs[-1]:.1f} MB; max {rs.max():.1f} MB")
    if warm.sum() >= 3:
        slope = 3600 * np.polyfit(ts[warm], rs[warm], 1)[0]
        print(f"after the {args.warmup:g} s warm-up: {rs[warm][0]:.1f} -> {rs[-1]:.1f} MB, "
              f"trend {slope:+.2f} MB per simulated hour (target: flat, |trend| <= "
              f"{FLAT_MB_PER_H:g}): {'holds' if abs(slope) <= FLAT_MB_PER_H else 'does not hold'}")
    if jumps.size:
        print(f"largest change between two samples: {jumps[k]:+.1f} MB from t = {ts[k]:.0f} "
              f"to {ts[k + 1]:.0f} s ({'after' if ts[k] >= args.warmup else 'in'} the warm-up)")
    print(f"after execute returned: {after:.1f} MB (+{after - rs[-1]:.1f} MB: the results read "
          f"back for the metrics, held by the returned Result)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
