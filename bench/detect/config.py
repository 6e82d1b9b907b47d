"""What detector to run and how: :class:`DetectorConfig`, the settings every detector reads.

A config is frozen, validated and hashable, so a sweep can vary it and name its results by
:attr:`DetectorConfig.config_id`. Its ``detector`` field names an entry of the registry
(``registry.DETECTORS``); the registry, not this module, knows which names exist, so this
module imports no detector and every detector may import it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.store import content_hash

CORNER_REFINEMENTS = ("none", "edges")
# Command-line flags renamed to the fields they set, so that a setting has one name on the
# command line, in scenarios, in the results' columns and in Python; the old flags are refused
# with the new name.
RENAMED_FLAGS = {"--decimate": "--quad-decimate", "--sigma": "--quad-sigma", "--sharpening": "--decode-sharpening",
                 "--threads": "--nthreads"}
CONFIG_SOURCE = "detector config"
#: Settings that had another name: old name -> (new name, what changed). A scenario or config
#: file with the old name is refused, naming the new one, so nothing is read in the wrong unit.
RENAMED_SETTINGS = {"critical_angle_rad": ("critical_angle_deg", "in degrees, like every angle a user gives")}
# The thesis's detector (Nicholson 2022, section 3.6): only the four tagCustom48h12 codes
# printed on the 24-inch recursive array were loaded ("the other 42,207 markers were
# commented out ... only four code words were loaded in memory", 432 Kb), at a maximum
# Hamming distance of two ("set to two to improve occlusion resistance"). The full family at
# 2 bits would need a 4.67e9-byte decode table (families.theory.decode_table_bytes).
THESIS_FAMILY = "tagCustom48h12[0-3]"
THESIS_BITS_CORRECTED = 2
# OpenCV's ArUco tutorial and its DetectorParameters documentation advise sub-pixel corner
# refinement whenever the corners feed a pose: without it the corners are the polygon's
# integer-ish vertices (median corner error 0.76 px against 0.05 px for libapriltag on the
# bench's range sweep). So an ArUco or ChArUco configuration gets it unless it says otherwise
# (``cornerRefinementMethod: CORNER_REFINE_NONE``), and the setting is part of its config id.
ARUCO_DETECTORS = ("aruco", "charuco")
ARUCO_BEST_PRACTICE = {"cornerRefinementMethod": "CORNER_REFINE_SUBPIX"}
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
        (``"tagCustom48h12[0-3]"``), as ``deckmark.families.registry.load_family`` reads it.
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
    min_cluster_pixels, max_nmaxima, critical_angle_deg, max_line_fit_mse,
    min_white_black_diff, deglitch
        libapriltag's quad threshold parameters (``apriltag_quad_thresh_params``);
        critical_angle_deg in degrees, like every angle a user gives (the library holds it in
        radians; its default is 10 degrees).
    corner_refinement : str
        ``"none"`` (the detector's own corners) or ``"edges"``: every detection's corners
        re-estimated from sub-pixel border edges (:func:`refine_corners_edges`), the
        homography and centre recomputed from them.
    aruco_params : dict
        ``cv2.aruco.DetectorParameters`` fields by name (``cornerRefinementMethod`` may be given
        as ``"CORNER_REFINE_SUBPIX"`` etc.). Stored as sorted pairs so the config stays hashable.
        An ArUco or ChArUco configuration gets ``ARUCO_BEST_PRACTICE`` (sub-pixel corner
        refinement) for every field it does not set.
    max_decode_table_mb : float, optional
        AprilTag: refuse a family whose decode table is larger than this many MiB (2**20
        bytes); None: ``$DECKMARK_MAX_DECODE_TABLE_MB``, else 1024 MiB (see
        ``detect.apriltag.decode_table_limit_bytes``). A resource limit, not a detector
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
    critical_angle_deg: float = 10.0
    max_line_fit_mse: float = 10.0
    min_white_black_diff: int = 5
    deglitch: bool = False
    corner_refinement: str = "none"
    aruco_params: Any = field(default=())
    max_decode_table_mb: float | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.detector, str) or not self.detector.strip():
            _fail(f"expected a detector name, got {self.detector!r}", "detector")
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
        _check_number(self.critical_angle_deg, "critical_angle_deg", low=0.0, high=90.0)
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
        if self.detector in ARUCO_DETECTORS:
            given = {k for k, _ in params}
            params = params + tuple((k, v) for k, v in ARUCO_BEST_PRACTICE.items() if k not in given)
        object.__setattr__(self, "aruco_params", tuple(sorted(params)))
        object.__setattr__(self, "family", self.family.strip())
        for name in ("quad_decimate", "quad_sigma", "decode_sharpening", "critical_angle_deg", "max_line_fit_mse"):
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
        for name in data:
            if name in RENAMED_SETTINGS:
                new_name, why = RENAMED_SETTINGS[name]
                raise DeckmarkError(f"{name} was renamed {new_name} ({why}); expected {new_name}",
                                    source=source or CONFIG_SOURCE, field=name)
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
