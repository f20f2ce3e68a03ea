"""The Python entry point: ``onorbit_cosim.run(scenario, **overrides) -> Result``."""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any

from .cosim.master import Master, MasterError, MasterOptions, RunError, as_fraction
from .cosim.results import Recorder, Result, compute_metrics, package_versions
from .cosim.slave import SlaveError
from .scenario import Built, Scenario, ScenarioError, build, load_scenario


def master_options(scen: Scenario) -> MasterOptions:
    m = scen.spec.master
    steps = {n: s.step for n, s in scen.spec.slaves.items() if s.step is not None}
    return MasterOptions(
        algorithm=m.algorithm, step=m.step, start_time=m.start_time, stop_time=m.stop_time,
        base_step=m.base_step, slave_steps=steps, extrapolation=m.extrapolation,
        algebraic_loops=m.algebraic_loops, loop_tolerance=m.loop_tolerance,
        loop_max_iterations=m.loop_max_iterations, order=list(scen.spec.slaves),
        rollback=m.rollback, adaptive=m.adaptive.enabled, rtol=m.adaptive.rtol,
        atol=m.adaptive.atol, min_step=m.adaptive.min_step, max_step=m.adaptive.max_step,
        tolerance=m.tolerance,
    )


def prepare(scenario, overrides: Sequence[str] = ()) -> tuple[Built, Master]:
    """Load, build and wire a scenario; every user mistake is a ScenarioError."""
    scen = scenario if isinstance(scenario, Scenario) else load_scenario(scenario, overrides)
    built = build(scen)
    start = {n: s.start for n, s in scen.spec.slaves.items() if s.start}
    try:
        master = Master(built.slaves, built.connections, master_options(scen), start)
    except MasterError as e:
        raise ScenarioError(f"{scen.where('master')}: {e}") from None
    return built, master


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
    **overrides: Any,
) -> Result:
    """Run a scenario and return its :class:`Result`.

    ``scenario``: a bundled scenario name, a YAML path, a dict, or a loaded Scenario.
    ``out``: results folder (default: a new temporary folder). ``until``: stop earlier.
    ``set``: overrides as on the CLI (``"robot.integrator=dart"``); keyword overrides use
    ``__`` for the dot (``robot__integrator="dart"``, ``master__stop_time=5``).
    Raises ScenarioError (bad input) or RunError (failure during the run; the records so
    far are in ``out``).
    """
    ov = list(set) + _kw_overrides(overrides)
    built, master = prepare(scenario, ov)
    out_dir = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="onorbit-"))
    return execute(built, master, out_dir, until=until, progress=progress)


def execute(built: Built, master: Master, out_dir: Path, until=None, progress=False) -> Result:
    scen = built.scenario
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "scenario.yaml").write_text(scen.text)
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
    recorder = Recorder(out_dir, built.slaves, built.record, interval, meta)
    summary: dict[str, Any] = {
        "scenario": scen.name, "scenario_file": str(scen.path) if scen.path else None,
        "overrides": scen.overrides, "results": str(out_dir),
        "epoch": epoch,
        "start_time": float(master.t0), "stop_time": master.time(master.n_stop),
        "base_step": float(master.tick), "algorithm": master.options.algorithm,
        "steps_per_slave": {n: float(Fraction(p) * master.tick) for n, p in master.period.items()},
        "versions": package_versions(),
    }
    wall0 = time.perf_counter()
    error: Exception | None = None
    bar = _progress_bar(progress, master)
    try:
        try:
            master.initialize()
        except (SlaveError, MasterError) as e:
            raise ScenarioError(f"{scen.path or '<scenario>'}: {e}") from None
        recorder.open()
        master.run(recorder, progress=bar, until=until)
    except (RunError, ScenarioError, KeyboardInterrupt) as e:
        error = e
    finally:
        recorder.close()
        master.terminate()
        if bar is not None and hasattr(bar, "close"):
            bar.close()
    st = master.stats
    summary.update({
        "status": "ok" if error is None else "failed",
        "error": None if error is None else str(error),
        "failed_at": getattr(error, "time", None),
        "simulated_time": st.simulated_time,
        "wall_time": time.perf_counter() - wall0,
        "run_wall_time": st.wall_time,
        "real_time_factor": st.real_time_factor if st.wall_time > 0 else None,
        "steps": st.steps, "rejected_steps": st.rejected,
        "loop_iterations": st.loop_iterations,
        "recorded_rows": {n: g.rows for n, g in recorder.groups.items()},
    })
    result = Result.open(out_dir)
    if error is None and scen.spec.metrics:
        try:
            summary["metrics"] = compute_metrics(result, scen.spec.metrics)
        except KeyError as e:
            summary["metrics_error"] = str(e)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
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
