/* y = k u (or -k u when negate) for a 3-vector u: pure direct feedthrough.
 * n_steps counts the accepted doStep calls (an Integer output). */
#include "model.h"

void model_update_outputs(ModelData *m) {
    const double g = V(negate) != 0.0 ? -V(k) : V(k);
    for (int i = 0; i < 3; ++i) m->s.v[IDX_y + i] = g * m->s.v[IDX_u + i];
    V(n_steps) = m->s.n_steps;
}

int model_initialize(ModelData *m) {
    model_update_outputs(m);
    return MODEL_OK;
}

int model_do_step(ModelData *m, double t, double h) {
    (void)t; (void)h;
    return MODEL_OK;
}
