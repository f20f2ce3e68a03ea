"""The compiled multi-rate loop (``Master._run_planned``) against the general loop.

The general loop (histories, locate, deferred refreshes) is the reference: the other tests
of ``test_master.py`` check it against closed forms. The compiled plan must make the same
slave calls, in the same order, with the same input values, and record the same samples:
every ``do_step`` / ``update_outputs`` call is logged with its arguments and the bytes of
all inputs, every recorder sample with the bytes of all outputs, and the two logs must be
equal. The wirings are random (fixed seeds): integrators, gains, sums, linear systems
whose state feeds their own input (a feedthrough slave that is its own source), sources
slower than their readers (the plan's copy of the previous output), slaves that reject a
step, ask to end the run or output NaN, Jacobi and Gauss-Seidel, start times 0 and not.
"""

from __future__ import annotations

import random
import warnings

import numpy as np
import pytest

from onorbit_cosim.cosim import master as M
from onorbit_cosim.cosim import master_loop
from onorbit_cosim.cosim.graph import Connection
from onorbit_cosim.cosim.library import Constant, Gain, Integrator, LinearSystem, Sine, Sum
from onorbit_cosim.cosim.slave import Port, Slave


class _Ender(Integrator):
    type_name = "test_ender"

    def step(self, t, h):
        r = super().step(t, h)
        if t + h >= self.end_at - 1e-12:
            self.terminate_requested = True
            self.terminated_at = t + 0.5 * h
        return r


class _Rejector(Gain):
    type_name = "test_rejector"

    def step(self, t, h):
        super().step(t, h)
        return t < 0.04


class _Nan(Gain):
    type_name = "test_nan"

    def output(self, t):
        super().output(t)
        if t > 0.031:
            self.y["y"][0] = float("nan")


class _HoldingIntegrator(Integrator):
    """An integrator that cannot interpolate its inputs (it gets the midpoint value)."""
    type_name = "test_holding_integrator"
    can_interpolate_inputs = False


INPUTS = {"big": ["u"], "hint": ["u"], "int": ["u"], "gain": ["u"], "sum": ["u1", "u2"],
          "lsys": ["u"], "ender": ["u"], "rejector": ["u"], "nan": ["u"]}


def _wiring(seed: int, special: list[str]):
    rng = random.Random(seed)
    slaves, kinds = {}, {}
    for i in range(rng.randint(2, 6)):
        k = rng.choice(["int", "int", "gain", "sum", "sine", "const", "lsys"] + special)
        n = f"s{i}"
        kinds[n] = k
        slaves[n] = {
            "int": lambda n: Integrator(n, k=rng.uniform(-1, 1), x0=[rng.uniform(-1, 1)]),
            "gain": lambda n: Gain(n, k=rng.uniform(-2, 2)),
            "sum": lambda n: Sum(n, weights=[rng.uniform(-1, 1), rng.uniform(-1, 1)]),
            "sine": lambda n: Sine(n),
            "const": lambda n: Constant(n, value=[rng.uniform(-1, 1)]),
            "lsys": lambda n: LinearSystem(n, A=[[-0.5]], B=[[1.0]], C=[[1.0]],
                                           D=[[rng.choice([0.0, 0.7])]], x0=[0.3]),
            "ender": lambda n: _Ender(n, k=0.5, x0=[0.2]),
            "rejector": lambda n: _Rejector(n, k=0.5),
            "nan": lambda n: _Nan(n, k=0.5),
            "hint": lambda n: _HoldingIntegrator(n, k=rng.uniform(-1, 1), x0=[0.4]),
            "big": lambda n: Gain(n, k=rng.choice([1e300, -1e300])),  # overflows: inf
        }[k](n)
        if k == "ender":
            slaves[n].end_at = rng.choice([0.013, 0.05])
    names = list(slaves)
    conns = []
    for n in names:
        for p in INPUTS.get(kinds[n], []):
            src = rng.choice(names)
            port = "x" if kinds[src] == "lsys" and rng.random() < 0.6 else "y"
            conns.append(Connection(src, port, n, p))
    opts = dict(algorithm=rng.choice(["jacobi", "gauss-seidel"]),
                start_time=rng.choice([0.0, 0.5, 0.0003]),
                slave_steps={n: rng.choice([1, 1, 2, 3, 5, 10]) * 1e-3 for n in names},
                nonfinite=rng.choice(["error", "warn"]))
    return slaves, conns, opts


def _log(make, planned: bool, native: bool = True):
    """The call log of one run (``make()``: slaves, connections, master options), and
    whether the plan ran (``m.loop``: which loop; ``multi-rate C`` where its ticks ran in
    ``master_loop.c``). ``planned`` False: every compiled loop is turned off (the general
    loop runs); ``native`` False: the multi-rate plan runs its Python loop."""
    slaves, conns, kw = make()
    try:
        m = M.Master(slaves, conns, M.MasterOptions(step=1e-3, **kw))
        with warnings.catch_warnings():  # (overflows at t0: the same in both runs)
            warnings.simplefilter("ignore")
            m.initialize()
    except M.MasterError:  # an algebraic loop: not this test's subject
        return None
    log = []

    def values(arrays):
        return np.concatenate([a.ravel() for a in arrays]).tobytes() if arrays else b""

    for n, s in slaves.items():
        def do_step(t, h, n=n, s=s, f=s.do_step):
            log.append(("do_step", n, t, h, values(list(s.u.values()))))
            return f(t, h)

        def update(t, n=n, s=s, f=s.update_outputs):
            log.append(("update_outputs", n, t, values(list(s.u.values()))))
            return f(t)

        s.do_step, s.update_outputs = do_step, update

    class Recorder:
        def sample(self, n, tick, t):
            log.append(("sample", n, tick, t, values(list(slaves[n].y.values()))))

    build = M._MultiRatePlan.build
    m.native_ticks = native
    if not planned:
        M._MultiRatePlan.build = classmethod(lambda cls, *a: None)
        m._single_rate_plan = lambda *a: None
        m._extrapolated_plan = lambda *a: None
    error = None
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            m.run(recorder=Recorder())
        log += [("warning", str(w.message)) for w in caught]
    except M.RunError as e:
        error = str(e)
    finally:
        M._MultiRatePlan.build = build
    st = m.stats
    loop = m.loop + (" C" if getattr(m, "native", False) else "")
    return (log, st.steps, st.simulated_time, st.ended_by, st.ended_at, st.status,
            error), loop


@pytest.mark.parametrize("special, span", [
    ([], 0.1), ([], 0.4), (["ender", "rejector"], 0.1), (["nan"], 0.1)])
def test_plan_makes_the_general_loops_calls(special, span):
    """The plan's ticks in C (``master_loop.c``) and in Python, each against the general
    loop."""
    ran = {"multi-rate C": 0, "multi-rate": 0}
    for seed in range(12):
        def make(seed=seed):
            slaves, conns, kw = _wiring(seed, special)
            kw["stop_time"] = round(kw["start_time"] + span, 9)
            return slaves, conns, kw

        ref = _log(make, planned=False)
        if ref is None:
            continue
        for native in (True, False):
            got, loop = _log(make, planned=True, native=native)
            assert got == ref[0], f"seed {seed}, {loop}"
            ran[loop] = ran.get(loop, 0) + 1
    # the multi-rate wirings took the plan, in C (where a compiler is: CI has one) and not
    assert ran["multi-rate"] >= 6, ran
    assert ran["multi-rate C"] >= 6 or master_loop.tick_function() is None, ran


@pytest.mark.parametrize("special, span", [
    (["hint", "lsys"], 0.1), (["hint"], 0.4), (["ender", "rejector"], 0.1),
    (["nan", "big"], 0.1)])
def test_extrapolated_plan_makes_the_general_loops_calls(special, span):
    """The multi-rate plan with first-order extrapolation (histories and lines in C,
    ``_MultiRatePlan.native1``) against the general loop: lines through the samples of
    sources faster and slower than their readers, at the midpoint for holding slaves, at t
    with the slope for interpolating ones, deferred refreshes, re-reads after a
    Gauss-Seidel feedthrough step; overflowing lines (numpy's warnings) and typed links."""
    ran = 0
    for seed in range(24):
        def make(seed=seed):
            slaves, conns, kw = _wiring(300 + seed, special)
            kw["extrapolation"] = 1
            kw["stop_time"] = round(kw["start_time"] + span, 9)
            return slaves, conns, kw

        ref = _log(make, planned=False)
        if ref is None:
            continue
        got, loop = _log(make, planned=True)
        assert got == ref[0], f"seed {seed}, {loop}"
        ran += loop == "multi-rate C"
    assert ran >= 5 or master_loop.tick_function() is None, ran


@pytest.mark.parametrize("special", [[], ["ender", "rejector"], ["nan", "big"]])
def test_held_single_rate_loop_makes_the_general_loops_calls(special):
    """The compiled single-rate loop with held inputs (``Master._run_single_rate``), its
    ticks in C (``master_loop.c``) and in Python, against the general loop."""
    ran: dict[str, int] = {}
    for seed in range(12):
        def make(seed=seed):
            slaves, conns, kw = _wiring(200 + seed, special + ["lsys"])
            step = random.Random(seed).choice([1, 2]) * 1e-3
            kw["slave_steps"] = {n: step for n in slaves}
            kw["algorithm"] = ("jacobi", "gauss-seidel")[seed % 2]
            kw["stop_time"] = round(kw["start_time"] + 0.05 + 1e-3 * (seed % 3), 9)
            return slaves, conns, kw

        ref = _log(make, planned=False)
        if ref is None:
            continue
        for native in (True, False):
            got, loop = _log(make, planned=True, native=native)
            assert got == ref[0], f"seed {seed}, {loop}"
            ran[loop] = ran.get(loop, 0) + 1
    assert ran.get("held", 0) >= 5, ran
    assert ran.get("held C", 0) >= 5 or master_loop.tick_function() is None, ran


@pytest.mark.parametrize("special", [[], ["ender", "rejector"], ["nan", "big"]])
def test_extrapolated_single_rate_loop_makes_the_general_loops_calls(special):
    """The compiled single-rate loop with first-order extrapolation
    (``Master._run_extrapolated``) against the general loop: every input value (lines
    through the last two samples, at the midpoint for holding slaves, at t with the slope
    for interpolating ones, re-read at t + h after a Gauss-Seidel feedthrough step),
    every record, warning and error the same, to the last bit."""
    ran: dict[tuple[str, str], int] = {}
    for seed in range(22):
        def make(seed=seed):
            slaves, conns, kw = _wiring(100 + seed, special + ["hint", "lsys"])
            step = random.Random(seed).choice([1, 2]) * 1e-3
            kw["slave_steps"] = {n: step for n in slaves}
            kw["extrapolation"] = 1
            kw["algorithm"] = ("jacobi", "gauss-seidel")[seed % 2]
            kw["stop_time"] = round(kw["start_time"] + 0.05 + 1e-3 * (seed % 3), 9)
            return slaves, conns, kw

        ref = _log(make, planned=False)
        if ref is None:
            continue
        for native in (True, False):
            got, loop = _log(make, planned=True, native=native)
            assert got == ref[0], f"seed {seed}, {loop}"
            if loop.startswith("extrapolated"):
                ran[make()[2]["algorithm"], loop] = ran.get((make()[2]["algorithm"], loop),
                                                            0) + 1
    # both algorithms took the compiled loop, in C (where a compiler is) and in Python
    c = "" if master_loop.tick_function() is None else " C"
    for key in [(a, "extrapolated" + x) for a in ("jacobi", "gauss-seidel") for x in ("", c)]:
        assert ran.get(key, 0) >= 3, ran


class _Flip(Sine):
    """+-1e308, alternating every millisecond: the lines through its samples overflow."""
    type_name = "test_flip"

    def _value(self, t):
        return 1e308 if round(t * 1e3) % 2 else -1e308


class _Count(Slave):
    """Typed ports (held, never inter-/extrapolated): ``n`` (int64) counts the steps plus
    the input ``k`` (int64, here its own ``n``: a held self-link); ``m`` = 2 k + 1 depends
    directly on ``k`` (a feedthrough slave that is its own source); ``y`` = n / 2 (float)."""
    type_name = "test_count"

    def ports(self):
        return [Port("k", "input", 1, "1", "count in", type="int64"),
                Port("n", "output", 1, "1", "count", type="int64", depends_on=()),
                Port("m", "output", 1, "1", "2 k + 1", type="int64", depends_on=("k",)),
                Port("y", "output", 1, "1", "n / 2", depends_on=())]

    def output(self, t):
        self.y["m"][0] = 2 * self.u["k"][0] + 1

    def initialize(self, t0):
        self.output(t0)

    def step(self, t, h):
        self.y["n"][0] += 1 + self.u["k"][0] % 3
        self.y["y"][0] = 0.5 * self.y["n"][0]
        self.output(t + h)


@pytest.mark.parametrize("algorithm, multi", [("jacobi", False), ("gauss-seidel", False),
                                               ("jacobi", True), ("gauss-seidel", True)])
def test_extrapolated_loop_on_overflow_and_vectors(algorithm, multi):
    """Lines that overflow (numpy's warnings, in the same order), vector links (3-vectors
    through a feedthrough linear system that interpolates its inputs) and typed (held)
    links, one from a slave to itself, in the compiled extrapolating loop (single-rate) and
    the multi-rate plan with extrapolation 1, against the general loop."""
    def make():
        eye = np.eye(3).tolist()
        slaves = {"flip": _Flip("flip"), "g": Gain("g", k=2.0), "hold": _HoldingIntegrator(
            "hold", k=1.0), "int": Integrator("int", k=1.0),
            "c": Constant("c", value=[1.0, -2.0, 3.0]), "gv": Gain("gv", k=-1.5, size=3),
            "lv": LinearSystem("lv", A=(-0.5 * np.eye(3)).tolist(), B=eye, C=eye,
                               D=(0.5 * np.eye(3)).tolist(), x0=[0.1, 0.2, 0.3]),
            "gv2": Gain("gv2", k=0.5, size=3), "count": _Count("count"),
            "gc": Gain("gc", k=0.25)}
        conns = [Connection("flip", "y", "g", "u"), Connection("g", "y", "hold", "u"),
                 Connection("flip", "y", "int", "u"), Connection("c", "y", "gv", "u"),
                 Connection("gv", "y", "lv", "u"), Connection("lv", "y", "gv2", "u"),
                 Connection("count", "n", "count", "k"), Connection("count", "y", "gc", "u")]
        steps = {"int": 2e-3, "hold": 3e-3, "gv2": 2e-3, "gc": 5e-3} if multi else {}
        return slaves, conns, dict(algorithm=algorithm, extrapolation=1, stop_time=0.02,
                                   nonfinite="warn", slave_steps=steps)

    ref, _ = _log(make, planned=False)
    c = "" if master_loop.tick_function() is None else " C"
    for native in (True, False):
        got, loop = _log(make, planned=True, native=native)
        if multi:  # (the multi-rate plan with extrapolation 1: C only)
            assert loop == ("multi-rate C" if native and c else "general"), loop
        else:
            assert loop == "extrapolated" + (c if native else ""), loop
        assert got == ref
    # the lines' own warnings (numpy's, in the master), not only the slaves'
    assert any(e[0] == "warning" and e[1] == "overflow encountered in subtract"
               for e in ref[0])


def test_plan_repeats_the_hyperperiod_and_reads_previous_outputs():
    """A source at 3 ms read by a Jacobi reader at 2 ms, which at 4 ms needs the sample at
    3 ms while the source is at 6 ms already (the plan's copy of the output before the
    source's last step), and a long run: prologue, body x repeats, tail."""
    def make():
        slaves = {"slow": Integrator("slow", k=1.0, x0=[1.0]),
                  "fast": Gain("fast", k=2.0), "sink": Integrator("sink", k=-1.0)}
        conns = [Connection("slow", "y", "fast", "u"), Connection("fast", "y", "sink", "u"),
                 Connection("sink", "y", "slow", "u")]
        return slaves, conns, dict(algorithm="jacobi", stop_time=1.0,
                                   slave_steps={"slow": 3e-3, "fast": 2e-3})

    ref, _ = _log(make, planned=False)
    for native in (True, False):
        got, loop = _log(make, planned=True, native=native)
        assert loop.startswith("multi-rate") and got == ref
    slaves, conns, kw = make()
    m = M.Master(slaves, conns, M.MasterOptions(step=1e-3, **kw))
    m.initialize()
    m._finite = {}
    plan = M._MultiRatePlan.build(m, m.n_stop, False)
    assert plan is not None and plan.saves  # "slow" is kept one step back
    (_, _, _, prologue), (_, hyper, repeats, body), (_, _, _, tail) = plan.segments
    assert hyper == 6 and repeats > 100  # the 6-tick hyperperiod repeated
    assert len(body) == 6  # every tick of it is visited ("sink" steps at 1 ms)
    assert len(prologue) + repeats * len(body) + len(tail) == 1000


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_plan_ends_inside_the_repeated_body(algorithm):
    """A slave asks to end the run in the middle of a long run (a tick of the repeated
    hyperperiod: the refreshes still pending then are traced again for that tick), with
    feedthrough slaves whose refreshes are deferred, against the general loop."""
    def make():
        sink = _Ender("sink", k=-1.0, x0=[0.5])
        sink.end_at = 0.4005
        slaves = {"slow": Integrator("slow", k=1.0, x0=[1.0]), "fast": Gain("fast", k=2.0),
                  "sink": sink, "g": Gain("g", k=0.5)}
        conns = [Connection("slow", "y", "fast", "u"), Connection("fast", "y", "sink", "u"),
                 Connection("sink", "y", "slow", "u"), Connection("slow", "y", "g", "u")]
        return slaves, conns, dict(algorithm=algorithm, stop_time=1.0,
                                   slave_steps={"slow": 3e-3, "fast": 2e-3, "g": 5e-3})

    ref, _ = _log(make, planned=False)
    assert ref[3] == "sink"  # ended_by
    for native in (True, False):
        got, loop = _log(make, planned=True, native=native)
        assert loop.startswith("multi-rate") and got == ref, loop


def test_compiled_finite_check_flags_what_isfinite_flags():
    """``master_loop.c``'s finite test (op 6: the exponent bits of each double, OR-ed over a
    buffer without a branch) against ``np.isfinite`` on the doubles at the edges: both
    zeros, subnormals, the largest finite, +-inf, quiet and signalling NaNs with payloads
    and either sign, at every position of buffers of 1 to 9 numbers (the vector loop's
    tail), and one bad number in one of several buffers."""
    tick = master_loop.tick_function()
    assert tick is not None, master_loop.cbuild.reason("master_loop")  # gcc: make setup
    bits = np.array([0x7FF0000000000001, 0xFFF8000000000000, 0x7FF4000000000000,
                     0xFFFFFFFFFFFFFFFF, 0x7FEFFFFFFFFFFFFF, 0x0000000000000001,
                     0x800FFFFFFFFFFFFF, 0x8000000000000000, 0x3FF0000000000000,
                     0x7FF0000000000000, 0xFFF0000000000000], dtype=np.uint64)
    specials = bits.view(np.float64)
    assert (~np.isfinite(specials)).sum() == 6  # 4 NaNs, +-inf
    flagged = []

    def check_finite(names, tk):
        flagged.append(names)

    ctx = (None, {}, check_finite, False)

    def flags(*arrays) -> bool:
        spec = np.array([x for a in arrays for x in (a.__array_interface__["data"][0],
                                                     a.size)], dtype=np.uintp).tobytes()
        flagged.clear()
        assert tick(((6, "names", (spec,)),), (0.0,), 0, ctx) is None
        return bool(flagged)

    for n in range(1, 10):
        for pos in range(n):
            for x in specials:
                buf = np.full(n, 0.5)
                buf[pos] = x
                assert flags(buf) == (not np.isfinite(x)), (n, pos, x)
    good, bad = np.linspace(-1.0, 1.0, 13) * np.finfo(float).max, np.ones(5)  # all finite
    bad[3] = -np.inf
    assert not flags(good, good[:4]) and flags(good, bad) and flags(bad, good)


@pytest.mark.parametrize("sizes", [(3,), (40,), (3, 1), (2, 40)])
def test_inlined_finite_checks_agree_with_the_check(sizes):
    """The compiled loops' inlined NaN/inf test (``_finite_parts``) flags exactly the
    outputs ``np.isfinite`` flags, for every buffer layout a slave can have (one small or
    large contiguous buffer, two separate buffers as an FMU's Real and Integer outputs);
    a flag that finds nothing (finite numbers whose sum overflows) is dropped by
    ``find``, as for ``_FiniteCheck.ok``."""
    class Outputs:  # separate arrays: the _FiniteCheck's buffers
        y = {f"p{i}": np.zeros(n) for i, n in enumerate(sizes)}

    chk = M._FiniteCheck(Outputs())
    kind, a, b = M._finite_parts(chk)
    assert kind == (1 if sizes == (3,) else 2 if sizes == (40,) else 4 if sizes == (3, 1)
                    else 3)

    def inlined_ok():
        return (_isfinite(sum(a)) if kind == 1 else a(b) == 0.0 if kind == 2 else
                _isfinite(sum(a) + sum(b)) if kind == 4 else a())

    from math import isfinite as _isfinite

    rng = np.random.default_rng(len(sizes) * 7 + sizes[-1])
    for _ in range(60):
        for arr in Outputs.y.values():
            arr[...] = rng.uniform(-1, 1, arr.size)
            if rng.random() < 0.3:
                arr[rng.integers(arr.size)] = rng.choice([np.nan, np.inf, -np.inf, 1e308])
        truth = all(np.isfinite(arr).all() for arr in Outputs.y.values())
        with np.errstate(invalid="ignore"):  # 0 * inf in the dots
            flagged = not inlined_ok()
            assert flagged == (not chk.ok()) or (flagged and chk.find() is None)
        assert truth == (not flagged or chk.find() is None)


@pytest.mark.parametrize("part_rows, flush_seconds", [(None, None), (5, None), (None, 0.0)])
def test_plan_in_c_records_as_the_recorder_does(tmp_path, part_rows, flush_seconds):
    """The C loop makes ``Recorder.sample`` itself (``Recorder.skip_slot``: a sample in the
    bucket of the last one only keeps its time, a new one writes its row, a full part and
    a passed deadline flush): the part files and the final kept point of a run with a
    recording interval are those of the Python loop, which calls ``sample`` every time;
    also with parts of 5 rows, and with a flush at every row."""
    import pyarrow.parquet as pq

    from onorbit_cosim.cosim.results import Recorder

    ran = 0
    for seed in range(8):
        tables = []
        for native in (True, False):
            slaves, conns, kw = _wiring(seed, [])
            kw["slave_steps"][next(iter(slaves))] = 3e-3  # (multi-rate in any case)
            kw["slave_steps"][list(slaves)[-1]] = 1e-3
            kw["stop_time"] = round(kw["start_time"] + 0.051, 9)  # (not on the 4-tick grid)
            m = M.Master(slaves, conns, M.MasterOptions(step=1e-3, **kw))
            m.native_ticks = native
            try:
                m.initialize()
            except M.MasterError:
                break
            out = tmp_path / f"{seed}{native}"
            rec = Recorder(out, slaves, [(n, p) for n, s in slaves.items() for p in s.y],
                           interval_ticks=4, flush_seconds=flush_seconds)
            rec.open()
            for g in rec.groups.values():
                g.rows_per_part = part_rows or g.rows_per_part
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    m.run(recorder=rec)
                except M.RunError:
                    pass
            rec.close()
            assert m.loop == "multi-rate" and m.native == native
            tables.append({(f.parent.name, f.name): pq.read_table(f).to_pydict()
                           for f in sorted(out.glob("signals/*/part-*.parquet"))})
        if tables:
            assert tables[0] == tables[1], f"seed {seed}"
            ran += 1
    assert ran >= 4


def test_tick_helper_compiled_into_the_cache_or_absent(tmp_path, monkeypatch):
    """``master_loop.c`` is compiled into $ONORBIT_COSIM_CACHE on first use (this machine
    and CI have a C compiler and the Python headers, so the tests above ran the C loops);
    with ONORBIT_COSIM_NO_COMPILE there is none and the compiled loops run in Python."""
    monkeypatch.setattr(master_loop, "_TICK", master_loop._UNSET)
    monkeypatch.setenv("ONORBIT_COSIM_CACHE", str(tmp_path))
    assert master_loop.tick_function() is not None
    assert [p.name[:12] for p in tmp_path.iterdir()] == ["master_loop_"]
    monkeypatch.setattr(master_loop, "_TICK", master_loop._UNSET)
    monkeypatch.setenv("ONORBIT_COSIM_NO_COMPILE", "1")
    assert master_loop.tick_function() is None
    m = M.Master({"a": Integrator("a", k=-1.0, x0=[1.0]), "b": Gain("b", k=2.0)},
                 [Connection("a", "y", "b", "u")],
                 M.MasterOptions(step=1e-3, stop_time=0.01, slave_steps={"b": 2e-3}))
    m.run()
    assert m.loop == "multi-rate" and not m.native
    monkeypatch.setattr(master_loop, "_TICK", master_loop._UNSET)  # (found again later)


def test_plan_in_c_reports_progress_and_stops_as_the_python_loop():
    """The ticks of a repeated segment in one call into C (``master_loop.c``'s ``ticks``)
    return to Python for every progress report and stop at a requested stop
    (:meth:`Master.request_stop`, as a signal handler makes it) exactly where the plan's
    Python loop does: a report after every tick (``progress_interval=0``), the stop asked
    for in the report at a chosen tick, :class:`RunInterrupted` at the next tick, the same
    reported times and tick counts, the same message and simulated time."""
    def one(native: bool, stop_at: int):
        slaves, conns, kw = _wiring(3, [])
        kw["stop_time"] = round(kw["start_time"] + 0.05, 9)
        m = M.Master(slaves, conns, M.MasterOptions(step=1e-3, **kw))
        m.native_ticks = native
        seen = []

        def progress(t, stats):
            seen.append((t, stats.simulated_time, dict(stats.steps)))
            if len(seen) == stop_at:
                m.request_stop("asked by the test")

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                m.run(progress=progress, progress_interval=0.0)
                error = None
            except M.RunInterrupted as e:
                error = (str(e), e.time)
        return seen, error, m._tick, m.stats.simulated_time, m.loop, getattr(m, "native", 0)

    for stop_at in (7, 10**6):  # inside a segment; not at all (the run's end)
        py, c = one(False, stop_at), one(True, stop_at)
        assert c[4] == "multi-rate" and c[5] is True and py[5] is False
        assert c[:4] == py[:4]
        assert len(py[0]) >= (7 if stop_at == 7 else 40)
        assert (py[1] is not None and "asked by the test at t = " in py[1][0]) == (stop_at == 7)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_fmu_slaves_called_natively_as_through_their_methods(algorithm):
    """The compiled ticks call the FMU slaves' one-call steps and updates in C
    (``Master.native_slave_calls``: operations 12 and 13, ``FmuSlave.native_calls``)
    instead of through their Python methods: the same records of every slave at every
    tick, the same steps and simulated time; an FMU error mid-run (FailAt) the same
    RunError; a discarded step (Rejecting) the same rejection."""
    from onorbit_cosim.cosim.fmu import FmuSlave

    from .test_fmu import ROOT, _fmu_build_module

    build = _fmu_build_module()
    out = ROOT / "build" / "fmus"
    for name in ("Dahlquist", "MassSpring", "FailAt", "Rejecting"):
        build.build_all(out, only=name, verbose=False)

    def fmu(name, v, key, **p):
        return FmuSlave(key, build.fmu_path(name, v, out), **p)

    def one(native: bool, v: str, last: str, **p):
        # two coupled mass-springs (the second's F_c a feedthrough of its x_c, v_c), a
        # Dahlquist and a last FMU on their own, at three rates
        slaves = {"ms1": fmu("MassSpring", v, "ms1"), "ms2": fmu("MassSpring", v, "ms2", x0=0.2),
                  "dahlquist": fmu("Dahlquist", v, "dahlquist"),
                  "last": fmu(last, v, "last", **p)}
        conns = [Connection("ms1", "x", "ms2", "x_c"), Connection("ms1", "v", "ms2", "v_c"),
                 Connection("ms2", "F_c", "ms1", "F")]
        m = M.Master(slaves, conns, M.MasterOptions(
            step=1e-3, stop_time=0.06, algorithm=algorithm,
            slave_steps={"ms2": 2e-3, "last": 3e-3}))
        m.native_slave_calls = native
        swapped = []
        orig = m._native_slave_ops
        m._native_slave_ops = lambda segs: swapped.append(orig(segs)) or swapped[-1]
        log = []

        class Recorder:
            def sample(self, n, tick, t):
                log.append((n, tick, t, b"".join(a.tobytes() for a in slaves[n].y.values())))

        error = None
        try:
            m.run(recorder=Recorder())
        except M.RunError as e:
            error = str(e)
        ops = {op[0] for segs in swapped for _, _, _, ticks in segs for _, o, _ in ticks
               for op in o}
        for s in slaves.values():
            s.free()
        return (log, dict(m.stats.steps), m.stats.simulated_time, error), ops, m.loop

    for v in ("2.0", "3.0"):
        for last, p in (("Dahlquist", {}), ("FailAt", {"t_fail": 0.03}),
                        ("Rejecting", {"h_max": 1e-3})):
            py, ops_py, loop = one(False, v, last, **p)
            c, ops_c, _ = one(True, v, last, **p)
            assert loop == "multi-rate" and {12, 13} <= ops_c, (loop, ops_c)
            assert not {12, 13} & ops_py
            assert c == py, (v, last)
            if last != "Dahlquist":
                assert py[3] is not None and (("at t = 0.03" in py[3]) if last == "FailAt"
                                              else "rejected" in py[3]), py[3]


def test_terminate_flag_is_the_attribute_and_stays_in_place():
    """``Slave.terminate_requested`` lives in the byte at ``terminate_flag``, which the
    compiled ticks read: set and cleared through the attribute, restored in place by the
    default ``set_state`` (the address the ticks hold stays valid) with its value."""
    s = Integrator("i")
    s.setup_experiment(0.0, 1.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    import ctypes

    flag = ctypes.c_ubyte.from_address(s.terminate_flag)
    assert s.terminate_requested is False and flag.value == 0
    saved = s.get_state()
    s.terminate_requested = True
    assert flag.value == 1 and s.terminate_requested is True
    address = s.terminate_flag
    s.set_state(saved)
    assert s.terminate_flag == address and flag.value == 0 and not s.terminate_requested
