"""One interface for every detector the bench runs: a typed config in, one record type out.

A detector is named and configured by a :class:`DetectorConfig` (frozen, validated,
hashable, so a sweep can vary it and name its results by :attr:`DetectorConfig.config_id`);
:func:`make_detector` builds it; ``detector.detect(image_u8)`` returns a
:class:`FrameDetections`: the :class:`Detection` records and the per-frame counts.

Corners are reported in the order of the detector that made them, which is also the order
the array spec (``deckmark.markers.spec``) stores for that family: libapriltag's
(tag frame x right, y down: (-1, 1), (1, 1), (1, -1), (-1, -1), i.e. bottom-left,
bottom-right, top-right, top-left as the print is viewed) for AprilTag families, OpenCV's
(top-left, top-right, bottom-right, bottom-left) for ``aruco:DICT_*`` dictionaries.
AprilTag families found through OpenCV's AprilTag dictionaries are converted to
libapriltag's ids, family names and corner order (see ``aruco_detector``), so one spec
serves both detectors.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Iterator, Protocol

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.store import content_hash

DETECTORS = ("apriltag", "aruco", "charuco")
CORNER_REFINEMENTS = ("none", "edges")
CONFIG_SOURCE = "detector config"
# The thesis's detector (Nicholson 2022, section 3.6): only the four tagCustom48h12 codes
# printed on the 24-inch recursive array were loaded ("the other 42,207 markers were
# commented out ... only four code words were loaded in memory", 432 Kb), at a maximum
# Hamming distance of two ("set to two to improve occlusion resistance"). The full family at
# 2 bits would need a 4.67e9-byte decode table (families.theory.decode_table_bytes).
THESIS_FAMILY = "tagCustom48h12[0-3]"
THESIS_BITS_CORRECTED = 2
# One line per detector setting, with its unit: the help of every command line that sets them
# (deckmark detect, deckmark armcost), so the two say the same.
PARAMETER_HELP = {
    "family": "Family name, family JSON path or subset NAME[ids] (e.g. tagCustom48h12[0-3]); for aruco/charuco "
              "an OpenCV dictionary (DICT_4X4_50).",
    "bits_corrected": "Most bit errors corrected per tag (AprilTag, 0-3); the decode table grows steeply with it.",
    "quad_decimate": "Quads are searched on the image shrunk by this factor (>= 1; 1 = full resolution); bits "
                     "are decoded at full resolution.",
    "quad_sigma": "Gaussian blur before the quad search, standard deviation in pixels (0 = none; negative "
                  "sharpens instead).",
    "refine_edges": "Snap each quad side to the strongest gradient of the full-resolution image.",
    "decode_sharpening": "Sharpening of the sampled bit values before decoding (dimensionless gain; 0 = none).",
    "nthreads": "Detector worker threads (1-256).",
    "min_cluster_pixels": "Smallest edge cluster kept as a quad candidate, pixels of the decimated image.",
    "max_nmaxima": "Corner candidates tried per cluster when fitting its quad (a count, >= 1).",
    "critical_angle_deg": "Quads with a corner angle within this of 0 or 180 degrees are rejected, degrees (0-90).",
    "max_line_fit_mse": "Largest mean squared error of a quad side's line fit, pixels^2.",
    "min_white_black_diff": "Least difference between a quad's white and black sides, 8-bit grey levels (0-255).",
    "deglitch": "Deglitch the thresholded image (a dilate/erode pass) before the quad search; for very noisy images.",
    "corner_refinement": "edges: re-estimate each corner from sub-pixel border edges (host Python, after the "
                         "detector); none: the detector's own corners.",
}


def _fail(message: str, name: str) -> None:
    raise DeckmarkError(message, source=CONFIG_SOURCE, field=name)


def _check_number(value: Any, name: str, *, integer: bool = False, low: float | None = None,
                  high: float | None = None, low_open: bool = False) -> None:
    kind = "a whole number" if integer else "a number"
    ok_type = (isinstance(value, (int, np.integer)) if integer else isinstance(value, (int, float, np.integer, np.floating)))
    if isinstance(value, bool) or not ok_type or not math.isfinite(float(value)):
        _fail(f"expected {kind}, got {value!r}", name)
    if low is not None and (value <= low if low_open else value < low):
        _fail(f"expected {kind} {'above' if low_open else 'of at least'} {low}, got {value!r}", name)
    if high is not None and value > high:
        _fail(f"expected {kind} of at most {high}, got {value!r}", name)


@dataclass(frozen=True)
class DetectorConfig:
    """What detector to run and how: every parameter a sweep may vary.

    Parameters
    ----------
    detector : str
        ``"apriltag"`` (libapriltag 3.4.5 through ctypes), ``"aruco"`` (OpenCV
        ``ArucoDetector``) or ``"charuco"`` (OpenCV ``CharucoDetector``, needs the board).
    family : str
        For ``apriltag``: a family name, a family JSON path or a subset
        (``"tagCustom48h12[0-3]"``), as ``deckmark.families.family.load_family`` reads it.
        The default is the thesis's: the 4 printed codes of tagCustom48h12 (section 3.6).
        For ``aruco``/``charuco``: an OpenCV dictionary (``"DICT_4X4_50"``, with or without an
        ``aruco:`` prefix, ``"DICT_APRILTAG_36h11"``), or a deckmark family with a classic
        layout, exported as an OpenCV dictionary.
    bits_corrected : int
        AprilTag: most bit errors corrected (libapriltag's decode table; the library's limit
        is 3; by default the thesis's 2). ArUco: ignored (see
        ``aruco_params['errorCorrectionRate']``).
    quad_decimate, quad_sigma, refine_edges, decode_sharpening, nthreads
        libapriltag's detector fields (quad_sigma in pixels).
    min_cluster_pixels, max_nmaxima, critical_angle_rad, max_line_fit_mse,
    min_white_black_diff, deglitch
        libapriltag's quad threshold parameters (``apriltag_quad_thresh_params``);
        critical_angle_rad in radians (the library default is 10 degrees).
    corner_refinement : str
        ``"none"`` (the detector's own corners) or ``"edges"``: every detection's corners
        re-estimated from sub-pixel border edges (:func:`refine_corners_edges`), the
        homography and centre recomputed from them.
    aruco_params : dict
        ``cv2.aruco.DetectorParameters`` fields by name (``cornerRefinementMethod`` may be given
        as ``"CORNER_REFINE_SUBPIX"`` etc.). Stored as sorted pairs so the config stays hashable.
    max_decode_table_mb : float, optional
        AprilTag: refuse a family whose decode table is larger than this many MiB (2**20
        bytes); None: ``$DECKMARK_MAX_DECODE_TABLE_MB``, else 1024 MiB (see
        ``apriltag_detector.decode_table_limit_bytes``). A resource limit, not a detector
        setting: it takes no part in equality, hashing or :attr:`config_id`, and
        :meth:`to_dict` writes it only when it is set.
    """

    detector: str = "apriltag"
    family: str = THESIS_FAMILY
    bits_corrected: int = THESIS_BITS_CORRECTED
    quad_decimate: float = 2.0
    quad_sigma: float = 0.0
    refine_edges: bool = True
    decode_sharpening: float = 0.25
    nthreads: int = 1
    min_cluster_pixels: int = 5
    max_nmaxima: int = 10
    critical_angle_rad: float = math.radians(10.0)
    max_line_fit_mse: float = 10.0
    min_white_black_diff: int = 5
    deglitch: bool = False
    corner_refinement: str = "none"
    aruco_params: Any = field(default=())
    max_decode_table_mb: float | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if self.detector not in DETECTORS:
            _fail(f"unknown detector {self.detector!r}; expected one of {', '.join(DETECTORS)}", "detector")
        if not isinstance(self.family, str) or not self.family.strip():
            _fail(f"expected a family or dictionary name, got {self.family!r}", "family")
        if self.corner_refinement not in CORNER_REFINEMENTS:
            _fail(f"unknown corner refinement {self.corner_refinement!r}; expected one of "
                  f"{', '.join(CORNER_REFINEMENTS)}", "corner_refinement")
        _check_number(self.bits_corrected, "bits_corrected", integer=True, low=0)
        _check_number(self.quad_decimate, "quad_decimate", low=1.0)
        _check_number(self.quad_sigma, "quad_sigma")
        _check_number(self.decode_sharpening, "decode_sharpening", low=0.0)
        _check_number(self.nthreads, "nthreads", integer=True, low=1, high=256)
        _check_number(self.min_cluster_pixels, "min_cluster_pixels", integer=True, low=0)
        _check_number(self.max_nmaxima, "max_nmaxima", integer=True, low=1)
        _check_number(self.critical_angle_rad, "critical_angle_rad", low=0.0, high=math.pi / 2)
        _check_number(self.max_line_fit_mse, "max_line_fit_mse", low=0.0)
        _check_number(self.min_white_black_diff, "min_white_black_diff", integer=True, low=0, high=255)
        for name in ("refine_edges", "deglitch"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                _fail(f"expected true or false, got {getattr(self, name)!r}", name)
        if self.max_decode_table_mb is not None:
            _check_number(self.max_decode_table_mb, "max_decode_table_mb", low=0.0, low_open=True)
            object.__setattr__(self, "max_decode_table_mb", float(self.max_decode_table_mb))
        params = self.aruco_params
        if params is None:
            params = ()
        if isinstance(params, dict):
            params = tuple(sorted(params.items()))
        try:
            params = tuple((str(k), v) for k, v in params)
        except (TypeError, ValueError):
            _fail(f"expected a mapping of cv2.aruco.DetectorParameters fields, got {self.aruco_params!r}",
                  "aruco_params")
        for k, v in params:
            if not isinstance(v, (bool, int, float, str, np.integer, np.floating)):
                _fail(f"expected a number, bool or constant name for {k}, got {v!r}", f"aruco_params.{k}")
        object.__setattr__(self, "aruco_params", tuple(sorted(params)))
        object.__setattr__(self, "family", self.family.strip())
        for name in ("quad_decimate", "quad_sigma", "decode_sharpening", "critical_angle_rad", "max_line_fit_mse"):
            object.__setattr__(self, name, float(getattr(self, name)))
        for name in ("bits_corrected", "nthreads", "min_cluster_pixels", "max_nmaxima", "min_white_black_diff"):
            object.__setattr__(self, name, int(getattr(self, name)))
        for name in ("refine_edges", "deglitch"):
            object.__setattr__(self, name, bool(getattr(self, name)))

    @property
    def aruco_params_dict(self) -> dict[str, Any]:
        return dict(self.aruco_params)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["aruco_params"] = self.aruco_params_dict
        if d["max_decode_table_mb"] is None:
            # unset, it stays out: the dicts (and the hashes of them) of configs from before
            # the field existed are unchanged
            del d["max_decode_table_mb"]
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str | None = None) -> "DetectorConfig":
        """Build from a mapping of field names; unknown names are refused, naming the field."""
        if not isinstance(data, dict):
            raise DeckmarkError(f"expected a mapping of detector settings, got {type(data).__name__}",
                                source=source or CONFIG_SOURCE)
        known = [f.name for f in fields(cls)]
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise DeckmarkError(f"unknown setting(s) {unknown}; expected some of {known}",
                                source=source or CONFIG_SOURCE, field=unknown[0])
        try:
            return cls(**data)
        except DeckmarkError as exc:
            if source:
                raise DeckmarkError(exc.message, source=source, field=exc.field) from None
            raise

    @property
    def config_id(self) -> str:
        """Content hash of the settings (names results; equal configs give equal ids)."""
        d = self.to_dict()
        d.pop("max_decode_table_mb", None)  # a memory limit changes no result
        return content_hash("detector-config/1", d)

    def replace(self, **changes: Any) -> "DetectorConfig":
        d = self.to_dict()
        d.update(changes)
        return DetectorConfig(**d)


@dataclass(slots=True)
class Detection:
    """One tag found in one image.

    Attributes
    ----------
    family : str
        Family of the tag (the base name, without a subset suffix; ``aruco:DICT_*`` for
        OpenCV's own dictionaries).
    id : int
        The tag's id in its family (a subset's original ids are kept).
    hamming : int
        Bits corrected (AprilTag); for ArUco -1 (OpenCV does not report it).
    decision_margin : float
        libapriltag's decision margin; NaN for ArUco.
    corners_px : ndarray, shape (4, 2)
        Corners in pixels (pixel (0, 0) is the centre of the top-left pixel), in the
        detector's order (see the module docstring).
    center_px : ndarray, shape (2,)
        The tag centre in pixels (the homography's image of the tag centre).
    homography : ndarray, shape (3, 3)
        Tag coordinates (x right, y down, corners at +-1) to pixels.
    """

    family: str
    id: int
    hamming: int
    decision_margin: float
    corners_px: np.ndarray
    center_px: np.ndarray
    homography: np.ndarray

    @property
    def side_px(self) -> float:
        """Mean side of the detected quad, pixels."""
        c = self.corners_px
        return float(np.mean(np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)))

    @property
    def area_px2(self) -> float:
        """Area of the detected quad, square pixels."""
        x, y = self.corners_px[:, 0], self.corners_px[:, 1]
        return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))

    def to_dict(self) -> dict[str, Any]:
        return {"family": self.family, "id": int(self.id), "hamming": int(self.hamming),
                "decision_margin": float(self.decision_margin), "corners_px": self.corners_px.tolist(),
                "center_px": self.center_px.tolist(), "homography": self.homography.tolist()}


@dataclass(slots=True)
class FrameDetections:
    """What a detector found in one frame, and what it did to find it.

    Attributes
    ----------
    detections : list of Detection
    nquads : int
        Candidate quads examined (libapriltag's ``nquads``; for ArUco, accepted plus rejected
        candidates).
    nedges, nsegments : int
        libapriltag's other per-frame counters (-1 where the detector has none; libapriltag
        3.4.5 keeps the fields but no longer updates them, so they read 0).
    host_time_s : float
        Wall time of the detect call on this machine, seconds.
    width_px, height_px : int
        Image size.
    extra : dict
        Detector-specific output (ChArUco: ``charuco_ids``, ``charuco_corners_px``).
    """

    detections: list[Detection]
    nquads: int
    nedges: int
    nsegments: int
    host_time_s: float
    width_px: int
    height_px: int
    extra: dict = field(default_factory=dict)

    def __iter__(self) -> Iterator[Detection]:
        return iter(self.detections)

    def __len__(self) -> int:
        return len(self.detections)

    def __getitem__(self, index: int) -> Detection:
        return self.detections[index]

    def find(self, family: str, tag_id: int) -> Detection | None:
        """The detection of ``(family, tag_id)`` (the one with the largest area if several)."""
        hits = [d for d in self.detections if d.family == family and d.id == tag_id]
        return max(hits, key=lambda d: d.area_px2) if hits else None

    def to_dict(self) -> dict[str, Any]:
        return {"detections": [d.to_dict() for d in self.detections], "nquads": self.nquads,
                "nedges": self.nedges, "nsegments": self.nsegments, "host_time_s": self.host_time_s,
                "width_px": self.width_px, "height_px": self.height_px}


class Detector(Protocol):
    config: DetectorConfig

    def detect(self, image: np.ndarray) -> FrameDetections: ...

    def close(self) -> None: ...


def as_image_u8(image: Any, *, source: str = "image", min_side_px: int = 8) -> np.ndarray:
    """The image as a C-contiguous 2-D uint8 array, or a DeckmarkError saying what is wrong.

    Refuses colour, other dtypes, empty and tiny images (libapriltag decimates first; a side
    under ``min_side_px`` pixels leaves nothing to find and risks an empty buffer in C).
    """
    if not isinstance(image, np.ndarray):
        raise DeckmarkError(f"expected a numpy array (8-bit grayscale image), got {type(image).__name__}",
                            source=source, field="image")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim != 2:
        raise DeckmarkError(f"expected a single-channel (grayscale) image of shape (height, width), got shape "
                            f"{image.shape}", source=source, field="image")
    if image.dtype != np.uint8:
        raise DeckmarkError(f"expected an 8-bit image (uint8), got {image.dtype}; convert it first (e.g. "
                            f"scale and round to 0..255)", source=source, field="image")
    if image.size == 0 or min(image.shape) < min_side_px:
        raise DeckmarkError(f"image of {image.shape[1]}x{image.shape[0]} pixels; expected at least "
                            f"{min_side_px} pixels on each side", source=source, field="image")
    return np.ascontiguousarray(image)


def make_detector(config: DetectorConfig | dict, *, board: Any = None, camera: Any = None) -> Detector:
    """Build the detector a config names. Use it as a context manager, or call ``close()``.

    Parameters
    ----------
    config : DetectorConfig or dict
    board : ArraySpec or dict, optional
        The ChArUco board (an array spec of kind ``charuco`` or its ``board`` mapping); needed
        only for ``detector="charuco"``.
    camera : CameraModel, optional
        The camera that took the images; used only by ``corner_refinement="edges"`` to fit
        the tag's sides as straight lines after undistortion.
    """
    if isinstance(config, dict):
        config = DetectorConfig.from_dict(config)
    if not isinstance(config, DetectorConfig):
        raise DeckmarkError(f"expected a DetectorConfig, got {type(config).__name__}", source=CONFIG_SOURCE)
    if config.detector == "apriltag":
        from .apriltag_detector import AprilTagDetector

        return AprilTagDetector.from_config(config, camera=camera)
    from .aruco_detector import ArucoDetector, CharucoDetector

    if config.detector == "aruco":
        return ArucoDetector.from_config(config, camera=camera)
    return CharucoDetector.from_config(config, board=board, camera=camera)


# -- corner refinement (shared by every detector) ------------------------------------------------

# Tag coordinates (x right, y down, corners at +-1) of each detector's corner order.
TAG_COORDS_APRILTAG = np.array([[-1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]])
TAG_COORDS_ARUCO = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


def homography_from_corners(corners_px: np.ndarray, tag_coords: np.ndarray = TAG_COORDS_APRILTAG) -> np.ndarray:
    """H (H[2, 2] = 1) taking the four tag coordinates to the four corners (exact, 4 points)."""
    A = np.zeros((8, 8))
    b = np.zeros(8)
    for i, ((x, y), (u, v)) in enumerate(zip(np.asarray(tag_coords, float), np.asarray(corners_px, float))):
        A[2 * i] = [x, y, 1, 0, 0, 0, -x * u, -y * u]
        A[2 * i + 1] = [0, 0, 0, x, y, 1, -x * v, -y * v]
        b[2 * i], b[2 * i + 1] = u, v
    return np.append(np.linalg.solve(A, b), 1.0).reshape(3, 3)


def refine_detection(image: np.ndarray, det: Detection, width_at_border: int,
                     tag_coords: np.ndarray = TAG_COORDS_APRILTAG, camera: Any = None) -> Detection:
    """``det`` with corners from :func:`refine_corners_edges` (unchanged if the refinement fails)."""
    new = refine_corners_edges(image, det.corners_px, det.side_px / max(1, width_at_border), camera=camera)
    if new is None:
        return det
    H = homography_from_corners(new, tag_coords)
    centre = H @ np.array([0.0, 0.0, 1.0])
    return Detection(det.family, det.id, det.hamming, det.decision_margin, new, centre[:2] / centre[2], H)


def refine_corners_edges(image: np.ndarray, corners_px: np.ndarray, cell_px: float, *, camera: Any = None,
                         iterations: int = 2, samples_per_edge: int = 24) -> np.ndarray | None:
    """Corners re-estimated from the four border edges located to sub-pixel precision.

    Along each side of the quad, the image is sampled across the edge (bilinear, every 0.1
    px over +-0.45 of a cell, so the profile stays inside the border ring and its neighbour);
    the edge sits where the step of the same area as the normalized profile would be (an
    area-preserving blur such as a pixel's box filter leaves that unbiased, unlike the
    gradient-weighted search of libapriltag's ``refine_edges`` or a level crossing); a line
    is fitted through those points (total least squares) and neighbouring lines intersected.

    Parameters
    ----------
    image : ndarray (H, W) uint8
    corners_px : ndarray (4, 2)
        Corners in order around the quad (either winding), OpenCV pixel convention.
    cell_px : float
        Approximate side of one cell of the tag in the image, pixels (limits the profile).
    camera : CameraModel, optional
        With lens distortion the sides of a tag are curves in the image: given the camera,
        the edge points are undistorted before the lines are fitted and the corners distorted
        back (without it, barrel distortion biases the corners outwards).

    Returns
    -------
    ndarray (4, 2) or None
        None if an edge could not be located (the caller keeps its corners).
    """
    img = np.asarray(image, dtype=np.float32)
    c = np.asarray(corners_px, dtype=float).reshape(4, 2).copy()
    half = max(0.6, min(4.0, 0.45 * float(cell_px)))
    steps = np.arange(-half, half + 1e-9, 0.1)
    h, w = img.shape
    for _ in range(iterations):
        lines = []
        for i in range(4):
            a, b = c[i], c[(i + 1) % 4]
            ab = b - a
            length = float(np.hypot(*ab))
            if length < 4.0:
                return None
            t = ab / length
            n = np.array([-t[1], t[0]])
            alphas = np.linspace(0.15, 0.85, samples_per_edge)
            base = a[None, :] + alphas[:, None] * ab[None, :]
            pts = base[:, None, :] + steps[None, :, None] * n[None, None, :]
            if pts[..., 0].min() < 0 or pts[..., 1].min() < 0 or pts[..., 0].max() > w - 1 or pts[..., 1].max() > h - 1:
                return None
            mx = pts[..., 0].astype(np.float32)
            my = pts[..., 1].astype(np.float32)
            prof = _remap(img, mx, my)
            k = max(2, len(steps) // 8)
            lo_end, hi_end = prof[:, :k].mean(axis=1), prof[:, -k:].mean(axis=1)
            contrast = np.abs(hi_end - lo_end)
            # Edge offset from the area under the normalized profile: a box-filtered (or any
            # area-preserving) blur of a step keeps that area, so the estimate is unbiased
            # where a level crossing of interpolated samples is not.
            s = np.sign(hi_end - lo_end)
            wgt = (prof - lo_end[:, None]) / np.where(contrast > 0, hi_end - lo_end, 1.0)[:, None]
            area = np.sum(0.5 * (wgt[:, 1:] + wgt[:, :-1]) * np.diff(steps)[None, :], axis=1)
            off = steps[-1] - area
            good = (contrast >= 10.0) & (np.abs(off) < half) & (s != 0)
            edge_pts = [base[j] + off[j] * n for j in np.nonzero(good)[0]]
            if len(edge_pts) < 4:
                return None
            e = np.asarray(edge_pts)
            if camera is not None:
                e = camera.undistort_to_pixels(e)
            centre = e.mean(axis=0)
            _, _, vt = np.linalg.svd(e - centre)
            lines.append((centre, vt[0]))
        new = np.empty_like(c)
        for i in range(4):
            (p1, d1), (p2, d2) = lines[(i - 1) % 4], lines[i]
            M = np.column_stack([d1, -d2])
            if abs(np.linalg.det(M)) < 1e-6:
                return None
            s_ = np.linalg.solve(M, p2 - p1)
            new[i] = p1 + s_[0] * d1
        if camera is not None:
            xd, yd = camera.distort_normalized((new[:, 0] - camera.cx) / camera.fx, (new[:, 1] - camera.cy) / camera.fy)
            new = np.column_stack([camera.fx * xd + camera.cx, camera.fy * yd + camera.cy])
        if np.max(np.linalg.norm(new - c, axis=1)) > max(2.0, cell_px):
            return None
        c = new
    return c


def _remap(img: np.ndarray, mx: np.ndarray, my: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.remap(img, mx, my, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
