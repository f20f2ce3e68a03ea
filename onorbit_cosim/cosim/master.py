"""Master algorithms: fixed-step Jacobi and Gauss-Seidel, multi-rate, extrapolation,
rollback and step-doubling adaptive stepping.

Time is kept as integer *ticks* of a base step (a :class:`fractions.Fraction` of a second),
so communication points, the stop time and multi-rate schedules are exact and no drift
accumulates: ``t = tick * base_step`` is evaluated once per point, correctly rounded.

Semantics of a communication interval ``[t, t + h]`` of slave ``s`` (FMI co-simulation):
the master sets ``s``'s inputs, calls ``do_step(t, h)``, and the outputs then hold the
values at ``t + h``. The value given to an input comes from the history of the source
output (its samples at the source's communication points):

- **Jacobi**: only samples at times <= t are used (every slave sees the past).
- **Gauss-Seidel**: slaves step in dependency order; samples up to ``t + h`` are used, so
  a slave sees what the slaves before it have just computed.
- **Extrapolation order 0**: the latest usable sample, held over the step.
- **Extrapolation order 1**: a line through the two latest samples (inter- or
  extrapolating). Slaves that can interpolate inputs (FMI ``canInterpolateInputs``) get
  the line's value at ``t`` and its slope in ``du``; the others get its value at the
  midpoint ``t + h/2``, which makes the held input second-order accurate.

Direct feedthrough (outputs that depend on inputs without a step, declared per output)
is refreshed at each communication point in dependency order; a cycle of such
dependencies is an algebraic loop: an error naming the cycle, or iterated to a fixed
point when ``algebraic_loops='iterate'``.

Rollback (``rollback=True``): before each communication interval the states of all
slaves are saved; if a slave rejects its step (``do_step`` returns False, FMI Discard),
all slaves are restored and the interval is redone as two half intervals (down to one
tick). Adaptive mode (``adaptive=True``): step doubling on every communication
interval, one step of H against two of H/2 from the same saved state; the relative
difference of all connected outputs is the error estimate; the step is accepted (the
two half steps are kept) if it is below 1, and H is halved or doubled in powers of two
of the base step between ``min_step`` and ``max_step``. Rollback and adaptive stepping
need every slave to save its state and all slaves on one rate.

A slave that asks to end the simulation (FMI ``terminateSimulation`` / ``fmi2Terminated``:
``Slave.terminate_requested`` after its ``do_step``) ends the run normally after the
communication interval in which it asked: every slave's point at the end of that interval
is recorded (the terminating slave's at the time it reached), ``RunStats.ended_by`` and
``ended_at`` name the slave and the time, and the status is ``ok``.

Ports that are not ``float64`` (``int64``, ``uint64``, ``string``, ``binary``) are carried
exactly: their histories keep their type and their inputs are always held (order 0), never
inter-/extrapolated.

Non-finite outputs: after every communication step the outputs of the slaves that stepped
are checked for NaN and inf (per contiguous output buffer one dot product with zeros, or
for up to 32 numbers their sum as Python floats: :class:`_FiniteCheck`). With
``nonfinite='error'`` (the default) the run stops with a :class:`RunError` naming the
slave, the port, the element and the time; with ``'warn'`` a :class:`NonFiniteWarning`
is issued once per slave and the run goes on.

Cost (issue 16): a single-rate run without rollback or adaptive stepping and with held
inputs (extrapolation 0, or typed ports) takes a compiled loop (``_run_single_rate``) that
copies inputs straight from the source outputs and keeps no histories: the same slave calls
with the same values, in the same order (see ``_single_rate_plan`` for why). A single-rate
run without rollback, adaptive stepping or algebraic loops with inputs extrapolated to order
1 (the scenario files' default) takes a compiled loop too (``_run_extrapolated``): each
source of a float link keeps its last two samples (``_Ring``), the lines the general loop
would draw through its history are drawn through them, with the same operations in the same
order (links of up to 8 numbers in Python floats, which are the same IEEE operations, while
every result is finite; numpy otherwise), so the inputs, records and warnings are the same to
the last bit (see ``_extrapolated_plan``). A multi-rate run with held inputs and without
algebraic loops (``algebraic_loops: iterate`` with a cycle), from a start time >= 0, takes
a compiled plan (``_MultiRatePlan``, run by ``_run_planned``): the schedule repeats with the
hyperperiod (the least common multiple of the slave steps), so the general loop is replayed
once without data (``_Trace``) and each visited tick compiled into the copies, slave calls,
records and finite checks it makes; again the same slave calls with the same values, in the
same order. A multi-rate run with inputs extrapolated to order 1 takes the plan too where
its ticks can run in C (below): the trace then reads as :meth:`_gather` and
:meth:`_gather_at` do (:meth:`_Trace._read1`: which samples, counted back from the newest,
each value or line comes from), and the plan keeps a copy of every history, pushed where
the general loop pushes, through whose samples C draws the same lines
(:meth:`_MultiRatePlan.native1`). Everything else (rollback, adaptive stepping, iterated
loops, a multi-rate run from a negative start time or with a hyperperiod of more than
33 000 base steps, a multi-rate run with extrapolation 1 without the C helper) runs the
general loop, in which a link copies a history row
only if the destination does not hold it already (row write stamps), and a deferred
multi-rate feedthrough refresh whose inputs did not change since the slave's own update at
that time is not repeated. ``Master.loop`` names the loop a run took (``held``,
``extrapolated``, ``multi-rate``, ``general``); ``benchmarks/bench_master.py`` prints the
overhead per slave-step of each.

The three compiled loops run each tick in one call into C (``master_loop.c``, compiled on
first use like ``fmu_step.c``: :mod:`.master_loop`): the tick is compiled once more into a
tuple of operations (copies as ``memmove`` of packed ``(destination, source, bytes)``
triples, slave calls, the extrapolating loop's rings and lines in C doubles with the same
operations in the same order, records, finite checks as one scan of the same buffers), so
that the Python interpreter runs a few lines per tick instead of per slave and link
(:class:`_Ops`, :meth:`_MultiRatePlan.native`, :meth:`Master._single_rate_ops`,
:meth:`Master._extrapolated_ops`). A line that is not finite is computed by the Python code
instead, for numpy's warnings; slave errors, rejected steps and ends come back to Python,
which raises or ends as the Python loops do. ``Master.native`` says whether a run's ticks ran
in C; ``native_ticks = False`` (or no C compiler, ``ONORBIT_COSIM_NO_COMPILE=1``) keeps the
Python loops, which make the same calls with the same values
(``tests/cosim/test_master_plan.py`` compares both with the general loop).

Stopping early: :meth:`Master.request_stop` (e.g. from a SIGINT/SIGTERM handler) makes the
run end at the next communication point with :class:`RunInterrupted`.
"""

from __future__ import annotations

import math
import time as _time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from fractions import Fraction

import numpy as np

from .graph import Connection, ConnectionGraph, GraphError
from .slave import Slave, SlaveError

_isfinite = math.isfinite


class MasterError(Exception):
    """Bad master settings or wiring found before the run (user input)."""


class RunError(Exception):
    """A failure during the run (a slave raised or failed); records so far are kept."""

    def __init__(self, message: str, time: float | None = None, slave: str | None = None):
        super().__init__(message)
        self.time = time
        self.slave = slave


class RunInterrupted(RunError):
    """The run was asked to stop (SIGINT, SIGTERM) and ended at a communication point."""


class NonFiniteWarning(UserWarning):
    """A slave output became NaN or inf (``master.nonfinite: warn``)."""


# 0 * inf in the check below sets the FP "invalid" flag; the check reports it itself
warnings.filterwarnings("ignore", "invalid value encountered in dot", RuntimeWarning,
                        __name__)


class _FiniteCheck:
    """NaN/inf test of all float outputs of one slave in as few calls as possible: the
    outputs of Python slaves (and the Real outputs of an FMU) are views into one contiguous
    buffer. A large buffer is tested with one dot product against zeros (``0 * x`` is NaN
    exactly when ``x`` is NaN or inf); a small one (up to ``SMALL`` numbers) by summing its
    numbers as Python floats, read through a ``memoryview`` of it (no list made), which is
    cheaper than a numpy call there: the sum is NaN or inf if a number is, and an overflow
    of finite numbers only sends the run to :meth:`find`, which then finds nothing."""

    __slots__ = ("slave", "arrays", "checks", "small", "one", "dot")
    SMALL = 32

    def __init__(self, slave: Slave):
        self.slave = slave
        bases: dict[int, np.ndarray] = {}
        for a in slave.y.values():
            if a.dtype.kind != "f" or a.size == 0:
                continue
            b = a.base if isinstance(a.base, np.ndarray) else None
            use = b if (b is not None and b.ndim == 1 and b.dtype == np.float64
                        and b.flags.c_contiguous) else a
            bases[id(use)] = use
        self.arrays = list(bases.values())  # every number ok() tests (the C loop's check)
        small = [b for b in bases.values() if b.size <= self.SMALL and b.dtype == np.float64
                 and b.ndim == 1 and b.flags.c_contiguous]
        self.checks = [(b.dot, np.zeros(b.size)) for b in bases.values()
                       if not any(b is c for c in small)]
        self.small = [_float_view(b) for b in small]  # sum(view): the numbers as floats
        # the one small buffer when that is all: ok() is isfinite(sum(one)) (inlined by
        # the compiled loops, _finite_parts)
        self.one = self.small[0] if len(self.small) == 1 and not self.checks else None
        # the one large buffer when that is all: ok() is dot[0](dot[1]) == 0.0 (inlined)
        self.dot = self.checks[0] if len(self.checks) == 1 and not self.small else None

    def __bool__(self) -> bool:
        return bool(self.checks or self.small)

    def ok(self) -> bool:
        for view in self.small:
            if not _isfinite(sum(view)):
                return False
        for dot, zeros in self.checks:
            if dot(zeros) != 0.0:
                return False
        return True

    def find(self) -> tuple[str, int, float] | None:
        for name, a in self.slave.y.items():
            if a.dtype.kind == "f":
                bad = np.flatnonzero(~np.isfinite(a))
                if bad.size:
                    return name, int(bad[0]), float(a[bad[0]])
        return None


def _float_view(b: np.ndarray) -> memoryview:
    """A ``memoryview`` of a contiguous 1-D float64 array in the format ``'d'`` (iterated,
    it gives the numbers as Python floats); arrays on ctypes memory export ``'<d'``, which
    a memoryview cannot iterate: recast through bytes (still a view, no copy)."""
    view = memoryview(b)
    return view if view.format == "d" else view.cast("B").cast("d")


def _finite_parts(chk: _FiniteCheck | None) -> tuple:
    """``(kind, a, b)`` of a finite check, for the compiled loops to inline as
    :meth:`_FiniteCheck.ok` computes it: kind 1, its one small buffer's ``memoryview``
    (finite iff ``isfinite(sum(a))``); kind 2, its one large buffer's ``dot`` and zeros
    (finite iff ``a(b) == 0.0``); kind 4, its two small buffers' views (an FMU's Real
    and Integer outputs: finite iff ``isfinite(sum(a) + sum(b))``, which is not only
    when a sum is NaN or inf, or both overflow: then :meth:`Master._check_finite` finds
    nothing, as for one buffer); kind 3, ``ok`` itself; kind 0: no check."""
    if chk is None:
        return 0, None, None
    if chk.one is not None:
        return 1, chk.one, None
    if chk.dot is not None:
        return 2, chk.dot[0], chk.dot[1]
    if len(chk.small) == 2 and not chk.checks:
        return 4, chk.small[0], chk.small[1]
    return 3, chk.ok, None


def as_fraction(x: float | str | Fraction) -> Fraction:
    """Exact decimal reading of a step size: 0.001 -> 1/1000 (not the binary float)."""
    if isinstance(x, Fraction):
        return x
    if isinstance(x, str):
        return Fraction(x.strip())
    return Fraction(repr(float(x)))


def _setting(default=None, doc: str = "", *, scenario: str | None = None,
             default_factory=None, **bounds) -> object:
    """A master setting: its default and meaning, and where a scenario sets it.

    ``scenario``: the key under ``master:`` in a scenario file (``"adaptive.enabled"`` for a
    nested one; None: set by the scenario layer otherwise, e.g. from the slaves' ``step``).
    ``bounds``: ``gt`` / ``ge`` (numbers), ``choices`` (allowed values),
    ``scenario_default`` (a scenario's default where it differs from the engine's).
    The scenario schema (:class:`onorbit_cosim.scenario.schema.MasterSpec`) is generated
    from these fields: this dataclass is the one definition of the master settings."""
    meta = {"doc": doc, "scenario": scenario, **bounds}
    if default_factory is not None:
        return field(default_factory=default_factory, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass
class MasterOptions:
    """The master's settings (the one definition: the scenario's ``master:`` keys are
    generated from these fields, :func:`_setting`). Steps and times in seconds; floats are
    read as exact decimals (:func:`as_fraction`)."""

    algorithm: str = _setting(
        "gauss-seidel", "`jacobi` (all slaves see the past) or `gauss-seidel` (in dependency "
        "order)", scenario="algorithm", choices=("jacobi", "gauss-seidel"))
    step: float | Fraction = _setting(
        1e-3, "default communication step [s]", scenario="step", gt=0)
    base_step: float | Fraction | None = _setting(
        None, "tick of the integer time base [s]; default: gcd of all steps",
        scenario="base_step", gt=0)
    start_time: float = _setting(
        0.0, "simulation start time [s] (after the epoch)", scenario="start_time")
    stop_time: float = _setting(
        1.0, "stop time [s]; exact (integer ticks)", scenario="stop_time")
    slave_steps: dict[str, float | Fraction] = _setting(
        doc="communication step of each slave [s] that does not use `step` (a scenario's "
        "`slaves.<name>.step`)", default_factory=dict)
    # the bare engine keeps zero-order hold by default (its tests and chapter compare the
    # orders); scenarios default to first order
    extrapolation: int = _setting(
        0, "input extrapolation order, 0 or 1 (1: second-order coupling; the orbit chapter "
        "measures 5e-2 m (0) against 1e-5 m (1) of relative-motion error per orbit at 0.5 s "
        "steps)", scenario="extrapolation", choices=(0, 1), scenario_default=1)
    algebraic_loops: str = _setting(
        "error", "a cycle of direct-feedthrough dependencies is an `error`, or `iterate`d to "
        "a fixed point at each communication point", scenario="algebraic_loops",
        choices=("error", "iterate"))
    loop_tolerance: float = _setting(
        1e-10, "fixed-point tolerance (relative)", scenario="loop_tolerance", gt=0)
    loop_max_iterations: int = _setting(
        100, "fixed-point iteration limit", scenario="loop_max_iterations", ge=1)
    order: list[str] | None = _setting(
        None, "Gauss-Seidel tie-break order (a scenario's slave order)")
    rollback: bool = _setting(
        False, "save states before each step; redo rejected steps as two halves",
        scenario="rollback")
    adaptive: bool = _setting(False, "turn adaptive stepping on", scenario="adaptive.enabled")
    rtol: float = _setting(
        1e-6, "relative tolerance on connected outputs", scenario="adaptive.rtol", gt=0)
    atol: float = _setting(
        1e-9, "absolute tolerance on connected outputs", scenario="adaptive.atol", gt=0)
    min_step: float | Fraction | None = _setting(
        None, "smallest step [s]", scenario="adaptive.min_step", gt=0)
    max_step: float | Fraction | None = _setting(
        None, "largest step [s]", scenario="adaptive.max_step", gt=0)
    tolerance: float | None = _setting(
        None, "tolerance passed to every slave's setup_experiment", scenario="tolerance", gt=0)
    nonfinite: str = _setting(
        "error", "a NaN or inf in a slave output stops the run (`error`, exit 1, naming "
        "slave, port and time) or is reported once per slave (`warn`)", scenario="nonfinite",
        choices=("error", "warn"))


@dataclass
class RunStats:
    steps: dict[str, int] = field(default_factory=dict)
    rejected: int = 0
    loop_iterations: int = 0
    wall_time: float = 0.0
    simulated_time: float = 0.0
    status: str = "ok"
    message: str = ""
    ended_by: str | None = None  # slave that asked to end the simulation
    ended_at: float | None = None  # the time it reached
    nonfinite: list = field(default_factory=list)  # warnings: {slave, port, index, time}

    @property
    def real_time_factor(self) -> float:
        return self.simulated_time / self.wall_time if self.wall_time > 0 else math.inf


class _History:
    """The last samples (time, value) of one output, for inter-/extrapolation.

    A ring of ``depth`` rows: a push copies the output into the next row (no shifting), and
    the sample ``k`` steps back is row ``(head - k) % depth``. Times are Python floats (the
    scans compare scalars). ``rows`` are the ring's rows as views, so that every reader can
    keep fixed views into them (``_Link.src_rows``). ``stamps[i]`` numbers the writes
    into row ``i`` (unique in this history), so that a reader can tell whether the row it
    copied last has been written since (``_Link.seen``)."""

    __slots__ = ("arr", "depth", "buf", "rows", "times", "head", "n", "stamps", "writes")

    def __init__(self, arr: np.ndarray, depth: int = 3):
        self.arr = arr
        self.depth = depth
        self.buf = np.zeros((depth, arr.size), dtype=arr.dtype)
        self.rows = list(self.buf)
        self.times = [-math.inf] * depth
        self.head = 0
        self.n = 0
        self.stamps = [0] * depth
        self.writes = 0

    def push(self, t: float) -> None:
        t = float(t)
        head = self.head
        self.writes = w = self.writes + 1
        if self.n and self.times[head] == t:  # same time again (rollback / re-initialisation)
            self.rows[head][...] = self.arr
            self.stamps[head] = w
            return
        head = (head + 1) % self.depth
        self.rows[head][...] = self.arr
        self.stamps[head] = w
        self.times[head] = t
        self.head = head
        if self.n < self.depth:
            self.n += 1

    def discard_after(self, t: float) -> None:
        while self.n and self.times[self.head] > t:
            self.times[self.head] = -math.inf
            self.head = (self.head - 1) % self.depth
            self.n -= 1

    def locate(self, t_limit: float, order: int):
        """``(row a, row b or None)``: ``a`` the newest sample at or before ``t_limit``
        (the oldest if none is), ``b`` the one before it when ``order`` is 1 and there
        is one (the two points of the line through the samples)."""
        times, depth = self.times, self.depth
        lim = t_limit + 1e-15 * max(1.0, abs(t_limit))
        k, i = 0, self.head
        last = self.n - 1
        while k < last and times[i] > lim:
            k += 1
            i = (i - 1) % depth
        if order == 0 or k >= last:
            return i, None
        return i, (i - 1) % depth


class _Link:
    """One connection, compiled: source buffer slice -> destination buffer slice, with
    fixed views (the source slice of every history row, the destination slices)."""

    __slots__ = ("conn", "src", "dst", "hist", "src_rows", "src_now", "du_dst", "dd_dst",
                 "dd_zero", "held", "seen")

    def __init__(self, conn: Connection, slaves: Mapping[str, Slave], hist: _History):
        self.conn = conn
        self.src = conn.src
        self.dst = conn.dst
        src, dst = slaves[conn.src], slaves[conn.dst]
        sp, dp = src.port(conn.src_port), dst.port(conn.dst_port)
        s0, s1 = conn.src_slice or (0, sp.size)
        d0, d1 = conn.dst_slice or (0, dp.size)
        self.hist = hist
        self.src_rows = [row[s0:s1] for row in hist.rows]
        self.src_now = src.y[conn.src_port][s0:s1]
        self.du_dst = dst.u[conn.dst_port][d0:d1]
        self.dd_dst = dst.du[conn.dst_port][d0:d1]
        self.dd_zero = False  # whether dd_dst is known to be all zero
        self.held = hist.buf.dtype != np.float64  # typed values: always order 0
        if self.du_dst.dtype != hist.buf.dtype:
            raise MasterError(f"connection '{conn}': the value types differ "
                              f"({hist.buf.dtype} -> {self.du_dst.dtype})")
        # the history write (_History.stamps) the destination holds a copy of, or None when
        # it was written otherwise (current outputs, a line): a copy of the same row with
        # the same stamp would write the values it already holds
        self.seen: int | None = None

    def set_value(self, row: int) -> bool:
        """Destination = the source slice of history row ``row``, derivative 0; whether
        the destination had to be written (False: it held that row's values already)."""
        st = self.hist.stamps[row]
        if not self.dd_zero:
            self.dd_dst.fill(0.0)
            self.dd_zero = True
        if st != self.seen:
            self.du_dst[...] = self.src_rows[row]
            self.seen = st
            return True
        return False

    def zero_derivative(self) -> None:
        if not self.dd_zero:
            self.dd_dst.fill(0.0)
            self.dd_zero = True

    def line(self, a: int, b: int):
        """``(t_a, value at t_a, slope)`` of the source slice through history rows a, b."""
        times = self.hist.times
        ta, va = times[a], self.src_rows[a]
        return ta, va, (va - self.src_rows[b]) / (ta - times[b])


class _Ring:
    """The last two samples of one source output, for the compiled single-rate loop with
    first-order extrapolation (:meth:`Master._run_extrapolated`): what :class:`_History`
    keeps of it that a single-rate run reads (:meth:`_History.locate` finds the newest
    sample and the one before it there, see :meth:`Master._extrapolated_plan`). ``push``
    is :meth:`_History.push` (the same time again rewrites the newest row); ``n`` counts
    the samples up to 2."""

    __slots__ = ("arr", "rows", "views", "now", "times", "head", "n")

    def __init__(self, hist: _History):
        self.arr = hist.arr
        self.rows = list(np.zeros((2, hist.arr.size), dtype=hist.arr.dtype))
        # the rows as memoryviews of Python floats (the scalar links read them)
        self.views = [_float_view(row) for row in self.rows]
        try:  # the output as one too: a push copies memoryview to memoryview (cheaper)
            self.now = _float_view(hist.arr) if hist.arr.ndim == 1 else None
        except (TypeError, ValueError):
            self.now = None
        self.times = [-math.inf, -math.inf]
        self.head = 0
        self.n = 0
        k = min(hist.n, 2)  # the newest samples of the history, oldest first
        for j in range(k - 1, -1, -1):
            i = (hist.head - j) % hist.depth
            self.head = (k - 1 - j)
            self.rows[self.head][...] = hist.rows[i]
            self.times[self.head] = hist.times[i]
        self.n = k

    def push(self, t: float) -> None:
        head = self.head
        if not (self.n and self.times[head] == t):  # (else rewritten: as _History.push)
            head ^= 1
            self.times[head] = t
            self.head = head
            if self.n < 2:
                self.n += 1
        if self.now is not None:
            self.views[head][:] = self.now
        else:
            self.rows[head][...] = self.arr


def _span(a: np.ndarray):
    """``(base, start, stop)`` of a 1-D contiguous view into a 1-D contiguous buffer
    (``a`` is ``base[start:stop]``), else None."""
    b = a.base
    if (not isinstance(b, np.ndarray) or b.ndim != 1 or a.ndim != 1 or b.dtype != a.dtype
            or not (a.flags.c_contiguous and b.flags.c_contiguous) or a.size == 0):
        return None
    off, rem = divmod(a.__array_interface__["data"][0] - b.__array_interface__["data"][0],
                      a.itemsize)
    if rem or off < 0 or off + a.size > b.size:
        return None
    return b, off, off + a.size


class _PlanUnfit(Exception):
    """A multi-rate run the compiled plan cannot reproduce: the general loop runs it."""


class _Tick:
    """One visited tick of a multi-rate plan, symbolic (:class:`_Trace`) or compiled
    (:meth:`_MultiRatePlan.compile`): ``at`` the tick, ``settle`` the deferred
    feedthrough refreshes due there, ``pre`` the Jacobi gathers, ``steps`` the slave steps
    in order, ``after`` the bookkeeping per stepped slave, ``nxt`` the ticks to the next
    visited tick, ``final`` the refreshes at the stop tick (on the last tick only),
    ``ending`` what settles if a slave asks to end the run here."""

    __slots__ = ("at", "settle", "pre", "steps", "offs", "after", "nxt", "final", "ending",
                 "final_ops")

    def __init__(self, at: int):
        self.at = at
        self.settle = self.final = None
        self.pre: list = []
        self.steps: list = []
        self.offs: list = []
        self.after: list = []
        self.nxt = 0
        self.ending: list = []
        self.final_ops = None


class _Trace:
    """The general multi-rate loop (:meth:`Master.run`, :meth:`Master._interval`,
    :meth:`Master._refresh_feedthrough`, :meth:`Master._gather` and
    :meth:`Master._gather_at` for held inputs) replayed without data: each history is a
    ring of ``(tick, stamp, version)`` samples as :class:`_History` keeps them (the same
    depth, the same write stamps), each link remembers the stamp it copied last
    (``_Link.seen``), and each slave counts the changes of its outputs (``version``: +1 per
    ``do_step`` and per ``update_outputs``). Every copy the general loop makes is noted with
    where its value is at that moment: the source's current output (the sample's version
    is the output's) or the output before the source's last step (the
    :class:`_MultiRatePlan` keeps a copy of those); a read of anything older raises
    :class:`_PlanUnfit`. Times are ticks: :meth:`_MultiRatePlan.build` checks that the
    float times the general loop compares order exactly as the ticks do."""

    def __init__(self, m: Master, n_stop: int):
        self.m = m
        self.n_stop = n_stop
        self.jacobi = m.options.algorithm == "jacobi"
        # extrapolation 1: the reads are _Trace._read1's (lines through the rings), for a
        # plan that keeps the histories itself (_MultiRatePlan.native1)
        self.order1 = m.options.extrapolation == 1 and not all(lk.held for lk in m.links)
        self.held = [lk.held for lk in m.links]
        self.src_of = [lk.src for lk in m.links]
        self.into = {n: [i for i, lk in enumerate(m.links) if lk.dst == n] for n in m.slaves}
        depths = {h.depth for h in m.history.values()}
        if len(depths) > 1:
            raise _PlanUnfit("histories of different depths")
        self.depth = depths.pop() if depths else 3
        t0 = float(m.t0)
        # the state at the start of the run (see Master.initialize): one sample at t0
        self.writes: dict[str, int] = {}
        for (s, _), h in m.history.items():
            if h.n != 1 or h.times[h.head] != t0 or self.writes.get(s, h.writes) != h.writes:
                raise _PlanUnfit("histories not as initialize() leaves them")
            self.writes[s] = h.writes
        if any(lk.seen is not None for lk in m.links):
            raise _PlanUnfit("links not as initialize() leaves them")
        self.ring = {s: [(0, w, 0)] for s, w in self.writes.items()}
        self.ver = {n: 0 for n in m.slaves}
        self.saved: dict[str, int | None] = {n: None for n in m.slaves}
        self.seen: list[int | None] = [None] * len(m.links)
        self.upd = {n: (0 if m._updated_at.get(n) == t0 else None) for n in m.slaves}
        self.next_due = {n: 0 for n in m.slaves}
        self.pending: dict[int, list[str]] = {}
        self.tick = 0
        self.prev_reads: set[int] = set()  # links that read a source's previous output

    # ------------------------------------------------------------ histories
    def _push(self, s: str, tick: int) -> None:
        r = self.ring.get(s)
        if r is None:  # no history (nothing reads s)
            return
        w = self.writes[s] = self.writes[s] + 1
        if r[-1][0] == tick:  # the same time again: the newest row is rewritten
            r[-1] = (tick, w, self.ver[s])
            return
        r.append((tick, w, self.ver[s]))
        if len(r) > self.depth:
            del r[0]

    def _read1(self, n: str, limit: int, at: bool) -> list[tuple]:
        """Extrapolation 1: the reads of :meth:`Master._gather` (``at`` False, time limit
        ``limit``) or :meth:`Master._gather_at` (``at`` True, at ``limit``) of ``n``'s
        inputs, as ``(link, a, b, at, n)``: ``a`` (``b``) the sample the value (the line's
        second point) comes from, counted back from the newest sample of the source's
        history (``b`` None: the value of ``a``, held); the held reads of a sample the
        destination holds already are left out, as there."""
        out = []
        src_of, ring, seen, held = self.src_of, self.ring, self.seen, self.held
        for i in self.into[n]:
            r = ring[src_of[i]]
            last = len(r) - 1
            if r[last][0] <= limit and (held[i] or last == 0):
                k = last  # the newest sample, held
            else:
                k = last
                while k > 0 and r[k][0] > limit:
                    k -= 1
                if not held[i] and k > 0:  # a line through samples k and k - 1
                    seen[i] = None
                    out.append((i, last - k, last - k + 1, at, n))
                    continue
            stamp = r[k][1]
            if stamp == seen[i]:
                continue
            seen[i] = stamp
            out.append((i, last - k, None, at, n))
        return out

    def _read(self, n: str, limit: int, at: bool = False) -> list[tuple]:
        """The copies of a gather of ``n``'s inputs with time limit ``limit`` (the newest
        sample at or before it, else the oldest: _History.locate), skipping those whose
        destination holds that sample already: ``(link, from the previous output)``.
        Extrapolation 1: :meth:`_read1`'s reads."""
        if self.order1:
            return self._read1(n, limit, at)
        out = []
        src_of, ring, seen, ver = self.src_of, self.ring, self.seen, self.ver
        for i in self.into[n]:
            s = src_of[i]
            r = ring[s]
            k = len(r) - 1
            while k > 0 and r[k][0] > limit:
                k -= 1
            _, stamp, v = r[k]
            if stamp == seen[i]:
                continue
            seen[i] = stamp
            if v == ver[s]:
                out.append((i, False))
            elif v == self.saved[s]:
                out.append((i, True))
                self.prev_reads.add(i)
            else:
                raise _PlanUnfit(f"link {i} reads an older sample of {s!r}")
        return out

    def _settle(self, at: int):
        """Master.run's settle(at): the deferred refreshes of the feedthrough slaves whose
        interval ended at ``at`` (Master._refresh_feedthrough, from the histories)."""
        names = self.pending.pop(at, None)
        if not names:
            return None
        refresh = []
        for n in self.m.ft_order:
            if n not in names:
                continue
            copies = self._read(n, at, True)
            if not copies and self.upd[n] == at:
                refresh.append((n, copies, False))  # outputs already computed from these
                continue
            self.ver[n] += 1
            self.upd[n] = at
            self._push(n, at)
            refresh.append((n, copies, True))
        return refresh, list(names)

    # ------------------------------------------------------------------ loop
    def advance(self, what_if: bool = False) -> _Tick:
        """The visited tick ``self.tick`` (one pass of Master.run's loop); ``what_if``:
        with ``ending``, what settles if a slave asks to end the run there (else None:
        :meth:`_MultiRatePlan.ending` traces again for it, it is needed once at most)."""
        m = self.m
        tick = self.tick
        e = _Tick(tick)
        e.settle = self._settle(tick)
        due = [n for n in m.order if self.next_due[n] == tick]
        nt = {n: min(m.period[n], self.n_stop - tick) for n in due}
        if self.jacobi:
            for n in due:
                e.pre += self._read(n, tick)
        for n in due:
            end = tick + nt[n]
            copies = [] if self.jacobi else self._read(n, end)
            self.saved[n] = self.ver[n]
            self.ver[n] += 1
            self.upd[n] = None
            post, update = [], False
            if not self.jacobi:
                if n in m.ft_slaves:  # (no algebraic loops in a plan)
                    if n in m._reread:
                        post = self._read(n, end, True)
                    self.ver[n] += 1
                    self.upd[n] = end
                    update = True
                self._push(n, end)
            e.steps.append((n, copies, nt[n], post, update))
        if self.jacobi:
            for n in due:
                self._push(n, tick + nt[n])
        for n in due:
            self.next_due[n] = tick + nt[n]
            deferred = n in m.ft_slaves  # multi-rate: every feedthrough refresh deferred
            if deferred:
                self.pending.setdefault(self.next_due[n], []).append(n)
            e.after.append((n, deferred, nt[n]))
        self.tick = min(self.next_due.values())
        e.nxt = self.tick - tick
        e.ending = self._what_if_ending(tick) if what_if else None
        if self.tick >= self.n_stop:
            e.final = self._settle(self.tick)
        return e

    def _what_if_ending(self, tick: int) -> list:
        """The refreshes Master.run makes if a slave asks to end the run at this tick
        (every pending settle, in time order), ticks relative to ``tick``; the state is
        left as it was."""
        if not self.pending:
            return []
        state = ({s: list(r) for s, r in self.ring.items()}, dict(self.writes),
                 dict(self.ver), dict(self.saved), list(self.seen), dict(self.upd),
                 {k: list(v) for k, v in self.pending.items()})
        out = [(at - tick, self._settle(at)) for at in sorted(self.pending)]
        (self.ring, self.writes, self.ver, self.saved, self.seen, self.upd,
         self.pending) = state
        return out

    def key(self) -> tuple:
        """The state at ``self.tick``, relative to it: equal keys at two ticks one
        hyperperiod apart (and no shortened step) mean that every later hyperperiod makes
        the same calls and copies."""
        tick, ver = self.tick, self.ver
        rings = []
        for s in sorted(self.ring):
            rings.append(tuple((tk - tick, v - ver[s]) for tk, _, v in self.ring[s]))
        seen = []
        for i, st in enumerate(self.seen):
            r = self.ring[self.src_of[i]]
            seen.append(next((j for j, row in enumerate(r) if row[1] == st), None))
        return (tuple(rings), tuple(seen),
                tuple(None if self.saved[n] is None else self.saved[n] - ver[n]
                      for n in sorted(ver)),
                tuple(None if self.upd[n] is None else self.upd[n] - tick for n in sorted(ver)),
                tuple(self.next_due[n] - tick for n in sorted(ver)),
                tuple(sorted((k - tick, tuple(v)) for k, v in self.pending.items())))


class _MultiRatePlan:
    """The compiled schedule of a multi-rate run with held inputs (:meth:`Master._run_planned`).

    The schedule repeats with the hyperperiod ``L`` (the least common multiple of the slave
    periods, in ticks). :class:`_Trace` replays the general loop without data over a
    prologue, two hyperperiods and the end of the run; once the state one hyperperiod later
    is the same (relative to the tick), the hyperperiod is the repeating body. The run is
    then ``prologue, body x repeats, tail``, the tail shifted to end at the stop tick. Each
    visited tick is compiled into lists of ``(destination, source)`` array views, bound
    slave methods and finite checks; the copies the general loop skips (the destination
    holds the sample already) are not in the lists.

    ``prev``: for the sources some link reads one sample back (a slower source that has
    stepped past the reader's time), a copy of their outputs taken before each of their
    steps; the only state the plan keeps besides the slaves' own buffers."""

    K = 3  # hyperperiods of prologue tried before giving up on a repeating body
    MAX_TRACE = 200_000  # ticks replayed at most

    def __init__(self, segments, prev_saves, recording):
        # [(shift, stride, count, [_Tick])] in run order: the ticks run ``count`` times, at
        # ``shift``, ``shift + stride``, ...
        self.segments = segments
        self.saves = prev_saves  # slave -> [(copy, output)]
        # True / False: every slave's samples go to the recorder, or none; a set: the
        # slaves the recorder keeps (Recorder.records: the others' samples are dropped
        # there, so they are not handed over)
        self.recording = recording
        self.order1 = False  # extrapolation 1 (build: native1)

    def records(self, n: str) -> bool:
        rec = self.recording
        return rec if isinstance(rec, bool) else n in rec

    @classmethod
    def build(cls, m: Master, n_stop: int, recording,
              recorder=None) -> _MultiRatePlan | None:
        opt = m.options
        if m.single_rate or opt.adaptive or opt.rollback or not m.slaves or m.loop_slaves:
            return None
        order1 = opt.extrapolation != 0 and not all(lk.held for lk in m.links)
        # extrapolation 1: a plan of the C loop only (lines and histories in C: native1)
        if order1 and (_tick_function(m) is None or np.geterr()["under"] != "ignore"):
            return None
        # times as ticks: t + h (Gauss-Seidel) is the float of the end tick when t >= h >= 0
        # (Sterbenz), so from t0 >= 0 on only the first steps need a look; and one tick
        # must be far above _History.locate's tolerance of 1e-15 relative
        t0 = float(m.t0)
        periods = set(m.period.values())
        if t0 < 0 or float(m.tick) <= 1e-12 * max(1.0, abs(m.time(n_stop + max(periods)))):
            return None
        for p in periods:
            t1 = m.time(min(p, n_stop))
            if t0 + (t1 - t0) != t1:
                return None
        hyper = math.lcm(*periods)
        k_max = cls.K
        if n_stop >= (k_max + 3) * hyper:
            repeats = n_stop // hyper - (k_max + 2)
        else:
            repeats = 0
        n_trace = n_stop - repeats * hyper
        if n_trace > cls.MAX_TRACE:
            return None
        try:
            tr = _Trace(m, n_trace)
            entries, keys = [], {}
            k = None  # the first k with the same state at k and k + 1 hyperperiods
            while tr.tick < n_trace:
                j = tr.tick // hyper
                if repeats and k is None and tr.tick % hyper == 0 and j <= k_max + 1:
                    keys[j] = tr.key()
                    if j >= 2 and keys[j - 1] == keys[j]:
                        # found: the trace ends one hyperperiod (and the rest) after the
                        # body instead of k_max + 1 (every slave is due at this tick, and
                        # none of its steps so far reached the end of the run: the ticks
                        # traced are those of a trace to the shorter end)
                        k = j - 1
                        repeats += k_max - k
                        n_trace = tr.n_stop = n_stop - repeats * hyper
                entries.append(tr.advance())
        except _PlanUnfit:
            return None
        if repeats:
            if k is None:
                return None
            lo, hi = k * hyper, (k + 1) * hyper
            segments = [(0, hyper, 1, [e for e in entries if e.at < lo]),
                        (0, hyper, repeats + 1, [e for e in entries if lo <= e.at < hi]),
                        (repeats * hyper, hyper, 1, [e for e in entries if e.at >= hi])]
        else:
            segments = [(0, hyper, 1, entries)]
        plan = cls(segments, {}, recording)
        plan.n_trace = n_trace
        plan.order1 = order1
        if order1:
            plan.m, plan._finite = m, m._finite
            plan.segments1 = plan.native1(recorder)
            return plan if plan.segments1 is not None else None
        plan.compile(m, tr.prev_reads)
        return plan

    def ending(self, e: _Tick) -> list:
        """``e.ending``: the trace is replayed to ``e.at`` again (it is deterministic, and
        the compiled loop leaves the histories and links it starts from as they were)."""
        if e.ending is None:
            tr = _Trace(self.m, self.n_trace)
            while tr.tick < e.at:
                tr.advance()
            if tr.tick != e.at:
                raise RuntimeError(f"multi-rate plan: tick {e.at} not visited again")
            e.ending = tr.advance(what_if=True).ending
        return e.ending

    def compile(self, m: Master, prev_reads: set[int]) -> None:
        """The symbolic ticks into views and bound methods (in place)."""
        self.m = m
        links = m.links
        prev_of: dict[tuple[str, str], np.ndarray] = {}
        self.prev_view: dict[int, np.ndarray] = {}
        self._spans: dict[tuple[int, bool], tuple] = {}  # (link, prev) -> _link_span
        self._gathers: dict[tuple, list] = {}  # gather -> copies()
        for i in sorted(prev_reads):
            lk = links[i]
            key = (lk.src, lk.conn.src_port)
            buf = prev_of.get(key)
            if buf is None:
                buf = prev_of[key] = np.empty_like(m.history[key].arr)
                self.saves.setdefault(lk.src, []).append((buf, m.history[key].arr))
            s0, s1 = lk.conn.src_slice or (0, buf.size)
            self.prev_view[i] = buf[s0:s1]
        self._finite = m._finite
        for _, _, _, ticks in self.segments:
            for e in ticks:
                self._compile_tick(e)

    def copies(self, sym) -> list:
        """The ``(destination, source)`` views of one gather, neighbours merged: two
        copies whose destinations follow each other in one buffer and whose sources do so
        in one buffer too are one copy (the slaves' ports are views into one buffer per
        slave, so the links between two slaves in port order merge). The order of the
        copies of one gather does not matter: they write distinct inputs from outputs.
        The same gather (it repeats at every visited tick) gets the same list."""
        key = tuple(sym)
        got = self._gathers.get(key)
        if got is None:
            got = self._gathers[key] = self._merged(sym)
        return got

    def _merged(self, sym) -> list:
        spans = [self._link_span(i, prev) for i, prev in sym]
        if len(spans) < 2 or any(d is None or s_ is None for d, s_, _, _ in spans):
            return [(d, s_) for _, _, d, s_ in spans]
        spans.sort(key=lambda x: (id(x[0][0]), x[0][1]))
        out = []
        run = None  # [dst base, dst start, dst stop, src base, src start, src stop]
        for (db, d0, d1), (sb, s0, s1), _, _ in spans:
            if (run is not None and db is run[0] and sb is run[3] and d0 == run[2]
                    and s0 == run[5] and db.dtype == sb.dtype):
                run[2], run[5] = d1, s1
                continue
            if run is not None:
                out.append(run)
            run = [db, d0, d1, sb, s0, s1]
        out.append(run)
        return [(db[d0:d1], sb[s0:s1]) for db, d0, d1, sb, s0, s1 in out]

    def _link_span(self, i: int, prev: bool):
        """``(span of the destination, span of the source, destination, source)`` of link
        ``i``'s copy (from the source's previous output if ``prev``), computed once per
        link: the views are fixed (:func:`_span` costs tens of microseconds, and a plan
        compiles a few copies per slave and visited tick)."""
        key = (i, prev)
        got = self._spans.get(key)
        if got is None:
            lk = self.m.links[i]
            d, s_ = lk.du_dst, self.prev_view[i] if prev else lk.src_now
            got = self._spans[key] = (_span(d), _span(s_), d, s_)
        return got

    def check(self, n: str):
        """Slave ``n``'s finite check, inlined (:func:`_finite_parts`)."""
        return _finite_parts(self._finite.get(n))

    def settle(self, sym):
        """``(refreshes [(name, copies, update or None)], names to record, finite checks,
        names, the names of the checked slaves)``, or None where there is nothing to do. A
        refresh the general loop skips copies nothing and calls nothing: left out. Only the
        refreshed slaves' outputs are checked: the others have not changed since their check
        after their step."""
        if sym is None:
            return None
        refresh, names = sym
        slaves = self.m.slaves
        work = [(n, self.copies(c), slaves[n].update_outputs if upd else None)
                for n, c, upd in refresh if c or upd]
        checked = [n for n, _, upd in refresh if upd and self.check(n)[0]]
        checks = [self.check(n) for n in checked]
        record = [n for n in names if self.records(n)]
        if not (work or record or checks):
            return None
        return work, record, checks, names, checked

    # ------------------------------------------------ the tick in one call into C
    def native(self, recorder) -> list | None:
        """The segments with each tick's operations for ``master_loop.c``'s ``tick``
        (:meth:`Master._run_planned`): ``[(first, stride, count, [(tick, ops, offs)])]``,
        or None where a copy cannot be a ``memmove`` (:class:`_Ops`): then the Python loop
        runs the plan."""
        self._n = _Ops(self.m, recorder, self._finite)
        try:
            return [(first, stride, count, [(e, self._ops(e), e.offs) for e in ticks])
                    for first, stride, count, ticks in self.segments]
        except _PlanUnfit:
            return None

    # ------------------------------- extrapolation 1: histories and lines in C
    def native1(self, recorder) -> list | None:
        """The segments as :meth:`native` gives them, of a plan with extrapolation 1,
        from the symbolic ticks (:meth:`_Trace._read1`'s reads): the plan keeps a copy of
        every history (the same depth, rows and times; ``master_loop.c`` pushes where the
        general loop pushes) and each gather reads its samples there (op 11: held values,
        lines through two samples, as :meth:`Master._gather` and
        :meth:`Master._gather_at`); None where a buffer is not plain memory."""
        m = self.m
        self._n = nat = _Ops(m, recorder, self._finite)
        hists: dict[int, tuple] = {}  # id(_History) -> (meta, rows, spec)

        def ptr(a: np.ndarray) -> int:
            return a.__array_interface__["data"][0]

        def hist(h: _History):
            got = hists.get(id(h))
            if got is None:
                if (h.arr.dtype.hasobject or not h.arr.flags.c_contiguous
                        or h.arr.ndim != 1):
                    raise _PlanUnfit("a history of a buffer that is not plain memory")
                rows = h.buf.copy()
                meta = np.array([*h.times, h.head, h.n], dtype=np.float64)
                got = hists[id(h)] = (meta, rows, [ptr(meta), ptr(rows), ptr(h.arr),
                                                   rows.strides[0], h.depth], h)
            return got

        def push(names, at: int) -> list:
            specs, keep = [], []
            for n in names:
                for h in m.hist_of[n]:
                    got = hist(h)
                    specs += got[2]
                    keep.append(got)
            return [(10, np.array(specs, dtype=np.uint64).tobytes(), at, keep)] if specs else []

        interp = {n: bool(s_.can_interpolate_inputs) for n, s_ in m.slaves.items()}

        def fallback(lk, meta, rows, back, mode):
            h = lk.hist
            s0, s1 = lk.conn.src_slice or (0, h.arr.size)
            depth = h.depth
            du, dd = lk.du_dst, lk.dd_dst
            slope_in = mode == 0 and interp[lk.dst]

            def line(t, h_=None):  # (Master._gather / _gather_at, the same numpy operations)
                a = (int(meta[depth]) - back) % depth
                b = (a - 1) % depth
                ta = float(meta[a])
                va = rows[a][s0:s1]
                slope = (va - rows[b][s0:s1]) / (ta - float(meta[b]))
                if mode == 0 and not slope_in:
                    np.copyto(du, va + (t + 0.5 * h_ - ta) * slope)
                else:
                    np.copyto(du, va + (t - ta) * slope)
                if slope_in:
                    np.copyto(dd, slope)
                else:
                    dd.fill(0.0)
            return line

        def gather(reads, mode: int, at: int) -> list:
            specs, fbs = [], []
            for i, back, b, _, n in reads:
                lk = m.links[i]
                meta, rows, _, _ = hist(lk.hist)
                s0 = (lk.conn.src_slice or (0, 0))[0]
                du, dd = lk.du_dst, lk.dd_dst
                if not (du.flags.c_contiguous and du.flags.writeable and not du.dtype.hasobject
                        and dd.flags.c_contiguous and dd.flags.writeable
                        and not dd.dtype.hasobject and du.dtype == rows.dtype):
                    raise _PlanUnfit("an input that is not plain memory")
                line = b is not None
                specs += [int(line), ptr(du), ptr(dd), dd.nbytes, ptr(meta), ptr(rows),
                          rows.strides[0], lk.hist.depth, s0 * rows.itemsize,
                          du.size if line else du.nbytes, back,
                          int(mode == 0 and interp[n])]
                fbs.append(fallback(lk, meta, rows, back, mode) if line else None)
            if not specs:
                return []
            return [(11, np.array(specs, dtype=np.uint64).tobytes(), tuple(fbs), mode, at,
                     reads)]

        def settle_ops(sym, at: int) -> list:
            if sym is None:
                return []
            refresh, names = sym
            ops, checked = [], []
            for n, reads, upd in refresh:
                ops += gather(reads, 1, at)
                if upd:
                    ops.append((2, n, m.slaves[n].update_outputs, at))
                    ops += push([n], at)
                    if nat.check(n) is not None:
                        checked.append(n)
            ops += [(5, n, nat.rec[n], 0, at) for n in names if n in nat.rec]
            if checked:
                ops.append((6, tuple(names), tuple(nat.check(n) for n in checked)))
            return ops

        def tick_ops(e: _Tick) -> tuple:
            offs = sorted({nt for _, _, nt, _, _ in e.steps})
            e.offs = offs
            idx = {n: 1 + offs.index(nt) for n, _, nt, _, _ in e.steps}
            ops = settle_ops(e.settle, 0)
            for n in idx:  # Jacobi: every gather first, each with its own step
                ops += gather([x for x in e.pre if x[4] == n], 0, idx[n])
            for n, reads, _, post, upd in e.steps:
                ops += gather(reads, 0, idx[n])
                after = []
                if not self_jacobi:
                    after += gather(post, 1, idx[n])
                    if upd:
                        after.append((2, n, m.slaves[n].update_outputs, idx[n]))
                    after += push([n], idx[n])
                ops.append((1, n, m.slaves[n].do_step, idx[n], len(after)))
                ops += after
            ops.append((3,))
            if self_jacobi:
                for n in idx:
                    ops += push([n], idx[n])
            for n, deferred, nt in e.after:
                ops.append((4, n, m.slaves[n], nat.rec.get(n) if not deferred else None, nt,
                            idx[n], nat.check(n), (n,)))
            e.final_ops = tuple(settle_ops(e.final, 0)) if e.final is not None else None
            return tuple(ops)

        self_jacobi = m.options.algorithm == "jacobi"
        self.settle_ops1 = lambda sym: tuple(settle_ops(sym, 0))
        self._hists = hists
        try:
            return [(first, stride, count, [(e, tick_ops(e), e.offs) for e in ticks])
                    for first, stride, count, ticks in self.segments]
        except _PlanUnfit:
            return None

    def _settle_ops(self, settle, time_index: int) -> list:
        refresh, record, _, names, checked = settle
        nat = self._n
        ops = []
        for n, copies, update in refresh:
            ops += nat.copy(copies)
            if update is not None:
                ops.append((2, n, update, time_index))
        for n in record:
            ops.append((5, n, nat.rec[n], 0, time_index))
        if checked:
            ops.append((6, tuple(names), tuple(nat.check(n) for n in checked)))
        return ops

    def _ops(self, e: _Tick) -> tuple:
        """One compiled tick as operations (times: ``(t, *ends)``)."""
        nat = self._n
        ops = [] if e.settle is None else self._settle_ops(e.settle, 0)
        ops += nat.copy(e.pre)
        for n, do_step, copies, i, post, update in e.steps:
            ops += nat.copy(copies)
            after = nat.copy(post)
            if update is not None:
                after.append((2, n, update, 1 + i))
            ops.append((1, n, do_step, 1 + i, len(after)))
            ops += after
        ops.append((3,))
        for n, s, record, off, i, *_ in e.after:
            ops.append((4, n, s, nat.rec[n] if record else None, off, 1 + i,
                        nat.check(n), (n,)))
        return tuple(ops)

    def _compile_tick(self, e: _Tick) -> None:
        slaves = self.m.slaves
        e.settle = self.settle(e.settle)
        e.final = self.settle(e.final)
        e.pre = self.copies(e.pre)
        offs = sorted({nt for _, _, nt, _, _ in e.steps})
        e.offs = offs
        # the input copies, then the copies of the previous outputs (independent: inputs
        # are written, outputs read), as one list
        e.steps = [(n, slaves[n].do_step,
                    self.copies(c) + self.saves[n] if n in self.saves else self.copies(c),
                    offs.index(nt), self.copies(post),
                    slaves[n].update_outputs if upd else None)
                   for n, c, nt, post, upd in e.steps]
        e.after = [(n, slaves[n], not deferred and self.records(n), nt, offs.index(nt),
                    *self.check(n))
                   for n, deferred, nt in e.after]


class _Ops:
    """The parts of the operations of ``master_loop.c``'s ``tick`` (see its header) that
    the compiled loops share: copy lists packed as ``(destination, source, bytes)``
    triples, finite checks as ``(pointer, size)`` pairs, record slots. A copy that is not
    a plain ``memmove`` (value types that differ or hold Python objects, views that are
    not contiguous, a destination that cannot be written) raises :class:`_PlanUnfit`."""

    def __init__(self, m: Master, recorder, finite: Mapping[str, _FiniteCheck]):
        slot = getattr(recorder, "skip_slot", None)
        recorded = m._recorded(recorder)
        # per recorded slave: True (call recorder.sample) or Recorder.skip_slot's pair
        self.rec = {n: (slot(n) if slot is not None else None) or True for n in m.slaves
                    if (recorded if isinstance(recorded, bool) else n in recorded)}
        self.finite = finite
        self._packs: dict[tuple, tuple] = {}
        self._lists: dict[int, tuple] = {}
        self._chk: dict[str, object] = {}

    def copy(self, pairs: Sequence) -> list:
        """``[(0, packed triples, pairs)]`` of a list of ``(destination, source)`` views
        (``dst[...] = src``), or ``[]`` when it is empty."""
        if not pairs:
            return []
        mine = self._lists.get(id(pairs))  # (the same list: kept alive here)
        if mine is not None:
            return [mine[1]]
        key = tuple(id(x) for pair in pairs for x in pair[:2])  # (the views are kept)
        got = self._packs.get(key)
        if got is None:
            out = []
            for d, s_, *_ in pairs:
                if (d.dtype != s_.dtype or d.dtype.hasobject or d.nbytes != s_.nbytes
                        or not (d.flags.c_contiguous and s_.flags.c_contiguous
                                and d.flags.writeable)):
                    raise _PlanUnfit("a copy that is not a memmove")
                if d.nbytes:
                    out += [d.__array_interface__["data"][0],
                            s_.__array_interface__["data"][0], d.nbytes]
            got = self._packs[key] = (0, np.array(out, dtype=np.uintp).tobytes(),
                                      list(pairs))
        self._lists[id(pairs)] = (pairs, got)
        return [got]

    def check(self, n: str):
        """Slave ``n``'s finite check: bytes of ``(pointer, size)`` of every float64
        buffer :meth:`_FiniteCheck.ok` tests, its ``ok`` where a buffer is of another type,
        or None (no check)."""
        if n not in self._chk:
            chk = self.finite.get(n)
            spec = None
            if chk is not None:
                spec = chk.ok
                if all(a.dtype == np.float64 and a.flags.c_contiguous for a in chk.arrays):
                    spec = np.array([x for a in chk.arrays
                                     for x in (a.__array_interface__["data"][0], a.size)],
                                    dtype=np.uintp).tobytes()
            self._chk[n] = spec
        return self._chk[n]


def _tick_function(m: Master, name: str = "tick_function"):
    """``master_loop.c``'s ``tick`` (``name="ticks_function"``: its ``ticks``), or None
    (not available, or ``m.native_ticks`` is False)."""
    if not m.native_ticks:
        return None
    try:
        from . import master_loop
    except ImportError:  # a partial copy of the package (inside a Python FMU)
        return None
    return getattr(master_loop, name)()


#: an operation of master_loop.c that does nothing (a copy of no bytes)
_NO_OP = (0, b"", None)

#: numerators (ta + tick tb) and denominators tc below this are exact doubles, so that
#: master_loop.c's ticks() computes t as Python's int / int does (correctly rounded)
_EXACT_INT = 2 ** 53


class Master:
    """Steps a set of slaves with FMI co-simulation semantics (see the module docstring).

    ``slaves`` maps names to slaves whose parameters are final (not yet initialised);
    ``start_values`` maps slave name -> {input name: value}. ``recorder`` (optional) has
    ``sample(slave_name, tick, t)`` and is called at the start and after every step of a
    slave; ``progress(t, stats)`` is called about every ``progress_interval`` s of wall time.
    """

    def __init__(
        self,
        slaves: Mapping[str, Slave],
        connections: Sequence[Connection],
        options: MasterOptions | None = None,
        start_values: Mapping[str, Mapping[str, object]] | None = None,
    ):
        self.slaves = dict(slaves)
        self.options = opt = options or MasterOptions()
        self.start_values = {k: dict(v) for k, v in (start_values or {}).items()}
        for f in fields(MasterOptions):  # the settings with a set of allowed values
            choices = f.metadata.get("choices")
            value = getattr(opt, f.name)
            if choices and value not in choices:
                raise MasterError(f"master.{f.name}: {value!r} is not one of "
                                  + ", ".join(repr(c) for c in choices))
        try:
            self.graph = ConnectionGraph(self.slaves, connections)
        except GraphError as e:
            raise MasterError(str(e)) from None
        self._setup_time()
        self.stats = RunStats(steps={n: 0 for n in self.slaves})
        # recording interval in ticks (set by the runner): adaptive steps end on its grid
        self.record_ticks: int | None = None
        self.stop_reason: str | None = None

    def request_stop(self, reason: str = "interrupted") -> None:
        """End the run at the next communication point (:class:`RunInterrupted`); safe
        to call from a signal handler."""
        self.stop_reason = reason

    # --------------------------------------------------------------------- setup
    def _setup_time(self) -> None:
        opt = self.options
        default = as_fraction(opt.step)
        if default <= 0:
            raise MasterError(f"master.step must be > 0, got {opt.step}")
        steps = {}
        for n in self.slaves:
            h = as_fraction(opt.slave_steps.get(n, default))
            if h <= 0:
                raise MasterError(f"slaves.{n}.step must be > 0, got {float(h)}")
            steps[n] = h
        for n in opt.slave_steps:
            if n not in self.slaves:
                raise MasterError(f"step given for unknown slave {n!r}")
        if opt.base_step is not None:
            tick = as_fraction(opt.base_step)
        else:
            tick = default
            for h in steps.values():
                tick = Fraction(math.gcd(tick.numerator, h.numerator),
                                math.lcm(tick.denominator, h.denominator))
        self.tick = tick
        self.period = {}
        for n, h in steps.items():
            q = h / tick
            if q.denominator != 1:
                raise MasterError(
                    f"the step of slave {n!r} ({float(h)} s) is not a multiple of the base "
                    f"step {float(tick)} s"
                )
            self.period[n] = int(q)
        span = as_fraction(opt.stop_time) - as_fraction(opt.start_time)
        if span <= 0:
            raise MasterError(
                f"master.stop_time ({opt.stop_time}) must be after start_time ({opt.start_time})"
            )
        n_stop = span / tick
        if n_stop.denominator != 1:
            raise MasterError(
                f"master.stop_time - start_time = {float(span)} s is not a multiple of the "
                f"base step {float(tick)} s"
            )
        self.n_stop = int(n_stop)
        self.t0 = as_fraction(opt.start_time)
        single_rate = len(set(self.period.values())) == 1
        if (opt.rollback or opt.adaptive) and not single_rate:
            raise MasterError(
                "master.rollback / master.adaptive need all slaves on one communication step; "
                f"steps are {{{', '.join(f'{k}: {float(v)}' for k, v in steps.items())}}}"
            )
        if opt.rollback or opt.adaptive:
            cannot = [n for n, s in self.slaves.items() if not s.can_get_set_state]
            if cannot:
                raise MasterError(
                    "master.rollback / master.adaptive need slaves that can save their state; "
                    f"these cannot: {cannot}"
                )
        self.single_rate = single_rate
        # t(tick) = (a + tick b) / c in integers: int / int is correctly rounded, the same
        # float as float(t0 + tick * self.tick), without Fraction arithmetic per call
        c = math.lcm(self.t0.denominator, tick.denominator)
        self._ta = self.t0.numerator * (c // self.t0.denominator)
        self._tb = tick.numerator * (c // tick.denominator)
        self._tc = c

    def time(self, tick: int) -> float:
        return (self._ta + tick * self._tb) / self._tc

    # --------------------------------------------------------------- initialise
    def initialize(self) -> None:
        opt = self.options
        t0 = float(self.t0)
        t1 = self.time(self.n_stop)
        for name, s in self.slaves.items():
            s.may_restore_state = bool(opt.rollback or opt.adaptive)
            try:
                s.setup_experiment(t0, t1, opt.tolerance)
                s.enter_initialization_mode()
                if name in self.start_values:
                    s.set_start_values(self.start_values[name])
            except SlaveError:
                raise
            except Exception as e:  # a broken slave: name it
                raise SlaveError(f"slave {name!r} failed to initialise: {e}") from e

        loops = self.graph.algebraic_loops()
        if loops and opt.algebraic_loops == "error":
            raise MasterError(
                "algebraic loop (a cycle of direct-feedthrough dependencies): "
                + "; ".join(ConnectionGraph.describe_loop(c) for c in loops)
                + ". Break it with a slave that has no direct feedthrough, or set "
                "master.algebraic_loops: iterate"
            )
        self.loop_slaves = {s for c in loops for s, _ in c}
        # slave -> the time of its last direct-feedthrough update (see _refresh_feedthrough)
        self._updated_at: dict[str, float | None] = {}

        self.history = {}
        for c in self.graph.connections:
            key = (c.src, c.src_port)
            if key not in self.history:
                self.history[key] = _History(self.slaves[c.src].y[c.src_port])
        self.links = [
            _Link(c, self.slaves, self.history[(c.src, c.src_port)])
            for c in self.graph.connections
        ]
        self.links_into: dict[str, list[_Link]] = {n: [] for n in self.slaves}
        for lk in self.links:
            self.links_into[lk.dst].append(lk)
        self.hist_of: dict[str, list[_History]] = {n: [] for n in self.slaves}
        for (sname, _), h in self.history.items():
            self.hist_of[sname].append(h)

        order = self.graph.slave_order(opt.order or list(self.slaves))
        self.order = order if opt.algorithm == "gauss-seidel" else list(self.slaves)
        self.ft_order = self.graph.feedthrough_order()
        self.ft_slaves = set(self.ft_order)
        # Gauss-Seidel: the feedthrough slaves whose inputs are gathered again after their
        # step (some inter-/extrapolated, or an input from their own outputs)
        self._reread = {
            n for n in self.ft_slaves
            if any(lk.src == n or (opt.extrapolation != 0 and not lk.held)
                   for lk in self.links_into[n])
        }
        # Gauss-Seidel refreshes a feedthrough slave right after its step; it needs another
        # refresh at the end of the interval only if a source steps after it (a feedback
        # cycle) or it is in an algebraic loop. Jacobi refreshes all of them at the end.
        pos = {n: i for i, n in enumerate(self.order)}
        self.ft_end_refresh = {
            n for n in self.ft_slaves
            if opt.algorithm == "jacobi" or n in self.loop_slaves
            or any(pos[lk.src] >= pos[n] for lk in self.links_into[n])
        }
        grown = True
        while grown:  # ...and the feedthrough slaves downstream of those
            more = {lk.dst for lk in self.links
                    if lk.src in self.ft_end_refresh and lk.dst in self.ft_slaves}
            grown = not more <= self.ft_end_refresh
            self.ft_end_refresh |= more

        # Initial inputs from the sources' start outputs; slaves leave initialisation in
        # dependency order, so each sees the initial outputs of the slaves before it.
        init_order = self.graph.slave_order(opt.order or list(self.slaves))
        for name in init_order:
            s = self.slaves[name]
            self._gather_exact(name)
            try:
                s.exit_initialization_mode()
            except SlaveError:
                raise
            except Exception as e:
                raise SlaveError(f"slave {name!r} failed to initialise: {e}") from e
        self._refresh_feedthrough(list(self.slaves), t0)
        for h in self.history.values():
            h.push(t0)
        for name in self.slaves:
            self._gather_exact(name)

    def _gather_exact(self, name: str) -> None:
        for lk in self.links_into[name]:
            lk.du_dst[...] = lk.src_now
            lk.seen = None
            lk.zero_derivative()

    def _refresh_feedthrough(self, due: Sequence[str], t: float) -> None:
        """Recompute direct-feedthrough outputs of ``due`` slaves at time t."""
        due_set = set(due)
        ft = [n for n in self.ft_order if n in due_set]
        if not ft:
            return
        loop = [n for n in ft if n in self.loop_slaves]
        # Multi-rate: sources may be behind or ahead of t; their values at t come from the
        # histories (inter-/extrapolated). Single rate (and initialisation): all are at t.
        from_history = not self.single_rate and getattr(self, "_running", False)
        for n in ft:
            if n in self.loop_slaves:
                continue
            if from_history:
                if not self._gather_at(n, t) and self._updated_at.get(n) == t:
                    # Multi-rate Gauss-Seidel: n computed its outputs at t right after its
                    # step (_interval), from these very input values, and has not stepped
                    # since. Outputs are a function of the state, the inputs and t (FMI:
                    # fmi2GetReal at a communication point; Slave.output), so the refresh
                    # would write the values y holds (and push them again at t): skipped.
                    continue
            else:
                self._gather_exact(n)
            self._update_outputs(n, t)
            for hist in self.hist_of[n]:  # the next feedthrough slave reads this sample
                hist.push(t)
        if loop:
            opt = self.options
            for _ in range(opt.loop_max_iterations):
                change = 0.0
                for n in loop:
                    self._gather_exact(n)
                    s = self.slaves[n]
                    before = [y.copy() for y in s.y.values()]
                    self._update_outputs(n, t)
                    for b, y in zip(before, s.y.values(), strict=True):
                        if y.dtype != np.float64:  # typed values: equal or not
                            change = max(change, 0.0 if np.array_equal(b, y) else 1.0)
                        elif y.size:
                            d = np.max(np.abs(y - b) / (1.0 + np.abs(y)))
                            change = max(change, float(d))
                self.stats.loop_iterations += 1
                if change <= opt.loop_tolerance:
                    break
            else:
                raise RunError(
                    f"algebraic loop through {sorted(loop)} did not converge in "
                    f"{opt.loop_max_iterations} iterations at t = {t} (last change {change:.3g})",
                    time=t,
                )
            for n in ft:
                self._gather_exact(n)
            for n in loop:  # the samples at t of the loop's outputs are replaced (the
                # others were pushed above and have not changed since)
                for hist in self.hist_of[n]:
                    hist.push(t)

    # ---------------------------------------------------------------- stepping
    def _gather(self, name: str, t: float, h: float) -> None:
        """Inputs of ``name`` for its interval [t, t+h] from the sources' histories."""
        opt = self.options
        limit = t if opt.algorithm == "jacobi" else t + h
        order = opt.extrapolation
        interp = self.slaves[name].can_interpolate_inputs
        lim = limit + 1e-15 * max(1.0, abs(limit))  # as in _History.locate
        for lk in self.links_into[name]:
            hist = lk.hist
            a = hist.head
            if hist.times[a] <= lim and (order == 0 or lk.held or hist.n < 2):
                # the newest sample, held: what locate returns then (set_value, inlined)
                st = hist.stamps[a]
                if st != lk.seen:
                    lk.du_dst[...] = lk.src_rows[a]
                    lk.seen = st
                if not lk.dd_zero:
                    lk.zero_derivative()
                continue
            a, b = hist.locate(limit, 0 if lk.held else order)
            if b is None:
                lk.set_value(a)
                continue
            ta, va, slope = lk.line(a, b)
            lk.seen = None
            if interp:
                np.copyto(lk.du_dst, va + (t - ta) * slope)
                np.copyto(lk.dd_dst, slope)
                lk.dd_zero = False
            else:
                np.copyto(lk.du_dst, va + (t + 0.5 * h - ta) * slope)
                lk.zero_derivative()

    def _gather_at(self, name: str, t: float) -> bool:
        """Inputs of ``name`` at time ``t`` itself: sources already at ``t`` exactly, the
        others extrapolated to ``t`` (order 0 or 1). Returns whether an input was written
        (False: every input already held the value it gets)."""
        order = self.options.extrapolation
        lim = t + 1e-15 * max(1.0, abs(t))  # as in _History.locate
        changed = False
        for lk in self.links_into[name]:
            hist = lk.hist
            a = hist.head
            if hist.times[a] <= lim and (order == 0 or lk.held or hist.n < 2):
                st = hist.stamps[a]  # the newest sample, held (as in _gather)
                if st != lk.seen:
                    lk.du_dst[...] = lk.src_rows[a]
                    lk.seen = st
                    changed = True
                if not lk.dd_zero:
                    lk.zero_derivative()
                continue
            a, b = hist.locate(t, 0 if lk.held else order)
            if b is None:
                changed |= lk.set_value(a)
                continue
            ta, va, slope = lk.line(a, b)
            lk.seen = None
            np.copyto(lk.du_dst, va + (t - ta) * slope)
            lk.zero_derivative()
            changed = True
        return changed

    def _update_outputs(self, name: str, t: float) -> None:
        """Direct-feedthrough outputs of ``name`` at ``t``; a failure is a RunError naming
        the slave and the time (as for ``do_step``)."""
        self._updated_at[name] = None  # (while it runs: a failed update is no result)
        try:
            self.slaves[name].update_outputs(t)
        except Exception as e:
            raise self._output_error(name, t, e) from e
        self._updated_at[name] = t

    @staticmethod
    def _output_error(name: str, t: float, e: Exception) -> RunError:
        what = str(e) if isinstance(e, SlaveError) else f"{type(e).__name__}: {e}"
        return RunError(f"slave {name!r} failed computing its outputs at t = {t:g} s: "
                        f"{what}", time=t, slave=name)

    @staticmethod
    def _step_error(name: str, t: float, e: Exception) -> RunError:
        what = str(e) if isinstance(e, SlaveError) else f"{type(e).__name__}: {e}"
        return RunError(f"slave {name!r} failed at t = {t:g} s: {what}", time=t, slave=name)

    def _check_finite(self, names, tick: int) -> None:
        """Stop (or warn) if an output of the ``names`` slaves is NaN or inf."""
        checks = self._finite
        for n in names:
            chk = checks.get(n)
            if chk is None or chk.ok():
                continue
            bad = chk.find()
            if bad is None:
                continue
            port, i, value = bad
            t = self.time(tick)
            from .results import element_names

            labels = element_names(self.slaves[n].port(port))
            where = f"{n}.{port}" + (f"[{i}]" if labels else "")
            if labels and labels[i] != f"[{i}]":
                where += f" ({labels[i]})"
            if self.options.nonfinite == "warn":
                del checks[n]  # once per slave
                self.stats.nonfinite.append({"slave": n, "port": port, "index": i, "time": t})
                warnings.warn(f"output {where} is {value} at t = {t:g} s (slave {n!r}); "
                              "going on (master.nonfinite: warn)", NonFiniteWarning,
                              stacklevel=2)
                continue
            raise RunError(f"slave {n!r}: output {where} is {value} at t = {t:g} s "
                           "(non-finite; master.nonfinite: warn lets the run go on)",
                           time=t, slave=n)

    def _step_slave(self, name: str, t: float, h: float) -> bool:
        s = self.slaves[name]
        self._updated_at[name] = None  # its state moves on
        try:
            ok = s.do_step(t, h)
        except Exception as e:
            raise self._step_error(name, t, e) from e
        return ok

    def _interval(self, names: Sequence[str], tick: int, nt: dict[str, int]) -> bool:
        """One communication interval of the ``names`` slaves from ``tick``; returns
        False if a slave rejected its step (nothing is undone here)."""
        t = self.time(tick)
        jacobi = self.options.algorithm == "jacobi"
        if jacobi:
            for n in names:
                self._gather(n, t, self.time(tick + nt[n]) - t)
        ok = True
        self.rejected_by: list[str] = []
        for n in names:
            h = self.time(tick + nt[n]) - t
            if not jacobi:
                self._gather(n, t, h)
            if not self._step_slave(n, t, h):
                self.rejected_by.append(n)
                ok = False
                if jacobi:
                    continue
                return False
            if not jacobi:
                if n in self.ft_slaves and n not in self.loop_slaves:
                    # outputs at t + h from the inputs at t + h (not from the held or
                    # midpoint input of the step): the slaves after n read them now.
                    # Held inputs: _gather above located the rows gather_at would (the
                    # same limit, only n stepped since), unless n is its own source
                    if n in self._reread:
                        self._gather_at(n, t + h)
                    self._update_outputs(n, t + h)
                for hist in self.hist_of[n]:
                    hist.push(t + h)
        if jacobi and ok:
            for n in names:
                for hist in self.hist_of[n]:
                    hist.push(self.time(tick + nt[n]))
        if ok and self.ft_order and self.single_rate:
            # direct-feedthrough outputs consistent with the new inputs before they are
            # recorded (loops iterated). Multi-rate: deferred in run() until every source
            # has reached the end time.
            again = [n for n in names if n in self.ft_end_refresh]
            if again:
                self._refresh_feedthrough(again, self.time(tick + nt[names[0]]))
        return ok

    def _save(self):
        return {n: s.get_state() for n, s in self.slaves.items()}

    def _restore(self, saved, t: float) -> None:
        for n, st in saved.items():
            self.slaves[n].set_state(st)
        for h in self.history.values():
            h.discard_after(t)

    def _monitored(self) -> np.ndarray:
        """The float outputs the adaptive error estimate compares (connected ones, or all
        if nothing is connected); typed (integer, string, binary) values are not."""
        parts = [h.arr for h in self.history.values() if h.arr.dtype == np.float64]
        if not parts:
            parts = [y for s in self.slaves.values() for y in s.y.values()
                     if y.dtype == np.float64]
        return np.concatenate(parts) if parts else np.zeros(0)

    def run(
        self,
        recorder=None,
        progress: Callable[[float, RunStats], None] | None = None,
        progress_interval: float = 0.25,
        until: float | None = None,
    ) -> RunStats:
        """Initialise (if needed) and run to the stop time. Raises RunError on failure."""
        opt = self.options
        stats = self.stats
        wall0 = _time.perf_counter()
        if not hasattr(self, "links"):
            self.initialize()
        n_stop = self.n_stop
        if until is not None:
            n_until = (as_fraction(until) - self.t0) / self.tick
            n_stop = min(n_stop, math.floor(n_until))
        self._finite = {n: _FiniteCheck(s) for n, s in self.slaves.items()}
        self._finite = {n: c for n, c in self._finite.items() if c}
        if recorder is not None:
            for n in self.slaves:
                recorder.sample(n, 0, self.time(0))
        self._check_finite(list(self.slaves), 0)
        finite = self._finite
        next_due = {n: 0 for n in self.slaves}
        tick = 0
        self._running = True
        last_report = wall0
        h_adapt = self.period[next(iter(self.slaves))] if self.slaves else 1
        h_min = max(1, int(as_fraction(opt.min_step) / self.tick)) if opt.min_step else 1
        h_max = int(as_fraction(opt.max_step) / self.tick) if opt.max_step else 1 << 62
        # Multi-rate: a feedthrough slave's outputs at the end T of its interval are
        # refreshed (and recorded) once every slave has reached T, i.e. when the loop gets
        # to tick T, so they use its sources' values at T, not at an earlier point.
        pending: dict[int, list[str]] = {}
        deferred = set() if self.single_rate else set(self.ft_order)

        def settle(at: int) -> None:
            names = pending.pop(at, None)
            if names:
                self._refresh_feedthrough(names, self.time(at))
                if recorder is not None:
                    for n in names:
                        recorder.sample(n, at, self.time(at))
                self._check_finite(names, at)

        fast = self._single_rate_plan()
        lined = self._extrapolated_plan(n_stop) if fast is None else None
        planned = (None if fast is not None or lined is not None
                   else _MultiRatePlan.build(self, n_stop, self._recorded(recorder),
                                             recorder))
        self.planned = planned is not None  # (tests and benchmarks: which loop ran)
        self.native = False  # (set by the compiled loops: whether their ticks ran in C)
        # which loop ran: "held" (_run_single_rate), "extrapolated" (_run_extrapolated),
        # "multi-rate" (_run_planned) or "general"
        self.loop = ("held" if fast is not None else "extrapolated" if lined is not None
                     else "multi-rate" if planned is not None else "general")
        try:
            if fast is not None:
                tick = self._run_single_rate(fast, n_stop, recorder, progress,
                                             progress_interval, wall0)
            elif lined is not None:
                tick = self._run_extrapolated(lined, n_stop, recorder, progress,
                                              progress_interval, wall0)
            elif planned is not None:
                tick = self._run_planned(planned, recorder, progress, progress_interval,
                                         wall0)
            while self.loop == "general" and tick < n_stop:
                if self.stop_reason is not None:
                    raise RunInterrupted(
                        f"{self.stop_reason} at t = {self.time(tick):g} s", time=self.time(tick))
                settle(tick)
                due = [n for n in self.order if next_due[n] == tick]  # in rank order
                if opt.adaptive:
                    trial = min(h_adapt, n_stop - tick)
                    # recorded points on the record.interval grid: a step ends at the next
                    # grid point at the latest
                    rec = self.record_ticks
                    cap = rec - tick % rec if rec else trial
                    step_ticks, nxt = self._adaptive_interval(tick, min(trial, cap), h_min)
                    if cap < trial and step_ticks == cap:
                        nxt = max(nxt, h_adapt)  # the grid shortened the step, not the error
                    nt = {n: step_ticks for n in due}
                    h_adapt = max(h_min, min(h_max, nxt))
                else:
                    nt = {n: min(self.period[n], n_stop - tick) for n in due}
                    if opt.rollback:
                        self._interval_with_rollback(due, tick, nt)
                    else:
                        if not self._interval(due, tick, nt):
                            bad = self.rejected_by
                            who = (f"slave {bad[0]!r}" if len(bad) == 1
                                   else f"slaves {bad}")
                            raise RunError(
                                f"{who} rejected the step from t = {self.time(tick):g} s "
                                f"(h = {self.time(tick + nt[bad[0]]) - self.time(tick):g} s); "
                                "enable master.rollback to retry with smaller steps",
                                time=self.time(tick), slave=bad[0],
                            )
                ending = [n for n in due if self.slaves[n].terminate_requested]
                for n in due:
                    next_due[n] = tick + nt[n]
                    stats.steps[n] += 1
                    if n in deferred:
                        pending.setdefault(next_due[n], []).append(n)
                    else:
                        if recorder is not None:
                            s = self.slaves[n]
                            t_rec = (s.terminated_at if s.terminate_requested
                                     and s.terminated_at is not None
                                     else self.time(next_due[n]))
                            recorder.sample(n, next_due[n], t_rec)
                    chk = finite.get(n)
                    if chk is not None and not chk.ok():
                        self._check_finite((n,), next_due[n])
                tick = min(next_due.values())
                if ending:
                    # a slave asked to end the simulation: finish this interval's records
                    # and stop (FMI: terminateSimulation / fmi2Terminated)
                    for at in sorted(pending):
                        settle(at)
                    first = ending[0]
                    stats.ended_by = first
                    t_end = self.slaves[first].terminated_at
                    stats.ended_at = t_end if t_end is not None else self.time(next_due[first])
                    tick = max(next_due[n] for n in due)
                    break
                if tick >= n_stop:
                    settle(tick)
                if progress is not None:
                    now = _time.perf_counter()
                    if now - last_report >= progress_interval:
                        last_report = now
                        stats.simulated_time = self.time(tick) - float(self.t0)
                        stats.wall_time = now - wall0
                        progress(self.time(tick), stats)
        except RunError as e:
            stats.status = "failed"
            stats.message = str(e)
            raise
        finally:
            if self.loop != "general":
                tick = self._tick
            stats.wall_time = _time.perf_counter() - wall0
            stats.simulated_time = self.time(tick) - float(self.t0)
            if stats.ended_at is not None:
                stats.simulated_time = stats.ended_at - float(self.t0)
        if progress is not None:
            progress(self.time(tick), stats)
        return stats

    def _recorded(self, recorder):
        """What the compiled loops hand to ``recorder``: False (no recorder), the set of
        slaves it keeps (``recorder.records(name)``, :class:`~.results.Recorder`: it drops
        the samples of the others), or True (every slave's samples)."""
        if recorder is None:
            return False
        records = getattr(recorder, "records", None)
        if records is None:
            return True
        return {n for n in self.slaves if records(n)}

    # ------------------------------------------------------ single-rate fast loop
    def _single_rate_plan(self):
        """The compiled call lists of :meth:`_run_single_rate`, or None where that loop
        does not apply (multi-rate, rollback, adaptive, or a link inter-/extrapolated).

        With every slave on one step and every input held (order 0), :meth:`_History.locate`
        always finds the newest sample (Jacobi: all sources are at ``t``; Gauss-Seidel:
        each source is at ``t`` or ``t + h`` and the limit is ``t + h``), and every change of
        an output is pushed before anyone reads it, so that sample is the source's current
        output: :meth:`_gather` and :meth:`_gather_at` copy what :meth:`_gather_exact`
        copies. The loop therefore copies straight from the source outputs and keeps no
        histories (nothing else reads them without rollback or adaptive stepping). It makes
        the same slave calls in the same order with the same values as :meth:`_interval`;
        the copies it leaves out are those that would write a value the destination already
        holds:

        - Jacobi: the inputs of feedthrough slaves before the step (the end-of-interval
          refresh, or initialisation, set them from the same outputs, unchanged since);
        - Gauss-Seidel: the inputs of a feedthrough slave after its own step (only its own
          outputs changed, and it is not its own source: else it is in ``loop_slaves``).
        """
        opt = self.options
        if not self.single_rate or opt.adaptive or opt.rollback:
            return None
        if opt.extrapolation != 0 and not all(lk.held for lk in self.links):
            return None
        jacobi = opt.algorithm == "jacobi"
        refresh = [n for n in self.ft_order if n in self.ft_end_refresh]
        general_refresh = any(n in self.loop_slaves for n in refresh)

        def copies(n):
            return [(lk.du_dst, lk.src_now, lk.du_dst.dtype == lk.src_now.dtype)
                    for lk in self.links_into[n]]

        steps = []
        for n in self.order:
            s = self.slaves[n]
            post = not jacobi and n in self.ft_slaves and n not in self.loop_slaves
            # a slave that is its own source re-reads its inputs after its step
            again = copies(n) if post and any(lk.src == n for lk in self.links_into[n]) else []
            steps.append((n, s, [] if jacobi else copies(n),
                          s.update_outputs if post else None, again))
        return {
            "jacobi": jacobi,
            "jacobi_copies": ([c for n in self.order if n not in self.ft_slaves
                               for c in copies(n)] if jacobi else []),
            "steps": steps,
            "refresh": [] if general_refresh else [
                (n, copies(n), self.slaves[n].update_outputs) for n in refresh],
            "general_refresh": refresh if general_refresh and refresh else None,
        }

    def _run_single_rate(self, plan, n_stop, recorder, progress, progress_interval,
                         wall0) -> int:
        """The loop of :meth:`run` for a single-rate run without rollback or adaptive
        stepping and with held inputs (see :meth:`_single_rate_plan`); returns the tick
        reached (also kept in ``self._tick`` for a run that raises)."""
        stats = self.stats
        counts = stats.steps
        finite = self._finite
        period = self.period[self.order[0]] if self.order else 1
        jacobi = plan["jacobi"]
        jacobi_copies = plan["jacobi_copies"]
        steps = plan["steps"]
        refresh = plan["refresh"]
        general_refresh = plan["general_refresh"]
        run_tick = _tick_function(self) if general_refresh is None else None
        ops = self._single_rate_ops(plan, recorder, period, n_stop) if run_tick else None
        self.native = ops is not None  # (tests and benchmarks: which loop ran)
        if ops is not None:
            return self._run_single_rate_c(run_tick, ops, period, n_stop, progress,
                                           progress_interval, wall0, recorder)
        recorded = self._recorded(recorder)
        # per slave: whether its samples go to the recorder, its finite check inlined
        slaves = [(n, s, recorded if isinstance(recorded, bool) else n in recorded,
                   *_finite_parts(finite.get(n))) for n, s, _, _, _ in steps]
        copyto = np.copyto
        tick = self._tick = 0
        last_report = wall0
        time = self.time
        t0 = float(self.t0)
        while tick < n_stop:
            if self.stop_reason is not None:
                raise RunInterrupted(
                    f"{self.stop_reason} at t = {time(tick):g} s", time=time(tick))
            nxt = tick + min(period, n_stop - tick)
            t = time(tick)
            t1 = time(nxt)
            h = t1 - t
            for dst, src, same in jacobi_copies:
                if same:
                    dst[...] = src
                else:
                    copyto(dst, src)
            rejected = None
            for n, s, pre, post, again in steps:
                for dst, src, same in pre:
                    if same:
                        dst[...] = src
                    else:
                        copyto(dst, src)
                try:
                    ok = s.do_step(t, h)
                except Exception as e:
                    raise self._step_error(n, t, e) from e
                if not ok:
                    if rejected is None:
                        rejected = []
                    rejected.append(n)
                    if jacobi:
                        continue  # the others step too (as in _interval)
                    break
                if post is not None:
                    for dst, src, same in again:
                        if same:
                            dst[...] = src
                        else:
                            copyto(dst, src)
                    try:
                        post(t1)
                    except Exception as e:
                        raise self._output_error(n, t1, e) from e
            if rejected is not None:
                self.rejected_by = rejected
                who = (f"slave {rejected[0]!r}" if len(rejected) == 1
                       else f"slaves {rejected}")
                raise RunError(
                    f"{who} rejected the step from t = {t:g} s (h = {h:g} s); "
                    "enable master.rollback to retry with smaller steps",
                    time=t, slave=rejected[0],
                )
            for n, cp, update in refresh:
                for dst, src, same in cp:
                    if same:
                        dst[...] = src
                    else:
                        copyto(dst, src)
                try:
                    update(t1)
                except Exception as e:
                    raise self._output_error(n, t1, e) from e
            if general_refresh is not None:
                self._refresh_feedthrough(general_refresh, t1)
            ending = None
            for n, s, record, fk, fa, fb in slaves:
                counts[n] += 1
                if s.terminate_requested:
                    if ending is None:
                        ending = n
                    if record:
                        t_rec = s.terminated_at if s.terminated_at is not None else t1
                        recorder.sample(n, nxt, t_rec)
                elif record:
                    recorder.sample(n, nxt, t1)
                if fk:  # (_FiniteCheck.ok, inlined: _finite_parts)
                    if (not _isfinite(sum(fa)) if fk == 1 else
                            fa(fb) != 0.0 if fk == 2 else
                            not _isfinite(sum(fa) + sum(fb)) if fk == 4 else not fa()):
                        self._check_finite((n,), nxt)
            tick = self._tick = nxt
            if ending is not None:
                stats.ended_by = ending
                t_end = self.slaves[ending].terminated_at
                stats.ended_at = t_end if t_end is not None else t1
                break
            if progress is not None:
                now = _time.perf_counter()
                if now - last_report >= progress_interval:
                    last_report = now
                    stats.simulated_time = t1 - t0
                    stats.wall_time = now - wall0
                    progress(t1, stats)
        return tick

    def _single_rate_ops(self, plan, recorder, period: int, n_stop: int):
        """:meth:`_run_single_rate`'s tick as operations for ``master_loop.c``'s ``tick``
        (times ``(t, t + h)``): ``(ops, ops of the last tick)`` (the last step may be
        shorter: its records are at the stop tick), or None where a copy is not a
        ``memmove`` (:class:`_Ops`)."""
        nat = _Ops(self, recorder, self._finite)
        try:
            ops = nat.copy(plan["jacobi_copies"])
            for n, s, pre, post, again in plan["steps"]:
                ops += nat.copy(pre)
                after = nat.copy(again) + [(2, n, post, 1)] if post is not None else []
                ops.append((1, n, s.do_step, 1, len(after)))
                ops += after
            ops.append((3,))
            for n, cp, update in plan["refresh"]:
                ops += nat.copy(cp)
                ops.append((2, n, update, 1))
        except _PlanUnfit:
            return None

        def after(off):
            return tuple(ops) + tuple((4, n, s, nat.rec.get(n), off, 1, nat.check(n), (n,))
                                      for n, s, *_ in plan["steps"])

        last = n_stop % period
        return after(period), after(last) if last else None

    def _run_single_rate_c(self, run_tick, ops, period, n_stop, progress, progress_interval,
                           wall0, recorder) -> int:
        """:meth:`_run_single_rate` with each tick in one call into C (``master_loop.c``,
        operations from :meth:`_single_rate_ops`): the same copies, slave calls, records
        and checks in the same order."""
        stats = self.stats
        ops, ops_last = ops
        ctx = (recorder, stats.steps, self._check_finite, self.options.algorithm == "jacobi")
        ta, tb, tc = self._ta, self._tb, self._tc
        t0 = float(self.t0)
        tick = self._tick = 0
        last_report = wall0
        while tick < n_stop:
            t = (ta + tick * tb) / tc
            if self.stop_reason is not None:
                raise RunInterrupted(f"{self.stop_reason} at t = {t:g} s", time=t)
            nxt = tick + period
            if nxt > n_stop:
                nxt = n_stop
                t1 = (ta + nxt * tb) / tc
                out = run_tick(ops_last, (t, t1), tick, ctx)
            else:
                t1 = (ta + nxt * tb) / tc
                out = run_tick(ops, (t, t1), tick, ctx)
            if out is not None:
                if out[0] != 4:
                    self._raise_planned(out, t)
                tick = self._tick = nxt  # a slave asked to end the simulation
                stats.ended_by = out[1]
                t_end = self.slaves[out[1]].terminated_at
                stats.ended_at = t_end if t_end is not None else t1
                break
            tick = self._tick = nxt
            if progress is not None:
                now = _time.perf_counter()
                if now - last_report >= progress_interval:
                    last_report = now
                    stats.simulated_time = t1 - t0
                    stats.wall_time = now - wall0
                    progress(t1, stats)
        return tick

    # ------------------------------------ single-rate loop, first-order extrapolation
    def _extrapolated_plan(self, n_stop: int):
        """The compiled lists of :meth:`_run_extrapolated`, or None where it does not
        apply: a single-rate run without rollback or adaptive stepping, with inputs
        extrapolated to order 1 (some float link) and without algebraic loops.

        It is the general loop (:meth:`_interval` with :meth:`_gather`,
        :meth:`_gather_at` and the end-of-interval :meth:`_refresh_feedthrough`) with the
        history lookups resolved once: on one rate every sample is pushed at the end of
        the interval that computed it, so at each gather every source's newest sample is
        at or before the time limit (Jacobi: all at ``t``; Gauss-Seidel: at about ``t`` or
        at ``t + h``, the limit; the guard below keeps one tick far above
        :meth:`_History.locate`'s tolerance), and ``locate`` returns the newest sample and
        the one before it: the two samples a :class:`_Ring` keeps. The line through them
        is evaluated with the same operations in the same order as :meth:`_gather`
        (``(va - vb) / (ta - tb)``, then ``va + (t - ta) * slope`` or ``va + (t + 0.5 * h
        - ta) * slope``, :meth:`_gather_at`'s ``va + (t + h - ta) * slope``), so the inputs,
        and numpy's warnings, are the same to the last bit; pushes happen where the
        general loop pushes, at the same float times (``t + h`` after a Gauss-Seidel step,
        ``t(tick + n)`` otherwise). Typed (held) links copy the source's output: its newest
        sample is that output whenever they are read (every change of an output is pushed
        before the next gather; :meth:`_gather_at` re-reads nothing a held link has not
        already got). Only the sources of float links keep samples."""
        opt = self.options
        if (not self.single_rate or opt.adaptive or opt.rollback or opt.extrapolation != 1
                or self.loop_slaves or all(lk.held for lk in self.links)):
            return None
        span = max(abs(self.time(0)), abs(self.time(n_stop)))
        period = self.period[self.order[0]]
        if float(self.tick) * min(period, n_stop) <= 1e-12 * max(1.0, span):
            return None
        jacobi = opt.algorithm == "jacobi"
        rings: dict[tuple[str, str], _Ring] = {}
        for lk in self.links:
            key = (lk.src, lk.conn.src_port)
            if not lk.held and key not in rings:
                rings[key] = _Ring(self.history[key])
        rings_of = {n: [r for (src, _), r in rings.items() if src == n] for n in self.slaves}

        # links of up to 8 numbers are computed in Python floats (the same IEEE operations
        # on doubles, so the same bits) as long as every result is finite: then numpy would
        # not have warned either (it warns of overflow, invalid and division by zero, not
        # of underflow unless told to); otherwise (and for longer vectors) with numpy, as
        # _gather (which then writes every element again)
        scalar_ok = np.geterr()["under"] == "ignore"

        def gathers(n, reread=False):
            """[(ring or None, (row views) or source, destination, derivative, temp,
            interpolating, in Python: (index in the source row, or ((index in the source
            row, in the destination), ...), destination view, derivative view, [a one-number
            link's value at t + h for the re-read] if ``reread``) or None, temp 2, temp's
            memoryview or None)] of n's links, in _gather's order."""
            interp = bool(self.slaves[n].can_interpolate_inputs)
            out = []
            for lk in self.links_into[n]:
                if lk.held:
                    out.append((None, lk.src_now, lk.du_dst, None, None, False, None, None,
                                None))
                    continue
                r = rings[(lk.src, lk.conn.src_port)]
                s0, s1 = lk.conn.src_slice or (0, r.arr.size)
                one = None
                if scalar_ok and s1 - s0 <= 8:
                    try:
                        one = (s0 if s1 - s0 == 1 else tuple((s0 + j, j) for j in range(s1 - s0)),
                               _float_view(lk.du_dst), _float_view(lk.dd_dst),
                               [None] if reread and s1 - s0 == 1 else None)
                    except (TypeError, ValueError):  # not a plain buffer: numpy
                        one = None
                tmp = np.empty(s1 - s0)
                out.append((r, [row[s0:s1] for row in r.rows], lk.du_dst, lk.dd_dst,
                            tmp, interp, one, np.empty(s1 - s0),
                            _float_view(tmp) if s1 - s0 <= 32 else None))
            return out

        steps = []
        for n in self.order:
            s = self.slaves[n]
            post = not jacobi and n in self.ft_slaves
            g = gathers(n, post and n in self._reread)
            reread = [x for x in g if x[0] is not None] if post and n in self._reread else []
            steps.append((n, s, g, s.update_outputs if post else None, reread, rings_of[n]))
        refresh = []
        for n in self.ft_order:
            if n not in self.ft_end_refresh:
                continue
            g = gathers(n)
            refresh.append((n, [(lk.du_dst, lk.src_now) for lk in self.links_into[n]],
                            [x[3] for x in g if x[0] is not None and x[5]],
                            self.slaves[n].update_outputs, rings_of[n]))
        return {"jacobi": jacobi, "steps": steps, "refresh": refresh,
                "rings": list(rings.values())}

    @staticmethod
    def _gather_line(g, t: float, h: float) -> None:
        """:meth:`_gather` of one slave's inputs (compiled: :meth:`_extrapolated_plan`);
        the same numpy operations in the same order (see there)."""
        subtract, divide, multiply, add = np.subtract, np.divide, np.multiply, np.add
        for r, v, du, dd, tmp, interp, one, tmp2, _ in g:
            if r is None:
                du[...] = v
                continue
            a = r.head
            if r.n < 2:  # one sample: held (_History.locate returns no line)
                du[...] = v[a]
                if interp:
                    dd.fill(0.0)
                continue
            times = r.times
            ta = times[a]
            if one is not None:  # in Python floats (see _extrapolated_plan)
                pairs, du1, dd1, at = one
                ra, rb = r.views[a], r.views[a ^ 1]
                dt = ta - times[a ^ 1]
                sc = (t - ta) if interp else (t + 0.5 * h - ta)
                if type(pairs) is int:  # one number: index pairs in the source row
                    if dt != 0.0:
                        x0 = ra[pairs]
                        q = (x0 - rb[pairs]) / dt
                        x = x0 + sc * q
                        if _isfinite(x + q):
                            du1[0] = x
                            if interp:
                                dd1[0] = q
                            if at is not None:  # _gather_line_at's value, computed as there
                                at[0] = x0 + (t + h - ta) * q
                            continue
                    if at is not None:
                        at[0] = None
                elif dt != 0.0:
                    for i, j in pairs:
                        x = ra[i]
                        q = (x - rb[i]) / dt
                        x += sc * q
                        if not _isfinite(x + q):
                            break
                        du1[j] = x
                        if interp:
                            dd1[j] = q
                    else:
                        continue
            va = v[a]
            subtract(va, v[a ^ 1], out=tmp)
            divide(tmp, ta - times[a ^ 1], out=tmp)  # the slope, kept for _gather_line_at
            if interp:
                dd[...] = tmp
                multiply(t - ta, tmp, out=tmp2)
            else:
                multiply(t + 0.5 * h - ta, tmp, out=tmp2)
            add(va, tmp2, out=du)

    @staticmethod
    def _gather_line_at(g, t: float) -> None:
        """:meth:`_gather_at` of one slave's float inputs after its own Gauss-Seidel step
        (only its own outputs changed, and they are not pushed yet: the samples are those
        of :meth:`_gather_line`, which wrote the held ones already). A link computed with
        numpy reuses the slope that gather left in its temp (from the same two samples, so
        the same bits) where it is finite: its operations then set no floating-point flag,
        so numpy's warnings are those of the general loop's recomputation too; otherwise
        it is recomputed."""
        for r, v, du, dd, tmp, interp, one, tmp2, tmpv in g:
            a = r.head
            if r.n < 2:
                continue
            times = r.times
            ta = times[a]
            if one is not None:  # in Python floats (see _extrapolated_plan)
                pairs, du1, dd1, at = one
                if at is not None:
                    x = at[0]  # computed by _gather_line from the same samples
                    if x is not None and _isfinite(x):
                        du1[0] = x
                        if interp:
                            dd1[0] = 0.0
                        continue
                ra, rb = r.views[a], r.views[a ^ 1]
                dt = ta - times[a ^ 1]
                sc = t - ta
                if type(pairs) is int:  # one number
                    if dt != 0.0:
                        x = ra[pairs]
                        q = (x - rb[pairs]) / dt
                        x += sc * q
                        if _isfinite(x + q):
                            du1[0] = x
                            if interp:
                                dd1[0] = 0.0
                            continue
                elif dt != 0.0:
                    for i, j in pairs:
                        x = ra[i]
                        q = (x - rb[i]) / dt
                        x += sc * q
                        if not _isfinite(x + q):
                            break
                        du1[j] = x
                        if interp:
                            dd1[j] = 0.0
                    else:
                        continue
            va = v[a]
            if one is not None or tmpv is None or not _isfinite(sum(tmpv)):
                np.subtract(va, v[a ^ 1], out=tmp)  # (recomputed, as _gather_at)
                np.divide(tmp, ta - times[a ^ 1], out=tmp)
            np.multiply(t - ta, tmp, out=tmp2)
            np.add(va, tmp2, out=du)
            if interp:
                dd.fill(0.0)

    def _run_extrapolated(self, plan, n_stop, recorder, progress, progress_interval,
                          wall0) -> int:
        """The loop of :meth:`run` for a single-rate run with first-order extrapolated
        inputs (:meth:`_extrapolated_plan`); the same slave calls with the same values as
        the general loop. Returns the tick reached (also kept in ``self._tick``).

        Its per-slave bookkeeping (records, finite checks) and end of tick (the first slave
        to ask for the end, progress) are :meth:`_run_single_rate`'s, written out in both
        loops on purpose (per slave-step code of a 1 kHz loop): a change to one belongs in
        the other, and ``tests/cosim/test_master_plan.py`` compares both with the general
        loop."""
        stats = self.stats
        counts = stats.steps
        finite = self._finite
        period = self.period[self.order[0]]
        jacobi = plan["jacobi"]
        steps = plan["steps"]
        refresh = plan["refresh"]
        rings = plan["rings"]
        gather, gather_at = self._gather_line, self._gather_line_at
        run_tick = _tick_function(self) if np.geterr()["under"] == "ignore" else None
        ops = self._extrapolated_ops(plan, recorder, period, n_stop) if run_tick else None
        self.native = ops is not None  # (tests and benchmarks: which loop ran)
        if ops is not None:
            return self._run_extrapolated_c(run_tick, ops, period, n_stop, progress,
                                            progress_interval, wall0, recorder)
        recorded = self._recorded(recorder)
        slaves = [(n, s, recorded if isinstance(recorded, bool) else n in recorded,
                   *_finite_parts(finite.get(n))) for n, s, _, _, _, _ in steps]
        tick = self._tick = 0
        last_report = wall0
        time = self.time
        t0 = float(self.t0)
        while tick < n_stop:
            if self.stop_reason is not None:
                raise RunInterrupted(
                    f"{self.stop_reason} at t = {time(tick):g} s", time=time(tick))
            nxt = tick + min(period, n_stop - tick)
            t = time(tick)
            t1 = time(nxt)
            h = t1 - t
            if jacobi:
                for _, _, g, _, _, _ in steps:
                    gather(g, t, h)
            rejected = None
            for n, s, g, post, reread, own in steps:
                if not jacobi:
                    gather(g, t, h)
                try:
                    ok = s.do_step(t, h)
                except Exception as e:
                    raise self._step_error(n, t, e) from e
                if not ok:
                    if rejected is None:
                        rejected = []
                    rejected.append(n)
                    if jacobi:
                        continue  # the others step too (as in _interval)
                    break
                if not jacobi:
                    te = t + h
                    if post is not None:
                        if reread:
                            gather_at(reread, te)
                        try:
                            post(te)
                        except Exception as e:
                            raise self._output_error(n, te, e) from e
                    for r in own:
                        r.push(te)
            if rejected is not None:
                self.rejected_by = rejected
                who = (f"slave {rejected[0]!r}" if len(rejected) == 1
                       else f"slaves {rejected}")
                raise RunError(
                    f"{who} rejected the step from t = {t:g} s (h = {h:g} s); "
                    "enable master.rollback to retry with smaller steps",
                    time=t, slave=rejected[0],
                )
            if jacobi:
                for r in rings:
                    r.push(t1)
            for n, cp, dds, update, own in refresh:  # (_refresh_feedthrough, single rate)
                for dst, src in cp:
                    dst[...] = src
                for dd in dds:
                    dd.fill(0.0)
                try:
                    update(t1)
                except Exception as e:
                    raise self._output_error(n, t1, e) from e
                for r in own:
                    r.push(t1)
            ending = None
            for n, s, record, fk, fa, fb in slaves:
                counts[n] += 1
                if s.terminate_requested:
                    if ending is None:
                        ending = n
                    if record:
                        t_rec = s.terminated_at if s.terminated_at is not None else t1
                        recorder.sample(n, nxt, t_rec)
                elif record:
                    recorder.sample(n, nxt, t1)
                if fk:  # (_FiniteCheck.ok, inlined: _finite_parts)
                    if (not _isfinite(sum(fa)) if fk == 1 else
                            fa(fb) != 0.0 if fk == 2 else
                            not _isfinite(sum(fa) + sum(fb)) if fk == 4 else not fa()):
                        self._check_finite((n,), nxt)
            tick = self._tick = nxt
            if ending is not None:
                stats.ended_by = ending
                t_end = self.slaves[ending].terminated_at
                stats.ended_at = t_end if t_end is not None else t1
                break
            if progress is not None:
                now = _time.perf_counter()
                if now - last_report >= progress_interval:
                    last_report = now
                    stats.simulated_time = t1 - t0
                    stats.wall_time = now - wall0
                    progress(t1, stats)
        return tick

    def _extrapolated_ops(self, plan, recorder, period: int, n_stop: int):
        """:meth:`_run_extrapolated`'s tick as operations for ``master_loop.c``'s ``tick``
        (times ``(t, t1, t + h)``, ``h = t1 - t``): ``(ops, ops of the last tick or
        None)``, or None where a copy or a ring is not plain memory (:class:`_Ops`). The
        rings' times, head and count move to one float64 array per ring that C updates
        (their rows are shared); a link whose line is not finite is computed by
        :meth:`_gather_line` / :meth:`_gather_line_at` (numpy and its warnings), with its
        ring's state read back first."""
        nat = _Ops(self, recorder, self._finite)
        metas: dict[int, np.ndarray] = {}

        def meta(r: _Ring) -> np.ndarray:
            got = metas.get(id(r))
            if got is None:
                base = r.rows[0].base
                if (base is None or base.shape != (2, r.arr.size) or not base.flags.c_contiguous
                        or r.arr.dtype != np.float64 or not r.arr.flags.c_contiguous):
                    raise _PlanUnfit("a ring that is not plain memory")
                got = metas[id(r)] = np.array([*r.times, r.head, r.n], dtype=np.float64)
            return got

        def ptr(a: np.ndarray) -> int:
            return a.__array_interface__["data"][0]

        def sync(r: _Ring, m: np.ndarray) -> None:
            r.times[0], r.times[1] = float(m[0]), float(m[1])
            r.head, r.n = int(m[2]), int(m[3])

        def fallback(x, mode):
            r = x[0]
            m = metas[id(r)]
            if mode == 0:
                g0 = [x]

                def line(t, h):
                    sync(r, m)
                    self._gather_line(g0, t, h)
                return line
            one = x[6]  # recomputed from the samples (no value or slope kept from before)
            g1 = [(*x[:6], None if one is None else (*one[:3], None), x[7], None)]

            def line_at(t):
                sync(r, m)
                self._gather_line_at(g1, t)
            return line_at

        def gather(g, mode: int, at: int):
            specs, fbs = [], []
            for x in g:
                r, v, du, dd, _, interp, *_ = x
                if r is None:
                    (c,) = nat.copy([(du, v)])
                    (d, s_, n) = np.frombuffer(c[1], dtype=np.uintp).tolist() or (0, 0, 0)
                    specs += [0, d, s_, n, 0, 0, 0, 0, 0, 0]
                    fbs.append(None)
                    continue
                m = meta(r)
                if not (du.dtype == dd.dtype == np.float64 and du.flags.c_contiguous
                        and dd.flags.c_contiguous and du.flags.writeable):
                    raise _PlanUnfit("an extrapolated input that is not plain memory")
                s0 = (ptr(v[0]) - ptr(r.rows[0])) // 8
                specs += [1, ptr(du), 0, du.size, ptr(m), ptr(r.rows[0]), r.arr.size, s0,
                          ptr(dd), int(bool(interp))]
                fbs.append(fallback(x, mode))
            keep = (g, [metas[id(x[0])] for x in g if x[0] is not None])
            return [(8, np.array(specs, dtype=np.uint64).tobytes(), tuple(fbs), mode, at,
                     keep)] if specs else []

        def push(rings, at: int):
            if not rings:
                return []
            specs = []
            for r in rings:
                m = meta(r)
                specs += [ptr(m), ptr(r.rows[0]), ptr(r.arr), r.arr.size]
            return [(7, np.array(specs, dtype=np.uint64).tobytes(), at, (rings, metas))]

        jacobi = plan["jacobi"]
        try:
            ops = []
            if jacobi:
                for _, _, g, _, _, _ in plan["steps"]:
                    ops += gather(g, 0, 0)
            for n, s, g, post, reread, own in plan["steps"]:
                after = []
                if not jacobi:
                    ops += gather(g, 0, 0)
                    if post is not None:
                        after += gather(reread, 1, 2) if reread else []
                        after.append((2, n, post, 2))
                    after += push(own, 2)
                ops.append((1, n, s.do_step, 1, len(after)))
                ops += after
            ops.append((3,))
            if jacobi:
                ops += push(plan["rings"], 1)
            for n, cp, dds, update, own in plan["refresh"]:
                ops += nat.copy(cp)
                if any(not (dd.flags.c_contiguous and dd.flags.writeable) for dd in dds):
                    return None
                if dds:
                    ops.append((9, np.array([x for dd in dds for x in (ptr(dd), 0, dd.nbytes)],
                                            dtype=np.uintp).tobytes(), dds))
                ops.append((2, n, update, 1))
                ops += push(own, 1)
        except _PlanUnfit:
            return None

        def after(off):
            return tuple(ops) + tuple((4, n, s, nat.rec.get(n), off, 1, nat.check(n), (n,))
                                      for n, s, *_ in plan["steps"])

        last = n_stop % period
        return after(period), after(last) if last else None

    def _run_extrapolated_c(self, run_tick, ops, period, n_stop, progress, progress_interval,
                            wall0, recorder) -> int:
        """:meth:`_run_extrapolated` with each tick in one call into C (``master_loop.c``,
        operations from :meth:`_extrapolated_ops`): the same inputs, slave calls, records,
        checks and warnings in the same order."""
        stats = self.stats
        ops, ops_last = ops
        ctx = (recorder, stats.steps, self._check_finite, self.options.algorithm == "jacobi")
        ta, tb, tc = self._ta, self._tb, self._tc
        t0 = float(self.t0)
        tick = self._tick = 0
        last_report = wall0
        while tick < n_stop:
            t = (ta + tick * tb) / tc
            if self.stop_reason is not None:
                raise RunInterrupted(f"{self.stop_reason} at t = {t:g} s", time=t)
            nxt = tick + period
            if nxt > n_stop:
                nxt = n_stop
                t1 = (ta + nxt * tb) / tc
                out = run_tick(ops_last, (t, t1, t + (t1 - t)), tick, ctx)
            else:
                t1 = (ta + nxt * tb) / tc
                out = run_tick(ops, (t, t1, t + (t1 - t)), tick, ctx)
            if out is not None:
                if out[0] != 4:
                    self._raise_planned(out, t)
                tick = self._tick = nxt  # a slave asked to end the simulation
                stats.ended_by = out[1]
                t_end = self.slaves[out[1]].terminated_at
                stats.ended_at = t_end if t_end is not None else t1
                break
            tick = self._tick = nxt
            if progress is not None:
                now = _time.perf_counter()
                if now - last_report >= progress_interval:
                    last_report = now
                    stats.simulated_time = t1 - t0
                    stats.wall_time = now - wall0
                    progress(t1, stats)
        return tick

    # ------------------------------------------------------ multi-rate planned loop
    #: whether a multi-rate plan runs its ticks in C (``master_loop.c``) where the helper
    #: is available (False: always the Python loop; tests and benchmarks compare the two)
    native_ticks = True

    def _run_planned(self, plan: _MultiRatePlan, recorder, progress, progress_interval,
                     wall0) -> int:
        """The loop of :meth:`run` for a multi-rate run with held inputs and without
        algebraic loops (:meth:`_MultiRatePlan.build`): the compiled ticks, in order, each
        in one call into C (``master_loop.c``: the same copies, slave calls, records and
        checks as :meth:`_run_planned_py`, which runs where the helper is not available);
        the same slave calls with the same values as the general loop. Returns the tick
        reached (also kept in ``self._tick`` for a run that raises)."""
        run_tick = _tick_function(self)
        order1 = plan.order1  # (a plan of the C loop only: native1)
        if order1:
            segments = plan.segments1
        else:
            segments = plan.native(recorder) if run_tick is not None else None
        self.native = segments is not None  # (tests and benchmarks: which loop ran)
        if segments is None:
            return self._run_planned_py(plan, recorder, progress, progress_interval, wall0)
        segments = self._native_slave_ops(segments)
        stats = self.stats
        ctx = (recorder, stats.steps, self._check_finite,
               self.options.algorithm == "jacobi")
        ta, tb, tc = self._ta, self._tb, self._tc
        t0 = float(self.t0)
        last_report = wall0
        tick = self._tick = 0
        run_ticks = _tick_function(self, "ticks_function")
        for first, stride, count, ticks in segments:
            end = first + count * stride
            if (run_ticks is not None and count > 0
                    and all(e.final is None for e, _, _ in ticks)
                    and self._exact_times(ticks, end)):
                # the loop below in C (master_loop.c's ticks): the same ticks, times,
                # stop_reason checks and progress reports
                entries = tuple((e.at, e.nxt, ops, tuple(offs)) for e, ops, offs in ticks)
                shift, j = first, 0
                while True:
                    deadline = (last_report + progress_interval if progress is not None
                                else math.inf)
                    out = run_ticks(entries, shift, end, stride, j, (ta, tb, tc), ctx, self,
                                    deadline)
                    tick = self._tick = out[1]
                    if out[0] == 0:
                        break
                    if out[0] == 2:  # a progress report is due after this tick
                        shift, j = out[2], out[3]
                        now = _time.perf_counter()
                        last_report = now
                        t1 = (ta + tick * tb) / tc
                        stats.simulated_time = t1 - t0
                        stats.wall_time = now - wall0
                        progress(t1, stats)
                        if shift >= end:  # that was the segment's last tick
                            break
                        continue
                    if out[0] == 3:
                        raise RunInterrupted(f"{self.stop_reason} at t = {out[2]:g} s",
                                             time=out[2])
                    _, _, j, times, res = out
                    if res[0] == 4:  # a slave asked to end the simulation
                        return self._end_planned(plan, ticks[j][0], tick, res[1],
                                                 times[res[2]], recorder, run_tick, ctx)
                    self._raise_planned(res, times[0])
                continue
            for shift in range(first, end, stride):
                for e, ops, offs in ticks:
                    tick = self._tick = shift + e.at
                    t = (ta + tick * tb) / tc
                    if self.stop_reason is not None:
                        raise RunInterrupted(f"{self.stop_reason} at t = {t:g} s", time=t)
                    times = ((t, (ta + (tick + offs[0]) * tb) / tc) if len(offs) == 1
                             else (t, *[(ta + (tick + o) * tb) / tc for o in offs]))
                    out = run_tick(ops, times, tick, ctx)
                    if out is not None:
                        if out[0] == 4:  # a slave asked to end the simulation
                            return self._end_planned(plan, e, tick, out[1], times[out[2]],
                                                     recorder, run_tick, ctx)
                        self._raise_planned(out, t)
                    tick = self._tick = tick + e.nxt
                    if e.final is not None:
                        t_f = (ta + tick * tb) / tc
                        if order1:
                            out = run_tick(e.final_ops, (t_f,), tick, ctx)
                            if out is not None:
                                self._raise_planned(out, t_f)
                        else:
                            self._settle_planned(e.final, tick, t_f, recorder)
                    if progress is not None:
                        now = _time.perf_counter()
                        if now - last_report >= progress_interval:
                            last_report = now
                            t1 = (ta + tick * tb) / tc
                            stats.simulated_time = t1 - t0
                            stats.wall_time = now - wall0
                            progress(t1, stats)
        return tick

    #: whether the compiled ticks call the slaves that offer it (``native_calls``: the FMU,
    #: DART, controller, planner, camera and pbvs goal slaves) without a Python frame
    #: (False: every slave call goes through its Python method; tests and benchmarks
    #: compare the two)
    native_slave_calls = True

    def _native_slave_ops(self, segments: list) -> list:
        """The segments with the slave calls (operations 1 and 2 of ``master_loop.c``) of
        the slaves that offer C functions for them (:meth:`Slave.native_calls
        <onorbit_cosim.cosim.slave.Slave.native_calls>`: the FMU slaves' one-call steps
        and updates, the DART slave's driver, the controller's and the planner's compiled
        calls, the camera's and the goal's waits for a frame) as operations 12 and 13, and
        without the update of a slave whose ``update_outputs`` has nothing to compute
        (:func:`~onorbit_cosim.cosim.slave.no_output_refresh`): the same calls into the
        FMUs and the same outputs, without a Python frame; a C call that returns -2
        finishes in the slave's Python. Only where the operation calls the slave's own
        method (not a wrapper put on the instance). The bookkeeping after each step
        (operation 4) reads the byte behind ``terminate_requested``
        (:attr:`Slave.terminate_flag <onorbit_cosim.cosim.slave.Slave.terminate_flag>`)
        instead of the attribute."""
        if not self.native_slave_calls:
            return segments
        nat = {}
        for n, s_ in self.slaves.items():
            get = getattr(s_, "native_calls", None)
            nat[n] = (get() if get is not None else None) or (None, None)

        flags = {n: (s_.terminate_flag, s_._terminate) for n, s_ in self.slaves.items()
                 if type(s_).terminate_requested is Slave.terminate_requested}

        def swap(op):
            if op[0] == 4 and len(op) == 8 and op[1] in flags:
                return (*op, *flags[op[1]])  # the flag's byte read, not the attribute
            if op[0] not in (1, 2):
                return op
            s_ = self.slaves[op[1]]
            step, update = nat[op[1]]
            if op[0] == 1 and step is not None and op[2] == s_.do_step:
                return (12, op[1], *step, op[3], op[4])
            if op[0] == 2 and op[2] == s_.update_outputs:
                if getattr(op[2], "no_output_refresh", False):
                    return _NO_OP  # (in place: a rejected step's n_post counts it)
                if update is not None:
                    return (13, op[1], *update, op[3])
            return op

        return [(first, stride, count, [(e, tuple(map(swap, ops)), offs)
                                        for e, ops, offs in ticks])
                for first, stride, count, ticks in segments]

    def _exact_times(self, ticks, end: int) -> bool:
        """Whether every time of a segment's ticks, up to ``end`` (the first shift past
        it), has a numerator and denominator below 2^53 (master_loop.c's ticks)."""
        span = max((e.at + max((*e.offs, e.nxt, 0)) for e, _, _ in ticks), default=0)
        ta, tb, tc = self._ta, self._tb, self._tc
        return (abs(ta) + (abs(end) + abs(span)) * abs(tb) < _EXACT_INT
                and 0 < tc < _EXACT_INT)

    def _raise_planned(self, out: tuple, t: float) -> None:
        """The error of a tick run in C (``master_loop.c``'s results 1 to 3), as
        :meth:`_run_planned_py` raises it."""
        if out[0] == 1:
            raise self._step_error(out[1], out[2], out[3]) from out[3]
        if out[0] == 2:
            raise self._output_error(out[1], out[2], out[3]) from out[3]
        rejected = out[1]
        self.rejected_by = [n for n, _ in rejected]
        who = (f"slave {rejected[0][0]!r}" if len(rejected) == 1
               else f"slaves {self.rejected_by}")
        raise RunError(
            f"{who} rejected the step from t = {t:g} s (h = {rejected[0][1]:g} s); "
            "enable master.rollback to retry with smaller steps",
            time=t, slave=rejected[0][0],
        )

    def _end_planned(self, plan, e, tick: int, n: str, t_end: float, recorder, run_tick,
                     ctx) -> int:
        """The end of a planned run that slave ``n`` asked for at the visited tick ``e``
        (at ``tick``; ``t_end`` the end of its step), as :meth:`_run_planned_py` ends it:
        every pending refresh, then the stop."""
        ta, tb, tc = self._ta, self._tb, self._tc
        for rel, sym in plan.ending(e):
            at = tick + rel
            t_at = (ta + at * tb) / tc
            if plan.order1:
                out = run_tick(plan.settle_ops1(sym), (t_at,), at, ctx)
                if out is not None:
                    self._raise_planned(out, t_at)
                continue
            sym = plan.settle(sym)
            if sym is not None:
                self._settle_planned(sym, at, t_at, recorder)
        stats = self.stats
        stats.ended_by = n
        t_ter = self.slaves[n].terminated_at
        stats.ended_at = t_ter if t_ter is not None else t_end
        # (the step lengths: e.after compiled, or symbolic in a plan with extrapolation 1)
        tick = self._tick = tick + max(a[2] if plan.order1 else a[3] for a in e.after)
        return tick

    def _run_planned_py(self, plan: _MultiRatePlan, recorder, progress, progress_interval,
                        wall0) -> int:
        """:meth:`_run_planned` in Python (where ``master_loop.c`` is not available, or
        ``native_ticks`` is False)."""
        stats = self.stats
        counts = stats.steps
        jacobi = self.options.algorithm == "jacobi"
        ta, tb, tc = self._ta, self._tb, self._tc
        t0 = float(self.t0)
        settle = self._settle_planned
        last_report = wall0
        tick = self._tick = 0
        for first, stride, count, ticks in plan.segments:
            for shift in range(first, first + count * stride, stride):
                for e in ticks:
                    tick = self._tick = shift + e.at
                    t = (ta + tick * tb) / tc
                    if self.stop_reason is not None:
                        raise RunInterrupted(f"{self.stop_reason} at t = {t:g} s", time=t)
                    if e.settle is not None:
                        settle(e.settle, tick, t, recorder)
                    offs = e.offs  # the step ends (one or two: a list comprehension costs more)
                    ends = ([(ta + (tick + offs[0]) * tb) / tc] if len(offs) == 1
                            else [(ta + (tick + o) * tb) / tc for o in offs])
                    for dst, src in e.pre:
                        dst[...] = src
                    rejected = None
                    for n, do_step, copies, i, post, update in e.steps:
                        for dst, src in copies:
                            dst[...] = src
                        t1 = ends[i]
                        try:
                            ok = do_step(t, t1 - t)
                        except Exception as exc:
                            raise self._step_error(n, t, exc) from exc
                        if not ok:
                            if rejected is None:
                                rejected = []
                            rejected.append((n, t1 - t))
                            if jacobi:
                                continue  # the others step too (as in _interval)
                            break
                        for dst, src in post:
                            dst[...] = src
                        if update is not None:
                            try:
                                update(t1)
                            except Exception as exc:
                                raise self._output_error(n, t1, exc) from exc
                    if rejected is not None:
                        self.rejected_by = [n for n, _ in rejected]
                        who = (f"slave {rejected[0][0]!r}" if len(rejected) == 1
                               else f"slaves {self.rejected_by}")
                        raise RunError(
                            f"{who} rejected the step from t = {t:g} s (h = {rejected[0][1]:g} s); "
                            "enable master.rollback to retry with smaller steps",
                            time=t, slave=rejected[0][0],
                        )
                    ending = None
                    for n, s, record, off, i, fk, fa, fb in e.after:
                        counts[n] += 1
                        if s.terminate_requested:
                            if ending is None:
                                ending = (n, i)
                            t_rec = s.terminated_at if s.terminated_at is not None else ends[i]
                        else:
                            t_rec = ends[i]
                        if record:
                            recorder.sample(n, tick + off, t_rec)
                        if fk:  # (_FiniteCheck.ok, inlined: _finite_parts)
                            if (not _isfinite(sum(fa)) if fk == 1 else
                                    fa(fb) != 0.0 if fk == 2 else
                                    not _isfinite(sum(fa) + sum(fb)) if fk == 4
                                    else not fa()):
                                self._check_finite((n,), tick + off)
                    if ending is not None:
                        # a slave asked to end the simulation: every pending refresh, then stop
                        for rel, sym in plan.ending(e):
                            at = tick + rel
                            sym = plan.settle(sym)
                            if sym is not None:
                                settle(sym, at, (ta + at * tb) / tc, recorder)
                        n, i = ending
                        stats.ended_by = n
                        t_end = self.slaves[n].terminated_at
                        stats.ended_at = t_end if t_end is not None else ends[i]
                        tick = self._tick = tick + max(a[3] for a in e.after)
                        return tick
                    tick = self._tick = tick + e.nxt
                    if e.final is not None:
                        settle(e.final, tick, (ta + tick * tb) / tc, recorder)
                    if progress is not None:
                        now = _time.perf_counter()
                        if now - last_report >= progress_interval:
                            last_report = now
                            t1 = (ta + tick * tb) / tc
                            stats.simulated_time = t1 - t0
                            stats.wall_time = now - wall0
                            progress(t1, stats)
        return tick

    def _settle_planned(self, settle, tick: int, t: float, recorder) -> None:
        """A compiled settle (deferred feedthrough refreshes at ``t``, then their records
        and finite checks, as Master.run's settle)."""
        refresh, record, checks, names, _ = settle
        for n, copies, update in refresh:
            for dst, src in copies:
                dst[...] = src
            if update is not None:
                try:
                    update(t)
                except Exception as exc:
                    raise self._output_error(n, t, exc) from exc
        for n in record:
            recorder.sample(n, tick, t)
        for fk, fa, fb in checks:  # (_FiniteCheck.ok, inlined: _finite_parts)
            if (not _isfinite(sum(fa)) if fk == 1 else
                    fa(fb) != 0.0 if fk == 2 else
                    not _isfinite(sum(fa) + sum(fb)) if fk == 4 else not fa()):
                self._check_finite(names, tick)
                break

    def _interval_with_rollback(self, due, tick, nt) -> None:
        saved = self._save()
        t = self.time(tick)
        self._refresh_feedthrough(due, t)
        if self._interval(due, tick, nt):
            return
        self.stats.rejected += 1
        self._restore(saved, t)
        n = max(nt.values())
        if n <= 1:
            raise RunError(
                f"step rejected at t = {t:g} s with the smallest step (one base step of "
                f"{float(self.tick)} s); cannot reduce further", time=t,
            )
        first = n // 2
        self._interval_with_rollback(due, tick, {k: first for k in due})
        self._interval_with_rollback(due, tick + first, {k: n - first for k in due})

    def _adaptive_interval(self, tick: int, n: int, n_min: int) -> tuple[int, int]:
        """Step doubling from ``tick`` with a trial of ``n`` ticks. Returns (ticks taken,
        suggested next trial)."""
        due = list(self.order)
        while True:
            t = self.time(tick)
            saved = self._save()
            if n < 2:
                # One base step cannot be halved: take it without an estimate.
                self._refresh_feedthrough(due, t)
                if not self._interval(due, tick, {k: n for k in due}):
                    raise RunError(f"step rejected at the smallest step at t = {t:g} s", time=t)
                return n, max(n_min, 2)
            self._refresh_feedthrough(due, t)
            ok_full = self._interval(due, tick, {k: n for k in due})
            y_full = self._monitored().copy() if ok_full else None
            self._restore(saved, t)
            half = n // 2
            self._refresh_feedthrough(due, t)
            ok = self._interval(due, tick, {k: half for k in due})
            if ok:
                self._refresh_feedthrough(due, self.time(tick + half))
                ok = self._interval(due, tick + half, {k: n - half for k in due})
            if ok and ok_full:
                y_half = self._monitored()
                scale = self.options.atol + self.options.rtol * np.abs(y_half)
                err = float(np.max(np.abs(y_half - y_full) / scale)) if y_half.size else 0.0
                if err <= 1.0 or half < n_min:
                    nxt = n * 2 if err < 1.0 / 32 else n
                    return n, nxt
            self.stats.rejected += 1
            self._restore(saved, t)
            if half < n_min:
                raise RunError(
                    f"adaptive step reached the minimum step at t = {t:g} s without meeting the "
                    "tolerance", time=t,
                )
            n = half

    def terminate(self) -> None:
        for s in self.slaves.values():
            try:
                s.terminate()
            except Exception:  # noqa: BLE001 - terminating after a failure must not mask it
                pass
        for s in self.slaves.values():
            try:
                s.free()
            except Exception:  # noqa: BLE001
                pass
