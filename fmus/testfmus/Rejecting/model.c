/* x' = k x (RK4 per step) that rejects any step longer than h_max with fmiDiscard,
 * leaving its state untouched, so a master can roll back and retry with a shorter step. */
#include "model.h"

int model_initialize(ModelData *m) {
    if (!(V(h_max) > 0.0)) {
        model_log(m, MODEL_ERROR, "parameter h_max must be > 0, got %g", V(h_max));
        return MODEL_ERROR;
    }
    V(x) = V(x0);
    return MODEL_OK;
}

void model_update_outputs(ModelData *m) { (void)m; }

int model_do_step(ModelData *m, double t, double h) {
    if (h > V(h_max)) {
        model_log(m, MODEL_DISCARD, "step rejected at t = %.17g: h = %g > h_max = %g", t, h,
                  V(h_max));
        return MODEL_DISCARD;
    }
    const double k = V(k), x = V(x);
    const double k1 = k * x;
    const double k2 = k * (x + 0.5 * h * k1);
    const double k3 = k * (x + 0.5 * h * k2);
    const double k4 = k * (x + h * k3);
    V(x) = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    return MODEL_OK;
}
