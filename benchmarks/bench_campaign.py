"""Campaign throughput: the same N-run campaign in this process, on 1 and on 2 Dask workers.

The campaign is the coupled-oscillators scenario (two linear slaves, 10 substeps each),
``--stop`` simulated seconds per run (default 20 s: about 1 s of CPU per run here), with
its initial state dispersed, N = ``--runs`` (default 40). Three executions of the same
campaign, each into a fresh folder, one after the other in this one process:

    sequential  workers=0: the runs one after another in this process (no Dask)
    dask x1     a LocalCluster of 1 single-threaded worker process
    dask x2     a LocalCluster of 2 single-threaded worker processes (target: >= 1.8x the
                sequential throughput, issue "Campaigns")

and prints wall time, runs per second, the speed-up over sequential and the scheduler's
overhead per run, ``(T_dask1 - T_sequential) / N`` (cluster start-up included, and also
shown without it: the start-up alone is timed separately). Shared machines vary by up to 2x
within an hour: compare only the figures of one run of this script.
No assertion: this script only prints figures.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import onorbit_cosim


def _campaign(runs: int, stop: float) -> dict:
    return {
        "name": "bench",
        "scenario": "coupled-oscillators",
        "set": [f"master.stop_time={stop}", "record.interval=0.1"],
        "samples": runs,
        "seed": 1,
        "dispersions": {"mass1.x0": {"dist": "normal", "mean": [1.0, 0.0], "std": [0.1, 0.1]}},
        "metrics": ["x1_final", "x2_final"],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--stop", type=float, default=20.0, help="simulated seconds per run")
    args = ap.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")
    camp = _campaign(args.runs, args.stop)
    root = Path(tempfile.mkdtemp(prefix="bench-campaign-"))
    try:
        from dask.distributed import Client, LocalCluster

        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)
        client = Client(cluster)
        startup = time.perf_counter() - t0
        client.close()
        cluster.close()

        figures = {}
        for label, kw in (("sequential", {"workers": 0}), ("dask x1", {"workers": 1}),
                          ("dask x2", {"workers": 2})):
            t0 = time.perf_counter()
            res = onorbit_cosim.campaign(camp, out=root / label.replace(" ", ""), **kw)
            wall = time.perf_counter() - t0
            ok = int((res.table["status"] == "ok").sum())
            figures[label] = wall
            print(f"{label:10s}  {wall:7.2f} s wall  {args.runs / wall:6.2f} runs/s  "
                  f"({ok}/{args.runs} ok, mean run {res.table['wall_time_s'].mean():.3f} s)")
        seq = figures["sequential"]
        speed = seq / figures["dask x2"]
        per_run = (figures["dask x1"] - seq) / args.runs
        print(f"\nLocalCluster start-up (1 worker): {startup:.2f} s")
        print(f"scheduler overhead per run: {1e3 * per_run:.1f} ms with start-up, "
              f"{1e3 * (per_run - startup / args.runs):.1f} ms without")
        print(f"speed-up on 2 workers over sequential: {speed:.2f}x "
              f"(target >= 1.8x: {'holds' if speed >= 1.8 else 'does not hold'}; "
              f"{os.cpu_count()} cores)")
    finally:
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
