"""FMI conformance of the importer (FmuSlave + Master) on the strict C test FMUs.

The C test FMUs (fmus/testfmus) enforce the standard's state machines (FMI 2.0 section
4.2.4, FMI 3.0 section 4.2): any call out of sequence returns fmiError with "illegal call
sequence" in the log, so every run here is also a check of the call sequence. Truth: fmpy's
``simulate_fmu`` run on the same FMU (an independent host; equal at every output point) or
the standard's text (a feedthrough's output is its input; the structural parameter sizes
the array).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml

import onorbit_cosim
from onorbit_cosim.cli import main as cli_main
from onorbit_cosim.cosim.fmu import FmuCallError, FmuSlave
from onorbit_cosim.cosim.slave import SlaveError

from .test_fmu import _fmu_build_module

ROOT = Path(__file__).resolve().parents[2]
VERSIONS = ("2.0", "3.0")
NEW = ("Feedthrough", "Terminator", "Structural", "EarlyReturn", "EarlyReturnEvents",
       "Dahlquist", "Gain", "MassSpring", "Rejecting")


@pytest.fixture(scope="module")
def fmus():
    """name, version -> path, built once (fmus/build.py; reused when up to date)."""
    build = _fmu_build_module()
    out = ROOT / "build" / "fmus"
    for name in NEW:
        build.build_all(out, only=name, verbose=False)
    return lambda name, v: build.fmu_path(name, v, out)


def _fmpy(path, stop, dt, start_values=None, output=None, **kw):
    return fmpy.simulate_fmu(str(path), stop_time=stop, output_interval=dt,
                             start_values=start_values or {}, output=output, **kw)


def _run(tmp_path, scen: dict, name="run"):
    return onorbit_cosim.run(scen, out=tmp_path / name)


def _one(path, parameters=None, start=None, stop=1.0, step=0.1, record=None, **master):
    return {
        "name": "one",
        "slaves": {"m": {"fmu": str(path), "parameters": parameters or {},
                         "start": start or {}}},
        "master": {"step": step, "stop_time": stop, **master},
        "record": {"signals": record or ["m.*"]},
    }


# ------------------------------------------------------------ against fmpy's simulate_fmu
@pytest.mark.parametrize("v", VERSIONS)
@pytest.mark.parametrize("name,params,out", [
    ("Dahlquist", {"k": -2.0, "x0": 1.5}, "x"),
    ("MassSpring", {"k": 4.0, "c": 0.2, "x0": 1.0}, "x"),
    ("Terminator", {"t_end": 0.6}, "y"),
    ("Rejecting", {"h_max": 1.0, "k": -0.5}, "x"),
])
def test_single_fmu_equals_fmpy_at_every_output_point(tmp_path, fmus, v, name, params, out):
    path = fmus(name, v)
    # a step of 1/8 s: fmpy's points n h and the master's ticks are the same doubles, so
    # both hosts make the same calls and the outputs must agree to the last bit
    res = _run(tmp_path, _one(path, params, stop=2.0, step=0.125))
    ref = _fmpy(path, 2.0, 0.125, params, [out])
    t, y = res.signal(f"m.{out}")
    assert np.array_equal(t, ref["time"])
    assert np.array_equal(y, ref[out])  # 0.0 difference at every output point


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_coupled_pass_through_chain_equals_fmpy_on_the_source(tmp_path, fmus, algorithm):
    """Dahlquist (FMI 3) -> Feedthrough (FMI 2) -> Feedthrough (FMI 3): the chain's end
    equals fmpy's run of the source alone at every output point, under both algorithms
    (pass-through outputs are refreshed at each communication point)."""
    dq = fmus("Dahlquist", "3.0")
    scen = {"name": "chain",
            "slaves": {"d": {"fmu": str(dq), "parameters": {"k": -1.5}},
                       "f2": {"fmu": str(fmus("Feedthrough", "2.0"))},
                       "f3": {"fmu": str(fmus("Feedthrough", "3.0"))}},
            "connections": ["d.x -> f2.real_in", "f2.real_out -> f3.real_in"],
            "master": {"algorithm": algorithm, "step": 0.125, "stop_time": 2.0},
            "record": {"signals": ["f3.real_out"]}}
    res = _run(tmp_path, scen)
    ref = _fmpy(dq, 2.0, 0.125, {"k": -1.5}, ["x"])
    assert np.array_equal(res.time("f3.real_out"), ref["time"])
    assert np.array_equal(res["f3.real_out"], ref["x"])


@pytest.mark.parametrize("v", VERSIONS)
def test_terminating_fmu_ends_the_run_with_exit_0_and_its_last_point(tmp_path, fmus, v,
                                                                      capsys):
    """FMI 3 terminateSimulation / FMI 2 fmi2Discard + fmi2Terminated: the run ends
    normally, the point reached is recorded (as fmpy records it) and summary.json names
    the slave and the time."""
    path = fmus("Terminator", v)
    scen = tmp_path / "term.yaml"
    scen.write_text(yaml.safe_dump(_one(path, {"t_end": 0.375}, stop=1.0, step=0.125)))
    out = tmp_path / "out"
    assert cli_main(["run", str(scen), "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["error"] is None
    assert summary["ended_by"]["slave"] == "m"
    assert summary["ended_by"]["time"] == 0.375
    table = pq.read_table(out / "signals" / "m")  # the slave's part files, as one table
    t = table.column("time").to_numpy()
    ref = _fmpy(path, 1.0, 0.125, {"t_end": 0.375}, ["y"])
    assert np.array_equal(t, ref["time"]) and list(t) == [0.0, 0.125, 0.25, 0.375]
    y = table.column("y").to_numpy()
    assert np.array_equal(y, ref["y"])


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_termination_in_a_coupled_run_stops_every_slave_at_that_point(tmp_path, fmus,
                                                                       algorithm):
    scen = {"name": "coupled-stop",
            "slaves": {"d": {"fmu": str(fmus("Dahlquist", "2.0")), "parameters": {"k": -1.0}},
                       "stop": {"fmu": str(fmus("Terminator", "3.0")),
                                "parameters": {"t_end": 0.625}}},
            "master": {"algorithm": algorithm, "step": 0.125, "stop_time": 2.0},
            "record": {"signals": ["d.x", "stop.y"]}}
    res = _run(tmp_path, scen)
    assert res.summary["ended_by"] == {"slave": "stop", "time": 0.625}
    ref = _fmpy(fmus("Dahlquist", "2.0"), 0.625, 0.125, {"k": -1.0}, ["x"])
    assert np.array_equal(res.time("d.x"), ref["time"])  # 0 .. 0.625, the last point kept
    assert np.array_equal(res["d.x"], ref["x"])
    assert res["stop.y"][-1] == 0.625


@pytest.mark.parametrize("v", VERSIONS)
def test_feedthrough_of_every_type_equals_fmpy(tmp_path, fmus, v):
    path = fmus("Feedthrough", v)
    starts = {"real_in": 0.1, "integer_in": -7, "boolean_in": True}
    if v == "3.0":
        starts.update({"float32_in": 1.5, "int8_in": -128, "uint8_in": 255,
                       "int16_in": -32768, "uint16_in": 65535, "uint32_in": 4294967295,
                       "int64_in": 2**62 + 1, "uint64_in": 2**64 - 1})
    numeric = [k.replace("_in", "_out") for k in starts]
    res = _run(tmp_path, _one(path, start={**starts, "string_in": "héllo wörld"},
                              stop=0.3, step=0.1))
    ref = _fmpy(path, 0.3, 0.1, starts, numeric)
    for name in numeric:
        got = res[f"m.{name}"]
        assert np.array_equal(got, ref[name].astype(got.dtype)), name
    if v == "3.0":  # exact, not through float64: 2^62+1 and 2^64-1 come back as they were
        assert res["m.int64_out"].dtype == np.int64 and res["m.uint64_out"].dtype == np.uint64
        assert int(res["m.int64_out"][-1]) == 2**62 + 1
        assert int(res["m.uint64_out"][-1]) == 2**64 - 1
    assert list(res["m.string_out"]) == ["héllo wörld"] * 4  # the String input reaches it


def test_binary_input_reaches_the_output(tmp_path, fmus):
    blob = bytes(range(256))[::-3]
    res = _run(tmp_path, _one(fmus("Feedthrough", "3.0"), start={"binary_in": blob.hex()},
                              stop=0.2, step=0.1, record=["m.binary_out", "m.binary_in"]))
    assert list(res["m.binary_out"]) == [blob] * 3
    table = pq.read_table(tmp_path / "run" / "signals" / "m")
    assert table.schema.field("binary_out").type == pa.binary()  # a scalar port: one column


@pytest.mark.parametrize("v", VERSIONS)
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_typed_values_cross_a_chain_of_fmus_exactly(tmp_path, fmus, v, algorithm):
    """A -> B -> C feedthroughs: strings (and FMI 3 64-bit integers) arrive unchanged;
    under Gauss-Seidel within the step, under Jacobi one step later per FMU."""
    path = str(fmus("Feedthrough", v))
    ports = ["string"] + (["int64", "uint64"] if v == "3.0" else [])
    conns = [f"{a}.{p}_out -> {b}.{p}_in" for a, b in (("a", "b"), ("b", "c")) for p in ports]
    start = {"string_in": "from a"}
    if v == "3.0":
        start.update({"int64_in": -(2**63), "uint64_in": 2**63 + 12345})
    scen = {"name": "chain",
            "slaves": {"a": {"fmu": path, "start": start}, "b": {"fmu": path},
                       "c": {"fmu": path}},
            "connections": conns,
            "master": {"algorithm": algorithm, "step": 0.1, "stop_time": 0.3},
            "record": {"signals": [f"c.{p}_out" for p in ports]}}
    res = _run(tmp_path, scen)
    assert res["c.string_out"][-1] == "from a"
    if v == "3.0":
        assert int(res["c.int64_out"][-1]) == -(2**63)
        assert int(res["c.uint64_out"][-1]) == 2**63 + 12345


def test_a_string_port_cannot_feed_a_float_port(tmp_path, fmus):
    path = str(fmus("Feedthrough", "2.0"))
    scen = {"name": "bad", "slaves": {"a": {"fmu": path}, "b": {"fmu": path}},
            "connections": ["a.string_out -> b.real_in"],
            "master": {"step": 0.1, "stop_time": 0.2}}
    with pytest.raises(Exception, match="type mismatch.*string.*float64"):
        _run(tmp_path, scen)


# ------------------------------------------------------------------- life cycle (FMI 3)
def test_fmi3_instance_without_event_mode_is_in_step_mode_after_initialisation(fmus):
    """FMI 3.0 4.2: with eventModeUsed = false, fmi3ExitInitializationMode leads to Step
    Mode; fmi3EnterStepMode is allowed only from Event Mode. The strict FMU refuses it, and
    FmuSlave never calls it (the run of every FMI 3 test FMU above passes)."""
    s = FmuSlave("d", fmus("Dahlquist", "3.0"))
    s.setup_experiment(0.0, 1.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    assert not any("illegal" in m for m in s.log_messages)
    assert s._lib.fmi3EnterStepMode(s._component) == 3  # fmi3Error
    assert "fmi3EnterStepMode: illegal call sequence in state Step Mode" in s.log_messages[-1]
    assert s.do_step(0.0, 0.1)
    s.terminate()
    s.free()


@pytest.mark.parametrize("v", VERSIONS)
def test_strict_wrappers_refuse_out_of_sequence_calls(fmus, v):
    s = FmuSlave("d", fmus("Dahlquist", v))
    s.setup_experiment(0.0, 1.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    s.terminate()
    with pytest.raises(FmuCallError, match="illegal call sequence in state [tT]erminated"):
        s.do_step(0.0, 0.1)  # no doStep after terminate
    s.free()
    s = FmuSlave("d", fmus("Dahlquist", v))
    s.setup_experiment(0.0, 1.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    with pytest.raises(FmuCallError, match="cannot be set in state"):  # a fixed parameter
        s._set_variables(s._param_groups["k"], [3.0])
    s.free()


@pytest.mark.parametrize("rollback,expected", [(False, True), (True, False)])
def test_no_set_fmu_state_prior_to_current_point_is_truthful(tmp_path, fmus, rollback,
                                                               expected):
    seen = []
    original = FmuSlave.do_step

    def spy(self, t, h):
        fn = self._do_step_fn

        def record(comp, t, h, flag, *rest):  # ctypes objects (FmuSlave._step_args)
            seen.append(bool(flag))
            return fn(comp, t, h, flag, *rest)

        self._do_step_fn = record
        try:
            return original(self, t, h)
        finally:
            self._do_step_fn = fn

    FmuSlave.do_step = spy
    # the spy sees the Python path's doStep; the one-call path makes the same calls
    # (tests/cosim/test_fmu_step.py)
    FmuSlave.one_call_step = False
    try:
        _run(tmp_path, _one(fmus("Dahlquist", "3.0"), stop=0.3, step=0.1, rollback=rollback))
    finally:
        FmuSlave.do_step = original
        FmuSlave.one_call_step = True
    assert seen and set(seen) == {expected}


def _count_do_steps(monkeypatch):
    """Every fmi3DoStep call made by FmuSlave: (currentCommunicationPoint, step size)."""
    calls = []
    original = FmuSlave.do_step

    def spy(self, t, h):
        fn = self._do_step_fn

        def record(comp, t, h, *rest):  # ctypes objects (FmuSlave._step_args)
            calls.append((t.value, h.value))
            return fn(comp, t, h, *rest)

        self._do_step_fn = record
        try:
            return original(self, t, h)
        finally:
            self._do_step_fn = fn

    monkeypatch.setattr(FmuSlave, "do_step", spy)
    # the Python path's doStep calls; the one-call path makes the same calls
    # (tests/cosim/test_fmu_step.py)
    monkeypatch.setattr(FmuSlave, "one_call_step", False)
    return calls


@pytest.mark.parametrize("name,event_mode", [("EarlyReturn", False),
                                             ("EarlyReturnEvents", True)])
def test_early_return_completes_the_communication_step(tmp_path, fmus, monkeypatch, name,
                                                       event_mode):
    """FMI 3.0 (fmi3DoStep, earlyReturn): the FMU returns early at every multiple of
    t_event = 0.05 strictly inside a step of h = 0.125; the master continues from
    lastSuccessfulTime (the strict FMU refuses a currentCommunicationPoint other than its
    time) to the communication point, and with Event Mode (hasEventMode) handles each
    eventHandlingNeeded first (the strict FMU refuses a doStep while an event is pending).
    Truth: the FMU's closed form y = t, events = floor(t / 0.05) at every point, and fmpy's
    simulate_fmu with early return (and Event Mode) allowed: the same values at the
    communication points, and as many fmi3DoStep calls (one per row after the first)."""
    path = fmus(name, "3.0")
    calls = _count_do_steps(monkeypatch)
    res = _run(tmp_path, _one(path, {"t_event": 0.05}, stop=1.0, step=0.125))
    t = res.time("m.y")
    assert np.array_equal(t, np.arange(9) * 0.125)
    assert np.array_equal(res["m.y"], t)
    assert np.array_equal(res["m.events"], [0, 2, 5, 7, 10, 12, 15, 17, 20])  # floor(t/0.05)
    ref = _fmpy(path, 1.0, 0.125, {"t_event": 0.05}, ["y", "events"],
                early_return_allowed=True, use_event_mode=event_mode)
    # 20 multiples of 0.05 in (0, 1]; the 4 on the grid end a step, 16 end one early
    n_rows = 25 + (20 if event_mode else 0)  # fmpy: one more row after each Event Mode
    assert len(ref) == n_rows and len(calls) == 24
    last = {float(r["time"]): r for r in ref}  # the last row at each time (after events)
    for k, tk in enumerate(t):
        assert res["m.y"][k] == last[float(tk)]["y"]
        assert res["m.events"][k] == last[float(tk)]["events"]
    starts = [c[0] for c in calls]
    assert 0.05 in starts and 0.1 in starts  # two early returns inside the first step


def test_without_early_return_the_steps_are_the_masters(tmp_path, fmus):
    """The same FMU stepped by fmpy without early return: the same values at the points
    (the FMU then counts the multiples inside a step itself)."""
    path = fmus("EarlyReturn", "3.0")
    res = _run(tmp_path, _one(path, {"t_event": 0.3125}, stop=1.0, step=0.125))
    ref = _fmpy(path, 1.0, 0.125, {"t_event": 0.3125}, ["y", "events"])
    assert np.array_equal(res.time("m.y"), ref["time"])
    assert np.array_equal(res["m.y"], ref["y"]) and np.array_equal(res["m.events"],
                                                                     ref["events"])


# --------------------------------------------------------------- structural parameters
def test_structural_parameter_sizes_the_arrays_through_configuration_mode(tmp_path, fmus):
    path = fmus("Structural", "3.0")
    s = FmuSlave("s", path)
    assert s.port("u").size == 2  # the start value of n
    u = [1.0, 2.0, 3.0, 4.0, 5.0]
    res = _run(tmp_path, _one(path, {"n": 5, "k": 3.0}, start={"u": u}, stop=0.2, step=0.1))
    assert np.array_equal(res["m.y"][-1], 3.0 * np.array(u))  # y = k u, 5 elements
    assert res["m.total"][-1] == 15.0


def test_structural_parameter_outside_its_range_is_an_fmu_error(tmp_path, fmus):
    path = fmus("Structural", "3.0")
    scen = tmp_path / "s.yaml"
    scen.write_text(yaml.safe_dump(_one(path, {"n": 9}, stop=0.2, step=0.1)))
    assert cli_main(["run", str(scen), "--out", str(tmp_path / "o"), "--quiet"]) == 1


def test_structural_parameter_only_in_configuration_mode(fmus):
    """FMI 3.0 2.3: structural parameters can be set in Configuration Mode only."""
    s = FmuSlave("s", fmus("Structural", "3.0"))
    s.setup_experiment(0.0, 1.0)
    g = s._param_groups["n"]
    with pytest.raises(FmuCallError, match="cannot be set in state Instantiated"):
        s._set_variables(g, [3])
    s.free()


# ------------------------------------------------------------------------- refusals
def test_fmu_error_is_a_run_failure_naming_the_call_and_the_log(tmp_path, fmus, capsys):
    scen = tmp_path / "r.yaml"
    scen.write_text(yaml.safe_dump(_one(fmus("Rejecting", "3.0"), {"h_max": -1.0})))
    assert cli_main(["run", str(scen), "--out", str(tmp_path / "o"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "fmi3ExitInitializationMode returned error" in err
    assert "h_max must be > 0" in err  # the FMU's log


def _fake_fmu(tmp_path, body: str) -> Path:
    path = tmp_path / "fake.fmu"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", body)
    return path


def test_scheduled_execution_fmu_is_refused_with_the_reason(tmp_path):
    md = ('<?xml version="1.0"?><fmiModelDescription fmiVersion="3.0" modelName="c" '
          'instantiationToken="{x}"><ScheduledExecution modelIdentifier="c"/>'
          '<ModelVariables><Float64 name="time" valueReference="0" causality="independent"/>'
          '</ModelVariables><ModelStructure/></fmiModelDescription>')
    with pytest.raises(SlaveError, match="Scheduled Execution FMU"):
        FmuSlave("c", _fake_fmu(tmp_path, md))


def test_clock_variable_is_refused_by_name(tmp_path):
    md = ('<?xml version="1.0"?><fmiModelDescription fmiVersion="3.0" modelName="c" '
          'instantiationToken="{x}"><CoSimulation modelIdentifier="c" hasEventMode="true"/>'
          '<ModelVariables><Float64 name="time" valueReference="0" causality="independent"/>'
          '<Clock name="tick" valueReference="1" causality="input" intervalVariability='
          '"constant" intervalDecimal="0.1"/></ModelVariables><ModelStructure/>'
          '</fmiModelDescription>')
    with pytest.raises(SlaveError, match="'tick' is a Clock"):
        FmuSlave("c", _fake_fmu(tmp_path, md))


# ------------------------------------------------------------------ adaptive recording
def test_adaptive_stepping_records_at_the_record_interval(tmp_path, fmus):
    path = fmus("Dahlquist", "2.0")
    scen = _one(path, {"k": -1.0}, stop=1.0, step=0.01, record=["m.x"],
                adaptive={"enabled": True, "rtol": 1e-3, "max_step": 0.5})
    scen["record"]["interval"] = 0.05
    res = _run(tmp_path, scen)
    t = res.time("m.x")
    assert np.array_equal(t, np.arange(21) / 20)  # every 0.05 s, as asked
    x = res["m.x"]
    np.testing.assert_allclose(x, np.exp(-t), rtol=1e-3)


def test_ssp_carries_string_and_integer_start_values_or_refuses_by_name(tmp_path, fmus):
    from onorbit_cosim.scenario.ssp import export_ssp

    path = str(fmus("Feedthrough", "3.0"))
    scen = {"name": "ssp-typed",
            "slaves": {"a": {"fmu": path, "start": {"string_in": "hi", "uint64_in": 2**31 - 1}},
                       "b": {"fmu": path}},
            "connections": ["a.string_out -> b.string_in", "a.uint64_out -> b.uint64_in"],
            "master": {"step": 0.125, "stop_time": 0.25},
            "record": {"signals": ["b.string_out", "b.uint64_out"]}}
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(scen))
    ssp = export_ssp(f, tmp_path / "s.ssp")
    assert cli_main(["run", str(ssp), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    res = onorbit_cosim.open_result(tmp_path / "o")
    assert list(res["b.string_out"]) == ["hi"] * 3
    assert int(res["b.uint64_out"][-1]) == 2**31 - 1
    scen["slaves"]["a"]["start"]["uint64_in"] = 2**64 - 1  # SSP 1.0 Integer is 32-bit
    f.write_text(yaml.safe_dump(scen))
    with pytest.raises(Exception, match="uint64_in.*32-bit range of an SSP 1.0 Integer"):
        export_ssp(f, tmp_path / "t.ssp")
