"""Export a Python :class:`Slave` as a co-simulation FMU (FMI 2.0 via pythonfmu, FMI 3.0 via
pythonfmu3).

``build_fmu("package.module:Class", out_dir, "ModelName", fmi_version="2.0")`` writes a small
script that subclasses pythonfmu's ``Fmi2Slave`` (or pythonfmu3's ``Fmi3Slave``) through
:class:`Fmi2SlaveAdapter` / :class:`Fmi3SlaveAdapter`, builds it with the pythonfmu builder
and post-processes the ``modelDescription.xml`` in the zip (units, descriptions,
``ModelStructure`` with output dependencies and initial unknowns) so that
``fmpy.validation.validate_fmu`` reports no problem. The FMU imports ``onorbit_cosim`` at
run time: installed in the Python that loads the FMU, or carried in its ``resources/``
(``project_files``; ``fmus/build.py`` does so for the catalog entries with ``bundle``).

Variable mapping (FMI structured naming, the convention of :mod:`onorbit_cosim.cosim.fmu`):

- every Port element ``i`` -> scalar variable ``name[i+1]`` (a size-1 port keeps its plain
  name), causality input/output, with the port's unit and description;
- every :class:`Param` -> parameter (variability ``fixed``): real/integer/boolean/string as
  such, arrays of known size as scalars ``name[i+1]``, arrays of unknown size as a String
  holding whitespace- or JSON-separated numbers; parameters given in ``build_params`` are
  fixed at build time and not exposed (use them for structural sizes, e.g. a link count);
- ``Port.depends_on`` -> ``ModelStructure`` output dependencies (``None``: attribute omitted,
  meaning all inputs).

Life-cycle inside the FMU: parameters are written to the slave (``set_parameters``) as the
importer sets them; ``setupExperiment`` -> ``setup_experiment``; ``enterInitializationMode``
-> ``enter_initialization_mode`` (the port buffers are created, inputs are written into
them); ``exitInitializationMode`` -> ``exit_initialization_mode`` (the slave's
``initialize``); ``doStep`` -> ``do_step`` (a False return is a rejected step); reading an
output with direct feedthrough after an input changed calls ``update_outputs``. A
:class:`SlaveError` (or any exception) raised by the slave is logged with status error (in
the standard ``logStatusError`` category) and fails the FMI call: pythonfmu and pythonfmu3
return ``fmiFatal`` for every Python exception (they offer no way to return ``fmiError``);
:class:`~onorbit_cosim.cosim.fmu.FmuSlave` re-raises it as a :class:`SlaveError` with the
logged message, the FMU file and the time.
"""

from __future__ import annotations

import importlib
import json
import re
import shutil
import sys
import tempfile
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from xml.dom import minidom
from xml.etree import ElementTree as ET

import numpy as np

# Inside an FMU only one of the two is at hand (the builder copies pythonfmu into an FMI 2.0
# FMU's resources, pythonfmu3 into an FMI 3.0 one): the other adapter is then unusable.
try:
    from pythonfmu import Fmi2Slave as _Fmi2Slave
    from pythonfmu.enums import Fmi2Status as _Fmi2Status
except ImportError:  # pragma: no cover (inside an FMI 3.0 FMU)
    _Fmi2Slave, _Fmi2Status = object, None
try:
    from pythonfmu3 import Fmi3Slave as _Fmi3Slave
    from pythonfmu3.enums import Fmi3Status as _Fmi3Status
except ImportError:  # pragma: no cover (inside an FMI 2.0 FMU)
    _Fmi3Slave, _Fmi3Status = object, None

from .slave import Port, Slave, SlaveError

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def load_slave_class(path: str) -> type[Slave]:
    """``"package.module:Class"`` -> the class (a :class:`Slave` subclass)."""
    if ":" not in path:
        raise SlaveError(f"slave class {path!r}: expected 'package.module:ClassName'")
    module_name, _, cls_name = path.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as e:
        raise SlaveError(f"slave class {path!r}: cannot import module {module_name!r}: {e}") \
            from None
    cls = getattr(module, cls_name, None)
    if cls is None or not (isinstance(cls, type) and issubclass(cls, Slave)):
        raise SlaveError(f"slave class {path!r}: {cls_name!r} is not a Slave subclass in "
                         f"{module_name!r}")
    return cls


def _parse_numbers(text: str) -> np.ndarray:
    text = text.strip()
    if not text:
        return np.zeros(0)
    if text.startswith("["):
        return np.asarray(json.loads(text), dtype=float).reshape(-1)
    return np.asarray([float(x) for x in re.split(r"[\s,;]+", text) if x], dtype=float)


def _format_numbers(a: Any) -> str:
    return " ".join(repr(float(x)) for x in np.asarray(a, dtype=float).reshape(-1))


def element_names(port_or_param_name: str, size: int) -> list[str]:
    """FMU scalar names of a vector: ``name[1]..name[n]``; size 1 keeps the plain name."""
    if size == 1:
        return [port_or_param_name]
    return [f"{port_or_param_name}[{i + 1}]" for i in range(size)]


class _AdapterMixin:
    """Maps the pythonfmu slave API onto a :class:`Slave` (shared by FMI 2 and FMI 3)."""

    slave_class: str = ""
    build_params: dict = {}
    model_doc: str = ""
    _fmi3 = False

    def _adapter_init(self) -> None:
        cls = load_slave_class(self.slave_class)
        self._slave: Slave = cls(self.instance_name, **self.build_params)
        self._build_ports: list[Port] = list(self._slave.port_list())
        self._t = 0.0
        self._entered = False
        self._dirty = True
        self._feedthrough = {p.name for p in self._build_ports
                             if p.causality == "output" and p.depends_on != ()}
        # staging buffers (valid until enter_initialization_mode, then the slave's own)
        self._buf: dict[str, np.ndarray] = {}
        for p in self._build_ports:
            start = p.start_array()
            self._buf[p.name] = np.zeros(p.size) if start is None else start.copy()
        # the description goes into modelDescription.xml through _fix_model_description
        self._register_all()

    # ---------------------------------------------------------------- registration
    def _register_all(self) -> None:
        V = self._vars
        if self._fmi3:
            self.register_variable(V["Float64"]("time", causality=V["independent"],
                                                variability=V["continuous"],
                                                description="simulation time",
                                                getter=lambda: self._t))
        for prm in self._slave.parameter_list():
            if prm.name in self.build_params:
                continue
            kind = prm.resolved_kind
            common = dict(causality=V["parameter"], variability=V["fixed"],
                          description=prm.description or None)
            if kind == "array" and prm.size is not None:
                for i, nm in enumerate(element_names(prm.name, prm.size)):
                    self._register(V["Real"](nm, getter=self._param_elem_getter(prm.name, i),
                                             setter=self._param_elem_setter(prm.name, i),
                                             **common), prm.unit)
            elif kind in ("array", "string"):
                self._register(V["String"](prm.name, getter=self._param_str_getter(prm.name),
                                           setter=self._param_str_setter(prm.name),
                                           **common), None)
            else:
                typ = {"real": "Real", "integer": "Integer", "boolean": "Boolean"}[kind]
                self._register(V[typ](prm.name, getter=self._param_getter(prm.name),
                                      setter=self._param_setter(prm.name), **common),
                               prm.unit if kind == "real" else None)
        # value reference -> (port, element) of every port element, for the vectorised
        # get/set of whole blocks (_port_plan); the getters and setters do the same per element
        self._elem: dict[int, tuple[str, int, bool]] = {}
        self._plans: dict = {}
        for p in self._build_ports:
            causality = V["input"] if p.causality == "input" else V["output"]
            desc = p.description + (f" [{p.frame}]" if p.frame else "")
            for i, nm in enumerate(element_names(p.name, p.size)):
                kw = dict(causality=causality, variability=V["continuous"],
                          description=desc or None, getter=self._port_getter(p.name, i))
                if p.causality == "input":
                    kw["setter"] = self._port_setter(p.name, i)
                var = V["Real"](nm, **kw)
                self._register(var, p.unit)
                self._elem[var.value_reference] = (p.name, i, p.causality == "input")

    def _register(self, var, unit: str | None) -> None:
        self.register_variable(var)  # units are written by _fix_model_description

    def _param_getter(self, name):
        return lambda: self._slave.p[name]

    def _param_setter(self, name):
        return lambda v: self._guard(self._slave.set_parameters, {name: v})

    def _param_elem_getter(self, name, i):
        return lambda: float(np.asarray(self._slave.p[name], dtype=float).reshape(-1)[i])

    def _param_elem_setter(self, name, i):
        def set_elem(v):
            a = np.array(self._slave.p[name], dtype=float).reshape(-1)
            a[i] = v
            self._guard(self._slave.set_parameters, {name: a})
        return set_elem

    def _param_str_getter(self, name):
        def get():
            v = self._slave.p[name]
            if v is None:
                return ""
            return v if isinstance(v, str) else _format_numbers(v)
        return get

    def _param_str_setter(self, name):
        prm = {p.name: p for p in self._slave.parameter_list()}[name]

        def set_str(text):
            if prm.resolved_kind == "array":
                try:
                    value: Any = _parse_numbers(text)
                except ValueError:
                    self._guard(_raise, f"parameter {name!r}: cannot read numbers from "
                                f"{text!r} (expected whitespace- or JSON-separated numbers)")
                    return
            else:
                value = text
            self._guard(self._slave.set_parameters, {name: value})
        return set_str

    def _port_getter(self, name, i):
        if name in self._feedthrough:
            def get_ft():
                if self._dirty and self._entered and self._slave._initialized:
                    self._guard(self._slave.update_outputs, self._t)
                    self._dirty = False
                return float(self._buf[name][i])
            return get_ft
        return lambda: float(self._buf[name][i])

    def _port_setter(self, name, i):
        def set_in(v):
            self._buf[name][i] = v
            self._dirty = True
        return set_in

    # ------------------------------------------------------- vectorised port access
    # pythonfmu's get_real / set_real (pythonfmu3's get_float64 / set_float64) call one
    # Python getter or setter per scalar, ~3 us each: 1 ms for the few hundred inputs of a
    # Perturbation FMU. A call whose value references are all port elements (what an
    # importer sends every step) is done here instead with one numpy copy per port, the same
    # values as the per-element calls; any other call goes through the base class.
    def _port_plan(self, vrs, inputs: bool):
        """``[(port, element indices, positions in the call), ...]`` for ``vrs``, or None
        when one of them is not a port element (an input, if ``inputs``) or one repeats."""
        key = (inputs, tuple(vrs))
        plan = self._plans.get(key, ())
        if plan != ():
            return plan
        elems = [self._elem.get(vr) for vr in key[1]]
        plan = None
        if all(e is not None and (e[2] or not inputs) for e in elems) \
                and len(set(key[1])) == len(elems):
            groups: dict[str, tuple[list, list]] = {}
            for pos, (name, i, _) in enumerate(elems):
                g = groups.setdefault(name, ([], []))
                g[0].append(i)
                g[1].append(pos)
            plan = [(name, np.array(idx), np.array(pos)) for name, (idx, pos) in groups.items()]
        self._plans[key] = plan
        return plan

    def _set_ports(self, vrs, values) -> bool:
        plan = self._port_plan(vrs, True)
        if plan is None:
            return False
        vals = np.asarray(values, dtype=float)
        buf = self._buf
        for name, idx, pos in plan:
            buf[name][idx] = vals[pos]
        self._dirty = True
        return True

    def _get_ports(self, vrs):
        plan = self._port_plan(vrs, False)
        if plan is None:
            return None
        if self._dirty and self._entered and self._slave._initialized \
                and any(name in self._feedthrough for name, _, _ in plan):
            self._guard(self._slave.update_outputs, self._t)
            self._dirty = False
        out = np.empty(len(vrs))
        buf = self._buf
        for name, idx, pos in plan:
            out[pos] = buf[name][idx]
        return out.tolist()

    # ------------------------------------------------------------------ life-cycle
    def _guard(self, fn, *args):
        """Call the slave; log its exception with status error and re-raise it (pythonfmu
        turns the exception into fmiError)."""
        try:
            return fn(*args)
        except Exception as e:
            msg = str(e) if isinstance(e, SlaveError) else f"{type(e).__name__}: {e}"
            self.log(msg, self._status_error)
            raise

    def _enter(self) -> None:
        s = self._slave
        self._guard(s.enter_initialization_mode)
        built = [(p.name, p.causality, p.size) for p in self._build_ports]
        now = [(p.name, p.causality, p.size) for p in s.port_list()]
        if now != built:
            changed = sorted({n for n, _, _ in set(now) ^ set(built)})
            self._guard(_raise, (
                f"the ports {changed} of {self.slave_class!r} changed size with the "
                "parameters since the FMU was built; fix the parameters that size ports "
                "with build_params"))
        for p in self._build_ports:
            target = s.u if p.causality == "input" else s.y
            if p.causality == "input":
                target[p.name][:] = self._buf[p.name]
            self._buf[p.name] = target[p.name]  # from now on the slave's own buffers
        self._entered = True
        self._dirty = True

    def exit_initialization_mode(self, *args):
        self._guard(self._slave.exit_initialization_mode)
        self._dirty = False
        return True

    def terminate(self, *args):
        self._guard(self._slave.terminate)
        return True

    def _step(self, current_time: float, step_size: float) -> bool:
        ok = self._guard(self._slave.do_step, current_time, step_size)
        if ok is False:
            self.log(f"step from t = {current_time!r} with h = {step_size!r} rejected",
                     self._status_discard)
            return False
        self._t = current_time + step_size
        self._dirty = False
        return True

    # FMU state: the slave's own snapshot (pythonfmu stores the returned object)
    def _get_fmu_state(self):
        s = self._slave
        state = self._guard(s.get_state)
        return {"slave": state, "t": self._t,
                "u": {k: v.copy() for k, v in s.u.items()}}

    def _set_fmu_state(self, state):
        s = self._slave
        self._guard(s.set_state, state["slave"])
        for k, v in state["u"].items():
            s.u[k][:] = v
        self._t = state["t"]
        self._dirty = True


def _raise(msg: str):
    raise SlaveError(msg)


def _fmi2_vars():
    from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Integer, Real, String

    return {"Real": Real, "Float64": Real, "Integer": Integer, "Boolean": Boolean,
            "String": String, "parameter": Fmi2Causality.parameter,
            "input": Fmi2Causality.input, "output": Fmi2Causality.output,
            "fixed": Fmi2Variability.fixed,
            "continuous": Fmi2Variability.continuous}


def _fmi3_vars():
    from pythonfmu3 import Boolean, Float64, Fmi3Causality, Fmi3Variability, Int32, String

    return {"Real": Float64, "Float64": Float64, "Integer": Int32, "Boolean": Boolean,
            "String": String, "parameter": Fmi3Causality.parameter,
            "input": Fmi3Causality.input, "output": Fmi3Causality.output,
            "independent": Fmi3Causality.independent, "fixed": Fmi3Variability.fixed,
            "continuous": Fmi3Variability.continuous}




class Fmi2SlaveAdapter(_AdapterMixin, _Fmi2Slave):
    """pythonfmu ``Fmi2Slave`` running a :class:`Slave` (set ``slave_class``)."""

    _fmi3 = False

    def __init__(self, **kwargs):
        _Fmi2Slave.__init__(self, **kwargs)
        self._vars = _fmi2_vars()
        self._status_error = _Fmi2Status.error
        self._status_discard = _Fmi2Status.discard
        self._adapter_init()

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._t = float(start_time)
        self._guard(self._slave.setup_experiment, start_time, stop_time, tolerance)

    def enter_initialization_mode(self):
        self._enter()

    def do_step(self, current_time, step_size):
        return self._step(current_time, step_size)

    def get_real(self, vrs):
        out = self._get_ports(vrs)
        return _Fmi2Slave.get_real(self, vrs) if out is None else out

    def set_real(self, vrs, values):
        if not self._set_ports(vrs, values):
            _Fmi2Slave.set_real(self, vrs, values)

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        import pickle

        return pickle.dumps(state)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        import pickle

        return pickle.loads(data)

class Fmi3SlaveAdapter(_AdapterMixin, _Fmi3Slave):
    """pythonfmu3 ``Fmi3Slave`` running a :class:`Slave` (set ``slave_class``)."""

    _fmi3 = True

    def __init__(self, **kwargs):
        _Fmi3Slave.__init__(self, **kwargs)
        self._vars = _fmi3_vars()
        self._status_error = _Fmi3Status.error
        self._status_discard = _Fmi3Status.discard
        self._adapter_init()

    def setup_experiment(self, start_time, *args):
        self._t = float(start_time)
        self._guard(self._slave.setup_experiment, start_time)

    def enter_initialization_mode(self, *args):
        self._enter()

    def do_step(self, current_time, step_size, *args):
        return self._step(current_time, step_size)

    def get_float64(self, vrs):
        out = self._get_ports(vrs)
        return _Fmi3Slave.get_float64(self, vrs) if out is None else out

    def set_float64(self, vrs, values):
        if not self._set_ports(vrs, values):
            _Fmi3Slave.set_float64(self, vrs, values)

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        import pickle

        return pickle.dumps(state)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        import pickle

        return pickle.loads(data)


_SCRIPT = '''"""FMU {model_name}: generated by onorbit_cosim.cosim.fmu_export (do not edit).

{description}
Wraps the onorbit-cosim slave {slave_class} (FMI {fmi_version}).
"""
import json

# the base class is imported from onorbit_cosim (not from the copy of pythonfmu the builder
# puts into resources/) so that the adapter and the base are the same class objects
from onorbit_cosim.cosim.fmu_export import {adapter}
from onorbit_cosim.cosim.fmu_export import _{base_class} as {base_class}


class {model_name}({adapter}, {base_class}):
    slave_class = {slave_class!r}
    build_params = json.loads({build_params!r})
    model_doc = {description!r}

    # __init__ must be defined in this file: with an inherited __init__, pythonfmu 0.7.0
    # corrupts the interpreter's memory from the second instance of the FMU on
    def __init__(self, **kwargs):
        {adapter}.__init__(self, **kwargs)
'''


def build_fmu(slave_class_path: str, out_dir: str | Path, model_name: str,
              fmi_version: str = "2.0", build_params: dict | None = None,
              description: str = "", project_files: Sequence[str | Path] = ()) -> Path:
    """Build ``<out_dir>/<model_name>.fmu`` from the Slave class ``"module:Class"``.

    ``build_params`` are parameters fixed at build time (not exposed as FMU parameters;
    use them for anything that sizes a port). Raises :class:`SlaveError` for a bad class,
    model name, FMI version or parameter; the FMU passes ``fmpy.validation.validate_fmu``.
    ``project_files`` (Python files or folders) are copied into the FMU's ``resources/``,
    which is on ``sys.path`` when the FMU runs: use it for a slave module that is not part of
    an installed package (its folder is put on ``sys.path`` while building, too).
    """
    build_params = dict(build_params or {})
    if fmi_version not in ("2.0", "3.0"):
        raise SlaveError(f"build_fmu({model_name!r}): fmi_version must be '2.0' or '3.0', "
                         f"got {fmi_version!r}")
    if not _IDENT.match(model_name):
        raise SlaveError(f"build_fmu: model name {model_name!r} must be a Python identifier "
                         "(it is the FMU's modelIdentifier and class name)")
    project_files = [Path(f).resolve() for f in project_files]
    for f in project_files:
        if not f.exists():
            raise SlaveError(f"build_fmu({model_name!r}): project file {str(f)!r} does not "
                             "exist")
    extra_path = [str(f.parent) for f in project_files if str(f.parent) not in sys.path]
    sys.path[:0] = extra_path
    try:
        return _build(slave_class_path, Path(out_dir), model_name, fmi_version, build_params,
                      description, project_files)
    finally:
        for p in extra_path:
            if p in sys.path:
                sys.path.remove(p)


def _build(slave_class_path: str, out_dir: Path, model_name: str, fmi_version: str,
           build_params: dict, description: str, project_files: list[Path]) -> Path:
    cls = load_slave_class(slave_class_path)
    probe = cls(model_name, **build_params)  # validates build_params (names, types)
    ports = probe.port_list()
    try:
        json_params = json.dumps({k: _jsonable(v) for k, v in probe.p.items()
                                  if k in build_params})
    except TypeError as e:
        raise SlaveError(f"build_fmu({model_name!r}): build_params must be JSON values: {e}") \
            from None
    description = description or (cls.__doc__ or "").strip().split("\n")[0]
    out_dir.mkdir(parents=True, exist_ok=True)
    dest = out_dir / f"{model_name}.fmu"
    fmi3 = fmi_version == "3.0"
    script = _SCRIPT.format(
        model_name=model_name, description=description, slave_class=slave_class_path,
        fmi_version=fmi_version, build_params=json_params,
        base_class="Fmi3Slave" if fmi3 else "Fmi2Slave",
        adapter="Fmi3SlaveAdapter" if fmi3 else "Fmi2SlaveAdapter",
    )
    with tempfile.TemporaryDirectory(prefix=f"build-{model_name}-") as tmp:
        # the module name must differ between the FMI 2 and FMI 3 builds (and from the
        # class): pythonfmu imports it by name, and both FMUs may be loaded in one process
        module_name = f"_{model_name}_fmi{fmi_version[0]}_fmu"
        script_file = Path(tmp) / f"{module_name}.py"
        script_file.write_text(script)
        part = Path(tmp) / f"{model_name}.fmu"
        state = "true" if cls.can_get_set_state else "false"
        if fmi3:
            from pythonfmu3 import FmuBuilder

            options = {"canGetAndSetFMUState": state, "canSerializeFMUState": state}
        else:
            from pythonfmu import FmuBuilder

            options = {"canGetAndSetFMUstate": state, "canSerializeFMUstate": state,
                       "canInterpolateInputs": "false"}
        try:
            # pythonfmu takes a file name, pythonfmu3 a folder (<folder>/<model_name>.fmu)
            FmuBuilder.build_FMU(script_file, dest=part if not fmi3 else part.parent,
                                 project_files=set(project_files), **options)
        except Exception as e:
            raise SlaveError(f"build_fmu({model_name!r}, FMI {fmi_version}) from "
                             f"{slave_class_path!r} failed: {type(e).__name__}: {e}") from None
        finally:
            sys.modules.pop(module_name, None)
            while tmp in sys.path:
                sys.path.remove(tmp)
        _fix_model_description(part, probe, ports, build_params, fmi3, description)
        shutil.move(str(part), dest.with_suffix(".fmu.part"))
        dest.with_suffix(".fmu.part").replace(dest)
    return dest


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


def _fix_model_description(fmu: Path, probe: Slave, ports: list[Port], build_params: dict,
                           fmi3: bool, description: str) -> None:
    """Units, descriptions and a complete ModelStructure in the built FMU's XML."""
    with zipfile.ZipFile(fmu) as zf:
        entries = {i.filename: zf.read(i.filename) for i in zf.infolist()}
    root = ET.fromstring(entries["modelDescription.xml"])
    if description:
        root.set("description", description)
    units: dict[str, str] = {}
    for prm in probe.parameter_list():
        if prm.name in build_params or prm.resolved_kind not in ("real", "array"):
            continue
        if prm.resolved_kind == "array" and prm.size is None:
            continue
        for nm in element_names(prm.name, prm.size or 1):
            units[nm] = prm.unit
    deps: dict[str, tuple[str, ...] | None] = {}
    size = {p.name: p.size for p in ports}
    for p in ports:
        for nm in element_names(p.name, p.size):
            units[nm] = p.unit
            if p.causality == "output":
                deps[nm] = None if p.depends_on is None else tuple(
                    n for d in p.depends_on for n in element_names(d, size[d]))
    variables = root.find("ModelVariables")
    index: dict[str, int] = {}  # FMI 2: 1-based index; FMI 3: value reference
    outputs: list[str] = []
    for i, var in enumerate(list(variables)):
        name = var.get("name")
        index[name] = int(var.get("valueReference")) if fmi3 else i + 1
        if var.get("causality") == "output":
            outputs.append(name)
        unit = units.get(name)
        if unit and unit != "1":
            if fmi3 and var.tag == "Float64":
                var.set("unit", unit)
            elif not fmi3:
                real = var.find("Real")
                if real is not None:
                    real.set("unit", unit)
    used = sorted({u for u in units.values() if u and u != "1"})
    old = root.find("UnitDefinitions")
    if old is not None:
        root.remove(old)
    if used:
        ud = ET.Element("UnitDefinitions")
        for u in used:
            ET.SubElement(ud, "Unit", name=u)
        pos = list(root).index(root.find("CoSimulation")) + 1
        root.insert(pos, ud)
    ms = root.find("ModelStructure")
    for child in list(ms):
        ms.remove(child)

    def dep_attrs(name: str) -> dict[str, str]:
        d = deps.get(name)
        if d is None:
            return {}
        ids = [str(index[n]) for n in d]
        attrs = {"dependencies": " ".join(ids)}
        if ids:
            attrs["dependenciesKind"] = " ".join("dependent" for _ in ids)
        return attrs

    if fmi3:
        for name in outputs:
            ET.SubElement(ms, "Output", valueReference=str(index[name]), **dep_attrs(name))
        for name in outputs:
            ET.SubElement(ms, "InitialUnknown", valueReference=str(index[name]))
    elif outputs:
        out_el = ET.SubElement(ms, "Outputs")
        for name in outputs:
            ET.SubElement(out_el, "Unknown", index=str(index[name]), **dep_attrs(name))
        init_el = ET.SubElement(ms, "InitialUnknowns")
        for name in outputs:
            ET.SubElement(init_el, "Unknown", index=str(index[name]))
    cs = root.find("CoSimulation")
    cs.set("canHandleVariableCommunicationStepSize", "true")  # pythonfmu3 writes the wrong one
    for el in root.iter():  # drop the old pretty-printing before printing again
        if el.text is not None and not el.text.strip():
            el.text = None
        if el.tail is not None and not el.tail.strip():
            el.tail = None
    xml = minidom.parseString(ET.tostring(root, encoding="utf-8")).toprettyxml(
        indent="  ", encoding="UTF-8")
    entries["modelDescription.xml"] = xml
    tmp = fmu.with_suffix(".rewrite")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
    tmp.replace(fmu)
