"""Figures of a results folder (`onorbit-cosim run ... --plot`, `onorbit-cosim plot`).

A scenario's ``plots:`` list says which signals go together; without it, one figure per
slave with a panel per recorded port. Files go to ``<results>/figures``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np


def _axes_grid(n: int):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    cols = 1 if n == 1 else 2
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(6.5 * cols, 2.6 * rows + 0.6), squeeze=False,
                             sharex=True)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return plt, fig, axes.ravel()[:n]


def _panels(name: str, size: int, unit: str) -> list[tuple[str, slice, list, str]]:
    """How a port is drawn: (title suffix, columns, legend entries, axis unit) per panel.

    One unit per axis: a pose (7 numbers, unit "m, 1") becomes a position panel (x, y, z in
    m) and an attitude panel (qx, qy, qz, qw); a 6-vector with two units (a twist, a
    wrench: "m/s, rad/s") a linear and an angular panel. Components are named: x, y, z for
    3-vectors, qx ... qw for quaternions, q1 ... qn for joint vectors.
    """
    units = [u.strip() for u in unit.split(",")] if unit else [""]
    port = name.rsplit(".", 1)[-1]
    xyz, quat = ["x", "y", "z"], ["qx", "qy", "qz", "qw"]
    if size == 7 and len(units) == 2:
        return [(" position", slice(0, 3), xyz, units[0]),
                (" attitude", slice(3, 7), quat, units[1])]
    if size == 6 and len(units) == 2:
        return [(" linear", slice(0, 3), xyz, units[0]),
                (" angular", slice(3, 6), xyz, units[1])]
    if size == 1:
        return [("", slice(0, 1), [None], unit)]
    if size == 3:
        names = xyz
    elif size == 4 and "quat" in port:
        names = quat
    elif port in ("q", "qd", "qdd") or port.startswith(("q_", "qd_", "qdd_", "joint_")):
        names = [f"{port.split('_')[0]}{i + 1}" for i in range(size)]
    else:
        names = [f"{port}[{i}]" for i in range(size)]
    return [("", slice(0, size), names, unit)]


def _draw(ax, result, name: str, panel) -> None:
    suffix, cols, labels, unit = panel
    t, v = result.signal(name)
    v = np.atleast_2d(v.T).T if v.ndim == 2 else v[:, None]
    v = v[:, cols]
    for i in range(min(v.shape[1], 12)):
        ax.plot(t, v[:, i], lw=1.0, label=labels[i])
    label = name + suffix
    ax.set_ylabel(f"{label}\n[{unit}]" if unit and unit != "1" else label, fontsize=8)
    ax.grid(alpha=0.3)
    if 1 < v.shape[1] <= 12:
        ax.legend(fontsize=6, ncol=min(v.shape[1], 6), loc="best")


def _expand(result, names: list[str]) -> list[tuple[str, tuple]]:
    out = []
    for name in names:
        size = result.values(name).reshape(len(result.time(name)), -1).shape[1]
        out += [(name, panel) for panel in _panels(name, size, result.unit(name))]
    return out


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def plot_result(result, scenario=None) -> list[Path]:
    out = Path(result.folder) / "figures"
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    specs = list(scenario.spec.plots) if scenario is not None else []
    recorded = set(result.signals)
    if specs:
        for i, p in enumerate(specs):
            names = [s for s in p.signals if s in recorded]
            if not names:
                continue
            panels = _expand(result, names)
            plt, fig, axes = _axes_grid(len(panels))
            for ax, (name, panel) in zip(axes, panels, strict=True):
                _draw(ax, result, name, panel)
            for ax in axes[-2:] if len(axes) % 2 == 0 else axes[-1:]:
                ax.set_xlabel("time [s]")
            fig.suptitle(p.title or ", ".join(names))
            fig.tight_layout()
            f = out / (p.file or f"plot_{i + 1}.png")
            fig.savefig(f, dpi=110)
            plt.close(fig)
            files.append(f)
        return files
    groups: dict[str, list[str]] = {}
    for s in result.signals:
        groups.setdefault(s.split(".", 1)[0], []).append(s)
    for slave, names in groups.items():
        panels = _expand(result, names)[:12]
        plt, fig, axes = _axes_grid(len(panels))
        for ax, (name, panel) in zip(axes, panels, strict=True):
            _draw(ax, result, name, panel)
        for ax in axes[-2:]:
            ax.set_xlabel("time [s]")
        fig.suptitle(slave)
        fig.tight_layout()
        f = out / f"{_safe(slave)}.png"
        fig.savefig(f, dpi=110)
        plt.close(fig)
        files.append(f)
    return files
