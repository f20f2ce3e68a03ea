"""The scenario file: schema, loading, validation and clear error messages.

A scenario (YAML) names the slaves (a built-in Python slave by ``type`` or an FMU by
``fmu``), their parameters and start values, the connections ``a.port -> b.port`` (with
optional element ranges ``a.port[0:3]``), the master settings, the signals to record and
derived metrics. Every user mistake raises :class:`ScenarioError` with the file, the line
where known, the key, the wrong value and what is allowed.

The schema below is the single source of the README's scenario reference
(``python -m onorbit_cosim.scenario --doc``; a test keeps the README in step).
"""

from __future__ import annotations

import copy
import fnmatch
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .cosim.graph import Connection
from .cosim.slave import Slave, SlaveError, suggest

PACKAGE_DIR = Path(__file__).resolve().parent
BUNDLED_DIR = PACKAGE_DIR / "scenarios"
REPO_DIR = PACKAGE_DIR.parent


class ScenarioError(Exception):
    """A mistake in a scenario file or its overrides (exit code 2 in the CLI)."""


# ------------------------------------------------------------------------ schema
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SlaveSpec(_Strict):
    """One slave of the scenario."""

    type: str | None = Field(
        None, description="built-in slave type (see `onorbit-cosim list`) or a user class "
        "`package.module:Class`; exclusive with `fmu`"
    )
    fmu: str | None = Field(
        None,
        description="path of an FMU (relative to the scenario file), or the name of a built FMU "
        "in build/fmus (e.g. `SimpleOrbit`); exclusive with `type`",
    )
    parameters: dict[str, Any] = Field(
        default_factory=dict, description="parameter name -> value (units as the slave documents)"
    )
    start: dict[str, Any] = Field(
        default_factory=dict, description="input name -> start value (number or list)"
    )
    step: float | None = Field(
        None, description="communication step of this slave [s]; default `master.step`; a "
        "multiple of the base step", gt=0,
    )


class AdaptiveSpec(_Strict):
    """Step-doubling adaptive stepping (all slaves on one rate, able to save state)."""

    enabled: bool = Field(False, description="turn adaptive stepping on")
    rtol: float = Field(1e-6, description="relative tolerance on connected outputs", gt=0)
    atol: float = Field(1e-9, description="absolute tolerance on connected outputs", gt=0)
    min_step: float | None = Field(None, description="smallest step [s]", gt=0)
    max_step: float | None = Field(None, description="largest step [s]", gt=0)


class MasterSpec(_Strict):
    """Master algorithm settings."""

    algorithm: Literal["jacobi", "gauss-seidel"] = Field(
        "gauss-seidel", description="`jacobi` (all slaves see the past) or `gauss-seidel` "
        "(in dependency order)"
    )
    step: float = Field(1e-3, description="default communication step [s]", gt=0)
    base_step: float | None = Field(
        None, description="tick of the integer time base [s]; default: gcd of all steps", gt=0
    )
    start_time: float = Field(0.0, description="simulation start time [s] (the scenario epoch)")
    stop_time: float = Field(1.0, description="stop time [s]; exact (integer ticks)")
    extrapolation: Literal[0, 1] = Field(0, description="input extrapolation order, 0 or 1")
    algebraic_loops: Literal["error", "iterate"] = Field(
        "error", description="a cycle of direct-feedthrough dependencies is an `error`, or "
        "`iterate`d to a fixed point at each communication point"
    )
    loop_tolerance: float = Field(1e-10, description="fixed-point tolerance (relative)", gt=0)
    loop_max_iterations: int = Field(100, description="fixed-point iteration limit", ge=1)
    rollback: bool = Field(
        False, description="save states before each step; redo rejected steps as two halves"
    )
    adaptive: AdaptiveSpec = Field(default_factory=AdaptiveSpec, description="adaptive stepping")
    tolerance: float | None = Field(
        None, description="tolerance passed to every slave's setup_experiment", gt=0
    )
    nonfinite: Literal["error", "warn"] = Field(
        "error", description="a NaN or inf in a slave output stops the run (`error`, exit 1, "
        "naming slave, port and time) or is reported once per slave (`warn`)"
    )


class RecordSpec(_Strict):
    """What to record."""

    signals: list[str] = Field(
        default_factory=list,
        description="ports to record: `slave.port`, `slave.*` (all outputs) or `*` (everything)",
    )
    interval: float | None = Field(
        None, description="recording interval [s] (a multiple of each recorded slave's step); "
        "default: every step", gt=0,
    )


class MetricSpec(_Strict):
    """A derived figure written to summary.json."""

    signal: str = Field(..., description="recorded signal `slave.port`")
    index: int | None = Field(None, description="element of a vector signal (0-based)")
    reduce: Literal["final", "initial", "max", "min", "mean", "rms", "maxabs", "norm_final",
                    "max_norm"] = Field("final", description="how to reduce the time series")


class PlotSpec(_Strict):
    """A figure made by `--plot`."""

    title: str = Field("", description="figure title")
    signals: list[str] = Field(..., description="recorded signals to draw (`slave.port`)")
    file: str | None = Field(None, description="file name in the figures folder")
    ylabel: str | None = Field(
        None, description="label of the y axis; `a / b` labels the panels in order when the "
        "signals have several units (a pose: position, quaternion)")


class ScenarioSpec(_Strict):
    """A co-simulation scenario."""

    name: str = Field("", description="scenario name")
    description: str = Field("", description="what the scenario shows")
    slaves: dict[str, SlaveSpec] = Field(..., description="slave name -> slave")
    connections: list[str] = Field(
        default_factory=list, description="`src.port[i:j] -> dst.port[k:l]` (ranges optional)"
    )
    master: MasterSpec = Field(default_factory=MasterSpec, description="master settings")
    record: RecordSpec = Field(default_factory=RecordSpec, description="recording")
    metrics: dict[str, MetricSpec] = Field(
        default_factory=dict, description="name -> metric written to summary.json"
    )
    plots: list[PlotSpec] = Field(default_factory=list, description="figures for `--plot`")

    @field_validator("slaves")
    @classmethod
    def _names(cls, v):
        for name in v:
            if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
                raise ValueError(
                    f"slave name {name!r} must be an identifier (letters, digits, _)"
                )
        if not v:
            raise ValueError("a scenario needs at least one slave")
        return v


# -------------------------------------------------------------- YAML with lines
class _LineLoader(yaml.SafeLoader):
    pass


def _compose_lines(text: str) -> dict[tuple, int]:
    """Map key paths (tuples of keys / list indices) to 1-based line numbers."""
    try:
        root = yaml.compose(text, Loader=_LineLoader)
    except yaml.YAMLError:
        return {}
    lines: dict[tuple, int] = {}

    def walk(node, path):
        lines.setdefault(path, node.start_mark.line + 1)
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                key = k.value
                lines[path + (key,)] = k.start_mark.line + 1
                walk(v, path + (key,))
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                walk(v, path + (i,))

    if root is not None:
        walk(root, ())
    return lines


# ------------------------------------------------------------------ the scenario
@dataclass
class Scenario:
    spec: ScenarioSpec
    path: Path | None = None
    text: str = ""
    lines: dict[tuple, int] = field(default_factory=dict)
    overrides: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.spec.name or (self.path.stem if self.path else "scenario")

    def where(self, *keypath) -> str:
        """'file:line: key' for messages."""
        f = str(self.path) if self.path else "<scenario>"
        line = None
        for n in range(len(keypath), 0, -1):
            if tuple(keypath[:n]) in self.lines:
                line = self.lines[tuple(keypath[:n])]
                break
        key = ".".join(str(k) for k in keypath)
        return f"{f}:{line}: {key}" if line else f"{f}: {key}"

    def base_dir(self) -> Path:
        return self.path.parent if self.path else Path.cwd()


def resolve_scenario_path(ref: str | os.PathLike) -> Path:
    """A path, or the name of a bundled scenario."""
    p = Path(ref)
    if p.is_file():
        return p
    for cand in (BUNDLED_DIR / f"{ref}.yaml", BUNDLED_DIR / f"{ref}"):
        if cand.is_file():
            return cand
    bundled = sorted(q.stem for q in BUNDLED_DIR.glob("*.yaml"))
    raise ScenarioError(
        f"scenario {str(ref)!r}: no such file, and no bundled scenario of that name"
        + suggest(str(ref), bundled)
        + f"; bundled scenarios are {bundled}"
    )


def bundled_scenarios() -> dict[str, str]:
    out = {}
    for q in sorted(BUNDLED_DIR.glob("*.yaml")):
        try:
            d = yaml.safe_load(q.read_text()) or {}
            out[q.stem] = str(d.get("description", "")).strip().splitlines()[0:1]
            out[q.stem] = out[q.stem][0] if out[q.stem] else ""
        except yaml.YAMLError:
            out[q.stem] = "(unreadable)"
    return out


def _parse_value(text: str) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def apply_overrides(data: dict, overrides: Sequence[str], source: str) -> dict:
    """``slave.param=value``, ``slave.start.port=value``, ``slave.step=value``,
    ``master.key=value``, ``record.interval=value``."""
    data = copy.deepcopy(data)
    for ov in overrides:
        if "=" not in ov:
            raise ScenarioError(f"--set {ov!r}: expected key=value, e.g. robot.integrator=rk4")
        key, _, raw = ov.partition("=")
        key = key.strip()
        value = _parse_value(raw)
        parts = key.split(".")
        if len(parts) < 2:
            raise ScenarioError(
                f"--set {ov!r}: the key must be slave.parameter, master.setting or record.setting"
            )
        head = parts[0]
        if head in ("master", "record"):
            node = data.setdefault(head, {})
            for p in parts[1:-1]:
                node = node.setdefault(p, {})
            node[parts[-1]] = value
            continue
        slaves = data.get("slaves") or {}
        if head not in slaves:
            raise ScenarioError(
                f"--set {ov!r}: {source} has no slave {head!r}" + suggest(head, slaves)
                + f"; slaves are {sorted(slaves)}"
            )
        spec = slaves[head] if isinstance(slaves[head], dict) else {}
        slaves[head] = spec
        if parts[1] == "start" and len(parts) == 3:
            spec.setdefault("start", {})[parts[2]] = value
        elif parts[1] in ("step", "fmu", "type") and len(parts) == 2:
            spec[parts[1]] = value
        elif len(parts) == 2:
            spec.setdefault("parameters", {})[parts[1]] = value
        else:
            raise ScenarioError(
                f"--set {ov!r}: use slave.parameter=value or slave.start.input=value"
            )
    return data


def load_scenario(
    ref: str | os.PathLike | Mapping, overrides: Sequence[str] = ()
) -> Scenario:
    """Read, override and validate a scenario (path, bundled name, or a dict)."""
    if isinstance(ref, Mapping):
        path, text = None, yaml.safe_dump(dict(ref), sort_keys=False)
        data = copy.deepcopy(dict(ref))
    else:
        path = resolve_scenario_path(ref)
        try:
            text = path.read_text()
        except OSError as e:
            raise ScenarioError(f"{path}: cannot read: {e.strerror}") from None
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as e:
            mark = getattr(e, "problem_mark", None)
            line = f":{mark.line + 1}" if mark else ""
            problem = getattr(e, "problem", None) or str(e)
            raise ScenarioError(f"{path}{line}: not valid YAML: {problem}") from None
    if not isinstance(data, dict):
        raise ScenarioError(
            f"{path or '<scenario>'}: a scenario is a mapping with the keys 'slaves', "
            f"'connections', 'master', 'record'; got {type(data).__name__}"
        )
    source = str(path) if path else "the scenario"
    data = apply_overrides(data, overrides, source)
    scen = Scenario(spec=None, path=path, text=text, lines=_compose_lines(text),  # type: ignore[arg-type]
                    overrides=list(overrides))
    try:
        scen.spec = ScenarioSpec.model_validate(data)
    except ValidationError as e:
        raise ScenarioError(_format_validation(scen, e, data)) from None
    return scen


def _allowed_keys(model: type[BaseModel]) -> list[str]:
    return list(model.model_fields)


def _format_validation(scen: Scenario, err: ValidationError, data: dict) -> str:
    return format_validation(scen.where, err, ScenarioSpec)


def format_validation(where, err: ValidationError, root: type[BaseModel]) -> str:
    """pydantic's errors as 'file:line: key: problem' lines; ``where(*keypath)`` places a key,
    ``root`` is the schema the data was validated against (to list the allowed keys)."""
    msgs = []
    for item in err.errors()[:5]:
        loc = tuple(item["loc"])
        kind = item["type"]
        if kind == "extra_forbidden":
            key = loc[-1]
            model = _model_at(loc[:-1], root)
            allowed = _allowed_keys(model) if model else []
            msgs.append(
                f"{where(*loc)}: unknown key {key!r}" + suggest(str(key), allowed)
                + (f"; allowed keys are {allowed}" if allowed else "")
            )
        elif kind == "missing":
            msgs.append(f"{where(*loc)}: required key is missing")
        else:
            val = item.get("input")
            msgs.append(f"{where(*loc)}: {item['msg']} (got {val!r})")
    more = len(err.errors()) - 5
    return "\n".join(msgs) + (f"\n... and {more} more" if more > 0 else "")


def _model_at(loc: tuple, root: type[BaseModel] = None) -> type[BaseModel] | None:
    model: type[BaseModel] = root or ScenarioSpec
    i = 0
    while i < len(loc):
        key = loc[i]
        f = model.model_fields.get(str(key))
        if f is None:
            return None
        ann = f.annotation
        origin = getattr(ann, "__origin__", None)
        if origin is dict:
            i += 2  # dict key then value
            ann = ann.__args__[1]
        else:
            i += 1
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            model = ann
        else:
            return None
    return model


# ------------------------------------------------------------------ connections
_END = r"([A-Za-z_]\w*)\.([A-Za-z_][\w.]*?)(?:\[\s*(\d*)\s*(?::\s*(\d*)\s*)?\])?"
_CONN = re.compile(rf"^\s*{_END}\s*->\s*{_END}\s*$")


def parse_connection(text: str, where: str) -> Connection:
    m = _CONN.match(text) if isinstance(text, str) else None
    if not m:
        raise ScenarioError(
            f"{where}: cannot read connection {text!r}; expected 'src.port -> dst.port', "
            "optionally with element ranges such as 'a.y[0:3] -> b.u[3:6]' or 'a.q[2] -> b.u'"
        )
    s, sp, sa, sb, d, dp, da, db = m.groups()

    def rng(a, b, full_text):
        if a is None and b is None:
            return None
        if "[" in full_text and ":" not in full_text.split("[", 1)[1]:
            i = int(a)
            return (i, i + 1)
        lo = int(a) if a else 0
        if not b:
            raise ScenarioError(f"{where}: range in {text!r} needs an end index, e.g. [0:3]")
        return (lo, int(b))

    src_txt, dst_txt = text.split("->")
    return Connection(s, sp, d, dp, rng(sa, sb, src_txt), rng(da, db, dst_txt), text.strip())


# ------------------------------------------------------------------ slave making
def fmu_search_path() -> list[Path]:
    env = os.environ.get("ONORBIT_FMU_PATH")
    dirs = [Path(p) for p in env.split(os.pathsep)] if env else []
    dirs += [Path.cwd() / "build" / "fmus", REPO_DIR / "build" / "fmus"]
    return dirs


def resolve_fmu(ref: str, base: Path) -> Path | None:
    cands = [base / ref, Path(ref)]
    for d in fmu_search_path():
        # a bare name means the FMI 2.0 build, then the FMI 3.0 one (`fmi3/NAME` to choose)
        cands += [d / ref, d / f"{ref}.fmu", d / "fmi2" / f"{ref}.fmu", d / "fmi3" / f"{ref}.fmu"]
    for c in cands:
        if c.is_file():
            return c
    return None


def built_fmus() -> dict[str, Path]:
    """Built FMUs by the name a scenario can use (`fmu: NAME`)."""
    seen: dict[str, Path] = {}
    for d in fmu_search_path():
        if d.is_dir():
            for f in sorted(d.rglob("*.fmu")):
                seen.setdefault(str(f.relative_to(d).with_suffix("")), f)
    return seen


def make_slave(scen: Scenario, name: str) -> Slave:
    from .registry import BUILTIN_SLAVES, load_slave_class

    spec = scen.spec.slaves[name]
    if (spec.type is None) == (spec.fmu is None):
        raise ScenarioError(
            f"{scen.where('slaves', name)}: give exactly one of 'type' (a built-in slave) or "
            "'fmu' (an FMU file)"
        )
    if spec.type is not None and ":" in spec.type:
        cls = _import_user_class(scen, name, spec.type)
        slave = cls(name)
    elif spec.type is not None:
        if spec.type not in BUILTIN_SLAVES:
            raise ScenarioError(
                f"{scen.where('slaves', name, 'type')}: unknown slave type {spec.type!r}"
                + suggest(spec.type, BUILTIN_SLAVES)
                + f"; built-in types are {sorted(BUILTIN_SLAVES)}"
            )
        try:
            cls = load_slave_class(spec.type)
        except (ImportError, AttributeError) as e:
            raise ScenarioError(
                f"{scen.where('slaves', name, 'type')}: slave type {spec.type!r} is not "
                f"available in this installation ({e})"
            ) from None
        slave = cls(name)
    else:
        path = resolve_fmu(spec.fmu, scen.base_dir())
        if path is None:
            have = list(built_fmus())
            raise ScenarioError(
                f"{scen.where('slaves', name, 'fmu')}: FMU {spec.fmu!r} not found (looked "
                f"next to the scenario and in {[str(d) for d in fmu_search_path()]})"
                + suggest(spec.fmu, have)
                + (f"; built FMUs are {have}" if have else "; run `make fmus` to build them")
            )
        from .cosim.fmu import FmuSlave

        try:
            slave = FmuSlave(name, path)
        except SlaveError as e:
            raise ScenarioError(f"{scen.where('slaves', name, 'fmu')}: {e}") from None
    try:
        slave.set_parameters(_resolve_paths(spec.parameters, scen.base_dir()))
    except SlaveError as e:
        key = _first_key_in(str(e), spec.parameters)
        raise ScenarioError(
            f"{scen.where('slaves', name, 'parameters', *( [key] if key else []))}: {e}"
        ) from None
    try:
        slave.port_list()
    except SlaveError as e:
        raise ScenarioError(f"{scen.where('slaves', name)}: {e}") from None
    return slave


def _import_user_class(scen: Scenario, name: str, target: str):
    """``type: package.module:Class``, a user's own Python slave."""
    import importlib

    module, _, clsname = target.partition(":")
    where = scen.where("slaves", name, "type")
    try:
        mod = importlib.import_module(module)
    except ImportError as e:
        raise ScenarioError(f"{where}: cannot import module {module!r} ({e})") from None
    cls = getattr(mod, clsname, None)
    if not (isinstance(cls, type) and issubclass(cls, Slave)):
        raise ScenarioError(f"{where}: {target!r} is not a Slave subclass")
    return cls


def _first_key_in(msg: str, params: Mapping) -> str | None:
    for k in params:
        if repr(k) in msg or f".{k}'" in msg:
            return k
    return None


def _resolve_paths(params: Mapping[str, Any], base: Path) -> dict[str, Any]:
    """Parameters ending in `_file`/`model`/`path` that name an existing file relative to
    the scenario are made absolute, so scenarios can be run from any directory."""
    out = dict(params)
    for k, v in params.items():
        if isinstance(v, str) and (k.endswith(("_file", "_path")) or k in ("model", "path")):
            p = Path(v)
            if not p.is_absolute():
                for root in (base, REPO_DIR):
                    if (root / p).exists():
                        out[k] = str((root / p).resolve())
                        break
    return out


@dataclass
class Built:
    """A scenario turned into objects ready for the master."""

    scenario: Scenario
    slaves: dict[str, Slave]
    connections: list[Connection]
    record: list[tuple[str, str]]  # (slave, port)


def build(scen: Scenario) -> Built:
    spec = scen.spec
    slaves = {name: make_slave(scen, name) for name in spec.slaves}
    conns = []
    for i, text in enumerate(spec.connections):
        c = parse_connection(text, scen.where("connections", i))
        conns.append(c)
    # Validate the wiring here so messages carry file and line.
    from .cosim.graph import ConnectionGraph, GraphError

    try:
        graph = ConnectionGraph(slaves, conns)
    except GraphError as e:
        idx = next((i for i, c in enumerate(conns) if f"'{c}'" in str(e)), None)
        where = scen.where("connections", idx) if idx is not None else scen.where("connections")
        raise ScenarioError(f"{where}: {e}") from None
    for sname, pname in graph.unconnected_inputs():
        port = slaves[sname].port(pname)
        if port.start is None and pname not in spec.slaves[sname].start:
            raise ScenarioError(
                f"{scen.where('slaves', sname)}: input {sname}.{pname} ({port.size} x "
                f"{port.unit}: {port.description}) is not connected and has no start value; "
                f"connect it or give 'start: {{{pname}: ...}}'"
            )
    for sname, sp in spec.slaves.items():
        for key in sp.start:
            names = [p.name for p in slaves[sname].port_list()]
            if key not in names:
                raise ScenarioError(
                    f"{scen.where('slaves', sname, 'start', key)}: slave {sname!r} has no port "
                    f"{key!r}" + suggest(key, names)
                )
    record = expand_record(scen, slaves)
    return Built(scen, slaves, conns, record)


def expand_record(scen: Scenario, slaves: Mapping[str, Slave]) -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    for i, pat in enumerate(scen.spec.record.signals):
        if pat == "*":
            out += [(n, p.name) for n, s in slaves.items() for p in s.outputs()]
            continue
        if "." not in pat:
            raise ScenarioError(
                f"{scen.where('record', 'signals', i)}: {pat!r} is not 'slave.port' or 'slave.*'"
            )
        sname, _, pname = pat.partition(".")
        if sname not in slaves:
            raise ScenarioError(
                f"{scen.where('record', 'signals', i)}: unknown slave {sname!r}"
                + suggest(sname, slaves)
            )
        s = slaves[sname]
        if pname == "*":
            out += [(sname, p.name) for p in s.outputs()]
            continue
        names = [p.name for p in s.port_list()]
        matched = [n for n in names if fnmatch.fnmatchcase(n, pname)]
        if not matched:
            raise ScenarioError(
                f"{scen.where('record', 'signals', i)}: slave {sname!r} has no port {pname!r}"
                + suggest(pname, names) + f"; its ports are {names}"
            )
        out += [(sname, n) for n in matched]
    seen = set()
    uniq = []
    for item in out:
        if item not in seen:
            seen.add(item)
            uniq.append(item)
    return uniq


# ------------------------------------------------------------- schema to Markdown
def schema_markdown() -> str:
    """The scenario reference, generated from the schema (README section)."""
    lines = ["| key | type | default | meaning |", "|---|---|---|---|"]

    def type_text(f) -> str:
        import typing

        def one(a) -> str:
            if typing.get_origin(a) is Literal:
                return " or ".join(repr(v) for v in typing.get_args(a))
            if a is type(None):
                return "null"
            if typing.get_origin(a) in (list, dict):
                inner = ", ".join(one(x) for x in typing.get_args(a))
                return f"{typing.get_origin(a).__name__}[{inner}]"
            if typing.get_args(a):
                return " or ".join(one(x) for x in typing.get_args(a))
            return getattr(a, "__name__", str(a)).replace("typing.", "")

        return one(f.annotation).replace("|", "\\|")

    def walk(model: type[BaseModel], prefix: str) -> None:
        for name, f in model.model_fields.items():
            ann = f.annotation
            key = f"{prefix}{name}"
            origin = getattr(ann, "__origin__", None)
            sub = None
            if isinstance(ann, type) and issubclass(ann, BaseModel):
                sub = ann
            elif origin is dict and isinstance(ann.__args__[1], type) and issubclass(
                ann.__args__[1], BaseModel
            ):
                sub = ann.__args__[1]
                key = f"{key}.<name>"
            elif origin is list and isinstance(ann.__args__[0], type) and issubclass(
                ann.__args__[0], BaseModel
            ):
                sub = ann.__args__[0]
                key = f"{key}[i]"
            if f.is_required():
                default = "required"
            elif f.default_factory is not None:
                default = "" if sub else f"`{f.default_factory()!r}`"
            else:
                default = f"`{f.default!r}`"
            desc = (f.description or "").replace("|", "\\|")
            lines.append(f"| `{key}` | {'mapping' if sub else type_text(f)} | {default} | {desc} |")
            if sub is not None:
                walk(sub, key + ".")

    walk(ScenarioSpec, "")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover
    import sys

    if "--doc" in sys.argv:
        sys.stdout.write(schema_markdown())
