/* FMI 2.0 co-simulation wrapper of a test model (see model.h). Written for this project. */
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "model.h"

typedef struct {
    ModelData m;  /* first member: a Comp* is a ModelData* */
    fmi2CallbackFunctions cb;
    int dirty;    /* inputs changed since the outputs were last computed */
} Comp;

static void log2(ModelData *m, int status, const char *message) {
    Comp *c = (Comp *)m;
    if (c->cb.logger)
        c->cb.logger(c->cb.componentEnvironment, m->instance_name, (fmi2Status)status,
                     status >= MODEL_ERROR ? "logStatusError" : "logAll", message);
}

static void refresh(Comp *c) {
    if (c->dirty) {
        model_update_outputs(&c->m);
        c->dirty = 0;
    }
}

static int check_vr(Comp *c, fmi2ValueReference vr, char type) {
    if (vr >= N_VARS || VR_TYPE[vr] != type) {
        model_log(&c->m, MODEL_ERROR, "invalid value reference %u for type %c", vr, type);
        return 0;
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
    c->m.log = log2;
    memcpy(c->m.s.v, START_VALUES, sizeof(START_VALUES));
    c->dirty = 1;
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Comp *)c)->m.s.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Comp *k = (Comp *)c;
    int st = model_initialize(&k->m);
    k->dirty = 1;
    return (fmi2Status)st;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    Comp *k = (Comp *)c;
    memset(&k->m.s, 0, sizeof(ModelState));
    memcpy(k->m.s.v, START_VALUES, sizeof(START_VALUES));
    k->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Comp *k = (Comp *)c;
    refresh(k);
    for (size_t i = 0; i < n; ++i) {
        if (!check_vr(k, vr[i], 'r')) return fmi2Error;
        value[i] = k->m.s.v[VR_OFFSET[vr[i]]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer value[]) {
    Comp *k = (Comp *)c;
    refresh(k);
    for (size_t i = 0; i < n; ++i) {
        if (!check_vr(k, vr[i], 'i')) return fmi2Error;
        value[i] = (fmi2Integer)k->m.s.v[VR_OFFSET[vr[i]]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean value[]) {
    Comp *k = (Comp *)c;
    refresh(k);
    for (size_t i = 0; i < n; ++i) {
        if (!check_vr(k, vr[i], 'b')) return fmi2Error;
        value[i] = k->m.s.v[VR_OFFSET[vr[i]]] != 0.0 ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String value[]) {
    (void)vr; (void)value;
    return n == 0 ? fmi2OK : (model_log(&((Comp *)c)->m, MODEL_ERROR, "no String variables"),
                              fmi2Error);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    Comp *k = (Comp *)c;
    for (size_t i = 0; i < n; ++i) {
        if (!check_vr(k, vr[i], 'r')) return fmi2Error;
        k->m.s.v[VR_OFFSET[vr[i]]] = value[i];
    }
    k->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer value[]) {
    Comp *k = (Comp *)c;
    for (size_t i = 0; i < n; ++i) {
        if (!check_vr(k, vr[i], 'i')) return fmi2Error;
        k->m.s.v[VR_OFFSET[vr[i]]] = (double)value[i];
    }
    k->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean value[]) {
    Comp *k = (Comp *)c;
    for (size_t i = 0; i < n; ++i) {
        if (!check_vr(k, vr[i], 'b')) return fmi2Error;
        k->m.s.v[VR_OFFSET[vr[i]]] = value[i] ? 1.0 : 0.0;
    }
    k->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String value[]) {
    (void)vr; (void)value;
    return n == 0 ? fmi2OK : (model_log(&((Comp *)c)->m, MODEL_ERROR, "no String variables"),
                              fmi2Error);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    if (!*state) *state = malloc(sizeof(ModelState));
    if (!*state) return fmi2Error;
    memcpy(*state, &((Comp *)c)->m.s, sizeof(ModelState));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    Comp *k = (Comp *)c;
    memcpy(&k->m.s, state, sizeof(ModelState));
    k->dirty = 1;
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
    Comp *k = (Comp *)c;
    for (size_t i = 0; i < n; ++i) {
        if (!check_vr(k, vr[i], 'r')) return fmi2Error;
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
    if (n == 0) return fmi2OK;
    model_log(&((Comp *)c)->m, MODEL_ERROR, "output derivatives are not provided");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    Comp *k = (Comp *)c;
    int st = model_do_step(&k->m, t, h);
    if (st <= MODEL_WARNING) {
        k->m.s.time = t + h;
        k->m.s.n_steps += 1;
    }
    k->dirty = 1;
    return (fmi2Status)st;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (s == fmi2LastSuccessfulTime) {
        *value = ((Comp *)c)->m.s.time;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}
