"""A C-level call of a generated CasADi function, for the slaves that call one every step.

ctypes calls :class:`~onorbit_cosim.symbolic.codegen.CompiledFunction`'s generated code in
about 1.3 us on a warm cache, but in a co-simulation run the other slaves (DART, OpenCV,
the master) evict ctypes' own code and data (argument conversion, libffi) between two
calls of a slave, and the call then costs several microseconds more (in
``humanoid-visual-servoing``: the planner's 17 kB quintic costs 8-10 us per call through
ctypes there, 1.3 us alone). :func:`caller` returns instead an object of a small CPython
extension (:data:`SOURCE`, compiled on first use with the machine's C compiler into the
cache folder of the generated code, ``ONORBIT_COSIM_CACHE``) that calls the function
pointer with its ready arguments: the same machine code on the same buffers, so the same
numbers. Without a C compiler, without Python's headers, with ``ONORBIT_COSIM_NO_COMPILE``
or when compiling fails, :func:`caller` returns None and the caller keeps the ctypes call.

Tests against independent truths:

- CasADi's own virtual machine:
  ``tests/control/test_controller_slave.py::test_fast_caller_equals_casadi``
"""

from __future__ import annotations

import ctypes

import numpy as np

from onorbit_cosim.cosim import cbuild

#: the extension: ``Caller(fn, arg, res, iw, w, keep[, watch, nbytes])`` (addresses;
#: ``keep`` is held so that the library and the buffers behind the addresses outlive the
#: object); calling it with no arguments returns ``fn(arg, res, iw, w, 0)``, the generated
#: code's status. With a ``watch`` buffer of ``nbytes`` bytes (the function's inputs), a
#: call whose watched bytes equal those of its last successful evaluation returns 0 without
#: evaluating (the outputs are still those of these very inputs), else it evaluates and
#: returns 1, or -1 if the function failed; ``invalidate()`` forces the next evaluation
#: (an input outside the watched bytes changed). With ``mode`` 1 the watched bytes guard
#: the call instead: a call whose watched bytes differ from those last ``accept()``-ed
#: returns 2 without evaluating (the caller re-plans, accepts, calls again), else it
#: evaluates and returns 0, or -1 if the function failed. With a ``tslot`` address the
#: call takes one float, written there first (the function's time input).
SOURCE = r"""
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

typedef long long oc_int;
typedef int (*oc_fn)(const double **, double **, oc_int *, double *, int);

typedef struct {
    PyObject_HEAD
    vectorcallfunc vectorcall;
    oc_fn fn;
    const double **arg;
    double **res;
    oc_int *iw;
    double *w;
    const char *watch;
    char *saved;
    Py_ssize_t nbytes;
    int valid;
    int mode;
    double *tslot;
    PyObject *keep;
} Caller;

/* a memo's call (watch buffer, mode 0): 0 the outputs are those of the watched bytes, 1
 * evaluated, -1 the function failed */
static int caller_memo(Caller *c) {
    if (c->valid && memcmp(c->watch, c->saved, (size_t)c->nbytes) == 0)
        return 0;
    if (c->fn(c->arg, c->res, c->iw, c->w, 0) != 0) {
        c->valid = 0;
        return -1;
    }
    memcpy(c->saved, c->watch, (size_t)c->nbytes);
    c->valid = 1;
    return 1;
}

/* a guarded call (mode 1, a time slot): 2 when the watched bytes differ from those last
 * accepted (nothing evaluated), else t into the slot and 0, or -1 if the function failed */
static int caller_guard(Caller *c, double t) {
    if (!c->valid || memcmp(c->watch, c->saved, (size_t)c->nbytes) != 0)
        return 2;
    if (c->tslot != NULL)
        *c->tslot = t;
    return c->fn(c->arg, c->res, c->iw, c->w, 0) != 0 ? -1 : 0;
}

static PyObject *caller_call(PyObject *self, PyObject *const *args, size_t nargsf,
                             PyObject *kwnames) {
    Caller *c = (Caller *)self;
    Py_ssize_t n = PyVectorcall_NARGS(nargsf);
    if (n != (c->tslot != NULL) || kwnames != NULL) {
        PyErr_SetString(PyExc_TypeError, c->tslot != NULL ? "the caller takes one float (t)"
                        : "a generated function's caller takes no arguments");
        return NULL;
    }
    if (c->mode == 1) {
        double t = 0.0;
        if (c->tslot != NULL) {
            t = PyFloat_AsDouble(args[0]);
            if (t == -1.0 && PyErr_Occurred()) return NULL;
        }
        return PyLong_FromLong(caller_guard(c, t));
    }
    if (c->tslot != NULL) {
        double t = PyFloat_AsDouble(args[0]);
        if (t == -1.0 && PyErr_Occurred()) return NULL;
        *c->tslot = t;
    }
    if (c->nbytes == 0 || c->mode == 1)
        return PyLong_FromLong(c->fn(c->arg, c->res, c->iw, c->w, 0) != 0 ? -1 : 0);
    return PyLong_FromLong(caller_memo(c));
}

/* A controller's law as the master's compiled ticks call it (native steps: operations 12
 * and 13 of master_loop.c; ControllerSlave.native_calls): 1 when the memo found the
 * outputs those of the inputs, or evaluated with a non-zero desired quaternion; -2 when
 * Python must finish (the controller's version changed, the law failed or the desired
 * quaternion is zero: ControllerSlave's continuation reads status). */
typedef struct {
    Caller *caller;           /* the memo (a watch buffer, mode 0) */
    const long long *version; /* the controller's version (its buffer) */
    long long seen;           /* the version the memo's outputs belong to */
    const double *quat;       /* the desired quaternion (4) */
    long long status;         /* out: the memo's last status */
} oc_law;

static int law_native(oc_law *x) {
    if (*x->version != x->seen)
        return -2;
    const int st = caller_memo(x->caller);
    x->status = st;
    if (st == 0 || (st == 1 && (x->quat[0] != 0.0 || x->quat[1] != 0.0
                                || x->quat[2] != 0.0 || x->quat[3] != 0.0)))
        return 1;
    return -2;
}

static int law_step(void *ctx, double t, double h) {
    (void)t;
    (void)h;
    return law_native((oc_law *)ctx);
}

static int law_update(void *ctx, double t) {
    (void)t;
    return law_native((oc_law *)ctx);
}

/* The Cartesian planner's step as the master's compiled ticks call it
 * (PlannerSlave.native_calls): the guarded closed form at t + h, the outputs' time into
 * t_out; 1, or -2 where Python must finish (a new goal to re-plan to, a failure: the
 * slave's do_step from the start). */
typedef struct {
    Caller *caller;  /* the guarded closed form (mode 1, the time slot) */
    double *t_out;   /* PlannerSlave._t_out */
} oc_planner;

static int planner_step(void *ctx, double t, double h) {
    oc_planner *x = (oc_planner *)ctx;
    const double t1 = t + h;
    if (caller_guard(x->caller, t1) != 0)
        return -2;
    *x->t_out = t1;
    return 1;
}

static PyObject *native_law(PyObject *self, PyObject *unused) {
    return Py_BuildValue("(NNN)", PyLong_FromVoidPtr((void *)law_step),
                         PyLong_FromVoidPtr((void *)law_update),
                         PyLong_FromVoidPtr((void *)planner_step));
}

static PyObject *caller_invalidate(PyObject *self, PyObject *unused) {
    ((Caller *)self)->valid = 0;
    Py_RETURN_NONE;
}

static PyObject *caller_accept(PyObject *self, PyObject *unused) {
    Caller *c = (Caller *)self;
    if (c->nbytes > 0) {
        memcpy(c->saved, c->watch, (size_t)c->nbytes);
        c->valid = 1;
    }
    Py_RETURN_NONE;
}

static PyMethodDef caller_methods[] = {
    {"invalidate", caller_invalidate, METH_NOARGS, "evaluate (or refuse) at the next call"},
    {"accept", caller_accept, METH_NOARGS, "the watched bytes as they are now pass"},
    {NULL, NULL, 0, NULL},
};

static PyObject *caller_new(PyTypeObject *type, PyObject *args, PyObject *kw) {
    unsigned long long fn, arg, res, iw, w, watch = 0, tslot = 0;
    Py_ssize_t nbytes = 0;
    int mode = 0;
    PyObject *keep;
    if (!PyArg_ParseTuple(args, "KKKKKO|KniK", &fn, &arg, &res, &iw, &w, &keep, &watch,
                          &nbytes, &mode, &tslot))
        return NULL;
    if (!fn || !arg || !res || nbytes < 0 || (nbytes > 0 && !watch)
            || (mode == 1 && nbytes == 0) || mode < 0 || mode > 1) {
        PyErr_SetString(PyExc_ValueError, "null function, argument array or watch buffer");
        return NULL;
    }
    Caller *c = (Caller *)type->tp_alloc(type, 0);
    if (c == NULL) return NULL;
    c->saved = NULL;
    c->keep = NULL;
    if (nbytes > 0) {
        c->saved = PyMem_Malloc((size_t)nbytes);
        if (c->saved == NULL) {
            Py_DECREF(c);
            return PyErr_NoMemory();
        }
    }
    c->watch = (const char *)(uintptr_t)watch;
    c->nbytes = nbytes;
    c->valid = 0;
    c->mode = mode;
    c->tslot = (double *)(uintptr_t)tslot;
    c->vectorcall = caller_call;
    c->fn = (oc_fn)(uintptr_t)fn;
    c->arg = (const double **)(uintptr_t)arg;
    c->res = (double **)(uintptr_t)res;
    c->iw = (oc_int *)(uintptr_t)iw;
    c->w = (double *)(uintptr_t)w;
    Py_INCREF(keep);
    c->keep = keep;
    return (PyObject *)c;
}

static void caller_dealloc(PyObject *self) {
    PyMem_Free(((Caller *)self)->saved);
    Py_XDECREF(((Caller *)self)->keep);
    Py_TYPE(self)->tp_free(self);
}

static PyTypeObject CallerType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "_oc_fastcall.Caller",
    .tp_basicsize = sizeof(Caller),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_VECTORCALL,
    .tp_doc = "fn(arg, res, iw, w, 0) of a generated CasADi function, called with no "
              "arguments",
    .tp_new = caller_new,
    .tp_methods = caller_methods,
    .tp_dealloc = caller_dealloc,
    .tp_vectorcall_offset = offsetof(Caller, vectorcall),
    .tp_call = PyVectorcall_Call,
};

static PyMethodDef module_methods[] = {
    {"native_law", native_law, METH_NOARGS,
     "the addresses of law_step, law_update, planner_step"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_oc_fastcall", NULL, -1,
                                    module_methods};

PyMODINIT_FUNC PyInit__oc_fastcall(void) {
    if (PyType_Ready(&CallerType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    Py_INCREF(&CallerType);
    if (PyModule_AddObject(m, "Caller", (PyObject *)&CallerType) < 0) {
        Py_DECREF(&CallerType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
"""

_UNSET = object()
_MODULE = _UNSET


def module():
    """The extension module (compiled on first use into the cache folder of the generated
    code by :func:`onorbit_cosim.cosim.cbuild.extension`), None where it cannot be had (a
    message on stderr when compiling or loading failed; ``cbuild.reason("_oc_fastcall")``
    says why)."""
    global _MODULE
    if _MODULE is _UNSET:
        _MODULE = cbuild.extension("_oc_fastcall", SOURCE,
                                   fallback="generated functions are called through ctypes")
    return _MODULE


def caller(f, watch: np.ndarray | None = None):
    """A callable without arguments evaluating the compiled function ``f`` (a
    :class:`~onorbit_cosim.symbolic.codegen.CompiledFunction`) on its current buffers
    and returning its status (0: success), or None (``f`` not compiled, or no extension).
    It stays valid across ``f.bind`` (the pointer arrays stay, their entries change).

    With ``watch`` (a contiguous array holding ``f``'s changing inputs) the call evaluates
    only when the bytes of ``watch`` differ from those of its last successful evaluation
    (not ``==``, which equates 0.0 and -0.0) and returns 1 (evaluated), 0 (the outputs
    already belong to these inputs) or -1 (the function failed); ``invalidate()`` forces
    the next evaluation. :class:`Memo` is the same in Python."""
    if not f.info.get("compiled"):
        return None
    mod = module()
    if mod is None:
        return None
    extra = ()
    if watch is not None:
        if not (isinstance(watch, np.ndarray) and watch.flags.c_contiguous and watch.size):
            raise ValueError("watch must be a non-empty contiguous array")
        extra = (watch.ctypes.data, watch.nbytes)
    return mod.Caller(ctypes.cast(f._fn, ctypes.c_void_p).value, ctypes.addressof(f._arg),
                      ctypes.addressof(f._res), f._iw.ctypes.data, f._w.ctypes.data,
                      (f, watch), *extra)


class OcLaw(ctypes.Structure):
    """``oc_law`` of :data:`SOURCE`: what ``law_step`` / ``law_update`` (the master's
    compiled ticks) need of a controller slave."""

    _fields_ = [("caller", ctypes.c_void_p), ("version", ctypes.c_void_p),
                ("seen", ctypes.c_longlong), ("quat", ctypes.c_void_p),
                ("status", ctypes.c_longlong)]


class OcPlanner(ctypes.Structure):
    """``oc_planner`` of :data:`SOURCE`: the ``ctx`` of ``planner_step``."""

    _fields_ = [("caller", ctypes.c_void_p), ("t_out", ctypes.c_void_p)]


def native_law() -> tuple[int, int, int] | None:
    """The addresses of the extension's ``law_step(ctx, t, h)`` and ``law_update(ctx, t)``
    (an :class:`OcLaw` as ``ctx``) and ``planner_step(ctx, t, h)`` (an
    :class:`OcPlanner`), or None without the extension."""
    mod = module()
    return None if mod is None else mod.native_law()


def guarded_caller(f, watch: np.ndarray, tslot: np.ndarray):
    """A callable ``call(t)`` for the compiled function ``f`` whose time input is the
    one-element array ``tslot``, guarded by the bytes of ``watch`` (an input that, when it
    changes, needs the caller's attention first, e.g. a goal to re-plan to): it returns 2
    without evaluating when those bytes differ from the ones last ``accept()``-ed (or
    after ``invalidate()``), else writes ``t`` into ``tslot``, evaluates and returns 0 (-1
    if the function failed). None where :func:`caller` is None; :class:`Guard` is the same
    in Python."""
    if not f.info.get("compiled"):
        return None
    mod = module()
    if mod is None:
        return None
    if not (isinstance(watch, np.ndarray) and watch.flags.c_contiguous and watch.size):
        raise ValueError("watch must be a non-empty contiguous array")
    if not (isinstance(tslot, np.ndarray) and tslot.dtype == np.float64 and tslot.size == 1):
        raise ValueError("tslot must be a float64 array of one element")
    return mod.Caller(ctypes.cast(f._fn, ctypes.c_void_p).value, ctypes.addressof(f._arg),
                      ctypes.addressof(f._res), f._iw.ctypes.data, f._w.ctypes.data,
                      (f, watch, tslot), watch.ctypes.data, watch.nbytes, 1,
                      tslot.ctypes.data)


class Guard:
    """:func:`guarded_caller` in Python: ``call`` evaluates and returns the status."""

    __slots__ = ("call", "watch", "tslot", "key")

    def __init__(self, call, watch: np.ndarray, tslot: np.ndarray):
        self.call, self.watch, self.tslot, self.key = call, watch, tslot, None

    def __call__(self, t: float) -> int:
        if self.watch.tobytes() != self.key:
            return 2
        self.tslot[0] = t
        return -1 if self.call() else 0

    def accept(self) -> None:
        self.key = self.watch.tobytes()

    def invalidate(self) -> None:
        self.key = None


class Memo:
    """:func:`caller` with a ``watch`` buffer, in Python (where the extension is not
    there): ``call`` evaluates and returns the status (0: success); the bytes of ``watch``
    decide."""

    __slots__ = ("call", "watch", "key")

    def __init__(self, call, watch: np.ndarray):
        self.call, self.watch, self.key = call, watch, None

    def __call__(self) -> int:
        key = self.watch.tobytes()
        if key == self.key:
            return 0
        if self.call():
            self.key = None
            return -1
        self.key = key
        return 1

    def invalidate(self) -> None:
        self.key = None
