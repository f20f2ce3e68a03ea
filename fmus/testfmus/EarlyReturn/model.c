/* y = t. When the importer allows early return, a step that contains a multiple of t_event
 * (strictly inside it) ends there: fmi3DoStep reports earlyReturn and lastSuccessfulTime. */
#include <math.h>
#include "model.h"

int model_initialize(ModelData *m) {
    if (!(V(t_event) > 0.0)) {
        model_log(m, MODEL_ERROR, "parameter t_event must be > 0, got %g", V(t_event));
        return MODEL_ERROR;
    }
    V(y) = m->s.time;
    return MODEL_OK;
}

void model_update_outputs(ModelData *m) { (void)m; }

int model_do_step(ModelData *m, double t, double h) {
    double te = (floor(t / V(t_event) + 1e-9) + 1.0) * V(t_event);
    if (m->early_return_allowed && te < t + h - 1e-12 * (1.0 + fabs(t))) {
        m->early_return_time = te;
        V(y) = te;
    } else {
        V(y) = t + h;
    }
    return MODEL_OK;
}
