"""Recording and result files.

A results folder holds::

    scenario.yaml          the scenario text as run (overrides listed in summary.json)
    signals/<slave>.parquet one table per slave: `time` [s] and one fixed-size-list
                           column per recorded port; units, descriptions and frames in the
                           field metadata; package versions and the scenario in the file
                           metadata
    summary.json           run figures (steps, wall time, real-time factor, status) and
                           scenario metrics
    figures/               plots made by `--plot`

Rows are written in row groups as the run goes, so what was recorded before a failure
is on disk and readable.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .slave import Slave

CHUNK_ROWS = 2048


def package_versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {}
    for pkg in ("onorbit-cosim", "numpy", "scipy", "fmpy", "dartpy", "casadi", "sgp4",
                "opencv-python-headless", "pyarrow"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            pass
    return out


class _Group:
    """Buffered rows of one slave."""

    def __init__(self, path: Path, slave: Slave, ports: Sequence[str], meta: dict[bytes, bytes]):
        self.path = path
        every = list(ports)
        typed = [p for p in every if slave.port(p).type != "float64"]
        # float64 ports go through the row buffer; typed ports (int64, uint64, string,
        # binary: Port.type) are kept exactly, as row copies, and written as typed columns
        self.ports = [p for p in every if p not in typed]
        self.typed = _TypedColumns(slave, typed)
        self.arrays = [slave.y[p] if p in slave.y else slave.u[p] for p in self.ports]
        self.sizes = [a.size for a in self.arrays]
        self.width = sum(self.sizes)
        self.buf = np.empty((CHUNK_ROWS, self.width))
        self.times = np.empty(CHUNK_ROWS)
        self.n = 0
        self.rows = 0
        self.last_bucket = None
        fields = [pa.field("time", pa.float64(), metadata={"unit": "s"})]
        for p, size in zip(self.ports, self.sizes, strict=True):
            port = slave.port(p)
            md = {"unit": port.unit, "description": port.description, "frame": port.frame,
                  "causality": port.causality}
            fields.append(pa.field(p, pa.list_(pa.float64(), size), metadata=md))
        fields += self.typed.fields()
        self.schema = pa.schema(fields, metadata=meta)
        self.writer: pq.ParquetWriter | None = None

    def sample(self, t: float) -> None:
        row = self.buf[self.n]
        k = 0
        for a, s in zip(self.arrays, self.sizes, strict=True):
            row[k:k + s] = a
            k += s
        self.typed.sample()
        self.times[self.n] = t
        self.n += 1
        if self.n == CHUNK_ROWS:
            self.flush()

    def flush(self) -> None:
        if self.n == 0 and self.writer is not None:
            return
        if self.writer is None:
            self.writer = pq.ParquetWriter(self.path, self.schema)
        cols = [pa.array(self.times[: self.n].copy())]
        k = 0
        for s in self.sizes:
            flat = pa.array(self.buf[: self.n, k:k + s].reshape(-1).copy())
            cols.append(pa.FixedSizeListArray.from_arrays(flat, s))
            k += s
        cols += self.typed.take()
        self.writer.write_table(pa.Table.from_arrays(cols, schema=self.schema))
        self.rows += self.n
        self.n = 0

    def close(self) -> None:
        self.flush()
        if self.writer is not None:
            self.writer.close()
            self.writer = None


class _TypedColumns:
    """Recorded rows of the ports whose values are not float64 (``Port.type`` int64,
    uint64, string, binary): fixed-size list columns of the Arrow type of the port."""

    ARROW = {"int64": pa.int64(), "uint64": pa.uint64(), "string": pa.string(),
             "binary": pa.binary()}

    def __init__(self, slave: Slave, ports: Sequence[str]):
        self.ports = list(ports)
        self.meta = [slave.port(p) for p in self.ports]
        self.arrays = [slave.y[p] if p in slave.y else slave.u[p] for p in self.ports]
        self.rows: list[list] = [[] for _ in self.ports]

    def fields(self) -> list:
        return [pa.field(p.name, pa.list_(self.ARROW[p.type], p.size),
                         metadata={"unit": p.unit, "description": p.description,
                                   "frame": p.frame, "causality": p.causality,
                                   "type": p.type})
                for p in self.meta]

    def sample(self) -> None:
        for rows, a in zip(self.rows, self.arrays, strict=True):
            rows.append(a.tolist())

    def take(self) -> list:
        cols = []
        for i, p in enumerate(self.meta):
            flat = pa.array([x for row in self.rows[i] for x in row], type=self.ARROW[p.type])
            cols.append(pa.FixedSizeListArray.from_arrays(flat, p.size))
            self.rows[i] = []
        return cols


class Recorder:
    """Samples chosen ports after each communication step of their slave.

    ``interval_ticks``: record when the slave's time enters a new interval bucket
    (``tick // interval``); None records every step. The final point is always kept.
    """

    def __init__(
        self,
        out_dir: str | Path,
        slaves: Mapping[str, Slave],
        signals: Sequence[tuple[str, str]],
        interval_ticks: int | None = None,
        metadata: Mapping[str, str] | None = None,
    ):
        self.dir = Path(out_dir)
        (self.dir / "signals").mkdir(parents=True, exist_ok=True)
        self.slaves = slaves
        self.signals = list(signals)
        self.interval = interval_ticks
        self.metadata = {k.encode(): v.encode() for k, v in (metadata or {}).items()}
        self.groups: dict[str, _Group] = {}
        self._pending: dict[str, list[str]] = {}
        for s, p in self.signals:
            self._pending.setdefault(s, []).append(p)
        for f in (self.dir / "signals").glob("*.parquet"):
            f.unlink()

    def open(self) -> None:
        """Bind to the slaves' buffers (after initialisation allocated them)."""
        for s, ports in self._pending.items():
            self.groups[s] = _Group(self.dir / "signals" / f"{s}.parquet", self.slaves[s],
                                    ports, self.metadata)

    def sample(self, slave: str, tick: int, t: float) -> None:
        g = self.groups.get(slave)
        if g is None:
            return
        if self.interval is not None:
            bucket = tick // self.interval
            if g.last_bucket is not None and bucket == g.last_bucket:
                g.pending_t = t
                return
            g.last_bucket = bucket
        g.sample(t)
        g.pending_t = None

    def close(self, final: bool = True) -> None:
        for g in self.groups.values():
            # keep the final point even if it is not on the interval grid
            if final and getattr(g, "pending_t", None) is not None:
                g.sample(g.pending_t)
                g.pending_t = None
            g.close()


class Result:
    """Recorded signals of a run: ``result.signal("robot.q") -> (t, values)``."""

    def __init__(self, folder: Path, tables: dict[str, pa.Table], summary: dict):
        self.folder = Path(folder)
        self.tables = tables
        self.summary = summary

    @classmethod
    def open(cls, folder: str | Path) -> Result:
        folder = Path(folder)
        if not (folder / "signals").is_dir():
            raise FileNotFoundError(f"{folder}: not a results folder (no signals/ inside)")
        tables = {}
        for f in sorted((folder / "signals").glob("*.parquet")):
            try:
                tables[f.stem] = pq.read_table(f)
            except (pa.ArrowInvalid, OSError):
                continue  # a file cut short by a crash
        summary = {}
        if (folder / "summary.json").is_file():
            summary = json.loads((folder / "summary.json").read_text())
        return cls(folder, tables, summary)

    @property
    def signals(self) -> list[str]:
        return [f"{s}.{c}" for s, t in self.tables.items() for c in t.column_names if c != "time"]

    def _split(self, name: str) -> tuple[str, str]:
        s, _, p = name.partition(".")
        if s not in self.tables or p not in self.tables[s].column_names:
            from .slave import suggest

            raise KeyError(f"no recorded signal {name!r}" + suggest(name, self.signals)
                           + f"; recorded: {self.signals}")
        return s, p

    def time(self, name: str) -> np.ndarray:
        s, _ = self._split(name) if "." in name else (name, None)
        return self.tables[s].column("time").to_numpy()

    def values(self, name: str) -> np.ndarray:
        s, p = self._split(name)
        col = self.tables[s].column(p).combine_chunks()
        size = col.type.list_size
        # int64 / uint64 exact; string / binary columns as object arrays of str / bytes
        arr = col.flatten().to_numpy(zero_copy_only=False).reshape(-1, size)
        return arr[:, 0] if size == 1 else arr

    def signal(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        return self.time(name), self.values(name)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values(name)

    def unit(self, name: str) -> str:
        s, p = self._split(name)
        md = self.tables[s].schema.field(p).metadata or {}
        return md.get(b"unit", b"").decode()

    def __repr__(self) -> str:
        return f"Result({str(self.folder)!r}, signals={len(self.signals)})"


def compute_metrics(result: Result, metrics: Mapping[str, object]) -> dict[str, float]:
    out = {}
    for name, m in metrics.items():
        v = result.values(m.signal)
        if m.index is not None:
            v = v[:, m.index] if v.ndim == 2 else v
        if m.reduce in ("norm_final", "max_norm"):
            norms = np.linalg.norm(np.atleast_2d(v.T).T if v.ndim == 2 else v[:, None], axis=1)
            out[name] = float(norms[-1] if m.reduce == "norm_final" else norms.max())
            continue
        red = {
            "final": lambda a: a[-1], "initial": lambda a: a[0], "max": np.max, "min": np.min,
            "mean": np.mean, "rms": lambda a: np.sqrt(np.mean(np.square(a))),
            "maxabs": lambda a: np.max(np.abs(a)),
        }[m.reduce]
        val = red(v)
        out[name] = float(val) if np.ndim(val) == 0 else [float(x) for x in np.ravel(val)]
    return out
