"""A synthetic pinhole camera that renders an ArUco marker (paper Sections 4.4 and 5.3).

The paper's head camera observes an ArUco marker fixed near an ISS handrail; the marker
pose in the robot frame, ``r_T_m``, is then estimated with ArUco (its reference [48]).
Here the camera image is synthesised from the camera and marker poses that the
multibody slave publishes, so the whole vision pipeline (detection, corner refinement,
PnP) runs on real pixels.

Frames
------
- Camera optical frame ``c`` (OpenCV convention): origin at the projection centre, z along
  the optical axis (forward), x to the right of the image, y down.
- Marker frame ``m`` (OpenCV ArUco convention, the one ``SOLVEPNP_IPPE_SQUARE`` uses):
  origin at the centre of the black square, z out of the printed face (towards a camera
  that can read it), x to the right of the printed pattern, y towards its top. The black
  square's corners are ``(-L/2, L/2, 0)`` (top left), ``(L/2, L/2, 0)``, ``(L/2, -L/2, 0)``,
  ``(-L/2, -L/2, 0)`` with ``L`` the side length (m).
- Poses are 4x4 ``a_T_b`` or 7-vectors ``[x, y, z, qx, qy, qz, qw]`` (transforms.py).

Image formation (what is modelled)
----------------------------------
- Ideal pinhole projection ``u = fx x/z + cx``, ``v = fy y/z + cy`` (pixel centres at
  integer coordinates, OpenCV's convention), no lens distortion.
- The marker is a flat, opaque, uniformly lit square plate: the ArUco pattern
  (``cv2.aruco.generateImageMarker``, one-bit black border) surrounded by a white quiet
  zone of width ``quiet_zone * L``. Only its printed face is visible; seen from behind
  (or edge on), the frame is blank.
- Geometry is exact: the plate is mapped into the image by the plane-induced homography
  ``H = K [r1 r2 t]`` (``cv2.warpPerspective``; the same matrix as the homography from the
  texture corners to the projected 3-D plate corners, but written in closed form so that
  it stays valid when some corners are behind the camera). Pixels integrate the light over their
  area: the region of interest is rendered ``supersampling`` times finer and box-averaged
  (``cv2.INTER_AREA``), with a bilinearly sampled texture whose texel matches the fine
  sample, so edges are anti-aliased and their sub-pixel position is preserved (a marker
  filling much of the view is sampled less finely, at most 2.5e5 fine samples).
- Parts of the plate closer than ``z_near`` to the camera plane are clipped; a marker
  behind the camera or outside the field of view gives a blank frame (never an error).
- Radiometry: reflectance ``black_level`` / ``white_level`` on the marker and a uniform
  ``background``; optical blur as an isotropic Gaussian point-spread function
  (``blur_sigma`` px); a linear response ``255 (gain * radiance) + offset`` grey levels;
  additive white Gaussian pixel noise ``noise_std`` (grey levels; independent between the
  pixels of a frame, read from a pre-drawn pool, see ``_noise_draw``); 8-bit
  quantisation and clipping. Noise comes from a seeded ``numpy.random.Generator``: the
  same seed and the same sequence of poses give the same images.
- Any window of the frame can be rendered alone (``render_relative(..., window=...)``):
  its pixels are exactly the full frame's there, because the marker's box is always
  warped whole, its blur margin blurred whole, and pixel ``(u, v)`` takes the same noise
  sample whatever part of the frame is computed.
- Frame rate and exposure latency are attributes only; the camera slave (slave.py) uses
  them to decide when a frame is taken and when its result is published.

What is not modelled
--------------------
Lens distortion, vignetting, motion blur during the exposure, rolling shutter, shading
with the angle of incidence, specular highlights, sun glare or eclipse, auto-exposure,
the rest of the scene (ISS, robot, occlusions), and the depth channel of the paper's
range camera.

Tests against independent truths:

- OpenCV's projection of the polygon:
  ``tests/vision/test_vision_camera.py::test_plate_area_and_centroid_match_projected_polygon``
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np

from .transforms import invert_transform, pose_to_matrix

_NOISE_POOL_FRAMES = 8
_FINE_SAMPLE_BUDGET = 250_000  # fine samples per render (see _plate)
ARUCO_DICTIONARIES = tuple(n for n in dir(cv2.aruco) if n.startswith("DICT_"))


@dataclass(frozen=True)
class PinholeIntrinsics:
    """Pinhole intrinsics (px) and image size. ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""

    width: int = 640
    height: int = 480
    fx: float = 554.2562584220408  # 640 px over a 60 deg horizontal field of view
    fy: float = 554.2562584220408
    cx: float = 319.5
    cy: float = 239.5

    def __post_init__(self):
        if int(self.width) != self.width or int(self.height) != self.height or \
                self.width < 8 or self.height < 8:
            raise ValueError(f"image size must be integers >= 8 px, got {self.width}x{self.height}")
        for name in ("fx", "fy", "cx", "cy"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise ValueError(f"intrinsic {name} must be finite, got {v}")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"focal lengths must be > 0 px, got fx={self.fx}, fy={self.fy}")

    @classmethod
    def from_hfov(cls, width: int = 640, height: int = 480, hfov_deg: float = 60.0,
                  cx: float | None = None, cy: float | None = None) -> PinholeIntrinsics:
        """Square pixels, ``fx = fy = (width / 2) / tan(hfov / 2)``, centred principal point."""
        if not 0.0 < hfov_deg < 180.0:
            raise ValueError(f"hfov_deg must be in (0, 180) deg, got {hfov_deg}")
        f = 0.5 * width / np.tan(0.5 * np.radians(hfov_deg))
        return cls(int(width), int(height), f, f,
                   (width - 1) / 2.0 if cx is None else float(cx),
                   (height - 1) / 2.0 if cy is None else float(cy))

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)``, numpy's image shape."""
        return (int(self.height), int(self.width))

    def project(self, points_c) -> np.ndarray:
        """Pixel coordinates ``(N, 2)`` of points ``(N, 3)`` in the camera frame (z > 0)."""
        p = np.atleast_2d(np.asarray(points_c, dtype=float))
        return np.column_stack([self.fx * p[:, 0] / p[:, 2] + self.cx,
                                self.fy * p[:, 1] / p[:, 2] + self.cy])


def aruco_dictionary(name: str):
    """``cv2.aruco`` predefined dictionary by name (e.g. ``'DICT_4X4_250'``)."""
    if name not in ARUCO_DICTIONARIES:
        raise ValueError(f"unknown ArUco dictionary {name!r}; expected one of "
                         f"{list(ARUCO_DICTIONARIES)}")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


@dataclass(frozen=True)
class MarkerSpec:
    """An ArUco marker: dictionary, id, side length ``length`` (m, the black square's outer
    edge, ArUco's ``markerLength``) and white quiet-zone width as a fraction of ``length``.

    Defaults from models.md: id 238, side 0.10 m; ``DICT_4X4_250`` is a 4x4-bit dictionary
    that contains id 238.
    """

    dictionary: str = "DICT_4X4_250"
    marker_id: int = 238
    length: float = 0.10
    quiet_zone: float = 0.25

    def __post_init__(self):
        d = aruco_dictionary(self.dictionary)
        n = d.bytesList.shape[0]
        if int(self.marker_id) != self.marker_id or not 0 <= self.marker_id < n:
            raise ValueError(f"marker_id {self.marker_id} is not in {self.dictionary} "
                             f"(ids 0..{n - 1})")
        if not (np.isfinite(self.length) and self.length > 0):
            raise ValueError(f"marker length must be > 0 m, got {self.length}")
        if not (np.isfinite(self.quiet_zone) and 0.0 <= self.quiet_zone <= 2.0):
            raise ValueError(f"quiet_zone must be in [0, 2] marker lengths, got {self.quiet_zone}")

    @property
    def bits(self) -> int:
        """Bits per side of the code (4 for DICT_4X4_*)."""
        return int(aruco_dictionary(self.dictionary).markerSize)

    def object_corners(self) -> np.ndarray:
        """Corners ``(4, 3)`` of the black square in the marker frame, in ArUco order
        (top left, top right, bottom right, bottom left), the order of SOLVEPNP_IPPE_SQUARE."""
        h = 0.5 * self.length
        return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


@dataclass(frozen=True)
class RenderInfo:
    """What a render saw: ``visible`` (some of the printed face is in the image), the
    pose, the returned image's ``origin``, the frame's ``noise`` draw (see
    :meth:`SyntheticCamera.render_relative`) and ``corners_px``, the ideal projections of
    the black square's corners ``(4, 2)`` px in the full frame (None if any corner is
    behind the camera; computed when first read: the camera slave never reads them)."""

    visible: bool
    c_T_m: np.ndarray
    #: pixel ``(u, v)`` of the returned image's top-left pixel in the full frame
    origin: tuple[int, int] = (0, 0)
    #: the frame's noise draw (pass it back to re-render the same frame), None if noise-free
    noise: tuple[int, float] | None = None
    camera: SyntheticCamera | None = field(default=None, repr=False, compare=False)

    @cached_property
    def corners_px(self) -> np.ndarray | None:
        return None if self.camera is None else self.camera.corners_px(self.c_T_m)


class SyntheticCamera:
    """Renders grey-level images (``uint8``, ``(height, width)``) of one ArUco marker.

    See the module docstring for what is and is not modelled. Parameters: ``intrinsics``
    (:class:`PinholeIntrinsics`, default 640x480 px with a 60 deg horizontal field of
    view), ``marker`` (:class:`MarkerSpec`), ``frame_rate`` (Hz), ``latency`` (s, from
    exposure to result), ``noise_std`` (grey levels, 0..255 scale), ``blur_sigma`` (px),
    ``gain`` (-), ``offset`` (grey levels), ``background``, ``white_level``,
    ``black_level`` (reflectances in [0, 1]), ``supersampling`` (fine samples per pixel
    side, >= 1), ``z_near`` (m), ``seed`` (noise generator seed, None: nondeterministic).
    """

    def __init__(self, intrinsics: PinholeIntrinsics | None = None,
                 marker: MarkerSpec | None = None, *, frame_rate: float = 30.0,
                 latency: float = 0.0, noise_std: float = 0.0, blur_sigma: float = 0.0,
                 gain: float = 1.0, offset: float = 0.0, background: float = 0.35,
                 white_level: float = 0.9, black_level: float = 0.05,
                 supersampling: int = 2, z_near: float = 0.01, seed: int | None = 0):
        self.intrinsics = intrinsics or PinholeIntrinsics()
        self.marker = marker or MarkerSpec()
        checks = {
            "frame_rate": (frame_rate, frame_rate > 0), "latency": (latency, latency >= 0),
            "noise_std": (noise_std, noise_std >= 0), "blur_sigma": (blur_sigma, blur_sigma >= 0),
            "gain": (gain, gain >= 0), "z_near": (z_near, z_near > 0),
            "background": (background, 0 <= background <= 1),
            "white_level": (white_level, 0 <= white_level <= 1),
            "black_level": (black_level, 0 <= black_level <= 1),
            "supersampling": (supersampling, int(supersampling) == supersampling
                              and 1 <= supersampling <= 16),
        }
        for name, (value, ok) in checks.items():
            if not (np.isfinite(value) and ok):
                raise ValueError(f"camera parameter {name!r} has an invalid value {value!r}")
        if not np.isfinite(offset):
            raise ValueError(f"camera parameter 'offset' must be finite, got {offset!r}")
        self.frame_rate = float(frame_rate)
        self.latency = float(latency)
        self.noise_std = float(noise_std)
        self.blur_sigma = float(blur_sigma)
        self.gain = float(gain)
        self.offset = float(offset)
        self.background = float(background)
        self.white_level = float(white_level)
        self.black_level = float(black_level)
        self.supersampling = int(supersampling)
        self.z_near = float(z_near)
        self.rng = np.random.default_rng(seed)
        self._dictionary = aruco_dictionary(self.marker.dictionary)
        self._cells = self.marker.bits + 2  # code bits plus the one-bit black border
        self._textures: dict[int, tuple[np.ndarray, float]] = {}
        self._noise_pool: np.ndarray | None = None
        self._noise_n = 0
        # constant arrays of every render: K, the marker's corners, the plate's corners
        self._K = self.intrinsics.K
        self._fxy = (float(self.intrinsics.fx), float(self.intrinsics.fy),
                     float(self.intrinsics.cx), float(self.intrinsics.cy))
        self._blur_margin = int(np.ceil(4.0 * self.blur_sigma)) + 1 if self.blur_sigma > 0 else 0
        self._texel_maps: dict[int, np.ndarray] = {}  # texels per cell -> A (see _plate)
        self._object_corners = self.marker.object_corners()
        _, half = self._texture(1)
        self._plate_corners = np.array([[-half, half, 0.0], [half, half, 0.0],
                                        [half, -half, 0.0], [-half, -half, 0.0]])
        if self.noise_std > 0:  # drawn now, so that the generator's state alone fixes a frame
            self._noise_draw()

    # ------------------------------------------------------------------ textures
    def _texture(self, texels_per_cell: int) -> tuple[np.ndarray, float]:
        """Marker + quiet zone as a float32 reflectance image and its half width (m)."""
        if texels_per_cell not in self._textures:
            side = self._cells * texels_per_cell
            code = cv2.aruco.generateImageMarker(self._dictionary, int(self.marker.marker_id),
                                                 side, borderBits=1)
            qz = int(round(self.marker.quiet_zone * side))
            img = cv2.copyMakeBorder(code, qz, qz, qz, qz, cv2.BORDER_CONSTANT, value=255)
            refl = np.where(img > 127, self.white_level, self.black_level).astype(np.float32)
            # half width of the plate actually textured (the quiet zone is rounded to texels)
            half_width = 0.5 * self.marker.length * (side + 2 * qz) / side
            self._textures[texels_per_cell] = (refl, half_width)
        return self._textures[texels_per_cell]

    def _texel_map(self, texels_per_cell: int) -> tuple[np.ndarray, np.ndarray]:
        """The texture of :meth:`_texture` and ``A``, the map from its texel ``(i, j)``
        (centres at integers) to the marker plane ``(X, Y, 1)`` (m), cached."""
        tex, half = self._texture(texels_per_cell)
        A = self._texel_maps.get(texels_per_cell)
        if A is None:
            texel = 2.0 * half / tex.shape[0]
            A = self._texel_maps[texels_per_cell] = np.array(
                [[texel, 0.0, -half + 0.5 * texel],
                 [0.0, -texel, half - 0.5 * texel],
                 [0.0, 0.0, 1.0]])
        return tex, A

    # ------------------------------------------------------------------- render
    def render(self, camera_pose, marker_pose) -> np.ndarray:
        """Image of the marker; poses in any common frame (4x4 or 7-vectors, see module)."""
        return self.render_with_info(camera_pose, marker_pose)[0]

    def render_with_info(self, camera_pose, marker_pose) -> tuple[np.ndarray, RenderInfo]:
        g_T_c = pose_to_matrix(camera_pose)
        g_T_m = pose_to_matrix(marker_pose)
        return self.render_relative(invert_transform(g_T_c) @ g_T_m)

    def render_relative(self, c_T_m, window=None, noise=None) -> tuple[np.ndarray, RenderInfo]:
        """Image and :class:`RenderInfo` for the marker pose in the camera frame ``c_T_m``.

        ``window`` ``(u0, v0, u1, v1)`` px (inclusive, clipped to the image): only that part
        of the frame is computed and returned (``info.origin = (u0, v0)``); its pixels are
        exactly those of the full frame there (the marker's box and its blur margin are
        computed whole, the rest is the uniform background, and the noise of the window is
        the same slice of the frame's noise field). ``noise``: the ``info.noise`` of an
        earlier call, to render the same frame again (e.g. the whole frame after a window)
        without a new draw from the generator; None draws the frame's noise.
        """
        c_T_m = pose_to_matrix(c_T_m)
        plate, box = self._plate(c_T_m)
        h_img, w_img = self.intrinsics.shape
        if window is None:
            u0, v0, u1, v1 = 0, 0, w_img - 1, h_img - 1
        else:
            u0, v0 = max(int(window[0]), 0), max(int(window[1]), 0)
            u1, v1 = min(int(window[2]), w_img - 1), min(int(window[3]), h_img - 1)
            if u1 < u0 or v1 < v0:
                raise ValueError(f"window {tuple(window)} does not overlap the "
                                 f"{w_img}x{h_img} image")
        if noise is None and self.noise_std > 0:
            noise = self._noise_draw()
        # the computed rectangle: the window, plus the marker's box and its blur margin
        # (blurring them whole makes the window's pixels those of the full frame)
        r0, s0, r1, s1 = u0, v0, u1, v1
        blur_box = None
        if box is not None:
            m = self._blur_margin
            blur_box = (max(box[0] - m, 0), max(box[1] - m, 0),
                        min(box[2] + m, w_img - 1), min(box[3] + m, h_img - 1))
            r0, s0 = min(r0, blur_box[0]), min(s0, blur_box[1])
            r1, s1 = max(r1, blur_box[2]), max(s1, blur_box[3])
        radiance = np.full((s1 - s0 + 1, r1 - r0 + 1), self.background, dtype=np.float32)
        if box is not None:
            radiance[box[1] - s0:box[3] - s0 + 1, box[0] - r0:box[2] - r0 + 1] = plate
        img = self._sensor(radiance, blur_box, (r0, s0), noise)
        if (r0, s0, r1, s1) != (u0, v0, u1, v1):
            img = np.ascontiguousarray(img[v0 - s0:v1 - s0 + 1, u0 - r0:u1 - r0 + 1])
        return img, RenderInfo(box is not None, c_T_m, (u0, v0), noise, self)

    def corners_px(self, c_T_m: np.ndarray) -> np.ndarray | None:
        """Ideal projections ``(4, 2)`` px of the black square's corners for the pose
        ``c_T_m`` (4x4), None if any is closer than ``z_near`` (:class:`RenderInfo`)."""
        pc = (self._object_corners @ c_T_m[:3, :3].T + c_T_m[:3, 3]).tolist()
        z_near = self.z_near
        if pc[0][2] > z_near and pc[1][2] > z_near and pc[2][2] > z_near and pc[3][2] > z_near:
            return np.array(self._project(pc))
        return None

    def _project(self, points: list) -> list:
        """:meth:`PinholeIntrinsics.project` of points ``[[x, y, z], ...]`` (z > 0), the same
        operations on Python floats (a list of ``[u, v]``)."""
        fx, fy, cx, cy = self._fxy
        return [[fx * x / z + cx, fy * y / z + cy] for x, y, z in points]

    def _plate(self, c_T_m: np.ndarray
               ) -> tuple[np.ndarray | None, tuple[int, int, int, int] | None]:
        """Radiance (float32, reflectance units) of the marker's pixel box ``(u0, v0, u1, v1)``
        (inclusive, in the image) and the box; ``(None, None)`` when nothing of the printed
        face is in view. Outside the box the frame is the uniform background."""
        h_img, w_img = self.intrinsics.shape
        R, t = c_T_m[:3, :3], c_T_m[:3, 3]
        # printed face visible only if the camera centre is on the +z side of the marker
        if float(R[:, 2] @ t) >= 0.0:
            return None, None
        plate = self._plate_corners @ R.T + t
        z_near = self.z_near
        pl = plate.tolist()
        whole = pl[0][2] > z_near and pl[1][2] > z_near and pl[2][2] > z_near \
            and pl[3][2] > z_near
        if whole:  # the usual case, on Python floats (the same operations as below)
            poly_px = self._project(pl)
            us = [p[0] for p in poly_px]
            vs = [p[1] for p in poly_px]
            z_min = min(pl[0][2], pl[1][2], pl[2][2], pl[3][2])
        else:
            poly = _clip_near(plate, z_near)
            if len(poly) < 3:
                return None, None
            poly_px = self.intrinsics.project(poly)
            us, vs = poly_px[:, 0].tolist(), poly_px[:, 1].tolist()
            z_min = float(poly[:, 2].min())
        u0 = math.floor(max(min(us), -0.5) + 0.5)
        v0 = math.floor(max(min(vs), -0.5) + 0.5)
        u1 = math.ceil(min(max(us), w_img - 0.5) - 0.5)
        v1 = math.ceil(min(max(vs), h_img - 0.5) - 0.5)
        if u1 < u0 or v1 < v0:
            return None, None
        roi_w, roi_h = u1 - u0 + 1, v1 - v0 + 1
        # fine samples capped at _FINE_SAMPLE_BUDGET: a marker that fills the view has
        # cells of tens of pixels, whose edges need no supersampling to be placed right
        s = max(1, min(self.supersampling,
                       int(math.sqrt(_FINE_SAMPLE_BUDGET / (roi_w * roi_h)))))
        # texel size ~ one fine sample where the plate is closest (powers of two, cached)
        fx, fy = self._fxy[:2]
        cell_px = s * max(fx, fy) * (self.marker.length / self._cells) / max(z_min, z_near)
        # (numpy's log2, rounded half to even as np.round does; 2 ** k >= 1)
        tpc = min(2 ** round(float(np.log2(max(cell_px, 1.0)))), 64)
        tex, A = self._texel_map(tpc)
        # H = K [r1 r2 t] A (plane homography; A: texel centre -> marker plane, _texel_map)
        (r00, r01, _, t0), (r10, r11, _, t1), (r20, r21, _, t2), _ = c_T_m.tolist()
        H = self._K @ np.array([[r00, r01, t0], [r10, r11, t1], [r20, r21, t2]]) @ A
        # final pixel u -> fine sample U = s (u - u0 + 1/2) - 1/2 (pixel centres at integers)
        S = np.array([[s, 0.0, s * (0.5 - u0) - 0.5],
                      [0.0, s, s * (0.5 - v0) - 0.5],
                      [0.0, 0.0, 1.0]])
        fine = cv2.warpPerspective(tex, S @ H, (roi_w * s, roi_h * s), flags=cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_CONSTANT, borderValue=self.background)
        if not whole:
            # the plate crosses the near plane: keep only the image of its front part
            mask = np.zeros(fine.shape, np.uint8)
            fine_px = (poly_px - [u0, v0] + 0.5) * s - 0.5
            cv2.fillPoly(mask, [np.round(fine_px * 16).astype(np.int32)], 1,
                         lineType=cv2.LINE_8, shift=4)
            fine = np.where(mask > 0, fine, np.float32(self.background))
        roi = fine if s == 1 else cv2.resize(fine, (roi_w, roi_h), interpolation=cv2.INTER_AREA)
        return roi, (u0, v0, u1, v1)

    def _sensor(self, radiance: np.ndarray, blur_box=None, origin=(0, 0),
                noise: tuple[int, float] | None = None) -> np.ndarray:
        """Grey levels (uint8) of the radiance of the rectangle of the frame at pixel
        ``origin``: blur inside ``blur_box`` (full-frame pixels, inclusive: the marker's box
        plus 4 sigma, within the rectangle; the background is uniform, so blurring only there
        is exact), gain, offset, the frame's ``noise`` draw (start in the pool, sign), 8 bits."""
        img = radiance
        r0, s0 = origin
        if self.blur_sigma > 0 and blur_box is not None:
            u0, v0, u1, v1 = (blur_box[0] - r0, blur_box[1] - s0,
                              blur_box[2] - r0, blur_box[3] - s0)
            win = img[v0:v1 + 1, u0:u1 + 1]
            img[v0:v1 + 1, u0:u1 + 1] = cv2.GaussianBlur(win, (0, 0), self.blur_sigma,
                                                         borderType=cv2.BORDER_REPLICATE)
        # one saturating, rounding OpenCV call: 255 gain L + offset + noise_std n -> uint8
        if self.noise_std > 0:
            if noise is None:
                noise = self._noise_draw()
            start, sign = noise
            h, w = img.shape
            field = self._noise_pool[start:start + self._noise_n].reshape(
                self.intrinsics.shape)[s0:s0 + h, r0:r0 + w]
            other, beta = field, sign * self.noise_std
        else:
            other, beta = img, 0.0
        return cv2.addWeighted(img, 255.0 * self.gain, other, beta, self.offset,
                               dtype=cv2.CV_8U)

    def _noise_draw(self) -> tuple[int, float]:
        """One frame's noise: the start of its window in the pool of pre-drawn standard
        normals and its sign (two draws from the seeded generator per frame).

        Drawing 3e5 normals per frame costs about 4 ms, more than the rest of the render;
        so ``_NOISE_POOL_FRAMES`` frames' worth are drawn once from the seeded generator
        and every frame reads a contiguous window of ``width * height`` samples at a random
        offset with a random sign (pixel ``(u, v)`` takes sample ``v * width + u`` of it,
        whatever part of the frame is rendered). Within a frame the samples are
        independent N(0, 1); across frames they are shifted copies of one another
        (irrelevant to single-frame detection).
        """
        n = self.intrinsics.shape[0] * self.intrinsics.shape[1]
        if self._noise_pool is None or self._noise_pool.size < _NOISE_POOL_FRAMES * n:
            self._noise_pool = self.rng.standard_normal(_NOISE_POOL_FRAMES * n,
                                                        dtype=np.float32)
            self._noise_n = n
        start = int(self.rng.integers(0, self._noise_pool.size - n + 1))
        return start, (-1.0 if self.rng.random() < 0.5 else 1.0)

    def blank(self) -> np.ndarray:
        """A frame with no marker in it (background, blur, noise), e.g. for tests."""
        h_img, w_img = self.intrinsics.shape
        return self._sensor(np.full((h_img, w_img), self.background, dtype=np.float32))


def _clip_near(poly: np.ndarray, z_near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a convex polygon ``(N, 3)`` to the half space z >= z_near."""
    if (poly[:, 2] >= z_near).all():
        return poly
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        a_in, b_in = a[2] >= z_near, b[2] >= z_near
        if a_in:
            out.append(a)
        if a_in != b_in:
            lam = (z_near - a[2]) / (b[2] - a[2])
            out.append(a + lam * (b - a))
    return np.array(out) if out else np.zeros((0, 3))
