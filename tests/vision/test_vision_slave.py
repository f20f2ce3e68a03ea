"""Camera slave: life-cycle, frame timing, latency, hold on loss, image saving, state.

Truths: frame times from the frame-rate arithmetic; the true poses from the inputs,
composed with scipy ``Rotation``; accuracy bounds from test_vision_aruco.py's error model.
"""

import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from onorbit_cosim.cosim.slave import SlaveError
from onorbit_cosim.scenario.registry import load_slave_class
from onorbit_cosim.vision.slave import CameraSlave

# m_T_p of the ISS handrail (the camera's default target_model), models.md
MARKER_TO_GRASP_XYZ = (-0.161, -0.50, 0.30)  # m
MARKER_TO_GRASP_RPY = (0.0, 0.05, -1.5)  # rad, URDF rpy

# robot base somewhere in F_g, rotated; camera 0.4 m above it looking along the base's x;
# marker 0.6 m in front of the camera, facing it
ROBOT = (Rotation.from_rotvec([0.1, -0.3, 0.8]), np.array([1.0, -2.0, 0.5]))
CAM_IN_ROBOT = (Rotation.from_euler("xyz", [-np.pi / 2, 0, -np.pi / 2]),  # z_c along x_r
                np.array([0.0, 0.0, 0.4]))
MARKER_IN_CAM = (Rotation.from_euler("x", 180, degrees=True) * Rotation.from_rotvec(
    [0.1, 0.15, 0.2]), np.array([0.03, -0.02, 0.6]))


def compose(a, b):
    return a[0] * b[0], a[1] + a[0].apply(b[1])


def pose7(rt):
    return np.concatenate([rt[1], rt[0].as_quat()])


def world_poses(marker_in_cam=MARKER_IN_CAM):
    cam = compose(ROBOT, CAM_IN_ROBOT)
    return {"robot_pose": pose7(ROBOT), "camera_pose": pose7(cam),
            "marker_pose": pose7(compose(cam, marker_in_cam))}


def make(name="cam", t0=0.0, **params):
    s = CameraSlave(name, **params)
    s.setup_experiment(t0, 10.0)
    s.enter_initialization_mode()
    s.set_start_values(world_poses())
    s.exit_initialization_mode()
    return s


def run(s, t0, t1, h, inputs=None):
    """Step from t0 to t1; returns [(t_out, copy of outputs)]."""
    out, n = [], int(round((t1 - t0) / h))
    for i in range(n):
        t = t0 + i * h
        if inputs is not None:
            for k, v in inputs(t).items():
                s.u[k][:] = v
        assert s.do_step(t, h)
        out.append((t + h, {k: v.copy() for k, v in s.y.items()}))
    return out


def test_registered_and_documented():
    assert load_slave_class("camera") is CameraSlave
    names = {p.name: p for p in CameraSlave("c").port_list()}
    for port in ("camera_pose", "marker_pose", "robot_pose"):
        assert names[port].causality == "input" and names[port].size == 7
    for port, size in (("marker_pose_detected", 7), ("grasp_pose_detected", 7),
                       ("detected", 1), ("reprojection_error", 1)):
        assert names[port].causality == "output" and names[port].size == size
        assert names[port].depends_on == ()


def test_detected_poses_in_robot_frame_match_truth():
    s = make(noise_std=2.0, blur_sigma=0.5)
    hist = run(s, 0.0, 0.2, 0.001)
    # frames at k / 30 s for k = 0 .. 5 (6.0 would be at 0.2 s, the end time)
    assert s.frames_taken == math.ceil(0.2 * 30 - 1e-9)
    y = hist[-1][1]
    assert y["detected"][0] == 1.0
    r_T_m = compose(CAM_IN_ROBOT, MARKER_IN_CAM)  # truth, independent of F_g
    r_T_p = compose(r_T_m, (Rotation.from_euler("xyz", MARKER_TO_GRASP_RPY),
                            np.array(MARKER_TO_GRASP_XYZ)))
    est_m, est_p = y["marker_pose_detected"], y["grasp_pose_detected"]
    # 0.6 m: first-order bound 1.5 (z/f) 0.5 px (1 + sqrt2 z/L) = 7 mm (test_vision_aruco)
    assert np.linalg.norm(est_m[:3] - r_T_m[1]) < 0.007
    dtheta = (Rotation.from_quat(est_m[3:]).inv() * r_T_m[0]).magnitude()
    assert dtheta < np.radians(3.0)
    # grasp: dp <= dt + dtheta |t_p| (exact for the chain)
    assert np.linalg.norm(est_p[:3] - r_T_p[1]) <= np.linalg.norm(est_m[:3] - r_T_m[1]) + \
        dtheta * np.linalg.norm(MARKER_TO_GRASP_XYZ) + 1e-9
    assert 0.0 < y["reprojection_error"][0] < 0.5


def test_stepping_at_the_frame_rate_renders_every_step():
    s = make()
    hist = run(s, 0.0, 10 / 30, 1 / 30)
    assert s.frames_taken == 10
    assert all(y["detected"][0] == 1.0 for _, y in hist)
    # no latency: output at t + h comes from the frame taken at t
    np.testing.assert_allclose([y["frame_time"][0] for _, y in hist],
                               np.arange(10) / 30, atol=1e-12)


def test_latency_and_frame_times():
    latency, h, fps = 0.1, 0.001, 30.0
    s = make(latency=latency, frame_rate=fps)
    hist = run(s, 0.0, 0.5, h)
    # capture times: first communication point (multiple of h) at or after k / fps
    captures = np.array([math.ceil(k / fps / h - 1e-9) * h for k in range(int(0.5 * fps) + 1)])
    for t_out, y in hist:
        published = captures[captures + latency <= t_out + 1e-9]
        if published.size == 0:
            assert y["frame_time"][0] == -1.0 and y["detected"][0] == 0.0
        else:
            assert y["frame_time"][0] == pytest.approx(published[-1], abs=1e-12)
    assert hist[-1][1]["detected"][0] == 1.0


def test_marker_lost_holds_last_detection_and_drops_flag():
    lost_from = 0.3  # s: the marker jumps 3 m to the side of the camera (out of view)
    far = (MARKER_IN_CAM[0], np.array([3.0, 0.0, 0.6]))

    def inputs(t):
        return world_poses(far if t >= lost_from else MARKER_IN_CAM)

    s = make()
    hist = run(s, 0.0, 0.6, 0.001, inputs)
    before = [y for t, y in hist if t <= lost_from]
    after = [y for t, y in hist if t >= lost_from + 1 / 30 + 0.002]
    assert before[-1]["detected"][0] == 1.0
    assert all(y["detected"][0] == 0.0 for y in after)
    for y in after:  # held, not zeroed
        np.testing.assert_array_equal(y["marker_pose_detected"], before[-1]["marker_pose_detected"])
        np.testing.assert_array_equal(y["grasp_pose_detected"], before[-1]["grasp_pose_detected"])
    # ... and found again when it comes back
    hist2 = run(s, 0.6, 0.7, 0.001, lambda t: world_poses())
    assert hist2[-1][1]["detected"][0] == 1.0


def test_marker_behind_the_camera_is_not_an_error():
    behind = (MARKER_IN_CAM[0], np.array([0.0, 0.0, -0.6]))
    s = make()
    hist = run(s, 0.0, 0.1, 0.01, lambda t: world_poses(behind))
    assert all(y["detected"][0] == 0.0 for _, y in hist)
    np.testing.assert_array_equal(hist[-1][1]["marker_pose_detected"], [0, 0, 0, 0, 0, 0, 1])


def test_images_saved_every_n_frames(tmp_path):
    s = make(save_dir=str(tmp_path / "frames"), save_every=3)
    run(s, 0.0, 10 / 30, 1 / 30)
    files = sorted((tmp_path / "frames").glob("*.png"))
    assert [f.name for f in files] == [f"cam_{k:06d}.png" for k in (0, 3, 6, 9)]
    img = cv2.imread(str(files[0]))
    assert img.shape == (480, 640, 3)
    # axes drawn in colour (drawFrameAxes): the grey render alone has equal channels
    assert np.any(img[:, :, 0] != img[:, :, 2])


def test_same_seed_same_outputs_and_state_rollback():
    kw = dict(noise_std=6.0, blur_sigma=0.8, seed=5)
    a, b = make(**kw), make(**kw)
    ha, hb = run(a, 0.0, 0.2, 0.01), run(b, 0.0, 0.2, 0.01)
    for (_, ya), (_, yb) in zip(ha, hb, strict=True):
        for k in ya:
            np.testing.assert_array_equal(ya[k], yb[k])
    state = a.get_state()
    first = run(a, 0.2, 0.4, 0.01)
    a.set_state(state)
    again = run(a, 0.2, 0.4, 0.01)
    for (_, y1), (_, y2) in zip(first, again, strict=True):
        for k in y1:
            np.testing.assert_array_equal(y1[k], y2[k])
    c = make(noise_std=6.0, blur_sigma=0.8, seed=6)
    hc = run(c, 0.0, 0.2, 0.01)
    assert not np.array_equal(hc[-1][1]["marker_pose_detected"], ha[-1][1]["marker_pose_detected"])


def test_bad_inputs_and_parameters_name_the_culprit():
    s = make()
    s.u["marker_pose"][:] = 0.0  # zero quaternion
    with pytest.raises(SlaveError, match="marker_pose"):
        s.do_step(0.0, 0.01)
    with pytest.raises(SlaveError, match="intrinsics"):
        make(intrinsics=[500.0, 500.0, 320.0])
    with pytest.raises(SlaveError, match="marker_id"):
        make(marker_id=250)
    with pytest.raises(SlaveError, match="dictionary"):
        CameraSlave("c", dictionary="DICT_4X4_9999")
    with pytest.raises(SlaveError, match="frame_rate"):
        make(frame_rate=0.0)
    with pytest.raises(SlaveError, match="noise_std"):
        make(noise_std=-1.0)
    with pytest.raises(SlaveError, match="target_model.*no named frame 'handle'"):
        make(grasp_frame="handle")
    with pytest.raises(SlaveError, match="target_model.*'nowhere.urdf' does not exist"):
        make(target_model="nowhere.urdf")


def test_tracking_box_gives_the_same_detections_as_the_whole_frame():
    def inputs(t):  # the marker drifts across the view, then jumps (lost and re-found)
        shift = np.array([0.3 * t, -0.1 * t, 0.2 * t]) if t < 0.5 else np.array([-0.1, 0, 0])
        return world_poses((MARKER_IN_CAM[0], MARKER_IN_CAM[1] + shift))

    kw = dict(noise_std=3.0, blur_sigma=0.5, seed=2)
    fast, full = make(track_roi=True, **kw), make(track_roi=False, **kw)
    ha, hb = run(fast, 0.0, 0.8, 0.01, inputs), run(full, 0.0, 0.8, 0.01, inputs)
    assert all(y["detected"][0] == 1.0 for _, y in ha)
    for (_, ya), (_, yb) in zip(ha, hb, strict=True):
        # the sub-pixel iterations stop at 0.01 px, from slightly different starts in the
        # crop: sqrt(2) z^2 0.01 px / (f L) = 1e-4 m at 0.7 m (measured: 2e-6)
        np.testing.assert_allclose(ya["marker_pose_detected"], yb["marker_pose_detected"],
                                   atol=1e-4)
    # the tracking slave rendered only windows; its whole last frame, rendered on demand,
    # is the full-frame slave's (the same noise draws: one per frame in both)
    assert fast.frames_taken == full.frames_taken
    np.testing.assert_array_equal(fast.last_image, full.last_image)


def test_servo_monitor_errors_against_scipy():
    """Tracking and grasp errors of ServoMonitor against scipy ``Rotation`` compositions
    (grasp target g_T_p p_T_h with a non-trivial hand offset p_T_h)."""
    from onorbit_cosim.vision.slave import ServoMonitor

    rng = np.random.default_rng(11)
    xyz, rpy = (0.02, -0.03, 0.05), (np.pi, 0.1, -0.2)
    m = ServoMonitor("m", hand_offset_xyz=xyz, hand_offset_rpy=rpy)
    m.setup_experiment(0.0, None)
    m.enter_initialization_mode()
    m.exit_initialization_mode()
    R_ph = Rotation.from_euler("xyz", rpy)  # URDF rpy: fixed axes x, y, z
    for _ in range(5):
        rot = Rotation.random(3, random_state=rng.integers(1 << 30))
        pos = rng.normal(size=(3, 3))
        # quaternions not normalised on purpose (the slave normalises, as pose_to_matrix)
        scale = rng.uniform(0.5, 2.0, size=3)
        for k, name in enumerate(("pose_desired", "hand_pose", "grasp_true")):
            m.u[name][:] = np.r_[pos[k], scale[k] * rot[k].as_quat()]
        assert m.do_step(0.0, 0.01)
        d, x, g = rot
        g_h = g * R_ph
        g_pos = pos[2] + g.apply(xyz)
        np.testing.assert_allclose(m.y["tracking_error"][0], np.linalg.norm(pos[0] - pos[1]),
                                   rtol=1e-13)
        np.testing.assert_allclose(m.y["tracking_error_rot"][0], (d * x.inv()).magnitude(),
                                   rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(m.y["grasp_error"][0], np.linalg.norm(g_pos - pos[1]),
                                   rtol=1e-13)
        np.testing.assert_allclose(m.y["grasp_error_rot"][0], (g_h * x.inv()).magnitude(),
                                   rtol=1e-12, atol=1e-14)
    m.u["hand_pose"][3:] = 0.0
    with pytest.raises(SlaveError, match="'m'.*hand_pose"):
        m.do_step(0.0, 0.01)


def test_opencv_threads_give_the_same_frames():
    """One OpenCV thread or two: the same pixels, corners and poses, bit for bit (the truth:
    OpenCV's own result with its other thread count); the slave sets the process-wide count
    at initialisation, restores it at terminate, and refuses a second live camera slave that
    asks for another count."""
    from onorbit_cosim.vision.aruco import MarkerDetector
    from onorbit_cosim.vision.camera import MarkerSpec, SyntheticCamera
    from onorbit_cosim.vision.slave import tracking_window

    before = cv2.getNumThreads()
    spec = MarkerSpec("DICT_5X5_250", 238, 0.10)
    views = [MARKER_IN_CAM, (MARKER_IN_CAM[0], np.array([0.1, 0.05, 1.6])),  # far
             (MARKER_IN_CAM[0] * Rotation.from_rotvec([0.0, 0.6, 0.3]),
              np.array([-0.02, 0.01, 0.2]))]  # close, oblique: a large plate, 4 px cells

    def frames(threads):
        cv2.setNumThreads(threads)
        cam = SyntheticCamera(marker=spec, noise_std=3.0, blur_sigma=0.7, seed=5)
        det = MarkerDetector(marker=spec)
        out = []
        for rot, t in views:
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = rot.as_matrix(), t
            full, info = cam.render_relative(T)
            d = det.detect(full)
            assert d.detected
            win = tracking_window(d.corners, cam.intrinsics)
            crop, cinfo = cam.render_relative(T, window=win, noise=info.noise)
            dc = det.detect(crop, origin=cinfo.origin)
            out.append((full, crop, d.corners, d.c_T_m, d.reprojection_error, dc.corners,
                        dc.c_T_m))
        return out

    try:
        one, two = frames(1), frames(2)
        for a, b in zip(one, two, strict=True):
            for x, y in zip(a, b, strict=True):
                np.testing.assert_array_equal(x, y)
        cv2.setNumThreads(3)
        s = make(opencv_threads=2)
        assert cv2.getNumThreads() == 2
        with pytest.raises(SlaveError, match="opencv_threads.*process-wide"):
            make("cam2", opencv_threads=1)
        s2 = make("cam2", opencv_threads=2)
        s.terminate()
        assert cv2.getNumThreads() == 2  # cam2 still runs
        s2.terminate()
        assert cv2.getNumThreads() == 3  # the setting found by the first
        make("cam3", opencv_threads=0).terminate()  # 0: OpenCV's setting left alone
        assert cv2.getNumThreads() == 3
    finally:
        cv2.setNumThreads(before)


def test_servo_monitor_compiled_arithmetic_is_the_python_one():
    """ServoMonitor's compiled path (one C call) gives its Python arithmetic's numbers bit
    for bit (the figures of the metrics must not depend on whether a C compiler is there;
    the values themselves are checked against scipy above), and non-finite inputs are
    refused by name on both paths."""
    from onorbit_cosim.vision.slave import ServoMonitor

    rng = np.random.default_rng(12)
    m = ServoMonitor("m", hand_offset_xyz=(0.02, -0.03, 0.05), hand_offset_rpy=(3.0, 0.1, -0.2))
    m.setup_experiment(0.0, None)
    m.enter_initialization_mode()
    m.exit_initialization_mode()
    if m._fn is None:
        pytest.skip("no C compiler: the Python arithmetic is the only path")
    for _ in range(200):
        for name in ("pose_desired", "hand_pose", "grasp_true"):
            m.u[name][:] = np.r_[rng.normal(size=3), rng.uniform(1e-3, 1e3) * rng.normal(size=4)]
        m._evaluate_compiled()
        compiled = m._y_all.tobytes()
        m._evaluate_python()
        assert m._y_all.tobytes() == compiled
    m.u["grasp_true"][1] = np.nan
    with pytest.raises(SlaveError, match="'m'.*grasp_true"):
        m.do_step(0.0, 0.01)


def test_camera_frame_geometry_compiled_is_the_python_one_and_scipys():
    """The camera slave's frame geometry (``c_T_m`` rendered, ``r_T_c'`` for the robot
    frame): its compiled path (one C call) gives its Python arithmetic's numbers bit for
    bit, and both are scipy's rotations and compositions of the three input poses (to
    1e-15 relative: the same products in other roundings), with a camera mounting error
    (``camera_offset_*``); a non-finite number or a zero quaternion is refused naming the
    input on both paths."""
    from onorbit_cosim.vision import slave as vs

    rng = np.random.default_rng(3)
    s = make(camera_offset_xyz=(0.01, -0.02, 0.005), camera_offset_rpy=(0.02, -0.01, 0.03))
    assert s._frame_fn is not None  # (a C compiler: make setup; CI has one)
    off = (Rotation.from_euler("xyz", (0.02, -0.01, 0.03)), np.array([0.01, -0.02, 0.005]))
    for _ in range(300):
        poses = {}
        for name in vs._POSE_INPUTS:
            q = rng.uniform(1e-3, 1e3) * rng.normal(size=4)
            poses[name] = (Rotation.from_quat(q), rng.normal(size=3) * 10.0)
            s.u[name][:] = np.r_[poses[name][1], q]
        c_T_m, r_T_c = s._frame_geometry()
        fn, s._frame_fn = s._frame_fn, None  # the Python path
        py = s._frame_geometry()
        s._frame_fn = fn
        assert c_T_m.tobytes() == py[0].tobytes() and r_T_c.tobytes() == py[1].tobytes()

        def inv(a):
            return a[0].inv(), -a[0].inv().apply(a[1])

        for got, (rot, t) in ((c_T_m, compose(inv(poses["camera_pose"]), poses["marker_pose"])),
                              (r_T_c, compose(compose(inv(poses["robot_pose"]),
                                                      poses["camera_pose"]), off))):
            want = np.eye(4)
            want[:3, :3], want[:3, 3] = rot.as_matrix(), t
            scale = 1.0 + np.abs(want).max()
            assert np.abs(got - want).max() <= 1e-14 * scale, np.abs(got - want).max()
    for bad, value in (("marker_pose", np.nan), ("robot_pose", 0.0)):
        for path in ("compiled", "python"):
            t = make()
            if path == "python":
                t._frame_fn = None
            if value == 0.0:
                t.u[bad][3:7] = 0.0
            else:
                t.u[bad][1] = value
            with pytest.raises(SlaveError, match=f"'cam'.*{bad}"):
                t.do_step(0.0, 0.001)


def test_camera_native_step_is_its_do_step():
    """The camera's step as the master's compiled ticks make it (``native_calls``:
    master_loop.c's ``skip_before`` on the next frame's due time, then ``step`` when it
    returns -2) gives the outputs of ``do_step`` at every step, frames, latency and
    publishing included."""
    from native_calls import native

    def outputs(natively: bool):
        s = make(frame_rate=30.0, latency=0.01)
        step, update = native(s) if natively else (s.do_step, None)
        assert update is None
        out = []
        for i in range(120):
            assert step(i * 1e-3, 1e-3)
            out.append(b"".join(v.tobytes() for v in s.y.values()))
        return out, s.frames_taken

    (py, n_py), (c, n_c) = outputs(False), outputs(True)
    assert n_py == n_c == 4 and c == py
