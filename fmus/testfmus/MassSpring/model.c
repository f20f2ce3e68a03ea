/* One mass of a spring-damper chain, for force/displacement co-simulation splits.
 *
 *   m x'' = -k x - c v + F - F_c,   F_c = k_c (x - x_c) + d_c (v - v_c)
 *
 * x, v: position and velocity of the mass (m, m/s); k, c: spring and damper to the fixed
 * wall; F: external coupling force input (N); x_c, v_c: position and velocity of the
 * coupling point (inputs); k_c, d_c: spring and damper between the mass and the coupling
 * point. Output F_c is the force that coupling spring exerts ON THE COUPLING POINT
 * (direct feedthrough from x_c, v_c). With k_c = d_c = 0 it is a plain oscillator driven
 * by F. One RK4 step per communication step; inputs held, or linear over the step with
 * the derivatives of fmi2SetRealInputDerivatives (canInterpolateInputs, FMI 2 only). */
#include "model.h"

static void rhs(const ModelData *m, double tau, double x, double v, double *dx, double *dv) {
    const double F = m->s.v[IDX_F] + tau * m->s.der[IDX_F];
    const double xc = m->s.v[IDX_x_c] + tau * m->s.der[IDX_x_c];
    const double vc = m->s.v[IDX_v_c] + tau * m->s.der[IDX_v_c];
    const double Fc = m->s.v[IDX_k_c] * (x - xc) + m->s.v[IDX_d_c] * (v - vc);
    *dx = v;
    *dv = (-m->s.v[IDX_k] * x - m->s.v[IDX_c] * v + F - Fc) / m->s.v[IDX_m];
}

void model_update_outputs(ModelData *m) {
    V(F_c) = V(k_c) * (V(x) - V(x_c)) + V(d_c) * (V(v) - V(v_c));
}

int model_initialize(ModelData *m) {
    if (!(V(m) > 0.0)) {
        model_log(m, MODEL_ERROR, "parameter m must be > 0, got %g", V(m));
        return MODEL_ERROR;
    }
    V(x) = V(x0);
    V(v) = V(v0);
    model_update_outputs(m);
    return MODEL_OK;
}

int model_do_step(ModelData *m, double t, double h) {
    (void)t;
    const double x = V(x), v = V(v);
    double a1, b1, a2, b2, a3, b3, a4, b4;
    rhs(m, 0.0, x, v, &a1, &b1);
    rhs(m, 0.5 * h, x + 0.5 * h * a1, v + 0.5 * h * b1, &a2, &b2);
    rhs(m, 0.5 * h, x + 0.5 * h * a2, v + 0.5 * h * b2, &a3, &b3);
    rhs(m, h, x + h * a3, v + h * b3, &a4, &b4);
    V(x) = x + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
    V(v) = v + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
    /* the input derivatives describe this step only: advance the inputs to t + h */
    V(F) += h * DER(F);
    V(x_c) += h * DER(x_c);
    V(v_c) += h * DER(v_c);
    model_update_outputs(m);
    return MODEL_OK;
}
