"""Specifications of the C test FMUs and their source-FMU generator.

Each test FMU is one ``model.c`` in ``fmus/testfmus/<Name>/`` plus the shared FMI 2.0 and
FMI 3.0 wrappers in ``common/``. This module holds the variable list of every model and
writes, from that one list, the ``modelDescription.xml`` (FMI 2.0: vectors as scalar
variables ``name[1]..name[n]``; FMI 3.0: array variables with a ``Dimension``), the FMI 3
``sources/buildDescription.xml`` and the C header ``vars.h`` (value references, offsets,
start values). :func:`build_c_fmu` compiles the result with ``fmpy.build`` (CMake) and
zips it into a co-simulation FMU.

============  ==============================================================================
FMU           variables (causality, unit)
============  ==============================================================================
Dahlquist     x' = k x + u, RK4 per step. k (parameter, 1/s), x0 (parameter), u (input, 1/s),
              x (output); get/set state.
MassSpring    m x'' = -k x - c v + F - F_c, F_c = k_c (x - x_c) + d_c (v - v_c); parameters
              m (kg), k (N/m), c (N s/m), k_c (N/m), d_c (N s/m), x0 (m), v0 (m/s); inputs
              F (N), x_c (m), v_c (m/s); outputs x (m), v (m/s), F_c (N, feedthrough from
              x_c, v_c). FMI 2: canInterpolateInputs.
Gain          y = k u (-k u if negate) for 3-vectors; parameters k, negate (Boolean); input u;
              outputs y (feedthrough from u), n_steps (Integer: accepted steps).
FailAt        output y = t; doStep from t >= t_fail returns fmiError with a logged message.
Rejecting     x' = k x, RK4; doStep with h > h_max returns fmiDiscard; get/set state.
Feedthrough   every variable type, ``<type>_out = <type>_in`` (direct feedthrough): FMI 3
              real (Float64), float32, int8, uint8, int16, uint16, integer (Int32), uint32,
              int64, uint64, boolean, string, binary; FMI 2 real, integer, boolean, string.
Terminator    y = t; asks to end the simulation at t >= t_end (FMI 3 terminateSimulation,
              FMI 2 fmi2Discard + fmi2Terminated).
Structural    FMI 3 only: structural parameter n (UInt64, 1..8) sizes the arrays u (input),
              y = k u (output); total = sum(u).
EarlyReturn   FMI 3 only: y = t, events = floor(t / t_event); returns early at multiples of
              t_event when allowed (mightReturnEarlyFromDoStep).
EarlyReturnEvents  the same with Event Mode (hasEventMode): the multiples a step ends on are
              events, signalled (eventHandlingNeeded) and counted in Event Mode.
============  ==============================================================================

Every wrapper enforces its standard's state machine (see ``common/model.h``).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

HERE = Path(__file__).resolve().parent
COMMON = HERE / "common"


@dataclass(frozen=True)
class Var:
    name: str
    # parameter | structural (FMI 3 structuralParameter) | input | output | local (computed
    # by the model, readable, never set; not a port of the master's FmuSlave)
    causality: str
    start: float | int | str | bytes | tuple = 0.0
    unit: str = "1"
    description: str = ""
    # real (Float64) | float32 | int8 | uint8 | int16 | uint16 | integer (Int32) | uint32 |
    # int64 | uint64 | boolean | string | binary (FMI 2: real, integer, boolean, string)
    type: str = "real"
    size: int = 1  # number of values; with size_param: the capacity (the parameter's max)
    depends_on: tuple[str, ...] = ()  # outputs: inputs with direct feedthrough
    size_param: str | None = None  # FMI 3: a structural parameter (uint64) sizing this array
    fmi: tuple[str, ...] = ("2.0", "3.0")  # the FMI versions that have this variable


@dataclass(frozen=True)
class ModelSpec:
    name: str
    description: str
    variables: tuple[Var, ...]
    can_get_set_state: bool = True
    can_interpolate_inputs: bool = False  # FMI 2 only (FMI 3 CS has no input derivatives)
    stop_time: float = 1.0
    step_size: float = 0.01
    # Models outside fmus/testfmus (the native FMUs, onorbit_cosim/fmu_build): the folder of
    # their model.c, and further files copied into sources/ (included by model.c).
    source_dir: Path | None = None
    extra_sources: tuple[Path, ...] = ()
    # CMAKE_C_FLAGS_RELEASE of the binary (None: CMake's, -O3): long generated C compiles
    # much faster at -O1 and runs as fast (onorbit_cosim.symbolic.codegen.DEFAULT_FLAGS)
    c_flags: str | None = None

    early_return: bool = False  # FMI 3: may return early from fmi3DoStep
    event_mode: bool = False  # FMI 3: hasEventMode
    fmi_versions: tuple[str, ...] = ("2.0", "3.0")

    def for_version(self, fmi_version: str) -> tuple[Var, ...]:
        return tuple(v for v in self.variables if fmi_version in v.fmi)

    def max_of(self, structural: str) -> int:
        """The largest value of a structural parameter: the capacity of its arrays."""
        return max(v.size for v in self.variables if v.size_param == structural)


def by_name_start(spec: ModelSpec, name: str):
    return next(v.start for v in spec.variables if v.name == name)


_EARLY_RETURN_VARS = (
    Var("t_event", "parameter", 0.25, "s", "period of the early returns"),
    Var("y", "output", 0.0, "s", "time reached"),
    Var("events", "output", 0.0, "1", "multiples of t_event passed: floor(t / t_event)"),
)

MODELS: dict[str, ModelSpec] = {
    m.name: m
    for m in (
        ModelSpec(
            "Dahlquist",
            "Dahlquist test equation with input: x' = k x + u (RK4 per communication step)",
            (
                Var("k", "parameter", -1.0, "1/s", "rate constant"),
                Var("x0", "parameter", 1.0, "1", "initial value of x"),
                Var("u", "input", 0.0, "1/s", "additive input (held over a step)"),
                Var("x", "output", 0.0, "1", "state x"),
            ),
        ),
        ModelSpec(
            "MassSpring",
            "One mass of a spring-damper chain for force/displacement coupling",
            (
                Var("m", "parameter", 1.0, "kg", "mass"),
                Var("k", "parameter", 1.0, "N/m", "stiffness of the spring to the wall"),
                Var("c", "parameter", 0.0, "N.s/m", "damping of the damper to the wall"),
                Var("k_c", "parameter", 0.0, "N/m", "stiffness of the coupling spring"),
                Var("d_c", "parameter", 0.0, "N.s/m", "damping of the coupling damper"),
                Var("x0", "parameter", 0.0, "m", "initial position"),
                Var("v0", "parameter", 0.0, "m/s", "initial velocity"),
                Var("F", "input", 0.0, "N", "external force on the mass"),
                Var("x_c", "input", 0.0, "m", "position of the coupling point"),
                Var("v_c", "input", 0.0, "m/s", "velocity of the coupling point"),
                Var("x", "output", 0.0, "m", "position of the mass"),
                Var("v", "output", 0.0, "m/s", "velocity of the mass"),
                Var("F_c", "output", 0.0, "N", "force of the coupling spring-damper on the "
                    "coupling point, k_c (x - x_c) + d_c (v - v_c)", depends_on=("x_c", "v_c")),
            ),
            can_interpolate_inputs=True,
        ),
        ModelSpec(
            "Gain",
            "y = k u for 3-vectors (direct feedthrough)",
            (
                Var("k", "parameter", 2.0, "1", "gain"),
                Var("negate", "parameter", 0.0, "1", "y = -k u if true", type="boolean"),
                Var("u", "input", (0.0, 0.0, 0.0), "1", "input vector", size=3),
                Var("y", "output", 0.0, "1", "output vector k u", size=3, depends_on=("u",)),
                Var("n_steps", "output", 0.0, "1", "number of accepted steps", type="integer"),
            ),
        ),
        ModelSpec(
            "FailAt",
            "Outputs y = t; doStep starting at t >= t_fail fails with fmiError",
            (
                Var("t_fail", "parameter", 0.5, "s", "time from which doStep fails"),
                Var("y", "output", 0.0, "s", "time"),
            ),
            can_get_set_state=False,
        ),
        ModelSpec(
            "Rejecting",
            "x' = k x (RK4); doStep with h > h_max returns fmiDiscard",
            (
                Var("k", "parameter", -1.0, "1/s", "rate constant"),
                Var("x0", "parameter", 1.0, "1", "initial value of x"),
                Var("h_max", "parameter", 0.1, "s", "longest accepted communication step"),
                Var("x", "output", 0.0, "1", "state x"),
            ),
        ),
        ModelSpec(
            "Feedthrough",
            "every variable type: each output is its input (FMI 3: Float32/64, Int8..UInt64, "
            "Boolean, String, Binary; FMI 2: Real, Integer, Boolean, String)",
            (
                Var("real_in", "input", 0.0, "1", "real input", type="real"),
                Var("real_out", "output", 0.0, "1", "= real_in", type="real",
                    depends_on=("real_in",)),
                Var("float32_in", "input", 0.0, "1", "float32 input", type="float32", fmi=("3.0",)),
                Var("float32_out", "output", 0.0, "1", "= float32_in", type="float32",
                    depends_on=("float32_in",), fmi=("3.0",)),
                Var("int8_in", "input", 0, "1", "int8 input", type="int8", fmi=("3.0",)),
                Var("int8_out", "output", 0, "1", "= int8_in", type="int8",
                    depends_on=("int8_in",), fmi=("3.0",)),
                Var("uint8_in", "input", 0, "1", "uint8 input", type="uint8", fmi=("3.0",)),
                Var("uint8_out", "output", 0, "1", "= uint8_in", type="uint8",
                    depends_on=("uint8_in",), fmi=("3.0",)),
                Var("int16_in", "input", 0, "1", "int16 input", type="int16", fmi=("3.0",)),
                Var("int16_out", "output", 0, "1", "= int16_in", type="int16",
                    depends_on=("int16_in",), fmi=("3.0",)),
                Var("uint16_in", "input", 0, "1", "uint16 input", type="uint16", fmi=("3.0",)),
                Var("uint16_out", "output", 0, "1", "= uint16_in", type="uint16",
                    depends_on=("uint16_in",), fmi=("3.0",)),
                Var("integer_in", "input", 0, "1", "integer input", type="integer"),
                Var("integer_out", "output", 0, "1", "= integer_in", type="integer",
                    depends_on=("integer_in",)),
                Var("uint32_in", "input", 0, "1", "uint32 input", type="uint32", fmi=("3.0",)),
                Var("uint32_out", "output", 0, "1", "= uint32_in", type="uint32",
                    depends_on=("uint32_in",), fmi=("3.0",)),
                Var("int64_in", "input", 0, "1", "int64 input", type="int64", fmi=("3.0",)),
                Var("int64_out", "output", 0, "1", "= int64_in", type="int64",
                    depends_on=("int64_in",), fmi=("3.0",)),
                Var("uint64_in", "input", 0, "1", "uint64 input", type="uint64", fmi=("3.0",)),
                Var("uint64_out", "output", 0, "1", "= uint64_in", type="uint64",
                    depends_on=("uint64_in",), fmi=("3.0",)),
                Var("boolean_in", "input", 0.0, "1", "boolean input", type="boolean"),
                Var("boolean_out", "output", 0.0, "1", "= boolean_in", type="boolean",
                    depends_on=("boolean_in",)),
                Var("string_in", "input", '', "1", "string input", type="string"),
                Var("string_out", "output", '', "1", "= string_in", type="string",
                    depends_on=("string_in",)),
                Var("binary_in", "input", b'', "1", "binary input", type="binary", fmi=("3.0",)),
                Var("binary_out", "output", b'', "1", "= binary_in", type="binary",
                    depends_on=("binary_in",), fmi=("3.0",)),
            ),
        ),
        ModelSpec(
            "Terminator",
            "y = t; asks to end the simulation once t reaches t_end (FMI 3 terminateSimulation "
            "from fmi3DoStep; FMI 2 fmi2Discard with fmi2Terminated true)",
            (
                Var("t_end", "parameter", 0.5, "s", "time at which the FMU asks to stop"),
                Var("y", "output", 0.0, "s", "time"),
            ),
        ),
        ModelSpec(
            "Structural",
            "y = k u and total = sum(u) for arrays u, y of n elements (n a structural parameter, "
            "set in Configuration Mode, 1..8)",
            (
                Var("n", "structural", 2, "1", "number of elements of u and y", type="uint64"),
                Var("k", "parameter", 2.0, "1", "gain"),
                Var("u", "input", 0.0, "1", "input array", size=8, size_param="n"),
                Var("y", "output", 0.0, "1", "k u", size=8, size_param="n", depends_on=("u",)),
                Var("total", "output", 0.0, "1", "sum of u", depends_on=("u",)),
            ),
            fmi_versions=("3.0",),
        ),
        ModelSpec(
            "EarlyReturn",
            "y = t, events = floor(t / t_event); when the importer allows early return, "
            "fmi3DoStep returns early at the first multiple of t_event inside the step",
            _EARLY_RETURN_VARS,
            early_return=True,
            fmi_versions=("3.0",),
        ),
        ModelSpec(
            "EarlyReturnEvents",
            "EarlyReturn with Event Mode (hasEventMode): with eventModeUsed, the multiples of "
            "t_event a step ends on are events, counted in Event Mode",
            _EARLY_RETURN_VARS,
            early_return=True,
            event_mode=True,
            source_dir=HERE / "EarlyReturn",
            fmi_versions=("3.0",),
        ),
    )
}

_TYPES2 = {"real": "Real", "integer": "Integer", "boolean": "Boolean", "string": "String"}
_TYPES3 = {"real": "Float64", "float32": "Float32", "int8": "Int8", "uint8": "UInt8",
           "int16": "Int16", "uint16": "UInt16", "integer": "Int32", "uint32": "UInt32",
           "int64": "Int64", "uint64": "UInt64", "boolean": "Boolean", "string": "String",
           "binary": "Binary"}
# VR_TYPE character of each type (read by fmi2_cs.c / fmi3_cs.c)
_TYPECH = {"real": "r", "float32": "f", "int8": "a", "uint8": "A", "int16": "h",
           "uint16": "H", "integer": "i", "uint32": "I", "int64": "l", "uint64": "L",
           "boolean": "b", "string": "s", "binary": "x"}
# where the values live in ModelState (model.h): v[] holds every type a double holds exactly
_STORAGE = {"int64": "i64", "uint64": "u64", "string": "str", "binary": "bin"}
_CAUSCH = {"parameter": "p", "structural": "S", "input": "i", "output": "o",
           "local": "l"}


def _storage(v: Var) -> str:
    return _STORAGE.get(v.type, "v")


def _starts(v: Var) -> list:
    s = v.start if isinstance(v.start, tuple) else (v.start,) * v.size
    assert len(s) == v.size, v
    if v.type in ("string", "binary"):
        return list(s)
    if _storage(v) != "v":
        return [int(x) for x in s]
    return [float(x) for x in s]


def _fmt(x, typ: str, fmi3: bool) -> str:
    if typ == "boolean":
        return "true" if x else "false"
    if typ == "real" or typ == "float32":
        return repr(float(x))
    if typ == "binary":
        return bytes(x).hex()
    if typ == "string":
        return str(x)
    return str(int(x))


def _c_string(b: bytes) -> str:
    return '"' + "".join(f"\\x{c:02x}" for c in b) + '"'


def _units(spec: ModelSpec) -> str:
    units = sorted({v.unit for v in spec.variables if v.unit != "1" and v.type == "real"})
    if not units:
        return ""
    body = "".join(f"    <Unit name={quoteattr(u)}/>\n" for u in units)
    return f"  <UnitDefinitions>\n{body}  </UnitDefinitions>\n"


def source_files(spec: ModelSpec) -> list[Path]:
    """Every file the FMU is compiled from (for the rebuild stamp)."""
    model_dir = spec.source_dir or HERE / spec.name
    return [COMMON / "model.h", COMMON / "model_log.c", COMMON / "fmi2_cs.c",
            COMMON / "fmi3_cs.c", model_dir / "model.c", Path(__file__).resolve(),
            *spec.extra_sources]


def guid(spec: ModelSpec, fmi_version: str) -> str:
    h = hashlib.sha256(fmi_version.encode())
    for f in source_files(spec):
        h.update(f.read_bytes())
    if spec.source_dir is not None:  # native FMUs: start values differ between builds
        h.update(repr(spec.variables).encode())
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, h.hexdigest())) + "}"


def _layout(spec: ModelSpec, fmi_version: str):
    """Value references: (vr, var, element or None, storage offset) rows, the offset of each
    variable in its storage and the number of values of each storage."""
    fmi3 = fmi_version.startswith("3")
    rows = []
    counts = {"v": 0, "i64": 0, "u64": 0, "str": 0, "bin": 0}
    vr = 1 if fmi3 else 0  # FMI 3: vr 0 is the independent variable `time`
    offsets = {}
    for v in spec.for_version(fmi_version):
        st = _storage(v)
        offset = counts[st]
        offsets[v.name] = offset
        if fmi3 or v.size == 1:
            rows.append((vr, v, None, offset))
            vr += 1
        else:
            assert v.size_param is None, v
            for i in range(v.size):
                rows.append((vr, v, i, offset + i))
                vr += 1
        counts[st] += v.size
    return rows, offsets, counts


def vars_h(spec: ModelSpec, fmi_version: str) -> str:
    fmi3 = fmi_version.startswith("3")
    rows, offsets, counts = _layout(spec, fmi_version)
    by_name = {v.name: v for v in spec.for_version(fmi_version)}
    table = ([(0, "t", 0, 1, "t", -1)] if fmi3 else []) + [
        (vr, _TYPECH[v.type], off, v.size if (fmi3 and el is None) else 1, _CAUSCH[v.causality],
         offsets[v.size_param] if v.size_param else -1)
        for vr, v, el, off in rows
    ]
    for v in by_name.values():
        if v.size_param:
            assert by_name[v.size_param].type == "uint64", v
            assert by_name[v.size_param].causality == "structural", v
    starts = {k: [] for k in counts}
    for v in spec.for_version(fmi_version):
        starts[_storage(v)] += _starts(v)

    def arr(ctype: str, name: str, n: str, values, fmt) -> str:
        body = ", ".join(fmt(x) for x in values) if values else "0"
        return f"static const {ctype} {name}[{n}] = {{{body}}};"

    lines = [
        "/* generated by fmus/testfmus/specs.py: do not edit */",
        "#ifndef VARS_H", "#define VARS_H",
        f'#define MODEL_NAME "{spec.name}"',
        f'#define MODEL_GUID "{guid(spec, fmi_version)}"',
        f"#define FMI_MAJOR {3 if fmi3 else 2}",
        f"#define N_VALUES {max(1, counts['v'])}",
        f"#define N_I64 {max(1, counts['i64'])}",
        f"#define N_U64 {max(1, counts['u64'])}",
        f"#define N_STR {max(1, counts['str'])}",
        f"#define N_BIN {max(1, counts['bin'])}",
        f"#define N_VARS {len(table)}",
    ]
    lines += [f"#define IDX_{name} {off}" for name, off in offsets.items()]
    lines.append(arr("int", "VR_OFFSET", "N_VARS", [t[2] for t in table], str))
    lines.append(arr("int", "VR_SIZE", "N_VARS", [t[3] for t in table], str))
    lines.append(arr("char", "VR_TYPE", "N_VARS", [t[1] for t in table], lambda c: f"'{c}'"))
    lines.append(arr("char", "VR_CAUS", "N_VARS", [t[4] for t in table], lambda c: f"'{c}'"))
    lines.append(arr("int", "VR_SIZE_REF", "N_VARS", [t[5] for t in table], str))
    # VR_RUN[vr]: how many value references from vr on (vr, vr + 1, ...) are of one type and
    # causality, of one value each, stored one after the other: a set or get of such a
    # run checks its first reference only and copies the values as one block (fmi2_cs.c)
    run = [1] * len(table)
    for i in range(len(table) - 2, -1, -1):
        a, b = table[i], table[i + 1]
        if (a[1] == b[1] and a[4] == b[4] and a[3] == b[3] == 1 and b[2] == a[2] + 1
                and b[0] == a[0] + 1 and a[1] != "t"):
            run[i] = run[i + 1] + 1
    lines.append(arr("int", "VR_RUN", "N_VARS", run, str))
    lines.append(arr("double", "START_VALUES", "N_VALUES", starts["v"], repr))
    lines.append(arr("int64_t", "START_I64", "N_I64", starts["i64"], lambda x: f"INT64_C({x})"
                     if x != -(1 << 63) else "INT64_MIN"))
    lines.append(arr("uint64_t", "START_U64", "N_U64", starts["u64"], lambda x: f"UINT64_C({x})"))
    lines.append(arr("char *const", "START_STR", "N_STR", starts["str"] or [""],
                     lambda x: _c_string(str(x).encode())))
    bins = starts["bin"] or [b""]
    lines.append(arr("char *const", "START_BIN", "N_BIN", bins, lambda x: _c_string(bytes(x))))
    lines.append(arr("size_t", "START_BIN_LEN", "N_BIN", [len(bytes(x)) for x in bins], str))
    lines += ["#endif", ""]
    return "\n".join(lines)


def model_description(spec: ModelSpec, fmi_version: str) -> str:
    fmi3 = fmi_version.startswith("3")
    rows, _, _ = _layout(spec, fmi_version)
    g = guid(spec, fmi_version)
    desc = quoteattr(spec.description)
    state = "true" if spec.can_get_set_state else "false"
    out = ['<?xml version="1.0" encoding="UTF-8"?>']
    if fmi3:
        out.append(
            f'<fmiModelDescription fmiVersion="3.0" modelName="{spec.name}" '
            f'instantiationToken="{g}" description={desc} '
            'generationTool="onorbit-cosim fmus/testfmus/specs.py" '
            'variableNamingConvention="structured">')
        out.append(
            f'  <CoSimulation modelIdentifier="{spec.name}" '
            'canHandleVariableCommunicationStepSize="true" '
            f'canGetAndSetFMUState="{state}" canSerializeFMUState="{state}" '
            'providesIntermediateUpdate="false" '
            f'hasEventMode="{"true" if spec.event_mode else "false"}"'
            + (' mightReturnEarlyFromDoStep="true"' if spec.early_return else "")
            + "/>")
    else:
        interp = "true" if spec.can_interpolate_inputs else "false"
        out.append(
            f'<fmiModelDescription fmiVersion="2.0" modelName="{spec.name}" guid="{g}" '
            f'description={desc} generationTool="onorbit-cosim fmus/testfmus/specs.py" '
            'variableNamingConvention="structured" numberOfEventIndicators="0">')
        out.append(
            f'  <CoSimulation modelIdentifier="{spec.name}" '
            'canHandleVariableCommunicationStepSize="true" '
            f'canGetAndSetFMUstate="{state}" canSerializeFMUstate="{state}" '
            f'canInterpolateInputs="{interp}" maxOutputDerivativeOrder="0">')
        out.append('    <SourceFiles>')
        for f in ("fmi2_cs.c", "model_log.c", "model.c"):
            out.append(f'      <File name="{f}"/>')
        out.append('    </SourceFiles>')
        out.append('  </CoSimulation>')
    out.append(_units(spec).rstrip("\n")) if _units(spec) else None
    out.append(f'  <DefaultExperiment startTime="0" stopTime="{spec.stop_time!r}" '
               f'stepSize="{spec.step_size!r}"/>')
    out.append("  <ModelVariables>")
    if fmi3:
        out.append('    <Float64 name="time" valueReference="0" causality="independent" '
                   'variability="continuous" description="simulation time"/>')
    index = {}  # FMI 2: 1-based index of each scalar; FMI 3: vr of each variable
    vr_of = {v.name: vr for vr, v, el, _ in rows if el is None}
    for i, (vr, v, el, _off) in enumerate(rows):
        name = v.name if el is None else f"{v.name}[{el + 1}]"
        index[(v.name, el)] = vr if fmi3 else i + 1
        continuous = v.type in ("real", "float32")
        var = "continuous" if continuous else "discrete"
        if v.causality == "parameter":
            caus = 'causality="parameter" variability="fixed"'
        elif v.causality == "structural":
            caus = 'causality="structuralParameter" variability="fixed"'
        elif v.causality == "input":
            caus = f'causality="input" variability="{var}"'
        elif v.causality == "local":
            caus = f'causality="local" variability="{var}" initial="calculated"'
        else:
            caus = f'causality="output" variability="{var}" initial="calculated"'
        unit = f' unit="{v.unit}"' if (v.unit != "1" and v.type == "real") else ""
        starts = _starts(v)
        has_start = v.causality not in ("output", "local")
        if fmi3:
            typ = _TYPES3[v.type]
            vals = starts if el is None else [starts[el]]
            if v.size_param:
                vals = vals[:int(by_name_start(spec, v.size_param))]
            start, children = "", []
            if has_start and v.type in ("string", "binary"):
                children = [f"      <Start value={quoteattr(_fmt(x, v.type, True))}/>"
                            for x in vals]
            elif has_start:
                start = ' start="' + " ".join(_fmt(x, v.type, True) for x in vals) + '"'
            extra = ""
            if v.causality == "structural":
                extra = f' min="1" max="{spec.max_of(v.name)}"'
            head = (f'    <{typ} name="{name}" valueReference="{vr}" {caus}{unit}{start}{extra} '
                    f'description={quoteattr(v.description)}')
            if v.size_param:
                children.append(f'      <Dimension valueReference="{vr_of[v.size_param]}"/>')
            elif v.size > 1:
                children.append(f'      <Dimension start="{v.size}"/>')
            if children:
                out.append(head + ">")
                out += children
                out.append(f"    </{typ}>")
            else:
                out.append(head + "/>")
        else:
            typ = _TYPES2[v.type]
            start = (f' start={quoteattr(_fmt(starts[el or 0], v.type, False))}'
                     if has_start else "")
            out.append(f'    <ScalarVariable name="{name}" valueReference="{vr}" {caus} '
                       f'description={quoteattr(v.description)}>')
            out.append(f"      <{typ}{unit}{start}/>")
            out.append("    </ScalarVariable>")
    out.append("  </ModelVariables>")
    out.append("  <ModelStructure>")
    outputs = [(v, el) for _vr, v, el, _ in rows if v.causality == "output"]
    by_name = {v.name: v for v in spec.for_version(fmi_version)}

    def deps(v: Var) -> str:
        ids = []
        for d in v.depends_on:
            dv = by_name[d]
            els = [None] if (fmi3 or dv.size == 1) else list(range(dv.size))
            ids += [str(index[(d, e)]) for e in els]
        kind = " ".join("dependent" for _ in ids)
        return f'dependencies="{" ".join(ids)}"' + (f' dependenciesKind="{kind}"' if ids else "")

    if fmi3:
        for v, el in outputs:
            out.append(f'    <Output valueReference="{index[(v.name, el)]}" {deps(v)}/>')
        for v, el in outputs:
            out.append(f'    <InitialUnknown valueReference="{index[(v.name, el)]}"/>')
    else:
        out.append("    <Outputs>")
        for v, el in outputs:
            out.append(f'      <Unknown index="{index[(v.name, el)]}" {deps(v)}/>')
        out.append("    </Outputs>")
        out.append("    <InitialUnknowns>")
        for v, el in outputs:
            out.append(f'      <Unknown index="{index[(v.name, el)]}"/>')
        out.append("    </InitialUnknowns>")
    out.append("  </ModelStructure>")
    out.append("</fmiModelDescription>")
    return "\n".join(x for x in out if x is not None) + "\n"


def build_description(spec: ModelSpec) -> str:
    files = "".join(f'      <SourceFile name="{f}"/>\n'
                    for f in ("fmi3_cs.c", "model_log.c", "model.c"))
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<fmiBuildDescription fmiVersion="3.0">\n'
        f'  <BuildConfiguration modelIdentifier="{spec.name}">\n'
        '    <SourceFileSet language="C99">\n'
        f"{files}"
        "    </SourceFileSet>\n"
        "  </BuildConfiguration>\n"
        "</fmiBuildDescription>\n"
    )


def write_source_fmu(spec: ModelSpec, fmi_version: str, root: Path) -> None:
    """Write modelDescription.xml and sources/ of a source FMU into ``root``."""
    src = root / "sources"
    src.mkdir(parents=True, exist_ok=True)
    (root / "modelDescription.xml").write_text(model_description(spec, fmi_version))
    (src / "vars.h").write_text(vars_h(spec, fmi_version))
    wrapper = "fmi3_cs.c" if fmi_version.startswith("3") else "fmi2_cs.c"
    for f in (COMMON / "model.h", COMMON / "model_log.c", COMMON / wrapper,
              (spec.source_dir or HERE / spec.name) / "model.c", *spec.extra_sources):
        shutil.copy(f, src / f.name)
    if fmi_version.startswith("3"):
        (src / "buildDescription.xml").write_text(build_description(spec))


def _cmake_options(spec: ModelSpec) -> dict[str, str]:
    opts = {}
    if spec.c_flags:
        opts["CMAKE_C_FLAGS_RELEASE:STRING"] = spec.c_flags
    if sys.platform.startswith("linux"):
        # libm on the link line (after the objects): fmpy's CMakeLists links none, so a
        # model calling sqrt/acos loaded only where the host had libm already (Python, a
        # C++ host) and failed in a plain C host with "undefined symbol: acos"
        opts["CMAKE_C_STANDARD_LIBRARIES:STRING"] = "-lm"
    return opts


def build_c_fmu(name: str | ModelSpec, fmi_version: str, out_file: Path) -> Path:
    """Generate the source FMU of ``name`` (or of a ModelSpec), compile it with fmpy.build
    and zip it."""
    from fmpy.build import build_platform_binary

    spec = name if isinstance(name, ModelSpec) else MODELS[name]
    name = spec.name
    out_file = Path(out_file)
    out_file.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"fmu-{name}-") as tmp:
        root = Path(tmp) / "fmu"
        write_source_fmu(spec, fmi_version, root)
        build_dir = Path(tmp) / "build"
        build_dir.mkdir()
        try:
            log = Path(tmp) / "build.log"
            with _captured_output(log):
                build_platform_binary(root, build_dir, cmake_options=_cmake_options(spec))
        except (subprocess.CalledProcessError, OSError) as e:
            raise RuntimeError(f"compiling {name} (FMI {fmi_version}) with fmpy.build "
                               f"failed: {e}\n{log.read_text()[-4000:]}") from None
        partial = out_file.with_suffix(".fmu.part")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            for f in sorted(root.rglob("*")):
                if f.is_file():
                    zf.write(f, f.relative_to(root).as_posix())
        partial.replace(out_file)
    return out_file


@contextlib.contextmanager
def _captured_output(log: Path):
    """Send this process's (and CMake's) stdout/stderr to the file ``log``."""
    log.touch()
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    fd = os.open(log, os.O_WRONLY)
    try:
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for d in (fd, *saved):
            os.close(d)
