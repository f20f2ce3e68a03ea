/* Dahlquist test equation with an input: x' = k x + u.
 * One classical RK4 step per communication step, u held constant over the step, so the
 * FMU itself is accurate to O(h^4) and the co-simulation error is the master's. */
#include "model.h"

int model_initialize(ModelData *m) {
    V(x) = V(x0);
    return MODEL_OK;
}

void model_update_outputs(ModelData *m) { (void)m; }

int model_do_step(ModelData *m, double t, double h) {
    (void)t;
    const double k = V(k), u = V(u), x = V(x);
    const double k1 = k * x + u;
    const double k2 = k * (x + 0.5 * h * k1) + u;
    const double k3 = k * (x + 0.5 * h * k2) + u;
    const double k4 = k * (x + h * k3) + u;
    V(x) = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    return MODEL_OK;
}
