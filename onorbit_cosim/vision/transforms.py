"""Rigid transforms for the vision package: 4x4 matrices, 7-vector poses, RPY.

Conventions (docs/architecture.md):

- A pose ``a_T_b`` is the 4x4 homogeneous transform that maps coordinates in frame ``b``
  to coordinates in frame ``a`` (``p_a = a_T_b @ p_b``); equivalently the pose of frame
  ``b`` expressed in frame ``a``.
- A 7-vector pose is ``[x, y, z, qx, qy, qz, qw]``: the position of the origin of ``b`` in
  ``a`` (m) and the Hamilton unit quaternion, scalar last (scipy's convention), of the
  rotation ``b -> a``.
- RPY (URDF / ROS ``rpy``): fixed-axis roll about x, then pitch about y, then yaw about z,
  ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.

The rotation formulas live in :mod:`onorbit_cosim.rotations` (one copy for the package);
the tests check them against an independent library (scipy ``Rotation``).

Tests against independent truths:

- scipy's Rotation:
  ``tests/vision/test_vision_transforms.py::test_pose_conversions_and_inverse``
"""

from __future__ import annotations

import math

import numpy as np

from onorbit_cosim.rotations import (
    _QUAT_NORM_MIN,
    quat_from_matrix,
    quat_to_matrix,
    rotation_angle,
    rpy_to_matrix,
)

__all__ = ["invert_transform", "make_transform", "matrix_to_pose", "matrix_to_quat",
           "pose_to_matrix", "quat_to_matrix", "rotation_angle", "rpy_to_matrix",
           "xyz_rpy_to_matrix"]

_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])
_LAST_ROW_TOL = 1e-9 + 1e-5 * _LAST_ROW
_EYE3 = np.eye(3)
_ORTHO_TOL = 1e-6 + 1e-5 * _EYE3


def matrix_to_quat(R) -> np.ndarray:
    """Unit quaternion ``[x, y, z, w]`` (with ``w >= 0``) of a rotation matrix (Shepperd)."""
    return np.array(quat_from_matrix(R))


def make_transform(R=None, t=None) -> np.ndarray:
    """4x4 transform from a rotation matrix and a translation (identity by default)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    return T


def xyz_rpy_to_matrix(xyz, rpy) -> np.ndarray:
    """4x4 transform of a URDF-style ``<origin xyz=... rpy=...>``."""
    return make_transform(rpy_to_matrix(rpy), xyz)


def pose_to_matrix(pose) -> np.ndarray:
    """A 4x4 transform from either a 4x4 array or a 7-vector ``[x, y, z, qx, qy, qz, qw]``.

    Raises ValueError for anything else (wrong size, non-finite numbers, zero quaternion,
    a 4x4 whose last row is not ``[0, 0, 0, 1]`` or whose rotation block is not orthonormal).
    """
    a = np.asarray(pose, dtype=float)
    if a.shape == (4, 4):
        if not np.isfinite(a).all():
            raise ValueError("4x4 pose has non-finite entries")
        # np.allclose's test |x - y| <= atol + rtol |y| (rtol 1e-5), without its overhead
        if not (np.abs(a[3] - _LAST_ROW) <= _LAST_ROW_TOL).all():
            raise ValueError(f"4x4 pose: last row must be [0, 0, 0, 1], got {a[3]}")
        R = a[:3, :3]
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
        det = r00 * (r11 * r22 - r12 * r21) - r01 * (r10 * r22 - r12 * r20) \
            + r02 * (r10 * r21 - r11 * r20)
        if not (np.abs(R.T @ R - _EYE3) <= _ORTHO_TOL).all() or det < 0:
            raise ValueError("4x4 pose: the rotation block is not a proper rotation")
        return a.copy()
    a = a.reshape(-1)
    if a.size != 7:
        raise ValueError(
            f"pose must be a 4x4 matrix or 7 numbers [x, y, z, qx, qy, qz, qw], got shape "
            f"{np.shape(pose)}"
        )
    if not np.isfinite(a).all():
        raise ValueError(f"pose has non-finite entries: {a}")
    (r0, r1, r2) = quat_rows(a[3:])
    px, py, pz = a[:3].tolist()
    return np.array([[*r0, px], [*r1, py], [*r2, pz], [0.0, 0.0, 0.0, 1.0]])


def quat_rows(q) -> tuple[tuple[float, float, float], ...]:
    """The rows of :func:`onorbit_cosim.rotations.quat_to_matrix` of a finite quaternion
    array ``[x, y, z, w]``, bit for bit (its norm ``sqrt(q . q)`` as ``np.linalg.norm``
    takes it, then the same operations on Python floats instead of numpy scalars, which
    cost ten times more); ValueError for a zero quaternion, as there."""
    n = math.sqrt(q.dot(q))
    if n < _QUAT_NORM_MIN:
        raise ValueError(f"quaternion has zero norm: {q}")
    qx, qy, qz, qw = q.tolist()
    x, y, z, w = qx / n, qy / n, qz / n, qw / n
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
            (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
            (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)))


def matrix_to_pose(T) -> np.ndarray:
    """The 7-vector ``[x, y, z, qx, qy, qz, qw]`` of a 4x4 transform (``qw >= 0``)."""
    T = np.asarray(T, dtype=float)
    return np.concatenate([T[:3, 3], matrix_to_quat(T[:3, :3])])


def invert_transform(T) -> np.ndarray:
    """Inverse of a rigid transform: ``[R^T, -R^T t; 0, 1]``."""
    T = np.asarray(T, dtype=float)
    R, t = T[:3, :3], T[:3, 3]
    return make_transform(R.T, -R.T @ t)
