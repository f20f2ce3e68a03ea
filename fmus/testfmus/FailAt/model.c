/* Outputs y = t and fails (fmiError, with a logged message) in any doStep that starts at
 * t >= t_fail: a mid-run failure for testing error reporting. */
#include "model.h"

int model_initialize(ModelData *m) {
    V(y) = m->s.time;
    return MODEL_OK;
}

void model_update_outputs(ModelData *m) { (void)m; }

int model_do_step(ModelData *m, double t, double h) {
    if (t >= V(t_fail)) {
        model_log(m, MODEL_ERROR, "FailAt: deliberate failure at t = %.17g >= t_fail = %g", t,
                  V(t_fail));
        return MODEL_ERROR;
    }
    V(y) = t + h;
    return MODEL_OK;
}
