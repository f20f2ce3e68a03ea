"""The master's compiled multi-rate tick in one call from Python: the C helper
``master_loop.c`` (a CPython extension module of one function, ``tick``).

:meth:`~onorbit_cosim.cosim.master.Master._run_planned` runs each visited tick of a
:class:`~onorbit_cosim.cosim.master._MultiRatePlan` as one tuple of operations (copies as
``memmove`` of packed ``(destination, source, bytes)`` triples, slave calls, records,
finite checks: see the C file's header) in one call into C instead of a Python loop over
numpy copies and checks: the same slave calls with the same arguments in the same order,
the same bytes copied, the same records.

The module is compiled once per machine and Python version by
:func:`onorbit_cosim.cosim.cbuild.extension` (the C compiler and cache folder of the
generated CasADi code), with the Python headers of the running interpreter; the file name's
hash covers the source, the compiler, the flags, the headers' folder, the extension suffix
and the Python version. Stored atomically (compiled in a temporary folder, then
``os.replace``). Without a compiler or Python headers, with
``ONORBIT_COSIM_NO_COMPILE=1``, or if compiling fails, :func:`tick_function` is None and
the master keeps its Python loop (the same results).
"""

from __future__ import annotations

import ctypes
from pathlib import Path

from . import cbuild

SOURCE = Path(__file__).with_name("master_loop.c")
# (no contraction of a * b + c into one fused multiply-add: the lines are computed with
# the operations, and roundings, of Python's floats and numpy)
FLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off")

_UNSET = object()
_TICK = _UNSET  # the loaded function (None: not available), once per process


def tick_function():
    """``tick(ops, times, tick, ctx)`` of master_loop.c, compiled on first use
    (:func:`onorbit_cosim.cosim.cbuild.extension`); None where it is not available (see the
    module docstring; a message on stderr if compiling or loading failed,
    ``cbuild.reason("master_loop")`` says why)."""
    global _TICK
    if _TICK is _UNSET:
        mod = cbuild.extension("master_loop", SOURCE, flags=FLAGS, module="_master_loop",
                               fallback="the multi-rate plan takes its Python loop")
        _TICK = getattr(mod, "tick", None)
    return _TICK


def _module():
    """The extension module of :func:`tick_function` (a built-in function's
    ``__self__``), or None."""
    return getattr(tick_function(), "__self__", None)


def ticks_function():
    """``ticks(entries, shift, end, stride, j, tabc, ctx, master, deadline)`` of
    master_loop.c (a repeated segment of the plan's ticks in one call: the loop of
    :meth:`~onorbit_cosim.cosim.master.Master._run_planned`), or None with
    :func:`tick_function`."""
    return getattr(_module(), "ticks", None)


class OcGate(ctypes.Structure):
    """``oc_gate`` of master_loop.c, the ``ctx`` of its ``gate_step``: a C step
    ``int fn(void *arg, double h)`` (0: made) and the code of its last call."""

    _fields_ = [("fn", ctypes.c_void_p), ("arg", ctypes.c_void_p), ("err", ctypes.c_longlong)]


def helper(name: str) -> int | None:
    """The address of a native step of master_loop.c (``"skip_before"``: 1 while ``t`` is
    below the double at ``ctx``, else -2; ``"gate_step"``: an :class:`OcGate`'s step;
    ``"frame_wait"``: 1 while the frame time at ``ctx[0]`` equals the last frame at
    ``ctx[2]``, the detection flag at ``ctx[1]`` is <= 0.5 or the frame time < 0), or None
    with :func:`tick_function`."""
    helpers = getattr(_module(), "helpers", None)
    return None if helpers is None else helpers()[name]
