"""The package's rotation helpers (onorbit_cosim.rotations) against scipy's Rotation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from onorbit_cosim import rotations as rot

finite = st.floats(-1.0, 1.0, allow_nan=False)
quats = st.tuples(finite, finite, finite, finite).filter(lambda q: np.linalg.norm(q) > 1e-3)


def _same_rotation(q1, q2, atol):
    q1, q2 = np.asarray(q1), np.asarray(q2)
    assert min(np.abs(q1 - q2).max(), np.abs(q1 + q2).max()) <= atol


@settings(max_examples=200, deadline=None)
@given(quats, quats)
def test_product_and_rotation_of_vectors(a, b):
    a = np.array(a) / np.linalg.norm(a)
    b = np.array(b) / np.linalg.norm(b)
    ref = (Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat()
    _same_rotation(rot.quat_mul(a, b), ref, 1e-15)
    v = (0.3, -1.2, 2.0)
    np.testing.assert_allclose(rot.quat_rotate(a, v), Rotation.from_quat(a).apply(v),
                               atol=1e-14)


@settings(max_examples=200, deadline=None)
@given(quats)
def test_matrix_conversions(q):
    q = np.array(q) / np.linalg.norm(q)
    R = Rotation.from_quat(q).as_matrix()
    np.testing.assert_allclose(rot.quat_to_matrix(q), R, atol=1e-15)
    np.testing.assert_allclose(rot.quats_to_matrices(q[None])[0], R, atol=1e-15)
    back = rot.quat_from_matrix(R)
    assert back[3] >= 0.0 and abs(np.linalg.norm(back) - 1.0) < 1e-15
    _same_rotation(back, q, 2e-15)
    raw = rot.quat_from_matrix(R, canonical=False)
    _same_rotation(raw, back, 0.0)  # the same numbers, up to the sign


@settings(max_examples=200, deadline=None)
@given(st.tuples(finite, finite, finite))
def test_rotation_vectors(v):
    th = 3.0 * np.array(v)  # angles up to 5.2 rad: the log comes back with angle <= pi
    q = rot.quat_from_rotvec(th)
    _same_rotation(q, Rotation.from_rotvec(th).as_quat(), 1e-15)
    np.testing.assert_allclose(rot.rotvec_from_quat(q), Rotation.from_quat(q).as_rotvec(),
                               atol=1e-14)


def test_angles_near_zero_and_pi_are_accurate():
    for ang in (1e-9, 1e-4, math.pi - 1e-7, math.pi):
        th = ang * np.array([0.6, 0.0, 0.8])
        q = rot.quat_from_rotvec(th)
        assert rot.quat_angle(q, (0.0, 0.0, 0.0, 1.0)) == pytest.approx(ang, rel=1e-14)
        assert np.linalg.norm(rot.rotvec_from_unit_quat(q)) == pytest.approx(ang, rel=1e-14)
        R = Rotation.from_rotvec(th).as_matrix()
        # from a matrix, whose entries carry 1e-16 absolute round-off: absolute accuracy
        assert rot.quat_angle(rot.quat_from_matrix(R), (0, 0, 0, 1)) == \
            pytest.approx(ang, abs=1e-15)


def test_rpy_is_urdf_fixed_axis_xyz():
    rpy = (0.3, -1.1, 2.5)
    np.testing.assert_allclose(rot.rpy_to_matrix(rpy),
                               Rotation.from_euler("xyz", rpy).as_matrix(), atol=1e-15)


@pytest.mark.parametrize("bad", [(0.0, 0.0, 0.0, 0.0), (np.nan, 0.0, 0.0, 1.0)])
def test_zero_or_nan_quaternion_is_an_error(bad):
    with pytest.raises(ValueError):
        rot.quat_to_matrix(bad)
    with pytest.raises(ValueError):
        rot.quat_normalized(bad)
