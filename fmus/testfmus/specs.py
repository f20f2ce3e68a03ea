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
============  ==============================================================================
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
    causality: str  # parameter | input | output
    start: float | tuple[float, ...] = 0.0
    unit: str = "1"
    description: str = ""
    type: str = "real"  # real | integer | boolean
    size: int = 1
    depends_on: tuple[str, ...] = ()  # outputs: inputs with direct feedthrough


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
    )
}

_TYPES2 = {"real": "Real", "integer": "Integer", "boolean": "Boolean"}
_TYPES3 = {"real": "Float64", "integer": "Int32", "boolean": "Boolean"}
_TYPECH = {"real": "r", "integer": "i", "boolean": "b"}


def _starts(v: Var) -> list[float]:
    s = v.start if isinstance(v.start, tuple) else (v.start,) * v.size
    assert len(s) == v.size, v
    return [float(x) for x in s]


def _fmt(x: float, typ: str, fmi3: bool) -> str:
    if typ == "boolean":
        return "true" if x else "false"
    if typ == "integer":
        return str(int(x))
    return repr(float(x))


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
    """Value references: (vr, var, element or None, value offset) rows and the C tables."""
    fmi3 = fmi_version.startswith("3")
    rows = []
    offset = 0
    vr = 1 if fmi3 else 0  # FMI 3: vr 0 is the independent variable `time`
    offsets = {}
    for v in spec.variables:
        offsets[v.name] = offset
        if fmi3 or v.size == 1:
            rows.append((vr, v, None, offset))
            vr += 1
        else:
            for i in range(v.size):
                rows.append((vr, v, i, offset + i))
                vr += 1
        offset += v.size
    return rows, offsets, offset


def vars_h(spec: ModelSpec, fmi_version: str) -> str:
    fmi3 = fmi_version.startswith("3")
    rows, offsets, n_values = _layout(spec, fmi_version)
    table = ([(0, "t", 0, 1)] if fmi3 else []) + [
        (vr, _TYPECH[v.type], off, v.size if (fmi3 and el is None) else 1)
        for vr, v, el, off in rows
    ]
    starts = [x for v in spec.variables for x in _starts(v)]
    lines = [
        "/* generated by fmus/testfmus/specs.py: do not edit */",
        "#ifndef VARS_H", "#define VARS_H",
        f'#define MODEL_NAME "{spec.name}"',
        f'#define MODEL_GUID "{guid(spec, fmi_version)}"',
        f"#define N_VALUES {n_values}",
        f"#define N_VARS {len(table)}",
    ]
    lines += [f"#define IDX_{name} {off}" for name, off in offsets.items()]
    lines.append("static const int VR_OFFSET[N_VARS] = {"
                 + ", ".join(str(t[2]) for t in table) + "};")
    lines.append("static const int VR_SIZE[N_VARS] = {"
                 + ", ".join(str(t[3]) for t in table) + "};")
    lines.append("static const char VR_TYPE[N_VARS] = {"
                 + ", ".join(f"'{t[1]}'" for t in table) + "};")
    lines.append("static const double START_VALUES[N_VALUES] = {"
                 + ", ".join(repr(x) for x in starts) + "};")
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
            'providesIntermediateUpdate="false" hasEventMode="false"/>')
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
    for i, (vr, v, el, _off) in enumerate(rows):
        name = v.name if el is None else f"{v.name}[{el + 1}]"
        index[(v.name, el)] = vr if fmi3 else i + 1
        if v.causality == "parameter":
            caus = 'causality="parameter" variability="fixed"'
        elif v.causality == "input":
            var = "continuous" if v.type == "real" else "discrete"
            caus = f'causality="input" variability="{var}"'
        else:
            var = "continuous" if v.type == "real" else "discrete"
            caus = f'causality="output" variability="{var}" initial="calculated"'
        unit = f' unit="{v.unit}"' if (v.unit != "1" and v.type == "real") else ""
        starts = _starts(v)
        has_start = v.causality != "output"
        if fmi3:
            typ = _TYPES3[v.type]
            start = ""
            if has_start:
                vals = starts if el is None else [starts[el]]
                start = ' start="' + " ".join(_fmt(x, v.type, True) for x in vals) + '"'
            head = (f'    <{typ} name="{name}" valueReference="{vr}" {caus}{unit}{start} '
                    f'description={quoteattr(v.description)}')
            if v.size > 1:
                out.append(head + ">")
                out.append(f'      <Dimension start="{v.size}"/>')
                out.append(f"    </{typ}>")
            else:
                out.append(head + "/>")
        else:
            typ = _TYPES2[v.type]
            start = f' start="{_fmt(starts[el or 0], v.type, False)}"' if has_start else ""
            out.append(f'    <ScalarVariable name="{name}" valueReference="{vr}" {caus} '
                       f'description={quoteattr(v.description)}>')
            out.append(f"      <{typ}{unit}{start}/>")
            out.append("    </ScalarVariable>")
    out.append("  </ModelVariables>")
    out.append("  <ModelStructure>")
    outputs = [(v, el) for _vr, v, el, _ in rows if v.causality == "output"]
    by_name = {v.name: v for v in spec.variables}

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
                build_platform_binary(root, build_dir)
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
