"""FmuSlave on the C test FMUs (fmus/testfmus, FMI 2.0 and 3.0), against closed forms."""

from __future__ import annotations

import importlib.util
import math
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from onorbit_cosim.cosim.fmu import FmuSlave
from onorbit_cosim.cosim.fmu_description import describe_fmu
from onorbit_cosim.cosim.slave import SlaveError

ROOT = Path(__file__).resolve().parents[2]
VERSIONS = ("2.0", "3.0")


def _fmu_build_module():
    if "onorbit_fmus_build" not in sys.modules:
        spec = importlib.util.spec_from_file_location("onorbit_fmus_build",
                                                      ROOT / "fmus" / "build.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules["onorbit_fmus_build"] = mod
        spec.loader.exec_module(mod)
    return sys.modules["onorbit_fmus_build"]


@pytest.fixture(scope="module")
def fmus():
    """name, version -> path; built by `make fmus` (reused here when up to date)."""
    build = _fmu_build_module()
    out = ROOT / "build" / "fmus"
    for name in ("Dahlquist", "MassSpring", "Gain", "FailAt", "Rejecting"):
        build.build_all(out, only=name, verbose=False)
    return lambda name, v: build.fmu_path(name, v, out)


def start(slave: FmuSlave, t0=0.0, t1=10.0, inputs=None) -> FmuSlave:
    slave.setup_experiment(t0, t1)
    slave.enter_initialization_mode()
    if inputs:
        slave.set_start_values(inputs)
    slave.exit_initialization_mode()
    return slave


def run(slave: FmuSlave, h: float, n: int, t0: float = 0.0) -> float:
    for i in range(n):
        assert slave.do_step(t0 + i * h, h)
    return t0 + n * h


def rk4_amplification(z: float) -> float:
    """Exact one-step factor of classical RK4 on x' = k x (z = k h)."""
    return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24


@pytest.mark.parametrize("v", VERSIONS)
def test_dahlquist_is_rk4(fmus, v):
    k, h, n = -2.0, 0.05, 20
    s = start(FmuSlave("d", fmus("Dahlquist", v), k=k, x0=1.0))
    assert s.y["x"][0] == 1.0
    run(s, h, n)
    # the FMU is RK4 with the input held: x_N = R(kh)^N exactly (up to rounding)
    assert s.y["x"][0] == pytest.approx(rk4_amplification(k * h) ** n, rel=1e-13)
    # and fourth-order accurate against exp(k t): halving h divides the error by ~16
    errs = []
    for hh in (0.1, 0.05):
        s2 = start(FmuSlave("d", fmus("Dahlquist", v), k=k))
        run(s2, hh, round(1.0 / hh))
        errs.append(abs(s2.y["x"][0] - math.exp(k)))
    assert math.log2(errs[0] / errs[1]) == pytest.approx(4.0, abs=0.15)
    s.terminate()
    s.free()


@pytest.mark.parametrize("v", VERSIONS)
def test_dahlquist_constant_input(fmus, v):
    k, c, x0 = -1.5, 0.7, 2.0
    s = start(FmuSlave("d", fmus("Dahlquist", v), k=k, x0=x0), inputs={"u": c})
    t = run(s, 0.01, 100)
    exact = (x0 + c / k) * math.exp(k * t) - c / k
    assert s.y["x"][0] == pytest.approx(exact, abs=1e-9)  # RK4 at h = 0.01: ~1e-10


@pytest.mark.parametrize("v", VERSIONS)
def test_ports_units_and_parameters(fmus, v):
    s = FmuSlave("ms", fmus("MassSpring", v))
    ports = {p.name: p for p in s.port_list()}
    assert {n for n, p in ports.items() if p.causality == "input"} == {"F", "x_c", "v_c"}
    assert ports["x"].unit == "m" and ports["v"].unit == "m/s" and ports["F"].unit == "N"
    assert ports["F_c"].depends_on == ("v_c", "x_c")
    assert ports["x"].depends_on == ()
    assert {p.name for p in s.parameter_list()} == {"m", "k", "c", "k_c", "d_c", "x0", "v0"}
    assert {p.name: p.unit for p in s.parameter_list()}["k"] == "N/m"
    assert s.can_get_set_state
    # canInterpolateInputs exists in FMI 2 co-simulation only
    assert s.can_interpolate_inputs is (v == "2.0")


@pytest.mark.parametrize("v", VERSIONS)
def test_mass_spring_coupling_force_feedthrough(fmus, v):
    k_c, d_c, x0, v0 = 40.0, 3.0, 0.2, -0.5
    s = start(FmuSlave("b", fmus("MassSpring", v), k_c=k_c, d_c=d_c, x0=x0, v0=v0))
    s.u["x_c"][0], s.u["v_c"][0] = 0.05, 0.7
    s.update_outputs(0.0)
    assert s.y["F_c"][0] == pytest.approx(k_c * (x0 - 0.05) + d_c * (v0 - 0.7), rel=1e-15)


@pytest.mark.parametrize("v", VERSIONS)
def test_gain_vector_feedthrough_and_integer_boolean(fmus, v):
    s = FmuSlave("g", fmus("Gain", v), k=3.0)
    ports = {p.name: p for p in s.port_list()}
    # FMI 2: scalars u[1]..u[3]; FMI 3: one array variable with <Dimension start="3"/>
    assert ports["u"].size == 3 and ports["y"].size == 3
    assert ports["y"].depends_on == ("u",)
    assert ports["n_steps"].depends_on == ()
    start(s, inputs={"u": [1.0, 2.0, 3.0]})
    np.testing.assert_array_equal(s.y["y"], [3.0, 6.0, 9.0])
    s.u["u"][:] = [-1.0, 0.5, 4.0]
    s.update_outputs(0.0)  # direct feedthrough without advancing time
    np.testing.assert_array_equal(s.y["y"], [-3.0, 1.5, 12.0])
    assert s.y["n_steps"][0] == 0.0
    run(s, 0.1, 5)
    assert s.y["n_steps"][0] == 5.0  # an Integer/Int32 output, as float
    neg = start(FmuSlave("g", fmus("Gain", v), k=2.0, negate=True), inputs={"u": 1.0})
    np.testing.assert_array_equal(neg.y["y"], [-2.0, -2.0, -2.0])  # Boolean parameter


@pytest.mark.parametrize("v", VERSIONS)
def test_fail_at_raises_slave_error_with_time_and_log(fmus, v):
    path = fmus("FailAt", v)
    s = start(FmuSlave("f", path, t_fail=0.25))
    with pytest.raises(SlaveError) as err:
        run(s, 0.05, 100)
    msg = str(err.value)
    assert str(path) in msg and "'f'" in msg
    assert "at t = 0.25" in msg  # 5 * 0.05 is exactly 0.25 in binary floating point
    assert "deliberate failure" in msg  # the FMU's own log message
    assert s.y["y"][0] == pytest.approx(0.25)


@pytest.mark.parametrize("v", VERSIONS)
def test_rejecting_returns_false_and_keeps_state(fmus, v):
    s = start(FmuSlave("r", fmus("Rejecting", v), h_max=0.1, k=-1.0))
    run(s, 0.1, 3)
    x = s.y["x"][0]
    saved = s.get_state()
    assert s.do_step(0.3, 0.2) is False
    assert any("rejected" in m for m in s.log_messages)
    # FMI 2.0 4.2.4 / FMI 3.0 4.2: after a discarded step doStep is not allowed until a
    # saved state is restored (the strict wrappers refuse it, as the reference FMUs do)
    with pytest.raises(SlaveError, match="illegal call sequence"):
        s.do_step(0.3, 0.1)
    s.set_state(saved)
    assert s.do_step(0.3, 0.1)  # the retry from the restored state continues exactly
    assert s.y["x"][0] == pytest.approx(x * rk4_amplification(-0.1), rel=1e-15)


@pytest.mark.parametrize("v", VERSIONS)
@pytest.mark.parametrize("name", ["Dahlquist", "Rejecting", "MassSpring"])
def test_state_round_trip_is_bit_identical(fmus, v, name):
    params = {"MassSpring": dict(x0=1.0, c=0.3)}.get(name, {})
    s = start(FmuSlave("s", fmus(name, v), **params))
    t = run(s, 0.05, 10)
    saved = s.get_state()
    run(s, 0.05, 10, t)
    first = {k: a.copy() for k, a in s.y.items()}
    s.set_state(saved)
    run(s, 0.05, 10, t)
    for k in first:
        assert np.array_equal(s.y[k], first[k]), k
    # serialized states restore too (into the same instance)
    blob = s.serialize_state(saved)
    s.set_state(s.deserialize_state(blob))
    run(s, 0.05, 10, t)
    for k in first:
        assert np.array_equal(s.y[k], first[k]), k


def test_fail_at_cannot_save_state(fmus):
    s = start(FmuSlave("f", fmus("FailAt", "2.0")))
    assert not s.can_get_set_state
    with pytest.raises(SlaveError, match="cannot save"):
        s.get_state()


def test_input_derivatives_fmi2(fmus):
    """m x'' = -k x + F with a ramp F = a t: x = a (t - sin t) for m = k = 1, x(0) = v(0) = 0.
    With the ramp's derivative set (canInterpolateInputs) the FMU stays RK4-accurate; with
    the input held over each step it is only first order."""
    a, h, n = 0.5, 0.05, 40
    errors = {}
    for use_derivative in (True, False):
        s = start(FmuSlave("m", fmus("MassSpring", "2.0")))
        for i in range(n):
            t = i * h
            s.u["F"][0] = a * t
            s.du["F"][0] = a if use_derivative else 0.0
            assert s.do_step(t, h)
        t = n * h
        errors[use_derivative] = abs(s.y["x"][0] - a * (t - math.sin(t)))
    assert errors[True] < 1e-7
    assert errors[False] > 1e-3


@pytest.mark.parametrize("v", VERSIONS)
def test_bad_parameter_name_suggests(fmus, v):
    with pytest.raises(SlaveError, match=r"did you mean 'k'"):
        FmuSlave("d", fmus("Dahlquist", v), kk=1.0)
    with pytest.raises(SlaveError, match="no port 'xx'"):
        FmuSlave("d", fmus("Dahlquist", v)).port("xx")
    with pytest.raises(SlaveError, match="expected a finite real number"):
        FmuSlave("d", fmus("Dahlquist", v), k="fast")


def test_bad_files(tmp_path, fmus):
    missing = tmp_path / "nope.fmu"
    with pytest.raises(SlaveError, match="does not exist") as err:
        FmuSlave("x", missing)
    assert str(missing) in str(err.value)
    junk = tmp_path / "junk.fmu"
    junk.write_text("not a zip")
    with pytest.raises(SlaveError, match="cannot read the model description") as err:
        FmuSlave("x", junk)
    assert str(junk) in str(err.value)
    # a model-exchange-only FMU
    me = _rewrite_xml(fmus("Dahlquist", "2.0"), tmp_path / "me.fmu",
                      lambda x: x.replace("<CoSimulation", "<ModelExchange")
                      .replace("</CoSimulation>", "</ModelExchange>"))
    with pytest.raises(SlaveError, match="does not support co-simulation") as err:
        FmuSlave("x", me)
    assert str(me) in str(err.value)
    # an FMI version other than 2.0 / 3.0
    old = _rewrite_xml(fmus("Dahlquist", "2.0"), tmp_path / "old.fmu",
                       lambda x: x.replace('fmiVersion="2.0"', 'fmiVersion="1.0"'))
    with pytest.raises(SlaveError, match="FMI 2.0 and FMI 3.0") as err:
        FmuSlave("x", old)
    assert str(old) in str(err.value)


def _rewrite_xml(src: Path, dst: Path, fn) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = fn(data.decode()).encode()
            zout.writestr(info, data)
    return dst


def test_structured_names_any_base_and_matrices(tmp_path, fmus):
    """name[i] grouped and sorted by index (0- or 1-based), name[i,j] row-major."""
    rows = []
    names = ["A[1,0]", "A[0,1]", "A[1,1]", "A[0,0]", "b[2]", "b[0]", "b[1]"]
    for vr, nm in enumerate(names, start=100):
        rows.append(f'<ScalarVariable name="{nm}" valueReference="{vr}" causality="output" '
                    f'variability="continuous" initial="exact"><Real start="{vr}"/>'
                    "</ScalarVariable>")

    # appended after the existing variables, so ModelStructure indices stay valid
    fmu = _rewrite_xml(fmus("Dahlquist", "2.0"), tmp_path / "s.fmu",
                       lambda x: x.replace("</ModelVariables>",
                                           "".join(rows) + "</ModelVariables>"))
    s = FmuSlave("s", fmu)
    ports = {p.name: p for p in s.port_list()}
    assert ports["A"].size == 4 and ports["b"].size == 3
    vrs = [e.variable.valueReference for e in s._port_groups["A"].elements]
    assert vrs == [103, 101, 100, 102]  # A[0,0], A[0,1], A[1,0], A[1,1]
    assert [e.variable.name for e in s._port_groups["b"].elements] == ["b[0]", "b[1]", "b[2]"]
    text = describe_fmu(fmu)
    assert "A" in text and "output" in text


@pytest.mark.parametrize("v", VERSIONS)
def test_describe_fmu(fmus, v):
    text = describe_fmu(fmus("MassSpring", v))
    assert f"FMI {v}" in text
    line = next(ln for ln in text.splitlines() if ln.startswith("F_c "))
    assert "output" in line and " N " in line and "feedthrough from v_c, x_c" in line
    assert any(ln.startswith("k ") and "N/m" in ln for ln in text.splitlines())
    with pytest.raises(SlaveError, match="does not exist"):
        describe_fmu("no/such.fmu")


def test_fmi2_and_fmi3_side_by_side(fmus):
    """Both versions of one model in one process give the same numbers."""
    a = start(FmuSlave("a", fmus("MassSpring", "2.0"), x0=1.0, c=0.1))
    b = start(FmuSlave("b", fmus("MassSpring", "3.0"), x0=1.0, c=0.1))
    run(a, 0.01, 50)
    run(b, 0.01, 50)
    assert np.array_equal(a.y["x"], b.y["x"]) and np.array_equal(a.y["v"], b.y["v"])


def test_fmi2_log_messages_reach_their_own_slave(fmus):
    """fmpy's printf proxy for FMI 2 log messages keeps one process-wide target. With a
    callback per slave, every FMU's messages went to the slave made last, and once that
    slave was collected the next message called freed memory (a crash that depended on the
    garbage collector). Messages must reach the slave whose FMU logged them, whatever was
    made or collected since."""
    import gc

    a = start(FmuSlave("a", fmus("FailAt", "2.0"), t_fail=0.1))
    b = start(FmuSlave("b", fmus("FailAt", "2.0"), t_fail=0.1))
    c = start(FmuSlave("c", fmus("FailAt", "2.0"), t_fail=0.1))
    before_b = list(b.log_messages)
    assert a.do_step(0.0, 0.1)
    with pytest.raises(SlaveError):
        a.do_step(0.1, 0.1)
    assert any("t_fail" in m or "fail" in m.lower() for m in a.log_messages), a.log_messages
    assert b.log_messages == before_b and not c.log_messages
    c.free()
    del c
    gc.collect()
    assert b.do_step(0.0, 0.1)
    with pytest.raises(SlaveError):
        b.do_step(0.1, 0.1)  # logs after a later-made slave was freed and collected
    assert len(b.log_messages) > len(before_b)


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("one_call", [True, False])
def test_set_of_unchanged_values_keeps_outputs_right(fmus, version, one_call):
    """Our C FMUs keep their outputs valid across a set of the values they already hold
    (fmus/testfmus/common: a feedthrough refresh after a step then costs no evaluation),
    and recompute them when any value's bits change. Truth: the Gain FMU's closed form
    y = k u, bit for bit; -0.0 after +0.0 is the case an == comparison would miss (y keeps
    the sign of u)."""
    s = FmuSlave("g", fmus("Gain", version), k=1.5)
    s.one_call_step = one_call
    start(s)
    cases = ([0.0, 2.0, np.nan], [0.0, 2.0, np.nan], [-0.0, 2.0, np.nan],
             [-0.0, 2.0, np.nan], [0.0, -3.0, 1e-300], [0.0, -3.0, 1e-300])
    for t, u in enumerate(cases):
        s.u["u"][:] = u
        s.update_outputs(float(t))
        want = 1.5 * np.array(u)
        assert s.y["y"].tobytes() == want.tobytes(), (t, u, s.y["y"])
        s.do_step(float(t), 1.0)  # a step in between, as a master makes
        assert s.y["y"].tobytes() == want.tobytes(), (t, u, s.y["y"])
    s.terminate()
    s.free()
