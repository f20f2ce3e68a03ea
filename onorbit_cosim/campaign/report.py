"""Statistics of a campaign's metrics table: per group mean, spread and 95 % intervals.

The interval of the mean is Student's t: ``mean +- t_{0.975, n-1} s / sqrt(n)`` with the
sample standard deviation ``s`` (ddof = 1). Only runs with status ``ok`` enter a metric's
statistics; ``n_failed`` counts the others. Two groups are *ranked* on a metric only when
their intervals do not overlap (:func:`ranking`); otherwise they are reported as tied.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

META_COLUMNS = ("run_id", "grid_index", "sample", "status", "error", "wall_time_s",
                "cpu_time_s", "folder", "digest")


def metric_columns(table: pd.DataFrame, plan_keys: list[str]) -> list[str]:
    """Numeric columns that are neither bookkeeping nor sampled inputs."""
    out = []
    for c in table.columns:
        if c in META_COLUMNS or c in plan_keys:
            continue
        if pd.api.types.is_numeric_dtype(table[c]) or pd.api.types.is_bool_dtype(table[c]):
            out.append(c)
    return out


def mean_interval(x: np.ndarray, level: float = 0.95) -> tuple[float, float, float, float]:
    """(mean, std, low, high) of the mean's two-sided t interval; NaN bounds for n < 2."""
    from scipy.stats import t

    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    n = x.size
    if n == 0:
        return math.nan, math.nan, math.nan, math.nan
    m = float(x.mean())
    if n < 2:
        return m, math.nan, math.nan, math.nan
    s = float(x.std(ddof=1))
    half = float(t.ppf(0.5 + level / 2, n - 1)) * s / math.sqrt(n)
    return m, s, m - half, m + half


def summarize(table: pd.DataFrame, by: list[str], metrics: list[str],
              level: float = 0.95) -> pd.DataFrame:
    """One row per group and metric: n, n_failed, mean, std, ci_low, ci_high, min, max."""
    rows = []
    groups = table.groupby(by, sort=True, dropna=False) if by else [((), table)]
    for key, g in groups:
        key = key if isinstance(key, tuple) else (key,)
        ok = g[g["status"] == "ok"]
        for m in metrics:
            vals = pd.to_numeric(ok[m], errors="coerce").to_numpy(float)
            mean, std, lo, hi = mean_interval(vals, level)
            finite = vals[np.isfinite(vals)]
            rows.append({**dict(zip(by, key, strict=True)), "metric": m,
                         "n": int(finite.size), "n_failed": int(len(g) - len(ok)),
                         "mean": mean, "std": std, "ci_low": lo, "ci_high": hi,
                         "min": float(finite.min()) if finite.size else math.nan,
                         "max": float(finite.max()) if finite.size else math.nan})
    return pd.DataFrame(rows)


def ranking(stats: pd.DataFrame, metric: str, by: str) -> list[list]:
    """Groups ordered by the mean of ``metric`` (smallest first), as tiers: groups whose
    intervals overlap share a tier (no claim that one is better than the other)."""
    s = stats[stats["metric"] == metric].sort_values("mean")
    tiers: list[list] = []
    hi = -math.inf
    for _, r in s.iterrows():
        if tiers and not (r["ci_low"] > hi):
            tiers[-1].append(r[by])
            hi = max(hi, r["ci_high"])
        else:
            tiers.append([r[by]])
            hi = r["ci_high"]
    return tiers


def plot_metrics(table: pd.DataFrame, stats: pd.DataFrame, by: list[str], metrics: list[str],
                 folder: str | os.PathLike) -> list[Path]:
    """One figure per metric: every run as a dot, the group mean with its 95 % interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    ok = table[table["status"] == "ok"]
    labels = (ok[by].astype(str).agg(", ".join, axis=1) if by
              else pd.Series(["all"] * len(ok), index=ok.index))
    order = sorted(labels.unique(), key=str)
    for m in metrics:
        fig, ax = plt.subplots(figsize=(6.4, 3.6))
        for i, lab in enumerate(order):
            y = pd.to_numeric(ok[m][labels == lab], errors="coerce").to_numpy(float)
            jitter = (np.arange(y.size) / max(y.size - 1, 1) - 0.5) * 0.3
            ax.plot(i + jitter, y, "o", ms=3, alpha=0.5, color="0.5")
            mean, _, lo, hi = mean_interval(y)
            if math.isfinite(lo):
                ax.errorbar(i, mean, yerr=[[mean - lo], [hi - mean]], fmt="s", color="C0",
                            capsize=4)
            elif math.isfinite(mean):
                ax.plot(i, mean, "s", color="C0")
        ax.set_xticks(range(len(order)), order)
        ax.set_xlabel(", ".join(by) if by else "")
        ax.set_ylabel(m)
        ax.set_title(f"{m}: runs, mean and 95 % interval of the mean")
        fig.tight_layout()
        f = out / f"{_file_name(m)}.png"
        fig.savefig(f, dpi=110)
        plt.close(fig)
        files.append(f)
    return files


def _file_name(metric: str) -> str:
    import re

    return re.sub(r"[^A-Za-z0-9_.-]+", "_", metric).strip("._")[:100] or "metric"


def format_stats(stats: pd.DataFrame, by: list[str]) -> str:
    """A plain-text table for the terminal."""
    lines = []
    head = [*by, "metric", "n", "failed", "mean", "std", "95% interval of the mean"]
    rows = []
    for _, r in stats.iterrows():
        ci = (f"[{r['ci_low']:.4g}, {r['ci_high']:.4g}]" if math.isfinite(r["ci_low"])
              else "-")
        rows.append([*(str(r[b]) for b in by), r["metric"], str(r["n"]), str(r["n_failed"]),
                     f"{r['mean']:.4g}", f"{r['std']:.3g}" if math.isfinite(r["std"]) else "-",
                     ci])
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h)
              for i, h in enumerate(head)]
    lines.append("  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)))
    for row in rows:
        lines.append("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)))
    return "\n".join(lines)
