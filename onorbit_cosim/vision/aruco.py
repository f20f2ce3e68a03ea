"""ArUco detection, marker pose and the marker -> grasp chain (paper Section 4.4).

The paper obtains the marker pose in the robot frame ``r_T_m`` from the head camera with
ArUco (its reference [48]) and composes it with the fixed, known marker -> grasp
transform ``m_T_p`` to get the grasp pose the hand must reach::

    r_T_p = r_T_c  c_T_m  m_T_p                                         (Section 4.4)

``r_T_c`` (camera optical frame -> robot base frame) comes from the robot's kinematics;
``c_T_m`` from the image: ``cv2.aruco.ArucoDetector`` finds the marker and its four corners
(sub-pixel refined), ``cv2.solvePnP(..., flags=cv2.SOLVEPNP_IPPE_SQUARE)`` (infinitesimal
plane-based pose estimation for a square, Collins and Bartoli 2014) returns the pose.

Frames: camera optical frame ``c`` (OpenCV: z forward, x right, y down); marker frame
``m`` (ArUco: origin at the centre of the black square, z out of the printed face, x to
the right, y up; see camera.py); grasp frame ``p``; robot base frame ``r``.

Defaults from models.md (the original framework's values): marker id 238, side 0.10 m.
``m_T_p`` is read from the target's model file (:func:`marker_to_grasp`): in
``models/iss_handrail/iss_handrail.urdf`` the fixed joint ``grasp_fixed`` from the frame
``marker`` to the frame ``grasp`` (xyz (-0.161, -0.50, 0.30) m, rpy (0, 0.05, -1.5) rad,
models.md).

A frame that cannot be used (no marker, empty, wrong dtype or shape, non-finite pixels)
gives a :class:`MarkerDetection` with ``detected = False`` and a ``reason``; never an
exception.

Tests against independent truths:

- the rendered frame's true pose and a corner-error bound:
  ``tests/vision/test_vision_aruco.py::test_pose_error_within_corner_error_propagation``
- scipy's Rotation:
  ``tests/vision/test_vision_aruco.py::test_grasp_chain_against_scipy_composition``
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from .camera import MarkerSpec, PinholeIntrinsics, aruco_dictionary
from .transforms import invert_transform, pose_to_matrix

#: The target model whose named frames ``marker`` and ``grasp`` give ``m_T_p``.
HANDRAIL_MODEL = "iss_handrail"

#: OpenCV's ``minMarkerPerimeterRate`` in a tracking window (see MarkerDetector.detect)
WINDOW_MIN_PERIMETER_RATE = 0.3

CORNER_REFINEMENT = {
    "none": cv2.aruco.CORNER_REFINE_NONE,
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
}


def marker_to_grasp(model: str = HANDRAIL_MODEL, marker: str = "marker",
                    grasp: str = "grasp") -> np.ndarray:
    """``m_T_p`` (4x4): the pose of the named frame ``grasp`` in the named frame ``marker``
    of the URDF ``model`` (a path, or a name under the repository's ``models/``).

    When ``grasp`` hangs on ``marker`` through fixed joints (as in the ISS handrail model)
    this is the product of their origins, exactly as written in the file; otherwise
    ``(link_T_marker)^-1 link_T_grasp`` on their common link. Raises
    :class:`~onorbit_cosim.model.urdf.ModelError` naming the file and the frame.
    """
    return _marker_to_grasp(str(model), marker, grasp).copy()


@lru_cache(maxsize=16)
def _marker_to_grasp(model: str, marker: str, grasp: str) -> np.ndarray:
    from onorbit_cosim.model.urdf import ModelError, load_urdf, resolve_model_path

    path = resolve_model_path(model)
    tree = load_urdf(path)
    for name in (marker, grasp):
        if name not in tree.frames:
            raise ModelError(f"model file {str(path)!r}: no named frame {name!r} (the "
                             f"marker -> grasp transform); frames are {sorted(tree.frames)}")
    if marker == grasp:
        return np.eye(4)
    T, f = None, tree.frames[grasp]
    while f.name != marker:  # up the chain of fixed joints of named frames
        T = f.origin if T is None else f.origin @ T
        if f.parent not in tree.frames:
            break
        f = tree.frames[f.parent]
    else:
        return T
    Tm, Tg = tree.frames[marker], tree.frames[grasp]
    if Tm.link != Tg.link:
        raise ModelError(f"model file {str(path)!r}: frames {marker!r} and {grasp!r} are "
                         "on different links (m_T_p must be fixed)")
    return invert_transform(Tm.transform) @ Tg.transform


def grasp_in_robot(r_T_c, c_T_m, m_T_p=None) -> np.ndarray:
    """``r_T_p = r_T_c c_T_m m_T_p`` (Section 4.4); arguments 4x4 or 7-vector poses."""
    m_T_p = marker_to_grasp() if m_T_p is None else pose_to_matrix(m_T_p)
    return pose_to_matrix(r_T_c) @ pose_to_matrix(c_T_m) @ m_T_p


@dataclass(frozen=True)
class MarkerDetection:
    """Result of :meth:`MarkerDetector.detect`.

    ``c_T_m``: marker pose in the camera optical frame (4x4, m), None if not detected;
    ``reprojection_error``: RMS distance (px) between the detected corners and the
    projections of the model corners through the estimated pose (NaN if not detected);
    ``corners``: detected corners ``(4, 2)`` px in ArUco order; ``rvec``, ``tvec``: the
    OpenCV pose vectors (for ``cv2.drawFrameAxes``); ``reason``: why not detected.
    """

    detected: bool
    c_T_m: np.ndarray | None = None
    reprojection_error: float = float("nan")
    corners: np.ndarray | None = None
    rvec: np.ndarray | None = None
    tvec: np.ndarray | None = None
    reason: str = ""


def _no(reason: str) -> MarkerDetection:
    return MarkerDetection(False, reason=reason)


class MarkerDetector:
    """Finds one ArUco marker (dictionary, id, side from a :class:`MarkerSpec`) and
    estimates its pose in the camera frame from ``intrinsics``.

    ``corner_refinement``: one of ``'none' | 'subpix' | 'contour' | 'apriltag'``
    (``cv2.aruco.CORNER_REFINE_*``). Sub-pixel refinement uses a window of up to 5 px,
    at most one code cell (OpenCV's default, 0.3 cell, leaves a far marker unrefined:
    0.6 px corner error at 2 m against 0.4 px with one cell, measured on this camera) and
    iterates to 0.01 px; ``detector_parameters`` overrides any
    ``cv2.aruco.DetectorParameters`` attribute by name. If several markers with the wanted
    id are in view, the largest (in the image) is used; other ids are ignored. Lens
    distortion is zero (the synthetic camera has none).
    """

    def __init__(self, intrinsics: PinholeIntrinsics | None = None,
                 marker: MarkerSpec | None = None, corner_refinement: str = "subpix",
                 detector_parameters: dict | None = None):
        self.intrinsics = intrinsics or PinholeIntrinsics()
        self.marker = marker or MarkerSpec()
        if corner_refinement not in CORNER_REFINEMENT:
            raise ValueError(f"corner_refinement must be one of {list(CORNER_REFINEMENT)}, "
                             f"got {corner_refinement!r}")
        settings = {"cornerRefinementMethod": CORNER_REFINEMENT[corner_refinement],
                    "cornerRefinementWinSize": 5, "relativeCornerRefinmentWinSize": 1.0,
                    "cornerRefinementMinAccuracy": 0.01, "cornerRefinementMaxIterations": 100,
                    **(detector_parameters or {})}
        params, window_params = cv2.aruco.DetectorParameters(), cv2.aruco.DetectorParameters()
        for key, value in settings.items():
            if not hasattr(params, key):
                raise ValueError(f"cv2.aruco.DetectorParameters has no attribute {key!r}")
            setattr(params, key, value)
            setattr(window_params, key, value)
        # in a tracking window (detect with origin): contours shorter than
        # WINDOW_MIN_PERIMETER_RATE of its larger side are dropped before the polygon fit
        window_params.minMarkerPerimeterRate = max(params.minMarkerPerimeterRate,
                                                   WINDOW_MIN_PERIMETER_RATE)
        dictionary = aruco_dictionary(self.marker.dictionary)
        self._detector = cv2.aruco.ArucoDetector(dictionary, params)
        self._window_detector = cv2.aruco.ArucoDetector(dictionary, window_params)
        self._object = self.marker.object_corners().astype(np.float64)
        self._K = self.intrinsics.K
        self._dist = np.zeros(5)
        self._object_list = self._object.tolist()
        self._fxy = (float(self._K[0, 0]), float(self._K[1, 1]), float(self._K[0, 2]),
                     float(self._K[1, 2]))

    def _as_grey(self, image, origin=None) -> tuple[np.ndarray | None, str]:
        if not isinstance(image, np.ndarray):
            return None, f"image is not a numpy array ({type(image).__name__})"
        if image.size == 0:
            return None, "image is empty"
        if image.ndim == 3 and image.shape[2] in (1, 3, 4):
            pass
        elif image.ndim != 2:
            return None, f"image shape {image.shape} is not (H, W) or (H, W, 1|3|4)"
        if origin is None:
            if image.shape[:2] != self.intrinsics.shape:
                return None, (f"image size {image.shape[1]}x{image.shape[0]} does not match "
                              f"the camera's {self.intrinsics.width}x{self.intrinsics.height}")
        elif not (0 <= origin[0] and 0 <= origin[1]
                  and origin[0] + image.shape[1] <= self.intrinsics.width
                  and origin[1] + image.shape[0] <= self.intrinsics.height):
            return None, (f"window {image.shape[1]}x{image.shape[0]} at pixel {tuple(origin)} "
                          f"is not inside the camera's {self.intrinsics.width}x"
                          f"{self.intrinsics.height} image")
        if image.dtype == np.uint8:
            img = image
        elif image.dtype == np.uint16:
            img = (image >> 8).astype(np.uint8)
        elif np.issubdtype(image.dtype, np.floating):
            if not np.all(np.isfinite(image)):
                return None, "image has non-finite pixels"
            lo, hi = float(image.min()), float(image.max())
            if hi <= lo:
                return None, "image is uniform"
            # floats: contrast-stretched to 0..255 (thresholding is contrast-invariant)
            img = np.rint((image - lo) * (255.0 / (hi - lo))).astype(np.uint8)
        else:
            return None, f"image dtype {image.dtype} is not uint8, uint16 or float"
        if img.ndim == 3:
            if img.shape[2] == 1:
                img = img[:, :, 0]
            else:
                img = cv2.cvtColor(np.ascontiguousarray(img),
                                   cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
        return np.ascontiguousarray(img), ""

    def _find(self, grey: np.ndarray, window: bool = False) -> tuple[np.ndarray | None, str]:
        """Corners ``(4, 2)`` of the wanted marker in ``grey`` (the largest), or a reason;
        ``window``: ``grey`` is a tracking window (see :meth:`detect`)."""
        try:
            detector = self._window_detector if window else self._detector
            corners, ids, _ = detector.detectMarkers(grey)
        except cv2.error as exc:  # pragma: no cover - defensive: OpenCV rejects the frame
            return None, f"OpenCV detection failed: {exc}"
        if ids is None or len(ids) == 0:
            return None, "no marker in the image"
        if len(ids) == 1 and int(ids.reshape(-1)[0]) == self.marker.marker_id:  # usual case
            return corners[0].reshape(4, 2).astype(np.float64), ""
        best, best_area = None, -1.0
        for c, i in zip(corners, ids.reshape(-1), strict=True):
            if int(i) != self.marker.marker_id:
                continue
            area = abs(cv2.contourArea(c.reshape(4, 2).astype(np.float32)))
            if area > best_area:
                best, best_area = c.reshape(4, 2).astype(np.float64), area
        if best is None:
            return None, (f"marker id {self.marker.marker_id} not among the detected ids "
                          f"{sorted(int(i) for i in ids.reshape(-1))}")
        return best, ""

    def detect(self, image, search_box=None, origin=None) -> MarkerDetection:
        """Detect the marker and estimate ``c_T_m``; never raises for a bad frame.

        ``search_box`` ``(u0, v0, u1, v1)`` px (inclusive), e.g. around the previous
        detection: the detector first runs on that crop (cost proportional to its area)
        and on the whole frame only if the marker is not found there. ArUco's thresholds
        and refinement are local (windows of at most 23 px), so a crop with a margin
        finds the same corners.

        ``origin`` ``(u0, v0)``: ``image`` is not the whole frame but a window of it whose
        top-left pixel is ``(u0, v0)`` (e.g. from :meth:`SyntheticCamera.render_relative`
        with a ``window``); the corners and the pose are those of the full frame. Then the
        marker is looked for in the window only (``search_box`` is ignored): a marker
        that is not found there gives ``detected = False``. Such a window is taken to be a
        tracking window around the marker (:func:`onorbit_cosim.vision.slave.tracking_window`:
        the marker's bounding box, of larger side S, plus S/2 + 16 px on each side): its
        larger side is at most 2 S + 32 px and the marker's perimeter at least 2 S (a
        convex quadrilateral's), so contours shorter than ``WINDOW_MIN_PERIMETER_RATE``
        (0.3) of the window's larger side (OpenCV's ``minMarkerPerimeterRate``, 0.03 for
        a whole frame) cannot be the marker unless S < 7 px, too small to read its cells:
        they are dropped before the polygon fit. That removes the noise blobs and code
        cells from the candidates (detectMarkers 40 % cheaper on noisy windows, 10 % on
        the noise-free scenario's), and no detection changes (the same corners, bit for
        bit, measured on 120 windows with and without noise and blur and on the
        visual-servoing scenarios).
        """
        grey, why = self._as_grey(image, origin)
        if grey is None:
            return _no(why)
        if origin is not None:
            best, why = self._find(grey, window=True)
            if best is None:
                return _no(why)
            if origin[0] or origin[1]:
                best = best + [origin[0], origin[1]]
            return self._pose(best)
        best = None
        if search_box is not None:
            h_img, w_img = grey.shape
            u0, v0 = max(int(search_box[0]), 0), max(int(search_box[1]), 0)
            u1, v1 = min(int(search_box[2]), w_img - 1), min(int(search_box[3]), h_img - 1)
            if u1 - u0 >= 16 and v1 - v0 >= 16:
                best, _ = self._find(np.ascontiguousarray(grey[v0:v1 + 1, u0:u1 + 1]))
                if best is not None:
                    best = best + [u0, v0]
        if best is None:
            best, why = self._find(grey)
            if best is None:
                return _no(why)
        return self._pose(best)

    def _pose(self, best: np.ndarray) -> MarkerDetection:
        """Pose (IPPE square) and reprojection error from the corners ``(4, 2)`` px."""
        ok, rvec, tvec = cv2.solvePnP(self._object, best, self._K, self._dist,
                                      flags=cv2.SOLVEPNP_IPPE_SQUARE)
        rv, tv = rvec.ravel().tolist(), tvec.ravel().tolist()
        if not ok or not all(map(math.isfinite, rv + tv)):
            return _no("solvePnP (IPPE_SQUARE) failed")
        R, _ = cv2.Rodrigues(rvec)
        rows = R.tolist()
        T = np.array([[*rows[0], tv[0]], [*rows[1], tv[1]], [*rows[2], tv[2]],
                      [0.0, 0.0, 0.0, 1.0]])
        rvec, tvec = rvec.reshape(3), tvec.reshape(3)
        return MarkerDetection(True, T, self._rms_reprojection(rows, tv, best.tolist()), best,
                               rvec, tvec)

    def _rms_reprojection(self, R: list, t: list, corners: list) -> float:
        """RMS distance (px) between ``corners`` and the projections of the marker's corners
        through ``R`` (the rows of ``cv2.Rodrigues(rvec)``), ``t``: the operations of
        ``cv2.projectPoints`` without distortion (``x = X / Z`` as ``X (1 / Z)``, then
        ``fx x + cx``; its distortion terms are exact zeros and ones) and of
        ``sqrt(mean(sum(d ** 2, axis=1)))`` (numpy adds the four terms in order), in the same
        order on Python floats: bit for bit the same number
        (``tests/vision/test_vision_aruco.py::test_reported_reprojection_error_is_the_residual``)
        at a tenth of the cost of the numpy calls."""
        (r0, r1, r2), (r3, r4, r5), (r6, r7, r8) = R
        t0, t1, t2 = t
        fx, fy, cx, cy = self._fxy
        acc = 0.0
        for (X, Y, Z), (bu, bv) in zip(self._object_list, corners, strict=True):
            z = r6 * X + r7 * Y + r8 * Z + t2
            z = 1.0 / z if z else 1.0
            du = (r0 * X + r1 * Y + r2 * Z + t0) * z * fx + cx - bu
            dv = (r3 * X + r4 * Y + r5 * Z + t1) * z * fy + cy - bv
            acc += du * du + dv * dv
        return math.sqrt(acc / 4)

    def draw(self, image: np.ndarray, detection: MarkerDetection,
             axis_length: float | None = None) -> np.ndarray:
        """A BGR copy of ``image`` with the detected corners and marker axes drawn
        (``cv2.drawFrameAxes``: x red, y green, z blue)."""
        img = image
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        else:
            img = img.copy()
        if detection.detected:
            cv2.aruco.drawDetectedMarkers(
                img, [detection.corners.reshape(1, 4, 2).astype(np.float32)],
                np.array([[self.marker.marker_id]], dtype=np.int32))
            cv2.drawFrameAxes(img, self._K, self._dist, detection.rvec, detection.tvec,
                              axis_length or 0.75 * self.marker.length, 2)
        return img


def detection_in_robot(r_T_c, detection: MarkerDetection, m_T_p=None
                       ) -> tuple[np.ndarray, np.ndarray] | None:
    """``(r_T_m, r_T_p)`` for a detection, or None if nothing was detected."""
    if not detection.detected:
        return None
    r_T_c = pose_to_matrix(r_T_c)
    r_T_m = r_T_c @ detection.c_T_m
    return r_T_m, grasp_in_robot(r_T_c, detection.c_T_m, m_T_p)


__all__ = [
    "HANDRAIL_MODEL", "MarkerDetection", "MarkerDetector",
    "detection_in_robot", "grasp_in_robot", "marker_to_grasp",
]
