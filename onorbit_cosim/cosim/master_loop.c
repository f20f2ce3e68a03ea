/* One tick of the master's compiled multi-rate plan in one call from Python. Written for
 * onorbit-cosim.
 *
 * onorbit_cosim/cosim/master.py (_MultiRatePlan, Master._run_planned) compiles every visited
 * tick of a multi-rate run into a tuple of operations; tick(ops, times, tick, ctx) runs them
 * in order, making the same slave calls with the same arguments in the same order as the
 * Python loop it replaces (Master._run_planned_py), and the same copies (memmove of the same
 * bytes), records and finite checks:
 *
 *   (0, packed, keep)                  copies: packed = bytes of (dst, src, nbytes) triples
 *   (1, name, do_step, i, n_post)      ok = do_step(times[0], times[i] - times[0]); falsy:
 *                                      rejected (Jacobi: skip its n_post operations; Gauss-
 *                                      Seidel: skip to the barrier)
 *   (2, name, update, i)               update(times[i])
 *   (3,)                               barrier: return the rejections, if any
 *   (4, name, slave, rec, off, i, chk, names[, flag, keep])
 *                                      the bookkeeping after a step: counts[name] += 1, the
 *                                      first slave asking to end is kept, its record at
 *                                      tick + off (time: slave.terminated_at if it asked to
 *                                      end and that is not None, else times[i]), its finite
 *                                      check (check_finite(names, tick + off) if it
 *                                      fails); flag: the address of the byte behind
 *                                      slave.terminate_requested (Slave.terminate_flag),
 *                                      read instead of the attribute
 *   (5, name, rec, off, i)             record at tick + off, time times[i]
 *   (6, names, (chk, ...))             finite checks: at the first failing one,
 *                                      check_finite(names, tick), and no more
 *   (7, packed, i, keep)               pushes of the single-rate extrapolating loop's rings
 *                                      (Master._run_extrapolated, _Ring.push) at times[i]:
 *                                      packed = bytes of ring_spec
 *   (8, packed, fallbacks, mode, i)    a gather of one slave's inputs (packed = bytes of
 *                                      link_spec): held links copied, float links the line
 *                                      through their ring's two samples, as
 *                                      Master._gather_line (mode 0, at times[0] with
 *                                      h = times[1] - times[0]) or Master._gather_line_at
 *                                      (mode 1, at times[i]) computes it, in the same
 *                                      operations on doubles; where a value or slope is
 *                                      not finite, fallbacks[j](t, h) (mode 0) or
 *                                      fallbacks[j](t) (mode 1) computes link j in Python
 *                                      instead (numpy's warnings, as the Python loop)
 *   (9, packed, keep)                  zeros: packed = bytes of (pointer, bytes) pairs
 *   (10, packed, i, keep)              pushes into the histories of a multi-rate plan with
 *                                      extrapolation 1 (_History.push) at times[i]: packed =
 *                                      bytes of hist_spec
 *   (11, packed, fallbacks, mode, i, keep)
 *                                      a gather of a multi-rate plan with extrapolation 1
 *                                      (packed = bytes of hist_link): held values copied
 *                                      from their sample, lines as Master._gather (mode 0:
 *                                      at times[0], h = times[i] - times[0]) or
 *                                      Master._gather_at (mode 1: at times[i]) computes
 *                                      them with numpy, in the same operations on doubles;
 *                                      where a value or slope is not finite, fallbacks[j]
 *                                      (as for op 8) computes link j with numpy instead
 *   (12, name, step, ctx, stopped, i, n_post)
 *                                      operation 1 of a slave whose do_step is C
 *                                      (Slave.native_calls): r = step(ctx, t, h) (int
 *                                      step(void *, double, double), with the GIL held:
 *                                      calls of microseconds, whose releasing and taking
 *                                      back would cost a tenth of a microsecond each);
 *                                      1: done; else stopped(t, h) finishes the step in
 *                                      Python and its result is do_step's
 *   (13, name, update, ctx, stopped, i)
 *                                      operation 2 the same way: update(ctx, times[i]);
 *                                      not 1: stopped(times[i])
 *
 * rec: True (recorder.sample(name, tick, t)) or (group, interval, row[, slot, keep]) for
 * onorbit-cosim's Recorder (Recorder.skip_slot): where group.last_bucket is the int tick //
 * interval, Recorder.sample only sets group.pending_t = t, which is done here (in the two
 * doubles at slot, last_bucket and pending_t, NaN for None, where the group keeps them);
 * else, with a row spec (bytes), the row is written here as _Group.sample writes it (then
 * group.flush() when the part is full, recorder.flush() when recorder._deadline of
 * time.monotonic has passed), or recorder.sample is called.
 * chk: bytes of (const double *, n) pairs, finite iff every number is (Python's checks test
 * a sum or a dot product against zeros: those fail where a number is NaN or inf, and on an
 * overflow of finite numbers, where Master._check_finite then finds nothing: the same
 * outcome), or a callable (the slave's _FiniteCheck.ok).
 * ctx: (recorder, counts dict, check_finite, jacobi).
 *
 * Returns None, or (1, name, t, exc): do_step raised exc (an Exception); (2, name, t, exc):
 * update_outputs raised; (3, [(name, h), ...]): steps rejected; (4, name, i): a slave asked
 * to end the run (its end time: times[i]). Exceptions of the records and finite checks, and
 * BaseExceptions of the slaves, propagate as they are. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>
#include <time.h>

typedef struct {
    char *dst;
    const char *src;
    Py_ssize_t n;
} copy_spec;

typedef struct {
    const double *p;
    Py_ssize_t n;
} check_spec;

typedef struct {
    double *meta;  /* the ring's [time of row 0, time of row 1, head, samples (<= 2)] */
    double *rows;  /* its two rows, size numbers each */
    const double *arr;  /* the source output */
    Py_ssize_t size;
} ring_spec;

typedef struct {
    long long kind;     /* 0: a held link (du = src, n bytes); 1: a line */
    char *du;
    const char *src;
    Py_ssize_t n;       /* kind 0: bytes; kind 1: numbers */
    double *meta;       /* kind 1: the source's ring (ring_spec.meta, .rows, .size) */
    const double *rows;
    Py_ssize_t size;
    Py_ssize_t s0;      /* kind 1: the link's slice of the ring's rows */
    double *dd;         /* kind 1: the derivative input (interp) */
    long long interp;   /* kind 1: the slave interpolates its inputs */
} link_spec;

typedef struct {
    double *meta;       /* [times of the depth rows, head, samples] */
    char *rows;         /* depth rows of row_bytes */
    const char *arr;    /* the source output */
    Py_ssize_t row_bytes;
    Py_ssize_t depth;
} hist_spec;

typedef struct {
    long long kind;     /* 0: held (the sample's bytes, dd zeroed); 1: a line */
    char *du;
    char *dd;           /* the derivative input (NULL: none) */
    Py_ssize_t dd_bytes;
    double *meta;       /* the source's history (hist_spec.meta, .rows, ...) */
    const char *rows;
    Py_ssize_t row_bytes;
    Py_ssize_t depth;
    Py_ssize_t offset;  /* the link's slice in a row, bytes */
    Py_ssize_t n;       /* kind 0: bytes; kind 1: numbers */
    Py_ssize_t back;    /* the sample: back from the newest (a line: and back + 1) */
    long long interp;   /* kind 1, mode 0: the slave interpolates its inputs */
} hist_link;

/* op 10 */
static void hist_push(PyObject *op, PyObject *times)
{
    PyObject *packed = PyTuple_GET_ITEM(op, 1);
    double t = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(times,
                                                  PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 2))));
    const hist_spec *r = (const hist_spec *)PyBytes_AS_STRING(packed);
    Py_ssize_t m = PyBytes_GET_SIZE(packed) / (Py_ssize_t)sizeof(hist_spec);
    for (Py_ssize_t j = 0; j < m; j++) {
        double *meta = r[j].meta;
        Py_ssize_t depth = r[j].depth;
        Py_ssize_t head = (Py_ssize_t)meta[depth];
        if (!(meta[depth + 1] > 0.0 && meta[head] == t)) {  /* (else rewritten) */
            head = (head + 1) % depth;
            meta[head] = t;
            meta[depth] = (double)head;
            if (meta[depth + 1] < (double)depth)
                meta[depth + 1] += 1.0;
        }
        memmove(r[j].rows + head * r[j].row_bytes, r[j].arr, (size_t)r[j].row_bytes);
    }
}

/* a link whose line is not finite, computed in Python by fallbacks[j] (numpy's warnings,
   as the Python loop): fallbacks[j](t_at) (mode 1) or fallbacks[j](t, h) (mode 0); 0 or -1 */
static int fallback(PyObject *fallbacks, Py_ssize_t j, long mode, PyObject *at,
                    PyObject *times, double h)
{
    PyObject *r;
    if (mode == 1) {
        r = PyObject_CallOneArg(PyTuple_GET_ITEM(fallbacks, j), at);
    } else {
        PyObject *hh = PyFloat_FromDouble(h);
        if (hh == NULL)
            return -1;
        r = PyObject_CallFunctionObjArgs(PyTuple_GET_ITEM(fallbacks, j),
                                         PyTuple_GET_ITEM(times, 0), hh, NULL);
        Py_DECREF(hh);
    }
    if (r == NULL)
        return -1;
    Py_DECREF(r);
    return 0;
}

/* op 11; 0 or -1 */
static int hist_gather(PyObject *op, PyObject *times, double tv)
{
    PyObject *packed = PyTuple_GET_ITEM(op, 1), *fallbacks = PyTuple_GET_ITEM(op, 2);
    long mode = PyLong_AsLong(PyTuple_GET_ITEM(op, 3));
    PyObject *at = PyTuple_GET_ITEM(times, PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 4)));
    double h = PyFloat_AS_DOUBLE(at) - tv;
    double t = mode == 1 ? PyFloat_AS_DOUBLE(at) : tv;
    const hist_link *lk = (const hist_link *)PyBytes_AS_STRING(packed);
    Py_ssize_t m = PyBytes_GET_SIZE(packed) / (Py_ssize_t)sizeof(hist_link);
    for (Py_ssize_t j = 0; j < m; j++) {
        const hist_link *L = &lk[j];
        Py_ssize_t depth = L->depth;
        Py_ssize_t a = ((Py_ssize_t)L->meta[depth] - L->back + 2 * depth) % depth;
        const char *ra = L->rows + a * L->row_bytes + L->offset;
        if (L->kind == 0) {
            memmove(L->du, ra, (size_t)L->n);
            if (L->dd != NULL)
                memset(L->dd, 0, (size_t)L->dd_bytes);
            continue;
        }
        Py_ssize_t b = (a - 1 + depth) % depth;
        const double *va = (const double *)ra;
        const double *vb = (const double *)(L->rows + b * L->row_bytes + L->offset);
        double *du = (double *)L->du, *dd = (double *)L->dd;
        double ta = L->meta[a], dt = ta - L->meta[b];
        int slope_in = mode == 0 && L->interp;
        double sc = mode == 0 && !L->interp ? t + 0.5 * h - ta : t - ta;
        int ok = 1;
        for (Py_ssize_t i = 0; i < L->n; i++) {
            double q = (va[i] - vb[i]) / dt;
            double x = va[i] + sc * q;
            if (!isfinite(x) || !isfinite(q)) {
                ok = 0;
                break;
            }
            du[i] = x;
            dd[i] = slope_in ? q : 0.0;
        }
        if (!ok && fallback(fallbacks, j, mode, at, times, h) < 0)  /* numpy's warnings */
            return -1;
    }
    return 0;
}

/* op 8; 0 or -1 */
static int gather(PyObject *op, PyObject *times, double tv)
{
    PyObject *packed = PyTuple_GET_ITEM(op, 1), *fallbacks = PyTuple_GET_ITEM(op, 2);
    long mode = PyLong_AsLong(PyTuple_GET_ITEM(op, 3));
    PyObject *at = PyTuple_GET_ITEM(times, PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 4)));
    double h = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(times, 1)) - tv;
    double te = PyFloat_AS_DOUBLE(at);
    const link_spec *lk = (const link_spec *)PyBytes_AS_STRING(packed);
    Py_ssize_t m = PyBytes_GET_SIZE(packed) / (Py_ssize_t)sizeof(link_spec);
    for (Py_ssize_t j = 0; j < m; j++) {
        const link_spec *L = &lk[j];
        if (L->kind == 0) {
            memmove(L->du, L->src, (size_t)L->n);
            continue;
        }
        int a = (int)L->meta[2];
        const double *va = L->rows + a * L->size + L->s0;
        const double *vb = L->rows + (a ^ 1) * L->size + L->s0;
        double *du = (double *)L->du;
        if (L->meta[3] < 2.0) {  /* one sample: held (mode 1: nothing to re-read) */
            if (mode == 0) {
                memmove(du, va, (size_t)L->n * sizeof(double));
                if (L->interp)
                    memset(L->dd, 0, (size_t)L->n * sizeof(double));
            }
            continue;
        }
        double ta = L->meta[a];
        double dt = ta - L->meta[a ^ 1];
        double sc = mode == 1 ? te - ta : L->interp ? tv - ta : tv + 0.5 * h - ta;
        int ok = 1;
        for (Py_ssize_t i = 0; i < L->n; i++) {
            double q = (va[i] - vb[i]) / dt;
            double x = va[i] + sc * q;
            if (!isfinite(x) || !isfinite(q)) {
                ok = 0;
                break;
            }
            du[i] = x;
            if (L->interp)
                L->dd[i] = mode == 1 ? 0.0 : q;
        }
        if (!ok && fallback(fallbacks, j, mode, at, times, h) < 0)  /* numpy's warnings */
            return -1;
    }
    return 0;
}

/* op 7 */
static void push(PyObject *op, PyObject *times)
{
    PyObject *packed = PyTuple_GET_ITEM(op, 1);
    double t = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(times,
                                                  PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 2))));
    const ring_spec *r = (const ring_spec *)PyBytes_AS_STRING(packed);
    Py_ssize_t m = PyBytes_GET_SIZE(packed) / (Py_ssize_t)sizeof(ring_spec);
    for (Py_ssize_t j = 0; j < m; j++) {
        double *meta = r[j].meta;
        int head = (int)meta[2];
        if (!(meta[3] > 0.0 && meta[head] == t)) {  /* (else rewritten: _Ring.push) */
            head ^= 1;
            meta[head] = t;
            meta[2] = head;
            if (meta[3] < 2.0)
                meta[3] += 1.0;
        }
        memmove(r[j].rows + head * r[j].size, r[j].arr, (size_t)r[j].size * sizeof(double));
    }
}

static PyObject *s_terminate_requested, *s_terminated_at, *s_last_bucket, *s_pending_t;
static PyObject *s_sample, *s_n, *s_flush, *s_deadline, *s_stop_reason, *s_tick, *one;

/* 1 when the n doubles at p are all finite: a double is NaN or +-inf exactly when its 11
 * exponent bits are all set. The bits are read as integers (memcpy) and the test is OR-ed
 * over the array without a branch, which the compiler turns into vector code: a step checks
 * about a thousand outputs, and the early-exit loop with isfinite() cost some 5 instructions
 * per number (every number is finite in a healthy run, so no exit came early anyway). The
 * whole array is read even after a bad number: the same result, a failing run ends there. */
#if defined(__GNUC__) && !defined(__clang__)
__attribute__((optimize("tree-vectorize")))  /* gcc vectorises at -O3 only, without it */
#endif
static int finite_block(const double *p, Py_ssize_t n)
{
    /* exponent bits all set  <=>  (b & mask) + 2^52 carries into bit 63 */
    const uint64_t exp_mask = UINT64_C(0x7ff0000000000000), exp_one = UINT64_C(1) << 52;
    uint64_t bad = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        uint64_t b;
        memcpy(&b, p + i, sizeof b);
        bad |= (b & exp_mask) + exp_one;
    }
    return (bad >> 63) == 0;
}

/* the native slave calls of operations 12 and 13 (FmuSlave.native_calls): 1 done, -2
 * stopped (the Python callable of the operation finishes the call) */
typedef int (*native_step_fn)(void *ctx, double t, double h);
typedef int (*native_update_fn)(void *ctx, double t);

/* A rejected step: (name, h) appended to *rejected; then Jacobi: the n_post operations
 * after the step are skipped (the others step too, as in Master._interval), Gauss-Seidel:
 * every operation up to the barrier. 0, or -1 on an error. */
static int reject(PyObject **rejected, PyObject *name, PyObject *h, PyObject *ops,
                  Py_ssize_t *k, Py_ssize_t n_ops, int jacobi, Py_ssize_t n_post)
{
    if (*rejected == NULL && (*rejected = PyList_New(0)) == NULL)
        return -1;
    PyObject *pair = PyTuple_Pack(2, name, h);
    if (pair == NULL || PyList_Append(*rejected, pair) < 0) {
        Py_XDECREF(pair);
        return -1;
    }
    Py_DECREF(pair);
    if (jacobi) {
        *k += n_post;
    } else {
        while (*k + 1 < n_ops
               && PyLong_AsLong(PyTuple_GET_ITEM(PyTuple_GET_ITEM(ops, *k + 1), 0)) != 3)
            (*k)++;
    }
    return 0;
}

/* 1: finite, 0: not, -1: error */
static int all_finite(PyObject *chk)
{
    if (PyBytes_Check(chk)) {
        const check_spec *c = (const check_spec *)PyBytes_AS_STRING(chk);
        Py_ssize_t k = PyBytes_GET_SIZE(chk) / (Py_ssize_t)sizeof(check_spec);
        for (Py_ssize_t j = 0; j < k; j++)
            if (!finite_block(c[j].p, c[j].n))
                return 0;
        return 1;
    }
    PyObject *r = PyObject_CallNoArgs(chk);
    if (r == NULL)
        return -1;
    int ok = PyObject_IsTrue(r);
    Py_DECREF(r);
    return ok;
}

/* a call of obj.name(); 0 or -1 */
static int call_method(PyObject *obj, PyObject *name)
{
    PyObject *r = PyObject_CallMethodNoArgs(obj, name);
    if (r == NULL)
        return -1;
    Py_DECREF(r);
    return 0;
}

/* Recorder.sample's row of a group (Recorder.skip_slot's row spec) at a new bucket; 0 or
 * -1 */
static int write_row(PyObject *recorder, PyObject *group, PyObject *spec, long long bucket,
                     PyObject *t)
{
    const unsigned long long *sp = (const unsigned long long *)PyBytes_AS_STRING(spec);
    Py_ssize_t k = (PyBytes_GET_SIZE(spec) / 8 - 3) / 3;
    PyObject *b = PyLong_FromLongLong(bucket);
    if (b == NULL)
        return -1;
    int bad = PyObject_SetAttr(group, s_last_bucket, b);
    Py_DECREF(b);
    if (bad < 0 || PyObject_SetAttr(group, s_pending_t, Py_None) < 0)
        return -1;
    PyObject *no = PyObject_GetAttr(group, s_n);
    if (no == NULL)
        return -1;
    long long n = PyLong_AsLongLong(no);
    Py_DECREF(no);
    if (n == -1 && PyErr_Occurred())
        return -1;
    if (n < 0 || (unsigned long long)n >= sp[2]) {
        PyErr_SetString(PyExc_RuntimeError, "recorder: row out of the buffer");
        return -1;
    }
    char *row = (char *)(uintptr_t)sp[0] + n * (long long)sp[1];
    double tv = PyFloat_AsDouble(t);
    memcpy(row, &tv, sizeof(double));
    for (Py_ssize_t j = 0; j < k; j++) {
        const unsigned long long *a = sp + 3 + 3 * j;
        memmove(row + a[2], (const char *)(uintptr_t)a[0], (size_t)a[1]);
    }
    PyObject *n1 = PyLong_FromLongLong(n + 1);
    if (n1 == NULL)
        return -1;
    bad = PyObject_SetAttr(group, s_n, n1);
    Py_DECREF(n1);
    if (bad < 0)
        return -1;
    if ((unsigned long long)(n + 1) == sp[2] && call_method(group, s_flush) < 0)
        return -1;
    PyObject *dl = PyObject_GetAttr(recorder, s_deadline);
    if (dl == NULL)
        return -1;
    double deadline = PyFloat_AsDouble(dl);
    Py_DECREF(dl);
    if (deadline == -1.0 && PyErr_Occurred())
        return -1;
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);  /* time.monotonic's clock */
    if ((double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec >= deadline)
        return call_method(recorder, s_flush);
    return 0;
}

/* recorder.sample(name, tick, t) as Recorder.sample does it; 0 or -1 (error) */
static int record(PyObject *recorder, PyObject *rec, PyObject *name, long long tick,
                  PyObject *t)
{
    if (PyTuple_Check(rec)) {
        PyObject *group = PyTuple_GET_ITEM(rec, 0);
        long long interval = PyLong_AsLongLong(PyTuple_GET_ITEM(rec, 1));
        if (interval == -1 && PyErr_Occurred())
            return -1;
        long long bucket = tick / interval;  /* (tick >= 0, interval > 0) */
        if (PyTuple_GET_SIZE(rec) > 3) {  /* the group's two doubles (NaN: None) */
            double *slot = (double *)PyLong_AsVoidPtr(PyTuple_GET_ITEM(rec, 3));
            if (slot == NULL)
                return -1;
            if (slot[0] == (double)bucket) {  /* (ticks below 2^53: exact) */
                const double tv = PyFloat_AsDouble(t);
                if (tv == -1.0 && PyErr_Occurred())
                    return -1;
                slot[1] = tv;
                return 0;
            }
        } else {
            PyObject *last = PyObject_GetAttr(group, s_last_bucket);
            if (last == NULL)
                return -1;
            if (PyLong_CheckExact(last)) {
                int overflow;
                long long lb = PyLong_AsLongLongAndOverflow(last, &overflow);
                Py_DECREF(last);
                if (!overflow && lb == bucket)
                    return PyObject_SetAttr(group, s_pending_t, t);
            } else {
                Py_DECREF(last);
            }
        }
        PyObject *spec = PyTuple_GET_ITEM(rec, 2);
        if (PyBytes_Check(spec))
            return write_row(recorder, group, spec, bucket, t);
    }
    PyObject *tk = PyLong_FromLongLong(tick);
    if (tk == NULL)
        return -1;
    PyObject *args[4] = {recorder, name, tk, t};
    PyObject *r = PyObject_VectorcallMethod(s_sample, args,
                                            4 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
    Py_DECREF(tk);
    if (r == NULL)
        return -1;
    Py_DECREF(r);
    return 0;
}

/* check_finite(names, tick); 0 or -1 */
static int check_failed(PyObject *check_finite, PyObject *names, long long tick)
{
    PyObject *tk = PyLong_FromLongLong(tick);
    if (tk == NULL)
        return -1;
    PyObject *r = PyObject_CallFunctionObjArgs(check_finite, names, tk, NULL);
    Py_DECREF(tk);
    if (r == NULL)
        return -1;
    Py_DECREF(r);
    return 0;
}

/* (kind, name, t, exc) for an Exception raised by a slave call; NULL (propagate) for a
 * BaseException */
static PyObject *raised(long kind, PyObject *name, PyObject *t)
{
    if (!PyErr_ExceptionMatches(PyExc_Exception))
        return NULL;
    PyObject *type, *value, *tb;
    PyErr_Fetch(&type, &value, &tb);
    PyErr_NormalizeException(&type, &value, &tb);
    if (tb != NULL) {
        PyException_SetTraceback(value, tb);
        Py_DECREF(tb);
    }
    Py_XDECREF(type);
    return Py_BuildValue("(lOON)", kind, name, t, value);
}

static PyObject *tick(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 4 || !PyTuple_Check(args[0]) || !PyTuple_Check(args[1])
            || !PyTuple_Check(args[3]) || PyTuple_GET_SIZE(args[3]) != 4) {
        PyErr_SetString(PyExc_TypeError, "tick(ops, times, tick, ctx)");
        return NULL;
    }
    PyObject *ops = args[0], *times = args[1], *ctx = args[3];
    long long tk = PyLong_AsLongLong(args[2]);
    if (tk == -1 && PyErr_Occurred())
        return NULL;
    PyObject *recorder = PyTuple_GET_ITEM(ctx, 0), *counts = PyTuple_GET_ITEM(ctx, 1);
    PyObject *check_finite = PyTuple_GET_ITEM(ctx, 2);
    int jacobi = PyObject_IsTrue(PyTuple_GET_ITEM(ctx, 3));
    PyObject *t = PyTuple_GET_ITEM(times, 0);
    double tv = PyFloat_AsDouble(t);
    PyObject *rejected = NULL, *ending_name = NULL;
    Py_ssize_t ending_i = 0;
    Py_ssize_t n_ops = PyTuple_GET_SIZE(ops);
    for (Py_ssize_t k = 0; k < n_ops; k++) {
        PyObject *op = PyTuple_GET_ITEM(ops, k);
        switch (PyLong_AsLong(PyTuple_GET_ITEM(op, 0))) {
        case 0: {
            PyObject *packed = PyTuple_GET_ITEM(op, 1);
            const copy_spec *c = (const copy_spec *)PyBytes_AS_STRING(packed);
            Py_ssize_t m = PyBytes_GET_SIZE(packed) / (Py_ssize_t)sizeof(copy_spec);
            for (Py_ssize_t j = 0; j < m; j++)
                memmove(c[j].dst, c[j].src, (size_t)c[j].n);
            break;
        }
        case 1: {
            PyObject *name = PyTuple_GET_ITEM(op, 1);
            PyObject *t1 = PyTuple_GET_ITEM(times, PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 3)));
            PyObject *h = PyFloat_FromDouble(PyFloat_AS_DOUBLE(t1) - tv);
            if (h == NULL)
                goto error;
            PyObject *a[2] = {t, h};
            PyObject *r = PyObject_Vectorcall(PyTuple_GET_ITEM(op, 2), a, 2, NULL);
            if (r == NULL) {
                Py_DECREF(h);
                Py_XDECREF(rejected);
                return raised(1, name, t);
            }
            int ok = PyObject_IsTrue(r);
            Py_DECREF(r);
            if (ok < 0) {
                Py_DECREF(h);
                goto error;
            }
            if (!ok && reject(&rejected, name, h, ops, &k, n_ops, jacobi,
                              PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 4))) < 0) {
                Py_DECREF(h);
                goto error;
            }
            Py_DECREF(h);
            break;
        }
        case 12: {  /* (12, name, step, ctx, stopped, i, n_post): a native do_step */
            PyObject *name = PyTuple_GET_ITEM(op, 1);
            PyObject *t1 = PyTuple_GET_ITEM(times, PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 5)));
            native_step_fn fn = (native_step_fn)PyLong_AsVoidPtr(PyTuple_GET_ITEM(op, 2));
            void *cx = PyLong_AsVoidPtr(PyTuple_GET_ITEM(op, 3));
            const double hv = PyFloat_AS_DOUBLE(t1) - tv;
            const int r = fn(cx, tv, hv);  /* (with the GIL: a step of microseconds) */
            if (r == 1)
                break;
            PyObject *h = PyFloat_FromDouble(hv);  /* stopped: Python finishes the step */
            if (h == NULL)
                goto error;
            PyObject *a[2] = {t, h};
            PyObject *res = PyObject_Vectorcall(PyTuple_GET_ITEM(op, 4), a, 2, NULL);
            if (res == NULL) {
                Py_DECREF(h);
                Py_XDECREF(rejected);
                return raised(1, name, t);
            }
            int ok = PyObject_IsTrue(res);
            Py_DECREF(res);
            if (ok < 0 || (!ok && reject(&rejected, name, h, ops, &k, n_ops, jacobi,
                                         PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 6))) < 0)) {
                Py_DECREF(h);
                goto error;
            }
            Py_DECREF(h);
            break;
        }
        case 13: {  /* (13, name, update, ctx, stopped, i): a native update_outputs */
            PyObject *name = PyTuple_GET_ITEM(op, 1);
            PyObject *t1 = PyTuple_GET_ITEM(times, PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 5)));
            native_update_fn fn = (native_update_fn)PyLong_AsVoidPtr(PyTuple_GET_ITEM(op, 2));
            void *cx = PyLong_AsVoidPtr(PyTuple_GET_ITEM(op, 3));
            const double t1v = PyFloat_AS_DOUBLE(t1);
            const int r = fn(cx, t1v);
            if (r == 1)
                break;
            PyObject *res = PyObject_Vectorcall(PyTuple_GET_ITEM(op, 4), &t1, 1, NULL);
            if (res == NULL) {
                Py_XDECREF(rejected);
                return raised(2, name, t1);
            }
            Py_DECREF(res);
            break;
        }
        case 2: {
            PyObject *name = PyTuple_GET_ITEM(op, 1);
            PyObject *t1 = PyTuple_GET_ITEM(times, PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 3)));
            PyObject *r = PyObject_Vectorcall(PyTuple_GET_ITEM(op, 2), &t1, 1, NULL);
            if (r == NULL) {
                Py_XDECREF(rejected);
                return raised(2, name, t1);
            }
            Py_DECREF(r);
            break;
        }
        case 3:
            if (rejected != NULL)
                return Py_BuildValue("(iN)", 3, rejected);
            break;
        case 4: {
            PyObject *name = PyTuple_GET_ITEM(op, 1), *slave = PyTuple_GET_ITEM(op, 2);
            PyObject *rec = PyTuple_GET_ITEM(op, 3);
            long long at = tk + PyLong_AsLongLong(PyTuple_GET_ITEM(op, 4));
            Py_ssize_t i = PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 5));
            PyObject *chk = PyTuple_GET_ITEM(op, 6);
            PyObject *c = PyDict_GetItemWithError(counts, name);  /* counts[name] += 1 */
            if (c == NULL) {
                if (!PyErr_Occurred())
                    PyErr_SetObject(PyExc_KeyError, name);
                goto error;
            }
            c = PyNumber_Add(c, one);
            if (c == NULL)
                goto error;
            int bad = PyDict_SetItem(counts, name, c);
            Py_DECREF(c);
            if (bad < 0)
                goto error;
            int asked;
            if (PyTuple_GET_SIZE(op) > 8) {  /* the byte behind slave.terminate_requested */
                const unsigned char *f =
                    (const unsigned char *)PyLong_AsVoidPtr(PyTuple_GET_ITEM(op, 8));
                if (f == NULL)
                    goto error;
                asked = *f != 0;
            } else {
                PyObject *req = PyObject_GetAttr(slave, s_terminate_requested);
                if (req == NULL)
                    goto error;
                asked = PyObject_IsTrue(req);
                Py_DECREF(req);
                if (asked < 0)
                    goto error;
            }
            PyObject *t_rec = PyTuple_GET_ITEM(times, i);
            Py_INCREF(t_rec);
            if (asked) {
                if (ending_name == NULL) {
                    ending_name = name;
                    ending_i = i;
                }
                PyObject *ta = PyObject_GetAttr(slave, s_terminated_at);
                if (ta == NULL) {
                    Py_DECREF(t_rec);
                    goto error;
                }
                if (ta != Py_None) {
                    Py_DECREF(t_rec);
                    t_rec = ta;
                } else {
                    Py_DECREF(ta);
                }
            }
            if (rec != Py_None && record(recorder, rec, name, at, t_rec) < 0) {
                Py_DECREF(t_rec);
                goto error;
            }
            Py_DECREF(t_rec);
            if (chk != Py_None) {
                int ok = all_finite(chk);
                if (ok < 0)
                    goto error;
                if (!ok && check_failed(check_finite, PyTuple_GET_ITEM(op, 7), at) < 0)
                    goto error;
            }
            break;
        }
        case 5: {
            PyObject *t1 = PyTuple_GET_ITEM(times, PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 4)));
            if (record(recorder, PyTuple_GET_ITEM(op, 2), PyTuple_GET_ITEM(op, 1),
                       tk + PyLong_AsLongLong(PyTuple_GET_ITEM(op, 3)), t1) < 0)
                goto error;
            break;
        }
        case 6: {
            PyObject *chks = PyTuple_GET_ITEM(op, 2);
            for (Py_ssize_t j = 0; j < PyTuple_GET_SIZE(chks); j++) {
                int ok = all_finite(PyTuple_GET_ITEM(chks, j));
                if (ok < 0)
                    goto error;
                if (!ok) {
                    if (check_failed(check_finite, PyTuple_GET_ITEM(op, 1), tk) < 0)
                        goto error;
                    break;
                }
            }
            break;
        }
        case 7:
            push(op, times);
            break;
        case 8:
            if (gather(op, times, tv) < 0)
                goto error;
            break;
        case 10:
            hist_push(op, times);
            break;
        case 11:
            if (hist_gather(op, times, tv) < 0)
                goto error;
            break;
        case 9: {
            PyObject *packed = PyTuple_GET_ITEM(op, 1);
            const copy_spec *c = (const copy_spec *)PyBytes_AS_STRING(packed);
            Py_ssize_t m = PyBytes_GET_SIZE(packed) / (Py_ssize_t)sizeof(copy_spec);
            for (Py_ssize_t j = 0; j < m; j++)
                memset(c[j].dst, 0, (size_t)c[j].n);
            break;
        }
        default:
            PyErr_SetString(PyExc_ValueError, "tick: unknown operation");
            goto error;
        }
    }
    Py_XDECREF(rejected);
    if (ending_name != NULL)
        return Py_BuildValue("(iOn)", 4, ending_name, ending_i);
    Py_RETURN_NONE;
error:
    Py_XDECREF(rejected);
    return NULL;
}

/* ticks(entries, shift, end, stride, j, tabc, ctx, master, deadline): Master._run_planned's
 * loop over the ticks of one repeated segment of the plan, in C: for shift = shift, shift +
 * stride, ... < end and each entry (at, nxt, ops, offs) of the hyperperiod (from entry j in
 * the first one), the tick tk = shift + at at t = (ta + tk tb) / tc (tabc = (ta, tb, tc)),
 * with times (t, (ta + (tk + o) tb) / tc for o in offs), runs tick(ops, times, tk, ctx),
 * as the Python loop does; the caller makes sure that every numerator and tc are below
 * 2^53, where the division of the two doubles is the correctly rounded quotient, the float
 * that Python's int / int gives. Before each tick, master.stop_reason (set by a signal
 * handler, which runs in the slaves' Python code) is read as the Python loop reads it.
 * Returns
 *   (0, tick)                   the segment done; tick: the last tick + its nxt
 *   (1, tick, j, times, out)    tick() returned out (not None) at entry j
 *   (2, tick, shift, j)         the monotonic clock passed deadline (a progress report):
 *                               tick done (+ nxt); go on from (shift, j) (shift >= end:
 *                               that was the last tick)
 *   (3, tick, t)                master.stop_reason is set at tick (at time t)
 * An exception of tick() propagates, with master._tick set to the tick that raised. */
static PyObject *ticks(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 9 || !PyTuple_Check(args[0]) || !PyTuple_Check(args[5])
            || PyTuple_GET_SIZE(args[5]) != 3) {
        PyErr_SetString(PyExc_TypeError,
                        "ticks(entries, shift, end, stride, j, tabc, ctx, master, deadline)");
        return NULL;
    }
    PyObject *entries = args[0], *ctx = args[6], *master = args[7];
    long long shift = PyLong_AsLongLong(args[1]), end = PyLong_AsLongLong(args[2]);
    long long stride = PyLong_AsLongLong(args[3]);
    Py_ssize_t j = PyLong_AsSsize_t(args[4]);
    long long ta = PyLong_AsLongLong(PyTuple_GET_ITEM(args[5], 0));
    long long tb = PyLong_AsLongLong(PyTuple_GET_ITEM(args[5], 1));
    long long tc = PyLong_AsLongLong(PyTuple_GET_ITEM(args[5], 2));
    double deadline = PyFloat_AsDouble(args[8]);
    if (PyErr_Occurred())
        return NULL;
    const double dc = (double)tc;
    const Py_ssize_t n = PyTuple_GET_SIZE(entries);
    long long tk = shift;
    for (; shift < end; shift += stride, j = 0) {
        for (; j < n; j++) {
            PyObject *e = PyTuple_GET_ITEM(entries, j);
            PyObject *ops = PyTuple_GET_ITEM(e, 2), *offs = PyTuple_GET_ITEM(e, 3);
            tk = shift + PyLong_AsLongLong(PyTuple_GET_ITEM(e, 0));
            const double t = (double)(ta + tk * tb) / dc;
            PyObject *stop = PyObject_GetAttr(master, s_stop_reason);
            if (stop == NULL)
                goto fail;
            int stopping = stop != Py_None;
            Py_DECREF(stop);
            if (stopping)
                return Py_BuildValue("(iLd)", 3, tk, t);
            const Py_ssize_t no = PyTuple_GET_SIZE(offs);
            PyObject *times = PyTuple_New(1 + no);
            if (times == NULL)
                goto fail;
            for (Py_ssize_t i = 0; i <= no; i++) {
                double v = t;
                if (i > 0)
                    v = (double)(ta + (tk + PyLong_AsLongLong(PyTuple_GET_ITEM(offs, i - 1)))
                                 * tb) / dc;
                PyObject *f = PyFloat_FromDouble(v);
                if (f == NULL) {
                    Py_DECREF(times);
                    goto fail;
                }
                PyTuple_SET_ITEM(times, i, f);
            }
            PyObject *tko = PyLong_FromLongLong(tk);
            if (tko == NULL) {
                Py_DECREF(times);
                goto fail;
            }
            PyObject *a[4] = {ops, times, tko, ctx};
            PyObject *out = tick(self, a, 4);
            Py_DECREF(tko);
            if (out == NULL) {
                Py_DECREF(times);
                goto fail;
            }
            if (out != Py_None)
                return Py_BuildValue("(iLnNN)", 1, tk, j, times, out);
            Py_DECREF(out);
            Py_DECREF(times);
            tk += PyLong_AsLongLong(PyTuple_GET_ITEM(e, 1));
            if (deadline < INFINITY) {
                struct timespec ts;
                clock_gettime(CLOCK_MONOTONIC, &ts);  /* time.perf_counter's clock */
                if ((double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec >= deadline) {
                    long long s2 = shift;
                    Py_ssize_t j2 = j + 1;
                    if (j2 == n) {
                        s2 += stride;
                        j2 = 0;
                    }
                    return Py_BuildValue("(iLLn)", 2, tk, s2, j2);
                }
            }
        }
    }
    return Py_BuildValue("(iL)", 0, tk);
fail: {
        PyObject *type, *value, *tb_;
        PyErr_Fetch(&type, &value, &tb_);
        PyObject *tko = PyLong_FromLongLong(tk);
        if (tko == NULL || PyObject_SetAttr(master, s_tick, tko) < 0)
            PyErr_Clear();
        Py_XDECREF(tko);
        PyErr_Restore(type, value, tb_);
        return NULL;
    }
}

/* A native step (operation 12) of a slave that has nothing to do before a time: 1 while
 * t < *(const double *)ctx, else -2 (its continuation takes the step). The camera slave
 * between frames (CameraSlave.native_calls). */
static int skip_before(void *ctx, double t, double h)
{
    (void)h;
    return t < *(const double *)ctx ? 1 : -2;
}

/* A native step (operation 12) around a C step of the form int fn(void *arg, double h)
 * that returns 0 when it made the step (the DART slave's onorbit_do_step): ctx is an
 * oc_gate; 1 after a 0, else -2 with the code in err (the continuation reads it); -2 with
 * err 5 ("not taken") where fn or arg is NULL. */
typedef struct {
    int (*fn)(void *arg, double h);
    void *arg;
    long long err;
} oc_gate;

static int gate_step(void *ctx, double t, double h)
{
    oc_gate *g = (oc_gate *)ctx;
    (void)t;
    if (g->fn == NULL || g->arg == NULL) {
        g->err = 5;
        return -2;
    }
    g->err = g->fn(g->arg, h);
    return g->err == 0 ? 1 : -2;
}

/* A native step (operation 12) of a slave that waits for a new camera frame (the pbvs
 * goal): ctx is three double pointers (frame_time, detected, the last frame taken); 1 while
 * frame_time equals the last frame, detected <= 0.5 or frame_time < 0, else -2 (the
 * continuation takes the frame). */
static int frame_wait(void *ctx, double t, double h)
{
    const double *const *p = (const double *const *)ctx;
    const double ft = *p[0];
    (void)t;
    (void)h;
    return (ft == *p[2] || *p[1] <= 0.5 || ft < 0.0) ? 1 : -2;
}

static PyObject *helpers(PyObject *self, PyObject *unused)
{
    return Py_BuildValue("{sNsNsN}", "skip_before", PyLong_FromVoidPtr((void *)skip_before),
                         "gate_step", PyLong_FromVoidPtr((void *)gate_step),
                         "frame_wait", PyLong_FromVoidPtr((void *)frame_wait));
}

static PyMethodDef methods[] = {
    {"helpers", helpers, METH_NOARGS,
     "addresses of the native steps this module offers (see master_loop.c)"},
    {"tick", (PyCFunction)(void (*)(void))tick, METH_FASTCALL,
     "tick(ops, times, tick, ctx): one compiled tick (see master_loop.c)"},
    {"ticks", (PyCFunction)(void (*)(void))ticks, METH_FASTCALL,
     "ticks(entries, shift, end, stride, j, tabc, ctx, master, deadline): the ticks of a "
     "repeated segment (see master_loop.c)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_master_loop", NULL, -1, methods};

PyMODINIT_FUNC PyInit__master_loop(void)
{
    s_terminate_requested = PyUnicode_InternFromString("terminate_requested");
    s_terminated_at = PyUnicode_InternFromString("terminated_at");
    s_last_bucket = PyUnicode_InternFromString("last_bucket");
    s_pending_t = PyUnicode_InternFromString("pending_t");
    s_sample = PyUnicode_InternFromString("sample");
    s_n = PyUnicode_InternFromString("n");
    s_flush = PyUnicode_InternFromString("flush");
    s_deadline = PyUnicode_InternFromString("_deadline");
    s_stop_reason = PyUnicode_InternFromString("stop_reason");
    s_tick = PyUnicode_InternFromString("_tick");
    one = PyLong_FromLong(1);
    if (!s_terminate_requested || !s_terminated_at || !s_last_bucket || !s_pending_t
            || !s_sample || !s_n || !s_flush || !s_deadline || !s_stop_reason || !s_tick
            || !one)
        return NULL;
    return PyModule_Create(&module);
}
