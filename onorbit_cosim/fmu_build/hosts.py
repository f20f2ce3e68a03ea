"""Run FMUs of ours in other FMI hosts: libcosim (``libcosimpy``) and fmpy's ``simulate_fmu``.

Used by the book section "Our FMUs in another host" and its tests, to compare those hosts
with this project's master on the same FMUs and wiring.

libcosim (Open Simulation Platform, C++, through the ``libcosimpy`` package) runs FMI 2.0
co-simulation FMUs with its fixed-step algorithm: every slave steps from the same
communication point, then the outputs are copied to the connected inputs. That is the
Jacobi scheme of our master with extrapolation 0, so the results should agree bit for bit.

Connections are given as ``"a.port[i] -> b.port[j]"`` on FMI 2.0 scalar names, and the
recorded variables as ``"slave.variable"``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["run_fmpy", "run_libcosim"]


def _split(ref: str) -> tuple[str, str]:
    slave, _, var = ref.strip().partition(".")
    if not var:
        raise ValueError(f"{ref!r}: expected 'slave.variable'")
    return slave, var


def run_libcosim(
    fmus: Mapping[str, str | Path],
    parameters: Mapping[str, Mapping[str, Any]],
    connections: Sequence[str],
    record: Sequence[str],
    step: float,
    stop_time: float,
) -> dict[str, np.ndarray]:
    """Run the FMUs (FMI 2.0) in libcosim; returns ``{"time": (N,), ref: (N,)}``.

    ``parameters``: per slave, variable name -> value (numbers or booleans; vectors as
    ``name`` -> list, set on ``name[1] ... name[n]``). Values are recorded at the
    communication points after each step, ``t = step, 2 step, ..., stop_time``.
    """
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    ns = round(step * 1e9)
    if abs(ns * 1e-9 - step) > 1e-15 * max(step, 1.0):
        raise ValueError(f"step {step!r} s is not a whole number of nanoseconds (libcosim)")
    n_steps = round(stop_time / step)
    ex = CosimExecution.from_step_size(step_size=ns)
    index, refs, types = {}, {}, {}
    for name, path in fmus.items():
        index[name] = ex.add_local_slave(CosimLocalSlave(fmu_path=str(path),
                                                         instance_name=name))
        variables = ex.slave_variables(index[name])
        refs[name] = {v.name.decode(): v.reference for v in variables}
        types[name] = {v.name.decode(): CosimVariableType(v.type) for v in variables}
    for name, params in parameters.items():
        for key, value in params.items():
            values = list(np.ravel(value)) if np.ndim(value) else [value]
            names = [key] if not np.ndim(value) else [f"{key}[{k + 1}]"
                                                      for k in range(len(values))]
            for var, val in zip(names, values, strict=True):
                if var not in refs[name]:
                    raise KeyError(f"{name}: no variable {var!r} in {fmus[name]}")
                typ, vr = types[name][var], refs[name][var]
                if typ == CosimVariableType.REAL:
                    ex.real_initial_value(index[name], vr, float(val))
                elif typ == CosimVariableType.INTEGER:
                    ex.integer_initial_value(index[name], vr, int(val))
                elif typ == CosimVariableType.BOOLEAN:
                    ex.boolean_initial_value(index[name], vr, bool(val))
                else:
                    raise TypeError(f"{name}.{var}: type {typ} is not supported here")
    for c in connections:
        src, _, dst = c.partition("->")
        (a, va), (b, vb) = _split(src), _split(dst)
        ex.connect_real_variables(index[a], refs[a][va], index[b], refs[b][vb])
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    rec = [_split(r) for r in record]
    out = {r: np.empty(n_steps) for r in record}
    for k in range(n_steps):  # libcosim initialises the slaves in its first step
        ex.step(1)
        for r, (s, v) in zip(record, rec, strict=True):
            out[r][k] = observer.last_real_values(index[s], [refs[s][v]])[0]
    return {"time": np.arange(1, n_steps + 1) * step, **out}


def run_fmpy(
    path: str | Path,
    start_values: Mapping[str, Any],
    outputs: Sequence[str],
    step: float,
    stop_time: float,
    inputs: Mapping[str, np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    """One FMU through fmpy's own ``simulate_fmu`` (fixed step = output interval).

    ``start_values``: scalar name -> value (vectors as ``name`` -> list, expanded to
    ``name[1] ...``); ``inputs``: scalar name -> values at ``t = 0, step, ...`` (fmpy sets
    them at each communication point, held over the step). Returns ``{"time": ...,
    name: ...}`` at ``t = 0, step, ..., stop_time``.
    """
    import contextlib
    import io

    from fmpy import simulate_fmu

    starts: dict[str, Any] = {}
    for key, value in start_values.items():
        if np.ndim(value):
            starts.update({f"{key}[{k + 1}]": v for k, v in enumerate(np.ravel(value))})
        else:
            starts[key] = value
    signal = None
    if inputs:
        n = len(next(iter(inputs.values())))
        dtype = np.dtype([("time", float)] + [(k, float) for k in inputs])
        signal = np.zeros(n, dtype=dtype)
        signal["time"] = np.arange(n) * step
        for k, v in inputs.items():
            signal[k] = v
    with contextlib.redirect_stdout(io.StringIO()):  # "missing input" notes per scalar
        res = simulate_fmu(str(path), start_time=0.0, stop_time=stop_time, step_size=step,
                           output_interval=step, start_values=starts, input=signal,
                           output=list(outputs))
    return {"time": np.asarray(res["time"]), **{k: np.asarray(res[k]) for k in outputs}}
