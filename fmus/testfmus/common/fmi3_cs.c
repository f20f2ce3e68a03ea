/* FMI 3.0 co-simulation wrapper of a test model (see model.h). Written for this project.
 *
 * The instance follows the life cycle of the FMI 3.0 standard (section 4.2, "State Machine
 * for Co-Simulation"): Instantiated -> [Configuration Mode ->] Instantiated -> Initialization
 * Mode -> Step Mode (Event Mode only when the importer instantiated with eventModeUsed; the
 * FMUs declare hasEventMode="false" and have no events) -> Terminated. A function called in
 * a state the standard does not allow returns fmi3Error and logs "<function>: illegal call
 * sequence in state <state>"; so does setting a variable whose causality may not be set in
 * the current state (structural parameters only in Configuration Mode; parameters only
 * before the end of Initialization Mode; outputs never). Scheduled Execution, clocks, Model
 * Exchange and derivatives are not provided and return fmi3Error with a message. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#include "model.h"

enum {
    S_INSTANTIATED = 1, S_CONFIGURATION = 2, S_INIT = 4, S_STEP = 8, S_EVENT = 16,
    S_DISCARDED = 32, S_TERMINATED = 64, S_ERROR = 128
};

typedef struct {
    ModelData m; /* first member: an Inst* is a ModelData* */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
    int mode;
    int event_mode_used;
} Inst;

static const char *mode_name(int mode) {
    switch (mode) {
    case S_INSTANTIATED: return "Instantiated";
    case S_CONFIGURATION: return "Configuration Mode";
    case S_INIT: return "Initialization Mode";
    case S_STEP: return "Step Mode";
    case S_EVENT: return "Event Mode";
    case S_DISCARDED: return "Step Mode after a discarded step";
    case S_TERMINATED: return "Terminated";
    default: return "an error state";
    }
}

static void log_fmi3(ModelData *m, int status, const char *message) {
    Inst *c = (Inst *)m;
    if (c->logger)
        c->logger(c->env, (fmi3Status)status,
                  status >= MODEL_ERROR ? "logStatusError" : "logAll", message);
}

static int allowed(Inst *k, int mask, const char *fn) {
    if (!k) return 0;
    if (k->mode & mask) return 1;
    model_log(&k->m, MODEL_ERROR, "%s: illegal call sequence in state %s", fn, mode_name(k->mode));
    return 0;
}

#define REQUIRE(MASK)                                                                        \
    Inst *k = (Inst *)c;                                                                     \
    if (!allowed(k, (MASK), __func__)) return fmi3Error

/* a model status ends the instance in the error state from fmiError on */
static fmi3Status finish(Inst *k, int st) {
    if (st >= MODEL_ERROR) k->mode = S_ERROR;
    return (fmi3Status)st;
}

static void refresh(Inst *c) {
    if (!c->m.outputs_valid) {
        model_update_outputs(&c->m);
        c->m.outputs_valid = 1;
    }
}

static fmi3Status unsupported(fmi3Instance instance, const char *what) {
    if (instance) model_log(&((Inst *)instance)->m, MODEL_ERROR, "%s is not supported", what);
    return fmi3Error;
}

#define GET_MODES (S_INIT | S_CONFIGURATION | S_STEP | S_EVENT | S_DISCARDED | S_TERMINATED)

/* may variable r be set now (FMI 3.0 section 2.3: which variables can be set in which state) */
static int settable(Inst *k, fmi3ValueReference r, const char *fn) {
    int mask;
    switch (VR_CAUS[r]) {
    case 'S': mask = S_CONFIGURATION; break;
    case 'p': mask = S_INSTANTIATED | S_INIT; break;
    case 'i': mask = S_INSTANTIATED | S_INIT | S_STEP | S_EVENT; break;
    default: mask = 0; break;
    }
    if (k->mode & mask) return 1;
    model_log(&k->m, MODEL_ERROR, "%s: value reference %u (causality %s) cannot be set in state %s",
              fn, r, VR_CAUS[r] == 'S' ? "structuralParameter" : VR_CAUS[r] == 'p' ? "parameter"
              : VR_CAUS[r] == 'i' ? "input" : "output/independent", mode_name(k->mode));
    return 0;
}

/* Walk the value references of a get (GET 1) or set (GET 0) of type TYPECH, checking types,
 * states and the total number of values; BODY sees r (value reference), idx (index into
 * values[]) and o (index into the variable's storage). */
#define ACCESS(GET, TYPECH, BODY)                                                            \
    Inst *k = (Inst *)c;                                                                     \
    if (!allowed(k, (GET) ? GET_MODES : (S_INSTANTIATED | S_CONFIGURATION | S_INIT | S_STEP  \
                                         | S_EVENT), __func__))                              \
        return fmi3Error;                                                                    \
    if (GET) refresh(k);                                                                     \
    int track_ = 0, changed_ = 0;                                                            \
    (void)track_; (void)changed_;                                                            \
    size_t idx = 0;                                                                          \
    for (size_t i = 0; i < nvr; ++i) {                                                       \
        fmi3ValueReference r = vr[i];                                                        \
        if (r >= N_VARS || (VR_TYPE[r] != TYPECH && !((GET) && TYPECH == 'r'                 \
                                                      && VR_TYPE[r] == 't'))) {              \
            model_log(&k->m, MODEL_ERROR, "%s: invalid value reference %u", __func__, r);   \
            return fmi3Error;                                                                \
        }                                                                                    \
        if (!(GET) && !settable(k, r, __func__)) return fmi3Error;                           \
        size_t n = VR_TYPE[r] == 't' ? 1 : model_var_size(&k->m, r);                         \
        for (size_t j = 0; j < n; ++j, ++idx) {                                              \
            if (idx >= nValues) {                                                            \
                model_log(&k->m, MODEL_ERROR, "%s: nValues = %zu is too small", __func__,   \
                          nValues);                                                          \
                return fmi3Error;                                                            \
            }                                                                                \
            size_t o = (size_t)VR_OFFSET[r] + j;                                             \
            (void)o;                                                                         \
            BODY;                                                                            \
        }                                                                                    \
    }                                                                                        \
    if (idx != nValues) {                                                                    \
        model_log(&k->m, MODEL_ERROR, "%s: nValues = %zu, the variables have %zu values",   \
                  __func__, nValues, idx);                                                   \
        return fmi3Error;                                                                    \
    }                                                                                        \
    /* a set invalidates the outputs unless it tracked its values (track_: numeric       \
     * setters) and none changed bit for bit (changed_)                                  */ \
    if (!(GET) && (!track_ || changed_)) k->m.outputs_valid = 0;                             \
    return fmi3OK;

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res,
                                          fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment env, fmi3LogMessageCallback log) {
    (void)name; (void)token; (void)res; (void)visible; (void)loggingOn;
    if (log) log(env, fmi3Error, "logStatusError", "Model Exchange is not supported");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
                                         fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference req[], size_t nreq,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback upd) {
    (void)res; (void)visible; (void)loggingOn; (void)req; (void)nreq; (void)upd;
    if (!token || strcmp(token, MODEL_GUID) != 0) {
        if (log) log(env, fmi3Error, "logStatusError", "wrong instantiation token");
        return NULL;
    }
    Inst *c = (Inst *)calloc(1, sizeof(Inst));
    if (!c) return NULL;
    c->env = env;
    c->logger = log;
    strncpy(c->m.instance_name, name ? name : MODEL_NAME, sizeof(c->m.instance_name) - 1);
    c->m.log = log_fmi3;
    c->m.early_return_allowed = earlyReturnAllowed ? 1 : 0;
    c->event_mode_used = eventModeUsed ? 1 : 0;
    c->m.event_mode_used = c->event_mode_used;
    model_reset_values(&c->m);
    c->m.outputs_valid = 0;
    c->mode = S_INSTANTIATED;
    return c;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String res,
                                               fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment env,
                                               fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback cu,
                                               fmi3LockPreemptionCallback lp,
                                               fmi3UnlockPreemptionCallback up) {
    (void)name; (void)token; (void)res; (void)visible; (void)loggingOn; (void)cu; (void)lp;
    (void)up;
    if (log) log(env, fmi3Error, "logStatusError", "Scheduled Execution is not supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) { free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDefined, fmi3Float64 tol,
                                       fmi3Float64 start, fmi3Boolean stopDefined,
                                       fmi3Float64 stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    REQUIRE(S_INSTANTIATED);
    k->m.s.time = start;
    k->mode = S_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    REQUIRE(S_INIT);
    int st = model_initialize(&k->m);
    k->m.outputs_valid = 0;
    k->mode = k->event_mode_used ? S_EVENT : S_STEP;
    return finish(k, st);
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    REQUIRE(S_STEP);
    if (!k->event_mode_used) {
        model_log(&k->m, MODEL_ERROR, "fmi3EnterEventMode: illegal call sequence: the instance "
                  "was created with eventModeUsed = false");
        return fmi3Error;
    }
    k->mode = S_EVENT;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    REQUIRE(S_EVENT);
    k->mode = S_STEP;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    REQUIRE(S_STEP | S_EVENT | S_DISCARDED);
    k->mode = S_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    Inst *k = (Inst *)c;
    if (!k) return fmi3Error;
    model_reset_values(&k->m);
    k->m.outputs_valid = 0;
    k->mode = S_INSTANTIATED;
    return fmi3OK;
}

#define GETTER(NAME, T, TYPECH, EXPR)                                                        \
    fmi3Status NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, T values[],    \
                    size_t nValues) {                                                        \
        ACCESS(1, TYPECH, values[idx] = (EXPR))                                              \
    }
/* A numeric set stores a value only if its bits differ from the stored one and keeps the
 * outputs valid when no value changed: a feedthrough refresh that sets the inputs of the
 * step just made (a Gauss-Seidel master's update after the step) then costs no model
 * evaluation. The outputs are those of the same inputs, bit for bit. */
#define SETTER(NAME, T, TYPECH, ST, LHS, EXPR)                                               \
    fmi3Status NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,               \
                    const T values[], size_t nValues) {                                      \
        ACCESS(0, TYPECH, {                                                                  \
            const ST nv_ = (EXPR);                                                           \
            track_ = 1;                                                                      \
            if (memcmp(&(LHS), &nv_, sizeof nv_) != 0) {                                     \
                LHS = nv_;                                                                   \
                changed_ = 1;                                                                \
            }                                                                                \
        })                                                                                   \
    }

GETTER(fmi3GetFloat64, fmi3Float64, 'r', VR_TYPE[r] == 't' ? k->m.s.time : k->m.s.v[o])
GETTER(fmi3GetFloat32, fmi3Float32, 'f', (fmi3Float32)k->m.s.v[o])
GETTER(fmi3GetInt8, fmi3Int8, 'a', (fmi3Int8)k->m.s.v[o])
GETTER(fmi3GetUInt8, fmi3UInt8, 'A', (fmi3UInt8)k->m.s.v[o])
GETTER(fmi3GetInt16, fmi3Int16, 'h', (fmi3Int16)k->m.s.v[o])
GETTER(fmi3GetUInt16, fmi3UInt16, 'H', (fmi3UInt16)k->m.s.v[o])
GETTER(fmi3GetInt32, fmi3Int32, 'i', (fmi3Int32)k->m.s.v[o])
GETTER(fmi3GetUInt32, fmi3UInt32, 'I', (fmi3UInt32)k->m.s.v[o])
GETTER(fmi3GetInt64, fmi3Int64, 'l', k->m.s.i64[o])
GETTER(fmi3GetUInt64, fmi3UInt64, 'L', k->m.s.u64[o])
GETTER(fmi3GetBoolean, fmi3Boolean, 'b', k->m.s.v[o] != 0.0)
GETTER(fmi3GetString, fmi3String, 's', k->m.s.str[o])

SETTER(fmi3SetFloat64, fmi3Float64, 'r', double, k->m.s.v[o], values[idx])
SETTER(fmi3SetFloat32, fmi3Float32, 'f', double, k->m.s.v[o], (double)values[idx])
SETTER(fmi3SetInt8, fmi3Int8, 'a', double, k->m.s.v[o], (double)values[idx])
SETTER(fmi3SetUInt8, fmi3UInt8, 'A', double, k->m.s.v[o], (double)values[idx])
SETTER(fmi3SetInt16, fmi3Int16, 'h', double, k->m.s.v[o], (double)values[idx])
SETTER(fmi3SetUInt16, fmi3UInt16, 'H', double, k->m.s.v[o], (double)values[idx])
SETTER(fmi3SetInt32, fmi3Int32, 'i', double, k->m.s.v[o], (double)values[idx])
SETTER(fmi3SetUInt32, fmi3UInt32, 'I', double, k->m.s.v[o], (double)values[idx])
SETTER(fmi3SetInt64, fmi3Int64, 'l', fmi3Int64, k->m.s.i64[o], values[idx])
SETTER(fmi3SetUInt64, fmi3UInt64, 'L', fmi3UInt64, k->m.s.u64[o], values[idx])
SETTER(fmi3SetBoolean, fmi3Boolean, 'b', double, k->m.s.v[o], values[idx] ? 1.0 : 0.0)

fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues) {
    ACCESS(0, 's', {
        const char *s = values[idx] ? values[idx] : "";
        if (strlen(s) >= MODEL_STR_CAP) {
            model_log(&k->m, MODEL_ERROR, "fmi3SetString: value reference %u: a String of %zu "
                      "bytes is longer than this FMU's %d", r, strlen(s), MODEL_STR_CAP - 1);
            return fmi3Error;
        }
        strcpy(k->m.s.str[o], s);
    })
}

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         size_t sizes[], fmi3Binary values[], size_t nValues) {
    ACCESS(1, 'x', { sizes[idx] = k->m.s.bin_len[o]; values[idx] = k->m.s.bin[o]; })
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const size_t sizes[], const fmi3Binary values[], size_t nValues) {
    ACCESS(0, 'x', {
        if (sizes[idx] > MODEL_BIN_CAP) {
            model_log(&k->m, MODEL_ERROR, "fmi3SetBinary: value reference %u: %zu bytes exceed "
                      "this FMU's %d", r, sizes[idx], MODEL_BIN_CAP);
            return fmi3Error;
        }
        if (sizes[idx]) memcpy(k->m.s.bin[o], values[idx], sizes[idx]);
        k->m.s.bin_len[o] = sizes[idx];
    })
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    (void)vr; (void)nvr; (void)values;
    return unsupported(c, "Clock");
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    (void)vr; (void)nvr; (void)values;
    return unsupported(c, "Clock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n) {
    (void)vr; (void)n;
    return unsupported(c, "fmi3GetNumberOfVariableDependencies");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dep, size_t e1[],
                                       fmi3ValueReference ind[], size_t e2[],
                                       fmi3DependencyKind kinds[], size_t n) {
    (void)dep; (void)e1; (void)ind; (void)e2; (void)kinds; (void)n;
    return unsupported(c, "fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    REQUIRE(S_INSTANTIATED | S_INIT | S_STEP | S_EVENT | S_DISCARDED | S_TERMINATED | S_ERROR);
    if (!*state) *state = malloc(sizeof(ModelState));
    if (!*state) return fmi3Error;
    memcpy(*state, &k->m.s, sizeof(ModelState));
    return fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    REQUIRE(S_INSTANTIATED | S_INIT | S_STEP | S_EVENT | S_DISCARDED | S_TERMINATED | S_ERROR);
    memcpy(&k->m.s, state, sizeof(ModelState));
    if (k->mode & (S_DISCARDED | S_ERROR)) k->mode = S_STEP; /* the FMI 3 way back */
    k->m.outputs_valid = 0;
    return fmi3OK;
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    (void)c;
    free(*state);
    *state = NULL;
    return fmi3OK;
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size) {
    (void)c; (void)state;
    *size = sizeof(ModelState);
    return fmi3OK;
}
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[],
                                 size_t size) {
    if (size != sizeof(ModelState)) return unsupported(c, "a serialized state of this size");
    memcpy(bytes, state, sizeof(ModelState));
    return fmi3OK;
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size,
                                   fmi3FMUState *state) {
    if (size != sizeof(ModelState)) return unsupported(c, "a serialized state of this size");
    if (!*state) *state = malloc(sizeof(ModelState));
    if (!*state) return fmi3Error;
    memcpy(*state, bytes, sizeof(ModelState));
    return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                        const fmi3ValueReference k[], size_t nk,
                                        const fmi3Float64 seed[], size_t ns,
                                        fmi3Float64 sens[], size_t nsens) {
    (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)sens; (void)nsens;
    return unsupported(c, "fmi3GetDirectionalDerivative");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                    const fmi3ValueReference k[], size_t nk,
                                    const fmi3Float64 seed[], size_t ns,
                                    fmi3Float64 sens[], size_t nsens) {
    (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)sens; (void)nsens;
    return unsupported(c, "fmi3GetAdjointDerivative");
}

/* Configuration Mode from Instantiated only (no Reconfiguration Mode: the structural
 * parameters are fixed). Leaving it checks every array against its capacity. */
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    REQUIRE(S_INSTANTIATED);
    k->mode = S_CONFIGURATION;
    return fmi3OK;
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    REQUIRE(S_CONFIGURATION);
    for (unsigned r = 0; r < N_VARS; ++r) {
        if (VR_SIZE_REF[r] < 0) continue;
        size_t n = model_var_size(&k->m, r);
        if (n < 1 || n > (size_t)VR_SIZE[r]) {
            model_log(&k->m, MODEL_ERROR, "fmi3ExitConfigurationMode: a structural parameter "
                      "sizes value reference %u to %zu elements; allowed 1..%d", r, n, VR_SIZE[r]);
            return fmi3Error;
        }
    }
    k->mode = S_INSTANTIATED;
    return fmi3OK;
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                  fmi3Float64 iv[], fmi3IntervalQualifier q[]) {
    (void)vr; (void)n; (void)iv; (void)q;
    return unsupported(c, "clocks");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                   fmi3UInt64 cnt[], fmi3UInt64 res[],
                                   fmi3IntervalQualifier q[]) {
    (void)vr; (void)n; (void)cnt; (void)res; (void)q;
    return unsupported(c, "clocks");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                               fmi3Float64 s[]) {
    (void)vr; (void)n; (void)s;
    return unsupported(c, "clocks");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                fmi3UInt64 cnt[], fmi3UInt64 res[]) {
    (void)vr; (void)n; (void)cnt; (void)res;
    return unsupported(c, "clocks");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                  const fmi3Float64 iv[]) {
    (void)vr; (void)n; (void)iv;
    return unsupported(c, "clocks");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                   const fmi3UInt64 cnt[], const fmi3UInt64 res[]) {
    (void)vr; (void)n; (void)cnt; (void)res;
    return unsupported(c, "clocks");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                               const fmi3Float64 s[]) {
    (void)vr; (void)n; (void)s;
    return unsupported(c, "clocks");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                const fmi3UInt64 cnt[], const fmi3UInt64 res[]) {
    (void)vr; (void)n; (void)cnt; (void)res;
    return unsupported(c, "clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) {
    REQUIRE(S_EVENT);
    return fmi3OK;
}
/* an event signalled by doStep is handled here (m->on_event); no time events, no further
 * iteration: one call settles Event Mode */
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *needUpdate,
                                    fmi3Boolean *terminate, fmi3Boolean *nominalsChanged,
                                    fmi3Boolean *valuesChanged, fmi3Boolean *nextDefined,
                                    fmi3Float64 *next) {
    REQUIRE(S_EVENT);
    if (k->m.s.event_pending) {
        if (k->m.on_event) k->m.on_event(&k->m);
        k->m.s.event_pending = 0;
        k->m.outputs_valid = 0;
    }
    if (needUpdate) *needUpdate = fmi3False;
    if (terminate) *terminate = fmi3False;
    if (nominalsChanged) *nominalsChanged = fmi3False;
    if (valuesChanged) *valuesChanged = fmi3False;
    if (nextDefined) *nextDefined = fmi3False;
    if (next) *next = 0.0;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { return unsupported(c, "Model Exchange"); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean a, fmi3Boolean *b,
                                       fmi3Boolean *d) {
    (void)a; (void)b; (void)d;
    return unsupported(c, "Model Exchange");
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) {
    (void)t;
    return unsupported(c, "Model Exchange");
}
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) {
    (void)x; (void)n;
    return unsupported(c, "Model Exchange");
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 d[], size_t n) {
    (void)d; (void)n;
    return unsupported(c, "Model Exchange");
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n) {
    (void)z; (void)n;
    return unsupported(c, "Model Exchange");
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    (void)x; (void)n;
    return unsupported(c, "Model Exchange");
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    (void)x; (void)n;
    return unsupported(c, "Model Exchange");
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    (void)c;
    *n = 0;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    (void)c;
    *n = 0;
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)vr; (void)orders; (void)values; (void)nValues;
    REQUIRE(S_STEP | S_DISCARDED | S_TERMINATED);
    return nvr == 0 ? fmi3OK : unsupported(c, "output derivatives");
}

/* Step Mode only; currentCommunicationPoint must be the instance's time (FMI 3.0 4.2.1). */
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetPrior;
    REQUIRE(S_STEP);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = k->m.s.time;
    if (fabs(t - k->m.s.time) > 1e-9 * fmax(1.0, fabs(t)) || !(h > 0.0)) {
        model_log(&k->m, MODEL_ERROR, "fmi3DoStep: currentCommunicationPoint = %.17g, "
                  "communicationStepSize = %.17g: expected the current time %.17g and a step > 0",
                  t, h, k->m.s.time);
        return fmi3Error;
    }
    if (k->m.s.event_pending) {
        model_log(&k->m, MODEL_ERROR, "fmi3DoStep: illegal call sequence: the last fmi3DoStep "
                  "returned eventHandlingNeeded = true; fmi3EnterEventMode must come first");
        return fmi3Error;
    }
    k->m.terminate_requested = 0;
    k->m.early_return_time = -INFINITY;
    int st = model_do_step(&k->m, t, h);
    if (st <= MODEL_WARNING) {
        int early = k->m.early_return_allowed && k->m.early_return_time > t
                    && k->m.early_return_time < t + h;
        k->m.s.time = early ? k->m.early_return_time : t + h;
        k->m.s.n_steps += 1;
        if (earlyReturn) *earlyReturn = early ? fmi3True : fmi3False;
        if (terminateSimulation && k->m.terminate_requested) *terminateSimulation = fmi3True;
        if (eventHandlingNeeded && k->m.s.event_pending) *eventHandlingNeeded = fmi3True;
    } else if (st == MODEL_DISCARD) {
        k->mode = S_DISCARDED;
    }
    if (!k->m.outputs_stateless || st > MODEL_WARNING) k->m.outputs_valid = 0;
    if (lastSuccessfulTime) *lastSuccessfulTime = k->m.s.time;
    return finish(k, st);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference r, fmi3Float64 t) {
    (void)r; (void)t;
    return unsupported(c, "Scheduled Execution");
}
