"""A picture of a scenario's wiring (``onorbit-cosim describe SCENARIO --graph out.svg``).

One box per slave (name, type or FMU, communication step and rate, and the frame rate of
a slave with a ``frame_rate`` parameter), one arrow per pair of
connected slaves labelled with the ports it carries (``src_port -> dst_port``, element
ranges kept). Drawn by Graphviz's ``dot`` (the Debian package ``graphviz``) through the
``graphviz`` Python package; ``.dot``/``.gv`` writes the source only.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

_CONN = re.compile(r"^\s*([\w-]+)\.(\w+(?:\[[^\]]*\])?)\s*->\s*([\w-]+)\.(\w+(?:\[[^\]]*\])?)\s*$")
FORMATS = ("svg", "png", "pdf")


class GraphError(Exception):
    """The picture cannot be made (unknown format, Graphviz missing)."""


def _rate(step: float) -> str:
    hz = 1.0 / step
    if hz >= 1000.0:
        return f"{hz / 1000.0:g} kHz"
    return f"{hz:.3g} Hz"


def _step(step: float) -> str:
    return f"{step * 1000.0:g} ms" if step < 1.0 else f"{step:g} s"


def wiring_graph(scenario):
    """The scenario's wiring as a ``graphviz.Digraph``."""
    import graphviz

    spec = scenario.spec
    g = graphviz.Digraph(scenario.name, graph_attr={
        "rankdir": "LR", "fontname": "Helvetica", "fontsize": "11",
        "label": f"{scenario.name}: {spec.master.algorithm}, base step "
                 f"{_step(spec.master.step)}", "labelloc": "t"},
        node_attr={"shape": "box", "style": "rounded,filled", "fillcolor": "#eef3fb",
                   "fontname": "Helvetica", "fontsize": "10"},
        edge_attr={"fontname": "Helvetica", "fontsize": "8", "color": "#555555"})
    for name, s in spec.slaves.items():
        step = s.step if s.step is not None else spec.master.step
        kind = (s.type or "").rsplit(":", 1)[-1] or f"FMU {s.fmu}"
        label = f"{name}\n{kind}\nstep {_step(step)} ({_rate(step)})"
        fr = (s.parameters or {}).get("frame_rate")
        if isinstance(fr, (int, float)) and fr > 0:
            label += f"\nframes {fr:g} Hz"
        g.node(name, label, fillcolor="#fdf1e0" if s.fmu else "#eef3fb")
    pairs: dict[tuple[str, str], list[str]] = {}
    for c in spec.connections:
        m = _CONN.match(c)
        if m is None:
            continue
        pairs.setdefault((m.group(1), m.group(3)), []).append(f"{m.group(2)} -> {m.group(4)}")
    for (a, b), ports in pairs.items():
        g.edge(a, b, label="\n".join(ports))
    return g


def write_graph(scenario, out) -> Path:
    """Write the picture (format from the suffix: svg, png, pdf; dot/gv: the source)."""
    out = Path(out)
    fmt = out.suffix.lstrip(".").lower()
    g = wiring_graph(scenario)
    out.parent.mkdir(parents=True, exist_ok=True)
    if fmt in ("dot", "gv"):
        out.write_text(g.source)
        return out
    if fmt not in FORMATS:
        raise GraphError(f"{out}: unknown picture format {fmt!r}; expected one of "
                         f"{list(FORMATS) + ['dot']}")
    if shutil.which("dot") is None:
        raise GraphError("drawing the wiring needs Graphviz's 'dot' program (Debian: "
                         "apt-get install graphviz); a .dot file can be written without it")
    out.write_bytes(g.pipe(format=fmt))
    return out
