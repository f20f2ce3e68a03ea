"""Figures of a results folder (`onorbit-cosim run ... --plot`, `onorbit-cosim plot`).

A scenario's ``plots:`` list says which signals go together (``title``, ``ylabel``,
``file``); without it, one figure per slave (several when a slave has more than
``PANELS_PER_FIGURE`` ports). Files go to ``<results>/figures``.

- **One unit per axis.** A signal is split into its unit groups
  (:func:`onorbit_cosim.result_meta.unit_groups`): a 7-element pose ``m, 1`` gives a
  position panel [m] and a quaternion panel [1]; signals of one plot that share a unit share
  a panel (desired and measured hand pose overlay), one line style per signal.
- **Legend entries named after the elements** (:func:`~onorbit_cosim.result_meta.
  element_names`): ``x, y, z, qx, qy, qz, qw``; the model's joint names for joint vectors;
  ``<link>.x`` for per-link vectors. Every element is drawn; a legend longer than
  ``MAX_LEGEND`` entries lists the first ones and says how many lines it leaves out.
- **``ylabel``** is the axis label of a one-panel figure; with several panels, ``a / b``
  labels them in order, otherwise the label's text is kept and each panel gets its unit.
- **Titles** are the plot's ``title``, else ``<scenario>: <signals>``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from onorbit_cosim.result_meta import element_names, unit_groups

PANELS_PER_FIGURE = 8
MAX_LEGEND = 20
_STYLES = ("-", "--", ":", "-.")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _group_kind(unit: str, names: list[str]) -> str:
    if names and names[0] == "qx":
        return "quaternion"
    if names[:3] == ["x", "y", "z"] and unit == "m":
        return "position"
    return ""


def panels_for(result, names: list[str], scenario=None) -> list[dict]:
    """The panels of one figure: ``[{'unit', 'lines': [(signal, slice, elements)],
    'kind'}]``, one per distinct unit, in the order the signals list them."""
    panels: dict[str, dict] = {}
    for name in names:
        elems = element_names(result, name, scenario)
        for unit, sl in unit_groups(result, name):
            p = panels.setdefault(unit, {"unit": unit, "lines": [], "kind": ""})
            sub = elems[sl]
            p["lines"].append((name, sl, sub))
            p["kind"] = p["kind"] or _group_kind(unit, sub)
    return list(panels.values())


def _label(ylabel: str | None, i: int, n: int, panel: dict, names: list[str]) -> str:
    unit = panel["unit"]
    ustr = f" [{unit}]" if unit else ""
    if ylabel:
        parts = [s.strip() for s in ylabel.split(" / ")]
        if len(parts) == n:
            return parts[i]
        if n == 1:
            return ylabel
        return re.sub(r"\s*\[[^\]]*\]\s*$", "", ylabel) + ustr
    if panel["kind"]:
        return panel["kind"] + ustr
    sigs = sorted({s for s, _, _ in panel["lines"]}, key=names.index)
    return ", ".join(s.split(".", 1)[1] for s in sigs) + ustr


def figure(result, names: list[str], title: str = "", ylabel: str | None = None,
           scenario=None):
    """A matplotlib figure of the signals ``names`` (module docstring). Returns
    ``(fig, panels)``."""
    plt = _pyplot()
    panels = panels_for(result, names, scenario)
    n = len(panels)
    fig, axes = plt.subplots(n, 1, figsize=(8.0, 2.5 * n + 0.9), squeeze=False, sharex=True)
    axes = axes[:, 0]
    multi = len(names) > 1
    for i, (ax, panel) in enumerate(zip(axes, panels, strict=True)):
        handles = 0
        total = sum(sl.stop - sl.start for _, sl, _ in panel["lines"])
        for name, sl, elems in panel["lines"]:
            t, v = result.signal(name)
            v = np.asarray(v, dtype=float).reshape(len(t), -1)[:, sl]
            style = _STYLES[names.index(name) % len(_STYLES)]
            for j, el in enumerate(elems):
                label = None
                if handles < MAX_LEGEND:
                    label = f"{el} ({name})" if multi else el
                    handles += 1
                ax.plot(t, v[:, j], style, lw=1.0, color=f"C{j % 10}", label=label)
        ax.set_ylabel(_label(ylabel, i, n, panel, names), fontsize=9)
        ax.grid(alpha=0.3)
        if total > 1 or multi:
            leg = ax.legend(fontsize=7, ncol=min(4, max(1, handles // 6 + 1)), loc="best")
            if total > handles:
                leg.set_title(f"legend: first {handles} of {total} lines (all drawn)",
                              prop={"size": 7})
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title or ", ".join(names), fontsize=10)
    fig.tight_layout()
    return fig, panels


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def plot_result(result, scenario=None, messages: list[str] | None = None) -> list[Path]:
    """Write the figures of a result; returns their paths. ``messages`` (a list) receives
    one line per plot entry or signal that could not be drawn."""
    plt = _pyplot()
    out = Path(result.folder) / "figures"
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    notes = messages if messages is not None else []
    scen_name = scenario.name if scenario is not None else Path(result.folder).name
    specs = list(scenario.spec.plots) if scenario is not None else []
    recorded = set(result.signals)

    def save(fig, f: Path):
        fig.savefig(f, dpi=110)
        plt.close(fig)
        files.append(f)

    if specs:
        for i, p in enumerate(specs):
            names = [s for s in p.signals if s in recorded]
            missing = [s for s in p.signals if s not in recorded]
            f = out / (p.file or f"plot_{i + 1}.png")
            if missing:
                notes.append(f"{f.name}: not recorded, left out: {', '.join(missing)}")
            if not names:
                continue
            fig, _ = figure(result, names, p.title or f"{scen_name}: {', '.join(names)}",
                            p.ylabel, scenario)
            save(fig, f)
        return files
    groups: dict[str, list[str]] = {}
    for s in result.signals:
        groups.setdefault(s.split(".", 1)[0], []).append(s)
    for slave, names in groups.items():
        chunks = [names[k:k + PANELS_PER_FIGURE]
                  for k in range(0, len(names), PANELS_PER_FIGURE)]
        for c, chunk in enumerate(chunks):
            fig = _grid(result, chunk, scenario,
                        f"{scen_name}: {slave}" + (f" ({c + 1}/{len(chunks)})"
                                                   if len(chunks) > 1 else ""))
            save(fig, out / (f"{_safe(slave)}.png" if c == 0 else f"{_safe(slave)}_{c + 1}.png"))
    return files


def _grid(result, names: list[str], scenario, title: str):
    """One figure, one row per port of a slave, each port split into its unit panels."""
    plt = _pyplot()
    rows = [(name, panel) for name in names for panel in panels_for(result, [name], scenario)]
    fig, axes = plt.subplots(len(rows), 1, figsize=(8.0, 1.9 * len(rows) + 0.9),
                             squeeze=False, sharex=True)
    for ax, (name, panel) in zip(axes[:, 0], rows, strict=True):
        (_, sl, elems), = panel["lines"]
        t, v = result.signal(name)
        v = np.asarray(v, dtype=float).reshape(len(t), -1)[:, sl]
        for j, el in enumerate(elems):
            ax.plot(t, v[:, j], lw=1.0, color=f"C{j % 10}",
                    label=el if j < MAX_LEGEND else None)
        unit = f" [{panel['unit']}]" if panel["unit"] else ""
        ax.set_ylabel(f"{name}{unit}", fontsize=7)
        ax.grid(alpha=0.3)
        if len(elems) > 1:
            leg = ax.legend(fontsize=6, ncol=min(7, len(elems)), loc="best")
            if len(elems) > MAX_LEGEND:
                leg.set_title(f"legend: first {MAX_LEGEND} of {len(elems)} lines (all drawn)",
                              prop={"size": 6})
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig
