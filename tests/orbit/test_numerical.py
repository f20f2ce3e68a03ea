"""The numerical (Cowell) orbit model against independent truths (issue 17, point 5).

- the zonal field against the gradient of the zonal potential written here with
  scipy's Legendre polynomials (central differences);
- the trajectory against scipy's solve_ivp on a right-hand side written here
  (Vallado eq. 8-30, in Earth radii and canonical time units);
- the secular J2 rates of node and perigee, fitted to the integrated osculating elements,
  against Simple Orbit's (Vallado eqs. 9-39..9-41) at the orbit-averaged elements;
- the slave's life-cycle: Cartesian and element start agree, state save/restore is exact,
  and Sun/Moon need the epoch.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import eval_legendre

from onorbit_cosim.cosim.slave import SlaveError
from onorbit_cosim.orbit.constants import J2, J3, J4, J5, J6, MU_EARTH, R_EARTH
from onorbit_cosim.orbit.elements import elements_to_state, j2_secular_rates, state_to_elements
from onorbit_cosim.orbit.numerical import NumericalOrbit, zonal_acceleration
from onorbit_cosim.orbit.slave import NumericalOrbitSlave, SimpleOrbitSlave


def _potential(r, zonals):
    rn = np.linalg.norm(r)
    u = r[2] / rn
    return sum(-MU_EARTH / rn * jn * (R_EARTH / rn) ** n * eval_legendre(n, u)
               for n, jn in enumerate(zonals, start=2))


@pytest.mark.parametrize("r", [[5.0e6, 3.0e6, 4.0e6], [1.0e6, -2.0e6, -6.9e6],
                               [7.0e6, 0.0, 1.0]])
def test_zonal_field_is_the_gradient_of_the_zonal_potential(r):
    r = np.array(r)
    zonals = (J2, J3, J4, J5, J6)
    h = 1.0  # m: central-difference error ~h^2 U''' ~ 1e-12 of the field
    grad = np.array([(_potential(r + h * e, zonals) - _potential(r - h * e, zonals)) / (2 * h)
                     for e in np.eye(3)])
    a = np.array(zonal_acceleration(r, zonals=zonals))
    np.testing.assert_allclose(a, grad, rtol=0, atol=1e-9 * np.linalg.norm(a))


def _truth_rhs(t, y, j2):  # canonical units: length R_e, time sqrt(R_e^3 / mu)
    r = y[:3]
    rn = np.linalg.norm(r)
    z2 = (r[2] / rn) ** 2
    a = -r / rn**3 + 1.5 * j2 / rn**5 * np.array(
        [r[0] * (5 * z2 - 1), r[1] * (5 * z2 - 1), r[2] * (5 * z2 - 3)])
    return np.concatenate([y[3:], a])


def test_against_an_independent_scipy_integration_over_a_day():
    r0, v0 = elements_to_state(6778137.0, 0.001, np.radians(51.6), 0.3, 0.5, 0.0)
    tu = np.sqrt(R_EARTH**3 / MU_EARTH)
    ts = np.linspace(0.0, 86400.0, 49)
    sol = solve_ivp(_truth_rhs, (0.0, ts[-1] / tu), np.concatenate([r0, v0 * tu]) / R_EARTH,
                    method="DOP853", rtol=2.5e-14, atol=1e-16, t_eval=ts / tu, args=(J2,))
    orbit = NumericalOrbit(r0, v0, zonal_degree=2, zonals=(J2,), rtol=3e-14, atol=1e-8)
    d = np.array([np.linalg.norm(orbit.state_vector(t)[:3] - sol.y[:3, k] * R_EARTH)
                  for k, t in enumerate(ts)])
    # 1e-6 m over the first 6 hours; over the whole day 1e-5 m: that is the floor of
    # double-precision Cowell integration itself (the reference integrated with
    # max_step 40 s and 20 s differs from itself by 3.5e-6 m after a day, measured)
    assert d[ts <= 21600.0].max() < 1e-6
    assert d.max() < 1e-5


def test_secular_j2_rates_match_simple_orbit():
    a0, e0, i0 = 7.5e6, 0.1, np.radians(40.0)  # far from the critical 63.4 deg
    r0, v0 = elements_to_state(a0, e0, i0, 0.2, 0.7, 0.0)
    orbit = NumericalOrbit(r0, v0, zonal_degree=2, zonals=(J2,), rtol=1e-11, atol=1e-4)
    ts = np.linspace(0.0, 86400.0, 1441)
    el = [state_to_elements(*np.split(orbit.state_vector(t), 2)) for t in ts]
    raan = np.unwrap([x.raan for x in el])
    argp = np.unwrap([x.argp for x in el])
    a_m = np.mean([x.a for x in el])
    e_m = np.mean([x.e for x in el])
    i_m = np.mean([x.i for x in el])
    raan_dot, argp_dot, _ = j2_secular_rates(a_m, e_m, i_m)
    fit_raan = np.polyfit(ts, raan, 1)[0]
    fit_argp = np.polyfit(ts, argp, 1)[0]
    assert fit_raan == pytest.approx(raan_dot, rel=5e-3)
    assert fit_argp == pytest.approx(argp_dot, rel=5e-3)


def _run(slave, t_end, h):
    slave.setup_experiment(0.0, t_end)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    t = 0.0
    while t < t_end - 1e-9:
        slave.do_step(t, h)
        t += h
    return {k: v.copy() for k, v in slave.y.items()}


def test_slave_cartesian_start_equals_element_start_and_swaps_with_simple_orbit():
    el = dict(a_km=7000.0, e=0.01, i_deg=98.0, raan_deg=10.0, argp_deg=20.0,
              mean_anomaly_deg=30.0)
    a = NumericalOrbitSlave("a", **el)
    a.setup_experiment(0.0, 10.0)
    a.enter_initialization_mode()
    a.exit_initialization_mode()
    r0, v0 = a.y["position"].copy(), a.y["velocity"].copy()
    b = NumericalOrbitSlave("b", initial_state="cartesian", position0=r0, velocity0=v0)
    ya, yb = _run(a, 600.0, 60.0), _run(b, 600.0, 60.0)
    np.testing.assert_allclose(ya["position"], yb["position"], rtol=0, atol=1e-6)
    simple = SimpleOrbitSlave("s", **el)
    assert [p.name for p in simple.port_list()] == [p.name for p in a.port_list()]
    # the acceleration output is the field at the output state
    assert np.linalg.norm(ya["acceleration"]) == pytest.approx(
        MU_EARTH / ya["radius"][0] ** 2, rel=3e-3)


def test_slave_state_save_restore_is_exact():
    s = NumericalOrbitSlave("s")
    s.setup_experiment(0.0, 1000.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    s.do_step(0.0, 100.0)
    saved = s.get_state()
    s.do_step(100.0, 100.0)
    first = s.y["position"].copy()
    s.set_state(saved)
    s.do_step(100.0, 100.0)
    assert np.array_equal(s.y["position"], first)


def test_sun_moon_need_the_epoch_and_change_the_orbit_slightly():
    bad = NumericalOrbitSlave("s", sun=True)
    bad.enter_initialization_mode()
    with pytest.raises(SlaveError, match="'epoch_utc'.*master.epoch"):
        bad.exit_initialization_mode()
    plain = _run(NumericalOrbitSlave("p", zonal_degree=0), 5400.0, 600.0)
    third = _run(NumericalOrbitSlave("t", zonal_degree=0, sun=True, moon=True,
                                     epoch_utc="2024-03-20T00:00:00Z"), 5400.0, 600.0)
    d = np.linalg.norm(plain["position"] - third["position"])
    # lunisolar tidal acceleration ~1e-6 m/s^2 at LEO: metres to tens of metres per orbit
    assert 0.1 < d < 100.0
