"""Drag and solar radiation pressure per link, against hand computations with the
published density table (Vallado 2013, Table 8-4)."""

from __future__ import annotations

import numpy as np

from onorbit_cosim.perturbations.environment import (
    cylindrical_shadow,
    drag_force,
    exponential_density,
    srp_force,
)

RE = 6378137.0
MU = 3.986004418e14
OMEGA_E = 7.292115e-5


def test_density_table_values():
    # Vallado Table 8-4: (h0 km, rho0 kg/m^3, H km)
    for h0, rho0, _ in [(0, 1.225, 7.249), (150, 2.070e-9, 22.523), (400, 3.725e-12, 58.515),
                        (1000, 3.019e-15, 268.0)]:
        assert np.isclose(exponential_density(h0 * 1e3), rho0, rtol=1e-14)
    assert np.isclose(exponential_density(425e3), 3.725e-12 * np.exp(-25 / 58.515), rtol=1e-14)
    # monotone decreasing through the whole table
    h = np.linspace(0, 1500e3, 3001)
    assert np.all(np.diff(exponential_density(h)) < 0)


def test_drag_on_a_circular_equatorial_orbit_at_400_km():
    r = RE + 400e3
    v = np.sqrt(MU / r)
    pos = np.array([[r, 0.0, 0.0], [0.0, r, 0.0]])
    vel = np.array([[0.0, v, 0.0], [-v, 0.0, 0.0]])
    area, cd = np.array([2.0, 0.5]), 2.2
    rho = 3.725e-12
    # inertial atmosphere: F = -1/2 rho Cd A v^2 along -v
    f = drag_force(pos, vel, area, cd, corotating=False)
    assert np.allclose(f[0], [0.0, -0.5 * rho * cd * 2.0 * v * v, 0.0], rtol=1e-13)
    assert np.allclose(f[1], [0.5 * rho * cd * 0.5 * v * v, 0.0, 0.0], rtol=1e-13)
    # co-rotating: prograde equatorial, the air moves at omega_E r along the velocity
    vr = v - OMEGA_E * r
    f = drag_force(pos, vel, area, cd, corotating=True)
    assert np.allclose(f[0], [0.0, -0.5 * rho * cd * 2.0 * vr * vr, 0.0], rtol=1e-13)


def test_srp_and_cylindrical_shadow():
    sun = np.array([2.0, 0.0, 0.0])  # normalised inside
    r = np.array([[7e6, 0, 0], [-7e6, 0, 0], [-7e6, 7e6, 0], [-7e6, 0, 6.3e6]])
    assert np.array_equal(cylindrical_shadow(r, sun / 2), [1, 0, 1, 0])
    p, cr, area = 4.56e-6, 1.3, np.array([1.0, 1.0, 2.0, 1.0])
    f = srp_force(r, area, cr, sun, p, shadow=True)
    assert np.allclose(f, [[-p * cr, 0, 0], [0, 0, 0], [-2 * p * cr, 0, 0], [0, 0, 0]],
                       rtol=1e-15, atol=0)
    f = srp_force(r, area, cr, sun, p, shadow=False)
    assert np.allclose(f[:, 0], -p * cr * area, rtol=1e-15) and not np.any(f[:, 1:])
