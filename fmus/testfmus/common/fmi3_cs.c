/* FMI 3.0 co-simulation wrapper of a test model (see model.h). Written for this project.
 * Only Float64, Int32 and Boolean variables exist; every other FMI 3 function is present
 * (importers load them all) and returns fmi3Error. */
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#include "model.h"

typedef struct {
    ModelData m; /* first member: an Inst* is a ModelData* */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
    int dirty;
} Inst;

static void log3(ModelData *m, int status, const char *message) {
    Inst *c = (Inst *)m;
    if (c->logger)
        c->logger(c->env, (fmi3Status)status,
                  status >= MODEL_ERROR ? "logStatusError" : "logAll", message);
}

static void refresh(Inst *c) {
    if (c->dirty) {
        model_update_outputs(&c->m);
        c->dirty = 0;
    }
}

static fmi3Status unsupported(fmi3Instance instance, const char *what) {
    if (instance) model_log(&((Inst *)instance)->m, MODEL_ERROR, "%s is not supported", what);
    return fmi3Error;
}

/* Walk the value references, checking types and the total number of values. */
#define FOR_VALUES(TYPECH)                                                                   \
    size_t idx = 0;                                                                          \
    for (size_t i = 0; i < nvr; ++i) {                                                       \
        fmi3ValueReference r = vr[i];                                                        \
        if (r >= N_VARS || (VR_TYPE[r] != TYPECH && !(TYPECH == 'r' && VR_TYPE[r] == 't'))) { \
            model_log(&k->m, MODEL_ERROR, "invalid value reference %u for type %c", r, TYPECH); \
            return fmi3Error;                                                                \
        }                                                                                    \
        for (int j = 0; j < VR_SIZE[r]; ++j, ++idx) {                                        \
            if (idx >= nValues) {                                                            \
                model_log(&k->m, MODEL_ERROR, "nValues too small");                          \
                return fmi3Error;                                                            \
            }                                                                                \
            double *slot = VR_TYPE[r] == 't' ? &k->m.s.time : &k->m.s.v[VR_OFFSET[r] + j];

#define END_FOR_VALUES }}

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
    (void)res; (void)visible; (void)loggingOn; (void)eventModeUsed; (void)earlyReturnAllowed;
    (void)req; (void)nreq; (void)upd;
    if (!token || strcmp(token, MODEL_GUID) != 0) {
        if (log) log(env, fmi3Error, "logStatusError", "wrong instantiation token");
        return NULL;
    }
    Inst *c = (Inst *)calloc(1, sizeof(Inst));
    if (!c) return NULL;
    c->env = env;
    c->logger = log;
    strncpy(c->m.instance_name, name ? name : MODEL_NAME, sizeof(c->m.instance_name) - 1);
    c->m.log = log3;
    memcpy(c->m.s.v, START_VALUES, sizeof(START_VALUES));
    c->dirty = 1;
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
    ((Inst *)c)->m.s.time = start;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Inst *k = (Inst *)c;
    int st = model_initialize(&k->m);
    k->dirty = 1;
    return (fmi3Status)st;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) { return unsupported(c, "event mode"); }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }

fmi3Status fmi3Reset(fmi3Instance c) {
    Inst *k = (Inst *)c;
    memset(&k->m.s, 0, sizeof(ModelState));
    memcpy(k->m.s.v, START_VALUES, sizeof(START_VALUES));
    k->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    Inst *k = (Inst *)c;
    refresh(k);
    FOR_VALUES('r') values[idx] = *slot; END_FOR_VALUES
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    Inst *k = (Inst *)c;
    FOR_VALUES('r') *slot = values[idx]; END_FOR_VALUES
    k->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    Inst *k = (Inst *)c;
    refresh(k);
    FOR_VALUES('i') values[idx] = (fmi3Int32)*slot; END_FOR_VALUES
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    Inst *k = (Inst *)c;
    FOR_VALUES('i') *slot = (double)values[idx]; END_FOR_VALUES
    k->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues) {
    Inst *k = (Inst *)c;
    refresh(k);
    FOR_VALUES('b') values[idx] = *slot != 0.0; END_FOR_VALUES
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    Inst *k = (Inst *)c;
    FOR_VALUES('b') *slot = values[idx] ? 1.0 : 0.0; END_FOR_VALUES
    k->dirty = 1;
    return fmi3OK;
}

#define NO_GET(NAME, T)                                                                      \
    fmi3Status NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, T values[],    \
                    size_t nValues) {                                                        \
        (void)vr; (void)values; (void)nValues;                                               \
        return nvr == 0 ? fmi3OK : unsupported(c, #NAME);                                    \
    }
#define NO_SET(NAME, T)                                                                      \
    fmi3Status NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,               \
                    const T values[], size_t nValues) {                                      \
        (void)vr; (void)values; (void)nValues;                                               \
        return nvr == 0 ? fmi3OK : unsupported(c, #NAME);                                    \
    }
NO_GET(fmi3GetFloat32, fmi3Float32)
NO_GET(fmi3GetInt8, fmi3Int8)
NO_GET(fmi3GetUInt8, fmi3UInt8)
NO_GET(fmi3GetInt16, fmi3Int16)
NO_GET(fmi3GetUInt16, fmi3UInt16)
NO_GET(fmi3GetUInt32, fmi3UInt32)
NO_GET(fmi3GetInt64, fmi3Int64)
NO_GET(fmi3GetUInt64, fmi3UInt64)
NO_GET(fmi3GetString, fmi3String)
NO_SET(fmi3SetFloat32, fmi3Float32)
NO_SET(fmi3SetInt8, fmi3Int8)
NO_SET(fmi3SetUInt8, fmi3UInt8)
NO_SET(fmi3SetInt16, fmi3Int16)
NO_SET(fmi3SetUInt16, fmi3UInt16)
NO_SET(fmi3SetUInt32, fmi3UInt32)
NO_SET(fmi3SetInt64, fmi3Int64)
NO_SET(fmi3SetUInt64, fmi3UInt64)
NO_SET(fmi3SetString, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         size_t sizes[], fmi3Binary values[], size_t nValues) {
    (void)vr; (void)nvr; (void)sizes; (void)values; (void)nValues;
    return unsupported(c, "Binary");
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const size_t sizes[], const fmi3Binary values[], size_t nValues) {
    (void)vr; (void)nvr; (void)sizes; (void)values; (void)nValues;
    return unsupported(c, "Binary");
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
    if (!*state) *state = malloc(sizeof(ModelState));
    if (!*state) return fmi3Error;
    memcpy(*state, &((Inst *)c)->m.s, sizeof(ModelState));
    return fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    Inst *k = (Inst *)c;
    memcpy(&k->m.s, state, sizeof(ModelState));
    k->dirty = 1;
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

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { return unsupported(c, "configuration"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { return unsupported(c, "configuration"); }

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

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { return unsupported(c, "event mode"); }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *a, fmi3Boolean *b,
                                    fmi3Boolean *d, fmi3Boolean *e, fmi3Boolean *f,
                                    fmi3Float64 *g) {
    (void)a; (void)b; (void)d; (void)e; (void)f; (void)g;
    return unsupported(c, "event mode");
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

fmi3Status fmi3EnterStepMode(fmi3Instance c) { (void)c; return fmi3OK; }

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)vr; (void)orders; (void)values; (void)nValues;
    return nvr == 0 ? fmi3OK : unsupported(c, "output derivatives");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetPrior;
    Inst *k = (Inst *)c;
    int st = model_do_step(&k->m, t, h);
    if (st <= MODEL_WARNING) {
        k->m.s.time = t + h;
        k->m.s.n_steps += 1;
    }
    k->dirty = 1;
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = k->m.s.time;
    return (fmi3Status)st;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference r, fmi3Float64 t) {
    (void)r; (void)t;
    return unsupported(c, "Scheduled Execution");
}
