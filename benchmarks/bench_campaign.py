"""Campaign throughput: the same N-run campaign in this process, on 1 and on 2 Dask workers.

The campaign is the coupled-oscillators scenario (two linear slaves, 10 substeps each),
``--stop`` simulated seconds per run (default 20 s: about 2.8 s of CPU per run on a quiet
machine), with its initial state dispersed, N = ``--runs`` (default 40). Four executions of
the same campaign (the same ``run_one`` per run), each into a fresh folder, one after the
other:

    sequential  workers=0: the runs one after another in this process (no Dask)
    dask x1     this process's local cluster of 1 single-threaded worker process
    dask x2     the same with 2 workers (target: >= 1.8x the sequential throughput, issue
                "Campaigns")
    procs x2    no Dask: the same runs on 2 plain worker processes of the standard library
                (``concurrent.futures.ProcessPoolExecutor``, spawned like Dask's): this
                machine's own ceiling for two runs at once (two busy cores share the L3 cache
                and, on a virtual machine, what the host gives two vCPUs), against which the
                Dask figure is set (``--no-ceiling`` skips it)

Steady state: before each timed execution its processes are warm (this process made one
short run; each worker made one short run: imports, the scenario's first build), as a
cluster that is already up is (``--scheduler``, or the local cluster, which a process keeps
for its next campaigns). The cluster's start-up and the workers' warm-up are timed apart,
and the cold figure (start-up + warm-up + campaign) is printed too.

Load-independent figures: the CPU time of each run's own thread (the table's
``cpu_time_s``) in the workers against this process, and the CPU time of every process
(this one with the scheduler, the workers) during each execution: their difference per run
is the Dask overhead in CPU seconds, and ``N * cpu(sequential) / (cpu(dask x2) / 2)`` is the
speed-up two free cores would give if a run cost the same CPU whether the other core is idle
or busy. On this machine it does not: a run's thread needs 25-40 % more CPU while the other
vCPU is busy (with a second run, or with anyone's process), so that figure is reached only
when the sequential execution had a busy neighbour too. The plain processes of ``procs x2``
have the same neighbour as the Dask workers: the CPU of all processes per run there against
``dask x2`` is Dask's own cost at equal contention. Wall-time figures need two free cores:
the load average is printed beside them. No assertion: this script only prints figures.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import shutil
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import psutil

import onorbit_cosim
from onorbit_cosim.campaign import load_campaign, plan
from onorbit_cosim.campaign.run import close_local_cluster, local_client, run_one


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


def _tree_cpu() -> float:
    """CPU seconds (user + system) of this process and all its children so far."""
    me = psutil.Process()
    total = 0.0
    for p in [me, *me.children(recursive=True)]:
        try:
            t = p.cpu_times()
            total += t.user + t.system
        except psutil.NoSuchProcess:
            pass
    return total


def _warm(root: Path, client=None) -> float:
    """One short run in this process (client None) or on every worker; its wall time."""
    camp = load_campaign(_campaign(1, 1.0))
    r = plan(camp)[0]
    args = (camp.scenario_ref(), r, camp.spec.metrics)
    t0 = time.perf_counter()
    if client is None:
        run_one(args[0], str(root / "warm-local"), *args[1:])
    else:
        futs = [client.submit(run_one, args[0], str(root / f"warm-{i}"), *args[1:],
                              workers=[w], allow_other_workers=False, pure=False)
                for i, w in enumerate(client.scheduler_info()["workers"])]
        for f in futs:
            f.result()
    return time.perf_counter() - t0


def _warm_process(root: str) -> None:
    """Initializer of a plain worker process: the same warm-up as a Dask worker's."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    _warm(Path(root) / f"warm-pool-{os.getpid()}")


def _pid_after(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def _pool_campaign(camp: dict, out: Path, n: int, root: Path) -> tuple[float, float, list]:
    """The campaign's runs on ``n`` warm plain processes: (wall time, CPU of all processes
    during the runs, rows)."""
    c = load_campaign(camp)
    runs = plan(c)
    with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_warm_process, initargs=(str(root),)) as ex:
        # every process started and warm before the clock starts: a task runs only after
        # its process's initializer, so n distinct process IDs mean n warm processes
        pids: set[int] = set()
        while len(pids) < n:
            pids |= {f.result() for f in [ex.submit(_pid_after, 0.2) for _ in range(n)]}
        c0, t0 = _tree_cpu(), time.perf_counter()
        futs = [ex.submit(run_one, c.scenario_ref(), str(out / r.run_id), r, c.spec.metrics)
                for r in runs]
        rows = [f.result() for f in futs]
        return time.perf_counter() - t0, _tree_cpu() - c0, rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--stop", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--no-ceiling", action="store_true",
                    help="skip the run on 2 plain processes (no Dask)")
    args = ap.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")
    camp = _campaign(args.runs, args.stop)
    n = args.runs
    root = Path(tempfile.mkdtemp(prefix="bench-campaign-"))
    figures: dict[str, dict] = {}
    try:
        _warm(root)
        for label, workers in (("sequential", 0), ("dask x1", 1), ("dask x2", 2)):
            f: dict = {}
            if workers:
                t0 = time.perf_counter()
                client = local_client(workers)
                f["startup"] = time.perf_counter() - t0
                f["warmup"] = _warm(root, client)
            load0 = os.getloadavg()[0]
            c0, t0 = _tree_cpu(), time.perf_counter()
            res = onorbit_cosim.campaign(camp, out=root / label.replace(" ", ""),
                                         workers=workers)
            f["wall"] = time.perf_counter() - t0
            f["cpu"] = _tree_cpu() - c0
            f["run_cpu"] = float(res.table["cpu_time_s"].mean())
            f["load"] = (load0, os.getloadavg()[0])
            ok = int((res.table["status"] == "ok").sum())
            figures[label] = f
            cold = (f" (cold, with start-up {f['startup']:.2f} s and warm-up "
                    f"{f['warmup']:.2f} s: {f['wall'] + f['startup'] + f['warmup']:.2f} s)"
                    if workers else "")
            print(f"{label:10s}  {f['wall']:7.2f} s wall  {n / f['wall']:6.2f} runs/s  "
                  f"{ok}/{n} ok; CPU per run: {f['run_cpu']:.3f} s in the run's thread, "
                  f"{f['cpu'] / n:.3f} s of all processes; load average "
                  f"{f['load'][0]:.1f} -> {f['load'][1]:.1f}{cold}")
        close_local_cluster()
        if not args.no_ceiling:
            load0 = os.getloadavg()[0]
            wall, cpu, rows = _pool_campaign(camp, root / "procs2", 2, root)
            f = figures["procs x2"] = {
                "wall": wall, "cpu": cpu, "load": (load0, os.getloadavg()[0]),
                "run_cpu": sum(r["cpu_time_s"] for r in rows) / len(rows)}
            ok = sum(r["status"] == "ok" for r in rows)
            on_dask = res.table.set_index("run_id")
            same = all(r[m] == on_dask.loc[r["run_id"], m] for r in rows
                       for m in ("x1_final", "x2_final"))
            print(f"{'procs x2':10s}  {f['wall']:7.2f} s wall  {n / f['wall']:6.2f} runs/s  "
                  f"{ok}/{n} ok; CPU per run: {f['run_cpu']:.3f} s in the run's thread, "
                  f"{f['cpu'] / n:.3f} s of all processes; load average "
                  f"{f['load'][0]:.1f} -> {f['load'][1]:.1f}; metrics "
                  f"{'identical to' if same else 'DIFFERENT from'} dask x2")
    finally:
        close_local_cluster()
        shutil.rmtree(root, ignore_errors=True)
    seq, d1, d2 = figures["sequential"], figures["dask x1"], figures["dask x2"]
    print(f"\nlocal cluster start-up: {d1['startup']:.2f} s (1 worker), {d2['startup']:.2f} s "
          f"(2 workers); first short run per worker (imports, first build): "
          f"{d1['warmup']:.2f} s, {d2['warmup']:.2f} s")
    print(f"Dask overhead per run, wall (1 worker vs sequential): "
          f"{1e3 * (d1['wall'] - seq['wall']) / n:.1f} ms")
    print(f"Dask overhead per run, CPU of all processes: "
          f"{1e3 * (d1['cpu'] - seq['cpu']) / n:.1f} ms (1 worker), "
          f"{1e3 * (d2['cpu'] - seq['cpu']) / n:.1f} ms (2 workers); in the run's own thread: "
          f"{1e3 * (d1['run_cpu'] - seq['run_cpu']):.1f} ms, "
          f"{1e3 * (d2['run_cpu'] - seq['run_cpu']):.1f} ms")
    speed = seq["wall"] / d2["wall"]
    cold = seq["wall"] / (d2["wall"] + d2["startup"] + d2["warmup"])
    bound = seq["cpu"] / (d2["cpu"] / 2)
    print(f"speed-up on 2 workers over sequential: {speed:.2f}x steady, {cold:.2f}x cold "
          f"(target >= 1.8x: {'holds' if speed >= 1.8 else 'does not hold'} steady; "
          f"{os.cpu_count()} cores); from CPU time (two free cores): {bound:.2f}x")
    if "procs x2" in figures:
        p2 = figures["procs x2"]
        ceil = seq["wall"] / p2["wall"]
        print(f"this machine's ceiling for 2 runs at once, without Dask (2 plain processes): "
              f"{ceil:.2f}x (a run's thread: {p2['run_cpu']:.3f} s CPU there, "
              f"{seq['run_cpu']:.3f} s alone); Dask x2 reaches {speed / ceil:.0%} of it")
        print(f"at equal contention (2 runs at once), CPU of all processes per run: "
              f"{d2['cpu'] / n:.3f} s on Dask, {p2['cpu'] / n:.3f} s on plain processes "
              f"({d2['cpu'] / p2['cpu'] - 1:+.1%}); in the run's thread: {d2['run_cpu']:.3f} s "
              f"and {p2['run_cpu']:.3f} s ({d2['run_cpu'] / p2['run_cpu'] - 1:+.1%})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
