"""Two-body propagation and J2 secular rates against published numbers and scipy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from onorbit_cosim.orbit.constants import J2, MU_EARTH, R_EARTH
from onorbit_cosim.orbit.elements import (
    elements_to_state,
    j2_secular_rates,
    kepler_propagate,
    paper_j2_rates_as_printed,
    state_to_elements,
)
from onorbit_cosim.orbit.gravity import two_body_j2_acceleration, two_body_j2_rhs
from onorbit_cosim.orbit.simple_orbit import SimpleOrbit

DEG_PER_DAY = np.degrees(1.0) * 86400.0


def test_vallado_example_2_4_to_the_printed_digits():
    """Vallado (2013) Example 2-4, Kepler's problem, 40 min, mu = 398600.4418 km^3/s^2."""
    r0 = np.array([1131.340, -2282.343, 6672.423]) * 1e3
    v0 = np.array([-5.64305, 4.30333, 2.42879]) * 1e3
    r, v = kepler_propagate(r0, v0, 40 * 60.0, mu=398600.4418e9)
    # printed with 4 decimals in km and 6 in km/s: agree to half a unit of the last digit
    assert np.max(np.abs(r / 1e3 - [-4219.7527, 4363.0292, -3958.7666])) <= 0.5e-4
    assert np.max(np.abs(v / 1e3 - [3.689866, -1.916735, -6.112511])) <= 0.5e-6


def test_kepler_propagate_matches_scipy_two_body():
    r0, v0 = elements_to_state(8000e3, 0.3, 0.7, 1.0, 2.0, 0.5)
    sol = solve_ivp(lambda t, y: np.r_[y[3:], -MU_EARTH * y[:3] / np.linalg.norm(y[:3]) ** 3],
                    (0, 20000.0), np.r_[r0, v0], method="DOP853", rtol=1e-13, atol=1e-7)
    r, v = kepler_propagate(r0, v0, 20000.0)
    assert np.linalg.norm(r - sol.y[:3, -1]) < 1e-3  # m, after ~3 orbits
    assert np.linalg.norm(v - sol.y[3:, -1]) < 1e-6


def test_curtis_j2_rates():
    """Curtis (2020) Example 4.9: 280 x 400 km, i = 51.43 deg: Omega_dot = -5.181 deg/day,
    omega_dot = +3.920 deg/day (Curtis' constants: mu = 398600, R_e = 6378 km,
    J2 = 1.08263e-3)."""
    rp, ra = 6378e3 + 280e3, 6378e3 + 400e3
    a, e = (rp + ra) / 2, (ra - rp) / (ra + rp)
    raan_dot, argp_dot, _ = j2_secular_rates(a, e, np.radians(51.43), mu=398600e9,
                                             j2=1.08263e-3, r_e=6378e3)
    assert raan_dot * DEG_PER_DAY == pytest.approx(-5.181, abs=0.5e-3)
    assert argp_dot * DEG_PER_DAY == pytest.approx(3.920, abs=0.5e-3)


def test_raan_rate_fitted_from_a_numerical_two_body_j2_integration():
    """Osculating RAAN of a scipy two-body + J2 integration over one day, fitted by a
    straight line, within 0.5 % of the secular rate (rates, not positions: mean and
    osculating elements differ)."""
    mu, re, j2 = 398600e9, 6378e3, 1.08263e-3
    rp, ra = re + 280e3, re + 400e3
    a, e, i = (rp + ra) / 2, (ra - rp) / (ra + rp), np.radians(51.43)
    r0, v0 = elements_to_state(a, e, i, np.radians(30.0), np.radians(40.0), 0.0, mu)
    sol = solve_ivp(two_body_j2_rhs, (0.0, 86400.0), np.r_[r0, v0], method="DOP853",
                    rtol=1e-12, atol=1e-6, args=(mu, j2, re), dense_output=True)
    ts = np.linspace(0.0, 86400.0, 1001)
    y = sol.sol(ts)
    raan = np.unwrap([state_to_elements(y[:3, k], y[3:, k], mu).raan for k in range(ts.size)])
    fitted = np.polyfit(ts, raan, 1)[0]
    expected = j2_secular_rates(a, e, i, mu, j2, re)[0]
    assert fitted == pytest.approx(expected, rel=5e-3)
    assert fitted * DEG_PER_DAY == pytest.approx(-5.181, rel=5e-3)


def test_j2_acceleration_is_the_gradient_of_the_j2_potential():
    """Independent check of the J2 gravity: central differences of the potential
    U = -mu/r [1 - J2 (R/r)^2 (3 z^2/r^2 - 1)/2]."""
    def potential(r):
        rn = np.linalg.norm(r)
        return -MU_EARTH / rn * (1 - J2 * (R_EARTH / rn) ** 2 * (3 * r[2] ** 2 / rn**2 - 1) / 2)

    r = np.array([4000e3, -3000e3, 4500e3])
    d = 1.0
    grad = np.array([(potential(r + d * ek) - potential(r - d * ek)) / (2 * d)
                     for ek in np.eye(3)])
    assert np.allclose(two_body_j2_acceleration(r), -grad, rtol=1e-7, atol=1e-9)


def test_state_elements_round_trip():
    for (a, e, i, raan, argp, nu) in [(7000e3, 0.01, 0.9, 1.0, 2.0, 3.0),
                                      (26000e3, 0.7, 1.1, 4.0, 4.5, -2.0),
                                      (7000e3, 0.2, 0.0, 0.0, 1.0, 0.5)]:
        r, v = elements_to_state(a, e, i, raan, argp, nu)
        el = state_to_elements(r, v)
        r2, v2 = elements_to_state(el.a, el.e, el.i, el.raan, el.argp, el.nu)
        assert np.allclose(r2, r, atol=1e-5) and np.allclose(v2, v, atol=1e-8)


def test_simple_orbit_without_j2_is_the_two_body_solution():
    """Simple Orbit with the drift off equals the f-and-g propagation (validated above by
    Vallado 2-4) from its own t = 0 state, over several orbits, e up to 0.9."""
    for e in (0.0, 0.001, 0.3, 0.9):
        a = 7000e3 / (1 - e)
        orbit = SimpleOrbit(a, e, 0.8, 1.2, 0.4, 0.3, j2_drift=False)
        s0 = orbit.state(0.0)
        for t in (100.0, 5000.0, 40000.0):
            r, v = kepler_propagate(s0.r, s0.v, t)
            st = orbit.state(t)
            assert np.linalg.norm(st.r - r) < 1e-4 * (1 + t / 1e4)  # m
            assert np.linalg.norm(st.v - v) < 1e-7 * (1 + t / 1e4) * a / 7000e3


def test_paper_perigee_rate_has_a_spurious_one_over_e():
    """Errata (43): the printed rate is the correct one divided by e."""
    a, i = 6778e3, np.radians(51.64)
    for e in (4e-4, 0.01, 0.1):
        correct = j2_secular_rates(a, e, i)[1]
        printed = paper_j2_rates_as_printed(a, e, i)[1]
        assert printed == pytest.approx(correct / e, rel=1e-12)
