"""WPILib's AprilTag detector (robotpy-apriltag, BSD-3-Clause) behind the one interface.

robotpy-apriltag 2026.2.2 wraps WPILib's ``frc::AprilTagDetector``, a C++ shell around its
own copy of the AprilTag 3 C library (``libapriltag.so`` in robotpy-native-apriltag). What
was measured against deckmark's libapriltag 3.4.5 (``tests/test_detect_wpilib.py``):

Families
    Only the two families WPILib compiles in: ``tag36h11`` and ``tag16h5``
    (:data:`WPILIB_FAMILIES`). ``addFamily`` takes a name, not a family struct, so
    deckmark's custom and generated families (tagCustom48h12, tagCustom24h13, JSON files)
    cannot be loaded; every other built-in name (tag25h9, tagStandard41h12 ...) returns
    False. A subset (``tag36h11[0-3]``) is decoded against the whole family and the other
    ids dropped afterwards: the decode table is the whole family's, and a tag of an id
    outside the subset is not reported, where libapriltag with the subset loaded would try
    to read it as the nearest subset code.
Bits corrected
    Up to 3, as in libapriltag 3.4.5 (WPILib's docstring says 2; 3 bit errors on tag36h11
    are corrected at ``bits_corrected = 3``); above 3 the library prints "maxhamming beyond
    3 not supported", builds no table and decodes nothing, so it is refused here.
Pixel convention
    The library's corners, centre and homography put the centre of pixel (i, j) at
    (i + 0.5, j + 0.5), as libapriltag does: :data:`WPILIB_PIXEL_OFFSET` (0.5) is subtracted
    once, on the way out. At ``quad_decimate = 1`` and ``refine_edges = False`` the corners
    then equal deckmark's libapriltag 3.4.5's exactly on upstream's test photos (the same 47
    tags). Elsewhere the two libraries differ, and the differences are WPILib's own, not a
    convention: its ``refine_edges`` leaves corners 0.05-0.11 px up and to the left of the
    truth on average on area-sampled synthetic tags, up to 0.26 px (3.4.5: within 0.02 px,
    up to 0.05 px); at the defaults (decimation 2, refined) the two find the same tags on the
    photos with corners up to 1.0 px apart (median 0.2 px). Unrefined and decimated, WPILib's
    quads are not shifted the way 3.4.5's are (3.4.5 +0.5 px off at decimation 2, WPILib 0).
Corner order
    libapriltag's (bottom-left, bottom-right, top-right, top-left as the print is viewed),
    the order deckmark's AprilTag detector and the array spec use.
Counts
    WPILib exposes no per-frame counters: ``nquads``, ``nedges`` and ``nsegments`` are -1.

Settings, from :class:`~deckmark.bench.detect.config.DetectorConfig`
    ``quad_decimate`` -> ``Config.quadDecimate``; ``quad_sigma`` -> ``quadSigma`` (pixels);
    ``refine_edges`` -> ``refineEdges``; ``decode_sharpening`` -> ``decodeSharpening``;
    ``nthreads`` -> ``numThreads``; ``debug`` is always off (it writes images into the
    working directory). ``min_cluster_pixels`` -> ``QuadThresholdParameters.minClusterPixels``;
    ``max_nmaxima`` -> ``maxNumMaxima``; ``critical_angle_deg`` -> ``criticalAngle`` (radians)
    (radians); ``max_line_fit_mse`` -> ``maxLineFitMSE`` (pixels^2);
    ``min_white_black_diff`` -> ``minWhiteBlackDiff``; ``deglitch`` -> ``deglitch``.
    Every field is written, so WPILib's own defaults (300 cluster pixels, 45 degrees) never
    apply: a config means the same detector settings here as for ``apriltag``.
    ``bits_corrected`` -> ``addFamily(name, bitsCorrected)``; ``corner_refinement="edges"``
    refines the corners afterwards as for every detector; ``max_decode_table_mb`` limits the
    whole family's decode table. ``aruco_params`` has no meaning here and is refused.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np

from deckmark.errors import DeckmarkError, MissingToolError
from deckmark.families.family import Family
from deckmark.families.registry import load_family
from deckmark.families.theory import MAX_BITS_CORRECTED, decode_table_bytes

from .apriltag import MIN_DECIMATED_SIDE_PX, decode_table_limit_bytes
from .config import CONFIG_SOURCE, DetectorConfig
from . import optional
from .interface import Detection, FreedOnCollect, FrameDetections, as_image_u8
from .refine import refine_detection

NAME = "wpilib"
PACKAGE = "robotpy-apriltag"
PACKAGE_VERSION = "2026.2.2"
LICENCE = "BSD-3-Clause"
# addFamily(name) accepts these two and returns False for every other name (checked in the tests)
WPILIB_FAMILIES = ("tag36h11", "tag16h5")
WPILIB_PIXEL_OFFSET = 0.5
# H' = S @ H with S = [[1, 0, -0.5], [0, 1, -0.5], [0, 0, 1]]: the homography into OpenCV's pixels
_SHIFT = np.array([[1.0, 0.0, -WPILIB_PIXEL_OFFSET], [0.0, 1.0, -WPILIB_PIXEL_OFFSET], [0.0, 0.0, 1.0]])


def _missing() -> MissingToolError:
    return optional.missing(NAME, PACKAGE, f"pip install '{PACKAGE}=={PACKAGE_VERSION}' ({LICENCE})")


def _module():
    return optional.import_package("robotpy_apriltag", NAME, PACKAGE, f"pip install '{PACKAGE}=={PACKAGE_VERSION}' ({LICENCE})")


def installed_version() -> str | None:
    """The installed {PACKAGE}'s version, or None where it is not installed."""
    return optional.installed_version(PACKAGE)


def family_for(spec: str) -> tuple[Family, frozenset[int] | None]:
    """The family a config names, if WPILib can decode it, and the ids to keep (None: all).

    Raises
    ------
    DeckmarkError
        Naming ``family``: an unknown family, one WPILib does not compile in, or a family
        file that calls itself tag36h11 or tag16h5 but holds other codes.
    """
    family = load_family(spec)
    base = family.base_name
    if base not in WPILIB_FAMILIES:
        raise DeckmarkError(f"WPILib's AprilTag detector decodes only its built-in {', '.join(WPILIB_FAMILIES)}, "
                            f"not {family.name} (its addFamily takes a built-in name, so custom and generated "
                            f"families cannot be loaded)", source=CONFIG_SOURCE, field="family")
    builtin = load_family(base)
    try:
        index = [builtin.index_of(i) for i in family.ids]
    except DeckmarkError:
        index = None
    same = (index is not None and family.layout.string == builtin.layout.string and family.h == builtin.h
            and np.array_equal(family.codes, builtin.codes[index]))
    if not same:
        raise DeckmarkError(f"family {spec!r} is named {base} but its layout or codes differ from libapriltag's "
                            f"{base}, the family WPILib decodes", source=CONFIG_SOURCE, field="family")
    keep = None if family.ncodes == builtin.ncodes else frozenset(int(i) for i in family.ids)
    return family, keep


def check_decode_table(family: Family, bits_corrected: int, max_decode_table_mb: float | None) -> int:
    """Bytes of the decode table WPILib builds for the whole family; refuses what it cannot build.

    A subset does not shrink it: WPILib always loads the whole built-in family.
    """
    if bits_corrected > MAX_BITS_CORRECTED:
        raise DeckmarkError(f"bits_corrected = {bits_corrected}; WPILib's AprilTag library corrects at most "
                            f"{MAX_BITS_CORRECTED} bits (above that it accepts the family and never decodes it)",
                            source=CONFIG_SOURCE, field="bits_corrected")
    full = load_family(family.base_name)
    nbytes = decode_table_bytes(full.ncodes, full.nbits, bits_corrected)
    limit = decode_table_limit_bytes(max_decode_table_mb)
    if nbytes > limit:
        raise DeckmarkError(f"bits_corrected = {bits_corrected} for {full.name} builds a decode table of "
                            f"{nbytes / 2**20:.1f} MiB, above the limit of {limit / 2**20:.1f} MiB "
                            f"(max_decode_table_mb); WPILib loads the whole family, so a subset does not help",
                            source=CONFIG_SOURCE, field="bits_corrected")
    return nbytes


class WpilibAprilTagDetector(FreedOnCollect):
    """WPILib's ``AprilTagDetector`` (robotpy-apriltag) for one family.

    Parameters
    ----------
    config : DetectorConfig
        ``detector="wpilib"``; see the module docstring for how each field maps and which
        have no meaning here.
    camera : CameraModel, optional
        For ``corner_refinement="edges"`` under lens distortion.
    """

    name = NAME
    package = PACKAGE
    licence = LICENCE
    families = WPILIB_FAMILIES

    def __init__(self, config: DetectorConfig, *, camera: Any = None):
        self._detector = None
        self._lock = threading.Lock()
        self.decode_table_bytes = self.check_config(config)
        self.config = config
        self.camera = camera
        self.family, self._keep = family_for(config.family)
        self._width_at_border = self.family.layout.width_at_border
        self._min_side_px = max(8, int(math.ceil(MIN_DECIMATED_SIDE_PX * max(1.0, config.quad_decimate))))
        # the library blurs (or sharpens) an undecimated input in place, as libapriltag does
        self._copy_input = config.quad_sigma != 0.0 and config.quad_decimate <= 1.0
        self._refine = config.corner_refinement == "edges"
        module = _module()
        detector = module.AprilTagDetector()
        try:
            settings = detector.getConfig()
            settings.quadDecimate = config.quad_decimate
            settings.quadSigma = config.quad_sigma
            settings.refineEdges = config.refine_edges
            settings.decodeSharpening = config.decode_sharpening
            settings.numThreads = config.nthreads
            settings.debug = False
            detector.setConfig(settings)
            quads = detector.getQuadThresholdParameters()
            quads.minClusterPixels = config.min_cluster_pixels
            quads.maxNumMaxima = config.max_nmaxima
            quads.criticalAngle = math.radians(config.critical_angle_deg)
            quads.maxLineFitMSE = config.max_line_fit_mse
            quads.minWhiteBlackDiff = config.min_white_black_diff
            quads.deglitch = config.deglitch
            detector.setQuadThresholdParameters(quads)
            if not detector.addFamily(self.family.base_name, config.bits_corrected):
                raise DeckmarkError(f"WPILib's AprilTagDetector refused family {self.family.base_name}",
                                    source=PACKAGE, field="family")
        except BaseException:
            detector.close()
            raise
        self._detector = detector

    @classmethod
    def from_config(cls, config: DetectorConfig, *, board: Any = None, camera: Any = None) -> "WpilibAprilTagDetector":
        # board: the registry passes every detector the same arguments; this one needs none
        return cls(config, camera=camera)

    @classmethod
    def check_family(cls, family: str) -> None:
        """Refuse (DeckmarkError naming ``family``) a family this detector cannot decode."""
        family_for(family)

    @classmethod
    def check_config(cls, config: DetectorConfig) -> int:
        """The registry's early check; returns the decode-table bytes.

        Family and settings are checked without robotpy-apriltag; then a missing package is
        refused too, so that a scenario fails when its plan is built, not after rendering.
        """
        if config.detector != NAME:
            raise DeckmarkError(f"detector {config.detector!r} is not {NAME!r}", source=CONFIG_SOURCE,
                                field="detector")
        if config.aruco_params:
            raise DeckmarkError("aruco_params has no meaning for WPILib's AprilTag detector; its settings are "
                                "DetectorConfig's libapriltag fields", source=CONFIG_SOURCE, field="aruco_params")
        family, _ = family_for(config.family)
        nbytes = check_decode_table(family, config.bits_corrected, config.max_decode_table_mb)
        if not optional.is_installed("robotpy_apriltag"):
            raise _missing()
        return nbytes

    def detect(self, image: np.ndarray) -> FrameDetections:
        """Detect tags in an 8-bit grayscale image (H, W); corners in OpenCV's pixel convention."""
        img = as_image_u8(image)
        if min(img.shape) < self._min_side_px:
            # WPILib's library dies with a segmentation fault on a decimated image 2 rows high
            raise DeckmarkError(f"image of {img.shape[1]}x{img.shape[0]} pixels is too small for quad_decimate = "
                                f"{self.config.quad_decimate:g}; expected at least {self._min_side_px} pixels on "
                                f"each side", source="image", field="image")
        if self._copy_input:
            img = img.copy()
        h, w = img.shape
        with self._lock:
            if self._detector is None:
                raise DeckmarkError("the detector is closed", source="detector")
            t0 = time.perf_counter()
            found = self._detector.detect(img)
            out = []
            o = WPILIB_PIXEL_OFFSET
            for d in found:
                tag_id = d.getId()
                if self._keep is not None and tag_id not in self._keep:
                    continue
                corners = np.array(d.getCorners((0.0,) * 8), dtype=float).reshape(4, 2) - o
                c = d.getCenter()
                out.append(Detection(self.family.base_name, int(tag_id), int(d.getHamming()),
                                     float(d.getDecisionMargin()), corners, np.array([c.x - o, c.y - o]),
                                     _SHIFT @ d.getHomographyMatrix()))
            if self._refine:
                out = [refine_detection(img, d, self._width_at_border, camera=self.camera) for d in out]
            elapsed = time.perf_counter() - t0
        return FrameDetections(out, -1, -1, -1, elapsed, w, h)

    def close(self) -> None:
        """Free the detector (idempotent)."""
        with self._lock:
            if self._detector is not None:
                self._detector.close()
                self._detector = None

    def __repr__(self) -> str:
        return f"WpilibAprilTagDetector({self.config.family!r}, bits_corrected={self.config.bits_corrected})"
