"""FmuSlave's one-call step (onorbit_cosim/cosim/fmu_step.c) against its Python path.

The truth is the Python path's own sequence of FMI calls: every call the FMU receives is
recorded on both paths (the C helper's function pointers replaced by recording ctypes
callbacks that forward to the FMU's functions; the Python path's ctypes function objects
and fmpy calls wrapped the same way), with its arguments (times, step size,
noSetFMUStatePriorToCurrentPoint, value references, the values' bytes) and its status.
The two traces, the outputs, the return values, the errors and the FMU's log must be
identical: on the C test FMUs of fmus/testfmus (FMI 2.0 and 3.0), including a discard, an
error from doStep, a set and a get failing, input derivatives, ending the simulation
(fmi2Terminated, terminateSimulation), FMI 3 early return and Event Mode; update_outputs
(``oc_fmu_update``: the sets and the gets, no derivatives, no doStep); buffers with
converters (FMI 2 Integer / Boolean, FMI 3 Float32 ... UInt32 and Boolean)."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from native_calls import native as native_calls

from onorbit_cosim.cosim import cbuild, fmu_step
from onorbit_cosim.cosim.fmu import FmuSlave
from onorbit_cosim.cosim.slave import SlaveError

from .test_fmu import ROOT, _fmu_build_module

NAMES = ("Dahlquist", "MassSpring", "FailAt", "Rejecting", "Terminator", "Gain",
         "Structural", "EarlyReturn", "EarlyReturnEvents", "Feedthrough")

c_int, c_uint, c_size_t, c_double, c_bool = (ctypes.c_int, ctypes.c_uint, ctypes.c_size_t,
                                             ctypes.c_double, ctypes.c_bool)
vp = ctypes.c_void_p
PROTO = {  # the FMI signatures of the calls the plan makes
    fmu_step.FMI2: ctypes.CFUNCTYPE(c_int, vp, vp, c_size_t, vp),
    fmu_step.FMI3: ctypes.CFUNCTYPE(c_int, vp, vp, c_size_t, vp, c_size_t),
    fmu_step.FMI2_DER: ctypes.CFUNCTYPE(c_int, vp, vp, c_size_t, vp, vp),
    "fmi2DoStep": ctypes.CFUNCTYPE(c_int, vp, c_double, c_double, c_int),
    "fmi3DoStep": ctypes.CFUNCTYPE(c_int, vp, c_double, c_double, c_bool, vp, vp, vp, vp),
}


@pytest.fixture(scope="module")
def fmus():
    build = _fmu_build_module()
    out = ROOT / "build" / "fmus"
    for name in NAMES:
        build.build_all(out, only=name, verbose=False)
    return lambda name, v: build.fmu_path(name, v, out)


@pytest.fixture(params=("builtin", "ctypes"))
def entry(request, monkeypatch):
    """The plans called through the extension's built-in functions, then through ctypes
    (the fallback where the extension cannot be built): the same calls on both."""
    monkeypatch.setattr(fmu_step, "builtin", request.param == "builtin")
    return request.param


def _values(kind, args, size: int) -> tuple:
    """(vr list, values' bytes) of a set/get call's raw arguments, ``size`` bytes per value
    (derivatives: order list too)."""
    addr = [a if isinstance(a, int) or a is None else ctypes.addressof(a) for a in args]
    n_vr = int(getattr(args[2], "value", args[2]))
    vrs = list((c_uint * n_vr).from_address(addr[1])) if n_vr else []
    if kind == fmu_step.FMI2_DER:
        order = list((c_int * n_vr).from_address(addr[3]))
        return vrs, order, ctypes.string_at(addr[4], 8 * n_vr)
    n = int(getattr(args[4], "value", args[4])) if kind == fmu_step.FMI3 else n_vr
    return vrs, ctypes.string_at(addr[3], size * n)


def _step_record(name, t, h, flag, ptrs, st) -> tuple:
    rec = (name, t, h, bool(flag), st)
    if ptrs:  # FMI 3: the flags and lastSuccessfulTime the FMU returned
        b = [ctypes.c_bool.from_address(p).value for p in ptrs[:3]]
        rec += (tuple(b), ctypes.c_double.from_address(ptrs[3]).value if b[2] else None)
    return rec


def _spy(s: FmuSlave, trace: list) -> list:
    """Record every FMI call of ``s`` into ``trace`` (both paths); returns what keeps the
    callbacks alive."""
    keep = []
    kind = fmu_step.FMI3 if s.fmi3 else fmu_step.FMI2
    step_name = "fmi3DoStep" if s.fmi3 else "fmi2DoStep"
    real_step = s._do_step_fn

    def py_step(comp, t, h, flag, *ptrs):  # the Python path's ctypes objects
        st = real_step(comp, t, h, flag, *ptrs)
        trace.append(_step_record(step_name, t.value, h.value, flag.value,
                                  [ctypes.addressof(p.contents) for p in ptrs], st))
        return st

    s._do_step_fn = py_step

    def py_call(fn, k, is_get, size=8):
        def call(*args):
            before = None if is_get else _values(k, args, size)
            st = fn(*args)
            trace.append((fn.__name__, st, _values(k, args, size) if is_get else before))
            return st
        call.__name__ = fn.__name__
        return call

    def size(args):  # bytes per value of the buffer a call passes
        return ctypes.sizeof(args[3]._type_)

    s._push_calls = [(py_call(f, kind, False, size(a)), a, c) for f, a, c in s._push_calls]
    s._pull_calls = [(py_call(f, kind, True, size(a)), a, c) for f, a, c in s._pull_calls]
    if s._has_der:
        s._der_fn = py_call(s._der_fn, fmu_step.FMI2_DER, False)
    for name in ("getBooleanStatus", "getRealStatus", "enterEventMode", "enterStepMode",
                 "updateDiscreteStates", "terminate"):
        fn = getattr(s._fmu, name, None)
        if fn is not None:
            def fmpy_call(*args, _fn=fn, _name=name):
                out = _fn(*args)
                trace.append((_name, args, out))
                return out
            setattr(s._fmu, name, fmpy_call)
    if s._one_call is None:
        return keep
    # the C path: each function pointer of the plans replaced by a recording callback
    set_arr, get_arr, sets, gets = s._one_keep[:4]
    plans = s._one_plans
    for arr, specs, is_get in ((set_arr, sets, False), (get_arr, gets, True)):
        for c, spec in zip(arr, specs, strict=False):
            fn, k, n = spec[0], spec[1], ctypes.sizeof(spec[4]._type_)
            real = PROTO[k](c.fn)

            def c_call(*args, _real=real, _k=k, _name=fn.__name__, _get=is_get, _n=n):
                before = None if _get else _values(_k, args, _n)
                st = _real(*args)
                trace.append((_name, st, _values(_k, args, _n) if _get else before))
                return st

            cb = PROTO[k](c_call)
            keep.append(cb)
            c.fn = ctypes.cast(cb, vp).value
    real_c_step = PROTO[step_name](plans[0].do_step)

    def c_step(comp, t, h, flag, *ptrs):
        st = real_c_step(comp, t, h, flag, *ptrs)
        trace.append(_step_record(step_name, t, h, flag, ptrs, st))
        return st

    cb = PROTO[step_name](c_step)
    keep.append(cb)
    for p in plans:
        p.do_step = ctypes.cast(cb, vp).value
    return keep


def _both(path, script, params=None, inputs=None, may_restore=False, cls=FmuSlave):
    """``script(slave)`` on the Python path and on the one-call path: (trace, outcome) of
    each; asserts the one-call path is taken where asked."""
    runs = []
    for one in (False, True):
        s = cls("s", path, **(params or {}))
        s.one_call_step = one
        s.may_restore_state = may_restore
        s.setup_experiment(0.0, 10.0)
        s.enter_initialization_mode()
        if inputs:
            s.set_start_values(inputs)
        s.exit_initialization_mode()
        trace: list = []
        keep = _spy(s, trace)
        s._trace = trace  # for a script's marks, ("mark", label)
        outcome = []
        try:
            script(s, outcome)
        except SlaveError as e:
            outcome.append(("error", str(e)))
        outcome += [("y", {k: v.tobytes() for k, v in s.y.items()}),
                    ("end", s.terminate_requested, s.terminated_at, s._time, s._fmi_state),
                    ("log", s.log_messages)]
        if one and not fmu_step.builtin:  # the ctypes functions take a c_void_p
            assert isinstance(s._one_update[1], ctypes.c_void_p)
        elif one:  # the built-in ones an int
            assert isinstance(s._one_update[1], int), cbuild.reason("_oc_fmu_step")
        runs.append((s._one_call is not None and s._one_update is not None, trace, outcome))
        del keep
        s.free()
    assert runs[0][0] is False and runs[1][0] is True
    return runs[0][1:], runs[1][1:]


def _steps(h, n, t0=0.0, change=None):
    def script(s, out):
        for i in range(n):
            if change is not None:
                change(s, i)
            out.append(s.do_step(t0 + i * h, h))
    return script


def _same(path, script, **kw):
    (py_trace, py_out), (c_trace, c_out) = _both(path, script, **kw)
    assert c_trace == py_trace
    assert c_out == py_out
    return py_trace, py_out


@pytest.mark.parametrize("v", ("2.0", "3.0"))
@pytest.mark.parametrize("may_restore", (False, True))
def test_steps_make_the_same_calls(fmus, v, may_restore, entry):
    """Dahlquist with a changing input: the same sets, doSteps (noSetFMUStatePrior...
    following may_restore_state) and gets, with the same values."""
    def change(s, i):
        s.u["u"][0] = 0.1 * i - 0.3

    trace, out = _same(fmus("Dahlquist", v), _steps(0.05, 12, change=change),
                       may_restore=may_restore)
    steps = [r for r in trace if r[0].endswith("DoStep")]
    assert len(steps) == 12 and {r[3] for r in steps} == {not may_restore}
    assert len(trace) == 36  # set, doStep, get per step
    assert out[:12] == [True] * 12


def test_input_derivatives_are_in_the_plan(fmus):
    """MassSpring (FMI 2, canInterpolateInputs): fmi2SetRealInputDerivatives after the
    sets, in C as in Python."""
    def change(s, i):
        s.u["F"][0] = 0.5 * i
        s.du["F"][0] = 0.5
        s.u["x_c"][0] = 0.01 * i

    trace, _ = _same(fmus("MassSpring", "2.0"), _steps(0.05, 6, change=change),
                     params={"k_c": 2.0, "d_c": 0.1})
    assert [r[0] for r in trace[:4]] == ["fmi2SetReal", "fmi2SetRealInputDerivatives",
                                         "fmi2DoStep", "fmi2GetReal"]


@pytest.mark.parametrize("v", ("2.0", "3.0"))
def test_do_step_error_and_discard(fmus, v, entry):
    """FailAt: doStep returns fmiError at t_fail (the same message, with the FMU's log);
    Rejecting: a discard, then doStep refused (illegal call sequence), a restored state."""
    _, out = _same(fmus("FailAt", v), _steps(0.05, 10), params={"t_fail": 0.25})
    assert out[5][0] == "error" and "at t = 0.25" in out[5][1]

    def rejecting(s, out):
        _steps(0.1, 3)(s, out)
        saved = s.get_state()
        out.append(s.do_step(0.3, 0.2))
        try:
            s.do_step(0.3, 0.1)
        except SlaveError as e:
            out.append(str(e))
        s.set_state(saved)
        _steps(0.1, 3, t0=0.3)(s, out)

    _, out = _same(fmus("Rejecting", v), rejecting, params={"h_max": 0.1})
    assert out[3] is False and "illegal call sequence" in out[4]


@pytest.mark.parametrize("v", ("2.0", "3.0"))
def test_set_and_get_errors(fmus, v, entry):
    """A set failing (Dahlquist after terminate) and a get failing (an output's value
    reference made invalid, in the buffer both paths share): the same call, the same
    message, on both paths."""
    def after_terminate(s, out):
        _steps(0.1, 2)(s, out)
        s.terminate()
        s.do_step(0.2, 0.1)

    _, out = _same(fmus("Dahlquist", v), after_terminate)
    assert "SetReal" in out[2][1] or "SetFloat64" in out[2][1]

    def bad_get(s, out):
        _steps(0.1, 2)(s, out)
        s._out[0].vr[0] = 999
        s.do_step(0.2, 0.1)

    _, out = _same(fmus("Dahlquist", v), bad_get)
    assert "Get" in out[2][1] and "at t = 0.30000000000000004" in out[2][1]


@pytest.mark.parametrize("v", ("2.0", "3.0"))
def test_end_of_simulation_requested(fmus, v):
    """Terminator: FMI 2 fmi2Discard + fmi2Terminated, FMI 3 terminateSimulation."""
    def until_end(s, out):
        for i in range(8):
            out.append(s.do_step(i * 0.125, 0.125))
            if s.terminate_requested:
                return

    _, out = _same(fmus("Terminator", v), until_end, params={"t_end": 0.6})
    # the step from 0.5 reaches t_end = 0.6: the FMU ends it at 0.625 and asks to stop
    assert out[:5] == [True] * 5 and out[-2][1:3] == (True, 0.625)


@pytest.mark.parametrize("name", ("EarlyReturn", "EarlyReturnEvents"))
def test_early_return_and_events(fmus, name):
    """FMI 3 early return (and Event Mode): the first fmi3DoStep of a step in C stops at
    the flag, Python finishes the step; the same calls as the Python path."""
    trace, _ = _same(fmus(name, "3.0"), _steps(0.125, 8), params={"t_event": 0.05})
    assert sum(r[0] == "fmi3DoStep" for r in trace) == 24  # as the conformance test counts
    if name == "EarlyReturnEvents":
        assert any(r[0] == "enterEventMode" for r in trace)


def test_structural_int_and_uint64(fmus):
    """FMI 3 Structural (UInt64 structural parameter, Float64 arrays): the one-call path."""
    def change(s, i):
        s.u["u"][:] = [i, -2.5 * i, 0.125]

    _same(fmus("Structural", "3.0"), _steps(0.1, 4, change=change), params={"n": 3})


@pytest.mark.parametrize("v", ("2.0", "3.0"))
def test_update_outputs_make_the_same_calls(fmus, v, entry):
    """MassSpring's F_c = k_c (x - x_c) + d_c (v - v_c) (feedthrough from x_c, v_c) through
    update_outputs before and after each step: the sets and the gets of do_step, without
    fmi2SetRealInputDerivatives and without a doStep, in C as in Python."""
    k_c, d_c = 2.0, 0.1

    def script(s, out):
        for i in range(3):
            s.u["x_c"][0], s.u["v_c"][0], s.u["F"][0] = 0.01 * i, 0.2 - 0.1 * i, 0.5 * i
            s.du["F"][0] = 0.5
            s.update_outputs(i * 0.05)
            out.append(s.do_step(i * 0.05, 0.05))
            s.u["x_c"][0] += 0.03
            s.update_outputs((i + 1) * 0.05)
            y, u = s.y, s.u
            f_c = k_c * (y["x"][0] - u["x_c"][0]) + d_c * (y["v"][0] - u["v_c"][0])
            out.append(abs(y["F_c"][0] - f_c) <= 1e-14 * max(1.0, abs(f_c)))

    trace, out = _same(fmus("MassSpring", v), script, params={"k_c": k_c, "d_c": d_c})
    assert out[:6] == [True] * 6
    names = [r[0] for r in trace]
    if v == "2.0":
        assert names[:8] == ["fmi2SetReal", "fmi2GetReal", "fmi2SetReal",
                             "fmi2SetRealInputDerivatives", "fmi2DoStep", "fmi2GetReal",
                             "fmi2SetReal", "fmi2GetReal"]
        assert names.count("fmi2SetRealInputDerivatives") == 3  # from the steps only
    else:
        assert names[:7] == ["fmi3SetFloat64", "fmi3GetFloat64", "fmi3SetFloat64",
                             "fmi3DoStep", "fmi3GetFloat64", "fmi3SetFloat64",
                             "fmi3GetFloat64"]


@pytest.mark.parametrize("v", ("2.0", "3.0"))
def test_update_outputs_errors(fmus, v, entry):
    """update_outputs with a set failing (Dahlquist after terminate) and with a get failing
    (an invalid value reference): the same call, the same message, the same log, on both
    paths; the message names the failing function, the time and the FMU's log."""
    def after_terminate(s, out):
        _steps(0.1, 2)(s, out)
        s.terminate()
        s.update_outputs(0.2)

    _, out = _same(fmus("Dahlquist", v), after_terminate)
    err = out[2][1]
    assert ("fmi2SetReal returned error" in err or "fmi3SetFloat64 returned error" in err)
    assert "at t = 0.2:" in err and "FMU log" in err

    def bad_get(s, out):
        _steps(0.1, 2)(s, out)
        s._out[0].vr[0] = 999
        s.u["u"][0] += 0.5  # (with the inputs of the step, update_outputs makes no call)
        s.update_outputs(0.2)

    _, out = _same(fmus("Dahlquist", v), bad_get)
    err = out[2][1]
    assert "Get" in err and "returned error" in err and "at t = 0.2:" in err


def _segments(trace: list) -> list:
    """[(label, the calls after the mark)] of a trace cut at a script's marks."""
    out: list = []
    for r in trace:
        if r[0] == "mark":
            out.append((r[1], []))
        elif out:
            out[-1][1].append(r)
    return out


@pytest.mark.parametrize("v", ("2.0", "3.0"))
def test_update_outputs_with_held_inputs_make_no_call(fmus, v, entry):
    """update_outputs(t + h) right after a step, with the inputs the step used (what the
    Gauss-Seidel master does for a feedthrough slave): on the one-call path no FMI call at
    all, and self.y bitwise what the Python path gets from the FMU by setting the same
    inputs again and getting the outputs (the truth: the FMU's own answer), F_c the closed
    form. Not after an FMI 2 step with input derivatives (MassSpring: canInterpolateInputs,
    the outputs at t + h are those of the interpolated inputs); again after an update with
    the same inputs; calls again after an input changed by one bit (0.0 -> -0.0) and after
    set_state. Gain: the same with a converter (n_steps, Integer / Int32)."""
    k_c, d_c = 2.0, 0.1
    setter, getter = ("fmi3SetFloat64", "fmi3GetFloat64") if v == "3.0" else (
        "fmi2SetReal", "fmi2GetReal")

    def mass_spring(s, out):
        def update(label, t):
            s._trace.append(("mark", label))
            s.update_outputs(t)
            y, u = s.y, s.u
            f_c = k_c * (y["x"][0] - u["x_c"][0]) + d_c * (y["v"][0] - u["v_c"][0])
            out.append((label, bool(abs(y["F_c"][0] - f_c) <= 1e-14 * max(1.0, abs(f_c)))))

        for i in range(3):
            s._trace.append(("mark", "step"))
            s.u["x_c"][0], s.u["v_c"][0], s.u["F"][0] = 0.01 * i, 0.2 - 0.1 * i, 0.5 * i
            s.du["F"][0] = 0.5
            out.append(s.do_step(i * 0.05, 0.05))
            update("held", (i + 1) * 0.05)
            update("again", (i + 1) * 0.05)
        s.u["x_c"][0] = 0.0
        update("changed", 0.15)
        s.u["x_c"][0] = -0.0
        update("changed", 0.15)
        s.set_state(s.get_state())
        update("changed", 0.15)
        update("again", 0.15)

    (py_trace, py_out), (c_trace, c_out) = _both(fmus("MassSpring", v), mass_spring,
                                                params={"k_c": k_c, "d_c": d_c})
    assert c_out == py_out  # the outputs, bit for bit, after every update
    assert all(x is True or x[1] is True for x in py_out[:13]), py_out[:13]
    skipped = {"again"} | ({"held"} if v == "3.0" else set())  # FMI 3: no derivatives
    segments = list(zip(_segments(py_trace), _segments(c_trace), strict=True))
    assert len(segments) == 13
    for (label, py_calls), (c_label, c_calls) in segments:
        assert label == c_label
        if label in skipped:
            assert c_calls == [] and [r[0] for r in py_calls] == [setter, getter]
        else:
            assert c_calls == py_calls

    def gain(s, out):
        for i in range(3):
            s._trace.append(("mark", "step"))
            s.u["u"][:] = [i, -0.5 * i, 0.25]
            out.append(s.do_step(0.1 * i, 0.1))
            s._trace.append(("mark", "held"))
            s.update_outputs(0.1 * (i + 1))
            out.append((list(s.y["y"]) == [3.0 * x for x in s.u["u"]],
                        int(s.y["n_steps"][0]) == i + 1))

    (py_trace, py_out), (c_trace, c_out) = _both(fmus("Gain", v), gain, params={"k": 3.0})
    assert c_out == py_out and py_out[:6] == [True, (True, True)] * 3
    for (label, py_calls), (_, c_calls) in zip(_segments(py_trace), _segments(c_trace),
                                               strict=True):
        assert c_calls == ([] if label == "held" else py_calls)
        assert label == "step" or len(py_calls) == 3  # set u, get y, get n_steps


class NumericFeedthrough(FmuSlave):
    """The Feedthrough test FMU without its String and Binary ports (which keep the Python
    path): every numeric type and Boolean, each a buffer with a converter but Float64 /
    Int64 / UInt64."""

    def ports(self):
        return [p for p in super().ports() if p.type not in ("string", "binary")]


@pytest.mark.parametrize("v", ("2.0", "3.0"))
def test_buffers_with_converters_take_the_one_call_path(fmus, v, entry):
    """Gain (n_steps: an Integer / Int32 output) and the numeric Feedthrough (FMI 2 Integer,
    Boolean; FMI 3 Float32, Int8 ... UInt32, Boolean inputs and outputs): the set converters
    before the call into C, the get converters after it; the same calls with the same bytes
    as the Python path, and the truth: y = k u, n_steps = the steps made, out = in in the
    port's type (integers rounded to nearest, Boolean: not zero)."""
    def gain(s, out):
        for i in range(3):
            s.u["u"][:] = [i, -0.5 * i, 0.25]
            s.update_outputs(0.1 * i)
            out.append(s.do_step(0.1 * i, 0.1))
        out.append(list(s.y["y"]) == [3.0 * x for x in s.u["u"]])
        out.append(int(s.y["n_steps"][0]) == 3)

    _, out = _same(fmus("Gain", v), gain, params={"k": 3.0})
    assert out[:5] == [True] * 5

    ints = [p for p in NumericFeedthrough("f", fmus("Feedthrough", v)).ports()
            if p.causality == "input" and p.name != "real_in"]

    def feedthrough(s, out):
        for i, x in enumerate((3.7, -1.2, 0.0)):
            for p in ints:
                s.u[p.name][0] = abs(x) if p.name.startswith("uint") else x
            s.u["real_in"][0] = x / 3.0
            s.update_outputs(0.1 * i)
            for p in ints:
                want = float(s.u[p.name][0] != 0.0) if p.name.startswith("boolean") else (
                    float(np.float32(x)) if p.name.startswith("float32")
                    else float(np.rint(s.u[p.name][0])))
                out.append((p.name, float(s.y[p.name.replace("_in", "_out")][0]) == want))
            out.append(bool(s.y["real_out"][0] == x / 3.0))
            out.append(s.do_step(0.1 * i, 0.1))

        s._out[-1].vr[0] = 999  # a get failing after gets with converters
        s.u[ints[0].name][0] = 5.0
        s.update_outputs(0.3)

    _, out = _same(fmus("Feedthrough", v), feedthrough, cls=NumericFeedthrough)
    checks = out[:-4]  # then the error, y, end, log
    assert all(c is True or c[1] is True for c in checks), checks
    assert "returned error" in out[-4][1] and "at t = 0.3:" in out[-4][1]


@pytest.mark.parametrize("v", ("2.0", "3.0"))
def test_string_and_binary_buffers_keep_the_python_path(fmus, v):
    s = FmuSlave("f", fmus("Feedthrough", v))  # a String (FMI 3: and Binary) port
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    assert s._one_call is None and s._one_update is None
    s.free()


def test_library_compiled_into_the_cache_or_absent(tmp_path, monkeypatch, fmus):
    """Compiled into $ONORBIT_COSIM_CACHE on first use; ONORBIT_COSIM_NO_COMPILE: none,
    and FmuSlave takes the Python path."""
    monkeypatch.setattr(fmu_step, "_LIB", fmu_step._UNSET)
    monkeypatch.setenv("ONORBIT_COSIM_CACHE", str(tmp_path))
    assert fmu_step.library() is not None
    assert [p.name[:9] for p in tmp_path.iterdir()] == ["fmu_step_"]
    monkeypatch.setattr(fmu_step, "_LIB", fmu_step._UNSET)
    monkeypatch.setenv("ONORBIT_COSIM_NO_COMPILE", "1")
    assert fmu_step.library() is None
    s = FmuSlave("d", fmus("Dahlquist", "2.0"))
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    assert s._one_call is None and s._one_update is None and s.do_step(0.0, 0.1)
    assert np.isfinite(s.y["x"][0])
    s.free()


def test_without_python_headers_the_plans_go_through_ctypes(tmp_path, monkeypatch, fmus):
    """No Python.h: no built-in entry (the reason kept), the ctypes functions take the plans
    (a c_void_p address), one call per step, the outputs of the Python path."""
    monkeypatch.setenv("ONORBIT_COSIM_CACHE", str(tmp_path))
    monkeypatch.setattr(cbuild, "python_include", lambda: None)
    assert fmu_step.builtin_functions() is None
    assert "Python.h" in cbuild.reason("_oc_fmu_step")
    ys = []
    for one in (True, False):
        s = FmuSlave("d", fmus("Dahlquist", "2.0"))
        s.one_call_step = one
        s.setup_experiment(0.0)
        s.enter_initialization_mode()
        s.exit_initialization_mode()
        if one:
            assert isinstance(s._one_update[1], ctypes.c_void_p)
        assert s.do_step(0.0, 0.1)
        ys.append(s.y["x"].tobytes())
        s.free()
    assert ys[0] == ys[1]


def _same_native(path, body, params=None, may_restore=False):
    """``body(do_step, update_outputs, s, out)`` on two slaves of the one-call path, with
    the slave's Python methods and with its native calls: the traces and outcomes (as
    :func:`_both` collects them) must be identical; returns the outcome."""
    runs = []
    for native in (False, True):
        s = FmuSlave("s", path, **(params or {}))
        s.may_restore_state = may_restore
        s.setup_experiment(0.0, 10.0)
        s.enter_initialization_mode()
        s.exit_initialization_mode()
        trace: list = []
        keep = _spy(s, trace)
        calls = native_calls(s) if native else (s.do_step, s.update_outputs)
        outcome = []
        try:
            body(*calls, s, outcome)
        except SlaveError as e:
            outcome.append(("error", str(e)))
        outcome += [("y", {k: v.tobytes() for k, v in s.y.items()}),
                    ("end", s.terminate_requested, s.terminated_at, s._time, s._fmi_state),
                    ("log", s.log_messages)]
        runs.append((trace, outcome))
        del keep
        s.free()
    assert runs[1] == runs[0]
    return runs[0][1]


@pytest.mark.parametrize("v", ("2.0", "3.0"))
@pytest.mark.parametrize("may_restore", (False, True))
def test_native_calls_make_the_calls_of_the_python_methods(fmus, v, may_restore):
    """The master's native calls of an FMU slave (``oc_native_step`` / ``oc_native_update``
    of fmu_step.c) against the Python methods: the same FMI calls with the same values,
    the same outputs, clock (``_time``), errors with the FMU's messages (FailAt: doStep
    fails; Dahlquist after terminate: a set fails), a discard (Rejecting), update_outputs
    with new and with held inputs (MassSpring's feedthrough)."""
    def dahlquist(do_step, update, s, out):
        for i in range(6):
            s.u["u"][...] = 0.1 * i
            out.append(do_step(0.1 * i, 0.1))
            update(0.1 * (i + 1))
            out.append(s._time)

    _same_native(fmus("Dahlquist", v), dahlquist, may_restore=may_restore)

    def feed(do_step, update, s, out):
        for i in range(4):
            for k, a in s.u.items():
                if a.dtype.kind == "f":
                    a[...] = 0.25 * i + len(k)
            update(0.1 * i)
            update(0.1 * i)  # held inputs: no call
            out.append((do_step(0.1 * i, 0.1), {k: b.tobytes() for k, b in s.y.items()}))

    _same_native(fmus("MassSpring", v), feed, may_restore=may_restore)
    res = _same_native(fmus("FailAt", v), lambda do_step, update, s, out: [
        out.append(do_step(0.05 * i, 0.05)) for i in range(10)], params={"t_fail": 0.25})
    assert res[5][0] == "error" and "at t = 0.25" in res[5][1]
    res = _same_native(fmus("Rejecting", v), lambda do_step, update, s, out: [
        out.append(do_step(0.1 * i, 0.2)) for i in range(2)], params={"h_max": 0.1})
    assert res[0] is False

    def after_terminate(do_step, update, s, out):
        out.append(do_step(0.0, 0.1))
        s.terminate()
        s._fmi_state = "step"  # (pretend: the next set fails inside the FMU)
        out.append(do_step(0.1, 0.1))

    res = _same_native(fmus("Dahlquist", v), after_terminate)
    assert res[1][0] == "error", res


def test_native_calls_only_for_the_plain_one_call_path(fmus):
    """No native calls where the step is not exactly the one-call plan: the Python path,
    converters (Gain's Integer / Int32 output), String buffers (Feedthrough), a do_step
    replaced on the instance."""
    def made(name, v, **kw):
        s = FmuSlave("s", fmus(name, v))
        for k, val in kw.items():
            setattr(s, k, val)
        s.setup_experiment(0.0, 1.0)
        s.enter_initialization_mode()
        s.exit_initialization_mode()
        got = s.native_calls()
        s.free()
        return got

    assert made("Dahlquist", "2.0") is not None and made("Dahlquist", "3.0") is not None
    assert made("Dahlquist", "2.0", one_call_step=False) is None
    assert made("Gain", "2.0") is None and made("Gain", "3.0") is None  # converters
    assert made("Feedthrough", "2.0") is None  # String ports: the Python path
    assert made("Dahlquist", "2.0", do_step=lambda t, h: True) is None
