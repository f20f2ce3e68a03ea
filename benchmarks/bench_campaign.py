"""Campaign throughput: the same N-run campaign in this process, on 1 and on 2 Dask workers.

The campaign is the coupled-oscillators scenario (two linear slaves, 10 substeps each),
``--stop`` simulated seconds per run (default 20 s: about 2.8 s of CPU per run on a quiet
machine), with its initial state dispersed, N = ``--runs`` (default 40). Four executions of
the same runs (the same ``run_one`` per run), each into fresh folders. The runs are split into
``--rounds`` rounds (default 4, each a campaign of its own seed) and every execution makes
each round, in turn (the order rotates from round to round): a load that comes and goes on a
shared machine, or a host that runs the vCPUs slower for a while, then meets every execution
alike instead of the one that happened to run at that time.

    sequential  workers=0: the runs one after another in this process (no Dask)
    dask x1     this process's local cluster of 1 single-threaded worker process
    dask x2     the same with 2 workers (target: >= 1.8x the sequential throughput, issue
                "Campaigns")
    procs x2    no Dask: the same runs on 2 plain worker processes of the standard library
                (``concurrent.futures.ProcessPoolExecutor``, spawned like Dask's): what two
                runs at once give on this machine without Dask, its ceiling, against which
                the Dask figure is set (``--no-ceiling`` skips it)

Steady state: before the first round every process is warm (this process made one short
run; each worker made one short run: imports, the scenario's first build), as a cluster that
is already up is (``--scheduler``, or the local cluster, which a process keeps for its next
campaigns). The two clusters (made as the local cluster is, ``new_local_cluster``) and the
pool stay up for all rounds; the clusters' start-up and the workers' warm-up are timed apart,
and the cold figure (start-up + warm-up + campaign) is printed too. The CPU of all processes
during an execution includes the idle processes of the others (about 1 % of a core per
cluster).

CPU figures: the CPU time of each run's own thread (the table's ``cpu_time_s``) in the
workers against this process, and the CPU time of every process (this one with the
scheduler, the workers) during each execution: their difference per run is the Dask overhead
in CPU seconds, and ``N * cpu(sequential) / (cpu(dask x2) / 2)`` the speed-up if the cores
were free. They move with the load too, less than wall times: a run's thread needs more CPU
when it shares its core with other processes (2 s runs: 0.268 s with a core to itself, 0.325
s with 60-80 % of one, 0.338 s with 40-60 %), and on this virtual machine also when both
vCPUs are busy at once: in a quiet minute (wall time = CPU time, no steal time), a 5 s run
cost 0.64 s alone and 1.07 s (median; least 0.66 s) beside a second one, and a pure-Python
loop 0.46-0.77 s alone; in other sittings the second run cost 3 % (0.649 s against 0.631 s)
and a busy other vCPU nothing (0.259 s against 0.260 s). That is the machine, not Dask: the
plain processes of ``procs x2`` meet the same contention as the Dask workers, and the CPU
per run there against ``dask x2`` is Dask's own cost. Wall-time figures need two free cores:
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
from onorbit_cosim.campaign.run import close_local_cluster, new_local_cluster, run_one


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


def _warm_pool(n: int, root: Path) -> ProcessPoolExecutor:
    """``n`` plain worker processes, started and warm: a task runs only after its process's
    initializer, so ``n`` distinct process IDs mean ``n`` warm processes."""
    ex = ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_warm_process, initargs=(str(root),))
    pids: set[int] = set()
    while len(pids) < n:
        pids |= {f.result() for f in [ex.submit(_pid_after, 0.2) for _ in range(n)]}
    return ex


def _on_pool(ex: ProcessPoolExecutor, camp: dict, out: Path) -> list[dict]:
    c = load_campaign(camp)
    futs = [ex.submit(run_one, c.scenario_ref(), str(out / r.run_id), r, c.spec.metrics)
            for r in plan(c)]
    return [f.result() for f in futs]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--stop", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--rounds", type=int, default=4,
                    help="the runs are split into this many rounds, each made by every "
                         "execution in turn (a load that changes meets every execution)")
    ap.add_argument("--no-ceiling", action="store_true",
                    help="skip the execution on 2 plain processes (no Dask)")
    args = ap.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")
    n = args.runs
    rounds = max(1, min(args.rounds, n))
    sizes = [n // rounds + (i < n % rounds) for i in range(rounds)]
    labels = ["sequential", "dask x1", "dask x2"] + ([] if args.no_ceiling else ["procs x2"])
    root = Path(tempfile.mkdtemp(prefix="bench-campaign-"))
    fig = {k: {"wall": [], "cpu": 0.0, "run_cpu": [], "ok": 0, "load": []} for k in labels}
    metrics: dict[str, dict] = {k: {} for k in labels}
    clients, closers, pool = {}, [], None
    load_start = os.getloadavg()[0]
    try:
        _warm(root)
        for label, workers in (("dask x1", 1), ("dask x2", 2)):
            t0 = time.perf_counter()
            cluster, client = new_local_cluster(workers)
            closers += [client, cluster]
            fig[label]["startup"] = time.perf_counter() - t0
            fig[label]["warmup"] = _warm(root, client)
            clients[label] = client
        if "procs x2" in labels:
            pool = _warm_pool(2, root)
        for r, size in enumerate(sizes):
            camp = dict(_campaign(size, args.stop), name=f"bench-{r}", seed=1 + r)
            for label in labels[r % len(labels):] + labels[:r % len(labels)]:
                out = root / f"{label.replace(' ', '')}-{r}"
                f = fig[label]
                f["load"].append(os.getloadavg()[0])
                c0, t0 = _tree_cpu(), time.perf_counter()
                if label == "procs x2":
                    rows = _on_pool(pool, camp, out)
                else:
                    rows = onorbit_cosim.campaign(
                        camp, out=out, workers=0 if label == "sequential" else None,
                        client=clients.get(label)).table.to_dict("records")
                f["wall"].append(time.perf_counter() - t0)
                f["cpu"] += _tree_cpu() - c0
                f["run_cpu"] += [row["cpu_time_s"] for row in rows]
                f["ok"] += sum(row["status"] == "ok" for row in rows)
                metrics[label].update({row["run_id"] + f"/{r}": (row["x1_final"], row["x2_final"])
                                       for row in rows})
    finally:
        if pool is not None:
            pool.shutdown()
        for x in reversed(closers):  # the last cluster made first: each restores the log
            x.close()  # level it found when it started
        close_local_cluster()
        shutil.rmtree(root, ignore_errors=True)
    same = all(metrics[k] == metrics["sequential"] for k in labels)
    for label in labels:
        f = fig[label]
        f["run_cpu"] = sum(f["run_cpu"]) / len(f["run_cpu"])
        wall = sum(f["wall"])
        cold = (f" (start-up {f['startup']:.2f} s, warm-up {f['warmup']:.2f} s)"
                if "startup" in f else "")
        print(f"{label:10s}  {wall:7.2f} s wall  {n / wall:6.2f} runs/s  {f['ok']}/{n} ok; "
              f"CPU per run: {f['run_cpu']:.3f} s in the run's thread, {f['cpu'] / n:.3f} s of "
              f"all processes; load average {min(f['load']):.1f}-{max(f['load']):.1f}{cold}")
    seq, d1, d2 = fig["sequential"], fig["dask x1"], fig["dask x2"]
    sw, w1, w2 = sum(seq["wall"]), sum(d1["wall"]), sum(d2["wall"])
    print(f"\n{n} runs of {args.stop:g} s in {rounds} rounds (each execution makes every round, "
          f"in turn); load average {load_start:.1f} at the start, {os.getloadavg()[0]:.1f} at "
          f"the end; metrics {'identical' if same else 'DIFFERENT'} in every execution")
    print(f"Dask overhead per run, wall (1 worker vs sequential): {1e3 * (w1 - sw) / n:.1f} ms")
    print(f"Dask overhead per run, CPU of all processes: "
          f"{1e3 * (d1['cpu'] - seq['cpu']) / n:.1f} ms (1 worker), "
          f"{1e3 * (d2['cpu'] - seq['cpu']) / n:.1f} ms (2 workers); in the run's own thread: "
          f"{1e3 * (d1['run_cpu'] - seq['run_cpu']):.1f} ms, "
          f"{1e3 * (d2['run_cpu'] - seq['run_cpu']):.1f} ms")
    speed = sw / w2
    cold = sw / (w2 + d2["startup"] + d2["warmup"])
    bound = seq["cpu"] / (d2["cpu"] / 2)
    per_round = [a / b for a, b in zip(seq["wall"], d2["wall"], strict=True)]
    print(f"speed-up on 2 workers over sequential: {speed:.2f}x steady (rounds "
          f"{min(per_round):.2f}-{max(per_round):.2f}x), {cold:.2f}x cold (target >= 1.8x: "
          f"{'holds' if speed >= 1.8 else 'does not hold'} steady; {os.cpu_count()} cores); "
          f"from CPU time: {bound:.2f}x")
    if "procs x2" in fig:
        p2 = fig["procs x2"]
        ceil = sw / sum(p2["wall"])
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
