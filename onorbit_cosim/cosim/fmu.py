"""FMU slaves: any FMI 2.0 or FMI 3.0 co-simulation FMU behind the :class:`Slave` protocol.

:class:`FmuSlave` is a thin layer over fmpy's ``FMU2Slave`` / ``FMU3Slave``: every life-cycle
method maps to the FMI function of the same name, so a conformant third-party FMU runs as
it would in any FMI importer.

Ports from the model description
--------------------------------
- Variables with causality ``input`` / ``output`` become ports. Scalar variables with
  structured names ``name[i]`` (or ``name[i,j]``, any index base) are grouped into one
  vector port ``name``, ordered by their indices (row-major for matrices). FMI 3 array
  variables (``<Dimension>``) become vector ports of the product of their dimensions
  (FMI 3 serialises arrays row-major).
- Every variable type is a port, carried exactly: Real, Float32/64, Integer, Int8..UInt32,
  Enumeration and Boolean variables as ``float64`` arrays (a double holds all their values
  exactly; converted at the FMI boundary, booleans ``!= 0``); FMI 3 Int64 / UInt64 as
  ``int64`` / ``uint64`` arrays (``Port.type``), String as arrays of ``str`` and FMI 3
  Binary as arrays of ``bytes``. Clock variables are refused with a message naming them
  (clocks need Event Mode, which this importer does not use).
- Parameters (causality ``parameter``, variability ``fixed`` or ``tunable``) become
  :class:`Param` entries (vectors ``p[i]`` and FMI 3 arrays as array parameters), so
  :meth:`Slave.set_parameters` checks names and suggests the nearest ones. String
  parameters are strings, Binary parameters hex strings, Int64/UInt64 parameters Python
  integers (exact). FMI 3 structural parameters (causality ``structuralParameter``) are
  parameters too: set ones are written in Configuration Mode (``fmi3EnterConfigurationMode``
  .. ``fmi3ExitConfigurationMode``) before initialisation, and the arrays whose
  ``<Dimension valueReference>`` they are take their size from them.
- ``Port.depends_on`` of an output comes from ``ModelStructure`` (FMI 2 ``Outputs/Unknown``,
  FMI 3 ``Output``): the input ports among its dependencies; a missing ``dependencies``
  attribute means "depends on all inputs" (``None``).
- Units come from the variable's ``unit`` (or its declared type's unit); ``displayUnit`` is
  shown in :func:`describe_fmu`.

Hot path
--------
Input and output value references and ``ctypes`` buffers are built once, at
``enter_initialization_mode``; ``self.u[name]`` and ``self.y[name]`` are numpy views into
those buffers, so one step is one ``fmi?Set*`` call per variable type present among the
inputs, one ``fmi?DoStep``, one ``fmi?Get*`` call per output type, and no Python-level copy
(the raw C functions are called directly with preallocated arguments).

Life cycle
----------
FMI 2.0: ``fmi2Instantiate``, ``fmi2SetupExperiment``, parameters, ``fmi2Enter/
ExitInitializationMode``, ``fmi2DoStep`` ..., ``fmi2Terminate``, ``fmi2FreeInstance``.
FMI 3.0: ``fmi3InstantiateCoSimulation`` with ``eventModeUsed = false`` and
``earlyReturnAllowed = false``, [Configuration Mode for structural parameters], parameters,
``fmi3Enter/ExitInitializationMode`` (the instance is then in Step Mode: ``fmi3EnterStepMode``
is never called, as the standard allows it only from Event Mode), ``fmi3DoStep`` ...,
``fmi3Terminate``, ``fmi3FreeInstance``. ``fmi?Terminate`` is called only from the states
that allow it (not after an FMU error). ``noSetFMUStatePriorToCurrentPoint`` is true unless
the master may restore an earlier state (rollback, adaptive stepping:
:attr:`Slave.may_restore_state`).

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

import atexit
import ctypes
import fcntl
import os
import pickle
import re
import shutil
import tempfile
import weakref
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .slave import Param, Port, Slave, SlaveError

_STRUCTURED = re.compile(r"^(?P<base>.+)\[(?P<idx>\s*-?\d+(?:\s*,\s*-?\d+)*\s*)\]$")

# FMI type name -> (ctypes type, float64 -> typed conversion kind)
_CTYPES: dict[str, tuple[Any, str]] = {
    "Real": (ctypes.c_double, "float"),
    "Float64": (ctypes.c_double, "float"),
    "Float32": (ctypes.c_float, "float"),
    "Integer": (ctypes.c_int, "int"),
    "Enumeration": (ctypes.c_int, "int"),  # FMI 2 enumerations are fmi2Integer
    "Int8": (ctypes.c_int8, "int"),
    "UInt8": (ctypes.c_uint8, "int"),
    "Int16": (ctypes.c_int16, "int"),
    "UInt16": (ctypes.c_uint16, "int"),
    "Int32": (ctypes.c_int32, "int"),
    "UInt32": (ctypes.c_uint32, "int"),
    "Int64": (ctypes.c_int64, "int"),
    "UInt64": (ctypes.c_uint64, "int"),
    "Boolean": (ctypes.c_int, "bool"),  # FMI 3 Boolean is C bool: fixed in _ctype()
}
_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
# FMI variable type -> Port.type of the port made of it (every other type: float64)
_PORT_TYPE = {"Int64": "int64", "UInt64": "uint64", "String": "string", "Binary": "binary"}


class FmuCallError(SlaveError):
    """An FMU function returned fmiError / fmiFatal (or raised): a failure of the FMU during
    the run, reported as a run failure (exit 1), not as bad input."""

#: Largest unpacked size of an FMU or SSP archive (all members together) that is read or
#: extracted: 256 MiB, or ``ONORBIT_MAX_ARCHIVE_MB`` (in MiB) from the environment. Our
#: own FMUs unpack to at most 1.6 MB.
DEFAULT_MAX_ARCHIVE_MB = 256
#: Most members an archive may hold.
MAX_ARCHIVE_MEMBERS = 10_000


def max_archive_bytes() -> int:
    env = os.environ.get("ONORBIT_MAX_ARCHIVE_MB")
    try:
        mb = float(env) if env else DEFAULT_MAX_ARCHIVE_MB
    except ValueError:
        mb = DEFAULT_MAX_ARCHIVE_MB
    return int(mb * 2**20)


def check_archive(path: str | os.PathLike, what: str = "FMU") -> None:
    """Refuse a zip archive (FMU, SSP) that is not a zip, holds more than
    MAX_ARCHIVE_MEMBERS members, or unpacks to more than :func:`max_archive_bytes`
    (a zip bomb); raises :class:`SlaveError`. The declared sizes bound what Python's
    zipfile (and so fmpy) will ever write: it stops a member at its declared size."""
    import zipfile

    limit = max_archive_bytes()
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
    except (zipfile.BadZipFile, OSError, ValueError) as e:
        raise SlaveError(f"{what} {str(path)!r} is not a readable zip archive ({e}); an "
                         f"{what} is a zip file") from None
    if len(infos) > MAX_ARCHIVE_MEMBERS:
        raise SlaveError(f"{what} {str(path)!r} holds {len(infos):,} files; at most "
                         f"{MAX_ARCHIVE_MEMBERS:,} are accepted")
    total = sum(i.file_size for i in infos)
    if total > limit:
        packed = sum(i.compress_size for i in infos)
        raise SlaveError(
            f"{what} {str(path)!r} unpacks to {total / 2**20:,.0f} MiB ({packed / 2**20:.3g} "
            f"MiB packed), more than the limit of {limit / 2**20:,.0f} MiB; refused (a zip "
            "bomb?). Set ONORBIT_MAX_ARCHIVE_MB to raise the limit for an archive you trust"
        )


def _ctype(fmi3: bool, type_name: str):
    if type_name == "Boolean" and fmi3:
        return ctypes.c_bool
    if type_name == "Enumeration" and fmi3:
        return ctypes.c_int64
    return _CTYPES[type_name][0]


def _fn_suffix(fmi3: bool, type_name: str) -> str:
    """The ``fmi?Get<suffix>`` name of a variable type."""
    if not fmi3:
        return "Integer" if type_name == "Enumeration" else type_name
    return "Int64" if type_name == "Enumeration" else type_name


@dataclass
class _Element:
    """One scalar (FMI 2, or an FMI 3 scalar) or a whole FMI 3 array variable."""

    variable: Any  # fmpy ModelVariable
    index: tuple[int, ...]  # structured-name index, () if none
    count: int  # number of values (array size), 1 for scalars


@dataclass
class _Group:
    """A port or parameter assembled from one or more FMI variables."""

    name: str
    causality: str
    elements: list[_Element] = field(default_factory=list)

    @property
    def size(self) -> int:
        return sum(e.count for e in self.elements)

    @property
    def type_name(self) -> str:
        return self.elements[0].variable.type


def _shape_count(v, variables_by_vr: Mapping[int, Any],
                 sizes: Mapping[int, int] | None = None) -> int:
    """Number of values of variable ``v``: the product of its dimensions; a dimension given
    by a (structural) parameter takes that parameter's value in ``sizes`` (by value
    reference) or else its start value."""
    dims = getattr(v, "dimensions", None) or []
    n = 1
    for d in dims:
        if d.start is not None:
            n *= int(d.start)
        elif sizes and d.valueReference in sizes:
            n *= int(sizes[d.valueReference])
        else:
            ref = variables_by_vr.get(d.valueReference)
            if ref is None or ref.start is None:
                raise ValueError(f"dimension of {v.name!r} refers to an unknown variable")
            n *= int(float(ref.start))
    return n


def _parse_start(v, count: int) -> list | None:
    """Start values of ``v`` (``count`` of them): floats, or exact ints for Int64/UInt64,
    str for String, bytes for Binary (hex in the model description)."""
    s = v.start
    if s is None:
        return None
    if v.type in ("String", "Binary"):
        parts = list(s) if isinstance(s, (list, tuple)) else [s]
        if v.type == "Binary":
            parts = [bytes.fromhex(p) if isinstance(p, str) else bytes(p) for p in parts]
        return parts * count if len(parts) == 1 and count > 1 else parts
    if isinstance(s, str):
        parts = s.split()
    elif isinstance(s, (list, tuple)):
        parts = list(s)
    else:
        parts = [s]
    out = []
    exact = v.type in ("Int64", "UInt64")
    for p in parts:
        if isinstance(p, str) and p.lower() in ("true", "false"):
            out.append(1.0 if p.lower() == "true" else 0.0)
        else:
            try:
                out.append(int(p) if exact else float(p))
            except (TypeError, ValueError):
                raise ValueError(f"variable {v.name!r}: start value {s!r} is not a "
                                 "number") from None
    if len(out) == 1 and count > 1:
        out = out * count
    return out


def _unit(v) -> str:
    unit = v.unit
    if unit is None and v.declaredType is not None:
        unit = getattr(v.declaredType, "unit", None)
    return unit or "1"


def _display_unit(v) -> str | None:
    du = v.displayUnit
    if du is None and v.declaredType is not None:
        du = getattr(v.declaredType, "displayUnit", None)
    return du


def _fmi_version(path: Path) -> str | None:
    """The fmiVersion attribute of an FMU's modelDescription.xml (None if unreadable)."""
    import zipfile
    from xml.etree import ElementTree as ET

    try:
        with zipfile.ZipFile(path) as zf, zf.open("modelDescription.xml") as f:
            for _event, el in ET.iterparse(f, events=("start",)):
                return el.get("fmiVersion")
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return None
    return None


def _read_description(path: Path, owner: str):
    import fmpy

    if not path.is_file():
        raise SlaveError(f"slave {owner!r}: FMU file {str(path)!r} does not exist")
    import zipfile

    if zipfile.is_zipfile(path):  # not a zip: fmpy's "cannot read" message below
        try:
            check_archive(path, "FMU")
        except SlaveError as e:
            raise SlaveError(f"slave {owner!r}: {e}") from None
    version = _fmi_version(path)
    if version is not None and version != "2.0" and not version.startswith("3."):
        raise SlaveError(
            f"slave {owner!r}: FMU {str(path)!r} is FMI {version}; "
            "FMI 2.0 and FMI 3.0 co-simulation FMUs are supported"
        )
    try:
        # not schema-validated (many working third-party FMUs deviate in details); what
        # the importer relies on is checked here and in _groups/_parse_start: unique
        # variable names, numeric start values
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as e:  # fmpy raises plain Exceptions for bad zips or XML
        text = str(e).strip()
        if len(text) > 1500:
            text = text[:1500] + " ..."
        raise SlaveError(
            f"slave {owner!r}: cannot read the model description of FMU {str(path)!r}: {text}"
        ) from None
    names = [v.name for v in md.modelVariables]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise SlaveError(f"slave {owner!r}: FMU {str(path)!r} declares the variable names "
                         f"{dup[:10]} more than once; variable names must be unique")
    if md.fmiVersion not in ("2.0",) and not str(md.fmiVersion).startswith("3."):
        raise SlaveError(
            f"slave {owner!r}: FMU {str(path)!r} is FMI {md.fmiVersion}; "
            "FMI 2.0 and FMI 3.0 co-simulation FMUs are supported"
        )
    if md.coSimulation is None:
        if getattr(md, "scheduledExecution", None) is not None:
            raise SlaveError(
                f"slave {owner!r}: FMU {str(path)!r} is a Scheduled Execution FMU (FMI 3 "
                "clocked model partitions activated by the importer"
                + (", also Model Exchange" if md.modelExchange is not None else "")
                + "); this master runs co-simulation FMUs only"
            )
        raise SlaveError(
            f"slave {owner!r}: FMU {str(path)!r} does not support co-simulation "
            "(only model exchange); a co-simulation FMU is required"
        )
    return md


def _groups(md, owner: str, path: Path,
            sizes: Mapping[int, int] | None = None) -> tuple[list[_Group], list[_Group]]:
    """(ports, parameters) of a model description, structured names grouped; ``sizes``:
    structural parameter values by value reference (default their start values)."""
    fmi3 = md.fmiVersion.startswith("3")
    by_vr = {v.valueReference: v for v in md.modelVariables}
    port_groups: dict[str, _Group] = {}
    param_groups: dict[str, _Group] = {}
    for v in md.modelVariables:
        if v.causality in ("input", "output"):
            target = port_groups
        elif (v.causality in ("parameter", "structuralParameter")
              and v.variability in ("fixed", "tunable")):
            target = param_groups
        else:
            continue
        if v.type == "Clock":
            raise SlaveError(
                f"slave {owner!r}: FMU {str(path)!r}: variable {v.name!r} is a Clock "
                f"({v.causality}); clocked FMUs need Event Mode, which this master does not "
                "use (it instantiates with eventModeUsed = false)")
        if v.type not in _CTYPES and v.type not in ("String", "Binary"):
            raise SlaveError(
                f"slave {owner!r}: FMU {str(path)!r}: variable {v.name!r} has the type "
                f"{v.type!r}, which this importer does not know")
        m = _STRUCTURED.match(v.name)
        if m:
            base = m.group("base")
            index = tuple(int(i) for i in m.group("idx").split(","))
        else:
            base, index = v.name, ()
        try:
            count = _shape_count(v, by_vr, sizes) if fmi3 else 1
        except ValueError as e:
            raise SlaveError(f"slave {owner!r}: FMU {str(path)!r}: {e}") from None
        g = target.setdefault(base, _Group(base, v.causality))
        if g.causality != v.causality:
            raise SlaveError(
                f"slave {owner!r}: FMU {str(path)!r}: variables of {base!r} mix causalities "
                f"{g.causality!r} and {v.causality!r}"
            )
        g.elements.append(_Element(v, index, count))
    for groups in (port_groups, param_groups):
        for g in groups.values():
            g.elements.sort(key=lambda e: e.index)
            types = {e.variable.type for e in g.elements}
            if len(types) > 1:
                raise SlaveError(
                    f"slave {owner!r}: FMU {str(path)!r}: the elements of {g.name!r} have "
                    f"different types {sorted(types)}"
                )
            if len(g.elements) > 1 and any(e.index == () for e in g.elements):
                raise SlaveError(
                    f"slave {owner!r}: FMU {str(path)!r}: {g.name!r} is both a plain and a "
                    "structured (name[i]) variable"
                )
    return list(port_groups.values()), list(param_groups.values())


def _port_dependencies(md, port_of_variable: Mapping[str, str]) -> dict[str, tuple | None]:
    """Output port -> input ports it depends on directly (None: all inputs)."""
    deps: dict[str, set[str] | None] = {}
    for unknown in md.outputs:
        port = port_of_variable.get(unknown.variable.name)
        if port is None:
            continue
        if unknown.dependencies is None:
            deps[port] = None
            continue
        if port in deps and deps[port] is None:
            continue
        s = deps.setdefault(port, set())
        for d in unknown.dependencies:
            if d.causality == "input" and d.name in port_of_variable:
                s.add(port_of_variable[d.name])
    return {k: (None if v is None else tuple(sorted(v))) for k, v in deps.items()}


_EXTRACTED: dict[tuple[str, int, int], str] = {}
#: prefix of the temporary folders FMUs are unzipped into: <tmp>/onorbit-fmu-XXXX/{.lock,fmu/}
EXTRACT_PREFIX = "onorbit-fmu-"
_EXTRACT_LOCKS: list[int] = []  # held (flock) for the life of the process
_swept = False


def sweep_stale_extractions() -> list[Path]:
    """Remove the temporary FMU folders of processes that ended without their exit
    handlers (SIGKILL, a crash): a folder whose ``.lock`` no process holds. Returns the
    folders removed."""
    removed = []
    for d in Path(tempfile.gettempdir()).glob(EXTRACT_PREFIX + "*"):
        try:
            fd = os.open(d / ".lock", os.O_RDONLY)
        except OSError:
            continue  # not one of ours, or not readable
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue  # a live process uses it
        finally:
            os.close(fd)
        shutil.rmtree(d, ignore_errors=True)
        removed.append(d)
    return removed


def _extracted(path: Path) -> str:
    """The folder an FMU file is unzipped to, shared by all instances of that file in this
    process: every instance then uses the same loaded shared library, as in other FMI
    importers, and the file is unzipped once. The folder is removed at exit; one left by a
    killed process is removed by the next process that unzips an FMU."""
    import fmpy

    global _swept
    if not _swept:
        _swept = True
        sweep_stale_extractions()
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    folder = _EXTRACTED.get(key)
    if folder is None or not os.path.isdir(folder):
        check_archive(path, "FMU")
        base = tempfile.mkdtemp(prefix=EXTRACT_PREFIX)
        fd = os.open(os.path.join(base, ".lock"), os.O_RDWR | os.O_CREAT, 0o644)
        fcntl.flock(fd, fcntl.LOCK_EX)
        _EXTRACT_LOCKS.append(fd)
        atexit.register(shutil.rmtree, base, True)
        folder = str(fmpy.extract(str(path), unzipdir=os.path.join(base, "fmu")))
        _EXTRACTED[key] = folder
    return folder


_EXIT_GUARDED: set[int] = set()


def _guard_process_exit(lib) -> None:
    """Work around a use-after-free at process exit in FMUs made with pythonfmu (0.7) and
    pythonfmu3 (0.3).

    Their shared library keeps the embedded interpreter's guard in a static
    ``std::shared_ptr`` and resets it again in an ``__attribute__((destructor))`` function
    (``finalizePythonInterpreter``). At ``exit()`` the C++ static destructor runs first (an
    ``atexit`` handler) and frees the guard; the library destructor then runs from
    ``_dl_fini`` and releases the freed block a second time. Depending on the heap this is
    silent or aborts the process after all work is done ("corrupted double-linked list",
    SIGABRT): valgrind shows the invalid read in ``finalizePythonInterpreter``. The library
    cannot be unloaded early (it has ``STB_GNU_UNIQUE`` symbols, so ``dlclose`` is a no-op).

    Calling the exported ``finalizePythonInterpreter`` from a Python ``atexit`` handler
    resets the pointer while it is still valid; both later resets then find it empty. Live
    instances keep their own reference to the guard, so this is safe with instances that
    were never freed. Libraries without that symbol are left alone.
    """
    try:
        fn = lib.finalizePythonInterpreter
    except AttributeError:
        return
    handle = getattr(lib, "_handle", id(lib))
    if handle in _EXIT_GUARDED:
        return
    _EXIT_GUARDED.add(handle)
    fn.argtypes = []
    fn.restype = None
    atexit.register(fn)


def extract_with_exit_guard(path: str | os.PathLike) -> str:
    """Unzip an FMU (once per process, as :class:`FmuSlave` does), load its shared library
    and apply :func:`_guard_process_exit` to it; return the folder.

    For code that runs an FMU made with pythonfmu through another importer in this process,
    e.g. ``fmpy.simulate_fmu(extract_with_exit_guard(path), ...)``: fmpy then loads the
    same, already guarded library from that folder (and leaves the folder in place)."""
    import fmpy
    from fmpy import read_model_description

    path = Path(path)
    folder = _extracted(path)
    md = read_model_description(folder)
    fmi3 = md.fmiVersion.startswith("3")
    ident = (md.coSimulation or md.modelExchange).modelIdentifier
    platform = fmpy.platform_tuple if fmi3 else fmpy.platform
    lib = Path(folder, "binaries", platform, ident + fmpy.sharedLibraryExtension)
    if lib.is_file():
        _guard_process_exit(ctypes.CDLL(str(lib)))
    return folder


class _TypedBuffer:
    """One FMI type's value references and values, with the views the ports use.

    Float64 / Int64 / UInt64: the ports view the C buffer itself (no copy, exact). Other
    numeric types and Boolean: a float64 array, converted at the call. String / Binary:
    an object array of ``str`` / ``bytes``, converted at the call (the encoded values are
    kept alive until the next call, as the FMI functions only borrow them)."""

    def __init__(self, lib, fmi3: bool, type_name: str, direction: str, elements):
        suffix = _fn_suffix(fmi3, type_name)
        prefix = "fmi3" if fmi3 else "fmi2"
        self.fn = getattr(lib, f"{prefix}{direction}{suffix}")
        self.fmi3 = fmi3
        vrs = [e.variable.valueReference for e in elements]
        self.n_vr = len(vrs)
        self.n_values = sum(e.count for e in elements)
        self.vr = (ctypes.c_uint * self.n_vr)(*vrs)
        self.sizes = None
        self._keep: list = []
        if type_name in ("String", "Binary"):
            self.kind = type_name.lower()
            if type_name == "String":
                self.cbuf = (ctypes.c_char_p * self.n_values)()
                fill = ""
            else:
                from fmpy.fmi3 import fmi3Binary

                self.cbuf = (fmi3Binary * self.n_values)()
                self.sizes = (ctypes.c_size_t * self.n_values)()
                fill = b""
            self.values = np.empty(self.n_values, dtype=object)
            self.values[:] = [fill] * self.n_values
            self.typed = None
            return
        ctype = _ctype(fmi3, type_name)
        self.cbuf = (ctype * self.n_values)()
        typed = np.ctypeslib.as_array(self.cbuf)
        self.kind = _CTYPES[type_name][1]
        if ctype is ctypes.c_double or type_name in ("Int64", "UInt64"):
            self.values = typed  # the ports view the C buffer itself: no copy
            self.typed = None
        else:
            self.values = np.zeros(self.n_values)
            self.typed = typed

    def bind(self, component, direction: str) -> tuple:
        """(C function, its arguments, converter or None) for the hot path."""
        if self.sizes is not None:
            args = (component, self.vr, self.n_vr, self.sizes, self.cbuf, self.n_values)
        else:
            args = (component, self.vr, self.n_vr, self.cbuf)
            if self.fmi3:
                args += (self.n_values,)
        conv = None
        if self.kind in ("string", "binary"):
            conv = self._to_c if direction == "Set" else self._from_c
        elif self.typed is not None:
            conv = self._to_typed if direction == "Set" else self._from_typed
        return self.fn, args, conv

    def _to_typed(self) -> None:
        if self.kind == "bool":
            np.not_equal(self.values, 0.0, out=self.typed)
        elif self.kind == "int":
            np.copyto(self.typed, np.rint(self.values), casting="unsafe")
        else:
            np.copyto(self.typed, self.values, casting="same_kind")

    def _from_typed(self) -> None:
        np.copyto(self.values, self.typed, casting="unsafe")

    def _to_c(self) -> None:
        if self.kind == "string":
            self._keep = [str(x).encode("utf-8") for x in self.values]
            for i, b in enumerate(self._keep):
                self.cbuf[i] = b
            return
        self._keep = []
        for i, x in enumerate(self.values):
            data = bytes(x)
            buf = (ctypes.c_uint8 * max(1, len(data))).from_buffer_copy(data or b"\0")
            self._keep.append(buf)
            self.cbuf[i] = ctypes.cast(buf, type(self.cbuf[i]))
            self.sizes[i] = len(data)

    def _from_c(self) -> None:
        if self.kind == "string":
            for i in range(self.n_values):
                b = self.cbuf[i]
                self.values[i] = b.decode("utf-8", "replace") if b is not None else ""
            return
        for i in range(self.n_values):
            ptr, n = self.cbuf[i], self.sizes[i]
            self.values[i] = ctypes.string_at(ptr, n) if (n and ptr) else b""

    def _args(self, component) -> tuple:
        if self.sizes is not None:
            return (component, self.vr, self.n_vr, self.sizes, self.cbuf, self.n_values)
        if self.fmi3:
            return (component, self.vr, self.n_vr, self.cbuf, self.n_values)
        return (component, self.vr, self.n_vr, self.cbuf)

    def push(self, component) -> int:
        if self.kind in ("string", "binary"):
            self._to_c()
        elif self.typed is not None:
            self._to_typed()
        return self.fn(*self._args(component))

    def pull(self, component) -> int:
        st = self.fn(*self._args(component))
        if st <= 1:
            if self.kind in ("string", "binary"):
                self._from_c()
            elif self.typed is not None:
                self._from_typed()
        return st


class FmuState:
    """A saved FMU state (``fmi?GetFMUstate``) plus the outputs at that time.

    The FMU-side memory is freed when this object is garbage collected.
    """

    __slots__ = ("handle", "y", "time", "_finalizer", "__weakref__")

    def __init__(self, slave: FmuSlave, handle, y: dict[str, np.ndarray], time: float):
        self.handle = handle
        self.y = y
        self.time = time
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


class FmuSlave(Slave):
    """A co-simulation FMU (FMI 2.0 or 3.0) run through fmpy.

    ``FmuSlave(name, path, **params)``: ``path`` is the ``.fmu`` file; ``params`` are FMU
    parameters by name (vector parameters as lists). Ports and parameters are read from
    the model description (see the module docstring); call :meth:`describe` or
    :func:`describe_fmu` for the table.

    The FMU is instantiated at :meth:`setup_experiment` (or at
    :meth:`enter_initialization_mode` if that is called first); parameters set with
    :meth:`set_parameters` are written to the FMU before ``enterInitializationMode``.
    """

    type_name = "fmu"

    def __init__(self, name: str = "fmu", path: str | os.PathLike | None = None, **params: Any):
        if path is None:
            raise SlaveError(f"slave {name!r}: an FMU slave needs the path of a .fmu file")
        self.name = name  # (set again by Slave.__init__) for the messages of _describe
        self.path = Path(path)
        self.model_description = md = _read_description(self.path, name)
        self.fmi3 = md.fmiVersion.startswith("3")
        cs = md.coSimulation
        self.model_identifier = cs.modelIdentifier
        self.can_get_set_state = bool(cs.canGetAndSetFMUstate)
        self.can_serialize_state = bool(getattr(cs, "canSerializeFMUstate", False))
        self.can_interpolate_inputs = bool(
            not self.fmi3 and getattr(cs, "canInterpolateInputs", False)
        )
        self._sizes: dict[int, int] = {}  # structural parameter values by value reference
        self._describe(name)
        self._user_params: set[str] = set()
        self._fmu = None
        self._fmi_state = "none"  # instantiated | initialization | step | terminated | error
        self._unzipdir: str | None = None
        self._log: deque[str] = deque(maxlen=200)
        self._n_logged = 0
        self._in: list[_TypedBuffer] = []
        self._out: list[_TypedBuffer] = []
        self._has_der = False
        self._time = 0.0
        super().__init__(name, **params)

    # ------------------------------------------------------------------ description
    def _describe(self, name: str) -> None:
        """Ports and parameters from the model description (arrays sized by the structural
        parameter values in ``self._sizes``)."""
        md = self.model_description
        port_groups, param_groups = _groups(md, name, self.path, self._sizes)
        self._port_groups = {g.name: g for g in port_groups}
        self._param_groups = {g.name: g for g in param_groups}
        try:
            self._params = tuple(self._make_param(g) for g in param_groups)
            self._fixed_ports = self._make_ports(md, port_groups)
        except ValueError as e:  # a start value that is not a number, a bad port size
            raise SlaveError(f"slave {name!r}: FMU {str(self.path)!r}: {e}") from None
        self._structural = {g.name for g in param_groups
                            if g.causality == "structuralParameter"}

    def _make_param(self, g: _Group) -> Param:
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
            s = _parse_start(e.variable, e.count)
            start += s if s is not None else [0.0] * e.count
        if (g.size > 1 or g.elements[0].index != () or g.elements[0].count > 1
                or getattr(v, "dimensions", None)):  # an array (of one element, maybe)
            return Param(g.name, np.array(start), _unit(v), desc, kind="array", size=g.size)
        kind = _CTYPES[g.type_name][1]
        if kind == "bool":
            return Param(g.name, bool(start[0]), "1", desc, kind="boolean")
        if kind == "int":
            return Param(g.name, int(start[0]), _unit(v), desc, kind="integer")
        return Param(g.name, float(start[0]), _unit(v), desc, kind="real")

    def _make_ports(self, md, groups: Sequence[_Group]) -> list[Port]:
        port_of_variable = {e.variable.name: g.name for g in groups for e in g.elements}
        deps = _port_dependencies(md, port_of_variable)
        ports = []
        for g in groups:
            v = g.elements[0].variable
            start = None
            ptype = _PORT_TYPE.get(g.type_name, "float64")
            if g.causality == "input":
                vals = []
                fill = {"string": "", "binary": b""}.get(ptype, 0)
                for e in g.elements:
                    s = _parse_start(e.variable, e.count)
                    vals += s if s is not None else [fill] * e.count
                if len(vals) != g.size:  # e.g. an array resized by a structural parameter
                    vals = (vals * g.size)[:g.size] if len(vals) == 1 else \
                        (vals + [fill] * g.size)[:g.size]
                start = vals[0] if g.size == 1 else tuple(vals)
            dep: tuple[str, ...] | None = ()
            if g.causality == "output":
                dep = deps.get(g.name, None)
            ports.append(Port(g.name, g.causality, g.size, _unit(v), v.description or "",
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
    def log_messages(self) -> list[str]:
        """The most recent messages the FMU logged (at most 200)."""
        return list(self._log)

    def _instantiate(self) -> None:

        if self._fmu is not None:
            return
        md = self.model_description
        self._unzipdir = _extracted(self.path)
        kwargs = dict(guid=md.guid, unzipDirectory=self._unzipdir,
                      modelIdentifier=self.model_identifier, instanceName=self.name)
        since = self._n_logged
        try:
            if self.fmi3:
                from fmpy.fmi3 import FMU3Slave

                fmu = FMU3Slave(**kwargs)

                def log3(env, status, category, message):
                    self._record(status, category, message)

                # no Event Mode (the instance is in Step Mode after initialisation) and no
                # early return: this master steps to the communication points it asks for
                fmu.instantiate(logMessage=log3, loggingOn=False, eventModeUsed=False,
                                earlyReturnAllowed=False)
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
        _guard_process_exit(fmu.dll)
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

    def _set_variables(self, g: _Group, values: list) -> None:
        fmu = self._fmu
        suffix = _fn_suffix(self.fmi3, g.type_name)
        setter = getattr(fmu, "set" + suffix)
        kind = _CTYPES.get(g.type_name, (None, "string"))[1]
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
        if self._fmu is None or not getattr(self, "_setup_done", False):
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
            by_type: dict[str, list[_Group]] = {}
            for g in groups:
                by_type.setdefault(g.type_name, []).append(g)
            for type_name, gs in by_type.items():
                elements = [e for g in gs for e in g.elements]
                buf = _TypedBuffer(self._lib, self.fmi3, type_name, direction, elements)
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
                self._der_fn = self._lib.fmi2SetRealInputDerivatives
                self._der_vr = (ctypes.c_uint * n)(*[e.variable.valueReference
                                                     for e in elements])
                self._der_order = (ctypes.c_int * n)(*([1] * n))
                self._der_buf = (ctypes.c_double * n)()
                self._der_n = n
                self._der_args = (self._component, self._der_vr, n, self._der_order,
                                  self._der_buf)
                self._has_der = True
                view = np.ctypeslib.as_array(self._der_buf)
                i = 0
                for g in real_in:
                    self.du[g.name] = view[i:i + g.size]
                    i += g.size
        for p in self.inputs():  # non-interpolated inputs still get a du array
            self.du.setdefault(p.name, np.zeros(p.size))
        self._do_step_fn = self._lib.fmi3DoStep if self.fmi3 else self._lib.fmi2DoStep
        if self.fmi3:
            self._flags = [ctypes.c_bool() for _ in range(3)]
            self._terminate_flag = self._flags[1]
            self._last_time = ctypes.c_double()
            self._step_ptrs = (*(ctypes.pointer(f) for f in self._flags),
                               ctypes.pointer(self._last_time))
        self._push_calls = [b.bind(self._component, "Set") for b in self._in]
        self._pull_calls = [b.bind(self._component, "Get") for b in self._out]

    def _push_inputs(self, t: float) -> None:
        comp = self._component
        for buf in self._in:
            st = buf.push(comp)
            if st > 1:
                self._fail(buf.fn.__name__, st, self._n_logged, t)

    def _pull_outputs(self, t: float) -> None:
        comp = self._component
        for buf in self._out:
            st = buf.pull(comp)
            if st > 1:
                self._fail(buf.fn.__name__, st, self._n_logged, t)

    def exit_initialization_mode(self) -> None:
        t0 = self.start_time
        self._push_inputs(t0)
        # FMI 3: instantiated with eventModeUsed = false, the instance is now in Step Mode
        # (fmi3EnterStepMode is only allowed from Event Mode)
        self._call("fmi3ExitInitializationMode" if self.fmi3 else "fmi2ExitInitializationMode",
                   self._fmu.exitInitializationMode, t=t0)
        self._fmi_state = "step"
        self._pull_outputs(t0)
        self._time = t0
        self._initialized = True
        self.terminate_requested = False
        self.terminated_at = None

    def do_step(self, t: float, h: float) -> bool:
        """``fmi?DoStep(t, h)`` after writing ``self.u`` (and ``self.du`` when the FMU can
        interpolate inputs); ``self.y`` holds the outputs at ``t + h``. False on discard."""
        since = self._n_logged
        for fn, args, conv in self._push_calls:
            if conv is not None:
                conv()
            st = fn(*args)
            if st > 1:
                self._fail(fn.__name__, st, since, t)
        if self._has_der:
            st = self._der_fn(*self._der_args)
            if st > 1:
                self._fail("fmi2SetRealInputDerivatives", st, since, t)
        # noSetFMUStatePriorToCurrentPoint: true unless the master may restore an earlier
        # state (rollback, adaptive step doubling)
        no_prior = not self.may_restore_state
        t_end = t + h
        if self.fmi3:
            st = self._do_step_fn(self._component, t, h, no_prior, *self._step_ptrs)
        else:
            st = self._do_step_fn(self._component, t, h, int(no_prior))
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
            if self._flags[2].value:  # earlyReturn although earlyReturnAllowed = false
                self._fmi_state = "error"
                raise FmuCallError(
                    f"{self._where(t)}: fmi3DoStep(h = {h!r}) returned early at "
                    f"lastSuccessfulTime = {self._last_time.value!r} although the instance "
                    "was created with earlyReturnAllowed = false" + self._messages(since))
            if self._terminate_flag.value:
                self.terminate_requested = True
        if self.terminate_requested:
            self.terminated_at = t_end
        for fn, args, conv in self._pull_calls:
            st = fn(*args)
            if st > 1:
                self._fail(fn.__name__, st, since, t + h)
            if conv is not None:
                conv()
        self._time = t_end
        return True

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
        at communication points in FMI 2 and in step mode in FMI 3)."""
        self._push_inputs(t)
        self._pull_outputs(t)

    def terminate(self) -> None:
        """``fmi?Terminate``, from the states that allow it only (FMI 2: stepComplete,
        stepFailed; FMI 3: Step Mode): not after an FMU error, not twice."""
        if self._fmu is not None and self._fmi_state in ("step", "stepFailed"):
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
            try:
                if self.fmi3:
                    fmu.fmi3FreeInstance(fmu.component)
                else:
                    fmu.fmi2FreeInstance(fmu.component)
            finally:
                # the instance is gone: it can log no more (see _fmi2_log_dispatcher)
                _LOG_ROUTES.pop(getattr(self, "_log_env", None), None)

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
        return FmuState(self, handle, {k: v.copy() for k, v in self.y.items()}, self._time)

    def set_state(self, state: FmuState) -> None:
        self._need_state("restore")
        self._call("setFMUState", self._fmu.setFMUState, state.handle, t=self._time)
        for k, v in state.y.items():
            self.y[k][:] = v
        self._time = state.time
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
        return pickle.dumps((data, state.y, state.time))

    def deserialize_state(self, data: bytes) -> FmuState:
        self._need_state("deserialize")
        raw, y, time = pickle.loads(data)
        handle = self._call("deserializeFMUState", self._fmu.deserializeFMUState, raw,
                            t=time)
        return FmuState(self, handle, y, time)


def describe_fmu(path: str | os.PathLike) -> str:
    """A table of an FMU's parameters, inputs and outputs with units and descriptions
    (for ``onorbit-cosim describe``). Raises :class:`SlaveError` for a bad file."""
    path = Path(path)
    md = _read_description(path, path.stem)
    port_groups, param_groups = _groups(md, path.stem, path)
    port_of_variable = {e.variable.name: g.name for g in port_groups for e in g.elements}
    deps = _port_dependencies(md, port_of_variable)
    cs = md.coSimulation
    head = [
        f"FMU {path.name}: {md.modelName} (FMI {md.fmiVersion} co-simulation, "
        f"generated by {md.generationTool or 'unknown tool'})",
    ]
    if md.description:
        head.append(f"  {md.description}")
    head.append(f"  can get/set state: {bool(cs.canGetAndSetFMUstate)}; "
                f"can interpolate inputs: {bool(getattr(cs, 'canInterpolateInputs', False))}")
    rows = [("name", "causality", "size", "type", "unit", "description")]
    for g in list(param_groups) + list(port_groups):
        v = g.elements[0].variable
        unit = _unit(v)
        du = _display_unit(v)
        if du and du != unit:
            unit += f" (display {du})"
        desc = v.description or ""
        if g.causality == "output":
            d = deps.get(g.name)
            desc += (" [depends on all inputs]" if d is None
                     else f" [feedthrough from {', '.join(d)}]" if d else "")
        rows.append((g.name, g.causality, str(g.size), g.type_name, unit, desc))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = head + [""] + [
        "  ".join(r[i].ljust(widths[i]) for i in range(5)) + "  " + r[5] for r in rows
    ]
    return "\n".join(line.rstrip() for line in lines)
