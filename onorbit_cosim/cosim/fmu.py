"""FMU slaves: any FMI 2.0 or FMI 3.0 co-simulation FMU behind the :class:`Slave` protocol.

:class:`FmuSlave` is a thin layer over fmpy's ``FMU2Slave`` / ``FMU3Slave``: every life-cycle
method maps to the FMI function of the same name, so a conformant third-party FMU runs as
it would in any FMI importer.

Ports and parameters come from the model description
(:mod:`onorbit_cosim.cosim.fmu_description`: structured names grouped into vector ports,
every variable type carried exactly, structural parameters); the FMU file is unzipped once
per process (:mod:`onorbit_cosim.cosim.fmu_archive`); inputs and outputs move through typed
C buffers the ports view without copying (:mod:`onorbit_cosim.cosim.fmu_buffers`). fmpy
loads the library and makes the instance; a step's calls (``fmi?Set*``, ``fmi?DoStep``,
``fmi?Get*``: one per variable type) go to the FMU's C functions directly, the other calls
through fmpy. Where no input or output is a String or Binary and a C compiler is
available, ``do_step`` crosses from Python into C once: a helper of ours
(:mod:`~onorbit_cosim.cosim.fmu_step`, compiled once per machine into the cache and called
as a built-in function of a CPython extension, or through ctypes without ``Python.h``)
makes every set, the doStep and every get of a plan built at ``enter_initialization_mode``,
and returns to Python at anything but OK / Warning or an FMI 3 flag, where the Python code
finishes the step as before (the same calls in the same order, tests/cosim/test_fmu_step.py);
``update_outputs`` (direct feedthrough) is one call too, the sets then the gets of the same
plan, and none at all into the FMU when the inputs are bitwise those of the last step (held,
no input derivative) or update and no other FMI call came between (held outputs: the
Gauss-Seidel master's update right after a step; see :meth:`FmuSlave.update_outputs`).
Buffers the ports see in another type (FMI 2 Integer / Enumeration / Boolean, FMI 3
Float32, Int8 ... UInt32, Boolean, Enumeration) are converted in Python before the call
(sets) and after it (gets). Otherwise each call is a ctypes call with arguments built once
(:func:`~onorbit_cosim.cosim.fmu_buffers.c_function`); ``one_call_step = False`` chooses
that path.

Life cycle
----------
FMI 2.0: ``fmi2Instantiate``, ``fmi2SetupExperiment``, parameters, ``fmi2Enter/
ExitInitializationMode``, ``fmi2DoStep`` ..., ``fmi2Terminate``, ``fmi2FreeInstance``.
FMI 3.0: ``fmi3InstantiateCoSimulation`` with ``earlyReturnAllowed`` = the FMU's
``mightReturnEarlyFromDoStep`` and ``eventModeUsed`` = ``hasEventMode`` and
``mightReturnEarlyFromDoStep`` (Event Mode serves the events an FMU returns early at; an FMU
that refuses ``eventModeUsed = true`` although it declares ``hasEventMode`` is instantiated
again without), [Configuration Mode for structural parameters], parameters,
``fmi3Enter/ExitInitializationMode``; then, with Event Mode, ``fmi3UpdateDiscreteStates``
until settled and ``fmi3EnterStepMode``; without it the instance is in Step Mode already and
``fmi3EnterStepMode`` is never called (the standard allows it only from Event Mode);
``fmi3DoStep`` ..., ``fmi3Terminate``, ``fmi3FreeInstance``. ``fmi?Terminate`` is called only
from the states that allow it (not after an FMU error). ``noSetFMUStatePriorToCurrentPoint``
is true unless the master may restore an earlier state (rollback, adaptive stepping:
:attr:`Slave.may_restore_state`).

Early return (FMI 3.0, ``fmi3DoStep`` ``earlyReturn``): the master's communication points are
fixed (integer ticks), so :meth:`FmuSlave.do_step` completes the step ``[t, t + h]`` itself:
after a return at ``lastSuccessfulTime`` < ``t + h`` it calls ``fmi3DoStep`` again from
``lastSuccessfulTime`` (so the FMU's time and ``currentCommunicationPoint`` always agree) to
``t + h``, as often as the FMU returns early; inputs keep the values set at ``t``. With Event
Mode, an ``eventHandlingNeeded`` (and a ``nextEventTime`` reached, to which a step is then
shortened) is handled first: ``fmi3EnterEventMode``, ``fmi3UpdateDiscreteStates`` until
settled, ``fmi3EnterStepMode``. Outputs are read at ``t + h`` only: the master records its own
communication points, not the FMU's intermediate ones (fmpy's ``simulate_fmu`` records those
too; its values at the communication points are the same, tests/cosim/test_fmi_conformance.py).
``terminateSimulation`` (from ``fmi3DoStep`` or ``fmi3UpdateDiscreteStates``) ends the step
at the time reached.

An FMU asking to end the simulation (FMI 3 ``terminateSimulation`` from ``fmi3DoStep``;
FMI 2 ``fmi2Discard`` with ``fmi2GetBooleanStatus(fmi2Terminated)`` true, at
``fmi2LastSuccessfulTime``) sets :attr:`Slave.terminate_requested` and
:attr:`Slave.terminated_at`; the master records that point and ends the run normally.

Errors: a missing file, an FMU without co-simulation (model exchange only, or scheduled
execution), an unsupported FMI version raise :class:`SlaveError` (bad input). An FMU
function returning ``fmiError``/``fmiFatal`` raises :class:`FmuCallError` (a SlaveError)
naming the slave, the FMU file, the call, the time and the messages the FMU logged; the run
reports it as a failure (exit 1). ``fmiDiscard`` from ``doStep`` rejects the step
(``do_step`` returns False).
"""

from __future__ import annotations

import ctypes
import os
import pickle
import weakref
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .fmu_archive import extracted, guard_process_exit
from .fmu_buffers import TypedBuffer, c_function, fn_suffix
from .fmu_description import (
    FMI_CTYPES,
    PORT_TYPE,
    VariableGroup,
    parse_start,
    port_dependencies,
    read_description,
    unit_of,
    variable_groups,
)
from .slave import Param, Port, Slave, SlaveError

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]


class FmuCallError(SlaveError):
    """An FMU function returned fmiError / fmiFatal (or raised): a failure of the FMU during
    the run, reported as a run failure (exit 1), not as bad input."""



class FmuState:
    """A saved FMU state (``fmi?GetFMUstate``) plus the outputs at that time.

    The FMU-side memory is freed when this object is garbage collected.
    """

    __slots__ = ("handle", "y", "time", "next_event", "_finalizer", "__weakref__")

    def __init__(self, slave: FmuSlave, handle, y: dict[str, np.ndarray], time: float,
                 next_event: float | None = None):
        self.handle = handle
        self.y = y
        self.time = time
        self.next_event = next_event  # FMI 3 nextEventTime at that time (Event Mode)
        self._finalizer = weakref.finalize(self, FmuSlave._free_state, weakref.ref(slave), handle)


# FMI 2 log messages. fmpy's C proxy (``fmpy.logging.addLoggerProxy``), which formats an
# FMU's printf-style message before Python sees it, keeps ONE process-wide target: the logger
# of the last callbacks structure it was given, for every FMI 2 FMU of the process (fmpy's
# own default callbacks included). A per-slave ctypes callback there is freed with its
# slave, and the next FMU that logs calls freed memory (a crash that depends on when the
# garbage collector ran), and messages reach whichever slave was made last. So every slave
# hands the proxy the same callback, made once and never freed; it routes each message by
# the componentEnvironment the FMU passes back (one id per slave) and gives messages of
# other FMUs (fmpy.simulate_fmu's, say) to fmpy's own printLogMessage, as fmpy would.
_LOG_ROUTES: dict[int, weakref.WeakMethod] = {}
_LOG_ENV_IDS = __import__("itertools").count(1)
_LOG_DISPATCHER = None


def _fmi2_log_dispatcher(logger_type):
    global _LOG_DISPATCHER
    if _LOG_DISPATCHER is None:
        from fmpy.fmi1 import printLogMessage

        def dispatch(env, instance, status, category, message):
            ref = _LOG_ROUTES.get(env or 0)
            record = ref() if ref is not None else None
            if record is not None:
                record(status, category, message)
            elif ref is None:
                printLogMessage(env, instance, status, category, message)

        _LOG_DISPATCHER = logger_type(dispatch)
    return _LOG_DISPATCHER


def _converting(fn, set_convs: tuple, get_convs: tuple):
    """``fn(plan)`` (``oc_fmu_step`` / ``oc_fmu_update``) with the set converters run before
    it and, when it made every call (returned 0), the get converters after it (not after
    an ``oc_fmu_update`` that needed no call, 2: the outputs are those converted last)."""
    def call(plan):
        for conv in set_convs:
            conv()
        stopped = fn(plan)
        if not stopped:
            for conv in get_convs:
                conv()
        return stopped
    return call


class FmuSlave(Slave):
    """A co-simulation FMU (FMI 2.0 or 3.0) run through fmpy.

    ``FmuSlave(name, path, **params)``: ``path`` is the ``.fmu`` file; ``params`` are FMU
    parameters by name (vector parameters as lists). Ports and parameters are read from
    the model description (see the module docstring); call :meth:`describe` or
    :func:`describe_fmu` for the table.

    The FMU is instantiated at :meth:`setup_experiment` (or at
    :meth:`enter_initialization_mode` if that is called first); parameters set with
    :meth:`set_parameters` are written to the FMU before ``enterInitializationMode``.

    :meth:`do_step` and :meth:`update_outputs` are one call into C where the FMU's buffers
    allow it (see the module docstring and :attr:`one_call_step`): set + doStep + get of
    Perturbation on 15 links 6.1 / 5.6 us (FMI 2 / 3) instead of 8.5 / 9.1 us, Simple Orbit
    2.6 / 2.7 us instead of 4.0 / 4.9 us, both paths timed in one run
    (benchmarks/bench_native_fmus.py, load 1.4); update_outputs of Perturbation 5.6 / 5.1 us
    instead of 6.6 / 6.4 us, the Gain test FMU's step (an Integer output: a converter)
    4.4 / 4.3 us instead of 7.3 / 8.6 us (the same benchmark, load 1.0). Held outputs
    (:meth:`update_outputs` with the inputs of the last step: no FMI call): a Perturbation
    step + ``update_outputs(t + h)`` 6.7 / 6.5 us instead of 7.4 / 7.1 us, the update alone
    1.2 / 1.3 us instead of 2.0 / 2.0 us, Gain's step + update 5.8 / 5.5 us instead of
    7.5 / 7.0 us (``reuse_held_outputs`` false, timed alternately; the same benchmark's
    ``--update-only``, load 2.0).
    """

    type_name = "fmu"
    #: a step as one call into C where the plan allows (:mod:`~onorbit_cosim.cosim.fmu_step`);
    #: False (on the class or an instance, before ``enter_initialization_mode``): the Python
    #: path, three ctypes calls per step (the same calls, for comparisons)
    one_call_step = True
    #: ``update_outputs`` with the inputs of the last set makes no FMI call (one-call path;
    #: see :meth:`update_outputs`); False (before ``enter_initialization_mode``): every
    #: ``update_outputs`` makes its sets and gets (for comparisons)
    reuse_held_outputs = True

    def __init__(self, name: str = "fmu", path: str | os.PathLike | None = None, **params: Any):
        if path is None:
            raise SlaveError(f"slave {name!r}: an FMU slave needs the path of a .fmu file")
        super().__init__(name, **params)  # parameters are applied after this __init__
        self.path = Path(path)
        self.model_description = md = read_description(self.path, name)
        self.fmi3 = md.fmiVersion.startswith("3")
        cs = md.coSimulation
        self.model_identifier = cs.modelIdentifier
        self.can_get_set_state = bool(cs.canGetAndSetFMUstate)
        self.can_serialize_state = bool(getattr(cs, "canSerializeFMUstate", False))
        self.can_interpolate_inputs = bool(
            not self.fmi3 and getattr(cs, "canInterpolateInputs", False)
        )
        # the slave's clock and its count of the FMU's log messages in C memory (the
        # properties _time and _n_logged): the master's compiled tick steps the slave
        # without Python (native_calls), through fmu_step.c's oc_native
        self._clock, self._logged = ctypes.c_double(0.0), ctypes.c_longlong(0)
        self._native = self._native_fns = None
        self._sizes: dict[int, int] = {}  # structural parameter values by value reference
        self._describe(name)
        self._user_params: set[str] = set()
        self._fmu = None
        self._fmi_state = "none"  # instantiated | initialization | step | terminated | error
        self._unzipdir: str | None = None
        self._log: deque[str] = deque(maxlen=200)
        self._n_logged = 0
        self._in: list[TypedBuffer] = []
        self._out: list[TypedBuffer] = []
        self._has_der = False
        self._push_calls: list = []  # (C function, arguments, converter) per buffer
        self._pull_calls: list = []
        self._one_call = None  # the one-call step (_bind_one_call)
        self._one_update = None  # the one-call update_outputs (_bind_one_call)
        self._fresh = None  # the one-call plans' flag of held outputs (_bind_one_call)
        self._time = 0.0
        # FMI 3 early return: allowed when the FMU says it might (mightReturnEarlyFromDoStep;
        # do_step then completes the step). Event Mode: used when the FMU has it and might
        # return early, for the events it returns early at; an FMU without early return
        # handles its events inside fmi3DoStep (eventModeUsed = false)
        self.early_return_allowed = bool(self.fmi3
                                         and getattr(cs, "mightReturnEarlyFromDoStep", False))
        self.event_mode_used = bool(self.early_return_allowed
                                    and getattr(cs, "hasEventMode", False))
        self._next_event: float | None = None  # nextEventTime of the last Event Mode
        self._setup_done = False  # fmi2SetupExperiment / fmi3 instantiation done
        self._log_env: int | None = None  # componentEnvironment of the FMI 2 log route

    # ------------------------------------------------------------------ description
    def _describe(self, name: str) -> None:
        """Ports and parameters from the model description (arrays sized by the structural
        parameter values in ``self._sizes``)."""
        md = self.model_description
        port_groups, param_groups = variable_groups(md, name, self.path, self._sizes)
        self._port_groups = {g.name: g for g in port_groups}
        self._param_groups = {g.name: g for g in param_groups}
        try:
            self._params = tuple(self._make_param(g) for g in param_groups)
            self._fixed_ports = self._make_ports(md, port_groups)
        except ValueError as e:  # a start value that is not a number, a bad port size
            raise SlaveError(f"slave {name!r}: FMU {str(self.path)!r}: {e}") from None
        self._structural = {g.name for g in param_groups
                            if g.causality == "structuralParameter"}

    def _make_param(self, g: VariableGroup) -> Param:
        v = g.elements[0].variable
        desc = v.description or ""
        if g.causality == "structuralParameter":
            desc = (desc + " [structural parameter: set in Configuration Mode]").strip()
        if g.type_name == "String" and g.size == 1:
            return Param(g.name, v.start, "1", desc, kind="string")
        if g.type_name == "Binary" and g.size == 1:
            return Param(g.name, v.start or "", "1", desc + " (hex)", kind="string")
        if g.type_name in ("String", "Binary"):
            raise SlaveError(f"{self._where()}: parameter {g.name!r} is an array of "
                             f"{g.type_name} values, which this importer does not set")
        start = []
        for e in g.elements:
            s = parse_start(e.variable, e.count)
            start += s if s is not None else [0.0] * e.count
        if (g.size > 1 or g.elements[0].index != () or g.elements[0].count > 1
                or getattr(v, "dimensions", None)):  # an array (of one element, maybe)
            return Param(g.name, np.array(start), unit_of(v), desc, kind="array", size=g.size)
        kind = FMI_CTYPES[g.type_name][1]
        if kind == "bool":
            return Param(g.name, bool(start[0]), "1", desc, kind="boolean")
        if kind == "int":
            return Param(g.name, int(start[0]), unit_of(v), desc, kind="integer")
        return Param(g.name, float(start[0]), unit_of(v), desc, kind="real")

    def _make_ports(self, md, groups: Sequence[VariableGroup]) -> list[Port]:
        port_of_variable = {e.variable.name: g.name for g in groups for e in g.elements}
        deps = port_dependencies(md, port_of_variable)
        ports = []
        for g in groups:
            v = g.elements[0].variable
            start = None
            ptype = PORT_TYPE.get(g.type_name, "float64")
            if g.causality == "input":
                vals = []
                fill = {"string": "", "binary": b""}.get(ptype, 0)
                for e in g.elements:
                    s = parse_start(e.variable, e.count)
                    vals += s if s is not None else [fill] * e.count
                if len(vals) != g.size:  # e.g. an array resized by a structural parameter
                    vals = (vals * g.size)[:g.size] if len(vals) == 1 else \
                        (vals + [fill] * g.size)[:g.size]
                start = vals[0] if g.size == 1 else tuple(vals)
            dep: tuple[str, ...] | None = ()
            if g.causality == "output":
                dep = deps.get(g.name, None)
            ports.append(Port(g.name, g.causality, g.size, unit_of(v), v.description or "",
                              start=start, depends_on=dep, type=ptype))
        return ports

    def parameter_list(self) -> Sequence[Param]:
        return self._params

    def ports(self) -> list[Port]:
        return list(self._fixed_ports)

    def set_parameters(self, values: Mapping[str, Any]) -> None:
        values = dict(values)
        structural = {k: values.pop(k) for k in list(values) if k in self._structural}
        if structural:
            # sizes first: arrays (ports and array parameters) sized by them change size
            super().set_parameters(structural)
            self._user_params.update(structural)
            by_name = {v.name: v.valueReference for v in self.model_description.modelVariables}
            for k in structural:
                self._sizes[by_name[k]] = int(self.p[k])
            kept = {k: self.p[k] for k in self._user_params}
            self._describe(self.name)
            self.p = {prm.name: prm.default for prm in self._params}
            self.p.update(kept)
        for key, value in values.items():
            g = self._param_groups.get(key)
            if (g is not None and g.type_name == "String"
                    and isinstance(value, (list, tuple, np.ndarray))):
                # numbers for a String parameter (how fmu_export exposes arrays of any
                # length): whitespace-separated, full precision
                values[key] = " ".join(repr(float(x)) for x in np.ravel(value))
        super().set_parameters(values)
        self._user_params.update(values)

    # ------------------------------------------------------------------- FMI calls
    def _where(self, t: float | None = None) -> str:
        at = f" at t = {t!r}" if t is not None else ""
        return f"slave {self.name!r} (FMU {str(self.path)!r}){at}"

    def _messages(self, since: int) -> str:
        new = self._n_logged - since
        msgs = list(self._log)[-new:] if new > 0 else list(self._log)[-3:]
        return ("; FMU log: " + " | ".join(msgs)) if msgs else "; the FMU logged no message"

    def _fail(self, what: str, status: int, since: int, t: float | None = None):
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        if status >= 3:
            self._fmi_state = "fatal" if status == 4 else "error"
        raise FmuCallError(
            f"{self._where(t)}: {what} returned {label}" + self._messages(since)
        )

    def _call(self, what: str, fn, *args, t: float | None = None):
        from fmpy.fmi1 import FMICallException

        since = self._n_logged
        if self._fresh is not None:  # another FMI call: the held outputs are not known
            self._fresh.value = 0
        try:
            return fn(*args)
        except FMICallException as e:
            self._fail(what, e.status, since, t)
        except SlaveError:
            raise
        except Exception as e:
            raise FmuCallError(f"{self._where(t)}: {what} failed: {e}"
                               + self._messages(since)) from None

    def _record(self, status: int, category: bytes | None, message: bytes | None) -> None:
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        text = (message or b"").decode("utf-8", "replace")
        cat = (category or b"").decode("utf-8", "replace")
        self._log.append(f"[{label}] {cat + ': ' if cat else ''}{text}")
        self._n_logged += 1

    @property
    def _time(self) -> float:
        """The slave's time (s): where its last step ended."""
        return self._clock.value

    @_time.setter
    def _time(self, value: float) -> None:
        self._clock.value = value

    @property
    def _n_logged(self) -> int:
        """The number of messages the FMU has logged so far."""
        return self._logged.value

    @_n_logged.setter
    def _n_logged(self, value: int) -> None:
        self._logged.value = value

    def native_calls(self):
        """``(step, update)``, each ``(function, ctx, continuation)``: fmu_step.c's
        ``oc_native_step(ctx, t, h)`` and ``oc_native_update(ctx, t)`` (addresses) and the
        address of their ``ctx`` for this instance, with which the master's compiled tick
        (``master_loop.c``, operations 12 and 13; :meth:`Slave.native_calls
        <onorbit_cosim.cosim.slave.Slave.native_calls>`) makes :meth:`do_step` and
        :meth:`update_outputs` without a Python frame: the same one call into C, and what
        the one-call path does around it (the times, ``_time``, ``_n_logged`` for
        messages); 1 from a complete call, -2 from one that stopped, which the
        continuations :meth:`_native_stopped` / :meth:`_native_update_stopped` then finish
        as those methods do. None where the step is not always that one call: no one-call
        plan (Python path, converters between buffer and port types), FMI 3 with Event
        Mode (time events split steps), a slave that asked to end the run, or
        ``do_step`` / ``update_outputs`` replaced on the instance (a wrapper sees every
        call). Valid until the next :meth:`enter_initialization_mode`."""
        fns = self._native_fns  # (the extension module's; None: ctypes functions)
        if (fns is None or self._one_call is None or self._one_update is None
                or (self.fmi3 and self.event_mode_used) or self.terminate_requested
                or "do_step" in vars(self) or "update_outputs" in vars(self)):
            return None
        from . import fmu_step

        step_plan = self._one_call[2][not self.may_restore_state]
        c = fmu_step.OcNative(step=step_plan, update=self._one_update[1],
                              times=ctypes.addressof(self._one_times),
                              clock=ctypes.addressof(self._clock),
                              n_logged=ctypes.addressof(self._logged), since=0)
        self._native = c
        ctx = ctypes.addressof(c)
        return ((fns[0], ctx, self._native_stopped),
                (fns[1], ctx, self._native_update_stopped))

    def _native_stopped(self, t: float, h: float) -> bool:
        """A step of ``oc_native_step`` stopped: :meth:`do_step` from there."""
        return self._one_call_stopped(t, h, self._native.since)

    def _native_update_stopped(self, t: float) -> None:
        """An update of ``oc_native_update`` stopped: :meth:`update_outputs`' error."""
        self._update_failed(self._native.since, t)

    @property
    def log_messages(self) -> list[str]:
        """The most recent messages the FMU logged (at most 200)."""
        return list(self._log)

    def _instantiate(self) -> None:

        if self._fmu is not None:
            return
        md = self.model_description
        self._unzipdir = extracted(self.path)
        kwargs = dict(guid=md.guid, unzipDirectory=self._unzipdir,
                      modelIdentifier=self.model_identifier, instanceName=self.name)
        since = self._n_logged
        try:
            if self.fmi3:
                from fmpy.fmi3 import FMU3Slave

                fmu = FMU3Slave(**kwargs)

                def log3(env, status, category, message):
                    self._record(status, category, message)

                try:
                    fmu.instantiate(logMessage=log3, loggingOn=False,
                                    eventModeUsed=self.event_mode_used,
                                    earlyReturnAllowed=self.early_return_allowed)
                except Exception:
                    if not self.event_mode_used:
                        raise
                    # an FMU declaring hasEventMode that refuses eventModeUsed = true (the
                    # reference Roberts FMU): without Event Mode, as the FMU allows
                    self.event_mode_used = False
                    fmu = FMU3Slave(**kwargs)
                    fmu.instantiate(logMessage=log3, loggingOn=False, eventModeUsed=False,
                                    earlyReturnAllowed=self.early_return_allowed)
            else:
                from fmpy import calloc, free
                from fmpy.fmi2 import (
                    FMU2Slave,
                    fmi2CallbackAllocateMemoryTYPE,
                    fmi2CallbackFreeMemoryTYPE,
                    fmi2CallbackFunctions,
                    fmi2CallbackLoggerTYPE,
                )

                fmu = FMU2Slave(**kwargs)

                cb = fmi2CallbackFunctions()
                cb.logger = _fmi2_log_dispatcher(fmi2CallbackLoggerTYPE)
                cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
                cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
                # the FMU hands this back with every message: it names this slave
                self._log_env = next(_LOG_ENV_IDS)
                cb.componentEnvironment = self._log_env
                _LOG_ROUTES[self._log_env] = weakref.WeakMethod(self._record)
                try:  # fmpy's C proxy formats printf-style messages before our logger
                    from fmpy.logging import addLoggerProxy

                    addLoggerProxy(ctypes.byref(cb))
                except Exception:
                    pass
                self._callbacks = cb
                fmu.instantiate(callbacks=cb, loggingOn=False)
        except Exception as e:
            raise FmuCallError(f"{self._where()}: cannot instantiate: {e}"
                               + self._messages(since)) from None
        self._fmu = fmu
        self._fmi_state = "instantiated"
        self._enable_error_logging()
        self._lib = fmu.dll
        guard_process_exit(fmu.dll)
        self._component = ctypes.c_void_p(fmu.component)

    def _enable_error_logging(self) -> None:
        """Switch on the FMU's standard warning/error log categories (not its debug
        chatter), so that its error messages reach :attr:`log_messages`; pythonfmu FMUs
        log nothing at all otherwise."""
        wanted = {"logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal"}
        cats = [c.name for c in getattr(self.model_description, "logCategories", []) or []
                if c.name in wanted]
        if not cats:
            return
        try:
            self._fmu.setDebugLogging(True, cats)
        except Exception:  # logging is a convenience: an FMU may refuse it
            pass

    def setup_experiment(self, start_time: float = 0.0, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        super().setup_experiment(start_time, stop_time, tolerance)
        self._instantiate()
        if not self.fmi3:
            self._call("fmi2SetupExperiment", self._fmu.setupExperiment, tolerance,
                       self.start_time, self.stop_time, t=self.start_time)
        self._setup_done = True

    def _write_parameters(self, structural: bool = False) -> None:
        """Write the parameters set by the user (``structural``: only the structural ones,
        in Configuration Mode; else the others)."""
        for key in sorted(self._user_params):
            if (key in self._structural) != structural:
                continue
            g = self._param_groups[key]
            value = self.p[key]
            if g.type_name in ("String", "Binary"):
                if g.type_name == "Binary":
                    try:
                        value = bytes.fromhex(str(value))
                    except ValueError:
                        raise SlaveError(f"{self._where()}: parameter {key!r} is Binary: "
                                         f"expected a hex string, got {value!r}") from None
                self._set_variables(g, [value])
            elif g.type_name in ("Int64", "UInt64"):
                vals = np.ravel(np.asarray(value, dtype=object))
                self._set_variables(g, [int(x) for x in vals])
            else:
                vals = np.atleast_1d(np.asarray(value, dtype=float)).reshape(-1)
                self._set_variables(g, list(vals))

    def _set_variables(self, g: VariableGroup, values: list) -> None:
        fmu = self._fmu
        suffix = fn_suffix(self.fmi3, g.type_name)
        setter = getattr(fmu, "set" + suffix)
        kind = FMI_CTYPES.get(g.type_name, (None, "string"))[1]
        if g.type_name == "Binary":
            kind = "binary"
        conv = {"float": float, "int": lambda x: x if isinstance(x, int) else int(round(x)),
                "bool": bool, "string": str, "binary": bytes}[kind]
        i = 0
        for e in g.elements:
            chunk = [conv(x) for x in values[i:i + e.count]]
            i += e.count
            self._call(f"set{suffix}({e.variable.name!r})", setter,
                       [e.variable.valueReference], chunk, t=self.start_time)

    def enter_initialization_mode(self) -> None:
        if self._fmu is None or not self._setup_done:
            self.setup_experiment(self.start_time, self.stop_time, self.tolerance)
        if self.fmi3 and self._structural & self._user_params:
            t0 = self.start_time
            self._call("fmi3EnterConfigurationMode", self._fmu.enterConfigurationMode, t=t0)
            self._write_parameters(structural=True)
            self._call("fmi3ExitConfigurationMode", self._fmu.exitConfigurationMode, t=t0)
        self._write_parameters()
        if self.fmi3:
            self._call("fmi3EnterInitializationMode", self._fmu.enterInitializationMode,
                       self.tolerance, self.start_time, self.stop_time, t=self.start_time)
        else:
            self._call("fmi2EnterInitializationMode", self._fmu.enterInitializationMode,
                       t=self.start_time)
        self._fmi_state = "initialization"
        self._build_buffers()

    def _build_buffers(self) -> None:
        """Typed buffers and the numpy views ``self.u``/``self.y``/``self.du`` into them."""
        self.u, self.y, self.du = {}, {}, {}
        self._in, self._out = [], []
        for causality, target, bufs, direction in (
            ("input", self.u, self._in, "Set"), ("output", self.y, self._out, "Get"),
        ):
            groups = [self._port_groups[p.name] for p in self.port_list()
                      if p.causality == causality]
            by_type: dict[str, list[VariableGroup]] = {}
            for g in groups:
                by_type.setdefault(g.type_name, []).append(g)
            for type_name, gs in by_type.items():
                elements = [e for g in gs for e in g.elements]
                buf = TypedBuffer(self._lib, self._component, self.fmi3, type_name,
                                  direction, elements)
                bufs.append(buf)
                i = 0
                for g in gs:
                    target[g.name] = buf.values[i:i + g.size]
                    i += g.size
        for p in self.port_list():
            if p.causality == "input":
                start = p.start_array()
                if start is not None:
                    self.u[p.name][:] = start
        for p in self.outputs():  # strings / bytes before the first get
            if p.type in ("string", "binary"):
                self.y[p.name][:] = "" if p.type == "string" else b""
        self._has_der = False
        if self.can_interpolate_inputs:
            real_in = [self._port_groups[p.name] for p in self.inputs()
                       if self._port_groups[p.name].type_name == "Real"]
            if real_in:
                elements = [e for g in real_in for e in g.elements]
                n = len(elements)
                self._der_fn = c_function(self._lib, "fmi2SetRealInputDerivatives")
                self._der_vr = (ctypes.c_uint * n)(*[e.variable.valueReference
                                                     for e in elements])
                self._der_order = (ctypes.c_int * n)(*([1] * n))
                self._der_buf = (ctypes.c_double * n)()
                self._der_n = n
                self._der_args = (self._component, self._der_vr, ctypes.c_size_t(n),
                                  self._der_order, self._der_buf)
                self._has_der = True
                view = np.ctypeslib.as_array(self._der_buf)
                i = 0
                for g in real_in:
                    self.du[g.name] = view[i:i + g.size]
                    i += g.size
        for p in self.inputs():  # non-interpolated inputs still get a du array
            self.du.setdefault(p.name, np.zeros(p.size))
        # fmi?DoStep(instance, currentCommunicationPoint, communicationStepSize,
        # noSetFMUStatePriorToCurrentPoint[, the FMI 3 out-pointers]) through c_function:
        # every argument a ctypes object built here, the two times c_double objects whose
        # value is set before each call (the flag: fmi2Boolean = int, fmi3Boolean = C bool);
        # _step_args[noSetFMUStatePriorToCurrentPoint] is the whole argument tuple
        self._do_step_fn = c_function(self._lib, "fmi3DoStep" if self.fmi3 else "fmi2DoStep")
        self._c_t, self._c_h = ctypes.c_double(), ctypes.c_double()
        flag = ctypes.c_bool if self.fmi3 else ctypes.c_int
        ptrs: tuple = ()
        if self.fmi3:
            # eventHandlingNeeded, terminateSimulation, earlyReturn: three bytes of one
            # 4-byte word, read in one go after each step (_any_flag)
            mem = (ctypes.c_bool * 4)()
            self._flags = [ctypes.c_bool.from_buffer(mem, i) for i in range(3)]
            self._any_flag = ctypes.c_uint32.from_buffer(mem)
            self._terminate_flag = self._flags[1]
            self._last_time = ctypes.c_double()
            ptrs = (*(ctypes.pointer(f) for f in self._flags), ctypes.pointer(self._last_time))
            self._flag_mem = mem
        self._step_args = tuple((self._component, self._c_t, self._c_h, flag(no_prior), *ptrs)
                                for no_prior in (False, True))
        self._push_calls = [b.call for b in self._in]
        self._pull_calls = [b.call for b in self._out]
        self._bind_one_call()

    def _bind_one_call(self) -> None:
        """``self._one_call``: (``oc_fmu_step``, a float64 memoryview of the (t, h) array its
        plans read, the plans' addresses by ``noSetFMUStatePriorToCurrentPoint``) and
        ``self._one_update``:
        (``oc_fmu_update``, its plan's address) when a step can be one call into C
        (:mod:`~onorbit_cosim.cosim.fmu_step`): no String or Binary buffer,
        :attr:`one_call_step` true and the helper library available; else None (the Python
        path, the same calls). A buffer of another type than its ports' (FMI 2 Integer /
        Boolean; FMI 3 other than Float64, Int64, UInt64) is converted before the call
        (sets) and after it when every call was made (gets; :meth:`_failed_get` when one
        failed), as the Python path converts it next to its call: the two C functions are
        then wrapped in :func:`_converting`, else called as they are (nothing added to a
        step of an FMU without converters)."""
        self._one_call = self._one_update = self._fresh = self._native_fns = None
        if not self.one_call_step or any(b.kind in ("string", "binary")
                                         for b in self._in + self._out):
            return
        from . import fmu_step

        fns = fmu_step.builtin_and_native()  # built-in functions taking an int address
        address = int
        if fns is not None:
            fns, self._native_fns = fns[:2], fns[2]
        else:  # the ctypes functions
            fns, address = (fmu_step.library(), fmu_step.update_function()), ctypes.c_void_p
            if fns[0] is None or fns[1] is None:
                return
        step, update = fns
        kind = fmu_step.FMI3 if self.fmi3 else fmu_step.FMI2
        sets = [(b.fn, kind, b.vr, b.n_vr, b.cbuf, b.n_values, None) for b in self._in]
        names = [b.fn.__name__ for b in self._in]
        if self._has_der:
            sets.append((self._der_fn, fmu_step.FMI2_DER, self._der_vr, self._der_n,
                         self._der_buf, self._der_n, self._der_order))
            names.append("fmi2SetRealInputDerivatives")
        gets = [(b.fn, kind, b.vr, b.n_vr, b.cbuf, b.n_values, None) for b in self._out]
        fresh = ctypes.c_longlong(0) if self.reuse_held_outputs else None
        times, plans, self._one_keep = fmu_step.build_plans(
            self._component, self._do_step_fn, self.fmi3, sets, gets,
            getattr(self, "_flag_mem", None) if self.fmi3 else None,
            self._last_time if self.fmi3 else None, fresh)
        self._fresh = fresh
        self._one_plans = plans
        self._one_names = (names, [b.fn.__name__ for b in self._out])
        set_convs = tuple(b.call[2] for b in self._in if b.call[2] is not None)
        self._one_get_conv_list = [b.call[2] for b in self._out]  # by get, None: no converter
        get_convs = tuple(c for c in self._one_get_conv_list if c is not None)
        addr = tuple(address(ctypes.addressof(p)) for p in plans)
        if set_convs or get_convs:
            step, update = (_converting(step, set_convs, get_convs),
                            _converting(update, set_convs, get_convs))
            self._native_fns = None  # (the converters are Python)
        # (t, h) written through a memoryview: 50 ns less per step than ctypes' item setter
        self._one_times = times
        self._one_call = (step, memoryview(times).cast("B").cast("d"), addr[:2])
        self._one_update = (update, addr[2])

    def _set_inputs(self, since: int, t: float) -> None:
        """The value sets one by one (the path without a plan): each buffer's converter,
        then its ``fmi?Set*``; an error names the call, ``t`` and the FMU's messages since
        ``since``. Clears the flag of held outputs (these calls are not the plan's)."""
        if self._fresh is not None:
            self._fresh.value = 0
        for fn, args, conv in self._push_calls:
            if conv is not None:
                conv()
            st = fn(*args)
            if st > 1:
                self._fail(fn.__name__, st, since, t)

    def _get_outputs(self, since: int, t: float) -> None:
        """The gets one by one: each buffer's ``fmi?Get*``, then its converter."""
        for fn, args, conv in self._pull_calls:
            st = fn(*args)
            if st > 1:
                self._fail(fn.__name__, st, since, t)
            if conv is not None:
                conv()

    def exit_initialization_mode(self) -> None:
        t0 = self.start_time
        self._set_inputs(self._n_logged, t0)
        self.terminate_requested = False
        self.terminated_at = None
        self._call("fmi3ExitInitializationMode" if self.fmi3 else "fmi2ExitInitializationMode",
                   self._fmu.exitInitializationMode, t=t0)
        if self.event_mode_used:
            # FMI 3 with eventModeUsed: the instance is in Event Mode now; settle it and
            # go to Step Mode. Without it, the instance is in Step Mode already
            # (fmi3EnterStepMode is only allowed from Event Mode)
            self._fmi_state = "event"
            self._update_discrete_states(t0)
            if not self.terminate_requested:
                self._call("fmi3EnterStepMode", self._fmu.enterStepMode, t=t0)
                self._fmi_state = "step"
        else:
            self._fmi_state = "step"
        self._get_outputs(self._n_logged, t0)
        self._time = t0
        self._initialized = True

    def do_step(self, t: float, h: float) -> bool:
        """``fmi?DoStep(t, h)`` after writing ``self.u`` (and ``self.du`` when the FMU can
        interpolate inputs); ``self.y`` holds the outputs at ``t + h``. False on discard.

        One call into C (``oc_fmu_step``, :mod:`~onorbit_cosim.cosim.fmu_step`) makes the
        sets, the doStep and the gets when the instance has a plan (``self._one_call``) and
        no FMI 3 time event falls inside the step; anything else than OK / Warning, or an
        FMI 3 flag, returns to Python, which finishes the step as the Python path does."""
        one = self._one_call
        if one is not None:
            nxt = self._next_event
            if nxt is None or not t < nxt < t + h:
                since = self._n_logged
                step, times, plans = one
                times[0] = t
                times[1] = h
                if step(plans[not self.may_restore_state]):
                    return self._one_call_stopped(t, h, since)
                t_end = t + h
                if self.terminate_requested:
                    self.terminated_at = t_end
                self._time = t_end
                return True
        since = self._n_logged
        self._set_inputs(since, t)
        if self._has_der:
            st = self._der_fn(*self._der_args)
            if st > 1:
                self._fail("fmi2SetRealInputDerivatives", st, since, t)
        # noSetFMUStatePriorToCurrentPoint: true unless the master may restore an earlier
        # state (rollback, adaptive step doubling)
        no_prior = not self.may_restore_state
        h1 = h
        if self.fmi3:  # up to a time event inside the step (nextEventTime, Event Mode only)
            nxt = self._next_event
            if nxt is not None and t < nxt < t + h:
                h1 = nxt - t
        self._c_t.value = t
        self._c_h.value = h1
        st = self._do_step_fn(*self._step_args[no_prior])
        if st > 1 or (self.fmi3 and (self._any_flag.value or h1 != h)):
            return self._after_do_step(t, h, h1, no_prior, since, st)
        t_end = t + h  # the common case, inline (the end of _after_do_step)
        if self.terminate_requested:
            self.terminated_at = t_end
        self._get_outputs(since, t_end)
        self._time = t_end
        return True

    def _one_call_stopped(self, t: float, h: float, since: int) -> bool:
        """``oc_fmu_step`` stopped: a set or get failed (the same error as the Python path),
        or the doStep needs Python (not OK / Warning, an FMI 3 flag): finish the step."""
        no_prior = not self.may_restore_state
        plan = self._one_plans[no_prior]
        i, st = plan.stop_index, plan.stop_status
        set_names, get_names = self._one_names
        n_set = len(set_names)
        if i < n_set:
            self._fail(set_names[i], st, since, t)
        if i == n_set:
            return self._after_do_step(t, h, h, no_prior, since, st)
        if self.terminate_requested:
            self.terminated_at = t + h
        self._failed_get(i - n_set - 1, st, since, t + h)

    def _failed_get(self, j: int, st: int, since: int, t: float):
        """Get ``j`` of a one-call plan returned ``st``: the converters of the gets made
        before it run (as on the Python path, which converts each get after its call), then
        the error of the Python path."""
        for conv in self._one_get_conv_list[:j]:
            if conv is not None:
                conv()
        self._fail(self._one_names[1][j], st, since, t)

    def _after_do_step(self, t: float, h: float, h1: float, no_prior: bool, since: int,
                       st: int) -> bool:
        """The step after ``fmi?DoStep(t, h1)`` returned ``st``: discard, errors, FMI 3
        early return / events / terminate (:meth:`_complete_step`), then the gets."""
        t_end = t + h
        if st > 1:
            if st == 2:
                # FMI 2: fmi2Discard + fmi2Terminated asks to end the simulation at
                # fmi2LastSuccessfulTime. A "terminated" discard that did not advance (as
                # pythonfmu 0.7 reports for every discard) stays a rejected step.
                last = None
                if not self.fmi3 and self._fmi2_terminated(t, since):
                    last = self._fmi2_last_successful_time(t, since)
                if last is None or not last > t:
                    self.terminate_requested = False
                    return False  # discard: step rejected, the master rolls back or shortens h
                self.terminate_requested = True
                t_end = last
            else:
                self._fail(f"{'fmi3' if self.fmi3 else 'fmi2'}DoStep(t = {t!r}, h = {h!r})",
                           st, since, t)
        if self.fmi3:
            # eventHandlingNeeded, terminateSimulation or earlyReturn set (_any_flag)
            if self._any_flag.value or h1 != h:
                reached = self._complete_step(t, h, h1, no_prior, since)
                if reached is None:
                    return False  # a sub-step was discarded: the step is rejected
                t_end = reached
        if self.terminate_requested:
            self.terminated_at = t_end
        self._get_outputs(since, t + h)
        self._time = t_end
        return True

    #: Most fmi3DoStep calls within one communication step (early returns, events)
    MAX_SUBSTEPS = 100_000
    #: Most Event Mode iterations (fmi3UpdateDiscreteStates) at one time
    MAX_EVENT_ITERATIONS = 1_000

    def _complete_step(self, t: float, h: float, h1: float, no_prior: bool,
                       since: int) -> float | None:
        """FMI 3, after an ``fmi3DoStep(t, h1)`` that returned early, needs event handling,
        asked to end the simulation, or stopped at a time event: finish the communication
        step to ``t_end = t + h``. Each further ``fmi3DoStep`` starts at the time the FMU reached
        (``lastSuccessfulTime`` after an early return, so the FMU's time and
        ``currentCommunicationPoint`` always agree) and ends at ``t_end`` or at the next
        time event; ``eventHandlingNeeded`` (or a time event reached) is handled in Event
        Mode (:meth:`_event`) first. Inputs keep the values set at ``t``. Returns the time
        reached: ``t_end``, or earlier when the FMU asked to end the simulation
        (``terminate_requested``); None when a sub-step was discarded."""
        f, last = self._flags, self._last_time
        t_end = t + h
        t_cur, h_cur, stalls = t, h1, 0
        to_end = h1 == h  # this sub-step was asked to end at t_end
        for _ in range(self.MAX_SUBSTEPS):
            event, terminate, early = f[0].value, f[1].value, f[2].value
            planned = t_cur + h_cur
            reached = last.value if early else planned
            if early and reached >= planned:  # "early" at the end asked for: step complete
                early, reached = False, planned
            if early and not t_cur <= reached:
                self._fmi_state = "error"
                raise FmuCallError(
                    f"{self._where(t_cur)}: fmi3DoStep(h = {h_cur!r}) returned early with "
                    f"lastSuccessfulTime = {reached!r}, before the step's start {t_cur!r}"
                    + self._messages(since))
            if event and not self.event_mode_used:
                self._fmi_state = "error"
                raise FmuCallError(
                    f"{self._where(reached)}: fmi3DoStep returned eventHandlingNeeded = true "
                    "although the instance was created with eventModeUsed = false (FMI 3.0: "
                    "must not be signalled then)" + self._messages(since))
            if terminate:
                self.terminate_requested = True
                return reached
            nxt = self._next_event
            if event or (nxt is not None and reached >= nxt):
                self._event(reached)
                if self.terminate_requested:
                    return reached
            if not early and to_end:
                return t_end
            stalls = stalls + 1 if reached <= t_cur else 0
            if stalls > 2:
                self._fmi_state = "error"
                raise FmuCallError(
                    f"{self._where(reached)}: fmi3DoStep returned early {stalls} times in a "
                    "row without advancing time" + self._messages(since))
            t_cur = reached
            nxt = self._next_event
            to_end = not (nxt is not None and t_cur < nxt < t_end)
            h_cur = (t_end if to_end else nxt) - t_cur
            self._c_t.value = t_cur
            self._c_h.value = h_cur
            st = self._do_step_fn(*self._step_args[no_prior])
            if st == 2:
                self.terminate_requested = False
                return None
            if st > 2:
                self._fail(f"fmi3DoStep(t = {t_cur!r}, h = {h_cur!r})", st, since, t_cur)
        self._fmi_state = "error"
        raise FmuCallError(f"{self._where(t)}: more than {self.MAX_SUBSTEPS} fmi3DoStep calls "
                           f"(early returns, events) in the step to {t_end!r}"
                           + self._messages(since))

    def _event(self, t: float) -> None:
        """FMI 3 Event Mode at ``t``: ``fmi3EnterEventMode``, the discrete-state iteration,
        ``fmi3EnterStepMode`` (not if the FMU asked to end the simulation)."""
        self._call("fmi3EnterEventMode", self._fmu.enterEventMode, t=t)
        self._fmi_state = "event"
        self._update_discrete_states(t)
        if not self.terminate_requested:
            self._call("fmi3EnterStepMode", self._fmu.enterStepMode, t=t)
            self._fmi_state = "step"

    def _update_discrete_states(self, t: float) -> None:
        """``fmi3UpdateDiscreteStates`` until ``discreteStatesNeedUpdate`` is false; keeps
        ``nextEventTime``; ``terminateSimulation`` sets :attr:`terminate_requested`."""
        for _ in range(self.MAX_EVENT_ITERATIONS):
            need, terminate, _, _, next_defined, next_time = self._call(
                "fmi3UpdateDiscreteStates", self._fmu.updateDiscreteStates, t=t)
            self._next_event = float(next_time) if next_defined else None
            if terminate:
                self.terminate_requested = True
                self.terminated_at = t
                return
            if not need:
                return
        self._fmi_state = "error"
        raise FmuCallError(f"{self._where(t)}: the event iteration did not settle in "
                           f"{self.MAX_EVENT_ITERATIONS} fmi3UpdateDiscreteStates calls")

    def _fmi2_terminated(self, t: float, since: int) -> bool:
        """After fmi2Discard: did the slave ask to end the simulation (fmi2Terminated)?"""
        from fmpy.fmi2 import fmi2Terminated

        self._fmi_state = "stepFailed"
        try:
            return bool(self._fmu.getBooleanStatus(fmi2Terminated))
        except Exception:  # an FMU without fmi2GetBooleanStatus support: a plain discard
            return False

    def _fmi2_last_successful_time(self, t: float, since: int) -> float:
        from fmpy.fmi2 import fmi2LastSuccessfulTime

        return float(self._call("fmi2GetRealStatus(fmi2LastSuccessfulTime)",
                                self._fmu.getRealStatus, fmi2LastSuccessfulTime, t=t))

    def update_outputs(self, t: float) -> None:
        """Push the inputs and read the outputs again (direct feedthrough at ``t``; valid
        at communication points in FMI 2 and in step mode in FMI 3): the ``fmi?Set*`` calls
        of ``do_step`` (not ``fmi2SetRealInputDerivatives``), then its ``fmi?Get*`` calls.
        One call into C (``oc_fmu_update``) where ``do_step`` is one; an error names the
        failing call, ``t`` and the messages the FMU logged since the first set (the last
        three if none), on both paths.

        Held outputs (one-call path, :attr:`reuse_held_outputs`): no FMI call at all when
        every input buffer is bitwise what the last complete one-call ``do_step`` or
        ``update_outputs`` passed to the FMU, that ``do_step`` set no input derivative, and
        no other FMI call was made on the instance since (``set_state``, ``terminate``, Event
        Mode, a failed or Python-path step: every call outside the plans clears the flag,
        ``fmu_step.c``'s ``*fresh``); ``self.y`` keeps the outputs the FMU returned then.
        The Gauss-Seidel master calls ``update_outputs(t + h)`` right after the step of a
        feedthrough slave with the very inputs the step used, so this skips every such
        call. FMI-conformant: after ``fmi2DoStep`` / ``fmi3DoStep`` the outputs are those at
        ``t + h`` computed from the state reached and the inputs as set (held over the step,
        no derivatives: the co-simulation chapters of FMI 2.0 and 3.0, where ``fmi?Get*`` at
        a communication point / in Step Mode returns the values of the current state and
        inputs), and an input set to the value it has changes neither, so setting the same
        values and getting the outputs returns the numbers already held (the six bundled
        scenarios: bit-identical; call traces: tests/cosim/test_fmu_step.py). The compare is
        in C, inside the one ``oc_fmu_update`` call (``memcmp`` of the buffers against a copy
        the sets keep)."""
        since = self._n_logged
        upd = self._one_update
        if upd is not None:
            fn, plan = upd
            if fn(plan) == 1:  # 2: held outputs, no call needed
                self._update_failed(since, t)
            return
        self._set_inputs(since, t)
        self._get_outputs(since, t)

    def _update_failed(self, since: int, t: float):
        """``oc_fmu_update`` stopped: the error of the set or get that failed."""
        p = self._one_plans[2]
        i, st = p.stop_index, p.stop_status
        if i < p.n_set:
            self._fail(self._one_names[0][i], st, since, t)
        self._failed_get(i - p.n_set - 1, st, since, t)

    def terminate(self) -> None:
        """``fmi?Terminate``, from the states that allow it only (FMI 2: stepComplete,
        stepFailed; FMI 3: Step Mode): not after an FMU error, not twice."""
        if self._fmu is not None and self._fmi_state in ("step", "stepFailed", "event"):
            self._call("fmi3Terminate" if self.fmi3 else "fmi2Terminate", self._fmu.terminate,
                       t=self._time)
            self._fmi_state = "terminated"

    def free(self) -> None:
        """``fmi?FreeInstance``. The shared library stays loaded: it is shared by every
        instance of the same FMU file in this process (unloading and reloading C++ FMUs
        with static state is a classic source of crashes)."""
        if self._fmu is not None:
            fmu, self._fmu = self._fmu, None
            self._fmi_state = "none"
            if self._fresh is not None:
                self._fresh.value = 0
            try:
                if self.fmi3:
                    fmu.fmi3FreeInstance(fmu.component)
                else:
                    fmu.fmi2FreeInstance(fmu.component)
            finally:
                # the instance is gone: it can log no more (see _fmi2_log_dispatcher)
                _LOG_ROUTES.pop(self._log_env, None)

    # ---------------------------------------------------------------------- state
    def _need_state(self, what: str) -> None:
        if not self.can_get_set_state:
            raise SlaveError(f"{self._where()}: cannot {what} its state "
                             "(canGetAndSetFMUstate is false)")
        if self._fmu is None:
            raise SlaveError(f"{self._where()}: not instantiated")

    def get_state(self) -> FmuState:
        self._need_state("save")
        handle = self._call("getFMUState", self._fmu.getFMUState, t=self._time)
        return FmuState(self, handle, {k: v.copy() for k, v in self.y.items()}, self._time,
                        self._next_event)

    def set_state(self, state: FmuState) -> None:
        self._need_state("restore")
        self._call("setFMUState", self._fmu.setFMUState, state.handle, t=self._time)
        for k, v in state.y.items():
            self.y[k][:] = v
        self._time = state.time
        self._next_event = state.next_event
        if self._fmi_state in ("stepFailed", "error"):  # a restored state ends these
            self._fmi_state = "step"
        self.terminate_requested = False
        self.terminated_at = None

    @staticmethod
    def _free_state(slave_ref, handle) -> None:
        slave = slave_ref()
        if slave is not None and slave._fmu is not None:
            try:
                slave._fmu.freeFMUState(handle)
            except Exception:
                pass

    def serialize_state(self, state: FmuState) -> bytes:
        self._need_state("serialize")
        data = self._call("serializeFMUState", self._fmu.serializeFMUState, state.handle,
                          t=state.time)
        return pickle.dumps((data, state.y, state.time, state.next_event))

    def deserialize_state(self, data: bytes) -> FmuState:
        self._need_state("deserialize")
        raw, y, time, next_event = pickle.loads(data)
        handle = self._call("deserializeFMUState", self._fmu.deserializeFMUState, raw,
                            t=time)
        return FmuState(self, handle, y, time, next_event)

