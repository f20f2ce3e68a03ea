"""The camera slave: head camera, ArUco detection and the grasp pose (paper Sections 4.4, 5.3).

At every frame time the slave renders what the head camera sees of the marker
(camera.py), detects the marker and estimates its pose (aruco.py) and expresses it, and
the grasp pose, in the robot base frame (Section 4.4)::

    r_T_m = r_T_c  c_T_m,        r_T_p = r_T_c  c_T_m  m_T_p

with ``r_T_c = (g_T_r)^-1 g_T_c`` from the camera and robot poses (the robot's own
kinematics; optionally corrupted by an extrinsic calibration error ``c_T_c'`` from the
``camera_offset_*`` parameters: the robot believes ``r_T_c' = r_T_c c_T_c'``).

Timing
------
Frames are taken at ``t0 + k / frame_rate``: a frame is exposed at the first
communication point at or after its frame time, with the inputs of that point (so the
slave works when stepped faster than its frame rate, e.g. at 1 kHz, and renders only at
the frame rate; stepped slower, it takes one frame per step). The result of a frame
taken at ``t_k`` is published at the first output time ``t + h >= t_k + latency``; since
outputs at ``t + h`` are computed from inputs at ``t`` (no direct feedthrough), the delay
is at least one communication step. When the marker is lost the last detection is held
and ``detected`` is 0. With ``track_roi`` only a window around the previous detection
(:func:`tracking_window`) is rendered and searched; the whole frame is rendered (with the
same noise draw) and searched only if the marker is not found there. The window's pixels
are those of the whole frame, so the results are those of searching a crop of it; a
crop's corners may differ from the whole frame's within the sub-pixel refinement's
stopping accuracy (0.01 px; measured 1.5e-5 px). For the scenario's marker at 0.85 m that
is about two thirds of the render and half of the detection cost of the whole frame (the
detector has a fixed cost per call, so a tighter window would gain little). Between
frames, with no result waiting for its latency, a step is one comparison (0.04 us beyond
an empty method's call, measured). ``last_image`` renders the whole latest frame on demand.

Ports (poses are 7-vectors ``[x, y, z, qx, qy, qz, qw]``: position in m, unit quaternion
of the rotation from the named frame to the reference frame, Hamilton, scalar last)

=======================  =========  ====  =====  ==============================================
name                     direction  size  unit   meaning
=======================  =========  ====  =====  ==============================================
camera_pose              input      7     m, 1   camera optical frame (OpenCV: z forward, x right,
                                                 y down) -> world F_g
marker_pose              input      7     m, 1   marker frame (ArUco: centre of the black square,
                                                 z out of the printed face, x right, y up) -> F_g
robot_pose               input      7     m, 1   robot base frame -> F_g (the frame the detected
                                                 poses are expressed in)
marker_pose_detected     output     7     m, 1   estimated marker frame -> robot base frame
                                                 (r_T_m), last detection held
grasp_pose_detected      output     7     m, 1   estimated grasp frame -> robot base frame
                                                 (r_T_p = r_T_m m_T_p), last detection held
detected                 output     1     1      1.0 if the latest frame detected the marker,
                                                 else 0.0
reprojection_error       output     1     px     RMS corner reprojection error of the last
                                                 detection
frame_time               output     1     s      capture time of the frame of the outputs
                                                 (-1 before the first published frame)
=======================  =========  ====  =====  ==============================================

Before the first detection the pose outputs are the identity ``[0, 0, 0, 0, 0, 0, 1]``.
Parameters are listed in ``CameraSlave.parameters`` (``onorbit-cosim describe camera``).

Position-based visual servoing (paper Section 4.4, Fig. 6; Section 5.3): two small slaves
close the loop between the camera slave and the planner/controller slaves
(:mod:`onorbit_cosim.control.slave`): :class:`GraspGoal` (``pbvs_goal``, the direct PBVS
goal) and :class:`ServoMonitor` (``servo_monitor``, tracking and grasp errors against the
truth, for the metrics). The indirect (kinematic) servo of the paper's baseline is control:
:class:`onorbit_cosim.control.slave.IndirectServo` (``indirect_pbvs``).

Tests against independent truths:

- the rendered scene's true poses:
  ``tests/vision/test_vision_slave.py::test_detected_poses_in_robot_frame_match_truth``
"""

from __future__ import annotations

import ctypes
import math
import weakref
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from onorbit_cosim.cosim.slave import (
    IDENTITY_POSE,
    POSE_UNIT,
    Param,
    Port,
    Slave,
    SlaveError,
    no_output_refresh,
)
from onorbit_cosim.model.urdf import ModelError
from onorbit_cosim.rotations import (
    _QUAT_NORM_MIN,
    quat_from_matrix,
)

from .aruco import (
    CORNER_REFINEMENT,
    HANDRAIL_MODEL,
    MarkerDetection,
    MarkerDetector,
    marker_to_grasp,
)
from .camera import ARUCO_DICTIONARIES, MarkerSpec, PinholeIntrinsics, SyntheticCamera
from .transforms import (
    matrix_to_pose,
    pose_to_matrix,
    quat_rows,
    xyz_rpy_to_matrix,
)

_POSE_INPUTS = ("camera_pose", "marker_pose", "robot_pose")
_MONITOR_INPUTS = ("pose_desired", "hand_pose", "grasp_true")
_TIME_EPS = 1e-9  # s, tolerance when comparing a communication point with a frame time


def tracking_window(corners, intrinsics: PinholeIntrinsics
                    ) -> tuple[int, int, int, int] | None:
    """The window ``(u0, v0, u1, v1)`` (px, inclusive, inside the image) that the camera
    slave renders and searches first, around the marker corners ``(4, 2)`` px of the
    previous detection: their bounding box plus half its size (the quiet zone of L/4 and
    the corner refinement's window) plus 16 px (motion between frames). None if less than
    17 px wide or high once clipped to the image (then the whole frame is used)."""
    (a0, a1), (b0, b1), (c0, c1), (d0, d1) = corners.tolist()  # Python floats: cheaper
    lo0, lo1 = min(a0, b0, c0, d0), min(a1, b1, c1, d1)
    hi0, hi1 = max(a0, b0, c0, d0), max(a1, b1, c1, d1)
    m = 0.5 * max(hi0 - lo0, hi1 - lo1) + 16.0
    u0, v0 = max(int(lo0 - m), 0), max(int(lo1 - m), 0)
    u1 = min(int(hi0 + m), int(intrinsics.width) - 1)
    v1 = min(int(hi1 + m), int(intrinsics.height) - 1)
    if u1 - u0 >= 16 and v1 - v0 >= 16:
        return (u0, v0, u1, v1)
    return None


# ------------------------------------------------------------ the frame's geometry
def _rigid_from_pose(x, y, z, qx, qy, qz, qw, sqrt):
    """``(R (9, row-major), t (3), |q|)`` of a pose 7-vector: the rows of
    :func:`~onorbit_cosim.vision.transforms.quat_rows` (the quaternion divided by its
    norm ``sqrt(((qx qx + qy qy) + qz qz) + qw qw)``)."""
    n = sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    a, b, c, d = qx / n, qy / n, qz / n, qw / n
    return ((1 - 2 * (b * b + c * c), 2 * (a * b - c * d), 2 * (a * c + b * d),
             2 * (a * b + c * d), 1 - 2 * (a * a + c * c), 2 * (b * c - a * d),
             2 * (a * c - b * d), 2 * (b * c + a * d), 1 - 2 * (a * a + b * b)),
            (x, y, z), n)


def _rigid_inverse(R, t):
    """``(R^T, -R^T t)``: :func:`~onorbit_cosim.vision.transforms.invert_transform`'s
    operations, ``(-r_0i t_0 + -r_1i t_1) + -r_2i t_2``."""
    return ((R[0], R[3], R[6], R[1], R[4], R[7], R[2], R[5], R[8]),
            tuple(-R[i] * t[0] + -R[3 + i] * t[1] + -R[6 + i] * t[2] for i in range(3)))


def _rigid_compose(A, a, B, b):
    """``A_T_B`` of ``(A, a)`` and ``(B, b)``: ``(A B, A b + a)``, each sum left to right."""
    R = tuple(A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j]
              for i in range(3) for j in range(3))
    return R, tuple(A[3 * i] * b[0] + A[3 * i + 1] * b[1] + A[3 * i + 2] * b[2] + a[i]
                    for i in range(3))


def _frame_arithmetic(v, belief, sqrt):
    """The camera slave's geometry of a frame, written once for its two paths: on Python
    floats (``math.sqrt``) and on CasADi symbols (:func:`_frame_sx`, compiled). ``v``: the
    21 numbers of ``camera_pose``, ``marker_pose`` and ``robot_pose`` (g_T_c, g_T_m, g_T_r:
    xyz and quaternion xyzw each, F_g); ``belief``: ``c_T_c'`` (the camera mounting the
    controller believes in) as R (9, row-major) and t (3). Returns ``c_T_m`` (16,
    row-major 4x4: the marker in the camera frame, what is rendered) and ``r_T_c'`` (16:
    the believed camera in the robot frame, with which a detection is expressed in the
    robot frame), and the check values ``(sum of v, |q_c|, |q_m|, |q_r|)``."""
    Rc, tc, nc = _rigid_from_pose(*v[0:7], sqrt)
    Rm, tm, nm = _rigid_from_pose(*v[7:14], sqrt)
    Rr, tr, nr = _rigid_from_pose(*v[14:21], sqrt)
    c_T_m = _rigid_compose(*_rigid_inverse(Rc, tc), Rm, tm)
    r_T_c = _rigid_compose(*_rigid_compose(*_rigid_inverse(Rr, tr), Rc, tc), belief[:9],
                           belief[9:12])
    total = v[0]
    for i in range(1, 21):  # Python's sum(), left to right
        total = total + v[i]

    def rows(Rt):
        R, t = Rt
        return (*R[0:3], t[0], *R[3:6], t[1], *R[6:9], t[2], 0.0, 0.0, 0.0, 1.0)

    return rows(c_T_m), rows(r_T_c), (total, nc, nm, nr)


def _frame_sx():
    """:func:`_frame_arithmetic` as a CasADi function ``(poses (21), belief (12)) ->
    (c_T_m (16), r_T_c (16), check (4))``: the same operations in the same order."""
    import casadi as ca

    v = ca.SX.sym("poses", 21)
    b = ca.SX.sym("belief", 12)
    c_T_m, r_T_c, check = _frame_arithmetic([v[i] for i in range(21)],
                                            [b[i] for i in range(12)], ca.sqrt)
    return ca.Function("camera_frame", [v, b],
                       [ca.vertcat(*c_T_m), ca.vertcat(*r_T_c), ca.vertcat(*check)],
                       ["poses", "belief"], ["c_T_m", "r_T_c", "check"])


def _frame_function():
    """:func:`_frame_sx` compiled (cached; no fused multiply-adds), or None without a C
    compiler (then the Python arithmetic, the same numbers)."""
    from onorbit_cosim.symbolic.codegen import compiled_exact

    return compiled_exact("camera_frame", _frame_sx, {"what": "camera_frame"}, sources=(__file__,))


def _goal_arithmetic(base, grasp, held, offset, sqrt, atan2):
    """The pbvs goal's arithmetic at a new camera frame, written once for its two paths:
    on Python floats and on CasADi symbols (:func:`_goal_sx`, compiled). ``base``: the
    robot base pose g_T_r (xyz, quaternion xyzw; F_g), ``grasp``: the camera's r_T_p (the
    grasp frame in the robot frame), ``held``: the goal held so far (a pose, F_g),
    ``offset``: p_T_h (R 9 row-major, t 3). Returns the goal ``g_T_h* = g_T_r r_T_p p_T_h``
    (16, row-major 4x4), its distance from the held goal (m) and the angle between the two
    (rad, :func:`~onorbit_cosim.vision.transforms.rotation_angle`'s
    ``atan2(|vee(M - M^T)| / 2, (tr M - 1) / 2)`` of ``M = R R_held^T``), and the check
    values ``(sum of base and grasp, |q_base|, |q_grasp|)``."""
    Rb, tb, nb = _rigid_from_pose(*base, sqrt)
    Rp, tp, np_ = _rigid_from_pose(*grasp, sqrt)
    Rh, th, _ = _rigid_from_pose(*held, sqrt)
    R, t = _rigid_compose(*_rigid_compose(Rb, tb, Rp, tp), offset[:9], offset[9:12])
    d0, d1, d2 = t[0] - held[0], t[1] - held[1], t[2] - held[2]
    dist = sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    M = [R[3 * i] * Rh[3 * j] + R[3 * i + 1] * Rh[3 * j + 1] + R[3 * i + 2] * Rh[3 * j + 2]
         for i in range(3) for j in range(3)]
    a, b, c = M[7] - M[5], M[2] - M[6], M[3] - M[1]
    angle = atan2(0.5 * sqrt(a * a + b * b + c * c), 0.5 * (M[0] + M[4] + M[8] - 1.0))
    total = base[0]
    for x in (*base[1:], *grasp):  # Python's sum(), left to right
        total = total + x
    goal = (*R[0:3], t[0], *R[3:6], t[1], *R[6:9], t[2], 0.0, 0.0, 0.0, 1.0)
    return goal, (dist, angle), (total, nb, np_)


def _goal_sx():
    """:func:`_goal_arithmetic` as a CasADi function ``(base (7), grasp (7), held (7),
    offset (12)) -> (goal (16), change (2), check (3))``: the same operations in the same
    order."""
    import casadi as ca

    x = {k: ca.SX.sym(k, n) for k, n in (("base", 7), ("grasp", 7), ("held", 7),
                                         ("offset", 12))}
    goal, change, check = _goal_arithmetic(*([v[i] for i in range(v.numel())]
                                             for v in x.values()), ca.sqrt, ca.atan2)
    return ca.Function("pbvs_goal", list(x.values()),
                       [ca.vertcat(*goal), ca.vertcat(*change), ca.vertcat(*check)],
                       list(x), ["goal", "change", "check"])


def _goal_function():
    """:func:`_goal_sx` compiled (cached; no fused multiply-adds), or None without a C
    compiler (then the Python arithmetic, the same numbers)."""
    from onorbit_cosim.symbolic.codegen import compiled_exact

    return compiled_exact("pbvs_goal", _goal_sx, {"what": "pbvs_goal"}, sources=(__file__,))


# cv2.setNumThreads is process-wide: the live camera slaves that set it (weakly held: a
# slave dropped without terminate does not pin its count) and the setting found before
# the first of them, restored when the last one terminates
_CV_THREADS: weakref.WeakValueDictionary[int, CameraSlave] = weakref.WeakValueDictionary()
_CV_THREADS_BEFORE: list[int] = []


def _acquire_opencv_threads(slave: CameraSlave, n: int) -> None:
    """Set OpenCV's (process-wide) thread count to ``n`` for ``slave``; SlaveError if a
    live camera slave of this process already asked for another count."""
    for other in _CV_THREADS.values():
        if other is not slave and other._cv_threads != n:
            raise SlaveError(f"camera slave {slave.name!r}: parameter 'opencv_threads': "
                             f"{n} while camera slave {other.name!r} of this process runs "
                             f"with {other._cv_threads} (cv2.setNumThreads is process-wide: "
                             "give them the same value)")
    if not _CV_THREADS:
        _CV_THREADS_BEFORE[:] = [cv2.getNumThreads()]
    slave._cv_threads = n
    _CV_THREADS[id(slave)] = slave
    if cv2.getNumThreads() != n:
        cv2.setNumThreads(n)


def _release_opencv_threads(slave: CameraSlave) -> None:
    """Undo :func:`_acquire_opencv_threads`: the last live camera slave restores the
    setting found by the first."""
    if _CV_THREADS.pop(id(slave), None) is not None and not _CV_THREADS:
        if cv2.getNumThreads() != _CV_THREADS_BEFORE[0]:
            cv2.setNumThreads(_CV_THREADS_BEFORE[0])


class CameraSlave(Slave):
    """Head camera rendering an ArUco marker; detected marker and grasp poses, robot frame.

    ``opencv_threads`` (default 1) is OpenCV's worker-thread count for the rendering and
    detection calls, set with ``cv2.setNumThreads`` at initialisation and restored at
    terminate; that setting is process-wide (it applies to every OpenCV call of the
    process while the slave lives, and two live camera slaves must ask for the same
    count). The images and detections are the same whatever the count
    (``tests/vision/test_vision_slave.py::test_opencv_threads_give_the_same_frames``);
    for these small images (a fraction of a millisecond per call) one thread costs less
    CPU than two (measured, CPU per call, 1 vs 2 threads: the marker's plate 0.5 vs 0.75
    to 1.3 ms, detectMarkers on the tracking window 1.2 vs 1.25 to 1.7 ms), the pool's
    workers do not spin on the steps after a frame, and the other cores stay free for the
    other slaves and processes of a co-simulation.
    """

    type_name = "camera"
    can_get_set_state = True
    parameters = (
        Param("frame_rate", 30.0, "Hz", "frames per second"),
        Param("latency", 0.0, "s", "exposure-to-output latency (at least one step in effect)"),
        Param("width", 640, "px", "image width"),
        Param("height", 480, "px", "image height"),
        Param("hfov_deg", 60.0, "deg", "horizontal field of view (used if intrinsics is empty)"),
        Param("intrinsics", (), "px", "[fx, fy, cx, cy]; empty: square pixels from hfov_deg, "
              "centred principal point", kind="array"),
        Param("noise_std", 0.0, "grey levels", "Gaussian pixel noise (0..255 scale)"),
        Param("blur_sigma", 0.0, "px", "Gaussian point-spread function sigma"),
        Param("gain", 1.0, "1", "lighting gain on the scene radiance"),
        Param("offset", 0.0, "grey levels", "lighting offset"),
        Param("background", 0.35, "1", "background reflectance in [0, 1]"),
        Param("supersampling", 2, "1", "fine samples per pixel side (area integration)"),
        Param("seed", 0, "1", "seed of the pixel-noise generator"),
        Param("dictionary", "DICT_4X4_250", "1", "ArUco dictionary", choices=ARUCO_DICTIONARIES),
        Param("marker_id", 238, "1", "ArUco marker id (models.md)"),
        Param("marker_length", 0.10, "m", "side of the black square (models.md)"),
        Param("quiet_zone", 0.25, "1", "white margin around the marker, in marker lengths"),
        Param("corner_refinement", "subpix", "1", "ArUco corner refinement",
              choices=tuple(CORNER_REFINEMENT)),
        Param("target_model", HANDRAIL_MODEL, "1", "URDF of the target (path, or a name "
              "under models/) whose named frames give m_T_p", kind="string"),
        Param("marker_frame", "marker", "1", "named frame of the marker in target_model",
              kind="string"),
        Param("grasp_frame", "grasp", "1", "named frame of the grasp in target_model",
              kind="string"),
        Param("camera_offset_xyz", (0.0, 0.0, 0.0), "m",
              "extrinsic calibration error c_T_c' translation (camera frame)", size=3),
        Param("camera_offset_rpy", (0.0, 0.0, 0.0), "rad",
              "extrinsic calibration error c_T_c' URDF rpy", size=3),
        Param("track_roi", True, "1", "render and search first only a window around the "
              "last detection (faster; whole frame if not found there)"),
        Param("save_dir", None, "1", "folder for rendered PNG frames (None: do not save)"),
        Param("save_every", 0, "frames", "save every N-th frame to save_dir (0: never)"),
        Param("opencv_threads", 1, "1", "OpenCV worker threads (cv2.setNumThreads) for the "
              "rendering and detection; PROCESS-WIDE: set at initialisation, the previous "
              "setting restored at terminate; 0: leave OpenCV's setting (one per core)"),
    )

    def ports(self) -> list[Port]:
        return [
            Port("camera_pose", "input", 7, POSE_UNIT, "camera optical frame (z forward, x right,"
                 " y down) -> F_g, [x, y, z, qx, qy, qz, qw]", start=IDENTITY_POSE, frame="F_g"),
            Port("marker_pose", "input", 7, POSE_UNIT, "marker frame (z out of the printed face)"
                 " -> F_g, [x, y, z, qx, qy, qz, qw]", start=IDENTITY_POSE, frame="F_g"),
            Port("robot_pose", "input", 7, POSE_UNIT, "robot base frame -> F_g,"
                 " [x, y, z, qx, qy, qz, qw]", start=IDENTITY_POSE, frame="F_g"),
            Port("marker_pose_detected", "output", 7, POSE_UNIT, "estimated marker frame -> "
                 "robot base frame (r_T_m), last detection held", start=IDENTITY_POSE,
                 frame="robot base"),
            Port("grasp_pose_detected", "output", 7, POSE_UNIT, "estimated grasp frame -> robot"
                 " base frame (r_T_p), last detection held", start=IDENTITY_POSE,
                 frame="robot base"),
            Port("detected", "output", 1, "1", "1.0 if the latest frame detected the marker"),
            Port("reprojection_error", "output", 1, "px",
                 "RMS corner reprojection error of the last detection"),
            Port("frame_time", "output", 1, "s",
                 "capture time of the frame of the outputs (-1 before the first)", start=-1.0),
        ]

    # ------------------------------------------------------------------ set-up
    def _fail(self, what: str, msg: str) -> SlaveError:
        return SlaveError(f"camera slave {self.name!r}: {what}: {msg}")

    def initialize(self, t0: float) -> None:
        p = self.p
        for key, ok, expected in (
            ("frame_rate", p["frame_rate"] > 0, "> 0 Hz"),
            ("latency", p["latency"] >= 0, ">= 0 s"),
            ("save_every", p["save_every"] >= 0, ">= 0 frames"),
            ("opencv_threads", p["opencv_threads"] >= 0, ">= 0 threads (0: OpenCV's own)"),
        ):
            if not ok:
                raise self._fail(f"parameter {key!r}", f"expected {expected}, got {p[key]!r}")
        intr = np.asarray(p["intrinsics"], dtype=float).reshape(-1)
        try:
            if intr.size == 0:
                intrinsics = PinholeIntrinsics.from_hfov(p["width"], p["height"], p["hfov_deg"])
            elif intr.size == 4:
                intrinsics = PinholeIntrinsics(p["width"], p["height"], *map(float, intr))
            else:
                raise ValueError(f"intrinsics must be [] or [fx, fy, cx, cy], got {intr.size}"
                                 " numbers")
            marker = MarkerSpec(p["dictionary"], p["marker_id"], p["marker_length"],
                                p["quiet_zone"])
            self._camera = SyntheticCamera(
                intrinsics, marker, frame_rate=p["frame_rate"], latency=p["latency"],
                noise_std=p["noise_std"], blur_sigma=p["blur_sigma"], gain=p["gain"],
                offset=p["offset"], background=p["background"],
                supersampling=p["supersampling"], seed=p["seed"])
            self._detector = MarkerDetector(intrinsics, marker, p["corner_refinement"])
        except ValueError as exc:
            raise self._fail("parameters", str(exc)) from None
        try:
            self._m_T_p = marker_to_grasp(p["target_model"], p["marker_frame"],
                                          p["grasp_frame"])
        except ModelError as exc:  # the file or a frame is missing
            raise self._fail("parameter 'target_model'", str(exc)) from None
        self._c_T_cbelief = xyz_rpy_to_matrix(p["camera_offset_xyz"], p["camera_offset_rpy"])
        cb = self._c_T_cbelief
        self._belief = (*cb[:3, :3].ravel().tolist(), *cb[:3, 3].tolist())
        # the frame's geometry (_frame_arithmetic) compiled, one C call reading the three
        # input poses (the first 21 numbers of the contiguous input buffer) if a C
        # compiler is there
        self._u_poses = self._u_all[:21]
        self._frame_fn = _frame_function()
        if self._frame_fn is not None:
            from onorbit_cosim.control.fastcall import caller

            f = self._frame_fn
            f.bind({"poses": self._u_poses})
            f.inputs["belief"][:] = self._belief
            self._frame_out = (f.outputs["c_T_m"].reshape(4, 4), f.outputs["r_T_c"].reshape(4, 4))
            self._frame_check = f.outputs["check"]
            fast = caller(f)
            self._frame_call = fast if fast is not None else f
        self._save_dir = None
        if p["save_dir"] and p["save_every"] > 0:
            self._save_dir = Path(p["save_dir"])
            try:
                self._save_dir.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise self._fail("parameter 'save_dir'", f"cannot create {str(self._save_dir)!r}"
                                 f" ({exc})") from None
        self._t0 = float(t0)
        self._next_frame = 0  # index k of the next frame to take, at t0 + k / frame_rate
        self._next_due = self._frame_due()
        self._frames_taken = 0
        self._pending: list[tuple[float, float, MarkerDetection, np.ndarray | None]] = []
        self._idle = np.array([self._next_due])  # _idle_until: see do_step
        self._last_frame: tuple[np.ndarray, Any, np.ndarray | None] | None = None
        self.last_detection: MarkerDetection | None = None
        if p["opencv_threads"] > 0:
            _acquire_opencv_threads(self, p["opencv_threads"])

    def terminate(self) -> None:
        _release_opencv_threads(self)

    # -------------------------------------------------------------------- step
    def _input_pose(self, name: str) -> np.ndarray:
        buf = self.u[name]  # float64, 7 numbers: pose_to_matrix's 7-vector path, inlined
        v = buf.tolist()
        try:
            if not all(map(math.isfinite, v)):
                raise ValueError(f"pose has non-finite entries: {buf}")
            r0, r1, r2 = quat_rows(buf[3:])
            return np.array([[*r0, v[0]], [*r1, v[1]], [*r2, v[2]], [0.0, 0.0, 0.0, 1.0]])
        except ValueError as exc:
            raise self._fail(f"input {name!r}", f"{exc} (expected [x, y, z, qx, qy, qz, qw] "
                             "with a non-zero quaternion)") from None

    def _frame_geometry(self) -> tuple[np.ndarray, np.ndarray]:
        """``c_T_m`` and ``r_T_c'`` (new 4x4 arrays) from the three input poses
        (:func:`_frame_arithmetic`: one C call where it is compiled, else on Python
        floats; the same numbers). A non-finite number or a quaternion of norm < 1e-9
        raises the error of :meth:`_input_pose` for the first bad input."""
        fn = self._frame_fn
        if fn is not None:
            self._frame_call()
            total, *norms = self._frame_check.tolist()
            c_T_m, r_T_c = self._frame_out
        else:
            try:
                c, r, (total, *norms) = _frame_arithmetic(self._u_poses.tolist(),
                                                          self._belief, math.sqrt)
            except ZeroDivisionError:  # a zero quaternion (C: inf and NaN, the check)
                c = r = [math.nan] * 16
                total, norms = math.nan, [0.0]
            c_T_m, r_T_c = np.array(c).reshape(4, 4), np.array(r).reshape(4, 4)
        if not (math.isfinite(total) and min(norms) >= _QUAT_NORM_MIN):
            for name in _POSE_INPUTS:
                self._input_pose(name)  # raises for the first bad input
        return c_T_m.copy(), r_T_c.copy()

    def _take_frame(self, t: float) -> None:
        c_T_m, r_T_c = self._frame_geometry()
        window = None
        last = self.last_detection
        if self.p["track_roi"] and last is not None and last.detected:
            window = tracking_window(last.corners, self._camera.intrinsics)
        image = None
        if window is not None:
            # only the window is rendered (the same pixels as the full frame's) and
            # searched; the whole frame, with the same noise, only if the marker is not there
            crop, info = self._camera.render_relative(c_T_m, window=window)
            detection = self._detector.detect(crop, origin=info.origin)
            noise = info.noise
            if not detection.detected:
                image, _ = self._camera.render_relative(c_T_m, noise=noise)
                detection = self._detector.detect(image)
        else:
            image, info = self._camera.render_relative(c_T_m)
            detection = self._detector.detect(image)
            noise = info.noise
        self._pending.append((t + self._camera.latency, t, detection,
                              r_T_c if detection.detected else None))
        self._last_frame = (c_T_m, noise, image)
        self.last_detection = detection
        if self._save_dir is not None and self._frames_taken % self.p["save_every"] == 0:
            path = self._save_dir / f"{self.name}_{self._frames_taken:06d}.png"
            if not cv2.imwrite(str(path), self._detector.draw(self.last_image, detection)):
                raise self._fail("parameter 'save_dir'", f"cannot write {str(path)!r}")
        self._frames_taken += 1

    @property
    def last_image(self) -> np.ndarray | None:
        """The whole latest frame (uint8, ``(height, width)``), None before the first one.
        A frame detected in its tracking window is rendered whole only when asked for
        here (the same pixels, with the same noise)."""
        if self._last_frame is None:
            return None
        c_T_m, noise, image = self._last_frame
        if image is None:
            image, _ = self._camera.render_relative(c_T_m, noise=noise)
            self._last_frame = (c_T_m, noise, image)
        return image

    def _publish(self, t_out: float) -> None:
        # frames are appended in capture order with the same latency: the ready ones lead
        pending = self._pending
        n = 0
        while n < len(pending) and pending[n][0] <= t_out + _TIME_EPS:
            n += 1
        if not n:
            return
        _, t_capture, detection, r_T_c = pending[n - 1]
        del pending[:n]
        y = self.y
        y["frame_time"][0] = t_capture
        y["detected"][0] = 1.0 if detection.detected else 0.0
        if detection.detected:
            r_T_m = r_T_c @ detection.c_T_m
            r_T_p = r_T_m @ self._m_T_p
            # matrix_to_pose, written into the port buffers
            out = y["marker_pose_detected"]
            out[:3] = r_T_m[:3, 3]
            out[3:] = quat_from_matrix(r_T_m)
            out = y["grasp_pose_detected"]
            out[:3] = r_T_p[:3, 3]
            out[3:] = quat_from_matrix(r_T_p)
            y["reprojection_error"][0] = detection.reprojection_error

    def _frame_due(self) -> float:
        """Communication time from which the next frame is taken (its frame time, less
        the comparison tolerance)."""
        return self._t0 + self._next_frame * (1.0 / self._camera.frame_rate) - _TIME_EPS

    def step(self, t: float, h: float) -> bool:
        if t >= self._next_due:
            period = 1.0 / self._camera.frame_rate
            self._take_frame(t)
            self._next_frame = math.floor((t - self._t0) / period + 1e-6) + 1
            self._next_due = self._frame_due()
        if self._pending:
            self._publish(t + h)
        self._idle_until = self._next_due if not self._pending else -math.inf
        return True

    def do_step(self, t: float, h: float) -> bool:
        # the 1 kHz path without a frame due nor a result to publish: one comparison
        # (_idle_until is the next frame's due time while no result waits, else -inf)
        if t < self._idle_until:
            return True
        return self.step(t, h)

    # _idle_until in a double that the master's compiled ticks read (native_calls)
    @property
    def _idle_until(self) -> float:
        return self._idle[0]

    @_idle_until.setter
    def _idle_until(self, value: float) -> None:
        self._idle[0] = value

    def native_calls(self):
        """:meth:`do_step` as master_loop.c's ``skip_before`` on the due time of the next
        frame (``_idle_until``), :meth:`step` its continuation: the same test in C (see
        :meth:`Slave.native_calls <onorbit_cosim.cosim.slave.Slave.native_calls>`)."""
        if "do_step" in vars(self) or "step" in vars(self):
            return None
        from onorbit_cosim.cosim import master_loop

        fn = master_loop.helper("skip_before")
        return None if fn is None else ((fn, self._idle.ctypes.data, self.step), None)

    # ------------------------------------------------------------------- state
    @property
    def frames_taken(self) -> int:
        """Number of frames rendered and detected so far."""
        return self._frames_taken

    def get_state(self) -> Any:
        data = {
            "next_frame": self._next_frame, "frames_taken": self._frames_taken,
            "pending": list(self._pending), "rng": self._camera.rng.bit_generator.state,
            "last_detection": self.last_detection,
        }
        return (data, {k: v.copy() for k, v in self.y.items()})

    def set_state(self, state: Any) -> None:
        data, y = state
        self._next_frame = data["next_frame"]
        self._next_due = self._frame_due()
        self._frames_taken = data["frames_taken"]
        self._pending = list(data["pending"])
        self._idle_until = self._next_due if not self._pending else -math.inf
        self._camera.rng.bit_generator.state = data["rng"]
        self.last_detection = data["last_detection"]
        for k, v in y.items():
            self.y[k][:] = v


# ----------------------------------------------------------------- visual servoing
def _pose_matrix(slave: Slave, name: str, value) -> np.ndarray:
    try:
        return pose_to_matrix(value)
    except ValueError as exc:
        raise SlaveError(f"slave {slave.name!r}: input {name!r}: {exc} (expected [x, y, z, "
                         "qx, qy, qz, qw] with a non-zero quaternion)") from None


def base_transform(position, quaternion) -> np.ndarray:
    """4x4 ``g_T_r`` from the base position (m, F_g) and quaternion [x, y, z, w]."""
    q = np.asarray(quaternion, dtype=float).reshape(-1)
    if q.size != 4 or not np.isfinite(q).all():
        raise ValueError(f"quaternion must be 4 finite numbers [x, y, z, w], got {q}")
    (r0, r1, r2) = quat_rows(q)  # quat_to_matrix's arithmetic, bit for bit
    px, py, pz = np.asarray(position, dtype=float).reshape(3).tolist()
    return np.array([[*r0, px], [*r1, py], [*r2, pz], [0.0, 0.0, 0.0, 1.0]])


# ---------------------------------------------------------------------------- GraspGoal
class GraspGoal(Slave):
    """Direct PBVS goal (Fig. 6): the camera's ``r_T_p`` as a hand goal in F_g, held.

    Turns the camera's grasp pose in the robot frame, ``r_T_p``, into the goal of the
    planner in the world frame F_g, ``g_T_h* = g_T_r r_T_p p_T_h``, with the robot base
    pose ``g_T_r`` of the moment the frame arrives; holds it between frames and when the
    detection drops.

    Frames: F_g is the multibody world (origin on the reference orbit point, axes
    parallel to ECI); the robot frame ``r`` is the humanoid's base link (torso) frame.
    Poses are 7-vectors ``[x, y, z, qx, qy, qz, qw]`` (position in m; Hamilton quaternion,
    scalar last, of the rotation from the named frame to the reference frame), as in
    :mod:`onorbit_cosim.vision.transforms`.

    The grasp offset ``p_T_h``: the handrail's grasp frame ``p`` (models/iss_handrail) has
    its z axis along the module's outward normal; the hand's task frame ``h``
    (models/humanoid ``left_grasp``) has its z axis out of the palm, the approach
    direction. Grasping from outside therefore means ``p_T_h = Rx(pi)`` (default
    ``hand_offset_rpy = (pi, 0, 0)``): hand z = -(rail normal), hand x along the rail. The
    grasp error (:class:`ServoMonitor`) is measured between ``g_T_p p_T_h`` (truth from the
    target model) and the hand frame.

    ===================  =========  ====  =====  ===========================================
    name                 direction  size  unit   meaning
    ===================  =========  ====  =====  ===========================================
    grasp_pose_detected  input      7     m, 1   grasp frame -> robot base frame (r_T_p),
                                                 from the camera slave
    detected             input      1     1      1 if the camera's latest frame saw the marker
    frame_time           input      1     s      capture time of the camera outputs (-1: none)
    base_position        input      3     m      robot base frame origin, F_g
    base_quaternion      input      4     1      robot base -> F_g, [x, y, z, w]
    hand_pose            input      7     m, 1   measured hand task frame -> F_g (the goal
                                                 before the first detection)
    pose_goal            output     7     m, 1   goal of the hand frame, F_g:
                                                 g_T_r r_T_p p_T_h (held between frames)
    goal_valid           output     1     1      1 once a detection has set the goal
    goal_frame_time      output     1     s      capture time of the frame behind the goal
    goal_updates         output     1     1      number of goal changes forwarded
    base_pose            output     7     m, 1   [base_position, base_quaternion] (feedthrough;
                                                 the camera's ``robot_pose``)
    ===================  =========  ====  =====  ===========================================


    A new camera frame (``frame_time`` changed, ``detected`` = 1) gives a new goal with
    the base pose of that communication point; it is forwarded when it differs from the
    held goal by more than ``deadband_m`` or ``deadband_rad`` (0: always), so that pixel
    noise does not re-plan the trajectory at every frame if so wished. When the marker is
    lost (``detected`` = 0) the last goal is held.

    ``base_pose`` costs nothing: the inputs ``base_position`` and ``base_quaternion`` are
    views of it, so it equals them whenever they are read (``update_outputs`` does nothing).

    Checked by ``tests/scenarios/test_visual_servoing.py`` (the goal transform against scipy
    ``Rotation``; hold and wait behaviour; the closed loop reaching the true grasp frame).
    """

    type_name = "pbvs_goal"
    can_get_set_state = True
    parameters = (
        Param("hand_offset_xyz", (0.0, 0.0, 0.0), "m", "p_T_h translation: hand task frame "
              "in the handrail grasp frame when grasped", size=3),
        Param("hand_offset_rpy", (math.pi, 0.0, 0.0), "rad", "p_T_h URDF rpy (default "
              "Rx(pi): approach along -z of the rail's grasp frame)", size=3),
        Param("deadband_m", 0.0, "m", "forward a new goal only if it moved more than this"),
        Param("deadband_rad", 0.0, "rad", "... or turned more than this"),
    )

    def ports(self) -> list[Port]:
        return [
            Port("grasp_pose_detected", "input", 7, POSE_UNIT, "grasp frame -> robot base "
                 "frame (r_T_p)", start=IDENTITY_POSE, frame="robot base"),
            Port("detected", "input", 1, "1", "1 if the latest frame detected the marker"),
            Port("frame_time", "input", 1, "s", "capture time of the camera outputs",
                 start=-1.0),
            Port("base_position", "input", 3, "m", "robot base frame origin", frame="F_g"),
            Port("base_quaternion", "input", 4, "1", "robot base -> F_g, [x,y,z,w]",
                 start=(0.0, 0.0, 0.0, 1.0), frame="F_g"),
            Port("hand_pose", "input", 7, POSE_UNIT, "measured hand task frame -> F_g",
                 start=IDENTITY_POSE, frame="F_g"),
            Port("pose_goal", "output", 7, POSE_UNIT, "hand goal g_T_r r_T_p p_T_h",
                 start=IDENTITY_POSE, frame="F_g"),
            Port("base_pose", "output", 7, POSE_UNIT, "robot base -> F_g as one pose "
                 "(for the camera's robot_pose)", start=IDENTITY_POSE, frame="F_g",
                 depends_on=("base_position", "base_quaternion")),
            Port("goal_valid", "output", 1, "1", "1 once a detection has set the goal"),
            Port("goal_frame_time", "output", 1, "s", "capture time of the goal's frame",
                 start=-1.0),
            Port("goal_updates", "output", 1, "1", "number of goal changes forwarded"),
        ]

    def initialize(self, t0: float) -> None:
        p = self.p
        for key in ("deadband_m", "deadband_rad"):
            if not p[key] >= 0:
                raise SlaveError(f"slave {self.name!r}: parameter {key!r} must be >= 0, "
                                 f"got {p[key]!r}")
        self._p_T_h = xyz_rpy_to_matrix(p["hand_offset_xyz"], p["hand_offset_rpy"])
        self._last = np.full(1, -1.0)  # _last_frame
        # the port buffers (stable for the run): no dict look-ups on the 1 kHz path; the
        # camera's two scalars read as Python floats through memoryviews (a numpy scalar
        # costs more to make and to compare)
        u, y = self.u, self.y
        self._u_detected, self._u_frame_time = memoryview(u["detected"]), \
            memoryview(u["frame_time"])
        self._base_in = (u["base_position"], u["base_quaternion"])
        self._u_grasp = u["grasp_pose_detected"]
        self._y_goal = y["pose_goal"]
        # goal_valid, goal_frame_time, goal_updates: consecutive outputs of size 1 in the
        # contiguous output buffer, written as floats through a memoryview
        k = (y["goal_valid"].ctypes.data - self._y_all.ctypes.data) // self._y_all.itemsize
        assert self._y_all[k + 1:k + 3].ctypes.data == y["goal_frame_time"].ctypes.data \
            and y["goal_updates"].ctypes.data == self._y_all[k + 2:].ctypes.data
        self._y_flags = memoryview(self._y_all)[k:k + 3]
        self.y["pose_goal"][:] = matrix_to_pose(_pose_matrix(self, "hand_pose",
                                                             self.u["hand_pose"]))
        # the arithmetic of a new goal (_goal_arithmetic) compiled, one C call reading the
        # base pose, the detected grasp and the held goal, if a C compiler is there
        p_T_h = self._p_T_h
        self._offset = (*p_T_h[:3, :3].ravel().tolist(), *p_T_h[:3, 3].tolist())
        self._y_base = y["base_pose"]
        self._goal_fn = _goal_function()
        if self._goal_fn is not None:
            from onorbit_cosim.control.fastcall import caller

            f = self._goal_fn
            f.bind({"base": self._y_base, "grasp": self._u_grasp, "held": self._y_goal})
            f.inputs["offset"][:] = self._offset
            self._goal_out = f.outputs["goal"].reshape(4, 4)
            self._goal_change, self._goal_check = f.outputs["change"], f.outputs["check"]
            fast = caller(f)
            self._goal_call = fast if fast is not None else f
        self.y["goal_valid"][0] = 0.0
        self.y["goal_frame_time"][0] = -1.0
        self.y["goal_updates"][0] = 0.0

    def enter_initialization_mode(self) -> None:
        """As :meth:`Slave.enter_initialization_mode`, with the input ports
        ``base_position`` and ``base_quaternion`` views of the output ``base_pose``: the
        master's copies into the inputs are the feedthrough, ``base_pose`` equals
        ``[base_position, base_quaternion]`` at every moment and :meth:`output` has nothing
        left to do (it was two copies at every step)."""
        super().enter_initialization_mode()
        pose = self.y["base_pose"]
        for name, view in (("base_position", pose[0:3]), ("base_quaternion", pose[3:7])):
            view[:] = self.u[name]
            self.u[name] = view

    @no_output_refresh  # (the master's compiled ticks do not call it)
    def output(self, t: float) -> None:
        """Nothing to compute: ``base_pose`` is a view of the base inputs (see
        :meth:`enter_initialization_mode`)."""

    update_outputs = output

    def _new_goal(self) -> tuple[np.ndarray, float, float]:
        """``g_T_h*`` (4x4, a new array), its distance (m) and angle (rad) from the held
        goal, from the current inputs (:func:`_goal_arithmetic`: one C call where it is
        compiled, else on Python floats; the same numbers). A non-finite number or a
        quaternion of norm < 1e-9 in the base pose or the detected grasp pose raises the
        error of :meth:`goal_from_detection`, naming the input."""
        if self._goal_fn is not None:
            self._goal_call()
            total, n_base, n_grasp = self._goal_check.tolist()
            goal = self._goal_out.copy()
            dist, angle = self._goal_change.tolist()
        else:
            try:
                g, (dist, angle), (total, n_base, n_grasp) = _goal_arithmetic(
                    self._y_base.tolist(), self._u_grasp.tolist(), self._y_goal.tolist(),
                    self._offset, math.sqrt, math.atan2)
            except ZeroDivisionError:  # a zero quaternion (C: inf and NaN, the check)
                g, total, n_base = [math.nan] * 16, math.nan, 0.0
                n_grasp = dist = angle = math.nan
            goal = np.array(g).reshape(4, 4)
        if not (math.isfinite(total) and min(n_base, n_grasp) >= _QUAT_NORM_MIN):
            self.goal_from_detection()  # raises, naming the input
        return goal, dist, angle

    def goal_from_detection(self) -> np.ndarray:
        """``g_T_r r_T_p p_T_h`` (4x4) from the current inputs, with numpy (the checks of
        the inputs, by name; :meth:`_new_goal` is the step's arithmetic)."""
        position, quaternion = self._base_in
        q = quaternion.tolist()
        if not math.isfinite(q[0] + q[1] + q[2] + q[3]):
            base_transform(position, quaternion)  # raises, naming the problem
        try:
            r0, r1, r2 = quat_rows(quaternion)  # base_transform's arithmetic, bit for bit
        except ValueError as exc:
            raise SlaveError(f"slave {self.name!r}: input 'base_quaternion': {exc}") from None
        px, py, pz = position.tolist()
        g_T_r = np.array([[*r0, px], [*r1, py], [*r2, pz], [0.0, 0.0, 0.0, 1.0]])
        # r_T_p: pose_to_matrix of the camera's 7-vector (the same arithmetic), its checks
        # (finite, non-zero quaternion) through it only when the quick test fails
        grasp = self._u_grasp
        g = grasp.tolist()
        quat = grasp[3:7]
        n2 = quat.dot(quat)
        if not (math.isfinite(g[0] + g[1] + g[2] + g[3] + g[4] + g[5] + g[6])
                and math.sqrt(n2) >= 1e-9):
            r_T_p = _pose_matrix(self, "grasp_pose_detected", grasp)  # raises if bad
        else:
            s0, s1, s2 = quat_rows(quat)
            r_T_p = np.array([[*s0, g[0]], [*s1, g[1]], [*s2, g[2]], [0.0, 0.0, 0.0, 1.0]])
        return g_T_r @ r_T_p @ self._p_T_h

    def do_step(self, t: float, h: float) -> bool:
        # the 1 kHz path between camera frames: two reads and a comparison
        ft = self._u_frame_time[0]
        if ft == self._last_frame or self._u_detected[0] <= 0.5 or ft < 0.0:
            return True
        return self.step(t, h)

    # the frame time of the last goal taken, in a double that the master's compiled ticks
    # read (native_calls)
    @property
    def _last_frame(self) -> float:
        return self._last[0]

    @_last_frame.setter
    def _last_frame(self, value: float) -> None:
        self._last[0] = value

    def native_calls(self):
        """:meth:`do_step` as master_loop.c's ``frame_wait`` on the frame time, the
        detection flag and the last frame taken, :meth:`step` its continuation (see
        :meth:`Slave.native_calls <onorbit_cosim.cosim.slave.Slave.native_calls>`)."""
        if "do_step" in vars(self) or "step" in vars(self):
            return None
        from onorbit_cosim.cosim import master_loop

        fn = master_loop.helper("frame_wait")
        if fn is None:
            return None
        u = self.u
        self._wait = (ctypes.c_void_p * 3)(u["frame_time"].ctypes.data,
                                           u["detected"].ctypes.data, self._last.ctypes.data)
        return (fn, ctypes.addressof(self._wait), self.step), None

    def step(self, t: float, h: float) -> bool:
        ft = self._u_frame_time[0]
        if self._u_detected[0] > 0.5 and ft >= 0.0 and ft != self._last_frame:
            self._last_frame = ft
            goal, dist, angle = self._new_goal()
            pose_goal = self._y_goal  # the held goal: its own output, a valid pose
            moved = dist > self.p["deadband_m"] or angle > self.p["deadband_rad"]
            flags = self._y_flags  # goal_valid, goal_frame_time, goal_updates
            if moved or not flags[0]:
                # matrix_to_pose(goal), written into the port
                pose_goal[:3] = goal[:3, 3]
                pose_goal[3:7] = quat_from_matrix(goal)
                flags[0] = 1.0
                flags[1] = ft
                flags[2] += 1.0
        return True

    def get_state(self):
        return (self._last_frame, {k: v.copy() for k, v in self.y.items()})

    def set_state(self, state) -> None:
        self._last_frame, y = state
        for k, v in y.items():
            self.y[k][:] = v


# -------------------------------------------------------------------------- ServoMonitor
def _monitor_arithmetic(v, offset, sqrt, atan2, fabs, two, check=None):
    """The servo monitor's arithmetic, written once for both its paths: on Python floats
    (:meth:`ServoMonitor._evaluate_python`: ``math.sqrt``, ``math.atan2``, ``abs``,
    ``two = 2``) and on CasADi symbols (:func:`_monitor_sx`, compiled). Scalar arithmetic on
    the 7-vectors (no 4x4 matrices): the operations of quat_normalized, quat_rotate,
    quat_mul and quat_angle, each written out in the same order (the same numbers).

    ``v``: the 21 input numbers (pose_desired, hand_pose, grasp_true: xyz and quaternion
    xyzw each); ``offset``: p_T_h's xyz and quaternion (7). ``check(stage, values)``, if
    given, is called with (0, (sum of v, nd, nx, ng)) before the quaternions are divided by
    their norms and with (1, (nh,)) before the grasp attitude is (it may raise). Returns the
    four errors (tracking_error, tracking_error_rot, grasp_error, grasp_error_rot) and the
    check values ``(sum of v, nd, nx, ng)``."""
    dx, dy, dz, d0, d1, d2, d3, xx, xy, xz, x0, x1, x2, x3, gx, gy, gz, g0, g1, g2, g3 = v
    total = v[0]
    for i in range(1, 21):  # Python's sum(), left to right
        total = total + v[i]
    nd = sqrt(d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3)
    nx = sqrt(x0 * x0 + x1 * x1 + x2 * x2 + x3 * x3)
    ng = sqrt(g0 * g0 + g1 * g1 + g2 * g2 + g3 * g3)
    if check is not None:
        check(0, (total, nd, nx, ng))
    # the unit quaternions (quat_normalized: the same norms as nd, nx, ng)
    d0, d1, d2, d3 = d0 / nd, d1 / nd, d2 / nd, d3 / nd
    x0, x1, x2, x3 = x0 / nx, x1 / nx, x2 / nx, x3 / nx
    g0, g1, g2, g3 = g0 / ng, g1 / ng, g2 / ng, g3 / ng
    # true grasp pose of the hand: g_T_p p_T_h, its origin R(q_g) xyz_ph + x_g
    vx, vy, vz, bx, by, bz, bw = offset
    tx, ty, tz = 2.0 * (g1 * vz - g2 * vy), 2.0 * (g2 * vx - g0 * vz), 2.0 * (g0 * vy - g1 * vx)
    px = gx + (vx + g3 * tx + g1 * tz - g2 * ty)
    py = gy + (vy + g3 * ty + g2 * tx - g0 * tz)
    pz = gz + (vz + g3 * tz + g0 * ty - g1 * tx)
    # its attitude q_g (x) q_ph, normalised as quat_angle does
    h0 = g3 * bx + g0 * bw + g1 * bz - g2 * by
    h1 = g3 * by - g0 * bz + g1 * bw + g2 * bx
    h2 = g3 * bz + g0 * by - g1 * bx + g2 * bw
    h3 = g3 * bw - g0 * bx - g1 * by - g2 * bz
    nh = sqrt(h0 * h0 + h1 * h1 + h2 * h2 + h3 * h3)
    if check is not None:
        check(1, (nh,))
    h0, h1, h2, h3 = h0 / nh, h1 / nh, h2 / nh, h3 / nh
    # angles of a (x) conj(b), a and b normalised once: 2 atan2(|v|, |w|) (quat_angle)
    ax = -d3 * x0 + d0 * x3 - d1 * x2 + d2 * x1
    ay = -d3 * x1 + d0 * x2 + d1 * x3 - d2 * x0
    az = -d3 * x2 - d0 * x1 + d1 * x0 + d2 * x3
    aw = d3 * x3 + d0 * x0 + d1 * x1 + d2 * x2
    cx = -h3 * x0 + h0 * x3 - h1 * x2 + h2 * x1
    cy = -h3 * x1 + h0 * x2 + h1 * x3 - h2 * x0
    cz = -h3 * x2 - h0 * x1 + h1 * x0 + h2 * x3
    cw = h3 * x3 + h0 * x0 + h1 * x1 + h2 * x2
    errors = (sqrt((dx - xx) ** two + (dy - xy) ** two + (dz - xz) ** two),
              2.0 * atan2(sqrt(ax * ax + ay * ay + az * az), fabs(aw)),
              sqrt((px - xx) ** two + (py - xy) ** two + (pz - xz) ** two),
              2.0 * atan2(sqrt(cx * cx + cy * cy + cz * cz), fabs(cw)))
    return errors, (total, nd, nx, ng)


def _monitor_sx():
    """:func:`_monitor_arithmetic` as a CasADi function ``(poses (21), offset (8: p_T_h's
    xyz and quaternion, and the number 2)) -> (errors (4), check (4))``: the same operations
    in the same order (so the same numbers, compiled without fused multiply-adds);
    ``check`` is the sum of the 21 inputs and the three quaternion norms, for the input
    test. The exponent 2 comes in as a number: Python's ``x ** 2`` is C's ``pow(x, 2.0)``,
    which is not always ``x * x`` (CasADi's square of a constant 2)."""
    import casadi as ca

    v = ca.SX.sym("poses", 21)
    off = ca.SX.sym("offset", 8)
    errors, check = _monitor_arithmetic([v[i] for i in range(21)], [off[i] for i in range(7)],
                                        ca.sqrt, ca.atan2, ca.fabs, off[7])
    return ca.Function("servo_monitor", [v, off], [ca.vertcat(*errors), ca.vertcat(*check)],
                       ["poses", "offset"], ["errors", "check"])


def _monitor_function():
    """:func:`_monitor_sx` compiled (cached; no fused multiply-adds, as the planner's
    closed form), or None without a C compiler (then the Python arithmetic)."""
    from onorbit_cosim.symbolic.codegen import compiled_exact

    return compiled_exact("servo_monitor", _monitor_sx, {"what": "servo_monitor"},
                          sources=(__file__,))


class ServoMonitor(Slave):
    """Tracking error and grasp error of the servoing, against the truth.

    ==================  =========  ====  =====  =============================================
    name                direction  size  unit   meaning
    ==================  =========  ====  =====  =============================================
    pose_desired        input      7     m, 1   planner's desired hand pose, F_g
    hand_pose           input      7     m, 1   measured hand task frame -> F_g
    grasp_true          input      7     m, 1   true handrail grasp frame -> F_g (target
                                                model's ``frame_pose_grasp``)
    tracking_error      output     1     m      |x_d - x| (the paper's Fig. 15d, Table 5)
    tracking_error_rot  output     1     rad    angle of R_d R^T
    grasp_error         output     1     m      |x_g - x|, x_g the origin of g_T_p p_T_h
    grasp_error_rot     output     1     rad    angle between the hand and g_T_p p_T_h
    ==================  =========  ====  =====  =============================================

    Outputs at ``t + h`` are computed from the inputs at ``t`` (no feedthrough), with
    scalar quaternion arithmetic on the 7-vectors (angles ``2 atan2(|v|, |w|)`` of the
    relative quaternion, :func:`onorbit_cosim.rotations.quat_angle`), compiled into one C
    call where a C compiler is there (the same operations in the same order: the same
    numbers), checked by
    ``tests/vision/test_vision_slave.py::test_servo_monitor_compiled_arithmetic_is_the_python_one``.
    """

    type_name = "servo_monitor"
    can_get_set_state = True
    parameters = GraspGoal.parameters[:2]

    def ports(self) -> list[Port]:
        return [
            Port("pose_desired", "input", 7, POSE_UNIT, "desired hand pose (planner)",
                 start=IDENTITY_POSE, frame="F_g"),
            Port("hand_pose", "input", 7, POSE_UNIT, "measured hand pose",
                 start=IDENTITY_POSE, frame="F_g"),
            Port("grasp_true", "input", 7, POSE_UNIT, "true handrail grasp frame",
                 start=IDENTITY_POSE, frame="F_g"),
            Port("tracking_error", "output", 1, "m", "|x_d - x|"),
            Port("tracking_error_rot", "output", 1, "rad", "angle of R_d R^T"),
            Port("grasp_error", "output", 1, "m", "hand to true grasp pose, position"),
            Port("grasp_error_rot", "output", 1, "rad", "hand to true grasp pose, angle"),
        ]

    def initialize(self, t0: float) -> None:
        p_T_h = xyz_rpy_to_matrix(self.p["hand_offset_xyz"], self.p["hand_offset_rpy"])
        self._p_T_h = p_T_h
        self._xyz_ph = tuple(float(v) for v in p_T_h[:3, 3])
        self._q_ph = quat_from_matrix(p_T_h[:3, :3])
        u = self.u
        self._inputs = tuple((name, u[name]) for name in _MONITOR_INPUTS)
        # the three input ports follow each other in the contiguous input buffer
        # (Slave.enter_initialization_mode): one read of their 21 numbers
        self._u_poses = self._u_all[:21]
        # the four outputs, each of size 1, are one contiguous buffer in port order
        self._y_errors = self._y_all
        # the arithmetic of _evaluate compiled (one C call, the same numbers), if a C
        # compiler is there: it reads the input buffer and writes the output buffer
        self._fn = _monitor_function()
        if self._fn is not None:
            from onorbit_cosim.control.fastcall import caller

            self._fn.bind({"poses": self._u_poses}, {"errors": self._y_errors})
            self._fn.inputs["offset"][:] = (*self._xyz_ph, *self._q_ph, 2.0)
            self._fn_check = self._fn.outputs["check"]
            fast = caller(self._fn)
            self._fn_call = fast if fast is not None else self._fn
        self._evaluate()

    def _evaluate(self) -> None:
        if self._fn is None:
            self._evaluate_python()
        else:
            self._evaluate_compiled()

    def _evaluate_python(self) -> None:
        # _monitor_arithmetic on Python floats (the compiled path's operations)
        errors, _ = _monitor_arithmetic(self._u_poses.tolist(), (*self._xyz_ph, *self._q_ph),
                                        math.sqrt, math.atan2, abs, 2, self._check_inputs)
        self._y_errors[:] = errors

    def _check_inputs(self, stage: int, values: tuple) -> None:
        """The input tests of :func:`_monitor_arithmetic` (its ``check``): a non-finite
        number or a quaternion of norm < 1e-9 (pose_to_matrix refuses it: the exact test,
        naming the input, only when the quick one fails), a grasp attitude of norm 0."""
        if stage == 0:
            total, nd, nx, ng = values
            if not (math.isfinite(total) and nd >= 1e-9 and nx >= 1e-9 and ng >= 1e-9):
                for name, buf in self._inputs:
                    _pose_matrix(self, name, buf)  # raises for the first bad input
        elif not (values[0] > 0.0 and math.isfinite(values[0])):
            raise SlaveError(f"slave {self.name!r}: the grasp attitude of input "
                             f"'grasp_true' is not a rotation")

    def _evaluate_compiled(self) -> None:
        self._fn_call()
        total, nd, nx, ng = self._fn_check.tolist()
        if not (math.isfinite(total) and nd >= 1e-9 and nx >= 1e-9 and ng >= 1e-9):
            self._evaluate_python()  # the input test (raises, naming the input)

    def step(self, t: float, h: float) -> bool:
        self._evaluate()
        return True

    def do_step(self, t: float, h: float) -> bool:
        self._evaluate()
        return True

    # the state is the outputs (the default would deep-copy the attributes, the views of
    # the port buffers included, and restore detached copies of them)
    def get_state(self):
        return {k: v.copy() for k, v in self.y.items()}

    def set_state(self, state) -> None:
        for k, v in state.items():
            self.y[k][:] = v
