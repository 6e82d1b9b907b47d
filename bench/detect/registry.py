"""The registry: every detector the bench can run, by the name a config gives it.

Adding a detector is one new module in this folder (a class with ``from_config``, ``detect``
and ``close``, see :class:`~deckmark.bench.detect.interface.Detector`) and one line in
:data:`DETECTORS`; ``deckmark detect --detector NAME``, scenarios and the sweep engine then
find it. Nothing below this module imports it.

Which families each detector decodes is the registry's to say too (:func:`decodes`,
:func:`detectors_for`): :func:`check_config` refuses a detector-family pairing that cannot
work, naming the detectors that can, when a scenario's plan is built, before any rendering.
A detector class says it with a classmethod ``check_family(family)`` that raises a
DeckmarkError for a family it cannot decode; for the first three, which predate it, the
registry asks their modules (:data:`_FAMILY_CHECKS`). :func:`detector_info` gives each
detector's package and licence, so that one under a non-free licence (Napa) is listed as an
optional extra, not a dependency.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from typing import Any, Callable

from deckmark.errors import DeckmarkError
from deckmark.families.registry import load_family

from .apriltag import AprilTagDetector
from .aruco import (APRILTAG_DICTIONARIES, ARUCO_PREFIX, ArucoDetector, CharucoDetector, dictionary_from_family,
                    predefined_dictionaries)
from .config import CONFIG_SOURCE, DetectorConfig
from .interface import Detector
from .napa import NapaDetector
from .rapidtag import RapidTagDetector
from .wpilib import WpilibAprilTagDetector

DETECTORS: dict[str, type] = {
    "apriltag": AprilTagDetector,
    "aruco": ArucoDetector,
    "charuco": CharucoDetector,
    "wpilib": WpilibAprilTagDetector,
    "rapidtag": RapidTagDetector,
    "napa": NapaDetector,
}


def _libapriltag_family(family: str) -> None:
    # libapriltag takes any deckmark family: built-in, generated, a JSON file or a subset
    load_family(family)


def _opencv_dictionary(family: str) -> None:
    bare = family[len(ARUCO_PREFIX):] if family.startswith(ARUCO_PREFIX) else family
    if bare.startswith("DICT_"):
        if bare not in predefined_dictionaries():
            raise DeckmarkError(f"unknown OpenCV dictionary {bare!r}", source=CONFIG_SOURCE, field="family")
        return
    dictionary_from_family(load_family(bare))


def _charuco_dictionary(family: str) -> None:
    bare = family[len(ARUCO_PREFIX):] if family.startswith(ARUCO_PREFIX) else family
    # the board is drawn with an ArUco dictionary; an AprilTag one comes out under its family's
    # name, which never equals the board's "aruco:" name (CharucoDetector refuses it)
    if not bare.startswith("DICT_") or bare in APRILTAG_DICTIONARIES or bare not in predefined_dictionaries():
        raise DeckmarkError(f"a ChArUco board needs one of OpenCV's ArUco dictionaries (DICT_4X4_50 ...), not "
                            f"{family!r}", source=CONFIG_SOURCE, field="family")


# the family checks of the detectors whose classes have no check_family of their own
_FAMILY_CHECKS: dict[str, Callable[[str], None]] = {
    "apriltag": _libapriltag_family,
    "aruco": _opencv_dictionary,
    "charuco": _charuco_dictionary,
}


@dataclass(frozen=True)
class DetectorInfo:
    """Where a registered detector comes from.

    Attributes
    ----------
    name : str
        The registry name (``DetectorConfig.detector``).
    package : str
        The PyPI package that holds the detector.
    licence : str
        That package's licence (SPDX expression, from its metadata).
    extra : str or None
        The deckmark extra that installs it (``pip install 'deckmark[EXTRA]'``) where it is not
        a default dependency; None for the default ones.
    installed : str or None
        The installed version, None where it is not installed.
    """

    name: str
    package: str
    licence: str
    extra: str | None
    installed: str | None


_BUILTIN_PACKAGES = {"apriltag": ("apriltag-python", "BSD-2-Clause"),
                     "aruco": ("opencv-contrib-python-headless", "Apache-2.0"),
                     "charuco": ("opencv-contrib-python-headless", "Apache-2.0")}


def detector_class(name: str) -> type:
    """The detector class registered as ``name``, or a DeckmarkError listing the names."""
    if name not in DETECTORS:
        raise DeckmarkError(f"unknown detector {name!r}; expected one of {', '.join(DETECTORS)}",
                            source=CONFIG_SOURCE, field="detector")
    return DETECTORS[name]


def detector_info(name: str) -> DetectorInfo:
    """The package and licence of the detector registered as ``name``."""
    cls = detector_class(name)
    package, licence = _BUILTIN_PACKAGES.get(name, (getattr(cls, "package", "?"), getattr(cls, "licence", "?")))
    try:
        installed = importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        installed = None
    return DetectorInfo(name, package, licence, getattr(cls, "extra", None), installed)


def family_refusal(name: str, family: str) -> DeckmarkError | None:
    """Why the detector registered as ``name`` cannot decode ``family`` (None if it can).

    A detector that says nothing about families (no ``check_family``, not one of the first
    three) is taken to decode any.
    """
    check = _FAMILY_CHECKS.get(name) or getattr(detector_class(name), "check_family", None)
    if check is None:
        return None
    try:
        check(family)
    except DeckmarkError as exc:
        return exc
    return None


def decodes(name: str, family: str) -> bool:
    """Whether the detector registered as ``name`` can decode ``family`` (a config's family string)."""
    return family_refusal(name, family) is None


def detectors_for(family: str) -> list[str]:
    """The registered detectors that can decode ``family``, in registry order."""
    return [name for name in DETECTORS if decodes(name, family)]


def check_config(config: DetectorConfig) -> None:
    """Refuse, before any frame is rendered, a config its detector could not be built from.

    The name must be registered; the detector must decode the family (if not, the error names
    the detectors that can; where none can, it is the detector's own reason, e.g. an unknown
    family or a bad family file); a detector class with a ``check_config`` of its own (the
    AprilTag detector: bits corrected and the size of its decode table) checks the rest.
    """
    cls = detector_class(config.detector)
    refusal = family_refusal(config.detector, config.family)
    if refusal is not None:
        able = [name for name in detectors_for(config.family) if name != config.detector]
        if not able:
            raise refusal
        raise DeckmarkError(f"detector {config.detector!r} cannot decode family {config.family!r} "
                            f"({refusal.message}); detectors that can: {', '.join(able)}",
                            source=CONFIG_SOURCE, field="family")
    check = getattr(cls, "check_config", None)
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
