"""A free chaser in F_g under the differential gravity, expressed in LVLH, against
Clohessy-Wiltshire, Yamanaka-Ankersen (closed form), the corrected Tschauner-Hempel
equations (paper eqs. 4-6) integrated in LVLH, and two independent nonlinear two-body
integrations (paper Section 3.3.2, errata)."""

from __future__ import annotations

import numpy as np
import pytest
from perturbation_truth import (
    MU,
    clohessy_wiltshire,
    elements_to_rv,
    from_lvlh,
    to_lvlh,
    tschauner_hempel_rhs,
    two_body_rhs,
    yamanaka_ankersen,
)
from scipy.integrate import solve_ivp

from onorbit_cosim.perturbations.gravity import differential_gravity, tidal_acceleration

DEG = np.pi / 180
RTOL = 1e-12
# absolute tolerances: target position/velocity, relative position/velocity
ATOL = np.array([1e-6] * 3 + [1e-9] * 3 + [1e-12] * 3 + [1e-15] * 3)


def target_state(a, e):
    return elements_to_rv(a, e, 51.6 * DEG, 30.0 * DEG, 20.0 * DEG, 0.0)


def integrate_fg(r0, v0, rho0, rhod0, t_end, model):
    """Target two-body + chaser relative motion in F_g (non-rotating) with the code's force."""
    accel = differential_gravity if model == "exact" else tidal_acceleration

    def rhs(t, y):
        r = y[:3]
        return np.concatenate([
            y[3:6], -MU * r / np.linalg.norm(r) ** 3, y[9:12], accel(r, y[6:9][None])[0]
        ])

    sol = solve_ivp(rhs, (0, t_end), np.concatenate([r0, v0, rho0, rhod0]), method="DOP853",
                    rtol=RTOL, atol=ATOL)
    assert sol.success
    y = sol.y[:, -1]
    return y[:3], y[3:6], y[6:9], y[9:12]


def release(a, e, rho_l0, rhod_l0):
    r0, v0 = target_state(a, e)
    rho0, rhod0 = from_lvlh(r0, v0, np.asarray(rho_l0, float), np.asarray(rhod_l0, float))
    return r0, v0, rho0, rhod0


A_CIRC = 7000e3
N_CIRC = np.sqrt(MU / A_CIRC**3)
RHO_L0 = np.array([3.0, -4.0, 2.0])  # m, LVLH (x radial, y along-track, z normal)


def drift_free_velocity(n, e, rho_l0):
    """LVLH velocity (m/s) at perigee for a bounded (drift-free) linear relative orbit:
    ydot0 = -n (2 + e) / sqrt((1 + e) (1 - e)^3) x0 (Inalhan, Tillerson & How, JGCD 25(1),
    2002, eq. 38; 2 n x0 for CW). Keeps the chaser within a few metres for the whole orbit."""
    k = (2 + e) / np.sqrt((1 + e) * (1 - e) ** 3)
    return np.array([0.5 * rho_l0[0], -k * rho_l0[0], 0.5 * rho_l0[2]]) * n


RHOD_L0 = drift_free_velocity(N_CIRC, 0.0, RHO_L0)


def test_clohessy_wiltshire_closed_form_solves_the_tschauner_hempel_equations_at_e0():
    r0, v0 = target_state(A_CIRC, 0.0)
    T = 2 * np.pi / N_CIRC
    sol = solve_ivp(tschauner_hempel_rhs, (0, T), np.concatenate([r0, v0, RHO_L0, RHOD_L0]),
                    method="DOP853", rtol=RTOL, atol=ATOL)
    pos, vel = clohessy_wiltshire(N_CIRC, T, RHO_L0, RHOD_L0)
    assert np.allclose(sol.y[6:9, -1], pos, atol=1e-9, rtol=0)
    assert np.allclose(sol.y[9:12, -1], vel, atol=1e-12, rtol=0)
    assert np.allclose(pos, RHO_L0, atol=1e-9, rtol=0)  # drift-free: back after one orbit
    # and the Yamanaka-Ankersen closed form reduces to it at e = 0, at any time
    for frac in (0.37, 1.0, 2.6):
        p_ya, v_ya = yamanaka_ankersen(A_CIRC, 0.0, 0.0, 2 * np.pi * frac, frac * T, RHO_L0,
                                       RHOD_L0)
        p_cw, v_cw = clohessy_wiltshire(N_CIRC, frac * T, RHO_L0, RHOD_L0)
        assert np.linalg.norm(p_ya - p_cw) < 1e-12 and np.linalg.norm(v_ya - v_cw) < 1e-15


def test_fg_linear_tidal_in_lvlh_is_clohessy_wiltshire():
    """The linear tidal force in the non-rotating F_g, seen from LVLH, *is* CW: equal to
    integration accuracy (no Coriolis force is applied, the frame change supplies it)."""
    T = 2 * np.pi / N_CIRC
    r, v, rho, rhod = integrate_fg(*release(A_CIRC, 0.0, RHO_L0, RHOD_L0), T, "linear")
    p_l, v_l = to_lvlh(r, v, rho, rhod)
    pos, vel = clohessy_wiltshire(N_CIRC, T, RHO_L0, RHOD_L0)
    assert np.linalg.norm(p_l - pos) < 1e-8
    assert np.linalg.norm(v_l - vel) < 1e-11


def max_range(n, rho_l0, rhod_l0):
    ts = np.linspace(0, 2 * np.pi / n, 400)
    return max(np.linalg.norm(clohessy_wiltshire(n, t, rho_l0, rhod_l0)[0]) for t in ts)


def test_fg_exact_follows_clohessy_wiltshire_within_linearisation_error():
    T = 2 * np.pi / N_CIRC
    errs = []
    for scale in (1.0, 10.0):
        rho_l0, rhod_l0 = RHO_L0 * scale, RHOD_L0 * scale
        r, v, rho, rhod = integrate_fg(*release(A_CIRC, 0.0, rho_l0, rhod_l0), T, "exact")
        p_l, _ = to_lvlh(r, v, rho, rhod)
        err = np.linalg.norm(p_l - clohessy_wiltshire(N_CIRC, T, rho_l0, rhod_l0)[0])
        lin_err = 3 * max_range(N_CIRC, rho_l0, rhod_l0) ** 2 / A_CIRC
        # after one orbit the second-order term has moved the chaser by about 3 rho^2 / r
        # (rho the largest range on the orbit; measured 0.71 of it)
        assert 0.3 * lin_err < err < 2 * lin_err, (err, lin_err)
        errs.append(err)
    # and it is the quadratic term: ten times the range, a hundred times the error
    assert abs(errs[1] / errs[0] / 100 - 1) < 0.01


@pytest.mark.parametrize("e", [0.1])
def test_fg_in_lvlh_follows_yamanaka_ankersen_on_an_elliptical_orbit(e):
    a = 7500e3  # perigee 6750 km
    n = np.sqrt(MU / a**3)
    T = 2 * np.pi / n
    rhod_l0 = drift_free_velocity(n, e, RHO_L0)
    sol = solve_ivp(tschauner_hempel_rhs, (0, T),
                    np.concatenate([*target_state(a, e), RHO_L0, rhod_l0]),
                    method="DOP853", rtol=RTOL, atol=ATOL, dense_output=True)
    rho_max = max(np.linalg.norm(sol.sol(t)[6:9]) for t in np.linspace(0, T, 400))
    lin_err = 3 * rho_max**2 / (a * (1 - e))
    # released at perigee: half an orbit later f = pi, one orbit later f = 2 pi
    for f1, t1 in ((np.pi, T / 2), (2 * np.pi, T)):
        pos, vel = yamanaka_ankersen(a, e, 0.0, f1, t1, RHO_L0, rhod_l0)
        # two truths agree: the closed form and the corrected eqs. (4)-(6) integrated
        assert np.linalg.norm(sol.sol(t1)[6:9] - pos) < 1e-9
        assert np.linalg.norm(sol.sol(t1)[9:12] - vel) < 1e-12
        # linear tidal in F_g == the linearised LVLH motion, to integration accuracy
        r, v, rho, rhod = integrate_fg(*release(a, e, RHO_L0, rhod_l0), t1, "linear")
        p_l, v_l = to_lvlh(r, v, rho, rhod)
        assert np.linalg.norm(p_l - pos) < 1e-8
        assert np.linalg.norm(v_l - vel) < 1e-11
        # exact differential gravity: within the linearisation error
        r, v, rho, rhod = integrate_fg(*release(a, e, RHO_L0, rhod_l0), t1, "exact")
        p_l, _ = to_lvlh(r, v, rho, rhod)
        err = np.linalg.norm(p_l - pos)
        assert 1e-2 * lin_err < err < 2 * lin_err, (err, lin_err)
    assert np.linalg.norm(pos - RHO_L0) < 1e-9  # the drift-free condition holds
    # after one orbit the error is 0.90 of 3 rho_max^2 / r_perigee (measured)
    assert err > 0.3 * lin_err


@pytest.mark.parametrize("e, rho_scale", [(0.0, 1.0), (0.1, 1.0), (0.1, 100.0)])
def test_fg_exact_equals_two_independent_two_body_integrations(e, rho_scale):
    a = 7000e3 if e == 0 else 7500e3
    n = np.sqrt(MU / a**3)
    T = 2 * np.pi / n
    rho_l0 = RHO_L0 * rho_scale
    rhod_l0 = drift_free_velocity(n, e, RHO_L0) * rho_scale
    r0, v0, rho0, rhod0 = release(a, e, rho_l0, rhod_l0)
    _, _, rho, _ = integrate_fg(r0, v0, rho0, rhod0, T, "exact")
    kw = dict(method="DOP853", rtol=1e-13, atol=1e-7)
    tgt = solve_ivp(two_body_rhs, (0, T), np.concatenate([r0, v0]), **kw).y[:3, -1]
    chs = solve_ivp(two_body_rhs, (0, T), np.concatenate([r0 + rho0, v0 + rhod0]), **kw).y[:3, -1]
    err = np.linalg.norm(rho - (chs - tgt))
    # absolute integration of 7000 km states: ~1e-7 m each after one orbit
    assert err < 2e-6, err
    _, _, rho_lin, _ = integrate_fg(r0, v0, rho0, rhod0, T, "linear")
    if rho_scale > 10:  # the nonlinear case tells the two models apart
        assert np.linalg.norm(rho_lin - (chs - tgt)) > 1e3 * err
