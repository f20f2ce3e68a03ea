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
_EYE3 = np.eye(3)
_ORTHO_OFF = 1e-6  # |(R^T R)_ij| <= 1e-6 off the diagonal (np.allclose's atol 1e-6)
_ORTHO_DIAG = 1e-6 + 1e-5  # |(R^T R)_ii - 1| <= atol + rtol 1


def matrix_to_quat(R) -> np.ndarray:
    """Unit quaternion ``[x, y, z, w]`` (with ``w >= 0``) of a rotation matrix (Shepperd)."""
    return np.array(quat_from_matrix(R))


def make_transform(R=None, t=None) -> np.ndarray:
    """4x4 transform from a rotation matrix and a translation (identity by default)."""
    T = np.empty((4, 4))
    T[:3, :3] = _EYE3 if R is None else R
    T[:3, 3] = 0.0 if t is None else np.asarray(t, dtype=float).reshape(3)
    T[3] = _LAST_ROW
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
        rows = a.tolist()
        flat = rows[0] + rows[1] + rows[2] + rows[3]
        if not all(map(math.isfinite, flat)):
            raise ValueError("4x4 pose has non-finite entries")
        # np.allclose's test |x - y| <= atol + rtol |y| (rtol 1e-5, atol 1e-9 + 1e-5 on
        # the 1), on Python floats (a numpy call costs more than these few operations)
        l0, l1, l2, l3 = rows[3]
        if not (abs(l0) <= 1e-9 and abs(l1) <= 1e-9 and abs(l2) <= 1e-9
                and abs(l3 - 1.0) <= 1e-9 + 1e-5):
            raise ValueError(f"4x4 pose: last row must be [0, 0, 0, 1], got {a[3]}")
        (r00, r01, r02, _), (r10, r11, r12, _), (r20, r21, r22, _) = rows[:3]
        det = r00 * (r11 * r22 - r12 * r21) - r01 * (r10 * r22 - r12 * r20) \
            + r02 * (r10 * r21 - r11 * r20)
        # R^T R = I within 1e-6 (+ 1e-5 on the diagonal): the dot products of the columns
        c00 = r00 * r00 + r10 * r10 + r20 * r20
        c11 = r01 * r01 + r11 * r11 + r21 * r21
        c22 = r02 * r02 + r12 * r12 + r22 * r22
        c01 = r00 * r01 + r10 * r11 + r20 * r21
        c02 = r00 * r02 + r10 * r12 + r20 * r22
        c12 = r01 * r02 + r11 * r12 + r21 * r22
        if not (abs(c00 - 1.0) <= _ORTHO_DIAG and abs(c11 - 1.0) <= _ORTHO_DIAG
                and abs(c22 - 1.0) <= _ORTHO_DIAG and abs(c01) <= _ORTHO_OFF
                and abs(c02) <= _ORTHO_OFF and abs(c12) <= _ORTHO_OFF) or det < 0:
            raise ValueError("4x4 pose: the rotation block is not a proper rotation")
        return a.copy()
    a = a.reshape(-1)
    if a.size != 7:
        raise ValueError(
            f"pose must be a 4x4 matrix or 7 numbers [x, y, z, qx, qy, qz, qw], got shape "
            f"{np.shape(pose)}"
        )
    v = a.tolist()
    if not all(map(math.isfinite, v)):
        raise ValueError(f"pose has non-finite entries: {a}")
    (r0, r1, r2) = quat_rows(a[3:])
    return np.array([[*r0, v[0]], [*r1, v[1]], [*r2, v[2]], [0.0, 0.0, 0.0, 1.0]])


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
    out = np.empty(7)
    out[:3] = T[:3, 3]
    out[3:] = quat_from_matrix(T)
    return out


def invert_transform(T) -> np.ndarray:
    """Inverse of a rigid transform: ``[R^T, -R^T t; 0, 1]``.

    On Python floats: ``-R^T t`` summed in order, ``(-r_0i t_0 + -r_1i t_1) + -r_2i t_2``,
    the order of numpy's ``(-R.T) @ t`` here (a matrix-vector product without fused
    multiply-adds: bit for bit on 2e4 random transforms, the same in
    ``tests/vision/test_vision_transforms.py::test_inverse_matches_numpys_product``; a BLAS
    that fused them would differ from this by an ulp)."""
    (a, b, c, x), (d, e, f, y), (g, h, i, z) = np.asarray(T, dtype=float).tolist()[:3]
    return np.array([[a, d, g, -a * x + -d * y + -g * z],
                     [b, e, h, -b * x + -e * y + -h * z],
                     [c, f, i, -c * x + -f * y + -i * z],
                     [0.0, 0.0, 0.0, 1.0]])
