"""Synthetic camera: image geometry and radiometry against closed forms and OpenCV.

The truths here do not come from the renderer: corner projections from
``cv2.projectPoints``, areas and centroids from ``cv2.contourArea`` / ``cv2.moments`` of the
projected polygons, the marker pattern from ``cv2.aruco.generateImageMarker`` at one pixel
per cell, the blurred-edge width from the Gaussian error function.
"""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from onorbit_cosim.vision.camera import MarkerSpec, PinholeIntrinsics, SyntheticCamera
from onorbit_cosim.vision.transforms import make_transform

FACING = Rotation.from_euler("x", 180, degrees=True)  # marker z towards the camera


def facing_pose(t, tilt_rotvec=(0.0, 0.0, 0.0)):
    R = (Rotation.from_rotvec(tilt_rotvec) * FACING).as_matrix()
    return make_transform(R, t)


def project(points_m, c_T_m, intr):
    rvec, _ = cv2.Rodrigues(c_T_m[:3, :3])
    px, _ = cv2.projectPoints(np.asarray(points_m, float), rvec, c_T_m[:3, 3], intr.K, None)
    return px.reshape(-1, 2)


def random_views(n, rng, z=(0.4, 1.2)):
    for _ in range(n):
        yield facing_pose([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(*z)],
                          rng.normal(size=3) * 0.3)


def test_intrinsics_from_hfov():
    intr = PinholeIntrinsics.from_hfov(640, 480, 60.0)
    assert intr.fx == pytest.approx(320.0 / np.tan(np.radians(30.0)), rel=1e-12)
    # a ray at +-30 deg hits the outer edge of the outermost pixels (centres at integers)
    u = intr.project([[np.tan(np.radians(30)), 0, 1], [-np.tan(np.radians(30)), 0, 1]])[:, 0]
    np.testing.assert_allclose(u, [639.5, -0.5], atol=1e-9)
    assert PinholeIntrinsics().fx == pytest.approx(intr.fx)  # the default is the same camera


def test_plate_area_and_centroid_match_projected_polygon():
    # white plate on black: pixel values = fraction of the pixel covered by the plate
    marker = MarkerSpec(quiet_zone=0.25)
    cam = SyntheticCamera(marker=marker, white_level=1.0, black_level=1.0, background=0.0)
    half = 0.5 * marker.length * 1.5
    plate = [[-half, half, 0], [half, half, 0], [half, -half, 0], [-half, -half, 0]]
    vv, uu = np.mgrid[0:480, 0:640]
    for T in random_views(5, np.random.default_rng(1)):
        img, info = cam.render_relative(T)
        assert info.visible
        poly = project(plate, T, cam.intrinsics).astype(np.float32)
        m = cv2.moments(poly)
        cover = img.astype(float) / 255.0
        # 8-bit quantisation: +-0.5 grey level on ~1e3 edge pixels, averaging out (~1e-5)
        assert cover.sum() == pytest.approx(m["m00"], rel=2e-4)
        assert (cover * uu).sum() / cover.sum() == pytest.approx(m["m10"] / m["m00"], abs=0.01)
        assert (cover * vv).sum() / cover.sum() == pytest.approx(m["m01"] / m["m00"], abs=0.01)


def test_marker_pattern_matches_projected_cells():
    # black cells on white: 1 - value = black coverage; truth = the projected black cells
    marker = MarkerSpec(quiet_zone=0.25)
    cam = SyntheticCamera(marker=marker, white_level=1.0, black_level=0.0, background=1.0)
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_250)
    cells = cv2.aruco.generateImageMarker(dictionary, 238, 6, borderBits=1)  # 1 px per cell
    c = marker.length / 6
    vv, uu = np.mgrid[0:480, 0:640]
    for T in random_views(3, np.random.default_rng(2)):
        img, _ = cam.render_relative(T)
        area = mu = mv = 0.0
        for row in range(6):
            for col in range(6):
                if cells[row, col] > 127:
                    continue
                x0, y0 = -marker.length / 2 + col * c, marker.length / 2 - row * c
                quad = [[x0, y0, 0], [x0 + c, y0, 0], [x0 + c, y0 - c, 0], [x0, y0 - c, 0]]
                m = cv2.moments(project(quad, T, cam.intrinsics).astype(np.float32))
                area, mu, mv = area + m["m00"], mu + m["m10"], mv + m["m01"]
        black = 1.0 - img.astype(float) / 255.0
        assert black.sum() == pytest.approx(area, rel=5e-4)
        assert (black * uu).sum() / black.sum() == pytest.approx(mu / area, abs=0.01)
        assert (black * vv).sum() / black.sum() == pytest.approx(mv / area, abs=0.01)


def test_blurred_edge_width_matches_gaussian():
    # a step blurred by a Gaussian of sigma_b and integrated over a 1-px box has a 10-90 %
    # rise of 2 * 1.2816 * sqrt(sigma_b^2 + 1/12) px (erf; the box adds variance 1/12)
    sigma = 2.0
    cam = SyntheticCamera(white_level=1.0, black_level=1.0, background=0.0, blur_sigma=sigma)
    img, info = cam.render_relative(facing_pose([0.0, 0.0, 0.5]))
    row = img[240].astype(float) / 255.0
    left = np.arange(0, 320)
    x10 = np.interp(0.1, row[left], left)
    x90 = np.interp(0.9, row[left], left)
    expected = 2 * 1.2815516 * np.sqrt(sigma**2 + 1 / 12)
    assert x90 - x10 == pytest.approx(expected, rel=0.05)


def test_gain_offset_and_noise_level():
    cam = SyntheticCamera(background=0.4, gain=1.2, offset=10.0)
    assert np.all(cam.blank() == round(255 * 1.2 * 0.4 + 10.0))
    noisy = SyntheticCamera(background=0.4, noise_std=5.0, seed=3).blank().astype(float)
    # 307200 samples: the sample std is within 1 % of 5 (rounding adds 1/12 grey^2)
    assert noisy.mean() == pytest.approx(255 * 0.4, abs=0.05)
    assert noisy.std() == pytest.approx(np.sqrt(25 + 1 / 12), rel=0.01)


def test_same_seed_same_images_other_seed_other_images():
    poses = list(random_views(4, np.random.default_rng(5)))
    kw = dict(noise_std=3.0, blur_sigma=0.7)
    a = SyntheticCamera(seed=11, **kw)
    b = SyntheticCamera(seed=11, **kw)
    c = SyntheticCamera(seed=12, **kw)
    for T in poses:
        ia, ib, ic = a.render_relative(T)[0], b.render_relative(T)[0], c.render_relative(T)[0]
        assert np.array_equal(ia, ib)
        assert not np.array_equal(ia, ic)
    # successive frames of one camera carry fresh noise
    assert not np.array_equal(b.render_relative(poses[0])[0], b.render_relative(poses[0])[0])


@pytest.mark.parametrize("t, tilt, why", [
    ([0.0, 0.0, -1.0], (0, 0, 0), "behind the camera"),
    ([2.0, 0.0, 1.0], (0, 0, 0), "right of the field of view"),
    ([0.0, -1.5, 1.0], (0, 0, 0), "above the field of view"),
    ([0.0, 0.0, 1.0], (np.pi, 0, 0), "seen from behind (back face)"),
    ([0.0, 0.0, 1.0], (np.pi / 2, 0, 0), "edge on"),
    ([0.0, 0.0, 0.0], (0, 0, 0), "at the projection centre"),
])
def test_invisible_marker_gives_blank_frame(t, tilt, why):
    cam = SyntheticCamera()
    img, info = cam.render_relative(facing_pose(t, tilt))
    assert not info.visible, why
    assert img.shape == (480, 640) and img.dtype == np.uint8
    assert np.array_equal(img, cam.blank()), why


def test_plate_crossing_the_near_plane_does_not_crash():
    # camera 2 cm from a steeply tilted plate: part of it is behind the camera
    cam = SyntheticCamera(noise_std=2.0)
    for angle in np.radians([60, 80, 85, 89]):
        img, info = cam.render_relative(facing_pose([0.0, 0.0, 0.02], (angle, 0, 0)))
        assert img.shape == (480, 640) and img.dtype == np.uint8
        assert info.visible and info.corners_px is None  # some corners are behind


def test_world_frame_poses_give_the_relative_render():
    cam = SyntheticCamera()
    g_T_c = make_transform(Rotation.from_rotvec([0.3, -0.2, 1.0]).as_matrix(), [1.0, 2.0, 3.0])
    c_T_m = facing_pose([0.05, -0.02, 0.7], (0.2, 0.1, 0.0))
    g_T_m = g_T_c @ c_T_m
    pose7 = lambda T: np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_quat()])
    assert np.array_equal(cam.render(pose7(g_T_c), pose7(g_T_m)), cam.render_relative(c_T_m)[0])


@pytest.mark.parametrize("kwargs", [
    dict(noise_std=-1.0), dict(blur_sigma=np.nan), dict(supersampling=0),
    dict(background=1.5), dict(frame_rate=0.0),
])
def test_bad_camera_parameters_raise(kwargs):
    with pytest.raises(ValueError):
        SyntheticCamera(**kwargs)


@pytest.mark.parametrize("kwargs", [
    dict(marker_id=250), dict(dictionary="DICT_4X4_2500"), dict(length=0.0),
])
def test_bad_marker_raises(kwargs):
    with pytest.raises(ValueError):
        MarkerSpec(**kwargs)


def test_window_render_is_the_full_frame_there():
    """A window of the frame (render_relative(..., window=...)) has exactly the full
    frame's pixels there, noise included (the same draw passed back), also when the window
    cuts the marker or its blur margin or sticks out of the image."""
    cam = SyntheticCamera(noise_std=4.0, blur_sigma=1.2, seed=5)
    T = facing_pose([0.05, -0.02, 0.5], (0.2, -0.25, 0.5))
    full, info = cam.render_relative(T)
    for box in ((-30, -30, 700, 500), (280, 200, 300, 330), (0, 0, 20, 20), (600, 400, 900, 900)):
        win, winfo = cam.render_relative(T, window=box, noise=info.noise)
        u0, v0 = winfo.origin
        assert (u0, v0) == (max(box[0], 0), max(box[1], 0))
        np.testing.assert_array_equal(win, full[v0:min(box[3], 479) + 1,
                                                u0:min(box[2], 639) + 1])
    with pytest.raises(ValueError, match="does not overlap"):
        cam.render_relative(T, window=(700, 0, 800, 10))
