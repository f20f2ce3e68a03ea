/* The native Simple Orbit FMU: Kepler orbit + J2 secular drift (paper App. A, errata fixed).
 *
 * Plain C, written step for step after the Python model that stays the reference
 * (onorbit_cosim/orbit/simple_orbit.py, kepler.py, elements.py, frames.py,
 * rotations.quat_from_matrix, and the parameter handling of orbit/slave.py
 * SimpleOrbitSlave); the tests compare the two at random elements and times (1e-12).
 * A fixed, bracketed Newton iteration (Kepler's equation) reads better as C than as an
 * expression graph. Variables: onorbit_cosim/fmu_build/simple_orbit.py (vars.h).
 *
 * Outputs in F_i (ECI), SI; time t in s since the model's epoch (simulation time 0). */
#include <math.h>
#include "model.h"

#define TWO_PI 6.283185307179586
#define DEG (M_PI / 180.0)
#define MAX_ITERATIONS 64
#define KEPLER_TOL 1e-15

/* ------------------------------------------------------------------ Kepler (kepler.py) */
static double e_minus_sin(double x) { /* x - sin x without cancellation */
    if (fabs(x) >= 1.0) return x - sin(x);
    const double x2 = x * x;
    double s = 1.0;
    for (int k = 19; k > 3; k -= 2) s = 1.0 - x2 / (double)(k * (k - 1)) * s;
    return x * x2 / 6.0 * s;
}

static double solve_kepler(double M, double e) {
    const double k = floor((M + M_PI) / TWO_PI);
    const double Mr = M - k * TWO_PI;
    const double sign = Mr < 0.0 ? -1.0 : 1.0;
    const double m = fabs(Mr);
    if (e == 0.0) return sign * m + k * TWO_PI;
    double lo = m, hi = fmin(m + e, M_PI), E;
    if (e > 0.5 && m < 1.0) {
        if (m > 0.0) {
            const double pc = 6.0 * (1.0 - e) / e, qc = 6.0 * m / e;
            const double w = pow(0.5 * qc + sqrt(0.25 * qc * qc + pc * pc * pc / 27.0),
                                 1.0 / 3.0);
            E = qc / (w * w + pc / 3.0 + pc * pc / (9.0 * w * w));
        } else {
            E = 0.0;
        }
    } else {
        const double sm = sin(m), cm = cos(m);
        E = m + e * sm + e * e * sm * cm + 0.5 * e * e * e * sm * (3.0 * cm * cm - 1.0);
    }
    E = fmin(fmax(E, lo), hi);
    for (int it = 1; it <= MAX_ITERATIONS; ++it) {
        const double f = (1.0 - e) * sin(E) + e_minus_sin(E) - m;
        if (f == 0.0) break;
        if (f < 0.0) lo = E;
        else hi = E;
        const double sh = sin(0.5 * E);
        double E_new = E - f / ((1.0 - e) + 2.0 * e * sh * sh);
        if (E_new < lo || E_new > hi) E_new = 0.5 * (lo + hi);
        const double delta = fabs(E_new - E);
        E = E_new;
        if (delta <= KEPLER_TOL * fmax(1.0, fabs(E)) || hi <= lo) break;
    }
    return sign * E + k * TWO_PI;
}

/* ------------------------------------------------------------------- small vector helpers */
static void cross(const double a[3], const double b[3], double c[3]) {
    const double c0 = a[1] * b[2] - a[2] * b[1], c1 = a[2] * b[0] - a[0] * b[2],
                 c2 = a[0] * b[1] - a[1] * b[0];
    c[0] = c0; c[1] = c1; c[2] = c2;
}
static double dot(const double a[3], const double b[3]) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* ------------------------------------------------------- the orbit (simple_orbit.py) */
typedef struct {
    double a, e, ci, si, raan0, argp0, M0, mu, n, raan_dot, argp_dot, m_dot, mu_h, sqrt_1me2;
} Orbit;

static int orbit_from_parameters(ModelData *m, Orbit *o) {
    const double a = V(a_km) * 1e3, e = V(e), i = V(i_deg) * DEG, mu = V(mu), j2 = V(J2),
                 re = V(R_e);
    if (!(e >= 0.0 && e < 1.0)) {
        model_log(m, MODEL_ERROR, "parameter 'e': eccentricity %g must satisfy 0 <= e < 1", e);
        return MODEL_ERROR;
    }
    if (!(a > 0.0)) {
        model_log(m, MODEL_ERROR, "parameter 'a_km': semi-major axis %g km must be positive",
                  V(a_km));
        return MODEL_ERROR;
    }
    if (!(V(i_deg) >= 0.0 && V(i_deg) <= 180.0)) {
        model_log(m, MODEL_ERROR, "parameter 'i_deg': inclination %g deg must be in [0, 180]",
                  V(i_deg));
        return MODEL_ERROR;
    }
    if (!(mu > 0.0) || !(re > 0.0) || !isfinite(j2)) {
        model_log(m, MODEL_ERROR, "parameters 'mu' = %g m3/s2 and 'R_e' = %g m must be > 0 "
                  "and 'J2' finite", mu, re);
        return MODEL_ERROR;
    }
    if (a * (1.0 - e) <= re) {
        model_log(m, MODEL_ERROR, "parameter 'a_km': perigee radius a (1 - e) = %.3f km is "
                  "inside the Earth (R_e = %.3f km): increase a or reduce e (a_km = %g, e = %g)",
                  a * (1.0 - e) / 1e3, re / 1e3, V(a_km), e);
        return MODEL_ERROR;
    }
    const double n = sqrt(mu / pow(a, 3.0)); /* elements.mean_motion */
    const int timing = (int)V(timing);
    double M0;
    if (timing == 0) {
        if (V(t_p) != 0.0 || V(t_0) != 0.0) {
            model_log(m, MODEL_ERROR, "parameter '%s': is used only with timing = 1 "
                      "(perigee_passage); give mean_anomaly_deg or set timing",
                      V(t_p) != 0.0 ? "t_p" : "t_0");
            return MODEL_ERROR;
        }
        M0 = V(mean_anomaly_deg) * DEG;
    } else if (timing == 1) {
        if (V(mean_anomaly_deg) != 0.0) {
            model_log(m, MODEL_ERROR, "parameter 'mean_anomaly_deg': is used only with "
                      "timing = 0 (mean_anomaly)");
            return MODEL_ERROR;
        }
        M0 = n * (V(t_0) - V(t_p));
    } else {
        model_log(m, MODEL_ERROR, "parameter 'timing' = %d: expected 0 (mean_anomaly) or 1 "
                  "(perigee_passage)", timing);
        return MODEL_ERROR;
    }
    /* elements.j2_secular_rates */
    const double p = a * (1.0 - e * e);
    const double rp = re / p;
    const double k = n * j2 * (rp * rp);
    const double s2 = sin(i) * sin(i);
    const double raan_dot = -1.5 * k * cos(i);
    const double argp_dot = 0.75 * k * (4.0 - 5.0 * s2);
    const double m_corr = 0.75 * k * sqrt(1.0 - e * e) * (2.0 - 3.0 * s2);
    o->a = a; o->e = e; o->ci = cos(i); o->si = sin(i);
    o->raan0 = V(raan_deg) * DEG; o->argp0 = V(argp_deg) * DEG; o->M0 = M0;
    o->mu = mu; o->n = n;
    o->raan_dot = V(j2_drift) != 0.0 ? raan_dot : 0.0;
    o->argp_dot = V(j2_drift) != 0.0 ? argp_dot : 0.0;
    o->m_dot = n + (V(j2_mean_motion) != 0.0 ? m_corr : 0.0);
    o->mu_h = mu / sqrt(mu * p);
    o->sqrt_1me2 = sqrt((1.0 - e) * (1.0 + e));
    return MODEL_OK;
}

/* position, velocity, acceleration, jerk in ECI at time t (SimpleOrbit.state) */
static void orbit_state(const Orbit *o, double t, double X[3], double v[3], double a[3],
                        double jerk[3]) {
    const double e = o->e, mu = o->mu;
    const double E = solve_kepler(o->M0 + o->m_dot * t, e);
    const double sh = sin(0.5 * E);
    const double nu = atan2(o->sqrt_1me2 * sin(E), (1.0 - e) - 2.0 * sh * sh);
    const double cn = cos(nu), sn = sin(nu);
    const double rn = o->a * (1.0 - e) + 2.0 * o->a * e * sh * sh;
    const double s = o->m_dot / o->n;
    const double xp = rn * cn, yp = rn * sn;
    const double vx = s * o->mu_h * -sn, vy = s * o->mu_h * (e + cn);
    const double k_a = -s * s * mu / pow(rn, 3.0);
    const double ax = k_a * xp, ay = k_a * yp;
    const double rv = xp * vx + yp * vy;
    const double k1 = -pow(s, 3.0) * mu / pow(rn, 3.0);
    const double k2 = 3.0 * pow(s, 3.0) * mu * rv / (pow(rn, 5.0) * s);
    const double jx = k1 * vx / s + k2 * xp, jy = k1 * vy / s + k2 * yp;
    const double raan = o->raan0 + o->raan_dot * t, argp = o->argp0 + o->argp_dot * t;
    const double cO = cos(raan), sO = sin(raan), cw = cos(argp), sw = sin(argp);
    const double ci = o->ci, si = o->si;
    const double P[3] = {cO * cw - sO * sw * ci, sO * cw + cO * sw * ci, sw * si};
    const double Q[3] = {-cO * sw - sO * cw * ci, -sO * sw + cO * cw * ci, cw * si};
    double V0[3], A0[3], J0[3];
    for (int k = 0; k < 3; ++k) {
        X[k] = xp * P[k] + yp * Q[k];
        V0[k] = vx * P[k] + vy * Q[k];
        A0[k] = ax * P[k] + ay * Q[k];
        J0[k] = jx * P[k] + jy * Q[k];
    }
    if (o->raan_dot == 0.0 && o->argp_dot == 0.0) {
        for (int k = 0; k < 3; ++k) { v[k] = V0[k]; a[k] = A0[k]; jerk[k] = J0[k]; }
        return;
    }
    /* the perifocal frame rotates with w = Omega_dot Z + omega_dot k (transport theorem) */
    const double kk[3] = {sO * si, -cO * si, ci}, Z[3] = {0.0, 0.0, 1.0};
    double w[3], zk[3], wd[3], zzk[3], wdd[3];
    for (int j = 0; j < 3; ++j) w[j] = o->raan_dot * Z[j] + o->argp_dot * kk[j];
    cross(Z, kk, zk);
    for (int j = 0; j < 3; ++j) wd[j] = o->argp_dot * o->raan_dot * zk[j];
    cross(Z, zk, zzk);
    for (int j = 0; j < 3; ++j) wdd[j] = o->argp_dot * (o->raan_dot * o->raan_dot) * zzk[j];
    double wX[3], wV0[3], wdX[3], wwX[3], V0wX[3];
    cross(w, X, wX);
    cross(w, V0, wV0);
    cross(wd, X, wdX);
    cross(w, wX, wwX);
    /* _add sums left to right from 0.0, as the Python helper does */
    for (int k = 0; k < 3; ++k) {
        v[k] = 0.0 + V0[k] + wX[k];
        a[k] = 0.0 + A0[k] + 2.0 * wV0[k] + wdX[k] + wwX[k];
        V0wX[k] = 0.0 + V0[k] + wX[k];
    }
    double wA0[3], wdV0[3], A0wV0[3], w_A0wV0[3], inner[3], wddX[3], wdV0wX[3], wdwX[3],
        w_wdX[3], wV0wX[3], w_wV0wX[3];
    cross(w, A0, wA0);
    cross(wd, V0, wdV0);
    for (int k = 0; k < 3; ++k) A0wV0[k] = 0.0 + A0[k] + wV0[k];
    cross(w, A0wV0, w_A0wV0);
    for (int k = 0; k < 3; ++k) inner[k] = 0.0 + wdV0[k] + w_A0wV0[k];
    cross(wdd, X, wddX);
    cross(wd, V0wX, wdV0wX);
    cross(wd, wX, wdwX);
    cross(w, wdX, w_wdX);
    cross(w, V0wX, wV0wX);
    cross(w, wV0wX, w_wV0wX);
    for (int k = 0; k < 3; ++k)
        jerk[k] = 0.0 + J0[k] + wA0[k] + 2.0 * inner[k] + wddX[k] + wdV0wX[k] + wdwX[k]
                  + w_wdX[k] + w_wV0wX[k];
}

/* ------------------------------------------------------------ LVLH (frames.py) */
static int write_outputs(ModelData *m, double t, const double r[3], const double v[3],
                         const double a[3], const double jerk[3]) {
    double h[3];
    cross(r, v, h);
    const double rn = sqrt(dot(r, r)), hn = sqrt(dot(h, h)), vn = sqrt(dot(v, v));
    if (rn == 0.0 || hn <= 1e-12 * rn * fmax(vn, 1e-300)) {
        model_log(m, MODEL_ERROR, "at t = %g s: LVLH frame undefined: position is zero or "
                  "parallel to the velocity (|r| = %.6g m, |r x v| = %.6g m^2/s)", t, rn, hn);
        return MODEL_ERROR;
    }
    const double xh[3] = {r[0] / rn, r[1] / rn, r[2] / rn};
    const double zh[3] = {h[0] / hn, h[1] / hn, h[2] / hn};
    double yh[3], ra[3];
    cross(zh, xh, yh);
    const double rdot = dot(r, v) / rn;
    const double a_z = dot(a, zh);
    const double omega_x = rn * a_z / hn;
    const double omega_z = hn / (rn * rn);
    cross(r, a, ra);
    const double hn_dot = dot(zh, ra);
    const double omega_z_dot = hn_dot / (rn * rn) - 2.0 * hn * rdot / pow(rn, 3.0);
    const double a_z_dot = dot(jerk, zh) - omega_x * dot(a, yh);
    const double omega_x_dot = (rdot * a_z + rn * a_z_dot) / hn - rn * a_z * hn_dot / (hn * hn);
    double *y = m->s.v;
    for (int k = 0; k < 3; ++k) {
        y[IDX_position + k] = r[k];
        y[IDX_velocity + k] = v[k];
        y[IDX_acceleration + k] = a[k];
        y[IDX_omega_lvlh + k] = omega_x * xh[k] + omega_z * zh[k];
        y[IDX_omega_dot_lvlh + k] = omega_x_dot * xh[k] + omega_z_dot * zh[k];
    }
    y[IDX_radius] = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    y[IDX_angular_momentum] = r[1] * v[2] - r[2] * v[1];
    y[IDX_angular_momentum + 1] = r[2] * v[0] - r[0] * v[2];
    y[IDX_angular_momentum + 2] = r[0] * v[1] - r[1] * v[0];
    /* quaternion of R_l = [xh yh zh] (columns), Shepperd (rotations.quat_from_matrix,
     * canonical=False) */
    const double m00 = xh[0], m01 = yh[0], m02 = zh[0], m10 = xh[1], m11 = yh[1], m12 = zh[1],
                 m20 = xh[2], m21 = yh[2], m22 = zh[2];
    const double tr = m00 + m11 + m22;
    const double best = fmax(fmax(tr, m00), fmax(m11, m22));
    double q[4], s;
    if (best == tr) {
        s = 2.0 * sqrt(1.0 + tr);
        q[0] = (m21 - m12) / s; q[1] = (m02 - m20) / s; q[2] = (m10 - m01) / s; q[3] = 0.25 * s;
    } else if (best == m00) {
        s = 2.0 * sqrt(1.0 + m00 - m11 - m22);
        q[0] = 0.25 * s; q[1] = (m01 + m10) / s; q[2] = (m02 + m20) / s; q[3] = (m21 - m12) / s;
    } else if (best == m11) {
        s = 2.0 * sqrt(1.0 - m00 + m11 - m22);
        q[0] = (m01 + m10) / s; q[1] = 0.25 * s; q[2] = (m12 + m21) / s; q[3] = (m02 - m20) / s;
    } else {
        s = 2.0 * sqrt(1.0 - m00 - m11 + m22);
        q[0] = (m02 + m20) / s; q[1] = (m12 + m21) / s; q[2] = 0.25 * s; q[3] = (m10 - m01) / s;
    }
    const double qn = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    double side = 0.0;
    for (int k = 0; k < 4; ++k) {
        q[k] /= qn;
        side += q[k] * y[IDX_q_lvlh + k];
    }
    /* q and -q are one attitude: keep the sign continuous (the previous output, or the
     * start value [0, 0, 0, 1], picks the hemisphere) */
    for (int k = 0; k < 4; ++k) y[IDX_q_lvlh + k] = side < 0.0 ? -q[k] : q[k];
    return MODEL_OK;
}

static int evaluate(ModelData *m, double t) {
    Orbit o;
    int st = orbit_from_parameters(m, &o);
    if (st != MODEL_OK) return st;
    double r[3], v[3], a[3], j[3];
    orbit_state(&o, t, r, v, a, j);
    return write_outputs(m, t, r, v, a, j);
}

void model_update_outputs(ModelData *m) { (void)m; /* outputs depend on time only */ }

int model_initialize(ModelData *m) { return evaluate(m, m->s.time); }

int model_do_step(ModelData *m, double t, double h) { return evaluate(m, t + h); }
