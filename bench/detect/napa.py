"""Napa (PyPI ``napa-vision``), an optional extra: PolyForm Noncommercial 1.0.0, not free software.

Napa's licence allows noncommercial use only (commercial use needs a licence from its author),
so deckmark does not depend on it: ``pip install 'deckmark[napa]'`` adds it for those whose use
is noncommercial. Without it, the registry still lists the detector (:data:`LICENCE`, the
families it would decode) and checks a config's family and settings, but the plan's check
(:meth:`NapaDetector.check_config`, before any rendering) and building one raise a
:class:`~deckmark.errors.MissingToolError` that says how to install it and under what licence.

What this module relies on is napa-vision 0.4.1's documented API (``napa_vision.NapaDetector``
and ``napa_vision.families``), read from its wheel; deckmark's own tests build the detector
only where the package is installed.

Families
    Its nine built-ins (:data:`NAPA_FAMILIES`): tag36h11, tag16h5, tag25h9, tag36h10,
    tagStandard41h12, tagStandard52h13, tagCircle21h7, tagCircle49h12 and tagCustom48h12 (the
    whole family, whose decode table is megabytes here against libapriltag's gigabytes). It
    loads no other codes, so tagCustom24h13 and generated families are out of its reach. A
    subset (``tagCustom48h12[0-3]``) is decoded against the whole family and the other ids
    dropped afterwards.
Pixel convention and corner order
    ``NapaDetector.detect`` gives corners with pixel (0, 0)'s centre at (0, 0), OpenCV's
    convention (offset 0), in OpenCV's AprilTag order, which is libapriltag's p[1], p[0],
    p[3], p[2]: they are reordered to libapriltag's (bottom-left, bottom-right, top-right,
    top-left as the print is viewed). The homography and centre are computed from them.
Counts
    None: ``nquads``, ``nedges`` and ``nsegments`` are -1.

Settings, from :class:`~deckmark.bench.detect.config.DetectorConfig`
    ``family`` -> ``family``; ``bits_corrected`` -> ``max_hamming`` (0-3; Napa accepts a third
    corrected bit only when the three wrong cells touch, and refuses more than the family's
    own limit, which this module reports rather than letting Napa cap it silently);
    ``decode_sharpening`` -> ``sharpening`` (0-1). Napa's settings that DetectorConfig lacks
    come through ``aruco_params`` by Napa's names: ``min_tag_px`` (smallest black square
    found, pixels, 8-30000, default 32), ``min_contrast`` (grey levels between black and white,
    1-255, default 20), ``min_border_cells`` (border cells that must read black, 0-28, default
    22), ``max_detections`` (tags reported per frame, default 64). ``nthreads`` must be 1 (Napa
    starts no threads); ``corner_refinement="edges"`` refines the corners afterwards as for
    every detector. No meaning here: ``quad_decimate``, ``quad_sigma``, ``refine_edges``,
    ``min_cluster_pixels``, ``max_nmaxima``, ``critical_angle_deg``, ``max_line_fit_mse``,
    ``min_white_black_diff`` (Napa's nearest, ``min_contrast``, gates a different test),
    ``deglitch`` and ``max_decode_table_mb``.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from deckmark.errors import DeckmarkError, MissingToolError
from deckmark.families.family import Family
from deckmark.families.registry import load_family

from .config import CONFIG_SOURCE, DetectorConfig
from . import optional
from .interface import TAG_COORDS_APRILTAG, Detection, FreedOnCollect, FrameDetections, as_image_u8, homography_from_corners
from .refine import refine_detection

NAME = "napa"
PACKAGE = "napa-vision"
PACKAGE_VERSION = "0.4.1"
LICENCE = "PolyForm-Noncommercial-1.0.0"
EXTRA = "napa"
INSTALL = (f"pip install 'deckmark[{EXTRA}]' (or '{PACKAGE}=={PACKAGE_VERSION}'); {PACKAGE} is licensed under the "
           f"PolyForm Noncommercial License 1.0.0: free for noncommercial use only, commercial use needs a licence "
           f"from its author, which is why deckmark does not install it by default")
NAPA_FAMILIES = ("tag36h11", "tag16h5", "tag25h9", "tag36h10", "tagStandard41h12", "tagStandard52h13",
                 "tagCircle21h7", "tagCircle49h12", "tagCustom48h12")
# Napa's corners in OpenCV's AprilTag order; this picks them in libapriltag's
_LIBAPRILTAG_ORDER = [1, 0, 3, 2]
NAPA_PIXEL_OFFSET = 0.0
# Napa's own settings (its NapaDetector keyword arguments), with their ranges as napa-vision 0.4.1 checks them
NAPA_PARAMETERS = {"min_tag_px": (8, 30000), "min_contrast": (1, 255), "min_border_cells": (0, 28),
                   "max_detections": (1, None)}


def _missing() -> MissingToolError:
    return optional.missing(NAME, PACKAGE, INSTALL)


def _module():
    return optional.import_package("napa_vision", NAME, PACKAGE, INSTALL)


def installed_version() -> str | None:
    """The installed {PACKAGE}'s version, or None where it is not installed."""
    return optional.installed_version(PACKAGE)


def family_for(spec: str) -> tuple[Family, frozenset[int] | None]:
    """The family a config names, if Napa decodes it, and the ids to keep (None: all)."""
    family = load_family(spec)
    base = family.base_name
    if base not in NAPA_FAMILIES:
        raise DeckmarkError(f"Napa decodes only its built-in families ({', '.join(NAPA_FAMILIES)}), not "
                            f"{family.name}", source=CONFIG_SOURCE, field="family")
    builtin = load_family(base)
    try:
        index = [builtin.index_of(i) for i in family.ids]
    except DeckmarkError:
        index = None
    if index is None or family.layout.string != builtin.layout.string or not np.array_equal(
            family.codes, builtin.codes[index]):
        raise DeckmarkError(f"family {spec!r} is named {base} but its layout or codes differ from the built-in "
                            f"{base} Napa decodes", source=CONFIG_SOURCE, field="family")
    return family, (None if family.ncodes == builtin.ncodes else frozenset(int(i) for i in family.ids))


def napa_settings(config: DetectorConfig) -> dict[str, Any]:
    """``NapaDetector`` keyword arguments from a config, checked; DeckmarkErrors name the field."""
    if config.nthreads != 1:
        raise DeckmarkError(f"nthreads = {config.nthreads}; Napa runs on the calling thread only (it starts no "
                            f"threads), so expected 1", source=CONFIG_SOURCE, field="nthreads")
    if config.bits_corrected > 3:
        raise DeckmarkError(f"bits_corrected = {config.bits_corrected}; Napa corrects at most 3 bits",
                            source=CONFIG_SOURCE, field="bits_corrected")
    if config.decode_sharpening > 1.0:
        raise DeckmarkError(f"decode_sharpening = {config.decode_sharpening:g}; Napa's sharpening runs from 0 to 1",
                            source=CONFIG_SOURCE, field="decode_sharpening")
    family, _ = family_for(config.family)
    settings: dict[str, Any] = {"family": family.base_name, "max_hamming": config.bits_corrected,
                                "sharpening": config.decode_sharpening}
    for key, value in config.aruco_params_dict.items():
        where = f"aruco_params.{key}"
        if key not in NAPA_PARAMETERS:
            raise DeckmarkError(f"unknown Napa setting {key!r}; expected some of {', '.join(NAPA_PARAMETERS)} "
                                f"(its other settings are DetectorConfig fields: bits_corrected, decode_sharpening)",
                                source=CONFIG_SOURCE, field=where)
        low, high = NAPA_PARAMETERS[key]
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low or (
                high is not None and value > high):
            span = f"from {low} to {high}" if high is not None else f"of at least {low}"
            raise DeckmarkError(f"expected a whole number {span}, got {value!r}", source=CONFIG_SOURCE, field=where)
        settings[key] = int(value)
    return settings


class NapaDetector(FreedOnCollect):
    """Napa's ``NapaDetector`` for one family (needs ``pip install 'deckmark[napa]'``).

    Parameters
    ----------
    config : DetectorConfig
        ``detector="napa"``; see the module docstring for what each field does here.
    camera : CameraModel, optional
        For ``corner_refinement="edges"`` under lens distortion.
    """

    name = NAME
    package = PACKAGE
    licence = LICENCE
    extra = EXTRA
    families = NAPA_FAMILIES

    def __init__(self, config: DetectorConfig, *, camera: Any = None):
        self._detector = None
        self._lock = threading.Lock()
        settings = self.check_config(config)
        self.config = config
        self.camera = camera
        self.family, self._keep = family_for(config.family)
        self._width_at_border = self.family.layout.width_at_border
        self._refine = config.corner_refinement == "edges"
        module = _module()
        if settings["family"] not in module.families():
            raise DeckmarkError(f"the installed {PACKAGE} does not decode {settings['family']}; it decodes "
                                f"{', '.join(module.families())}", source=PACKAGE, field="family")
        try:
            self._detector = module.NapaDetector(**settings)
        except ValueError as exc:
            raise DeckmarkError(f"Napa refused the settings: {exc}", source=CONFIG_SOURCE,
                                field="aruco_params") from None
        if self._detector.max_hamming != config.bits_corrected:
            # Napa caps max_hamming at the family's own limit without saying so
            limit = self._detector.max_hamming
            self.close()
            raise DeckmarkError(f"bits_corrected = {config.bits_corrected}; Napa corrects at most {limit} bits of "
                                f"{settings['family']}", source=CONFIG_SOURCE, field="bits_corrected")

    @classmethod
    def from_config(cls, config: DetectorConfig, *, board: Any = None, camera: Any = None) -> "NapaDetector":
        # board: the registry passes every detector the same arguments; this one needs none
        return cls(config, camera=camera)

    @classmethod
    def check_family(cls, family: str) -> None:
        """Refuse (DeckmarkError naming ``family``) a family Napa cannot decode."""
        family_for(family)

    @classmethod
    def check_config(cls, config: DetectorConfig) -> dict[str, Any]:
        """The registry's early check; returns Napa's keyword arguments.

        The settings are checked without napa-vision; then a missing package is refused too, so
        that a scenario fails when its plan is built, not after its frames are rendered.
        """
        if config.detector != NAME:
            raise DeckmarkError(f"detector {config.detector!r} is not {NAME!r}", source=CONFIG_SOURCE,
                                field="detector")
        settings = napa_settings(config)
        if not optional.is_installed("napa_vision"):
            raise _missing()
        return settings

    def detect(self, image: np.ndarray) -> FrameDetections:
        """Detect tags in an 8-bit grayscale image (H, W); corners in OpenCV's pixel convention."""
        img = as_image_u8(image)
        with self._lock:
            if self._detector is None:
                raise DeckmarkError("the detector is closed", source="detector")
            t0 = time.perf_counter()
            out = []
            for obs in self._detector.detect(img):
                tag_id = int(obs.tag_id)
                if self._keep is not None and tag_id not in self._keep:
                    continue
                corners = np.asarray(obs.corners, dtype=float).reshape(4, 2)[_LIBAPRILTAG_ORDER] + NAPA_PIXEL_OFFSET
                H = homography_from_corners(corners, TAG_COORDS_APRILTAG)
                centre = H @ np.array([0.0, 0.0, 1.0])
                margin = float("nan") if obs.decision_margin is None else float(obs.decision_margin)
                hamming = -1 if obs.hamming is None else int(obs.hamming)
                out.append(Detection(self.family.base_name, tag_id, hamming, margin, corners,
                                     centre[:2] / centre[2], H))
            if self._refine:
                out = [refine_detection(img, d, self._width_at_border, camera=self.camera) for d in out]
            elapsed = time.perf_counter() - t0
        return FrameDetections(out, -1, -1, -1, elapsed, img.shape[1], img.shape[0])

    def close(self) -> None:
        """Free Napa's buffers (idempotent)."""
        with self._lock:
            if self._detector is not None:
                self._detector.close()
                self._detector = None

    def __repr__(self) -> str:
        return f"NapaDetector({self.config.family!r}, licence={LICENCE})"
