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


def _draw(ax, result, name: str) -> None:
    t, v = result.signal(name)
    v = np.atleast_2d(v.T).T if v.ndim == 2 else v[:, None]
    labels = [f"[{i}]" for i in range(v.shape[1])] if v.shape[1] > 1 else [None]
    for i in range(min(v.shape[1], 12)):
        ax.plot(t, v[:, i], lw=1.0, label=labels[i])
    unit = result.unit(name)
    ax.set_ylabel(f"{name}\n[{unit}]" if unit and unit != "1" else name, fontsize=8)
    ax.grid(alpha=0.3)
    if 1 < v.shape[1] <= 12:
        ax.legend(fontsize=6, ncol=min(v.shape[1], 6), loc="best")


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
            plt, fig, axes = _axes_grid(len(names))
            for ax, name in zip(axes, names, strict=True):
                _draw(ax, result, name)
            axes[-1].set_xlabel("time [s]")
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
        names = names[:12]
        plt, fig, axes = _axes_grid(len(names))
        for ax, name in zip(axes, names, strict=True):
            _draw(ax, result, name)
        for ax in axes[-2:]:
            ax.set_xlabel("time [s]")
        fig.suptitle(slave)
        fig.tight_layout()
        f = out / f"{_safe(slave)}.png"
        fig.savefig(f, dpi=110)
        plt.close(fig)
        files.append(f)
    return files
