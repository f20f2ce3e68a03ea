"""The master's compiled multi-rate tick in one call from Python: the C helper
``master_loop.c`` (a CPython extension module of one function, ``tick``).

:meth:`~onorbit_cosim.cosim.master.Master._run_planned` runs each visited tick of a
:class:`~onorbit_cosim.cosim.master._MultiRatePlan` as one tuple of operations (copies as
``memmove`` of packed ``(destination, source, bytes)`` triples, slave calls, records,
finite checks: see the C file's header) in one call into C instead of a Python loop over
numpy copies and checks: the same slave calls with the same arguments in the same order,
the same bytes copied, the same records.

The module is compiled once per machine and Python version like the FMU step helper
(:mod:`onorbit_cosim.cosim.fmu_step`: its :data:`~onorbit_cosim.cosim.fmu_step.build_settings`
give the C compiler and the cache folder), with the Python headers of the running
interpreter; the file name's hash covers the source, the compiler, the flags, the headers'
folder and the extension suffix (the ABI). Stored atomically (compiled to a temporary file,
then ``os.replace``). Without a compiler or Python headers, with
``ONORBIT_COSIM_NO_COMPILE=1``, or if compiling fails, :func:`tick_function` is None and
the master keeps its Python loop (the same results).
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

SOURCE = Path(__file__).with_name("master_loop.c")
# (no contraction of a * b + c into one fused multiply-add: the lines are computed with
# the operations, and roundings, of Python's floats and numpy)
FLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off")

_UNSET = object()
_TICK = _UNSET  # the loaded function (None: not available), once per process


def _settings():
    """(C compiler or None, cache folder) from fmu_step.build_settings, or (None, None)."""
    if os.environ.get("ONORBIT_COSIM_NO_COMPILE"):
        return None, None
    try:
        from . import fmu_step
    except ImportError:  # a partial copy of the package (inside a Python FMU)
        return None, None
    if fmu_step.build_settings is None:
        return None, None
    return fmu_step.build_settings()


def library_path(cc: str, folder: Path, include: str) -> Path:
    h = hashlib.sha256(SOURCE.read_bytes())
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    h.update(f"|{os.path.realpath(cc)}|{' '.join(FLAGS)}|{include}|{suffix}".encode())
    return Path(folder) / f"master_loop_{h.hexdigest()[:16]}{suffix}"


def _compile(cc: str, lib: Path, include: str) -> None:
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        out = Path(tmp) / lib.name
        proc = subprocess.run([cc, *FLAGS, f"-I{include}", str(SOURCE), "-o", str(out)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"compiling {SOURCE} with {cc} failed:\n{proc.stderr[-2000:]}")
        os.replace(out, lib)


def tick_function():
    """``tick(ops, times, tick, ctx)`` of master_loop.c, compiled on first use; None where
    it is not available (see the module docstring; a message on stderr if compiling or
    loading failed)."""
    global _TICK
    if _TICK is not _UNSET:
        return _TICK
    _TICK = None
    cc, folder = _settings()
    include = sysconfig.get_paths().get("include")
    if cc is None or folder is None or not SOURCE.is_file() or not include \
            or not Path(include, "Python.h").is_file():
        return None
    try:
        lib = library_path(cc, folder, include)
        if not lib.is_file():
            _compile(cc, lib, include)
        loader = importlib.machinery.ExtensionFileLoader("_master_loop", str(lib))
        spec = importlib.util.spec_from_file_location("_master_loop", str(lib), loader=loader)
        mod = importlib.util.module_from_spec(spec)
        loader.exec_module(mod)
        _TICK = mod.tick
    except (OSError, RuntimeError, ImportError, AttributeError) as e:
        print(f"onorbit_cosim: the multi-rate plan takes its Python loop: {e}",
              file=sys.stderr)
        _TICK = None
    return _TICK
