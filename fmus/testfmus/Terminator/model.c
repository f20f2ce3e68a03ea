/* y = t; the step that reaches t_end asks the importer to end the simulation. */
#include "model.h"

int model_initialize(ModelData *m) {
    V(y) = m->s.time;
    return MODEL_OK;
}

void model_update_outputs(ModelData *m) { (void)m; }

int model_do_step(ModelData *m, double t, double h) {
    V(y) = t + h;
    if (t + h >= V(t_end) - 1e-12 * (1.0 + V(t_end))) {
        model_log(m, MODEL_OK, "Terminator: t = %.17g reached t_end = %g: end of simulation",
                  t + h, V(t_end));
        m->terminate_requested = 1;
    }
    return MODEL_OK;
}
