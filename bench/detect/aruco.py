"""OpenCV's ArUco and ChArUco detectors behind the same interface as the AprilTag one.

Dictionaries
    OpenCV's predefined ones (``DICT_4X4_50`` ..., with or without the ``aruco:`` prefix),
    its AprilTag ones (``DICT_APRILTAG_36h11`` ...), and any deckmark family with a classic
    layout (a square data grid inside one black and one white ring: tag16h5, tag25h9,
    tag36h11, generated ``classic_N`` families), exported as a ``cv2.aruco.Dictionary``.

Names and corner order of what comes out
    ``aruco:DICT_*`` dictionaries keep OpenCV's names, ids and corner order (top-left,
    top-right, bottom-right, bottom-left), which is the order the array spec stores for them.
    AprilTag families (OpenCV's AprilTag dictionaries, or exported ones) are reported as the
    deckmark family (``tag36h11``), in libapriltag's corner order, so one array spec serves
    both detectors. OpenCV draws its AprilTag dictionaries turned 180 degrees from
    libapriltag's own images (the same code read from the opposite corner), so its corners of
    a libapriltag-oriented print map as [1, 0, 3, 2]; an exported dictionary is built in
    libapriltag's orientation and maps as [3, 2, 1, 0] (both checked in
    tests/test_detect_aruco.py against libapriltag's ``apriltag_to_image``).

Pixel convention
    OpenCV's (offset 0) in every corner-refinement mode but ``CORNER_REFINE_APRILTAG``, which
    returns the quads of its AprilTag 2 search with libapriltag's pixel centres at +0.5: those
    corners are moved by :data:`APRILTAG_MODE_OFFSET` (-0.5) here, after which they are
    libapriltag 3.4.5's own unrefined quads (decimation 1, no edge refinement) to 1e-3 px on a
    rendered face-on frame (measured there +0.50 px in x and y before the fix; its uneven
    offsets from the truth, about +1.0 and 0.0 px per corner, are those quads' half a pixel
    inside the border plus this +0.5), as rapidtag's AprilTag mode is
    (tests/test_detect_aruco.py).
"""

from __future__ import annotations

import time
from typing import Any

import cv2
import numpy as np

from deckmark.errors import DeckmarkError

from .config import CONFIG_SOURCE, DetectorConfig
from .interface import (TAG_COORDS_APRILTAG, TAG_COORDS_ARUCO, ClosedByWith, Detection, FrameDetections, as_image_u8,
                        homography_from_corners)
from .refine import refine_detection

ARUCO_PREFIX = "aruco:"
# OpenCV AprilTag dictionaries -> deckmark family names
APRILTAG_DICTIONARIES = {
    "DICT_APRILTAG_16h5": "tag16h5",
    "DICT_APRILTAG_25h9": "tag25h9",
    "DICT_APRILTAG_36h10": "tag36h10",
    "DICT_APRILTAG_36h11": "tag36h11",
}
_OPENCV_APRILTAG_TO_LIBAPRILTAG = [1, 0, 3, 2]
_EXPORTED_TO_LIBAPRILTAG = [3, 2, 1, 0]
# CORNER_REFINE_APRILTAG hands back libapriltag's quads, pixel centres at +0.5
APRILTAG_MODE_OFFSET = -0.5
_ARUCO_METHODS = {"readDetectorParameters", "writeDetectorParameters"}


def predefined_dictionaries() -> list[str]:
    """Names of OpenCV's predefined dictionaries."""
    return sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))


def detector_parameter_names() -> list[str]:
    """Every settable field of ``cv2.aruco.DetectorParameters``."""
    p = cv2.aruco.DetectorParameters()
    return sorted(n for n in dir(p) if not n.startswith("_") and n not in _ARUCO_METHODS
                  and not callable(getattr(p, n)))


def detector_parameters(params: dict[str, Any]) -> "cv2.aruco.DetectorParameters":
    """A ``cv2.aruco.DetectorParameters`` with the named fields set (constant names accepted).

    Raises
    ------
    DeckmarkError
        An unknown field, or a value of the wrong kind, naming the field.
    """
    p = cv2.aruco.DetectorParameters()
    names = set(detector_parameter_names())
    for key, value in params.items():
        where = f"aruco_params.{key}"
        if key not in names:
            raise DeckmarkError(f"unknown cv2.aruco.DetectorParameters field {key!r}; expected one of "
                                f"{', '.join(sorted(names))}", source=CONFIG_SOURCE, field=where)
        current = getattr(p, key)
        if isinstance(value, str):
            if not hasattr(cv2.aruco, value):
                raise DeckmarkError(f"unknown OpenCV constant {value!r} (e.g. CORNER_REFINE_SUBPIX)",
                                    source=CONFIG_SOURCE, field=where)
            value = getattr(cv2.aruco, value)
        try:
            if isinstance(current, bool):
                if not isinstance(value, (bool, np.bool_, int)) or int(value) not in (0, 1):
                    raise TypeError
                value = bool(value)
            elif isinstance(current, int):
                if isinstance(value, float) and not value.is_integer():
                    raise TypeError
                value = int(value)
            else:
                value = float(value)
            setattr(p, key, value)
        except (TypeError, ValueError, cv2.error):
            raise DeckmarkError(f"expected a {type(current).__name__} for {key}, got {value!r}",
                                source=CONFIG_SOURCE, field=where) from None
    return p


def dictionary_from_family(family) -> "cv2.aruco.Dictionary":
    """A deckmark family with a classic layout as an OpenCV dictionary, in libapriltag's orientation.

    Marker ``k`` of the dictionary is the family's code ``k`` (``family.ids[k]`` is its id).
    """
    layout = family.layout
    n = layout.width_at_border - 2
    grid = layout.grid
    classic = (layout.total_width == n + 4 and not layout.reversed_border and layout.nbits == n * n
               and np.all(grid[2:-2, 2:-2] == "d"))
    if not classic:
        raise DeckmarkError(f"family {family.name} has layout {layout.name}; OpenCV's ArUco dictionaries hold only "
                            f"classic layouts (a square data grid inside one black and one white ring)",
                            source=family.name, field="layout")
    bx = np.asarray(layout.bit_x) - 1
    by = np.asarray(layout.bit_y) - 1
    shifts = np.arange(layout.nbits - 1, -1, -1, dtype=np.uint64)
    rows = []
    for code in np.asarray(family.codes, dtype=np.uint64):
        bits = np.zeros((n, n), dtype=np.uint8)
        bits[by, bx] = ((code >> shifts) & np.uint64(1)).astype(np.uint8)
        rows.append(cv2.aruco.Dictionary.getByteListFromBits(bits))
    bytes_list = np.concatenate(rows, axis=0)
    return cv2.aruco.Dictionary(bytes_list, n, max(0, (family.h - 1) // 2))


def _opencv_error(exc: Exception, img: np.ndarray) -> DeckmarkError:
    last = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
    return DeckmarkError(f"OpenCV failed on a {img.shape[1]}x{img.shape[0]} image ({last}); expected an image "
                         f"large enough for the detector's settings", source="image", field="image")


class _Dictionary:
    """Which dictionary, and how its detections are named and ordered."""

    def __init__(self, name: str):
        self.name = name
        bare = name[len(ARUCO_PREFIX):] if name.startswith(ARUCO_PREFIX) else name
        if bare.startswith("DICT_"):
            if not hasattr(cv2.aruco, bare):
                raise DeckmarkError(f"unknown OpenCV dictionary {bare!r}; expected one of "
                                    f"{', '.join(predefined_dictionaries())}, or a deckmark family with a classic "
                                    f"layout", source=CONFIG_SOURCE, field="family")
            self.dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, bare))
            self.ids = None
            # a predefined dictionary's marker: its data grid inside one black ring
            self.width_at_border = int(self.dictionary.markerSize) + 2
            if bare in APRILTAG_DICTIONARIES:
                self.family = APRILTAG_DICTIONARIES[bare]
                self.order = _OPENCV_APRILTAG_TO_LIBAPRILTAG
            else:
                self.family = ARUCO_PREFIX + bare
                self.order = None
        else:
            from deckmark.families.registry import load_family

            fam = load_family(bare)
            self.dictionary = dictionary_from_family(fam)
            self.family = fam.base_name
            self.order = _EXPORTED_TO_LIBAPRILTAG
            self.ids = np.asarray(fam.ids)
            self.width_at_border = fam.layout.width_at_border

    @property
    def tag_coords(self) -> np.ndarray:
        return TAG_COORDS_ARUCO if self.order is None else TAG_COORDS_APRILTAG

    def detection(self, corners: np.ndarray, marker_id: int) -> Detection:
        c = np.asarray(corners, dtype=float).reshape(4, 2)
        if self.order is not None:
            c = c[self.order]
        tag_id = int(self.ids[marker_id]) if self.ids is not None else int(marker_id)
        H = homography_from_corners(c, self.tag_coords)
        centre = H @ np.array([0.0, 0.0, 1.0])
        return Detection(self.family, tag_id, -1, float("nan"), c, centre[:2] / centre[2], H)


class ArucoDetector(ClosedByWith):
    """``cv2.aruco.ArucoDetector`` for one dictionary.

    Parameters
    ----------
    config : DetectorConfig
        ``detector="aruco"``; ``family`` names the dictionary; ``aruco_params`` sets
        ``DetectorParameters`` fields; ``corner_refinement="edges"`` post-refines corners.
    camera : CameraModel, optional
        For the ``"edges"`` refinement under lens distortion.
    """

    def __init__(self, config: DetectorConfig, *, camera=None):
        if config.detector not in ("aruco", "charuco"):
            raise DeckmarkError(f"detector {config.detector!r} is not 'aruco'", source=CONFIG_SOURCE, field="detector")
        self.config = config
        self.camera = camera
        self.dictionary = _Dictionary(config.family)
        self.parameters = detector_parameters(config.aruco_params_dict)
        self.pixel_offset = (APRILTAG_MODE_OFFSET if self.parameters.cornerRefinementMethod
                             == cv2.aruco.CORNER_REFINE_APRILTAG else 0.0)
        self._detector = cv2.aruco.ArucoDetector(self.dictionary.dictionary, self.parameters)
        self._closed = False

    @classmethod
    def from_config(cls, config: DetectorConfig, *, board=None, camera=None) -> "ArucoDetector":
        # board: the registry passes every detector the same arguments; only ChArUco reads it
        return cls(config, camera=camera)

    def _finish(self, img: np.ndarray, corners, ids) -> list[Detection]:
        out = []
        if ids is not None:
            for c, i in zip(corners, np.asarray(ids).ravel()):
                out.append(self.dictionary.detection(np.asarray(c, dtype=float) + self.pixel_offset, int(i)))
        if self.config.corner_refinement == "edges":
            out = [refine_detection(img, d, self.dictionary.width_at_border, self.dictionary.tag_coords,
                                    camera=self.camera) for d in out]
        return out

    def _run(self, image: np.ndarray, call):
        """``call(img)`` on the checked image, timed; OpenCV's errors become DeckmarkErrors."""
        if self._closed:
            raise DeckmarkError("the detector is closed", source="detector")
        img = as_image_u8(image)
        t0 = time.perf_counter()
        try:
            result = call(img)
        except cv2.error as exc:
            raise _opencv_error(exc, img) from None
        return img, result, t0

    def detect(self, image: np.ndarray) -> FrameDetections:
        """Detect markers in an 8-bit grayscale image (H, W)."""
        img, (corners, ids, rejected), t0 = self._run(image, self._detector.detectMarkers)
        detections = self._finish(img, corners, ids)
        elapsed = time.perf_counter() - t0
        nq = len(detections) + (0 if rejected is None else len(rejected))
        return FrameDetections(detections, nq, -1, -1, elapsed, img.shape[1], img.shape[0])

    def close(self) -> None:
        self._closed = True


class CharucoDetector(ArucoDetector):
    """``cv2.aruco.CharucoDetector`` for a ChArUco board from an array spec.

    The markers come out as :class:`Detection` records (OpenCV's order, like ArUco); the
    interpolated chessboard corners are in ``FrameDetections.extra``
    (``charuco_ids``, ``charuco_corners_px``).
    """

    def __init__(self, config: DetectorConfig, *, board=None, camera=None):
        super().__init__(config, camera=camera)
        if board is None:
            raise DeckmarkError("a ChArUco detector needs the board: pass the array spec of kind 'charuco'",
                                source=CONFIG_SOURCE, field="board")
        from deckmark.markers.boards import opencv_board

        spec_board = getattr(board, "board", None)
        if spec_board is None or spec_board.get("type") != "charuco":
            raise DeckmarkError("expected an array spec of kind 'charuco'", source=getattr(board, "name", "board"),
                                field="board")
        if ARUCO_PREFIX + spec_board["dictionary"] != self.dictionary.family:
            raise DeckmarkError(f"the board uses {spec_board['dictionary']} but the config names "
                                f"{config.family}", source=CONFIG_SOURCE, field="family")
        self.board = opencv_board(board)
        self._charuco = cv2.aruco.CharucoDetector(self.board, cv2.aruco.CharucoParameters(), self.parameters)

    @classmethod
    def from_config(cls, config: DetectorConfig, *, board=None, camera=None) -> "CharucoDetector":
        return cls(config, board=board, camera=camera)

    def detect(self, image: np.ndarray) -> FrameDetections:
        img, (ch_corners, ch_ids, corners, ids), t0 = self._run(image, self._charuco.detectBoard)
        detections = self._finish(img, corners, ids)
        elapsed = time.perf_counter() - t0
        out = FrameDetections(detections, len(detections), -1, -1, elapsed, img.shape[1], img.shape[0])
        out.extra["charuco_ids"] = (np.zeros(0, int) if ch_ids is None else np.asarray(ch_ids).ravel().astype(int))
        out.extra["charuco_corners_px"] = (np.zeros((0, 2)) if ch_corners is None
                                           else np.asarray(ch_corners, float).reshape(-1, 2))
        return out
