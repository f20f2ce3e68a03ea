"""The Python entry point: ``onorbit_cosim.run(scenario, **overrides) -> Result``."""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any

from .cosim.fmu import FmuCallError
from .cosim.master import (
    Master,
    MasterError,
    RunError,
    RunInterrupted,
    as_fraction,
)
from .cosim.results import (
    FLUSH_SECONDS,
    RESULT_ENTRIES,
    Recorder,
    Result,
    ResultsError,
    compute_metrics,
    os_error_text,
    package_versions,
    write_json_atomic,
)
from .cosim.slave import SlaveError
from .scenario import Built, Scenario, ScenarioError, prepare


def _kw_overrides(kw: Mapping[str, Any]) -> list[str]:
    """``robot__integrator="dart"`` -> ``robot.integrator=dart``."""
    out = []
    for k, v in kw.items():
        key = k.replace("__", ".")
        out.append(f"{key}={json.dumps(v) if not isinstance(v, str) else v}")
    return out


def run(
    scenario: str | os.PathLike | Mapping | Scenario,
    out: str | os.PathLike | None = None,
    until: float | None = None,
    set: Sequence[str] = (),  # noqa: A002 - mirrors the CLI's --set
    progress: bool | Callable = False,
    overwrite: bool = False,
    **overrides: Any,
) -> Result:
    """Run a scenario and return its :class:`Result`.

    ``scenario``: a bundled scenario name, a YAML path, a dict, or a loaded Scenario.
    ``out``: results folder (default: a new temporary folder); a folder that already holds
    a result is refused unless ``overwrite=True``, which removes the old result first
    (signals, figures, summary). ``until``: stop earlier. ``set``: overrides as on the CLI
    (``"robot.integrator=dart"``); keyword overrides use ``__`` for the dot
    (``robot__integrator="dart"``, ``master__stop_time=5``).
    Raises ScenarioError (bad input), ResultsError (the folder cannot be written, holds a
    result, or another run is writing it) or RunError (failure during the run, or
    RunInterrupted after SIGINT/SIGTERM; the records so far are in ``out``).
    """
    ov = list(set) + _kw_overrides(overrides)
    built, master = prepare(scenario, ov, until=until)
    out_dir = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="onorbit-"))
    return execute(built, master, out_dir, until=until, progress=progress,
                   overwrite=overwrite)


def _claim_folder(out_dir: Path, overwrite: bool) -> tuple[int, list[str]]:
    """Create ``out_dir``, take its run lock and clear an old result (``overwrite``).
    Returns the lock's file descriptor and the entries that were there before."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise ResultsError(f"{out_dir}: cannot write results: it exists and is not a folder",
                           out_dir) from None
    except OSError as e:
        raise ResultsError(f"cannot write results: {os_error_text(e)}", out_dir) from None
    if not out_dir.is_dir():
        raise ResultsError(f"{out_dir}: cannot write results: it is not a folder", out_dir)
    lock = out_dir / ".lock"
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
        raise ResultsError(f"cannot write results: {os_error_text(e, lock)}", out_dir) from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise ResultsError(f"{out_dir}: another run is writing into this folder (it holds "
                           f"the lock {lock}); choose another --out", out_dir) from None
    before = [e for e in RESULT_ENTRIES if (out_dir / e).exists() or (out_dir / e).is_symlink()]
    if before and not overwrite:
        os.close(fd)
        raise ResultsError(
            f"{out_dir}: already holds a result ({', '.join(before)}); pass --overwrite "
            "(API: overwrite=True) to replace it, or choose another --out", out_dir)
    try:
        _remove_entries(out_dir)
    except OSError as e:
        os.close(fd)
        raise ResultsError(f"cannot replace the old result: {os_error_text(e)}",
                           out_dir) from None
    return fd, before


def _remove_entries(out_dir: Path) -> None:
    for e in RESULT_ENTRIES:
        p = out_dir / e
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            p.unlink()


class _StopOnSignal:
    """SIGINT and SIGTERM during a run (main thread only): the first one asks the master to
    stop at the next communication point (status ``interrupted``); a second one interrupts
    the step in progress (KeyboardInterrupt). While the results are being finished, signals
    are noted and otherwise ignored, so that summary.json is always written."""

    def __init__(self, master: Master):
        self.master = master
        self.finishing = False
        self.received: list[str] = []
        self.old: dict[int, Any] = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.old[sig] = signal.signal(sig, self._handler)
        return self

    def _handler(self, signum, frame):
        name = signal.Signals(signum).name
        self.received.append(name)
        if self.finishing:
            return
        if self.master.stop_reason is None:
            self.master.request_stop(f"interrupted by {name}")
            return
        raise KeyboardInterrupt

    def __exit__(self, *exc):
        for sig, old in self.old.items():
            signal.signal(sig, old)
        return False


def execute(built: Built, master: Master, out_dir: Path, until=None, progress=False,
            overwrite: bool = False) -> Result:
    """Run a prepared scenario into ``out_dir`` (see :func:`run`)."""
    out_dir = Path(out_dir)
    lock_fd, _ = _claim_folder(out_dir, overwrite)
    try:
        return _execute(built, master, out_dir, until, progress)
    finally:
        os.close(lock_fd)


def _execute(built: Built, master: Master, out_dir: Path, until, progress) -> Result:
    scen = built.scenario
    interval = None
    if scen.spec.record.interval is not None:
        q = as_fraction(scen.spec.record.interval) / master.tick
        interval = max(1, math.floor(q)) if q.denominator != 1 else int(q)
    meta = {"scenario": scen.text, "scenario_name": scen.name,
            "overrides": json.dumps(scen.overrides), "versions": json.dumps(package_versions())}
    epoch = None
    if scen.spec.master.epoch is not None:
        from .orbit.epoch import Epoch

        epoch = Epoch.from_utc(scen.spec.master.epoch).metadata()
        meta["epoch"] = json.dumps(epoch)
    summary: dict[str, Any] = {
        "status": "running", "error": None,
        "scenario": scen.name, "scenario_file": str(scen.path) if scen.path else None,
        "overrides": scen.overrides, "results": str(out_dir),
        "epoch": epoch,
        "start_time": float(master.t0), "stop_time": master.time(master.n_stop),
        "base_step": float(master.tick), "algorithm": master.options.algorithm,
        "steps_per_slave": {n: float(Fraction(p) * master.tick) for n, p in master.period.items()},
        "versions": package_versions(),
        "pid": os.getpid(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "flush_seconds": FLUSH_SECONDS,
    }
    try:
        write_json_atomic(out_dir / "summary.json", summary)
        (out_dir / "scenario.yaml").write_text(scen.text)
        recorder = Recorder(out_dir, built.slaves, built.record, interval, meta)
        master.record_ticks = interval
    except OSError as e:
        with contextlib.suppress(OSError):
            _remove_entries(out_dir)
        raise ResultsError(f"cannot write results: {os_error_text(e)}", out_dir) from None
    except ResultsError:
        with contextlib.suppress(OSError):
            _remove_entries(out_dir)
        raise
    wall0 = time.perf_counter()
    cpu0 = time.process_time()  # this process's CPU (all threads): cost on a shared machine
    error: Exception | None = None
    status = "ok"
    in_step = False  # interrupted inside a step: the outputs may be half updated
    bar = _progress_bar(progress, master)
    with _StopOnSignal(master) as sig:
        try:
            try:
                master.initialize()
            except FmuCallError as e:  # the FMU failed: a run failure, not bad input
                raise RunError(f"initialisation failed: {e}",
                               time=float(master.t0)) from None
            except (SlaveError, MasterError) as e:
                raise ScenarioError(f"{scen.path or '<scenario>'}: {e}") from None
            recorder.open()
            master.run(recorder, progress=bar, until=until)
        except RunInterrupted as e:
            error, status = e, "interrupted"
        except KeyboardInterrupt:  # a second signal, or Ctrl-C outside a handler
            t = float(master.t0) + master.stats.simulated_time
            what = sig.received[-1] if sig.received else "SIGINT"
            error = RunInterrupted(f"interrupted by {what} at t = {t:g} s (in a step)", time=t)
            status, in_step = "interrupted", True
        except (RunError, ResultsError) as e:
            error, status = e, "failed"
        except ScenarioError as e:  # bad input found at initialisation: leave no result
            sig.finishing = True
            recorder.groups.clear()
            master.terminate()
            with contextlib.suppress(OSError):
                _remove_entries(out_dir)
            raise e from None
        finally:
            sig.finishing = True
            if bar is not None and hasattr(bar, "close"):
                bar.close()
        t_reached = float(master.t0) + master.stats.simulated_time
        if isinstance(error, ResultsError):
            error = RunError(f"{error} (at t = {t_reached:g} s)", time=t_reached)
        try:
            recorder.close(final=not in_step)
        except ResultsError as e:
            if error is None:
                error, status = RunError(f"{e} (at the end, t = {t_reached:g} s)",
                                         time=t_reached), "failed"
        master.terminate()
        st = master.stats
        summary.update({
            "status": status,
            "error": None if error is None else str(error),
            "failed_at": getattr(error, "time", None) if status == "failed" else None,
            "failed_slave": getattr(error, "slave", None) if status == "failed" else None,
            "time_reached": t_reached,
            "simulated_time": st.simulated_time,
            "wall_time": time.perf_counter() - wall0,
            "run_wall_time": st.wall_time,
            "cpu_time": time.process_time() - cpu0,
            "real_time_factor": st.real_time_factor if st.wall_time > 0 else None,
            "steps": st.steps, "rejected_steps": st.rejected,
            # a slave that asked to end the simulation (FMI terminateSimulation /
            # fmi2Terminated)
            "ended_by": (None if st.ended_by is None
                         else {"slave": st.ended_by, "time": st.ended_at}),
            "loop_iterations": st.loop_iterations,
            "recorded_rows": recorder.rows,
            "nonfinite": st.nonfinite,
            "signals_received": sig.received,
        })
        result = Result.open(out_dir)
        if error is None and scen.spec.metrics:
            try:
                summary["metrics"] = compute_metrics(result, scen.spec.metrics)
            except (KeyError, IndexError) as e:
                summary["metrics_error"] = str(e)
        try:
            write_json_atomic(out_dir / "summary.json", summary)
        except OSError as e:
            msg = f"summary.json could not be written: {os_error_text(e)}"
            if error is None:
                error = RunError(msg, time=t_reached)
            else:
                error = type(error)(f"{error}; {msg}", time=getattr(error, "time", None))
            summary["status"] = "failed" if status == "ok" else status
    result.summary = summary
    if error is not None:
        raise error
    return result


class _Bar:
    """tqdm bar over simulated time with the real-time factor."""

    def __init__(self, master: Master):
        from tqdm import tqdm

        self.t0 = float(master.t0)
        total = master.time(master.n_stop) - self.t0
        self.bar = tqdm(total=total, unit="s", unit_scale=False, dynamic_ncols=True,
                        bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s sim "
                        "[{elapsed}<{remaining}{postfix}]")
        self.last = 0.0

    def __call__(self, t, stats):
        self.bar.update((t - self.t0) - self.last)
        self.last = t - self.t0
        rtf = stats.real_time_factor
        self.bar.set_postfix_str(f"{rtf:.3g}x real time" if math.isfinite(rtf) else "")

    def close(self):
        self.bar.close()


def _progress_bar(progress, master):
    if progress is True:
        return _Bar(master)
    if callable(progress):
        return progress
    return None


def cost_text(summary: Mapping[str, Any]) -> str:
    """One line on what a run cost, from its ``summary.json``: simulated time, CPU time of
    the process (and per simulated second), the loop's real-time factor on wall time and
    the set-up time. CPU time is the figure to compare on a shared machine; wall time
    counts the other processes too."""
    sim = float(summary["simulated_time"])
    wall, loop = float(summary["wall_time"]), float(summary["run_wall_time"])
    parts = [f"{sim:.4g} s simulated"]
    cpu = summary.get("cpu_time")
    if cpu is not None and sim > 0:
        parts.append(f"{cpu:.3g} s CPU ({1e3 * cpu / sim:.0f} ms per simulated s)")
    if loop > 0:
        parts.append(f"{sim / loop:.2f}x real time (loop {loop:.3g} s wall)")
    parts.append(f"set-up and results {wall - loop:.2g} s")
    return ", ".join(parts)
