"""ArUco detection and pose on rendered frames with known ground truth.

Truths: the true corner projections from ``cv2.projectPoints``; the true marker pose from
the render's input; the grasp chain composed with scipy ``Rotation``.

Error model used for the bounds (first order, fronto-parallel marker of side L at depth z,
focal length f px; e = corner error, px): a common radial corner error e changes the
apparent size s = f L / z px by 2 e / sqrt(2) on the half diagonal, so the depth error is
dz = z e sqrt(2) / (s / sqrt(2) * sqrt(2)) ... = sqrt(2) z^2 e / (f L); a common shift e
moves the marker laterally by z e / f. Hence
    |dt| <= (z / f) e_max (1 + sqrt(2) z / L)
for the worst corner error e_max, times 1.5 to cover tilts up to ~30 deg (1 / cos) and
second-order terms. The depth term makes the error grow as z^2.
"""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from onorbit_cosim.model.urdf import ModelError
from onorbit_cosim.vision.aruco import (
    MarkerDetector,
    detection_in_robot,
    grasp_in_robot,
    marker_to_grasp,
)
from onorbit_cosim.vision.camera import MarkerSpec, SyntheticCamera
from onorbit_cosim.vision.transforms import make_transform

# m_T_p of the ISS handrail, models.md (the original framework's values)
MARKER_TO_GRASP_XYZ = (-0.161, -0.50, 0.30)  # m
MARKER_TO_GRASP_RPY = (0.0, 0.05, -1.5)  # rad, URDF rpy

FACING = Rotation.from_euler("x", 180, degrees=True)
DISTANCES = (0.3, 0.5, 1.0, 1.5, 2.0)  # m
NOISES = (0.0, 2.0, 5.0, 10.0)  # grey levels
FRAMES = 8


def random_view(d, rng):
    """Marker at depth d, in the field of view, tilted by ~10 deg per axis (1 sigma)."""
    R = (Rotation.from_rotvec(rng.normal(size=3) * np.radians(10)) * FACING).as_matrix()
    return make_transform(R, [rng.uniform(-0.1, 0.1) * d, rng.uniform(-0.1, 0.1) * d, d])


def true_corners(T, det):
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    px, _ = cv2.projectPoints(det.marker.object_corners(), rvec, T[:3, 3], det.intrinsics.K, None)
    return px.reshape(4, 2)


def angle_between(Ra, Rb):
    return Rotation.from_matrix(Ra.T @ Rb).magnitude()


@pytest.fixture(scope="module")
def study():
    """Pose errors on FRAMES random views per (distance, noise); blur 0.5 px."""
    det = MarkerDetector()
    rows = {}
    for noise in NOISES:
        cam = SyntheticCamera(noise_std=noise, blur_sigma=0.5, seed=int(noise * 10))
        rng = np.random.default_rng(42)  # the same views for every noise level
        for d in DISTANCES:
            out = []
            for _ in range(FRAMES):
                T = random_view(d, rng)
                img, _ = cam.render_relative(T)
                out.append((T, det.detect(img)))
            rows[d, noise] = out
    return det, rows


def test_pose_error_within_corner_error_propagation(study):
    det, rows = study
    f, L = det.intrinsics.fx, det.marker.length
    table = []
    for (d, noise), frames in rows.items():
        pos_err, corner_rms = [], []
        for T, r in frames:
            assert r.detected, (d, noise, r.reason)
            e = np.linalg.norm(r.corners - true_corners(T, det), axis=1)
            # corner accuracy of sub-pixel refinement on these frames: the noise-limited part
            # is ~0.02 px at 10 grey levels (edge Cramer-Rao bound, contrast ~220 grey
            # levels); cornerSubPix on a blurred corner is biased inwards by ~0.15 px
            # (measured on noise-free frames, independent of supersampling): 0.5 px bounds both
            assert np.sqrt(np.mean(e**2)) < 0.5, (d, noise)
            z = T[2, 3]
            err = np.linalg.norm(r.c_T_m[:3, 3] - T[:3, 3])
            assert err <= 1.5 * (z / f) * e.max() * (1 + np.sqrt(2) * z / L), (d, noise)
            pos_err.append(err)
            corner_rms.append(np.sqrt(np.mean(e**2)))
        table.append((d, noise, 1e3 * np.sqrt(np.mean(np.square(pos_err))),
                      np.sqrt(np.mean(np.square(corner_rms)))))
    print("\n  d [m]  noise [grey]  position RMS [mm]  corner RMS [px]")
    for d, noise, pe, ce in table:
        print(f"  {d:5.1f}  {noise:12.1f}  {pe:17.2f}  {ce:15.3f}")


def test_position_error_grows_as_distance_squared(study):
    _, rows = study
    rms = {d: np.sqrt(np.mean([np.sum((r.c_T_m[:3, 3] - T[:3, 3]) ** 2)
                               for n in NOISES for T, r in rows[d, n]])) for d in DISTANCES}
    # depth dominates: dz ~ z^2 at a fixed corner error -> ratio 16 from 0.5 m to 2 m; the
    # corner error itself varies by less than a factor 2 over this range
    assert 8.0 < rms[2.0] / rms[0.5] < 32.0


def test_orientation_error_close_up(study):
    _, rows = study
    for d in (0.3, 0.5):
        for noise in NOISES:
            for T, r in rows[d, noise]:
                # out-of-plane tilt of a small square is ill-conditioned (IPPE's two-fold
                # ambiguity), growing fast with distance; close up it is well below 3 deg
                assert np.degrees(angle_between(r.c_T_m[:3, :3], T[:3, :3])) < 3.0


def test_reported_reprojection_error_is_the_residual(study):
    det, rows = study
    for frames in rows.values():
        for _, r in frames:
            proj = true_corners(r.c_T_m, det)  # projection through the estimated pose
            rms = np.sqrt(np.mean(np.sum((proj - r.corners) ** 2, axis=1)))
            assert r.reprojection_error == pytest.approx(rms, rel=1e-6, abs=1e-9)
            # and bit for bit the number of cv2.projectPoints from OpenCV's own rvec, tvec
            # (the detector computes it on Python floats in projectPoints' order)
            proj, _ = cv2.projectPoints(det.marker.object_corners(), r.rvec, r.tvec,
                                        det.intrinsics.K, np.zeros(5))
            rms = float(np.sqrt(np.mean(np.sum((proj.reshape(4, 2) - r.corners) ** 2, axis=1))))
            assert r.reprojection_error == rms


def test_grasp_chain_against_scipy_composition():
    rng = np.random.default_rng(3)
    rp = Rotation.from_euler("xyz", MARKER_TO_GRASP_RPY)  # URDF rpy = extrinsic xyz
    tp = np.array(MARKER_TO_GRASP_XYZ)
    for _ in range(20):
        rc, rm = Rotation.random(random_state=rng), Rotation.random(random_state=rng)
        tc, tm = rng.normal(size=3), rng.normal(size=3)
        pose7 = lambda r, t: np.concatenate([t, r.as_quat()])
        r_T_p = grasp_in_robot(pose7(rc, tc), pose7(rm, tm))
        expected_R = (rc * rm * rp).as_matrix()
        expected_t = tc + rc.apply(tm + rm.apply(tp))
        np.testing.assert_allclose(r_T_p[:3, :3], expected_R, atol=1e-12)
        np.testing.assert_allclose(r_T_p[:3, 3], expected_t, atol=1e-12)
    np.testing.assert_allclose(marker_to_grasp()[:3, :3], rp.as_matrix(), atol=1e-14)
    np.testing.assert_array_equal(marker_to_grasp()[:3, 3], tp)  # as written in the URDF


def test_marker_to_grasp_from_other_frames_and_errors(tmp_path):
    # frames on one link, not chained: (link_T_marker)^-1 link_T_grasp
    rm = Rotation.from_euler("xyz", [0.2, -0.4, 1.0])
    p = tmp_path / "t.urdf"
    p.write_text("""<robot name="t"><link name="b"><inertial><mass value="1"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
      <link name="m"/><joint name="jm" type="fixed"><parent link="b"/><child link="m"/>
      <origin xyz="1 2 3" rpy="0.2 -0.4 1.0"/></joint>
      <link name="g"/><joint name="jg" type="fixed"><parent link="b"/><child link="g"/>
      <origin xyz="0 0 1" rpy="0 0 0"/></joint></robot>""")
    T = marker_to_grasp(str(p), "m", "g")
    np.testing.assert_allclose(T[:3, :3], rm.inv().as_matrix(), atol=1e-15)
    np.testing.assert_allclose(T[:3, 3], rm.inv().apply(np.array([0, 0, 1]) - [1, 2, 3]),
                               atol=1e-15)
    with pytest.raises(ModelError, match=r"t\.urdf.*no named frame 'nope'"):
        marker_to_grasp(str(p), "m", "nope")


def test_grasp_pose_from_a_rendered_frame():
    det = MarkerDetector()
    cam = SyntheticCamera(noise_std=2.0, blur_sigma=0.5, seed=1)
    rng = np.random.default_rng(8)
    m_T_p = marker_to_grasp()
    for _ in range(5):
        r_T_c = make_transform(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))
        c_T_m = random_view(0.6, rng)
        img, _ = cam.render_relative(c_T_m)
        r_T_m_est, r_T_p_est = detection_in_robot(r_T_c, det.detect(img), m_T_p)
        r_T_m = r_T_c @ c_T_m  # truth
        dt = np.linalg.norm(r_T_m_est[:3, 3] - r_T_m[:3, 3])
        dtheta = angle_between(r_T_m_est[:3, :3], r_T_m[:3, :3])
        # exact for the chain: dp = dt + (R_est - R) t_p, |(R_est - R) t_p| <= dtheta |t_p|
        dp = np.linalg.norm(r_T_p_est[:3, 3] - (r_T_m @ m_T_p)[:3, 3])
        assert dp <= dt + dtheta * np.linalg.norm(m_T_p[:3, 3]) + 1e-12
        assert dt < 0.003  # 0.6 m: first-order bound 1.5 (z/f) 0.5 px (1 + sqrt2 z/L) = 7 mm


def test_window_search_finds_the_corners_of_opencvs_default_parameters():
    """In a tracking window the detector drops short contours (minMarkerPerimeterRate 0.3
    of the window instead of OpenCV's 0.03): the marker's corners are those OpenCV's
    default parameters find in the same window, bit for bit, near and far, with noise."""
    from onorbit_cosim.vision.slave import tracking_window

    det = MarkerDetector()
    rng = np.random.default_rng(4)
    found = 0
    for noise, blur, d in ((0.0, 0.0, 0.85), (4.0, 0.8, 0.4), (10.0, 0.5, 2.5)):
        cam = SyntheticCamera(noise_std=noise, blur_sigma=blur, seed=3)
        for _ in range(3):
            T = random_view(d, rng)
            img, info = cam.render_relative(T)
            box = tracking_window(info.corners_px + rng.uniform(-10, 10, size=2),
                                  cam.intrinsics)
            crop, _ = cam.render_relative(T, window=box, noise=info.noise)
            crop = np.ascontiguousarray(crop)
            window, _ = det._find(crop, window=True)
            default, _ = det._find(crop)
            assert (window is None) == (default is None)
            if default is not None:
                found += 1
                np.testing.assert_array_equal(window, default)
    assert found >= 8  # one far, noisy view is missed by both (22 px marker, noise 10)


def test_detection_flag_drops_when_marker_leaves_the_view():
    det, cam = MarkerDetector(), SyntheticCamera(noise_std=2.0, seed=0)
    flags = []
    for x in np.linspace(0.0, 0.8, 17):  # at 0.8 m depth the view ends at x = 0.46 m
        img, _ = cam.render_relative(make_transform(FACING.as_matrix(), [x, 0.0, 0.8]))
        flags.append(det.detect(img).detected)
    assert flags[0] and not flags[-1]
    assert flags == sorted(flags, reverse=True)  # once lost, stays lost further out
    behind = cam.render_relative(make_transform(FACING.as_matrix(), [0.0, 0.0, -0.8]))[0]
    assert not det.detect(behind).detected


def test_other_marker_id_is_not_detected():
    cam = SyntheticCamera(marker=MarkerSpec(marker_id=7))
    img, _ = cam.render_relative(make_transform(FACING.as_matrix(), [0.0, 0.0, 0.6]))
    r = MarkerDetector().detect(img)
    assert not r.detected and "238" in r.reason and "7" in r.reason


@pytest.mark.parametrize("image, why", [
    (None, "not a numpy array"),
    ([[0, 1], [2, 3]], "not a numpy array"),
    (np.zeros((0, 0), np.uint8), "empty"),
    (np.zeros((480, 640, 2), np.uint8), "shape"),
    (np.zeros((480, 640, 3, 1), np.uint8), "shape"),
    (np.zeros((240, 320), np.uint8), "size"),
    (np.full((480, 640), np.nan), "non-finite"),
    (np.zeros((480, 640), complex), "dtype"),
    (np.zeros((480, 640), bool), "dtype"),
    (np.zeros((480, 640), object), "dtype"),
    (np.full((480, 640), 0.5), "uniform"),
    (np.full((480, 640), 128, np.uint8), "no marker"),
    (np.random.default_rng(0).integers(0, 256, (480, 640)).astype(np.uint8), "no marker"),
])
def test_bad_or_empty_frames_give_clean_no_detection(image, why):
    r = MarkerDetector().detect(image)
    assert not r.detected and r.c_T_m is None and np.isnan(r.reprojection_error)
    assert why in r.reason


def test_nan_pixel_in_a_marker_frame_is_rejected_and_other_formats_accepted():
    cam, det = SyntheticCamera(), MarkerDetector()
    T = make_transform(FACING.as_matrix(), [0.02, 0.01, 0.6])
    img, _ = cam.render_relative(T)
    ref = det.detect(img)
    assert ref.detected
    f = img.astype(float) / 255.0
    f[10, 10] = np.nan
    assert not det.detect(f).detected
    for other in (img.astype(np.float32) / 255.0, img.astype(np.uint16) * 257,
                  cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), img[:, :, None]):
        r = det.detect(other)
        assert r.detected
        np.testing.assert_allclose(r.c_T_m[:3, 3], ref.c_T_m[:3, 3], atol=1e-3)
