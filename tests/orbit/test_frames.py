"""LVLH helpers against scipy and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from onorbit_cosim.orbit.frames import (
    DegenerateFrameError,
    lvlh_axes,
    lvlh_kinematics,
    matrix_to_quaternion,
)


def test_matrix_to_quaternion_matches_scipy_including_half_turns():
    rots = Rotation.random(500, random_state=7)
    extra = Rotation.from_rotvec(np.pi * np.eye(3)) * Rotation.from_rotvec([[1e-9, 0, 0]] * 3)
    for R in [*rots.as_matrix(), *extra.as_matrix(), np.eye(3)]:
        q = matrix_to_quaternion(R)
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
        # same rotation (q and -q are equal)
        assert np.allclose(Rotation.from_quat(q).as_matrix(), R, atol=1e-14)


def test_circular_orbit_lvlh_rate_is_the_mean_motion():
    mu, r = 3.986004418e14, 7000e3
    n = np.sqrt(mu / r**3)
    pos = np.array([r, 0.0, 0.0])
    vel = np.array([0.0, n * r * np.cos(0.3), n * r * np.sin(0.3)])
    acc = -mu * pos / r**3
    jerk = -mu * vel / r**3
    R_l, omega, omega_dot = lvlh_kinematics(pos, vel, acc, jerk)
    # closed form: LVLH turns about the orbit normal at n, constant
    normal = np.array([0.0, -np.sin(0.3), np.cos(0.3)])
    assert np.allclose(omega, n * normal, rtol=1e-14, atol=1e-20)
    assert np.allclose(omega_dot, 0.0, atol=1e-20)
    assert np.allclose(R_l, lvlh_axes(pos, vel))
    assert np.allclose(R_l[:, 1], vel / np.linalg.norm(vel))  # y along-track when circular


def test_out_of_plane_acceleration_turns_the_plane():
    """omega_x = r a_z / h: a thrust along h tilts the orbit plane about the radial axis."""
    pos, vel = np.array([7e6, 0.0, 0.0]), np.array([0.0, 7.5e3, 0.0])
    acc = np.array([-8.0, 0.0, 0.01])
    _, omega, _ = lvlh_kinematics(pos, vel, acc, np.zeros(3))
    assert omega[0] == pytest.approx(7e6 * 0.01 / (7e6 * 7.5e3), rel=1e-14)
    assert omega[1] == 0.0


def test_degenerate_lvlh():
    with pytest.raises(DegenerateFrameError, match="parallel"):
        lvlh_axes([7e6, 0, 0], [1.0, 0, 0])
    with pytest.raises(DegenerateFrameError):
        lvlh_axes([0, 0, 0], [1.0, 0, 0])
