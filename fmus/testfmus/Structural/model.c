/* y = k u, total = sum(u) for arrays of n elements (n: structural parameter, UInt64). */
#include "model.h"

void model_update_outputs(ModelData *m) {
    const size_t n = (size_t)VU64(n);
    double total = 0.0;
    for (size_t i = 0; i < n; ++i) {
        m->s.v[IDX_y + i] = V(k) * m->s.v[IDX_u + i];
        total += m->s.v[IDX_u + i];
    }
    V(total) = total;
}

int model_initialize(ModelData *m) {
    model_update_outputs(m);
    return MODEL_OK;
}

int model_do_step(ModelData *m, double t, double h) {
    (void)m; (void)t; (void)h;
    return MODEL_OK;
}
