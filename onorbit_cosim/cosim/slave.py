"""The slave protocol: FMI co-simulation semantics for Python objects and FMUs alike.

Life-cycle (FMI 2.0 names, same order as ``fmi2Instantiate`` ... ``fmi2Terminate``)::

    s = SomeSlave("name")                   # instantiate
    s.set_parameters({...})                 # tunable before initialisation only
    s.ports()                               # inputs and outputs, may depend on parameters
    s.setup_experiment(start, stop, tol)
    s.enter_initialization_mode()           # buffers s.u (inputs) and s.y (outputs) exist now
    s.set_start_values({...})               # input start values
    s.exit_initialization_mode()            # the slave computes its outputs at start time
    loop:
        master writes s.u[...]              # inputs at communication point t
        s.do_step(t, h)                     # advances to t + h; s.y holds outputs at t + h
    s.terminate()

Every port value is a 1-D ``float64`` array of length ``Port.size`` (scalars have size 1,
matrices are flattened row-major and say so in their description). The master never
replaces the arrays in ``u`` and ``y``: it copies into them, so a slave may keep
references to its own buffers.

A Python slave subclasses :class:`Slave` and implements ``ports()``, ``initialize(t0)``
and ``step(t, h)``; optionally ``output(t)`` (outputs with direct feedthrough, recomputed
from the current inputs without advancing time) and ``get_state``/``set_state``
(rollback). Errors a user can cause (a bad parameter) raise :class:`SlaveError` naming
the slave and the parameter.
"""

from __future__ import annotations

import copy
import difflib
import pickle
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

Causality = Literal["input", "output"]
ParamKind = Literal["real", "integer", "boolean", "string", "array"]


#: Unit string of every 7-element pose port ``[x, y, z, qx, qy, qz, qw]``: metres, then a
#: unit quaternion (dimensionless). One string everywhere, since the master compares units.
POSE_UNIT = "m, 1"
#: The identity pose ``[x, y, z, qx, qy, qz, qw]`` (origin, unit quaternion): the start value
#: of pose ports.
IDENTITY_POSE = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def no_output_refresh(method):
    """Mark a slave's ``update_outputs`` (or the ``output`` it is) as having nothing to
    compute (its outputs are views of its inputs, or are set by its steps only): the
    master's compiled ticks then make no call for it (the same outputs)."""
    method.no_output_refresh = True
    return method


class SlaveError(Exception):
    """A user-caused problem with a slave: bad parameter, failed step, missing file.

    The message names the slave and the parameter or port; the CLI prints it without a
    traceback.
    """


@dataclass(frozen=True)
class Port:
    """One input or output of a slave.

    ``depends_on`` (outputs only) lists the inputs this output depends on *directly*
    (direct feedthrough, FMI ``ModelStructure/Outputs/Unknown@dependencies``). An empty
    tuple means the output is a function of the slave's state only. ``None`` means "all
    inputs" (FMI's meaning of a missing dependency list). ``elements`` (optional) labels
    the elements of a vector port (e.g. joint names) in the results; by default a
    7-element pose (unit ``POSE_UNIT``) is ``x y z qx qy qz qw`` and other vectors are
    ``[0]``, ``[1]`` ...

    ``type`` is the value type of the port's array (``slave.u`` / ``slave.y``): ``float64``
    (every real, and integer and boolean values a double holds exactly), ``int64``,
    ``uint64`` (FMI 3 Int64/UInt64, carried exactly), ``string`` (Python ``str`` objects) or
    ``binary`` (``bytes`` objects). Connections join ports of the same type; only
    ``float64`` ports are inter-/extrapolated.
    """

    name: str
    causality: Causality
    size: int = 1
    unit: str = "1"
    description: str = ""
    start: Any = None
    depends_on: tuple[str, ...] | None = ()
    frame: str = ""
    type: str = "float64"
    elements: tuple[str, ...] | None = None

    def __post_init__(self):
        if self.size < 1:
            raise ValueError(f"port {self.name!r}: size must be >= 1, got {self.size}")
        if self.elements is not None and len(self.elements) != self.size:
            raise ValueError(f"port {self.name!r}: {len(self.elements)} element labels for "
                             f"{self.size} elements")
        if self.type not in PORT_DTYPES:
            raise ValueError(f"port {self.name!r}: type {self.type!r} is not one of "
                             f"{sorted(PORT_DTYPES)}")

    @property
    def dtype(self):
        """The numpy dtype of the port's array."""
        return PORT_DTYPES[self.type]

    def start_array(self) -> np.ndarray | None:
        if self.start is None:
            return None
        if self.type != "float64":
            return self.coerce_values(self.start)
        a = np.asarray(self.start, dtype=float).reshape(-1)
        if a.size == 1 and self.size > 1:
            a = np.full(self.size, float(a[0]))
        if a.size != self.size:
            raise ValueError(
                f"port {self.name!r}: start value has {a.size} elements, port size is {self.size}"
            )
        return a

    def coerce_values(self, value: Any, owner: str = "") -> np.ndarray:
        """``value`` (a scalar or a list of ``size``) as an array of this port's type; raises
        ValueError naming the port and the expected type."""
        where = f"{owner}.{self.name}" if owner else self.name
        items = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
        if len(items) == 1 and self.size > 1:
            items = items * self.size
        if len(items) != self.size:
            raise ValueError(f"{where}: expected {self.size} values, got {len(items)}")
        try:
            if self.type == "string":
                if not all(isinstance(x, str) for x in items):
                    raise TypeError
                return np.array(items, dtype=object)
            if self.type == "binary":
                out = [bytes.fromhex(x) if isinstance(x, str) else bytes(x) for x in items]
                return np.array(out + [b""], dtype=object)[:-1]
            if self.type in ("int64", "uint64"):
                ints = []
                for x in items:
                    if isinstance(x, bool) or not float(x).is_integer():
                        raise TypeError
                    ints.append(int(x))
                return np.array(ints, dtype=self.dtype)  # OverflowError if out of range
            return np.asarray(items, dtype=float)
        except (TypeError, ValueError, OverflowError):
            what = {"string": "strings", "binary": "bytes (or hex strings)",
                    "int64": "integers in [-2^63, 2^63)", "uint64": "integers in [0, 2^64)",
                    }.get(self.type, "numbers")
            raise ValueError(f"{where}: expected {what}, got {value!r}") from None


PORT_DTYPES = {"float64": np.dtype(float), "int64": np.dtype(np.int64),
               "uint64": np.dtype(np.uint64), "string": np.dtype(object),
               "binary": np.dtype(object)}


@dataclass(frozen=True)
class Param:
    """A parameter (FMI causality ``parameter``), set before initialisation."""

    name: str
    default: Any
    unit: str = "1"
    description: str = ""
    kind: ParamKind | None = None
    size: int | None = None  # arrays: required length (None: any)
    choices: tuple[Any, ...] | None = None

    @property
    def resolved_kind(self) -> ParamKind:
        if self.kind is not None:
            return self.kind
        d = self.default
        if isinstance(d, bool):
            return "boolean"
        if isinstance(d, int):
            return "integer"
        if isinstance(d, float):
            return "real"
        if isinstance(d, str) or d is None:
            return "string"
        return "array"

    def coerce(self, value: Any, owner: str = "") -> Any:
        """Convert ``value`` to this parameter's kind or raise :class:`SlaveError`."""
        where = f"{owner}.{self.name}" if owner else self.name
        kind = self.resolved_kind
        try:
            if kind == "boolean":
                if isinstance(value, str):
                    low = value.strip().lower()
                    if low in ("true", "1", "yes", "on"):
                        out: Any = True
                    elif low in ("false", "0", "no", "off"):
                        out = False
                    else:
                        raise ValueError
                elif isinstance(value, (bool, np.bool_, int)) and value in (0, 1):
                    out = bool(value)
                else:
                    raise ValueError
            elif kind == "integer":
                if isinstance(value, bool):
                    raise ValueError
                f = float(value)
                if not np.isfinite(f) or f != int(f):
                    raise ValueError
                out = int(f)
            elif kind == "real":
                if isinstance(value, bool):
                    raise ValueError
                out = float(value)
                if not np.isfinite(out):
                    raise ValueError
            elif kind == "string":
                if value is None:
                    out = None
                elif isinstance(value, (str, int, float)) and not isinstance(value, bool):
                    out = str(value)
                else:
                    raise ValueError
            else:  # array
                if isinstance(value, str):
                    raise ValueError
                out = np.asarray(value, dtype=float)
                if not np.all(np.isfinite(out)):
                    raise ValueError
                if self.size is not None and out.size != self.size:
                    raise SlaveError(
                        f"parameter {where!r}: expected {self.size} numbers, got {out.size}"
                    )
        except SlaveError:
            raise
        except (TypeError, ValueError, OverflowError):
            raise SlaveError(
                f"parameter {where!r}: expected {_kind_text(kind, self.size)}, got {value!r}"
            ) from None
        if self.choices is not None and out not in self.choices:
            raise SlaveError(
                f"parameter {where!r}: {value!r} is not one of {list(self.choices)}"
            )
        return out


def _kind_text(kind: str, size: int | None) -> str:
    return {
        "boolean": "true or false",
        "integer": "an integer",
        "real": "a finite real number",
        "string": "a string",
        "array": f"a list of {size} numbers" if size else "a list of numbers",
    }[kind]


def suggest(name: str, candidates: Iterable[str]) -> str:
    """' (did you mean a, b?)' for the nearest candidates, or '' if none is close."""
    near = difflib.get_close_matches(name, list(candidates), n=3, cutoff=0.5)
    return f" (did you mean {', '.join(repr(n) for n in near)}?)" if near else ""


class _SlaveType(type):
    """Metaclass of :class:`Slave`: two-phase construction. ``SomeSlave(name, **params)``
    runs the whole ``__init__`` chain first, then :meth:`Slave._apply_initial_parameters`
    (the defaults of ``parameter_list()`` and ``set_parameters(params)``), so that those
    overridable methods only ever see a fully built object."""

    def __call__(cls, *args, **kwargs):
        obj = super().__call__(*args, **kwargs)
        obj._apply_initial_parameters()
        return obj


class Slave(metaclass=_SlaveType):
    """Base class of every slave (Python slaves and the FMU wrapper).

    Subclasses set the class attributes and implement the hooks; see the module
    docstring for the life-cycle. Construction has two phases: ``__init__`` (the
    subclass's, calling ``super().__init__(name, **params)`` anywhere in it) only stores
    attributes and calls no overridable method; once every ``__init__`` has returned, the
    base class fills ``self.p`` with the defaults of ``parameter_list()`` and applies the
    constructor's ``params`` with ``set_parameters`` (both may be overridden and may use
    anything the subclass's ``__init__`` set). Ports are resolved lazily (``port_list()``).
    Class attributes:

    - ``type_name``: the name of the slave type in a scenario file (``type: name``).
    - ``parameters``: a tuple of :class:`Param`.
    - ``can_get_set_state``: whether ``get_state``/``set_state`` work (needed for
      rollback and adaptive stepping).
    - ``can_interpolate_inputs``: whether the slave uses ``self.du`` (input time
      derivatives over the step, FMI ``canInterpolateInputs``) set by the master for
      first-order input extrapolation.
    """

    type_name: ClassVar[str] = ""
    parameters: ClassVar[tuple[Param, ...]] = ()
    can_get_set_state: ClassVar[bool] = False
    can_interpolate_inputs: ClassVar[bool] = False

    def __init__(self, name: str = "slave", **params: Any):
        self.name = name
        self.p: dict[str, Any] = {}  # filled by _apply_initial_parameters
        self._initial_params = params
        self.u: dict[str, np.ndarray] = {}
        self.du: dict[str, np.ndarray] = {}
        self.y: dict[str, np.ndarray] = {}
        self.start_time = 0.0
        self.stop_time: float | None = None
        self.tolerance: float | None = None
        self._ports: list[Port] | None = None
        self._initialized = False
        # set by the slave when it asks to end the simulation (FMI terminateSimulation /
        # fmi2Terminated) in its last do_step, with the time it reached; the flag in a
        # byte that the master's compiled ticks read (terminate_flag)
        self._terminate = np.zeros(1, dtype=np.uint8)
        self.terminated_at: float | None = None
        # set by the master before initialisation: it may restore a state saved before the
        # current communication point (rollback, adaptive stepping)
        self.may_restore_state = False

    def _apply_initial_parameters(self) -> None:
        """Second phase of construction (run by the metaclass after ``__init__``): the
        parameter defaults, then the constructor's parameters."""
        params = self.__dict__.pop("_initial_params", {})
        given = self.p  # anything a subclass's __init__ set already stays
        self.p = {prm.name: copy.deepcopy(prm.default) for prm in self.parameter_list()}
        self.p.update(given)
        if params:
            self.set_parameters(params)

    # ----------------------------------------------------------------- description
    def parameter_list(self) -> Sequence[Param]:
        """Parameters of this instance (class-level by default)."""
        return type(self).parameters

    def ports(self) -> list[Port]:
        """Inputs and outputs. May depend on ``self.p`` (e.g. the number of links)."""
        raise NotImplementedError

    def port_list(self) -> list[Port]:
        """Cached ``ports()``; valid once parameters are final."""
        if self._ports is None:
            ports = list(self.ports())
            names = [p.name for p in ports]
            dup = {n for n in names if names.count(n) > 1}
            if dup:
                raise SlaveError(f"slave {self.name!r}: duplicate port names {sorted(dup)}")
            self._ports = ports
        return self._ports

    def port(self, name: str) -> Port:
        for p in self.port_list():
            if p.name == name:
                return p
        raise SlaveError(
            f"slave {self.name!r} has no port {name!r}"
            + suggest(name, [p.name for p in self.port_list()])
        )

    def inputs(self) -> list[Port]:
        return [p for p in self.port_list() if p.causality == "input"]

    def outputs(self) -> list[Port]:
        return [p for p in self.port_list() if p.causality == "output"]

    # ------------------------------------------------------------------- life-cycle
    def set_parameters(self, values: Mapping[str, Any]) -> None:
        if self._initialized:
            raise SlaveError(
                f"slave {self.name!r}: parameters can only be set before initialisation"
            )
        decl = {p.name: p for p in self.parameter_list()}
        for key, value in values.items():
            if key not in decl:
                raise SlaveError(
                    f"slave {self.name!r} ({self.type_name or type(self).__name__}) has no "
                    f"parameter {key!r}" + suggest(key, decl)
                    + (f"; parameters are {sorted(decl)}" if decl else "; it has no parameters")
                )
            self.p[key] = decl[key].coerce(value, owner=self.name)
        self._ports = None

    def setup_experiment(
        self, start_time: float = 0.0, stop_time: float | None = None,
        tolerance: float | None = None,
    ) -> None:
        self.start_time = float(start_time)
        self.stop_time = None if stop_time is None else float(stop_time)
        self.tolerance = tolerance

    def enter_initialization_mode(self) -> None:
        # outputs are views into one contiguous buffer (the master checks it for NaN/inf in
        # one call per step)
        # (float64 outputs only: typed ports, FMI 3 integers, strings, binaries, have arrays
        # of their own and are never non-finite)
        # float64 inputs likewise, in port order: the links of two slaves whose ports
        # follow each other on both sides are copied as one (the master's multi-rate plan)
        outs = self.outputs()
        self._y_all = np.zeros(sum(p.size for p in outs if p.type == "float64"))
        self._u_all = np.zeros(sum(p.size for p in self.port_list()
                                   if p.causality == "input" and p.type == "float64"))
        k = j = 0
        for p in self.port_list():
            start = p.start_array()
            if p.causality == "input":
                if p.type == "float64":
                    self.u[p.name] = buf = self._u_all[j:j + p.size]
                    j += p.size
                    if start is not None:
                        buf[:] = start
                else:
                    self.u[p.name] = (np.zeros(p.size, dtype=p.dtype) if start is None
                                      else start.copy())
                self.du[p.name] = np.zeros(p.size)
            elif p.type != "float64":
                self.y[p.name] = (np.zeros(p.size, dtype=p.dtype) if start is None
                                  else start.copy())
            else:
                buf = self._y_all[k:k + p.size]
                k += p.size
                if start is not None:
                    buf[:] = start
                self.y[p.name] = buf

    def set_start_values(self, values: Mapping[str, Any]) -> None:
        for key, value in values.items():
            port = self.port(key)
            if port.type != "float64":
                try:
                    a = port.coerce_values(value, self.name)
                except ValueError as e:
                    raise SlaveError(f"start value of {e}") from None
                (self.u if port.causality == "input" else self.y)[key][:] = a
                continue
            a = np.asarray(value, dtype=float).reshape(-1)
            if a.size == 1 and port.size > 1:
                a = np.full(port.size, float(a[0]))
            if a.size != port.size:
                raise SlaveError(
                    f"start value of {self.name}.{key}: expected {port.size} numbers, got {a.size}"
                )
            target = self.u if port.causality == "input" else self.y
            target[key][:] = a

    def exit_initialization_mode(self) -> None:
        self.initialize(self.start_time)
        self._initialized = True

    def do_step(self, t: float, h: float) -> bool:
        """Advance from ``t`` to ``t + h``. Returns False if the step is rejected."""
        return self.step(t, h) is not False

    def update_outputs(self, t: float) -> None:
        """Recompute direct-feedthrough outputs from the current inputs at time ``t``."""
        self.output(t)

    @property
    def terminate_requested(self) -> bool:
        """Set by the slave when it asks to end the simulation (FMI terminateSimulation /
        fmi2Terminated) in its last step (then ``terminated_at``: the time it reached)."""
        return bool(self._terminate[0])

    @terminate_requested.setter
    def terminate_requested(self, value: bool) -> None:
        self._terminate[0] = 1 if value else 0

    @property
    def terminate_flag(self) -> int:
        """The address of the byte behind :attr:`terminate_requested` (0 or 1), which the
        master's compiled ticks read after each step instead of the attribute."""
        return self._terminate.ctypes.data

    def native_calls(self):
        """C functions that the master's compiled ticks may call instead of :meth:`do_step`
        and :meth:`update_outputs` (``master_loop.c``, operations 12 and 13), or None:
        ``(step, update)``, each None or ``(function, ctx, continuation)``, where
        ``function`` is the address of ``int step(void *ctx, double t, double h)`` /
        ``int update(void *ctx, double t)`` and ``ctx`` that of its data. A call returning
        1 did what the method does; any other value hands over to ``continuation(t, h)``
        / ``continuation(t)``, whose result is the method's (the Python remainder, e.g.
        errors). The slave guarantees that this pair behaves exactly as the method, for
        the run that asks (after initialisation). None here: the methods are called."""
        return None

    def terminate(self) -> None:
        pass

    def free(self) -> None:
        pass

    # ------------------------------------------------------------------------ hooks
    def initialize(self, t0: float) -> None:
        """Compute outputs at the start time; validate parameters (raise SlaveError)."""

    def step(self, t: float, h: float) -> bool | None:
        raise NotImplementedError

    def output(self, t: float) -> None:
        """Direct-feedthrough outputs (only for outputs with a non-empty ``depends_on``)."""

    # ------------------------------------------------------------------------ state
    def get_state(self) -> Any:
        """A snapshot of everything ``step`` changes. Default: a deep copy of ``__dict__``
        minus the port buffers (which are restored in place)."""
        if not self.can_get_set_state:
            raise SlaveError(f"slave {self.name!r} cannot save its state")
        skip = {"u", "du", "y", "_ports", "_y_all"}
        data = {k: copy.deepcopy(v) for k, v in self.__dict__.items() if k not in skip}
        return (data, {k: v.copy() for k, v in self.y.items()})

    #: buffers whose address others hold (the compiled ticks): restored in place
    _IN_PLACE = ("_terminate",)

    def set_state(self, state: Any) -> None:
        if not self.can_get_set_state:
            raise SlaveError(f"slave {self.name!r} cannot restore a state")
        data, y = state
        for k, v in data.items():
            if k in self._IN_PLACE and k in self.__dict__:
                self.__dict__[k][...] = v
            else:
                self.__dict__[k] = copy.deepcopy(v)
        for k, v in y.items():
            self.y[k][:] = v

    def serialize_state(self, state: Any) -> bytes:
        return pickle.dumps(state)

    def deserialize_state(self, data: bytes) -> Any:
        return pickle.loads(data)

    # ---------------------------------------------------------------------- helpers
    def describe(self) -> str:
        """A port table (name, direction, size, unit, meaning), as in the docstrings."""
        rows = [("name", "direction", "size", "unit", "description")]
        for p in self.parameter_list():
            default = np.asarray(p.default).tolist() if p.resolved_kind == "array" else p.default
            text = repr(default)
            text = text if len(text) <= 40 else text[:37] + "..."
            rows.append((p.name, "parameter", str(p.size or ""), p.unit,
                         f"{p.description} (default {text})"))
        for p in self.port_list():
            desc = p.description + (f" [{p.frame}]" if p.frame else "")
            rows.append((p.name, p.causality, str(p.size), p.unit, desc))
        widths = [max(len(r[i]) for r in rows) for i in range(4)]
        lines = []
        for r in rows:
            lines.append("  ".join(r[i].ljust(widths[i]) for i in range(4)) + "  " + r[4])
        return "\n".join(lines)


class FeedthroughSlave(Slave):
    """A slave without state whose outputs are a function of its current inputs and
    parameters: implement ``compute()``; initialisation, ``output`` (direct feedthrough)
    and ``step`` all call it. Declare ``depends_on`` on its outputs."""

    can_get_set_state = True

    def compute(self) -> None:
        raise NotImplementedError

    def initialize(self, t0: float) -> None:
        self.compute()

    def output(self, t: float) -> None:
        self.compute()

    def step(self, t: float, h: float) -> bool:
        self.compute()
        return True
