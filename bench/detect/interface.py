"""The detector interface and the records every detector returns.

A detector is built from a :class:`~deckmark.bench.detect.config.DetectorConfig` by the
registry (``registry.make_detector``); ``detector.detect(image_u8)`` returns a
:class:`FrameDetections`: the :class:`Detection` records and the per-frame counts. This
module imports no detector, so the sweep engine, pose and every detector can import it.

Corners are reported in the order of the detector that made them, which is also the order
the array spec (``deckmark.markers.spec``) stores for that family: libapriltag's
(tag frame x right, y down: (-1, 1), (1, 1), (1, -1), (-1, -1), i.e. bottom-left,
bottom-right, top-right, top-left as the print is viewed) for AprilTag families, OpenCV's
(top-left, top-right, bottom-right, bottom-left) for ``aruco:DICT_*`` dictionaries.
AprilTag families found through OpenCV's AprilTag dictionaries are converted to
libapriltag's ids, family names and corner order (see ``detect.aruco``), so one spec
serves both detectors.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterator, Protocol

import numpy as np

from deckmark.errors import DeckmarkError

from .config import DetectorConfig

# Tag coordinates (x right, y down, corners at +-1) of each detector's corner order.
TAG_COORDS_APRILTAG = np.array([[-1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]])
TAG_COORDS_ARUCO = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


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


class ClosedByWith:
    """``with detector:`` closes it on the way out; the class's ``close`` must be idempotent."""

    def __enter__(self):
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class FreedOnCollect(ClosedByWith):
    """Also closed when garbage-collected: for detectors holding a native library's memory,
    which a forgotten ``close`` would otherwise leak (a close that fails there is ignored)."""

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


class Detector(Protocol):
    """What the registry, the sweep engine and ``deckmark detect`` expect of a detector class.

    ``from_config(config, *, board=None, camera=None)`` builds it (every detector is given
    both; ``board`` is a ChArUco board's array spec, ``camera`` the ``CameraModel`` for
    ``corner_refinement="edges"``); ``detect`` takes an 8-bit grayscale image (check it with
    :func:`as_image_u8`) and returns a :class:`FrameDetections`; ``close`` frees what it holds,
    and the detector is a context manager that closes on exit. A class may also define
    ``check_config(config)``, run when a scenario's plan is built, before any rendering.
    """

    config: DetectorConfig

    @classmethod
    def from_config(cls, config: DetectorConfig, *, board: Any = None, camera: Any = None) -> "Detector": ...

    def detect(self, image: np.ndarray) -> FrameDetections: ...

    def close(self) -> None: ...

    def __enter__(self) -> "Detector": ...

    def __exit__(self, *exc: Any) -> None: ...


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


def homography_from_corners(corners_px: np.ndarray, tag_coords: np.ndarray = TAG_COORDS_APRILTAG) -> np.ndarray:
    """H (H[2, 2] = 1) taking the four tag coordinates to the four corners (exact, 4 points)."""
    A = np.zeros((8, 8))
    b = np.zeros(8)
    for i, ((x, y), (u, v)) in enumerate(zip(np.asarray(tag_coords, float), np.asarray(corners_px, float))):
        A[2 * i] = [x, y, 1, 0, 0, 0, -x * u, -y * u]
        A[2 * i + 1] = [0, 0, 0, x, y, 1, -x * v, -y * v]
        b[2 * i], b[2 * i + 1] = u, v
    return np.append(np.linalg.solve(A, b), 1.0).reshape(3, 3)
