"""An FMU's co-simulation step in one call from Python: the C helper ``fmu_step.c``.

:class:`~onorbit_cosim.cosim.fmu.FmuSlave` crosses from Python into C once per step on its
common path: ``oc_fmu_step(plan)`` makes every ``fmi?Set*`` call, the ``fmi?DoStep``
and every ``fmi?Get*`` call of a plan built once per instance (:func:`build_plans`: the
FMU's function pointers, the instance, the value-reference and value buffers of its
:class:`~onorbit_cosim.cosim.fmu_buffers.TypedBuffer` objects), the same calls with the same
arguments in the same order as the Python path. It stops at the first call returning more
than Warning, or after an FMI 3 ``fmi3DoStep`` that set a flag (event, terminate, early
return), and Python finishes that step as it would have. A bare ctypes call costs about as
much as the FMU's work on a small FMU (1-1.5 us on a loaded machine), so one call instead of
three (set, doStep, get) is most of a step's cost that Python can save.
``oc_fmu_update(plan)`` makes a plan's sets and then its gets, without a doStep: FmuSlave's
``update_outputs`` (direct feedthrough), on a third plan whose sets are the value sets only
(``update_outputs`` does not call ``fmi2SetRealInputDerivatives``). Held outputs: each value
set copies the bytes it passed into a buffer of its own (``oc_call.last``) and the plans
share one flag per instance (``oc_plan.fresh``), set by a complete step that set no input
derivative and by a complete update, cleared at the start of every step and update and, by
FmuSlave, at every FMI call outside the plans; ``oc_fmu_update`` with the flag set and every
value buffer bitwise its copy makes no call (the outputs in the buffers are those of these
inputs: see :meth:`FmuSlave.update_outputs <onorbit_cosim.cosim.fmu.FmuSlave.update_outputs>`
for why that is FMI-conformant). The Gauss-Seidel master's ``update_outputs(t + h)`` right
after a feedthrough slave's step is such a call.

Buffers whose values the ports hold in another type (FMI 2 Integer / Boolean, FMI 3 types
other than Float64 / Int64 / UInt64) take the plan too: FmuSlave runs their set converters
before the call into C and their get converters after it (only the gets that were made,
when one failed); String and Binary buffers keep the Python path.

FmuSlave calls the two C functions through built-in functions of a CPython extension
module, ``_oc_fmu_step`` (:func:`builtin_functions`: ``fmu_step.c`` with ``Python.h`` and a
few lines of glue taking the plan's address as an int), which spares ctypes' argument and
result conversion: a SimpleOrbit step 2.7 / 3.0 us instead of 3.4 / 3.8 us through ctypes
(FMI 2 / 3), a Perturbation ``update_outputs`` with held inputs 0.8 / 1.2 us instead of
1.3 / 2.0 us (benchmarks/bench_native_fmus.py, both entries timed alternately in one
process, load 1.0-1.2). Where the extension cannot be built (no ``Python.h``) it calls
them through ctypes (:func:`library`): the same calls, the same results.

Both are compiled once per machine by the engine's one builder,
:mod:`onorbit_cosim.cosim.cbuild` (``cbuild.library("fmu_step", SOURCE)`` and
``cbuild.extension("_oc_fmu_step", ...)``: the machine's C compiler, ``fmu_step_<hash>.so``
/ ``_oc_fmu_step_<hash><EXT_SUFFIX>`` in the cache folder, the hash covering the source, the
compiler and the flags, stored atomically). Without a compiler, with
``ONORBIT_COSIM_NO_COMPILE=1``, or if the compilation fails (a message on stderr), both are
None and FmuSlave keeps its Python path (three ctypes calls per step, the same results).
"""

from __future__ import annotations

import ctypes
import sys
from pathlib import Path

from . import cbuild

SOURCE = Path(__file__).with_name("fmu_step.c")

#: kinds of a call (``oc_call.kind``)
FMI2, FMI3, FMI2_DER = 0, 1, 2


class OcCall(ctypes.Structure):
    """``oc_call`` of fmu_step.c: one ``fmi?Set*`` / ``fmi?Get*`` call."""

    _fields_ = [("fn", ctypes.c_void_p), ("kind", ctypes.c_longlong),
                ("vr", ctypes.c_void_p), ("n_vr", ctypes.c_size_t),
                ("values", ctypes.c_void_p), ("n_values", ctypes.c_size_t),
                ("order", ctypes.c_void_p), ("last", ctypes.c_void_p),
                ("n_bytes", ctypes.c_size_t)]


class OcNative(ctypes.Structure):
    """``oc_native`` of fmu_step.c: what ``oc_native_step`` / ``oc_native_update`` (the
    master's compiled tick) need of an FmuSlave."""

    _fields_ = [("step", ctypes.c_void_p), ("update", ctypes.c_void_p),
                ("times", ctypes.c_void_p), ("clock", ctypes.c_void_p),
                ("n_logged", ctypes.c_void_p), ("since", ctypes.c_longlong)]


class OcPlan(ctypes.Structure):
    """``oc_plan`` of fmu_step.c: one step's calls; ``stop_index`` / ``stop_status`` say
    where a step stopped (set ``i``; ``n_set``: the doStep; ``n_set + 1 + j``: get ``j``)."""

    _fields_ = [("instance", ctypes.c_void_p), ("do_step", ctypes.c_void_p),
                ("fmi3", ctypes.c_longlong), ("no_prior", ctypes.c_longlong),
                ("flags", ctypes.c_void_p), ("last_time", ctypes.c_void_p),
                ("set", ctypes.c_void_p), ("n_set", ctypes.c_size_t),
                ("get", ctypes.c_void_p), ("n_get", ctypes.c_size_t),
                ("times", ctypes.c_void_p),
                ("stop_index", ctypes.c_longlong), ("stop_status", ctypes.c_longlong),
                ("fresh", ctypes.c_void_p), ("held", ctypes.c_longlong)]


#: The CPython built-in entry points (``step(address)`` / ``update(address)``: the plan's
#: address as an int) around the same two C functions, :data:`SOURCE` compiled into the
#: extension module ``_oc_fmu_step``: a call costs no ctypes argument conversion. Like the
#: ctypes functions they release the GIL for the plan's FMI calls and return the C result.
_EXT_GLUE = r"""
static PyObject *ext_call(PyObject *arg, int (*fn)(oc_plan *)) {
    oc_plan *p = (oc_plan *)PyLong_AsVoidPtr(arg);
    int r;
    if (p == NULL) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "_oc_fmu_step: the plan's address is 0");
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS
    r = fn(p);
    Py_END_ALLOW_THREADS
    return PyLong_FromLong(r);
}

static PyObject *ext_step(PyObject *self, PyObject *arg) {
    (void)self;
    return ext_call(arg, oc_fmu_step);
}

static PyObject *ext_update(PyObject *self, PyObject *arg) {
    (void)self;
    return ext_call(arg, oc_fmu_update);
}

static PyObject *ext_native(PyObject *self, PyObject *unused) {
    (void)self; (void)unused;
    return Py_BuildValue("(NN)", PyLong_FromVoidPtr((void *)oc_native_step),
                         PyLong_FromVoidPtr((void *)oc_native_update));
}

static PyMethodDef ext_methods[] = {
    {"step", ext_step, METH_O, "oc_fmu_step(plan at this address)"},
    {"update", ext_update, METH_O, "oc_fmu_update(plan at this address)"},
    {"native", ext_native, METH_NOARGS, "the addresses of oc_native_step, oc_native_update"},
    {NULL, NULL, 0, NULL}
};

static struct PyModuleDef ext_module = {
    PyModuleDef_HEAD_INIT, "_oc_fmu_step", "fmu_step.c's oc_fmu_step / oc_fmu_update",
    -1, ext_methods
};

PyMODINIT_FUNC PyInit__oc_fmu_step(void) { return PyModule_Create(&ext_module); }
"""

#: whether FmuSlave calls its plans through the built-in entry points
#: (:func:`builtin_functions`) where they can be built; False: through ctypes
#: (:func:`library`; the tests run both)
builtin = True


def builtin_functions():
    """(``step``, ``update``): ``oc_fmu_step`` / ``oc_fmu_update`` as built-in functions of
    the extension module ``_oc_fmu_step`` (:data:`SOURCE` with ``Python.h`` and a few lines
    of glue, built by :func:`cbuild.extension <onorbit_cosim.cosim.cbuild.extension>`),
    taking the plan's address as an int; None where the extension cannot be had (no
    compiler or ``Python.h``, ``ONORBIT_COSIM_NO_COMPILE``; a failure is printed on stderr)
    or :data:`builtin` is false: FmuSlave then takes the ctypes functions (:func:`library`).
    """
    fns = builtin_and_native()
    return None if fns is None else fns[:2]


def builtin_and_native():
    """(``step``, ``update``, (the address of ``oc_native_step(ctx, t, h)``, that of
    ``oc_native_update(ctx, t)``)): :func:`builtin_functions` and the two C functions of
    the same extension module that the master's compiled tick calls
    (:meth:`FmuSlave.native_calls <onorbit_cosim.cosim.fmu.FmuSlave.native_calls>`), from
    one look-up of the module (cbuild hashes the source to find it: about a millisecond);
    None as :func:`builtin_functions`."""
    mod = _extension()
    return None if mod is None else (mod.step, mod.update, mod.native())


def _extension():
    """The extension module ``_oc_fmu_step`` (built once per machine, loaded once per
    process by cbuild), or None."""
    if not builtin:
        return None
    try:
        text = SOURCE.read_text()
    except OSError:
        return None
    return cbuild.extension("_oc_fmu_step",
                            "#define PY_SSIZE_T_CLEAN\n#include <Python.h>\n" + text
                            + _EXT_GLUE, fallback="FMU steps call fmu_step.c through ctypes")


_UNSET = object()
_LIB = _UNSET  # the loaded library (None: not available), once per process
_UPDATE = None  # its oc_fmu_update

def library():
    """The step function ``oc_fmu_step`` (a ctypes function: returns 0 when every call of
    the plan was made, 1 when it stopped), compiled on first use; None without a compiler,
    with ``ONORBIT_COSIM_NO_COMPILE``, without ``cbuild.build_settings`` or when compiling
    fails (a message on stderr); :func:`cbuild.reason("fmu_step")
    <onorbit_cosim.cosim.cbuild.reason>` says why."""
    global _LIB, _UPDATE
    if _LIB is not _UNSET:
        return _LIB
    _LIB = None
    dll = cbuild.library("fmu_step", SOURCE, fallback="FMU steps take the Python path "
                         "(three ctypes calls per step)")
    if dll is None:
        return None
    try:
        fn, update = dll.oc_fmu_step, dll.oc_fmu_update
    except AttributeError as e:
        print(f"onorbit_cosim: FMU steps take the Python path (three ctypes calls per "
              f"step): {e}", file=sys.stderr)
        return None
    fn.restype = update.restype = ctypes.c_int
    _UPDATE = update
    _LIB = fn
    return fn


def update_function():
    """``oc_fmu_update`` (sets, then gets; 0 when every call was made, 1 when it stopped,
    2 when no call was needed: held outputs), or None where :func:`library` is None."""
    return _UPDATE if library() is not None else None


def _calls(specs, keep: list | None = None) -> ctypes.Array:
    """An ``oc_call`` array of (function, kind, vr, n_vr, values, n_values, order);
    ``keep``: a list, the value sets (not the derivatives) get a ``last`` buffer of their
    values' size, appended to it."""
    arr = (OcCall * max(1, len(specs)))()
    for c, (fn, kind, vr, n_vr, values, n_values, order) in zip(arr, specs, strict=False):
        c.fn = ctypes.cast(fn, ctypes.c_void_p).value
        c.kind = kind
        c.vr = ctypes.addressof(vr)
        c.n_vr = n_vr
        c.values = ctypes.addressof(values)
        c.n_values = n_values
        c.order = ctypes.addressof(order) if order is not None else None
        if keep is not None and kind != FMI2_DER:
            last = (ctypes.c_char * max(1, ctypes.sizeof(values)))()
            keep.append(last)
            c.last, c.n_bytes = ctypes.addressof(last), ctypes.sizeof(values)
    return arr


def build_plans(instance: ctypes.c_void_p, do_step, fmi3: bool, sets, gets,
                flags=None, last_time=None, fresh: ctypes.c_longlong | None = None
                ) -> tuple[ctypes.Array, tuple[OcPlan, OcPlan, OcPlan], tuple]:
    """(``times``, the three plans, the memory they point to) of one instance: ``times`` the
    two doubles (t, h) that the step plans read; the step plans for
    ``noSetFMUStatePriorToCurrentPoint`` false, true, and the plan of ``oc_fmu_update``
    (the same arrays, its sets without the input derivatives); keep the memory alive as
    long as the plans. ``sets`` / ``gets``: (C function, kind, vr array, n_vr, values
    array, n_values, order array or None), in call order (input derivatives last);
    ``flags``: FMI 3, the ctypes object of the three flag bytes; ``last_time``: FMI 3, the
    ``c_double`` of ``lastSuccessfulTime``; ``fresh``: the ``c_longlong`` flag of held
    outputs (``oc_fmu_update`` makes no call while it is set and the inputs are bitwise
    those of the last sets; whoever makes another FMI call on the instance clears it), or
    None: no flag, no copy of the inputs, every ``oc_fmu_update`` makes its calls."""
    lasts: list | None = [] if fresh is not None else None
    set_arr, get_arr = _calls(sets, lasts), _calls(gets)
    times = (ctypes.c_double * 2)()
    plans = []
    n_values = sum(1 for c in sets if c[1] != FMI2_DER)  # the derivatives come last
    for no_prior in (False, True, None):
        p = OcPlan()
        p.instance = instance.value
        p.do_step = ctypes.cast(do_step, ctypes.c_void_p).value
        p.fmi3 = int(fmi3)
        p.no_prior = int(bool(no_prior))
        p.flags = ctypes.addressof(flags) if flags is not None else None
        p.last_time = ctypes.addressof(last_time) if last_time is not None else None
        p.set = ctypes.addressof(set_arr)
        p.n_set = len(sets) if no_prior is not None else n_values
        p.get, p.n_get = ctypes.addressof(get_arr), len(gets)
        p.times = ctypes.addressof(times)
        p.stop_index = p.stop_status = -1
        p.fresh = ctypes.addressof(fresh) if fresh is not None else None
        p.held = int(p.n_set == n_values)
        plans.append(p)
    return times, (plans[0], plans[1], plans[2]), (set_arr, get_arr, list(sets), list(gets),
                                                   lasts, fresh)
