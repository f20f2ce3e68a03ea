"""Running a campaign: one Dask task per run, one results folder per run, one metrics table.

A campaign folder holds::

    campaign.yaml        the campaign file as run
    plan.json            every run: ID, grid index, sample, sampled values, overrides
    runs/<id>/           each run's results folder (signals, summary.json, ...) and
      run.json           its row of the metrics table (written last, atomically)
    metrics.parquet      one row per run: run_id, grid_index, sample, the sampled values,
                         the metrics, status, error, wall_time_s, cpu_time_s (the CPU time
                         of the thread that made the run: a figure the machine's load
                         hardly changes), folder

Execution: ``client=`` (a ``dask.distributed.Client``) or ``scheduler=`` (an address such as
``tcp://10.0.0.5:8786``) runs the tasks on that cluster; by default a ``LocalCluster`` with
one single-threaded worker process per core of this machine; ``workers=0`` runs them one
after another in this process (no Dask). On a remote cluster the workers need this package
installed and the campaign folder on a file system they share with the client (each run
writes its own folder there); the metrics table is always written by the client.

The local cluster is started at the first campaign that needs it and kept for the next
campaigns of this process (closed at exit, or by :func:`close_local_cluster`; another
number of workers replaces it): a worker process pays its imports (numpy, pandas, pyarrow,
and dartpy, CasADi or OpenCV for the scenarios that use them) and the loading of compiled
laws and FMUs once, not once per campaign. Its workers and scheduler are set up for
throughput on a machine with no core to spare: one thread per worker (with the
OpenMP/OpenBLAS/MKL thread counts at 1, Dask's default for worker processes), no
statistical profiler in the workers, and the event-loop health checks and system and
memory monitors at longer intervals (see :data:`LOCAL_CLUSTER_CONFIG`). These settings are
applied to the local cluster only: a cluster given by ``client=`` or ``scheduler=`` keeps its
own configuration (to get the same there, put the keys of :data:`LOCAL_CLUSTER_CONFIG` in
that cluster's Dask configuration).

A run whose ``run.json`` exists, says ``ok`` or ``failed`` and has the same overrides
(digest) is finished: running the campaign again runs only the others (resume). A failing
run is a row with its error; the others go on. Ctrl-C cancels what is running, keeps every
finished run and writes the table of those.
"""

from __future__ import annotations

import atexit
import json
import os
import re
import shutil
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from .plan import RunPlan, plan
from .spec import Campaign, CampaignError, check_against_scenario, load_campaign

FINISHED = ("ok", "failed")


def safe_folder_name(name: str) -> str:
    """A campaign name as one folder name: no separators, no '..', nothing hidden."""
    s = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "campaign"
    return s[:100]


def _write_json_atomic(path: Path, data: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=str, allow_nan=False))
    os.replace(tmp, path)


def _finite_or_none(x):
    if isinstance(x, float) and x != x or x in (float("inf"), float("-inf")):
        return None
    return x


def run_one(scenario_ref: str, run_dir: str, run: RunPlan, metrics: list[str] | None) -> dict:
    """Run one member of a campaign (a Dask task: module level, picklable arguments).

    Never raises for a failing run: the row says ``failed`` and holds the error."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    from ..api import run as run_scenario
    from ..cosim.master import RunError
    from ..scenario import ScenarioError

    folder = Path(run_dir)
    if folder.exists():  # an unfinished earlier attempt: start clean
        shutil.rmtree(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    row: dict[str, Any] = {"run_id": run.run_id, "grid_index": run.grid_index,
                           "sample": run.sample, **run.values}
    t0 = time.perf_counter()
    c0 = time.thread_time()
    status, error, found = "ok", None, {}
    try:
        result = run_scenario(scenario_ref, out=folder, set=list(run.overrides))
        found = (result.summary or {}).get("metrics") or {}
        if (result.summary or {}).get("metrics_error"):
            status, error = "failed", result.summary["metrics_error"]
    except (ScenarioError, RunError) as e:
        status, error = "failed", f"{type(e).__name__}: {e}"
    except Exception as e:  # a slave's own bug: recorded, the campaign goes on
        status, error = "failed", f"{type(e).__name__}: {e}"
    names = metrics if metrics is not None else sorted(found)
    for m in names:
        row[m] = _finite_or_none(found.get(m))
    row.update(status=status, error=error, wall_time_s=time.perf_counter() - t0,
               cpu_time_s=time.thread_time() - c0, folder=str(folder), digest=run.digest())
    folder.mkdir(parents=True, exist_ok=True)
    _write_json_atomic(folder / "run.json", row)
    return row


@dataclass
class CampaignResult:
    """What a campaign run returns: the table and where it lives."""

    folder: Path
    table: pd.DataFrame
    status: str  # ok | interrupted
    ran: int = 0  # runs executed now (the rest were finished before: resume)
    skipped: int = 0
    wall_time_s: float = 0.0
    info: dict = field(default_factory=dict)

    @property
    def failed(self) -> pd.DataFrame:
        return self.table[self.table["status"] != "ok"]


def _finished_row(run_dir: Path, run: RunPlan) -> dict | None:
    try:
        row = json.loads((run_dir / "run.json").read_text())
    except (OSError, ValueError):
        return None
    if row.get("status") in FINISHED and row.get("digest") == run.digest():
        return row
    return None


def write_table(folder: Path, rows: list[dict]) -> pd.DataFrame:
    df = pd.DataFrame(rows)
    if len(df):
        df = df.sort_values(["grid_index", "sample"]).reset_index(drop=True)
    tmp = folder / "metrics.parquet.tmp"
    df.to_parquet(tmp, index=False)
    os.replace(tmp, folder / "metrics.parquet")
    return df


def read_table(folder: str | os.PathLike) -> pd.DataFrame:
    """The metrics table of a campaign folder (one row per run)."""
    path = Path(folder) / "metrics.parquet"
    if not path.is_file():
        raise CampaignError(f"{folder}: no metrics.parquet (not a campaign folder, or "
                            "no run has finished yet)")
    return pd.read_parquet(path)


class _Progress:
    def __init__(self, total: int, enabled: bool | Callable):
        self.cb = enabled if callable(enabled) else None
        self.bar = None
        if enabled is True:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="run", dynamic_ncols=True)
        self.done = self.failed = 0
        self.total = total

    def update(self, row: dict, running: int) -> None:
        self.done += 1
        self.failed += row["status"] != "ok"
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(f"failed {self.failed}, running {running}")
        if self.cb is not None:
            self.cb(self.done, self.failed, running, self.total)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def campaign(
    campaign_file: str | os.PathLike | dict | Campaign,
    out: str | os.PathLike | None = None,
    client=None,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool | Callable = False,
) -> CampaignResult:
    """Run (or resume) a campaign; see the module docstring.

    ``out``: campaign folder (default ``results/campaigns/<name>``). ``client``: an existing
    ``dask.distributed.Client``; ``scheduler``: the address of a running Dask scheduler;
    ``workers``: size of the local cluster (default: the machine's cores; 0 = no Dask; the
    cluster stays up for the next campaigns of this process, :func:`close_local_cluster`).
    ``progress``: True for a bar, or a callable ``(done, failed, running, total)``.
    """
    camp = campaign_file if isinstance(campaign_file, Campaign) else load_campaign(campaign_file)
    check_against_scenario(camp)
    folder = Path(out) if out is not None else (
        Path("results") / "campaigns" / safe_folder_name(camp.name))
    try:
        (folder / "runs").mkdir(parents=True, exist_ok=True)
        (folder / "campaign.yaml").write_text(camp.text)
    except OSError as e:
        raise CampaignError(f"{folder}: cannot write the campaign folder: "
                            f"{e.strerror or e}") from None
    runs = plan(camp)
    _write_json_atomic(folder / "plan.json", [
        {"run_id": r.run_id, "grid_index": r.grid_index, "sample": r.sample,
         "values": r.values, "overrides": list(r.overrides)} for r in runs])
    rows: dict[str, dict] = {}
    todo: list[RunPlan] = []
    for r in runs:
        row = _finished_row(folder / "runs" / r.run_id, r)
        if row is not None:
            rows[r.run_id] = row
        else:
            todo.append(r)
    skipped = len(rows)
    scen_ref = camp.scenario_ref()
    metrics = camp.spec.metrics
    bar = _Progress(len(todo), progress)
    status = "ok"
    t0 = time.perf_counter()
    try:
        if todo and workers == 0 and client is None and scheduler is None:
            for r in todo:
                row = run_one(scen_ref, str(folder / "runs" / r.run_id), r, metrics)
                rows[r.run_id] = row
                bar.update(row, 0)
        elif todo:
            _run_on_dask(todo, scen_ref, folder, metrics, rows, bar, client, scheduler, workers)
    except KeyboardInterrupt:
        status = "interrupted"
    finally:
        bar.close()
        table = write_table(folder, [rows[r.run_id] for r in runs if r.run_id in rows])
    return CampaignResult(folder, table, status, ran=len(rows) - skipped, skipped=skipped,
                          wall_time_s=time.perf_counter() - t0)


#: Dask settings of the local cluster (read when it starts). No statistical profiler in the
#: workers: it samples the running task's stack every 10 ms under the GIL, and a run is
#: Python-heavy (coupled-oscillator benchmark: 4.7 s per run in a worker against 2.8 s in
#: this process with it on, 3.23 s against 3.20 s with it off). Dask's event-loop health
#: check (every 20 ms), system monitor (0.5 s) and memory monitor (0.1 s) wake the
#: scheduler, the nannies and every worker: an idle 2-worker cluster used 8 % of a core
#: with the defaults, 1.5 % with these intervals. Kept as Dask has them, measured without
#: effect on a run's CPU in its thread (paired against the same run in this process, 16-20
#: pairs each, ratios 0.95-1.04 for all): the nanny's environment for workers
#: (MALLOC_TRIM_THRESHOLD_=65536 costs 770 more page faults per run, 4 ms of system time
#: either way), the spawn start method (forkserver the same), the nanny (a worker without
#: one the same). With the profiler on, the run's thread costs the same too and the worker
#: process 6 % more: the profiler's own thread, CPU that two busy cores take from the runs.
LOCAL_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}

_local: dict[str, Any] = {}  # the local cluster of this process: n, cluster, client


def new_local_cluster(n: int):
    """A new ``(cluster, client)``: ``n`` single-threaded worker processes on this machine with
    :data:`LOCAL_CLUSTER_CONFIG`, as the local cluster is made (the caller closes both)."""
    import dask
    from dask.distributed import Client, LocalCluster

    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)
        return cluster, Client(cluster)


def local_client(n: int):
    """A client of this process's local cluster of ``n`` single-threaded worker processes:
    the running one when it has ``n`` workers, else a new one (the old one closed)."""
    if _local.get("n") == n and _local["client"].status == "running":
        return _local["client"]
    close_local_cluster()
    cluster, client = new_local_cluster(n)
    _local.update(n=n, cluster=cluster, client=client)
    return client


def close_local_cluster() -> None:
    """Close this process's local cluster, if one is running (also done at exit)."""
    client, cluster = _local.pop("client", None), _local.pop("cluster", None)
    _local.clear()
    for x in (client, cluster):
        if x is not None:
            try:
                x.close()
            except Exception:  # already gone (its event loop stopped at interpreter exit)
                pass


atexit.register(close_local_cluster)


def _run_on_dask(todo, scen_ref, folder, metrics, rows, bar, client, scheduler, workers):
    from dask.distributed import Client, as_completed

    own = client is None and bool(scheduler)
    if client is None:
        if scheduler:
            try:
                client = Client(scheduler, timeout="20s")
            except OSError as e:
                raise CampaignError(f"--scheduler {scheduler}: cannot reach a Dask scheduler "
                                    f"there ({e})") from None
        else:
            client = local_client(workers or os.cpu_count() or 1)
    local = client is _local.get("client")
    aborted = False
    futures = {}
    token = uuid.uuid4().hex[:8]  # keys unique to this call: a reused cluster may still
    # hold the (cancelled) tasks of an earlier call for the same runs
    try:
        for r in todo:
            fut = client.submit(run_one, scen_ref, str(folder / "runs" / r.run_id), r, metrics,
                                key=f"onorbit-run-{folder.name}-{r.run_id}-{token}",
                                pure=False)
            futures[fut] = r
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        remaining = len(futures)
        for fut in as_completed(futures):
            r = futures[fut]
            remaining -= 1
            running = min(n_workers, remaining)
            try:
                row = fut.result()
            except Exception as e:  # the worker died (segfault, memory): the run failed
                row = {"run_id": r.run_id, "grid_index": r.grid_index, "sample": r.sample,
                       **r.values, "status": "failed",
                       "error": f"worker lost: {type(e).__name__}: {e}", "wall_time_s": None,
                       "cpu_time_s": None,
                       "folder": str(folder / "runs" / r.run_id), "digest": r.digest()}
            rows[r.run_id] = row
            bar.update(row, running)
    except BaseException:
        aborted = True
        raise
    finally:
        for fut in futures:
            if not fut.done():
                fut.cancel()
        if own:
            client.close()
        if aborted and local:  # Ctrl-C: stop the runs in progress too (a cancelled task
            close_local_cluster()  # that has started runs on in its worker)
