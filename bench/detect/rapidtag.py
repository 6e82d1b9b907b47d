"""RapidTag (PyPI ``rapidtag``, Apache-2.0): a Rust re-implementation of OpenCV's ArUco detector.

rapidtag 0.1.12 offers ``detect_markers(image, dictionary_name, DetectorParameters)`` ->
``(corners, ids)`` and nothing per frame besides. What was measured against OpenCV 5.1 and
libapriltag 3.4.5 (``tests/test_detect_rapidtag.py``):

Dictionaries
    Only its predefined ones, by name (:data:`RAPIDTAG_DICTIONARIES`): ``DICT_{4,5,6,7}X{same}_
    {50,100,250,1000}``, ``DICT_ARUCO_ORIGINAL``, ``DICT_ARUCO_MIP_36h12`` and the AprilTag
    ``DICT_APRILTAG_{16h5,25h9,36h10,36h11}``. It cannot load a custom dictionary, so
    deckmark's own families (tagCustom48h12, tagCustom24h13, tagStandard41h12, generated
    ones) are out of its reach. A config names a dictionary as ``aruco`` does
    (``DICT_4X4_50``, ``aruco:DICT_4X4_50``, ``DICT_APRILTAG_36h11``) or by the deckmark
    family it holds (``tag16h5``, ``tag25h9``, ``tag36h11``, or a subset of one: decoded
    against the whole dictionary, the other ids dropped afterwards).
Names and corner order
    As in ``detect.aruco``: ``aruco:DICT_*`` keeps OpenCV's ids and order (top-left,
    top-right, bottom-right, bottom-left); an AprilTag dictionary is reported as the deckmark
    family in libapriltag's order (its corners map as [1, 0, 3, 2], OpenCV's AprilTag
    dictionaries being drawn turned 180 degrees from libapriltag's images).
Pixel convention
    OpenCV's (offset 0) for ``CORNER_REFINE_NONE``, ``SUBPIX`` and ``CONTOUR``.
    ``CORNER_REFINE_APRILTAG`` returns the quads of its AprilTag 2 search in libapriltag's
    convention (pixel centres at +0.5), as OpenCV does: those corners are moved by
    :data:`APRILTAG_MODE_OFFSET` (-0.5) here, after which they are libapriltag 3.4.5's own
    unrefined quads (decimation 1, no edge refinement): identical to 1e-4 px on 36 of the 37
    tags it finds on upstream's test photos (one 0.11 px apart) and on a rendered frame.
Where it is not OpenCV
    In the contour modes (not the AprilTag one) markers whose side is at most
    ``minSideLengthCanonicalImg`` pixels (32 by default) are dropped; OpenCV uses that field
    only with ``useAruco3Detection``. With the default, 12 of the 13 tags OpenCV finds on
    one of upstream's test photos are lost (sides 12-31 px);
    ``aruco_params={"minSideLengthCanonicalImg": 8}`` finds them. Where both find a marker
    the sub-pixel corners are OpenCV's to 1e-3 px on 37 of the 42 markers OpenCV finds on
    those photos (a different contour vertex moves the other five by up to 2.8 px). Its
    contour modes find nothing on deckmark's rendered 160x120 frame of tag36h11 (45 px
    across), where OpenCV finds it, and ``detectInvertedMarker`` finds no inverted marker;
    its AprilTag mode finds the rendered tag, and 37 of libapriltag's 47 photo tags against
    OpenCV's 25 in that mode.
Counts
    None: ``nquads``, ``nedges`` and ``nsegments`` are -1 (rejected candidates are not returned).

Settings, from :class:`~deckmark.bench.detect.config.DetectorConfig`
    ``family`` -> the dictionary name. ``aruco_params`` -> ``rapidtag.DetectorParameters``,
    each field by OpenCV's name (``cornerRefinementMethod``, ``aprilTagQuadDecimate``, so one
    mapping drives ``aruco`` and ``rapidtag`` alike) or by rapidtag's own
    (``corner_refinement_method``); OpenCV fields rapidtag lacks (``minMarkerPerimeterRate``,
    ``useAruco3Detection`` ...) are refused by name. Unset fields keep rapidtag's defaults
    (``CORNER_REFINE_NONE``). ``nthreads`` -> the size of rapidtag's worker pool (Rayon's,
    ``RAYON_NUM_THREADS``), which is one per process: the first rapidtag detector fixes it
    unless the variable is set, and a later one asking for another size is refused.
    ``corner_refinement="edges"`` refines the corners afterwards as for every detector.
    No meaning here: ``bits_corrected`` (see ``errorCorrectionRate``), ``quad_decimate``,
    ``quad_sigma``, ``refine_edges``, ``decode_sharpening``, ``min_cluster_pixels``,
    ``max_nmaxima``, ``critical_angle_deg``, ``max_line_fit_mse``, ``min_white_black_diff``,
    ``deglitch`` (libapriltag's; the AprilTag mode's own are ``aprilTag*`` fields of
    ``aruco_params``) and ``max_decode_table_mb``.
"""

from __future__ import annotations

import math
import os
import re
import threading
import time
from typing import Any

import numpy as np

from deckmark.errors import DeckmarkError, MissingToolError
from deckmark.families.registry import load_family

from .config import CONFIG_SOURCE, DetectorConfig
from . import optional
from .interface import (TAG_COORDS_APRILTAG, TAG_COORDS_ARUCO, ClosedByWith, Detection, FrameDetections, as_image_u8,
                        homography_from_corners)
from .refine import refine_detection

NAME = "rapidtag"
PACKAGE = "rapidtag"
PACKAGE_VERSION = "0.1.12"
LICENCE = "Apache-2.0"
ARUCO_PREFIX = "aruco:"
THREADS_ENV = "RAYON_NUM_THREADS"
# dictionary name -> data cells on a side (markers carry one black ring around them)
RAPIDTAG_DICTIONARIES = {
    **{f"DICT_{n}X{n}_{count}": n for n in (4, 5, 6, 7) for count in (50, 100, 250, 1000)},
    "DICT_ARUCO_ORIGINAL": 5, "DICT_ARUCO_MIP_36h12": 6,
    "DICT_APRILTAG_16h5": 4, "DICT_APRILTAG_25h9": 5, "DICT_APRILTAG_36h10": 6, "DICT_APRILTAG_36h11": 6,
}
# AprilTag dictionaries -> the family name deckmark reports (detect.aruco names them the same)
APRILTAG_DICTIONARIES = {"DICT_APRILTAG_16h5": "tag16h5", "DICT_APRILTAG_25h9": "tag25h9",
                         "DICT_APRILTAG_36h10": "tag36h10", "DICT_APRILTAG_36h11": "tag36h11"}
# OpenCV's (and rapidtag's) AprilTag dictionaries read a libapriltag print from the opposite corner
_APRILTAG_ORDER = [1, 0, 3, 2]
CORNER_REFINE_METHODS = {"CORNER_REFINE_NONE": 0, "CORNER_REFINE_SUBPIX": 1, "CORNER_REFINE_CONTOUR": 2,
                         "CORNER_REFINE_APRILTAG": 3}
# CORNER_REFINE_APRILTAG hands back libapriltag's quads, pixel centres at +0.5
APRILTAG_MODE_OFFSET = -0.5

# rapidtag field -> (OpenCV's DetectorParameters name or None, kind, low, high); every value
# checked here because rapidtag checks few: a zero window step panics (divide by zero) and a
# negative polygon accuracy never returns.
_PI_2 = math.pi / 2
RAPIDTAG_PARAMETERS: dict[str, tuple[str | None, str, float | None, float | None]] = {
    "adaptive_thresh_win_size_min": ("adaptiveThreshWinSizeMin", "int", 3, None),
    "adaptive_thresh_win_size_max": ("adaptiveThreshWinSizeMax", "int", 3, None),
    "adaptive_thresh_win_size_step": ("adaptiveThreshWinSizeStep", "int", 1, None),
    "adaptive_thresh_constant": ("adaptiveThreshConstant", "float", None, None),
    "polygonal_approx_accuracy_rate": ("polygonalApproxAccuracyRate", "float+", 0.0, None),
    "error_correction_rate": ("errorCorrectionRate", "float", 0.0, 1.0),
    "detect_inverted_marker": ("detectInvertedMarker", "bool", None, None),
    "min_side_length_canonical_img": ("minSideLengthCanonicalImg", "int", 1, None),
    "corner_refinement_method": ("cornerRefinementMethod", "method", None, None),
    "corner_refinement_win_size": ("cornerRefinementWinSize", "int", 1, None),
    # OpenCV's own spelling of this field drops an "e"
    "relative_corner_refinement_win_size": ("relativeCornerRefinmentWinSize", "float+", 0.0, None),
    "corner_refinement_max_iterations": ("cornerRefinementMaxIterations", "int", 1, None),
    "corner_refinement_min_accuracy": ("cornerRefinementMinAccuracy", "float", 0.0, None),
    "april_tag_quad_decimate": ("aprilTagQuadDecimate", "float", 0.0, None),
    "april_tag_refine_full_resolution": (None, "bool", None, None),
    "april_tag_quad_sigma": ("aprilTagQuadSigma", "float", None, None),
    "april_tag_min_cluster_pixels": ("aprilTagMinClusterPixels", "int", 1, None),
    "april_tag_max_nmaxima": ("aprilTagMaxNmaxima", "int", 4, None),
    "april_tag_critical_rad": ("aprilTagCriticalRad", "float", 0.0, _PI_2),
    "april_tag_max_line_fit_mse": ("aprilTagMaxLineFitMse", "float", 0.0, None),
    "april_tag_min_white_black_diff": ("aprilTagMinWhiteBlackDiff", "int", 0, 255),
    "april_tag_deglitch": ("aprilTagDeglitch", "bool", None, None),
}
_BY_OPENCV_NAME = {opencv: field for field, (opencv, *_) in RAPIDTAG_PARAMETERS.items() if opencv}

_POOL_LOCK = threading.Lock()
_POOL_THREADS: int | None = None


def _missing() -> MissingToolError:
    return optional.missing(NAME, PACKAGE, f"pip install '{PACKAGE}=={PACKAGE_VERSION}' ({LICENCE})")


def _module():
    return optional.import_package("rapidtag", NAME, PACKAGE, f"pip install '{PACKAGE}=={PACKAGE_VERSION}' ({LICENCE})")


def installed_version() -> str | None:
    """The installed rapidtag's version, or None where it is not installed."""
    return optional.installed_version(PACKAGE)


class RapidDictionary:
    """Which rapidtag dictionary a config's ``family`` names, and how its detections are reported.

    Attributes
    ----------
    dictionary : str
        rapidtag's name for it (``DICT_APRILTAG_36h11``).
    family : str
        The name detections carry (``tag36h11``, ``aruco:DICT_4X4_50``).
    keep : frozenset of int or None
        The ids a subset keeps (None: every id).
    width_at_border : int
        Cells across the marker's black border (data cells plus the ring).
    """

    def __init__(self, spec: str):
        bare = spec[len(ARUCO_PREFIX):] if spec.startswith(ARUCO_PREFIX) else spec
        self.keep: frozenset[int] | None = None
        if bare.startswith("DICT_"):
            if bare not in RAPIDTAG_DICTIONARIES:
                raise DeckmarkError(f"rapidtag {PACKAGE_VERSION} has no dictionary {bare!r}; it has "
                                    f"{', '.join(RAPIDTAG_DICTIONARIES)}", source=CONFIG_SOURCE, field="family")
            self.dictionary = bare
        else:
            family = load_family(bare)
            by_family = {v: k for k, v in APRILTAG_DICTIONARIES.items()}
            if family.base_name not in by_family:
                raise DeckmarkError(f"rapidtag cannot load a custom dictionary, so it decodes none of deckmark's own "
                                    f"families; {family.name} is not one of its AprilTag dictionaries "
                                    f"({', '.join(APRILTAG_DICTIONARIES.values())}) nor an OpenCV ArUco one "
                                    f"(DICT_*)", source=CONFIG_SOURCE, field="family")
            builtin = load_family(family.base_name)
            try:
                index = [builtin.index_of(i) for i in family.ids]
            except DeckmarkError:
                index = None
            if index is None or family.layout.string != builtin.layout.string or not np.array_equal(
                    family.codes, builtin.codes[index]):
                raise DeckmarkError(f"family {spec!r} is named {family.base_name} but its layout or codes differ from "
                                    f"libapriltag's, the codes of rapidtag's dictionary", source=CONFIG_SOURCE,
                                    field="family")
            if family.ncodes != builtin.ncodes:
                self.keep = frozenset(int(i) for i in family.ids)
            self.dictionary = by_family[family.base_name]
        self.apriltag = self.dictionary in APRILTAG_DICTIONARIES
        self.family = APRILTAG_DICTIONARIES[self.dictionary] if self.apriltag else ARUCO_PREFIX + self.dictionary
        self.width_at_border = RAPIDTAG_DICTIONARIES[self.dictionary] + 2
        self.tag_coords = TAG_COORDS_APRILTAG if self.apriltag else TAG_COORDS_ARUCO


def _camel_to_snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def parameter_values(params: dict[str, Any]) -> dict[str, Any]:
    """``aruco_params`` checked and turned into rapidtag's field names and value types.

    Raises
    ------
    DeckmarkError
        Naming ``aruco_params.<key>``: an unknown field, an OpenCV field rapidtag lacks, a
        field given twice (by both names), a value of the wrong kind or out of range.
    """
    out: dict[str, Any] = {}
    given_as: dict[str, str] = {}
    for key, value in params.items():
        where = f"aruco_params.{key}"
        field = key if key in RAPIDTAG_PARAMETERS else _BY_OPENCV_NAME.get(key)
        if field is None:
            from .aruco import detector_parameter_names

            if key in detector_parameter_names():
                raise DeckmarkError(f"rapidtag {PACKAGE_VERSION} has no counterpart of OpenCV's {key}; its settings "
                                    f"are {', '.join(sorted(_BY_OPENCV_NAME))} (OpenCV's names) or "
                                    f"{', '.join(RAPIDTAG_PARAMETERS)}", source=CONFIG_SOURCE, field=where)
            hint = _camel_to_snake(key)
            raise DeckmarkError(f"unknown rapidtag DetectorParameters field {key!r}"
                                + (f" (did you mean {hint!r}?)" if hint in RAPIDTAG_PARAMETERS else "")
                                + f"; expected one of {', '.join(sorted(_BY_OPENCV_NAME))} or "
                                f"{', '.join(RAPIDTAG_PARAMETERS)}", source=CONFIG_SOURCE, field=where)
        if field in given_as:
            raise DeckmarkError(f"{key} and {given_as[field]} set the same rapidtag field {field}; give one",
                                source=CONFIG_SOURCE, field=where)
        given_as[field] = key
        _, kind, low, high = RAPIDTAG_PARAMETERS[field]
        out[field] = _checked_value(value, kind, low, high, where)
    # rapidtag's defaults, where one of the pair is not set
    lo = out.get("adaptive_thresh_win_size_min", 3)
    hi = out.get("adaptive_thresh_win_size_max", 23)
    if hi < lo:
        key = given_as.get("adaptive_thresh_win_size_max") or given_as["adaptive_thresh_win_size_min"]
        raise DeckmarkError(f"adaptiveThreshWinSizeMax ({hi}) is below adaptiveThreshWinSizeMin ({lo})",
                            source=CONFIG_SOURCE, field=f"aruco_params.{key}")
    return out


def _checked_value(value: Any, kind: str, low: float | None, high: float | None, where: str) -> Any:
    def fail(expected: str) -> None:
        raise DeckmarkError(f"expected {expected}, got {value!r}", source=CONFIG_SOURCE, field=where)

    if kind == "bool":
        if not isinstance(value, (bool, np.bool_)):
            fail("true or false")
        return bool(value)
    if kind == "method":
        if isinstance(value, str):
            if value not in CORNER_REFINE_METHODS:
                fail(f"one of {', '.join(CORNER_REFINE_METHODS)}")
            return CORNER_REFINE_METHODS[value]
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) not in range(4):
            fail(f"one of {', '.join(CORNER_REFINE_METHODS)} (or 0-3)")
        return int(value)
    if kind == "int":
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            fail("a whole number")
        value = int(value)
    else:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                or not math.isfinite(float(value)):
            fail("a finite number")
        value = float(value)
    if kind == "float+" and value <= 0:
        fail("a number above 0")
    if low is not None and value < low:
        fail(f"a value of at least {low:g}")
    if high is not None and value > high:
        fail(f"a value of at most {high:g}")
    return value


def pool_threads() -> int | None:
    """The worker threads rapidtag's pool runs with in this process, if fixed yet (else None)."""
    return _POOL_THREADS


def _claim_pool(nthreads: int) -> None:
    # Rayon builds its global pool on first use and reads RAYON_NUM_THREADS then, once per
    # process: set it before the first detection, and refuse a detector that wants another size.
    global _POOL_THREADS
    with _POOL_LOCK:
        if _POOL_THREADS is None:
            env = os.environ.get(THREADS_ENV, "").strip()
            if not env:
                os.environ[THREADS_ENV] = str(nthreads)
                _POOL_THREADS = nthreads
            else:
                try:
                    n = int(env)
                except ValueError:
                    n = 0
                # Rayon reads 0 or an unreadable value as "one thread per CPU"
                _POOL_THREADS = n if n > 0 else (os.cpu_count() or 1)
        if _POOL_THREADS != nthreads:
            raise DeckmarkError(f"nthreads = {nthreads}, but rapidtag's worker pool in this process runs "
                                f"{_POOL_THREADS} threads (it is one pool per process, sized by ${THREADS_ENV} or "
                                f"by the first rapidtag detector); run other thread counts in other processes",
                                source=CONFIG_SOURCE, field="nthreads")


class RapidTagDetector(ClosedByWith):
    """rapidtag's ``detect_markers`` for one dictionary.

    Parameters
    ----------
    config : DetectorConfig
        ``detector="rapidtag"``; see the module docstring for what each field does here.
    camera : CameraModel, optional
        For ``corner_refinement="edges"`` under lens distortion.
    """

    name = NAME
    package = PACKAGE
    licence = LICENCE
    families = tuple(RAPIDTAG_DICTIONARIES)

    def __init__(self, config: DetectorConfig, *, camera: Any = None):
        self._closed = True
        values = self.check_config(config)
        self.config = config
        self.camera = camera
        self.dictionary = RapidDictionary(config.family)
        module = _module()
        params = module.DetectorParameters()
        for field, value in values.items():
            try:
                setattr(params, field, value)
            except (TypeError, ValueError, AttributeError) as exc:
                raise DeckmarkError(f"rapidtag refused {field} = {value!r}: {exc}", source=CONFIG_SOURCE,
                                    field=f"aruco_params.{field}") from None
        self.parameters = params
        self._module = module
        self._aprilmode = params.corner_refinement_method == CORNER_REFINE_METHODS["CORNER_REFINE_APRILTAG"]
        self._refine = config.corner_refinement == "edges"
        _claim_pool(config.nthreads)
        self._closed = False

    @classmethod
    def from_config(cls, config: DetectorConfig, *, board: Any = None, camera: Any = None) -> "RapidTagDetector":
        # board: the registry passes every detector the same arguments; this one needs none
        return cls(config, camera=camera)

    @classmethod
    def check_family(cls, family: str) -> None:
        """Refuse (DeckmarkError naming ``family``) a family or dictionary rapidtag cannot decode."""
        RapidDictionary(family)

    @classmethod
    def check_config(cls, config: DetectorConfig) -> dict[str, Any]:
        """The registry's early check; returns rapidtag's settings.

        Dictionary and settings are checked without rapidtag; then a missing package is refused
        too, so that a scenario fails when its plan is built, not after rendering.
        """
        if config.detector != NAME:
            raise DeckmarkError(f"detector {config.detector!r} is not {NAME!r}", source=CONFIG_SOURCE,
                                field="detector")
        RapidDictionary(config.family)
        values = parameter_values(config.aruco_params_dict)
        if not optional.is_installed("rapidtag"):
            raise _missing()
        return values

    def detect(self, image: np.ndarray) -> FrameDetections:
        """Detect markers in an 8-bit grayscale image (H, W); corners in OpenCV's pixel convention."""
        if self._closed:
            raise DeckmarkError("the detector is closed", source="detector")
        img = as_image_u8(image)
        d = self.dictionary
        t0 = time.perf_counter()
        try:
            corners, ids = self._module.detect_markers(img, d.dictionary, self.parameters)
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:  # a Rust panic arrives as pyo3's PanicException, a BaseException
            raise DeckmarkError(f"rapidtag failed on a {img.shape[1]}x{img.shape[0]} image "
                                f"({type(exc).__name__}: {str(exc).strip()[:200]})", source="image",
                                field="image") from None
        out = []
        if ids:
            quads = np.asarray(corners, dtype=float).reshape(-1, 4, 2)
            if self._aprilmode:
                quads = quads + APRILTAG_MODE_OFFSET
            if d.apriltag:
                quads = quads[:, _APRILTAG_ORDER]
            for c, tag_id in zip(quads, ids):
                if d.keep is not None and int(tag_id) not in d.keep:
                    continue
                H = homography_from_corners(c, d.tag_coords)
                centre = H @ np.array([0.0, 0.0, 1.0])
                out.append(Detection(d.family, int(tag_id), -1, float("nan"), c, centre[:2] / centre[2], H))
            if self._refine:
                out = [refine_detection(img, det, d.width_at_border, d.tag_coords, camera=self.camera)
                       for det in out]
        elapsed = time.perf_counter() - t0
        return FrameDetections(out, -1, -1, -1, elapsed, img.shape[1], img.shape[0])

    def close(self) -> None:
        self._closed = True

    def __repr__(self) -> str:
        return f"RapidTagDetector({self.config.family!r})"
