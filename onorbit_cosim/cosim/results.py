"""Recording and result files.

A results folder holds::

    summary.json             status (``running`` from the start, replaced atomically at the
                             end), error, run figures, scenario metrics; always valid JSON
    scenario.yaml            the scenario text as run (overrides listed in summary.json)
    signals/<slave>/part-NNNNNNNNNN.parquet
                             the rows of one slave, in part files read as one table
                             (``pyarrow.parquet.read_table("signals/<slave>")``,
                             ``pandas.read_parquet(...)``): ``time`` [s] and one float64
                             column per port element (``q[0]``, ``base_pose.x`` ...), with
                             the port, element, unit, frame and description in the field
                             metadata; package versions and the scenario in the file metadata
    figures/                 plots made by ``--plot``
    .lock                    held (``fcntl.flock``) by the run writing the folder

Crash safety: a part file is written under a hidden temporary name and renamed into place
(``os.replace``) when complete, so every visible part is a complete Parquet file. A part
is closed when its slave has buffered ``rows_per_part`` rows (about 8 MB of values, at most
65,536 rows) or when ``FLUSH_SECONDS`` of wall time have passed since the last flush,
whichever comes first. A process that is killed (SIGKILL, a crash inside a slave, power
kept) therefore leaves every row recorded up to ``FLUSH_SECONDS`` (plus one communication
step of wall time) before its end. Part names carry the index of their first row, so that
writing a part again after an interruption replaces it instead of adding a copy.

Older results (``signals/<slave>.parquet``, one file with fixed-size-list columns) are
still read.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import json
import math
import os
import time as _time
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .slave import POSE_UNIT, Port, Slave

#: wall-time bound [s] between two flushes of the recorded rows to part files (the
#: environment variable ONORBIT_FLUSH_SECONDS changes it, e.g. for tests)
FLUSH_SECONDS = float(os.environ.get("ONORBIT_FLUSH_SECONDS", "2.0"))
#: values per part file at most (8-byte floats): about 8 MB
PART_VALUES = 1 << 20
#: rows per part file at most
PART_MAX_ROWS = 1 << 16
#: the table shapes (rows, column types) whose write _Group.warm_up made in this process
_WARMED: set = set()
#: what a run writes into its folder (and what ``overwrite`` removes first)
RESULT_ENTRIES = ("summary.json", "scenario.yaml", "signals", "figures", "replay.html")
#: format of the part files, in the file metadata
FORMAT = "onorbit-cosim results 2"

POSE_ELEMENTS = ("x", "y", "z", "qx", "qy", "qz", "qw")


class ResultsError(Exception):
    """The results folder cannot be written (permissions, disk full, not a folder)."""

    def __init__(self, message: str, path: str | os.PathLike | None = None):
        super().__init__(message)
        self.path = path


def os_error_text(e: OSError, path: str | os.PathLike | None = None) -> str:
    """``'<path>: <cause>'`` of an OSError, one line."""
    where = path if path is not None else (e.filename or "")
    cause = e.strerror or str(e)
    if e.errno == errno.ENOSPC:
        cause = "no space left on the device"
    return f"{where}: {cause}" if where else cause


def package_versions() -> dict[str, str]:
    """Versions of the packages a result depends on (for ``summary.json``)."""
    return dict(_package_versions())


@functools.lru_cache(maxsize=1)
def _package_versions() -> dict[str, str]:
    # importlib.metadata scans every installed distribution per lookup (about 0.16 s for
    # these nine): once per process, as the installed versions do not change under a run
    import importlib.metadata as md

    out = {}
    for pkg in ("onorbit-cosim", "numpy", "scipy", "fmpy", "dartpy", "casadi", "sgp4",
                "opencv-python-headless", "pyarrow"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            pass
    return out


def element_names(port: Port) -> list[str]:
    """Labels of a port's elements: the slave's own (``Port.elements``), x y z qx qy qz qw
    for a 7-element pose, else ``[0]``, ``[1]`` ...; ``[]`` for a scalar."""
    given = getattr(port, "elements", None)
    if given:
        return list(given)
    if port.size == 1:
        return []
    if port.size == 7 and port.unit == POSE_UNIT:
        return list(POSE_ELEMENTS)
    return [f"[{i}]" for i in range(port.size)]


def element_units(port: Port) -> list[str]:
    """The unit of each element: a pose's ``m, 1`` is m for x, y, z and 1 for the
    quaternion; ``a, b`` over an even split (``m/s, rad/s`` of a twist) is split likewise;
    anything else is the port's unit for every element."""
    parts = [u.strip() for u in port.unit.split(",")]
    if port.unit == POSE_UNIT and port.size == 7:
        return ["m"] * 3 + ["1"] * 4
    if len(parts) > 1 and port.size % len(parts) == 0:
        k = port.size // len(parts)
        return [u for u in parts for _ in range(k)]
    return [port.unit] * port.size


def column_name(port: str, element: str) -> str:
    """``q[0]``, ``base_pose.x``, or the port name for a scalar."""
    if not element:
        return port
    return port + element if element.startswith("[") else f"{port}.{element}"


def json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if obj is None or isinstance(obj, (str, int, bool)):
        return obj
    return str(obj)


def write_json_atomic(path: Path, data: Mapping[str, Any]) -> None:
    """Write strict JSON (no NaN) to a temporary file beside ``path`` and rename it into
    place: readers see the old or the new file, never a partial one."""
    path = Path(path)
    text = json.dumps(json_safe(data), indent=2, allow_nan=False)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text + "\n")
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


class _Group:
    """Buffered rows of one slave, written as part files into ``folder``."""

    def __init__(self, folder: Path, slave: Slave, ports: Sequence[str], meta: dict[bytes, bytes]):
        self.folder = folder
        every = list(ports)
        # float64 ports go through the row buffer; typed ports (int64, uint64, string,
        # binary: Port.type) are kept exactly, as row copies, written as typed columns
        typed = [p for p in every if slave.port(p).type != "float64"]
        self.ports = [p for p in every if p not in typed]
        self.typed = _TypedColumns(slave, typed)
        self.arrays = [slave.y[p] if p in slave.y else slave.u[p] for p in self.ports]
        self.width = sum(a.size for a in self.arrays)
        self.rows_per_part = max(64, min(PART_MAX_ROWS, PART_VALUES // (self.width + 1)))
        # row k: time, then the port values side by side
        self.buf = np.empty((self.rows_per_part, self.width + 1))
        # touch every page now (up to 8 MB): the resident memory is then taken before the
        # run, instead of growing row by row while the first part fills (issue 16 pt 5)
        self.buf.fill(0.0)
        self.n = 0
        self.rows = 0
        # last_bucket and pending_t (NaN: None) in two doubles that the master's compiled
        # ticks read and write (Recorder.skip_slot)
        self._slot = np.full(2, math.nan)
        fields = [pa.field("time", pa.float64(), metadata={"unit": "s"})]
        names = {"time"}
        for p in self.ports:
            port = slave.port(p)
            labels = element_names(port) or [""]
            units = element_units(port)
            for i, label in enumerate(labels):
                name = column_name(p, label)
                while name in names:  # a port named like another port's element
                    name += "_"
                names.add(name)
                md = {"port": p, "index": str(i), "size": str(port.size), "element": label,
                      "unit": units[i], "port_unit": port.unit, "frame": port.frame,
                      "description": port.description, "causality": port.causality}
                fields.append(pa.field(name, pa.float64(), metadata=md))
        fields += self.typed.fields(names)
        self.schema = pa.schema(fields, metadata={**meta, b"format": FORMAT.encode()})
        self.single = self.arrays[0] if len(self.arrays) == 1 else None

    @property
    def last_bucket(self) -> int | None:
        """The record interval's bucket of the last row (``tick // interval``), or None."""
        v = self._slot[0]
        return None if v != v else int(v)

    @last_bucket.setter
    def last_bucket(self, value: int | None) -> None:
        self._slot[0] = math.nan if value is None else value

    @property
    def pending_t(self) -> float | None:
        """The time of the last sample inside the last row's bucket (kept for the final
        point), or None."""
        v = self._slot[1]
        return None if v != v else float(v)

    @pending_t.setter
    def pending_t(self, value: float | None) -> None:
        self._slot[1] = math.nan if value is None else value

    def sample(self, t: float) -> bool:
        """Buffer one row; True when the buffer is full (flush now)."""
        row = self.buf[self.n]
        row[0] = t
        if self.single is not None:
            row[1:] = self.single
        elif self.arrays:
            np.concatenate(self.arrays, out=row[1:])
        if self.typed.ports:
            self.typed.sample()
        self.n += 1
        return self.n == self.rows_per_part

    def _table(self, n: int, typed: list) -> pa.Table:
        """The first ``n`` buffered rows as an Arrow table, with the ``typed`` columns."""
        # one Arrow array of all columns end to end, cut into zero-copy slices: a
        # pa.array per column costs a few microseconds each, for every column of a wide slave
        flat = pa.array(np.ascontiguousarray(self.buf[:n].T).reshape(-1))
        columns = [flat.slice(i * n, n) for i in range(self.width + 1)]
        return pa.Table.from_arrays(columns + typed, schema=self.schema)

    def warm_up(self) -> None:
        """Write one whole part of this group (the zeros of the buffer) into memory and drop
        it: the Parquet writer's one-time allocations are then made before the run. Without
        this the first part file of a run took about 6 MB of resident memory for good
        (the 850 s ETS-VII run: 6-7 MB, 1-3 MB with a 64-row warm-up part, 0.3 MB with a
        whole one), at the first flush, whose simulated time depends on the machine's speed
        (flushes are due every FLUSH_SECONDS of wall time), so that a long run's memory
        looked like it grew after its warm-up (issue 16, target 5). Once per process and
        table shape: 12-310 ms of CPU in a process's first run of a bundled scenario."""
        n = self.rows_per_part
        shape = (n, tuple(f.type for f in self.schema))
        if shape in _WARMED:  # (once per process and table shape: a campaign's worker pays
            return            # it in its first run only)
        _WARMED.add(shape)
        typed = [pa.nulls(n, f.type) for f in self.schema][self.width + 1:]
        # (the writer itself, as pq.write_table uses it: this is not a part file)
        with pq.ParquetWriter(pa.BufferOutputStream(), self.schema) as writer:
            writer.write_table(self._table(n, typed))

    def flush(self) -> None:
        """Write the buffered rows as one part file (complete or absent, never partial)."""
        n = self.n
        if n == 0:
            return
        table = self._table(n, self.typed.take())
        name = f"part-{self.rows:010d}.parquet"
        tmp = self.folder / f".{name}.tmp"
        try:
            pq.write_table(table, tmp)
            os.replace(tmp, self.folder / name)
        except OSError as e:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise ResultsError(f"writing results failed: {os_error_text(e, tmp)}",
                               tmp) from None
        self.rows += n
        self.n = 0
        # Arrow's allocator (mimalloc) keeps the freed pages of each part's table and
        # writer: hand them back, or the resident memory of a long run creeps up
        pa.default_memory_pool().release_unused()


class _TypedColumns:
    """Recorded rows of the ports whose values are not float64 (``Port.type`` int64,
    uint64, string, binary): one column per element, of the port's Arrow type."""

    ARROW = {"int64": pa.int64(), "uint64": pa.uint64(), "string": pa.string(),
             "binary": pa.binary()}

    def __init__(self, slave: Slave, ports: Sequence[str]):
        self.ports = list(ports)
        self.meta = [slave.port(p) for p in self.ports]
        self.arrays = [slave.y[p] if p in slave.y else slave.u[p] for p in self.ports]
        self.rows: list[list] = [[] for _ in self.ports]

    def fields(self, names: set[str]) -> list:
        out = []
        for p in self.meta:
            labels = element_names(p) or [""]
            for i, label in enumerate(labels):
                name = column_name(p.name, label)
                while name in names:
                    name += "_"
                names.add(name)
                md = {"port": p.name, "index": str(i), "size": str(p.size), "element": label,
                      "unit": p.unit, "port_unit": p.unit, "frame": p.frame,
                      "description": p.description, "causality": p.causality,
                      "type": p.type}
                out.append(pa.field(name, self.ARROW[p.type], metadata=md))
        return out

    def sample(self) -> None:
        for rows, a in zip(self.rows, self.arrays, strict=True):
            rows.append(a.tolist())

    def take(self) -> list:
        cols = []
        for i, p in enumerate(self.meta):
            for k in range(p.size):
                cols.append(pa.array([row[k] for row in self.rows[i]], type=self.ARROW[p.type]))
            self.rows[i] = []
        return cols


class Recorder:
    """Samples chosen ports after each communication step of their slave.

    ``interval_ticks``: record when the slave's time enters a new interval bucket
    (``tick // interval``); None records every step. The final point is always kept.
    Rows reach the part files at least every ``flush_seconds`` of wall time.
    """

    def __init__(
        self,
        out_dir: str | Path,
        slaves: Mapping[str, Slave],
        signals: Sequence[tuple[str, str]],
        interval_ticks: int | None = None,
        metadata: Mapping[str, str] | None = None,
        flush_seconds: float | None = None,
    ):
        self.dir = Path(out_dir)
        self.slaves = slaves
        self.signals = list(signals)
        self.interval = interval_ticks
        self.flush_seconds = FLUSH_SECONDS if flush_seconds is None else flush_seconds
        self.metadata = {k.encode(): v.encode() for k, v in (metadata or {}).items()}
        self.groups: dict[str, _Group] = {}
        self._pending: dict[str, list[str]] = {}
        for s, p in self.signals:
            self._pending.setdefault(s, []).append(p)
        self._deadline = math.inf
        try:
            (self.dir / "signals").mkdir(parents=True, exist_ok=True)
            for s in self._pending:
                (self.dir / "signals" / s).mkdir(exist_ok=True)
        except OSError as e:
            raise ResultsError(f"cannot write results: {os_error_text(e)}", e.filename) from None

    def open(self) -> None:
        """Bind to the slaves' buffers (after initialisation allocated them)."""
        # pyarrow imports pandas (when installed) on its first pa.array of a numpy array:
        # about 0.8 s of CPU, paid here before the run rather than in its first flush
        pa.array(np.zeros(1))
        for s, ports in self._pending.items():
            self.groups[s] = _Group(self.dir / "signals" / s, self.slaves[s], ports,
                                    self.metadata)
            self.groups[s].warm_up()
        pa.default_memory_pool().release_unused()
        self._deadline = _time.monotonic() + self.flush_seconds

    def records(self, slave: str) -> bool:
        """Whether :meth:`sample` keeps anything of ``slave`` (after :meth:`open`): the
        master's compiled loops do not hand over the samples of the others."""
        return slave in self.groups

    def skip_slot(self, slave: str):
        """``(group, interval, row, slot, slot array)`` for the master's compiled loops in
        C (``master_loop.c``), which make :meth:`sample` themselves: where
        ``group.last_bucket`` is ``tick // interval``, a sample only sets
        ``group.pending_t = t`` (both in the two doubles at ``slot``, NaN for None, read
        and written there); otherwise, where ``row`` is not None (a group of float64
        ports only, in contiguous buffers), they write the row as :meth:`_Group.sample`
        does (``row``: bytes of the row buffer's address, the row's bytes, the rows per
        part, then ``(address, bytes, offset in the row)`` of each port), count it in
        ``group.n``, call ``group.flush()`` when the part is full and :meth:`flush` when
        ``_deadline`` (of ``time.monotonic``) has passed; they call :meth:`sample`
        otherwise. None (call :meth:`sample` always) without an interval, for a slave not
        recorded, or where a subclass changes :meth:`sample` or :meth:`flush`."""
        g = self.groups.get(slave)
        if (g is None or self.interval is None or type(self).sample is not Recorder.sample
                or type(self).flush is not Recorder.flush or type(g) is not _Group):
            return None
        row = None
        if (not g.typed.ports and g.buf.flags.c_contiguous and g.buf.dtype == np.float64
                and all(a.dtype == np.float64 and a.flags.c_contiguous for a in g.arrays)):
            spec = [g.buf.__array_interface__["data"][0], g.buf.strides[0], g.rows_per_part]
            off = 8  # (the time first)
            for a in g.arrays:
                spec += [a.__array_interface__["data"][0], a.nbytes, off]
                off += a.nbytes
            row = np.array(spec, dtype=np.uint64).tobytes()
        return g, int(self.interval), row, g._slot.ctypes.data, g._slot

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
        g.pending_t = None
        if g.sample(t):
            g.flush()
        if _time.monotonic() >= self._deadline:
            self.flush()

    def flush(self) -> None:
        """Write every buffered row (part files)."""
        for g in self.groups.values():
            g.flush()
        self._deadline = _time.monotonic() + self.flush_seconds

    @property
    def rows(self) -> dict[str, int]:
        return {n: g.rows + g.n for n, g in self.groups.items()}

    def close(self, final: bool = True) -> None:
        """Flush everything; keep the final point even if it is not on the interval grid."""
        error = None
        for g in self.groups.values():
            if final and g.pending_t is not None:
                if g.sample(g.pending_t):
                    with contextlib.suppress(ResultsError):
                        g.flush()
                g.pending_t = None
            try:
                g.flush()
            except ResultsError as e:
                error = error or e
        if error is not None:
            raise error


# ------------------------------------------------------------------------- reading
def _read_parts(folder: Path, problems: list[str]) -> pa.Table | None:
    tables = []
    for f in sorted(folder.glob("part-*.parquet")):
        try:
            tables.append(pq.read_table(f))
        except (pa.ArrowInvalid, OSError) as e:
            problems.append(f"{f}: {e}")
    if not tables:
        return None
    try:
        return pa.concat_tables(tables)
    except pa.ArrowInvalid as e:
        problems.append(f"{folder}: parts with different columns: {e}")
        return tables[0]


def _from_list_columns(table: pa.Table) -> pa.Table:
    """A table of the first format (one fixed-size-list column per port) as element
    columns."""
    arrays, fields = [], []
    for fld, col in zip(table.schema, table.columns, strict=True):
        if not pa.types.is_fixed_size_list(fld.type):
            arrays.append(col)
            fields.append(fld)
            continue
        md = {k.decode(): v.decode() for k, v in (fld.metadata or {}).items()}
        size = fld.type.list_size
        flat = col.combine_chunks().flatten().to_numpy(zero_copy_only=False).reshape(-1, size)
        port = Port(fld.name, md.get("causality", "output"), size, md.get("unit", "1"))
        labels = element_names(port) or [""]
        units = element_units(port)
        for i, label in enumerate(labels):
            meta = {**md, "port": fld.name, "index": str(i), "size": str(size), "element": label,
                    "unit": units[i], "port_unit": port.unit}
            arrays.append(pa.array(np.ascontiguousarray(flat[:, i])))
            fields.append(pa.field(column_name(fld.name, label), pa.float64(), metadata=meta))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=table.schema.metadata))


def _lock_held(folder: Path) -> bool:
    """Whether a live process holds the folder's run lock."""
    import fcntl

    try:
        fd = os.open(folder / ".lock", os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)
    return False


class Result:
    """Recorded signals of a run: ``result.signal("robot.q") -> (t, values)``.

    ``result.to_pandas()``: one DataFrame, a column per element (``robot.q[0]``,
    ``robot.base_pose.qw`` ...), units and frames in ``DataFrame.attrs``.
    """

    def __init__(self, folder: Path, tables: dict[str, pa.Table], summary: dict,
                 problems: Sequence[str] = ()):
        self.folder = Path(folder)
        self.tables = tables
        self.summary = summary
        self.problems = list(problems)
        # slave -> port -> column names in element order
        self._cols: dict[str, dict[str, list[str]]] = {}
        for s, t in tables.items():
            ports: dict[str, list[tuple[int, str]]] = {}
            for fld in t.schema:
                md = fld.metadata or {}
                if fld.name == "time" or b"port" not in md:
                    continue
                ports.setdefault(md[b"port"].decode(), []).append(
                    (int(md.get(b"index", b"0")), fld.name))
            self._cols[s] = {p: [c for _, c in sorted(cs)] for p, cs in ports.items()}

    @classmethod
    def open(cls, folder: str | Path) -> Result:
        folder = Path(folder)
        sig = folder / "signals"
        if not sig.is_dir():
            raise FileNotFoundError(f"{folder}: not a results folder (no signals/ inside)")
        tables: dict[str, pa.Table] = {}
        problems: list[str] = []
        for entry in sorted(sig.iterdir()):
            if entry.name.startswith("."):
                continue
            if entry.is_dir():
                t = _read_parts(entry, problems)
                if t is not None:
                    tables[entry.name] = t
            elif entry.suffix == ".parquet":  # the first format: one file per slave
                try:
                    tables[entry.stem] = _from_list_columns(pq.read_table(entry))
                except (pa.ArrowInvalid, OSError) as e:
                    problems.append(f"{entry}: {e}")
        summary: dict = {}
        if (folder / "summary.json").is_file():
            try:
                summary = json.loads((folder / "summary.json").read_text())
            except (ValueError, OSError) as e:
                problems.append(f"{folder / 'summary.json'}: {e}")
        if summary.get("status") == "running" and not _lock_held(folder):
            # the process ended without writing its final summary (killed or crashed)
            summary = {**summary, "status": "aborted"}
        if problems:
            warnings.warn("unreadable result files: " + "; ".join(problems), stacklevel=2)
        return cls(folder, tables, summary, problems)

    @property
    def status(self) -> str | None:
        """``ok``, ``failed``, ``interrupted``, ``running`` (a live run) or ``aborted``
        (the process ended without finishing: killed, or crashed)."""
        return self.summary.get("status")

    @property
    def signals(self) -> list[str]:
        return [f"{s}.{p}" for s, ports in self._cols.items() for p in ports]

    def _split(self, name: str) -> tuple[str, str]:
        s, _, p = name.partition(".")
        if s not in self._cols or p not in self._cols[s]:
            from .slave import suggest

            raise KeyError(f"no recorded signal {name!r}" + suggest(name, self.signals)
                           + f"; recorded: {self.signals}")
        return s, p

    def _field(self, name: str) -> dict[str, str]:
        s, p = self._split(name)
        md = self.tables[s].schema.field(self._cols[s][p][0]).metadata or {}
        return {k.decode(): v.decode() for k, v in md.items()}

    def time(self, name: str) -> np.ndarray:
        s, _ = self._split(name) if "." in name else (name, None)
        return self.tables[s].column("time").to_numpy()

    def values(self, name: str) -> np.ndarray:
        """``(N,)`` for a scalar port, ``(N, size)`` for a vector port."""
        s, p = self._split(name)
        t = self.tables[s]
        # int64 / uint64 exact; string / binary columns as object arrays of str / bytes
        cols = [t.column(c).to_numpy(zero_copy_only=False) for c in self._cols[s][p]]
        return cols[0] if len(cols) == 1 else np.column_stack(cols)

    def signal(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        return self.time(name), self.values(name)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values(name)

    def unit(self, name: str) -> str:
        """The port's unit (``m, 1`` for a pose); per element: ``to_pandas().attrs``."""
        md = self._field(name)
        return md.get("port_unit", md.get("unit", ""))

    def frame(self, name: str) -> str:
        return self._field(name).get("frame", "")

    def description(self, name: str) -> str:
        return self._field(name).get("description", "")

    def columns(self, name: str) -> list[str]:
        """Column names of a signal's elements: ``robot.base_pose.x`` ..."""
        s, p = self._split(name)
        return [f"{s}.{c}" for c in self._cols[s][p]]

    def elements(self, name: str) -> list[str]:
        """Element labels of a signal (``x`` ... ``qw`` for a pose, ``[i]`` by default);
        ``[]`` for a scalar."""
        s, p = self._split(name)
        t = self.tables[s]
        out = [(t.schema.field(c).metadata or {}).get(b"element", b"").decode()
               for c in self._cols[s][p]]
        return [] if out == [""] else out

    # ---------------------------------------------------------------- data frames
    def _frames(self, signals):
        import pandas as pd

        wanted = None if signals is None else {self._split(n) for n in signals}
        frames, units, frames_of, descr = [], {}, {}, {}
        for s, ports in self._cols.items():
            cols = [c for p, cs in ports.items() if wanted is None or (s, p) in wanted
                    for c in cs]
            if not cols:
                continue
            t = self.tables[s]
            data = {f"{s}.{c}": t.column(c).to_numpy() for c in cols}
            idx = pd.Index(t.column("time").to_numpy(), name="time")
            frames.append(pd.DataFrame(data, index=idx))
            for c in cols:
                md = {k.decode(): v.decode() for k, v in (t.schema.field(c).metadata or {}).items()}
                units[f"{s}.{c}"] = md.get("unit", "")
                frames_of[f"{s}.{c}"] = md.get("frame", "")
                descr[f"{s}.{c}"] = md.get("description", "")
        return frames, units, frames_of, descr

    def _attrs(self) -> dict[str, Any]:
        s = self.summary
        return {"scenario": s.get("scenario"), "status": self.status,
                "start_time": s.get("start_time"), "epoch": s.get("epoch"),
                "time_unit": "s", "folder": str(self.folder)}

    def to_pandas(self, signals: Sequence[str] | None = None):
        """The recorded signals (all, or ``signals``) as one ``pandas.DataFrame``: index
        ``time`` [s], one float column per element named ``slave.port`` (scalars),
        ``slave.port.x`` ... ``.qw`` (poses), ``slave.port[i]`` (other vectors).
        Slaves recorded at different times are joined on time (NaN where a slave has no
        row). ``df.attrs``: ``units``, ``frames`` and ``descriptions`` (column -> text),
        ``scenario``, ``status``, ``start_time`` (the scenario epoch [s])."""
        import pandas as pd

        frames, units, frames_of, descr = self._frames(signals)
        if not frames:
            df = pd.DataFrame(index=pd.Index([], name="time", dtype=float))
        elif len(frames) == 1:
            df = frames[0]
        elif all(f.index.equals(frames[0].index) for f in frames[1:]):
            df = pd.concat(frames, axis=1)
        else:
            df = pd.concat(frames, axis=1, join="outer", sort=True)
            df.index.name = "time"
        df.attrs.update(self._attrs(), units=units, frames=frames_of, descriptions=descr)
        return df

    def to_xarray(self, signals: Sequence[str] | None = None):
        """The recorded signals as an ``xarray.Dataset`` (needs xarray, not a dependency):
        one variable per port, dims ``(<slave>.time, <slave>.<port>.element)`` with the
        element labels as coordinates, ``units``/``frame``/``description`` attributes."""
        try:
            import xarray as xr
        except ImportError:
            raise ImportError("Result.to_xarray needs xarray (pip install xarray)") from None
        names = list(signals) if signals is not None else self.signals
        data_vars, coords = {}, {}
        for name in names:
            s, p = self._split(name)
            tdim = f"{s}.time"
            coords.setdefault(tdim, (tdim, self.time(name), {"units": "s"}))
            md = self._field(name)
            attrs = {"units": self.unit(name), "frame": md.get("frame", ""),
                     "description": md.get("description", "")}
            v = self.values(name)
            labels = self.elements(name)
            if labels:
                edim = f"{name}.element"
                coords[edim] = (edim, labels)
                data_vars[name] = ((tdim, edim), v, attrs)
            else:
                data_vars[name] = ((tdim,), v, attrs)
        return xr.Dataset(data_vars, coords={k: v for k, v in coords.items()},
                          attrs={k: v for k, v in self._attrs().items() if v is not None})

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
