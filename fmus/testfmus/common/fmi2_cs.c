/* FMI 2.0 co-simulation wrapper of a test model (see model.h). Written for this project.
 *
 * The instance follows the co-simulation state machine of the FMI 2.0 standard (section
 * 4.2.4): instantiated -> initializationMode -> slaveInitialized (stepComplete; stepFailed
 * after fmi2Discard) -> terminated, and error after fmi2Error. A function called in a state
 * the standard does not allow returns fmi2Error and logs "<function>: illegal call sequence
 * in state <state>"; so does setting a variable that may not be set in the current state
 * (parameters only before fmi2ExitInitializationMode, outputs never). A model that asks to
 * end the simulation makes fmi2DoStep return fmi2Discard with fmi2GetBooleanStatus
 * (fmi2Terminated) true and fmi2LastSuccessfulTime the time it reached (FMI 2.0 4.2.3). */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "model.h"

enum { S_INSTANTIATED = 1, S_INIT = 2, S_STEP = 4, S_FAILED = 8, S_TERMINATED = 16, S_ERROR = 32 };

typedef struct {
    ModelData m;  /* first member: a Comp* is a ModelData* */
    fmi2CallbackFunctions cb;
    int mode;
    int terminated; /* the model asked to end the simulation (fmi2Terminated) */
} Comp;

static const char *mode_name(int mode) {
    switch (mode) {
    case S_INSTANTIATED: return "instantiated";
    case S_INIT: return "initializationMode";
    case S_STEP: return "stepComplete";
    case S_FAILED: return "stepFailed";
    case S_TERMINATED: return "terminated";
    default: return "error";
    }
}

static void log_fmi2(ModelData *m, int status, const char *message) {
    Comp *c = (Comp *)m;
    if (c->cb.logger)
        c->cb.logger(c->cb.componentEnvironment, m->instance_name, (fmi2Status)status,
                     status >= MODEL_ERROR ? "logStatusError" : "logAll", message);
}

static int allowed(Comp *k, int mask, const char *fn) {
    if (!k) return 0;
    if (k->mode & mask) return 1;
    model_log(&k->m, MODEL_ERROR, "%s: illegal call sequence in state %s", fn, mode_name(k->mode));
    return 0;
}

#define REQUIRE(MASK)                                                                        \
    Comp *k = (Comp *)c;                                                                     \
    if (!allowed(k, (MASK), __func__)) return fmi2Error

static fmi2Status finish(Comp *k, int st) {
    if (st >= MODEL_ERROR) k->mode = S_ERROR;
    return (fmi2Status)st;
}

static void refresh(Comp *c) {
    if (!c->m.outputs_valid) {
        model_update_outputs(&c->m);
        c->m.outputs_valid = 1;
    }
}

#define GET_MODES (S_INIT | S_STEP | S_FAILED | S_TERMINATED | S_ERROR)
#define SET_MODES (S_INSTANTIATED | S_INIT | S_STEP)

static int check_vr(Comp *c, fmi2ValueReference vr, char type, int set, const char *fn) {
    if (vr >= N_VARS || VR_TYPE[vr] != type) {
        model_log(&c->m, MODEL_ERROR, "%s: invalid value reference %u", fn, vr);
        return 0;
    }
    if (set) {
        int mask = VR_CAUS[vr] == 'p' ? (S_INSTANTIATED | S_INIT)
                   : VR_CAUS[vr] == 'i' ? SET_MODES : 0;
        if (!(c->mode & mask)) {
            model_log(&c->m, MODEL_ERROR, "%s: value reference %u (causality %s) cannot be set "
                      "in state %s", fn, vr, VR_CAUS[vr] == 'p' ? "parameter" : VR_CAUS[vr] == 'i'
                      ? "input" : "output", mode_name(c->mode));
            return 0;
        }
    }
    return 1;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)resources; (void)visible; (void)loggingOn;
    if (type != fmi2CoSimulation || !guid || strcmp(guid, MODEL_GUID) != 0) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              "wrong FMU type or GUID");
        return NULL;
    }
    Comp *c = (Comp *)calloc(1, sizeof(Comp));
    if (!c) return NULL;
    if (functions) c->cb = *functions;
    strncpy(c->m.instance_name, name ? name : MODEL_NAME, sizeof(c->m.instance_name) - 1);
    c->m.log = log_fmi2;
    model_reset_values(&c->m);
    c->m.outputs_valid = 0;
    c->mode = S_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    REQUIRE(S_INSTANTIATED);
    k->m.s.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    REQUIRE(S_INSTANTIATED);
    k->mode = S_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    REQUIRE(S_INIT);
    int st = model_initialize(&k->m);
    k->m.outputs_valid = 0;
    k->mode = S_STEP;
    return finish(k, st);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    REQUIRE(S_STEP | S_FAILED);
    k->mode = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Comp *k = (Comp *)c;
    if (!k) return fmi2Error;
    model_reset_values(&k->m);
    k->m.outputs_valid = 0;
    k->terminated = 0;
    k->mode = S_INSTANTIATED;
    return fmi2OK;
}

#define GETTER(NAME, T, TYPECH, EXPR)                                                        \
    fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, T value[]) {   \
        REQUIRE(GET_MODES);                                                                  \
        refresh(k);                                                                          \
        for (size_t i = 0; i < n; ++i) {                                                     \
            if (!check_vr(k, vr[i], TYPECH, 0, __func__)) return fmi2Error;                 \
            size_t o = (size_t)VR_OFFSET[vr[i]];                                             \
            value[i] = (EXPR);                                                               \
        }                                                                                    \
        return fmi2OK;                                                                       \
    }
/* BODY stores value[i]; it sets changed_ when it stored something new. A numeric set
 * (NUM_BODY) stores a value only if its bits differ from the stored one, so that a set of
 * the values already held (a Gauss-Seidel master's feedthrough refresh after a step) keeps
 * the outputs valid and costs no model evaluation: they are those of the same inputs. */
#define SETTER(NAME, T, TYPECH, BODY)                                                        \
    fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n,                \
                    const T value[]) {                                                       \
        REQUIRE(SET_MODES);                                                                  \
        int changed_ = 0;                                                                    \
        for (size_t i = 0; i < n; ++i) {                                                     \
            if (!check_vr(k, vr[i], TYPECH, 1, __func__)) return fmi2Error;                 \
            size_t o = (size_t)VR_OFFSET[vr[i]];                                             \
            BODY;                                                                            \
        }                                                                                    \
        if (changed_) k->m.outputs_valid = 0;                                                \
        return fmi2OK;                                                                       \
    }
#define NUM_BODY(EXPR)                                                                       \
    {                                                                                        \
        const double nv_ = (EXPR);                                                           \
        if (memcmp(&k->m.s.v[o], &nv_, sizeof nv_) != 0) {                                   \
            k->m.s.v[o] = nv_;                                                               \
            changed_ = 1;                                                                    \
        }                                                                                    \
    }

/* Real gets and sets copy each run of value references that VR_RUN (vars.h) says are of one
 * type and causality with consecutive storage as one block: the first reference of the run
 * is checked as check_vr checks every one (then, for a set, its causality against the
 * state), the others are that of the first plus their distance in vr[] (compared, one by
 * one). The same values stored and returned as the element-wise loop of the other types,
 * the same errors (a reference outside a run takes that loop's check); an FMU with arrays
 * of inputs (the Perturbation FMU: 326 Real inputs per step) spent some 15 instructions
 * per value in the loop. */
static size_t run_length(const fmi2ValueReference vr[], size_t i, size_t n) {
    const fmi2ValueReference v = vr[i];
    size_t m = (size_t)VR_RUN[v];
    if (m > n - i) m = n - i;
    size_t j = 1;
    while (j < m && vr[i + j] == v + (fmi2ValueReference)j) ++j;
    return j;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       fmi2Real value[]) {
    REQUIRE(GET_MODES);
    refresh(k);
    for (size_t i = 0; i < n;) {
        if (!check_vr(k, vr[i], 'r', 0, __func__)) return fmi2Error;
        const size_t m = run_length(vr, i, n);
        memcpy(&value[i], &k->m.s.v[VR_OFFSET[vr[i]]], m * sizeof(double));
        i += m;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    REQUIRE(SET_MODES);
    int changed_ = 0;
    for (size_t i = 0; i < n;) {
        if (!check_vr(k, vr[i], 'r', 1, __func__)) return fmi2Error;
        const size_t m = run_length(vr, i, n);
        double *dst = &k->m.s.v[VR_OFFSET[vr[i]]];
        /* NUM_BODY's bitwise test, on the block: a value is stored when its bits differ
         * (storing equal bits changes nothing) */
        if (memcmp(dst, &value[i], m * sizeof(double)) != 0) {
            memcpy(dst, &value[i], m * sizeof(double));
            changed_ = 1;
        }
        i += m;
    }
    if (changed_) k->m.outputs_valid = 0;
    return fmi2OK;
}

GETTER(fmi2GetInteger, fmi2Integer, 'i', (fmi2Integer)k->m.s.v[o])
GETTER(fmi2GetBoolean, fmi2Boolean, 'b', k->m.s.v[o] != 0.0 ? fmi2True : fmi2False)
GETTER(fmi2GetString, fmi2String, 's', k->m.s.str[o])
SETTER(fmi2SetInteger, fmi2Integer, 'i', NUM_BODY((double)value[i]))
SETTER(fmi2SetBoolean, fmi2Boolean, 'b', NUM_BODY(value[i] ? 1.0 : 0.0))
SETTER(fmi2SetString, fmi2String, 's', {
    changed_ = 1;
    const char *s = value[i] ? value[i] : "";
    if (strlen(s) >= MODEL_STR_CAP) {
        model_log(&k->m, MODEL_ERROR, "fmi2SetString: value reference %u: a String of %zu bytes "
                  "is longer than this FMU's %d", vr[i], strlen(s), MODEL_STR_CAP - 1);
        return fmi2Error;
    }
    strcpy(k->m.s.str[o], s);
})

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    REQUIRE(S_INSTANTIATED | S_INIT | S_STEP | S_FAILED | S_TERMINATED | S_ERROR);
    (void)k;
    if (!*state) *state = malloc(sizeof(ModelState));
    if (!*state) return fmi2Error;
    memcpy(*state, &((Comp *)c)->m.s, sizeof(ModelState));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    REQUIRE(S_INSTANTIATED | S_INIT | S_STEP | S_FAILED | S_TERMINATED | S_ERROR);
    memcpy(&k->m.s, state, sizeof(ModelState));
    if (k->mode & (S_FAILED | S_ERROR)) k->mode = S_STEP; /* the way back after a discard */
    k->terminated = 0;
    k->m.outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c;
    free(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)c; (void)state;
    *size = sizeof(ModelState);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size) {
    if (size != sizeof(ModelState)) {
        model_log(&((Comp *)c)->m, MODEL_ERROR, "serialized state has the wrong size");
        return fmi2Error;
    }
    memcpy(bytes, state, sizeof(ModelState));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state) {
    if (size != sizeof(ModelState)) {
        model_log(&((Comp *)c)->m, MODEL_ERROR, "serialized state has the wrong size");
        return fmi2Error;
    }
    if (!*state) *state = malloc(sizeof(ModelState));
    if (!*state) return fmi2Error;
    memcpy(*state, bytes, sizeof(ModelState));
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dz[], fmi2Real du[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dz; (void)du;
    model_log(&((Comp *)c)->m, MODEL_ERROR, "directional derivatives are not provided");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    REQUIRE(SET_MODES);
    for (size_t i = 0; i < n; ++i) {
        if (!check_vr(k, vr[i], 'r', 1, __func__)) return fmi2Error;
        if (VR_CAUS[vr[i]] != 'i') {
            model_log(&k->m, MODEL_ERROR, "fmi2SetRealInputDerivatives: value reference %u is "
                      "not an input", vr[i]);
            return fmi2Error;
        }
        if (order[i] != 1) {
            model_log(&k->m, MODEL_ERROR, "only first-order input derivatives are supported");
            return fmi2Error;
        }
        k->m.s.der[VR_OFFSET[vr[i]]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    REQUIRE(S_STEP | S_FAILED | S_TERMINATED | S_ERROR);
    if (n == 0) return fmi2OK;
    model_log(&k->m, MODEL_ERROR, "output derivatives are not provided");
    return fmi2Error;
}

/* stepComplete only; currentCommunicationPoint must be the slave's time (FMI 2.0 4.2.2) */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    REQUIRE(S_STEP);
    if (fabs(t - k->m.s.time) > 1e-9 * fmax(1.0, fabs(t)) || !(h > 0.0)) {
        model_log(&k->m, MODEL_ERROR, "fmi2DoStep: currentCommunicationPoint = %.17g, "
                  "communicationStepSize = %.17g: expected the current time %.17g and a step > 0",
                  t, h, k->m.s.time);
        return fmi2Error;
    }
    k->m.terminate_requested = 0;
    k->m.early_return_time = -INFINITY;
    int st = model_do_step(&k->m, t, h);
    if (st <= MODEL_WARNING) {
        k->m.s.time = t + h;
        k->m.s.n_steps += 1;
        if (k->m.terminate_requested) {
            k->terminated = 1;
            st = MODEL_DISCARD;
        }
    }
    if (st == MODEL_DISCARD) k->mode = S_FAILED;
    if (!k->m.outputs_stateless || st > MODEL_WARNING) k->m.outputs_valid = 0;
    return finish(k, st);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    REQUIRE(0); /* no asynchronous steps: never pending */
    return fmi2Error;
}

#define STATUS_MODES (S_STEP | S_FAILED | S_TERMINATED)

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    REQUIRE(STATUS_MODES);
    if (s == fmi2DoStepStatus) {
        *value = k->mode == S_FAILED ? fmi2Discard : fmi2OK;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    REQUIRE(STATUS_MODES);
    if (s == fmi2LastSuccessfulTime) {
        *value = k->m.s.time;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    REQUIRE(STATUS_MODES);
    (void)k;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    REQUIRE(STATUS_MODES);
    if (s == fmi2Terminated) {
        *value = k->terminated ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    REQUIRE(STATUS_MODES);
    (void)k;
    return fmi2Discard;
}
