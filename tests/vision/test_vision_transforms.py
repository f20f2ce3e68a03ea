"""Rigid-transform helpers against scipy's Rotation (an independent implementation)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from onorbit_cosim.vision.transforms import (
    invert_transform,
    matrix_to_pose,
    matrix_to_quat,
    pose_to_matrix,
    quat_to_matrix,
    rotation_angle,
    rpy_to_matrix,
)

RNG = np.random.default_rng(7)
ROTATIONS = Rotation.random(200, random_state=7)


def test_quaternion_matrix_round_trip_against_scipy():
    for rot in ROTATIONS:
        q = rot.as_quat()  # [x, y, z, w], scipy's convention = ours
        np.testing.assert_allclose(quat_to_matrix(q), rot.as_matrix(), atol=1e-13)
        q_ours = matrix_to_quat(rot.as_matrix())
        assert q_ours[3] >= 0
        # q and -q are the same rotation
        assert min(np.abs(q_ours - q).max(), np.abs(q_ours + q).max()) < 1e-12
    # a non-normalised quaternion is normalised
    np.testing.assert_allclose(quat_to_matrix(3.0 * ROTATIONS[0].as_quat()),
                               ROTATIONS[0].as_matrix(), atol=1e-13)


def test_rotations_near_pi_are_accurate():
    for axis in np.eye(3):
        R = Rotation.from_rotvec(np.pi * axis).as_matrix()
        np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(R)), R, atol=1e-13)


def test_rpy_is_urdf_fixed_axis_xyz():
    # URDF rpy = rotations about the fixed x, y, z axes in that order = scipy 'xyz' (extrinsic)
    for rpy in RNG.uniform(-np.pi, np.pi, size=(50, 3)):
        np.testing.assert_allclose(rpy_to_matrix(rpy),
                                   Rotation.from_euler("xyz", rpy).as_matrix(), atol=1e-13)


def test_pose_conversions_and_inverse():
    for rot in ROTATIONS[:50]:
        t = RNG.normal(size=3)
        pose = np.concatenate([t, rot.as_quat()])
        T = pose_to_matrix(pose)
        np.testing.assert_allclose(T[:3, :3], rot.as_matrix(), atol=1e-13)
        np.testing.assert_allclose(T[:3, 3], t)
        np.testing.assert_allclose(pose_to_matrix(matrix_to_pose(T)), T, atol=1e-13)
        np.testing.assert_allclose(invert_transform(T) @ T, np.eye(4), atol=1e-13)
        np.testing.assert_allclose(pose_to_matrix(T), T)  # a 4x4 passes through
    assert rotation_angle(Rotation.from_rotvec([0, 0.3, 0]).as_matrix()) == pytest.approx(0.3)


@pytest.mark.parametrize("bad", [
    np.zeros(7), [0, 0, 0, np.nan, 0, 0, 1], np.zeros(6), np.ones((3, 3)),
    np.diag([1.0, 1.0, 1.0, 2.0]), np.diag([1.0, 1.0, -1.0, 1.0]),
])
def test_bad_poses_raise_value_error(bad):
    with pytest.raises(ValueError):
        pose_to_matrix(bad)


def test_pose_matrix_is_quat_to_matrix_bit_for_bit():
    """pose_to_matrix of a 7-vector (scalar arithmetic) gives exactly the matrix of
    rotations.quat_to_matrix (numpy scalars), on which the recorded scenarios' bit identity
    rests; unnormalised and badly scaled quaternions included."""
    from onorbit_cosim.rotations import quat_to_matrix
    from onorbit_cosim.vision.slave import base_transform
    from onorbit_cosim.vision.transforms import make_transform

    rng = np.random.default_rng(8)
    for k in range(2000):
        q = rng.normal(size=4) * 10.0 ** rng.uniform(-6, 6)
        if k % 3 == 0:
            q[rng.integers(4)] = 0.0
        p = rng.normal(size=3)
        want = make_transform(quat_to_matrix(q), p)
        assert np.array_equal(pose_to_matrix(np.r_[p, q]), want)
        assert np.array_equal(base_transform(p, q), want)


def test_inverse_matches_numpys_product():
    """invert_transform on Python floats against numpy's ``[R^T, (-R^T) @ t]`` (the
    truth: numpy's own product), on random rotations and translations: the rotation part
    exact, the translation within 4 eps |t|. (Here numpy's product sums in order without a
    fused multiply-add, and the two agree bit for bit; a BLAS that fuses would differ by an
    ulp of the terms, which is why the test allows 4 eps |t|.)"""
    rng = np.random.default_rng(11)
    Rs = Rotation.random(5000, random_state=rng).as_matrix()
    ts = rng.normal(size=(5000, 3)) * rng.choice([1e-3, 1.0, 1e3], size=(5000, 1))
    for R, t in zip(Rs, ts, strict=True):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, t
        ref = np.eye(4)
        ref[:3, :3] = T[:3, :3].T
        ref[:3, 3] = -T[:3, :3].T @ T[:3, 3]
        inv = invert_transform(T)
        assert inv[:3, :3].tobytes() == ref[:3, :3].tobytes()
        assert np.all(np.abs(inv[:3, 3] - ref[:3, 3]) <= 4 * np.finfo(float).eps
                      * np.linalg.norm(t))
