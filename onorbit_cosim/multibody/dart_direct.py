"""One RKMK4 step of DART skeletons in one C call: DART's own functions, without dartpy.

Why: through dartpy every call of an RK4 stage converts its vector between numpy and Eigen
(``setPositions``, ``setVelocities``: numpy -> a new ``Eigen::VectorXd``;
``getAccelerations``: a new ``VectorXd`` -> a new numpy array), about 2.5 us each on this
machine class, against a few us of forward dynamics for a small skeleton: the conversions,
not the dynamics, were most of "DART's own calls" of a step (issue 16). Here a small C
driver (:data:`_SOURCE`, compiled once into the cache folder of the generated CasADi code
by :mod:`onorbit_cosim.cosim.cbuild`) does what
:meth:`~onorbit_cosim.multibody.integrators.RK4Lie.step_many` does from Python, in the same
order, on the same buffers: per skeleton read the state, ``setForces``, forward
dynamics, read the accelerations; per stage the generated stage function (through its
CasADi entry point), then per skeleton ``setPositions``, ``setVelocities``,
``computeForwardDynamics`` and the accelerations; the final combination; the new state
into the skeletons. Bound by the slave, the same call also does what the slave did around
the step from Python: before it, the prescribed joint accelerations (``setCommand``) and
the generalised force (the gathered wrenches, and ``J^T w`` through the very BLAS call
numpy's ``dot`` makes, used only if it gives numpy's numbers bit for bit at set-up); after
it, the compiled output function, the copies of the base and joint outputs and the
Jacobian entries the output function gives (the constant ones are in place already:
compiled_outputs.py). The slave's whole common ``do_step`` is one call,
``onorbit_do_step`` (:meth:`DirectStep.set_gate`), which tests the conditions of that path
itself (the Jacobians valid, no input derivative, one sub-step: else it does nothing and
the slave takes the step from Python), sets the step coefficients when ``h`` changes and
tests the new state for finite values; it is called as a Python built-in function
(:data:`_PY_SOURCE`, compiled against the interpreter's ``Python.h``; through ctypes where
that cannot be built), so a step costs no Python frame and no ctypes conversion. The
functions called are DART's own, the ones dartpy's bindings call
(``MetaSkeleton::setPositions(const Eigen::VectorXd&)`` and so on), so the numbers are the
same to the last bit: checked against dartpy's own calls by
``tests/multibody/test_integrators.py::test_direct_step_equals_dartpy_calls``.

How the driver reaches DART: dartpy's extension exports DART's C++ symbols; their
addresses are looked up by (Itanium-ABI mangled) name in the loaded extension
(``RTLD_NOLOAD``: the very library dartpy runs) and called as C functions whose first
argument is the object (how a non-virtual member function is compiled). An
``Eigen::VectorXd`` argument is a ``{double *data; ptrdiff_t rows}`` pair (Eigen's dynamic
vector storage) pointing into our numpy buffer. The ``Skeleton*`` is the value pointer of
the pybind11 instance; before it is used it is checked against everything that can be
checked without following a bad pointer: pybind11's simple layout (the value pointer equals
the stored ``shared_ptr``'s), the object's vtable (its type_info is DART's ``Skeleton``'s,
offset to top 0), the ``MetaSkeleton`` base's offset read from that type_info (a
``__vmi_class_type_info``, recognised by its own vtable, listing the bases), the number
of dofs and the state read back through the driver against dartpy's. Any mismatch (another
dartpy build, another binding library, no C compiler, ``ONORBIT_COSIM_DART_DIRECT=0``):
:func:`direct_step` returns None and the integrator keeps dartpy's calls.
"""

from __future__ import annotations

import ctypes
import os
from ctypes import c_char_p, c_size_t, c_ssize_t, c_uint32, c_void_p
from pathlib import Path

import numpy as np

from onorbit_cosim.cosim import cbuild

_SOURCE = r"""
/* onorbit_cosim/multibody/dart_direct.py: one RKMK4 step of DART skeletons. */
#include <math.h>
#include <stddef.h>
#include <time.h>

/* Optional timing of the stages (benchmarks/bench_visual_servoing.py, off by default): the
   CPU time of this thread from the first read of the state to the last set of the step,
   i.e. DART's functions and the generated stage arithmetic (what the benchmark's floor
   counts), summed over the steps made while it is on. */
static int timing_on = 0;
static long long timing_ns = 0, timing_steps = 0;
void onorbit_timing(int on) { timing_on = on; }
long long onorbit_timing_ns(void) { return timing_ns; }
long long onorbit_timing_steps(void) { return timing_steps; }
static long long thread_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

typedef struct { double *data; ptrdiff_t rows; } vecxd;  /* Eigen::VectorXd */
typedef void (*set_vec_fn)(void *self, const vecxd *v);  /* MetaSkeleton::setX(VectorXd) */
typedef void (*void_fn)(void *self);                      /* Skeleton::computeForwardDynamics */
typedef double (*dof_get_fn)(const void *dof);            /* DegreeOfFreedom::getX() const */
typedef int (*casadi_fn)(const double **arg, double **res, long long *iw, double *w, int mem);

typedef size_t (*size_fn)(const void *self);              /* Skeleton::getNumDofs */
typedef void (*dof_set_fn)(void *dof, double value);      /* DegreeOfFreedom::setCommand */

typedef struct {
    set_vec_fn set_positions, set_velocities, set_forces;
    void_fn forward_dynamics;
    dof_get_fn get_position, get_velocity, get_acceleration;
    size_fn num_dofs;
    dof_set_fn set_command;
} dart_api;

typedef struct {
    casadi_fn f; const double **arg; double **res; long long *iw; double *w;
} gen_call;

typedef struct {
    void *skel, *meta;       /* the Skeleton, the same object as MetaSkeleton */
    const void **dofs;       /* DegreeOfFreedom of each coordinate */
    ptrdiff_t n;
    double *x0, *v0, *xs, *vs, *a[4], *x, *v;
    double *tau;             /* generalised force, NULL: the skeleton's own */
    const double *cmd;       /* commands of dofs cmd0 .. cmd0 + ncmd - 1 (before the step) */
    ptrdiff_t cmd0, ncmd;
} skel_item;

static void read_dofs(dof_get_fn get, const void **dofs, ptrdiff_t n, double *out) {
    for (ptrdiff_t i = 0; i < n; ++i) out[i] = get(dofs[i]);
}

static void set_vec(set_vec_fn set, void *meta, double *data, ptrdiff_t n) {
    vecxd v = {data, n};
    set(meta, &v);
}

/* fill a (n) from the skeleton's state after setting x, v (NULL: keep) */
static void stage(const dart_api *api, skel_item *it, double *x, double *v, double *a) {
    if (x) set_vec(api->set_positions, it->meta, x, it->n);
    if (v) set_vec(api->set_velocities, it->meta, v, it->n);
    api->forward_dynamics(it->skel);
    read_dofs(api->get_acceleration, it->dofs, it->n, a);
}

static int gen(const gen_call *c) { return c->f(c->arg, c->res, c->iw, c->w, 0); }

/* before the step, per skeleton, the generalised force of slave.py's _generalised_force:
   w[i] = src[idx[i]] (the link wrenches, then the base wrench), w[0:6] += w[l6:l6+6] (the
   base wrench on the root's), F = J^T w by numpy's own BLAS call (cblas_dgemv as numpy's
   dot calls it, F zeroed first as numpy does), F[6 + i] += jt[i] */
typedef void (*dgemv_fn)(int order, int trans, long long m, long long n, double alpha,
                         const double *a, long long lda, const double *x, long long incx,
                         double beta, double *y, long long incy);

typedef struct {
    const double *src; const ptrdiff_t *idx; ptrdiff_t m; double *w; ptrdiff_t l6;
    const double *J; ptrdiff_t ndof; double *F; const double *jt; ptrdiff_t njt;
} force_item;

static void forces(dgemv_fn dgemv, const force_item *f) {
    for (ptrdiff_t i = 0; i < f->m; ++i) f->w[i] = f->src[f->idx[i]];
    for (int i = 0; i < 6; ++i) f->w[i] = f->w[i] + f->w[f->l6 + i];
    for (ptrdiff_t i = 0; i < f->ndof; ++i) f->F[i] = 0.0;
    dgemv(101, 112, f->l6, f->ndof, 1.0, f->J, f->ndof, f->w, 1, 0.0, f->F, 1);
    for (ptrdiff_t i = 0; i < f->njt; ++i) f->F[6 + i] = f->F[6 + i] + f->jt[i];
}

/* F = J^T w as forces() computes it (the set-up check against numpy's dot) */
void onorbit_jtw(dgemv_fn dgemv, const double *w, ptrdiff_t l6, const double *J,
                 ptrdiff_t ndof, double *F) {
    for (ptrdiff_t i = 0; i < ndof; ++i) F[i] = 0.0;
    dgemv(101, 112, l6, ndof, 1.0, J, ndof, w, 1, 0.0, F, 1);
}

/* after the step: a generated output function, then dst[i] = src[idx[i]] and the sign of
   a quaternion [x, y, z, w] made w >= 0, then jdst[jidx[i]] = jsrc[i] (i < jm), after
   jdst[i] = jconst[i] (i < jn) if *stale (which is then cleared): copies and negations */
typedef struct {
    gen_call call;
    const double *src; const ptrdiff_t *idx; ptrdiff_t m; double *dst; double *quat;
    const double *jsrc; const ptrdiff_t *jidx; ptrdiff_t jm; double *jdst;
    const double *jconst; ptrdiff_t jn; unsigned char *stale;
} post_item;

typedef struct {
    const dart_api *api; skel_item *items; ptrdiff_t nskel;
    const gen_call *stages; const gen_call *final; const post_item *posts; ptrdiff_t npost;
    dgemv_fn dgemv; const force_item *forces; ptrdiff_t nforce;
    /* onorbit_do_step only: the conditions of the slave's fast path and the step size */
    const double *du; ptrdiff_t ndu;               /* the input derivatives, all zero */
    const unsigned char *valid; ptrdiff_t nvalid;  /* flags, all set (Jacobians valid) */
    double *coef; double max_step; const double *total;
    ptrdiff_t nstage;  /* intermediate stages: 3 (rk4) or 1 (rk2), integrators._Plan */
} step_args;

int onorbit_rk4_step(const step_args *args) {
    const dart_api *api = args->api;
    skel_item *items = args->items;
    const ptrdiff_t nskel = args->nskel, npost = args->npost;
    const gen_call *stages = args->stages, *final = args->final;
    const post_item *posts = args->posts;
    for (ptrdiff_t k = 0; k < args->nforce; ++k) forces(args->dgemv, &args->forces[k]);
    for (ptrdiff_t s = 0; s < nskel; ++s)  /* the skeletons as they were bound */
        if ((ptrdiff_t)api->num_dofs(items[s].skel) != items[s].n) return 3;
    const int timed = timing_on;
    const long long t_start = timed ? thread_ns() : 0;
    for (ptrdiff_t s = 0; s < nskel; ++s) {
        skel_item *it = &items[s];
        read_dofs(api->get_position, it->dofs, it->n, it->x0);
        read_dofs(api->get_velocity, it->dofs, it->n, it->v0);
        for (ptrdiff_t i = 0; i < it->ncmd; ++i)
            api->set_command((void *)it->dofs[it->cmd0 + i], it->cmd[i]);
        if (it->tau) set_vec(api->set_forces, it->meta, it->tau, it->n);
        stage(api, it, NULL, NULL, it->a[0]);
    }
    for (ptrdiff_t k = 0; k < args->nstage; ++k) {
        if (gen(&stages[k]) != 0) return 1;
        for (ptrdiff_t s = 0; s < nskel; ++s)
            stage(api, &items[s], items[s].xs, items[s].vs, items[s].a[k + 1]);
    }
    if (gen(final) != 0) return 1;
    for (ptrdiff_t s = 0; s < nskel; ++s) {
        set_vec(api->set_positions, items[s].meta, items[s].x, items[s].n);
        set_vec(api->set_velocities, items[s].meta, items[s].v, items[s].n);
    }
    if (timed) {
        timing_ns += thread_ns() - t_start;
        ++timing_steps;
    }
    for (ptrdiff_t k = 0; k < npost; ++k) {
        const post_item *p = &posts[k];
        if (gen(&p->call) != 0) return 2;
        for (ptrdiff_t i = 0; i < p->m; ++i) p->dst[i] = p->src[p->idx[i]];
        if (p->quat[3] < 0.0)
            for (int i = 0; i < 4; ++i) p->quat[i] = -p->quat[i];
        if (p->stale && *p->stale) {
            for (ptrdiff_t i = 0; i < p->jn; ++i) p->jdst[i] = p->jconst[i];
            *p->stale = 0;
        }
        for (ptrdiff_t i = 0; i < p->jm; ++i) p->jdst[p->jidx[i]] = p->jsrc[i];
    }
    return 0;
}

/* The slave's do_step(t, h) in its common case (slave.py): taken only if every flag of
   `valid` is set, no input derivative is non-zero (NaN counts as non-zero, as in numpy's
   count_nonzero) and h is one sub-step (h > 0, ceil(h / max_step - 1e-9) <= 1, the test
   of the slave's split); then the step coefficients of h as _Plan.set_step sets them (if
   h is not the step they were set for), the step with the generalised forces and the
   outputs, and the finite-state check on the final function's sum. Returns 0 (done), 5
   (not taken: nothing was done), 4 (done, the sum not finite) or the step's error. */
int onorbit_do_step(const step_args *args, double h) {
    for (ptrdiff_t i = 0; i < args->nvalid; ++i)
        if (!args->valid[i]) return 5;
    if (!(h > 0.0) || !(h / args->max_step - 1e-9 <= 1.0)) return 5;
    for (ptrdiff_t i = 0; i < args->ndu; ++i)
        if (args->du[i] != 0.0) return 5;
    double *c = args->coef;
    if (c[2] != h) {
        if (args->nstage == 3) {
            double hh = 0.5 * h;
            c[0] = hh; c[1] = hh; c[2] = h; c[3] = h / 6.0;
        } else {
            double c2 = 0.75 * h;
            c[0] = c2; c[1] = c2; c[2] = h; c[3] = h / 3.0;
        }
    }
    int err = onorbit_rk4_step(args);
    if (err) return err;
    return isfinite(*args->total) ? 0 : 4;
}

/* the state as the driver reads it, after setting the positions to x_set if not NULL
   (the set-up checks) */
void onorbit_read_state(const dart_api *api, const skel_item *it, double *x_set, double *x,
                        double *v) {
    if (x_set) set_vec(api->set_positions, it->meta, x_set, it->n);
    read_dofs(api->get_position, it->dofs, it->n, x);
    read_dofs(api->get_velocity, it->dofs, it->n, v);
}
"""

# do_step as a Python built-in function (CPython's C API): the master's call of the slave's
# common step goes straight into onorbit_do_step, without a Python frame and ctypes' argument
# conversion (about 1 to 1.5 us per call on this machine class, cold caches more)
_PY_SOURCE = r"""
/* onorbit_cosim/multibody/dart_direct.py: the slave's do_step as a built-in function. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

typedef int (*do_fn)(const void *args, double h);
typedef struct { do_fn fn; const void *args; } gate;

static void gate_free(PyObject *cap) { PyMem_Free(PyCapsule_GetPointer(cap, NULL)); }

/* self = (capsule of the gate, rest, keep): do_step(t, h) is gate's fn(args, h), True if
   it returns 0, else rest(t, h, code) */
static PyObject *gate_call(PyObject *self, PyObject *const *argv, Py_ssize_t nargs) {
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "do_step(t, h) takes 2 arguments");
        return NULL;
    }
    double h = PyFloat_AsDouble(argv[1]);
    if (h == -1.0 && PyErr_Occurred()) return NULL;
    const gate *g = (const gate *)PyCapsule_GetPointer(PyTuple_GET_ITEM(self, 0), NULL);
    if (!g) return NULL;
    int err = g->fn(g->args, h);
    if (!err) Py_RETURN_TRUE;
    PyObject *code = PyLong_FromLong(err);
    if (!code) return NULL;
    PyObject *r = PyObject_CallFunctionObjArgs(PyTuple_GET_ITEM(self, 1), argv[0], argv[1],
                                               code, NULL);
    Py_DECREF(code);
    return r;
}

static PyMethodDef gate_def = {"do_step", (PyCFunction)(void (*)(void))gate_call,
                               METH_FASTCALL, "the DART slave's do_step(t, h)"};

/* the built-in function; rest and keep are held by it (keep: what args points into) */
PyObject *onorbit_make_gate(void *fn, const void *args, PyObject *rest, PyObject *keep) {
    gate *g = (gate *)PyMem_Malloc(sizeof(gate));
    if (!g) return PyErr_NoMemory();
    g->fn = (do_fn)fn;
    g->args = args;
    PyObject *cap = PyCapsule_New(g, NULL, gate_free);
    if (!cap) { PyMem_Free(g); return NULL; }
    PyObject *self = PyTuple_Pack(3, cap, rest, keep);
    Py_DECREF(cap);
    if (!self) return NULL;
    PyObject *f = PyCFunction_NewEx(&gate_def, self, NULL);
    Py_DECREF(self);
    return f;
}
"""

# DART's functions the driver calls (mangled names, Itanium C++ ABI; dartpy 6.x exports them)
_VEC = "ERKN5Eigen6MatrixIdLin1ELi1ELi0ELin1ELi1EEE"  # (const Eigen::VectorXd&)
_API = (
    ("set_positions", "_ZN4dart8dynamics12MetaSkeleton12setPositions" + _VEC),
    ("set_velocities", "_ZN4dart8dynamics12MetaSkeleton13setVelocities" + _VEC),
    ("set_forces", "_ZN4dart8dynamics12MetaSkeleton9setForces" + _VEC),
    ("forward_dynamics", "_ZN4dart8dynamics8Skeleton22computeForwardDynamicsEv"),
    ("get_position", "_ZNK4dart8dynamics15DegreeOfFreedom11getPositionEv"),
    ("get_velocity", "_ZNK4dart8dynamics15DegreeOfFreedom11getVelocityEv"),
    ("get_acceleration", "_ZNK4dart8dynamics15DegreeOfFreedom15getAccelerationEv"),
    ("num_dofs", "_ZNK4dart8dynamics8Skeleton10getNumDofsEv"),
    ("set_command", "_ZN4dart8dynamics15DegreeOfFreedom10setCommandEd"),
)
_GET_DOF = "_ZN4dart8dynamics8Skeleton6getDofEm"  # DegreeOfFreedom* Skeleton::getDof(size_t)
_NUM_DOFS = "_ZNK4dart8dynamics8Skeleton10getNumDofsEv"
_TYPEINFO = "_ZTIN4dart8dynamics8SkeletonE"  # type_info of dart::dynamics::Skeleton
# the vtable of the type_info class of a class with several bases (libstdc++'s)
_VMI_VTABLE = "_ZTVN10__cxxabiv121__vmi_class_type_infoE"


class _Api(ctypes.Structure):
    _fields_ = [(k, c_void_p) for k, _ in _API]


class _GenCall(ctypes.Structure):
    _fields_ = [(k, c_void_p) for k in ("f", "arg", "res", "iw", "w")]


class _Post(ctypes.Structure):
    _fields_ = [("call", _GenCall), ("src", c_void_p), ("idx", c_void_p), ("m", c_ssize_t),
                ("dst", c_void_p), ("quat", c_void_p), ("jsrc", c_void_p), ("jidx", c_void_p),
                ("jm", c_ssize_t), ("jdst", c_void_p), ("jconst", c_void_p), ("jn", c_ssize_t),
                ("stale", c_void_p)]


class _StepArgs(ctypes.Structure):
    _fields_ = [("api", c_void_p), ("items", c_void_p), ("nskel", c_ssize_t),
                ("stages", c_void_p), ("final", c_void_p), ("posts", c_void_p),
                ("npost", c_ssize_t), ("dgemv", c_void_p), ("forces", c_void_p),
                ("nforce", c_ssize_t), ("du", c_void_p), ("ndu", c_ssize_t),
                ("valid", c_void_p), ("nvalid", c_ssize_t), ("coef", c_void_p),
                ("max_step", ctypes.c_double), ("total", c_void_p), ("nstage", c_ssize_t)]


class _Force(ctypes.Structure):
    _fields_ = [("src", c_void_p), ("idx", c_void_p), ("m", c_ssize_t), ("w", c_void_p),
                ("l6", c_ssize_t), ("J", c_void_p), ("ndof", c_ssize_t), ("F", c_void_p),
                ("jt", c_void_p), ("njt", c_ssize_t)]


class _Item(ctypes.Structure):
    _fields_ = [("skel", c_void_p), ("meta", c_void_p), ("dofs", c_void_p),
                ("n", c_ssize_t), ("x0", c_void_p), ("v0", c_void_p), ("xs", c_void_p),
                ("vs", c_void_p), ("a", c_void_p * 4), ("x", c_void_p), ("v", c_void_p),
                ("tau", c_void_p), ("cmd", c_void_p), ("cmd0", c_ssize_t),
                ("ncmd", c_ssize_t)]


_state: dict = {}  # the loaded driver and DART's API (once per process)


def _disabled() -> bool:
    return os.environ.get("ONORBIT_COSIM_DART_DIRECT", "1") == "0"


def _driver():
    """The compiled driver (ctypes, the GIL held as in dartpy's calls), None without a C
    compiler or when it does not compile (a message on stderr)."""
    drv = cbuild.library("dart_rk4_driver", _SOURCE, flags=(*cbuild.FLAGS, "-ffp-contract=off"),
                         pydll=True, fallback="the DART RK4 step takes dartpy's calls")
    if drv is None:
        return None
    drv.onorbit_rk4_step.restype = ctypes.c_int
    drv.onorbit_read_state.restype = None
    drv.onorbit_do_step.restype = ctypes.c_int
    drv.onorbit_do_step.argtypes = [c_void_p, ctypes.c_double]
    return drv


def stage_timing(on: bool | None = None) -> tuple[float, int] | None:
    """The driver's optional timing of its RK4 steps (for benchmarks): ``on`` True/False
    switches it (off by default); returns the CPU seconds of this process's threads inside
    the stages so far (DART's functions from the first read of the state to the last set,
    with the generated stage arithmetic, as ``benchmarks/bench_multibody.driver_step``
    times them in a loop) and the number of steps timed, or None without the driver."""
    api = _loaded()
    if api is None:
        return None
    drv = api[0]
    if on is not None:
        drv.onorbit_timing(ctypes.c_int(1 if on else 0))
    drv.onorbit_timing_ns.restype = ctypes.c_longlong
    drv.onorbit_timing_steps.restype = ctypes.c_longlong
    return 1e-9 * drv.onorbit_timing_ns(), int(drv.onorbit_timing_steps())


def _py_gate():
    """``onorbit_make_gate`` of :data:`_PY_SOURCE` compiled against this interpreter's
    headers (ctypes, returning a Python object), or None (no compiler, no ``Python.h``;
    compiling failed: a message on stderr)."""
    if "gate" in _state:
        return _state["gate"]
    _state["gate"] = None
    lib = cbuild.library("dart_do_step_gate", _PY_SOURCE, python=True, pydll=True,
                         fallback="the DART slave's do_step calls the driver through ctypes")
    make = getattr(lib, "onorbit_make_gate", None) if lib is not None else None
    if make is None:
        return None
    make.restype = ctypes.py_object
    make.argtypes = [c_void_p, c_void_p, ctypes.py_object, ctypes.py_object]
    _state["gate"] = make
    return make


def _dart():
    """(DART's loaded extension, the function table), None if a symbol is missing."""
    import dartpy

    try:
        dl = ctypes.CDLL(dartpy.__file__, mode=os.RTLD_NOW | os.RTLD_NOLOAD)
        api = _Api(*(ctypes.cast(dl[name], c_void_p) for _, name in _API))
        get_dof, num_dofs = dl[_GET_DOF], dl[_NUM_DOFS]
        typeinfo = ctypes.addressof(ctypes.c_char.in_dll(dl, _TYPEINFO))
        vmi = ctypes.addressof(ctypes.c_char.in_dll(dl, _VMI_VTABLE)) + 16
    except (OSError, AttributeError, ValueError):
        return None
    # the type_info lists the bases with their offsets (a __vmi_class_type_info)
    if c_void_p.from_address(typeinfo).value != vmi \
            or not 0 < c_uint32.from_address(typeinfo + 20).value <= 16:
        return None
    get_dof.restype, get_dof.argtypes = c_void_p, [c_void_p, c_size_t]
    num_dofs.restype, num_dofs.argtypes = c_size_t, [c_void_p]
    return dl, api, get_dof, num_dofs, typeinfo


def _blas():
    """numpy's own ``cblas_dgemv`` (the ILP64 OpenBLAS of numpy's wheels, found in this
    process's memory map), or None."""
    import re

    import numpy  # noqa: F401  (its BLAS is loaded with it)

    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return None
    for path in sorted(set(re.findall(r"(/\S*openblas\S*\.so[.\d]*)$", maps, re.M))):
        try:
            lib = ctypes.CDLL(path, mode=os.RTLD_NOW | os.RTLD_NOLOAD)
        except (OSError, AttributeError):
            continue
        for name in ("scipy_cblas_dgemv64_", "cblas_dgemv64_"):
            try:
                return ctypes.cast(lib[name], c_void_p).value
            except AttributeError:
                continue
    return None


def _loaded():
    if "api" not in _state:
        drv = None if _disabled() else _driver()
        dart = _dart() if drv is not None else None
        _state["api"] = None if dart is None else (drv, *dart)
    return _state["api"]


def _cstr(addr: int) -> bytes:
    return c_char_p(addr).value or b""


def skeleton_handles(skel):
    """``(Skeleton*, MetaSkeleton*, [DegreeOfFreedom*])`` of a dartpy skeleton, or None when
    the object is not laid out as expected (checked without following an unchecked
    pointer: see the module docstring)."""
    loaded = _loaded()
    if loaded is None:
        return None
    _, _, _, get_dof, num_dofs, typeinfo = loaded
    import dartpy

    if type(skel) is not dartpy.dynamics.Skeleton or type(skel).__basicsize__ < 48:
        return None
    a = id(skel)  # pybind11 instance: PyObject head, value pointer, shared_ptr holder
    value, held = (c_void_p.from_address(a + o).value for o in (16, 24))
    if not value or value != held:
        return None
    vptr = c_void_p.from_address(value).value
    if not vptr or c_void_p.from_address(vptr - 8).value != typeinfo \
            or c_ssize_t.from_address(vptr - 16).value != 0:
        return None
    # __vmi_class_type_info: vptr, name, flags (4), base count (4), {base, offset_flags}
    meta = None
    for i in range(c_uint32.from_address(typeinfo + 20).value):
        base = c_void_p.from_address(typeinfo + 24 + 16 * i).value
        off = c_ssize_t.from_address(typeinfo + 32 + 16 * i).value
        if _cstr(c_void_p.from_address(base + 8).value) == b"N4dart8dynamics12MetaSkeletonE" \
                and not off & 1:  # a non-virtual base
            meta = value + (off >> 8)
    n = skel.getNumDofs()
    if meta is None or num_dofs(value) != n:
        return None
    return value, meta, [get_dof(value, i) for i in range(n)]


class DirectStep:
    """The driver bound to an integrator plan (``integrators._Plan``): ``step(taus)`` is
    one RKMK4 step of all its skeletons (the stage functions' inputs, ``c`` and ``h6``,
    set by the plan)."""

    def __init__(self, plan, drv, api, handles):
        self._keep = [plan]
        self._api = api
        n = len(plan.skels)
        self._items = (_Item * n)()
        for item, it, (value, meta, dofs) in zip(self._items, plan.items, handles,
                                                   strict=True):
            arr = (c_void_p * max(len(dofs), 1))(*dofs)
            self._keep.append(arr)
            sk, x0, v0, xs, vs, A, x, v = it
            item.skel, item.meta, item.dofs, item.n = value, meta, ctypes.addressof(arr), \
                x0.size
            for name, buf in (("x0", x0), ("v0", v0), ("xs", xs), ("vs", vs), ("x", x),
                              ("v", v)):
                setattr(item, name, buf.ctypes.data)
            for k in range(4):
                item.a[k] = A[k].ctypes.data
        self._stages = (_GenCall * len(plan.stages))(*(self._gen(f) for f in plan.stages))
        self._final = self._gen(plan.final)
        self._taus, self._tau_list = None, ()
        self.commands = [None] * n  # the buffers of set_commands (None: none)
        self._fn = drv.onorbit_rk4_step
        ad = ctypes.addressof
        self._sargs = _StepArgs(ad(self._api), ad(self._items), n, ad(self._stages),
                                ad(self._final), None, 0, None, None, 0)
        self._sargs.nstage = len(plan.stages)  # (copied into every other argument block)
        self._sargs_post = _StepArgs.from_buffer_copy(self._sargs)
        # (one ready pointer argument: the cheapest ctypes call)
        self._arg, self._arg_post = (c_void_p(ad(a)) for a in (self._sargs, self._sargs_post))
        self._read = drv.onorbit_read_state
        self._jtw = drv.onorbit_jtw
        self._sargs_fp, self._arg_fp = None, None  # forces + outputs (set_forces)
        self._sargs_do, self._do = None, drv.onorbit_do_step  # ... behind a gate (set_gate)

    def set_outputs(self, outputs) -> None:
        """What ``step(taus, outputs=True)`` does after the step, in order: per entry
        ``(f, src, idx, dst, quat[, jt])`` the compiled function ``f`` (its bound buffers),
        then ``dst[:] = src[idx]`` (``src.take(idx, out=dst)``) and ``quat`` (4 values
        ``[x, y, z, w]``) negated if ``w < 0``; then with ``jt = (nz, index, J, constant,
        stale, i)`` (float64 vectors but ``index``, np.intp; ``stale`` a bytearray):
        ``J[:] = constant`` and ``stale[i] = 0`` if ``stale[i]``, then ``J[index] = nz``."""
        posts = (_Post * max(len(outputs), 1))()
        keep = []
        for p, (f, src, idx, dst, quat, *jt) in zip(posts, outputs, strict=False):
            idx = np.ascontiguousarray(idx, dtype=np.intp)
            if not (f.info.get("compiled") and idx.size == dst.size and quat.size == 4
                    and (idx.size == 0 or 0 <= idx.min() <= idx.max() < src.size)
                    and all(a.dtype == np.float64 and a.flags.c_contiguous
                            for a in (src, dst, quat))):
                raise ValueError("an output entry does not fit the driver")
            keep += [f, src, idx, dst, quat]
            p.call = self._gen(f)
            p.src, p.idx, p.m = src.ctypes.data, idx.ctypes.data, idx.size
            p.dst, p.quat = dst.ctypes.data, quat.ctypes.data
            if jt and jt[0] is not None:
                nz, index, J, constant, stale, i = jt[0]
                if not (isinstance(index, np.ndarray) and index.dtype == np.intp
                        and index.ndim == 1 and index.flags.c_contiguous
                        and index.size == nz.size and constant.size == J.size
                        and (index.size == 0 or 0 <= index.min() <= index.max() < J.size)
                        and all(a.dtype == np.float64 and a.ndim == 1 and a.flags.c_contiguous
                                for a in (nz, J, constant))
                        and isinstance(stale, bytearray) and 0 <= i < len(stale)):
                    raise ValueError("a Jacobian output entry does not fit the driver")
                flags = (ctypes.c_ubyte * len(stale)).from_buffer(stale)
                keep += [nz, index, J, constant, stale, flags]
                p.jsrc, p.jidx, p.jm = nz.ctypes.data, index.ctypes.data, index.size
                p.jdst, p.jconst, p.jn = J.ctypes.data, constant.ctypes.data, J.size
                p.stale = ctypes.addressof(flags) + i
        self._keep_post = (posts, keep)
        for a in (self._sargs_post, self._sargs_fp, self._sargs_do):
            if a is not None:
                a.posts, a.npost = ctypes.addressof(posts), len(outputs)

    def set_forces(self, forces) -> bool:
        """Let ``step_forces`` compute the generalised forces before the step, per entry
        ``(src, idx, w, J, F, jt)``: ``w[:] = src[idx]``, ``w[:6] += w[-6:]``,
        ``F = J^T w[:-6]`` (numpy's BLAS, the call numpy's ``dot`` makes), ``F[6:] += jt``
        (jt None: nothing). Only if ``J^T w`` computed so equals ``np.dot`` bit for bit on
        random numbers in these very buffers (which are then restored); returns whether it
        does (else step_forces is not available)."""
        dgemv = _state.get("dgemv", -1)
        if dgemv == -1:
            dgemv = _state["dgemv"] = _blas()
        if dgemv is None or not forces:
            return False
        items = (_Force * len(forces))()
        keep = []
        rng = np.random.default_rng(0)
        for f, (src, idx, w, J, F, jt) in zip(items, forces, strict=True):
            idx = np.ascontiguousarray(idx, dtype=np.intp)
            l6, ndof = J.shape
            if not (idx.size == w.size == l6 + 6 and F.size == ndof
                    and (jt is None or jt.size <= ndof - 6)
                    and 0 <= idx.min() <= idx.max() < src.size
                    and all(a.dtype == np.float64 and a.flags.c_contiguous
                            for a in (src, w, J, F) + (() if jt is None else (jt,)))):
                raise ValueError("a generalised-force entry does not fit the driver")
            saved = [a.copy() for a in (w, J, F)]
            try:
                for _ in range(3):
                    w[:] = rng.normal(size=w.size)
                    J[:] = rng.normal(size=J.shape) * 10.0 ** rng.integers(-3, 3, size=J.shape)
                    np.dot(w[:l6], J, out=F)
                    ref = F.copy()
                    F[:] = np.nan
                    self._jtw(c_void_p(dgemv), c_void_p(w.ctypes.data), c_ssize_t(l6),
                              c_void_p(J.ctypes.data), c_ssize_t(ndof), c_void_p(F.ctypes.data))
                    if not np.array_equal(F, ref):
                        return False
            finally:
                for a, b in zip((w, J, F), saved, strict=True):
                    a[...] = b
            keep += [src, idx, w, J, F, jt]
            f.src, f.idx, f.m, f.w, f.l6 = src.ctypes.data, idx.ctypes.data, idx.size, \
                w.ctypes.data, l6
            f.J, f.ndof, f.F = J.ctypes.data, ndof, F.ctypes.data
            f.jt, f.njt = (None, 0) if jt is None else (jt.ctypes.data, jt.size)
        self._keep_forces = (items, keep)
        self._sargs_fp = _StepArgs.from_buffer_copy(self._sargs_post)
        self._sargs_fp.dgemv, self._sargs_fp.forces = dgemv, ctypes.addressof(items)
        self._sargs_fp.nforce = len(forces)
        self._arg_fp = c_void_p(ctypes.addressof(self._sargs_fp))
        return True

    def step_forces(self, taus) -> None:
        """:meth:`step` with the generalised forces of :meth:`set_forces` (``taus`` their
        ``F`` buffers) computed first, and the outputs of :meth:`set_outputs` after."""
        if taus is not self._taus:
            self.set_taus(taus)
        err = self._fn(self._arg_fp)
        if err:
            raise self.error(err)

    def set_gate(self, du: np.ndarray, valid: bytearray, max_step: float):
        """``(function, argument)``: ``function(argument, h)`` is the slave's common step
        (C's ``onorbit_do_step``): :meth:`step_forces` of step ``h`` (the plan's step
        coefficients set for ``h`` first where they are another step's, as
        ``_Plan.set_step`` sets them), taken only if every byte of ``valid`` is non-zero,
        every value of ``du`` (float64, contiguous, read at each call) is zero and
        ``0 < h``, ``ceil(h / max_step - 1e-9) <= 1``. Returns 0 (done), 5 (not taken:
        nothing done), 4 (done, the new state's sum ``plan.total`` not finite) or
        :meth:`error`'s code. After :meth:`set_forces`, :meth:`set_taus`."""
        if self._sargs_fp is None:
            raise ValueError("set_gate needs the generalised forces of set_forces")
        if not (du.dtype == np.float64 and du.ndim == 1 and du.flags.c_contiguous):
            raise ValueError("du: a contiguous float64 vector expected")
        plan = self._keep[0]
        flags = (ctypes.c_ubyte * max(len(valid), 1)).from_buffer(valid) if len(valid) \
            else None
        a = self._sargs_do = _StepArgs.from_buffer_copy(self._sargs_fp)
        a.du, a.ndu = du.ctypes.data, du.size
        a.valid, a.nvalid = (None, 0) if flags is None else (ctypes.addressof(flags),
                                                             len(valid))
        a.coef, a.max_step, a.total = plan.coef.ctypes.data, float(max_step), \
            plan.total.ctypes.data
        self._keep_gate = (du, valid, flags, plan.coef, plan.total)
        return self._do, c_void_p(ctypes.addressof(a))

    def gate_function(self, rest):
        """:meth:`set_gate`'s call as a Python built-in function ``do_step(t, h)``: True
        where ``onorbit_do_step`` returns 0, else ``rest(t, h, code)``; None where it
        cannot be built (then call :meth:`set_gate`'s pair). After :meth:`set_gate`; the
        function keeps this object (whose buffers the call reads) alive."""
        make = _py_gate() if self._sargs_do is not None else None
        if make is None:
            return None
        fn = ctypes.cast(self._do, c_void_p).value
        return make(fn, ctypes.addressof(self._sargs_do), rest, (self, self._sargs_do))

    @staticmethod
    def error(err: int) -> RuntimeError:
        return RuntimeError("the number of dofs of a skeleton changed after the RK4 plan "
                            "was made" if err == 3 else
                            "a generated function of the RKMK4 step returned an error")

    @staticmethod
    def _gen(f) -> _GenCall:
        return _GenCall(ctypes.cast(f._fn, c_void_p), ctypes.addressof(f._arg),
                        ctypes.addressof(f._res), f._iw.ctypes.data, f._w.ctypes.data)

    def set_taus(self, taus) -> None:
        """Use ``taus`` (per skeleton a contiguous float64 vector of its dofs, or None)
        from now on; they are read at every step (no copy)."""
        for item, tau in zip(self._items, taus, strict=True):
            if tau is None:
                item.tau = None
                continue
            if not (isinstance(tau, np.ndarray) and tau.dtype == np.float64 and tau.ndim == 1
                    and tau.flags.c_contiguous and tau.size == item.n):
                raise ValueError(f"generalised force: a contiguous float64 vector of "
                                 f"{item.n} values expected")
            item.tau = tau.__array_interface__["data"][0]
        self._taus = taus
        self._tau_list = tuple(taus)

    def set_commands(self, i: int, first: int, values) -> None:
        """Before every step, ``setCommand`` of dofs ``first, first + 1, ...`` of skeleton
        ``i`` from ``values`` (a contiguous float64 vector, read at each step; None: no
        commands), as ``MetaSkeleton.setCommand`` per dof does."""
        item = self._items[i]
        if values is None:
            item.cmd, item.ncmd = None, 0
        else:
            if not (isinstance(values, np.ndarray) and values.dtype == np.float64
                    and values.ndim == 1 and values.flags.c_contiguous
                    and 0 <= first and first + values.size <= item.n):
                raise ValueError(f"commands: a contiguous float64 vector of at most "
                                 f"{item.n - first} values expected")
            item.cmd, item.cmd0, item.ncmd = values.__array_interface__["data"][0], first, \
                values.size
        self.commands[i] = values

    def step(self, taus, outputs: bool = False) -> None:
        """One step with the generalised forces ``taus``; then the outputs of
        :meth:`set_outputs` if ``outputs``."""
        if taus is not self._taus and (len(taus) != len(self._tau_list) or any(
                a is not b for a, b in zip(taus, self._tau_list, strict=False))):
            self.set_taus(taus)  # (not for a new list of the same arrays)
        err = self._fn(self._arg_post if outputs else self._arg)
        if err:
            raise self.error(err)

    def read_state(self, i: int, x_set=None) -> tuple[np.ndarray, np.ndarray]:
        """Skeleton ``i``'s positions and velocities as the driver reads them, after it has
        set the positions to ``x_set`` (if given)."""
        n = self._items[i].n
        x, v = np.zeros(n), np.zeros(n)
        xs = None if x_set is None else np.ascontiguousarray(x_set, dtype=float)
        self._read(ctypes.byref(self._api), ctypes.byref(self._items[i]),
                   None if xs is None else c_void_p(xs.ctypes.data), c_void_p(x.ctypes.data),
                   c_void_p(v.ctypes.data))
        return x, v


def direct_step(plan) -> DirectStep | None:
    """The C driver for ``plan``'s skeletons, or None (then dartpy's calls are used): no C
    compiler, ``ONORBIT_COSIM_DART_DIRECT=0``, a stage function not compiled, or a
    skeleton not laid out as this module expects."""
    loaded = _loaded()
    if loaded is None or not all(f.info.get("compiled") for f in (*plan.stages, plan.final)):
        return None
    drv, _, api = loaded[:3]
    handles = [skeleton_handles(sk) for sk in plan.skels]
    if any(h is None for h in handles):
        return None
    d = DirectStep(plan, drv, api, handles)
    for i, sk in enumerate(plan.skels):
        # the state read through the driver is dartpy's; positions set through it (the
        # Eigen vector layout) are what dartpy then reads; then the state as it was
        x0, v0 = sk.getPositions(), sk.getVelocities()
        x, v = d.read_state(i)
        ok = np.array_equal(x, x0) and np.array_equal(v, v0)
        probe = x0 + 0.125
        ok = ok and np.array_equal(d.read_state(i, probe)[0], probe) \
            and np.array_equal(sk.getPositions(), probe)
        sk.setPositions(x0)
        if not (ok and np.array_equal(sk.getPositions(), x0)):
            return None
    return d
