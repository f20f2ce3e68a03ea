/* One co-simulation step of an FMU in one call from Python. Written for onorbit-cosim.
 *
 * FmuSlave (onorbit_cosim/cosim/fmu.py) builds a plan once per instance: the FMU's own
 * fmi?Set* / fmi?DoStep / fmi?Get* function pointers, the instance, and the value-reference
 * and value buffers its TypedBuffers own. oc_fmu_step makes, in this order, every set call
 * of the plan, the doStep, and (only when doStep returned OK or Warning and, FMI 3, no flag
 * is set) every get call: the same calls with the same arguments as FmuSlave's Python path,
 * in the same order. It stops at the first call that returns more than Warning, or after an
 * FMI 3 doStep that set eventHandlingNeeded, terminateSimulation or earlyReturn, and says
 * where (stop_index, stop_status); Python then finishes the step as it would have (errors,
 * discard, early return, events: onorbit_cosim/cosim/fmu_step.py).
 *
 * oc_fmu_update makes a plan's sets and then its gets, without a doStep: FmuSlave's
 * update_outputs (direct feedthrough), on a plan whose sets are the value sets only (no
 * fmi2SetRealInputDerivatives, which update_outputs does not call); it stops at the first
 * call that returns more than Warning, as oc_fmu_step does. It makes no call (returns 2) when
 * the outputs in the buffers are already those of the inputs in the buffers: *fresh (one
 * flag per instance, shared by its plans) is set by a complete oc_fmu_step whose plan
 * sets no input derivative (held) and by a complete oc_fmu_update, cleared at the start
 * of each oc_fmu_step / oc_fmu_update and by FmuSlave at every other FMI call, and each
 * value set copies the bytes it passed into its call's `last`; when *fresh is set and
 * every value buffer is bitwise its `last`, the sets would pass the FMU the very values
 * it computed its current outputs with (FMI 2.0 / 3.0: after doStep the outputs are those
 * at t + h of the inputs as set, held without derivatives; outputs depend on the state
 * and the inputs only), so the gets would return the numbers already in the buffers.
 *
 * Every function pointer is called with exactly its FMI signature. */
#include <stddef.h>
#include <string.h>
#include <stdbool.h>

typedef int (*fmi2_values_fn)(void *, const unsigned int *, size_t, void *);
typedef int (*fmi3_values_fn)(void *, const unsigned int *, size_t, void *, size_t);
typedef int (*fmi2_der_fn)(void *, const unsigned int *, size_t, const int *, const double *);
typedef int (*fmi2_step_fn)(void *, double, double, int);
typedef int (*fmi3_step_fn)(void *, double, double, bool, bool *, bool *, bool *, double *);

/* kind of a call */
enum {
    OC_FMI2 = 0,     /* fmi2Set/GetX(instance, vr, nvr, values) */
    OC_FMI3 = 1,     /* fmi3Set/GetX(instance, vr, nvr, values, nValues) */
    OC_FMI2_DER = 2  /* fmi2SetRealInputDerivatives(instance, vr, nvr, order, values) */
};

typedef struct {
    void *fn;
    long long kind;
    const unsigned int *vr;
    size_t n_vr;
    void *values;
    size_t n_values;
    const int *order; /* OC_FMI2_DER only */
    void *last;       /* value sets: the bytes passed at the last call (NULL: none kept) */
    size_t n_bytes;   /* their number */
} oc_call;

typedef struct {
    void *instance;
    void *do_step;
    long long fmi3;
    long long no_prior;     /* noSetFMUStatePriorToCurrentPoint */
    unsigned char *flags;   /* FMI 3: eventHandlingNeeded, terminateSimulation, earlyReturn */
    double *last_time;      /* FMI 3: lastSuccessfulTime */
    const oc_call *set;     /* the set calls, in order (input derivatives last) */
    size_t n_set;
    const oc_call *get;     /* the get calls, in order */
    size_t n_get;
    const double *times;    /* the step: currentCommunicationPoint, communicationStepSize */
    long long stop_index;   /* out: the call a step stopped at: set i, n_set (doStep), */
    long long stop_status;  /* n_set + 1 + j (get j); and that call's status */
    long long *fresh;       /* the instance's flag: outputs are those of the inputs kept in
                               the calls' `last` (NULL: the flag is not kept) */
    long long held;         /* step plans: 1 when no set is an input derivative */
} oc_plan;

static int oc_call_one(void *instance, const oc_call *c) {
    switch (c->kind) {
    case OC_FMI2:
        return ((fmi2_values_fn)c->fn)(instance, c->vr, c->n_vr, c->values);
    case OC_FMI3:
        return ((fmi3_values_fn)c->fn)(instance, c->vr, c->n_vr, c->values, c->n_values);
    default:
        return ((fmi2_der_fn)c->fn)(instance, c->vr, c->n_vr, c->order,
                                    (const double *)c->values);
    }
}

/* calls[0..n) in order; at the first status above Warning: stop_index = base + i, 1.
 * A call with `last` (a value set) copies the bytes it passed there. */
static int oc_calls(oc_plan *p, const oc_call *calls, size_t n, size_t base) {
    size_t i;
    int st;
    for (i = 0; i < n; i++) {
        st = oc_call_one(p->instance, &calls[i]);
        if (st > 1) {
            p->stop_index = (long long)(base + i);
            p->stop_status = st;
            return 1;
        }
        if (calls[i].last != NULL)
            memcpy(calls[i].last, calls[i].values, calls[i].n_bytes);
    }
    return 0;
}

/* every value set's buffer is bitwise the bytes its last call passed */
static int oc_same_inputs(const oc_plan *p) {
    size_t i;
    for (i = 0; i < p->n_set; i++) {
        const oc_call *c = &p->set[i];
        if (c->last == NULL || memcmp(c->last, c->values, c->n_bytes) != 0)
            return 0;
    }
    return 1;
}

/* 0: every call made, each returned OK or Warning. 1: stopped (stop_index, stop_status). */
int oc_fmu_step(oc_plan *p) {
    const double t = p->times[0], h = p->times[1];
    int st;
    if (p->fresh != NULL)
        *p->fresh = 0;
    if (oc_calls(p, p->set, p->n_set, 0))
        return 1;
    if (p->fmi3) {
        unsigned char *f = p->flags;
        st = ((fmi3_step_fn)p->do_step)(p->instance, t, h, p->no_prior != 0, (bool *)&f[0],
                                        (bool *)&f[1], (bool *)&f[2], p->last_time);
        if (st > 1 || f[0] || f[1] || f[2]) {
            p->stop_index = (long long)p->n_set;
            p->stop_status = st;
            return 1;
        }
    } else {
        st = ((fmi2_step_fn)p->do_step)(p->instance, t, h, (int)p->no_prior);
        if (st > 1) {
            p->stop_index = (long long)p->n_set;
            p->stop_status = st;
            return 1;
        }
    }
    if (oc_calls(p, p->get, p->n_get, p->n_set + 1))
        return 1;
    if (p->fresh != NULL)
        *p->fresh = p->held;
    return 0;
}

/* The sets, then the gets, no doStep (stop_index as oc_fmu_step's: set i, n_set + 1 + j);
 * no call when *fresh is set and the inputs are those of the last sets (see the top).
 * 0: every call made, each returned OK or Warning. 1: stopped. 2: no call needed. */
int oc_fmu_update(oc_plan *p) {
    if (p->fresh != NULL) {
        if (*p->fresh && oc_same_inputs(p))
            return 2;
        *p->fresh = 0;
    }
    if (oc_calls(p, p->set, p->n_set, 0) || oc_calls(p, p->get, p->n_get, p->n_set + 1))
        return 1;
    if (p->fresh != NULL)
        *p->fresh = 1;
    return 0;
}

/* FmuSlave.do_step / update_outputs without a Python frame, for the master's compiled tick
 * (master_loop.c, operations 12 and 13; FmuSlave.native_calls hands them out). The same
 * plans as the one-call Python path, and what that path does around them: (t, h) into
 * the plans' times, FmuSlave._time = t + h after a complete step (the slave keeps it in
 * *clock), and FmuSlave._n_logged (the FMU's log messages so far, *n_logged) noted
 * before the calls, for the error messages of a step that stopped: then -2, and Python
 * finishes the step as FmuSlave's one-call path does (FmuSlave._native_stopped). */
typedef struct {
    oc_plan *step;          /* the step plan of the instance's noSetFMUStatePriorToCurrentPoint */
    oc_plan *update;        /* the plan of update_outputs */
    double *times;          /* the plans' (t, h) */
    double *clock;          /* FmuSlave._time */
    const long long *n_logged;  /* FmuSlave._n_logged */
    long long since;        /* out: *n_logged before the last call */
} oc_native;

/* 1: stepped; -2: stopped (stop_index / stop_status of the step plan) */
int oc_native_step(void *ctx, double t, double h) {
    oc_native *c = (oc_native *)ctx;
    c->since = *c->n_logged;
    c->times[0] = t;
    c->times[1] = h;
    if (oc_fmu_step(c->step))
        return -2;
    *c->clock = t + h;
    return 1;
}

/* 1: done (calls made, or none needed); -2: stopped (the update plan's stop_index) */
int oc_native_update(void *ctx, double t) {
    oc_native *c = (oc_native *)ctx;
    (void)t;
    c->since = *c->n_logged;
    return oc_fmu_update(c->update) == 1 ? -2 : 1;
}
