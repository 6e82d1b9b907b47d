"""The registry: every detector the bench can run, by the name a config gives it.

Adding a detector is one new module in this folder (a class with ``from_config``, ``detect``
and ``close``, see :class:`~deckmark.bench.detect.interface.Detector`) and one line in
:data:`DETECTORS`; ``deckmark detect --detector NAME``, scenarios and the sweep engine then
find it. Nothing below this module imports it.
"""

from __future__ import annotations

from typing import Any

from deckmark.errors import DeckmarkError

from .apriltag import AprilTagDetector
from .aruco import ArucoDetector, CharucoDetector
from .config import CONFIG_SOURCE, DetectorConfig
from .interface import Detector

DETECTORS: dict[str, type] = {
    "apriltag": AprilTagDetector,
    "aruco": ArucoDetector,
    "charuco": CharucoDetector,
}


def detector_class(name: str) -> type:
    """The detector class registered as ``name``, or a DeckmarkError listing the names."""
    if name not in DETECTORS:
        raise DeckmarkError(f"unknown detector {name!r}; expected one of {', '.join(DETECTORS)}",
                            source=CONFIG_SOURCE, field="detector")
    return DETECTORS[name]


def check_config(config: DetectorConfig) -> None:
    """Refuse, before any frame is rendered, a config its detector could not be built from.

    The name must be registered; a detector class with a ``check_config`` of its own (the
    AprilTag detector: bits corrected and the size of its decode table) checks the rest.
    """
    check = getattr(detector_class(config.detector), "check_config", None)
    if check is not None:
        check(config)


def make_detector(config: DetectorConfig | dict, *, board: Any = None, camera: Any = None) -> Detector:
    """Build the detector a config names. Use it as a context manager, or call ``close()``.

    Parameters
    ----------
    config : DetectorConfig or dict
    board : ArraySpec or dict, optional
        The ChArUco board (an array spec of kind ``charuco`` or its ``board`` mapping); needed
        only for ``detector="charuco"``, ignored by the others.
    camera : CameraModel, optional
        The camera that took the images; used only by ``corner_refinement="edges"`` to fit
        the tag's sides as straight lines after undistortion.
    """
    if isinstance(config, dict):
        config = DetectorConfig.from_dict(config)
    if not isinstance(config, DetectorConfig):
        raise DeckmarkError(f"expected a DetectorConfig, got {type(config).__name__}", source=CONFIG_SOURCE)
    return detector_class(config.detector).from_config(config, board=board, camera=camera)
