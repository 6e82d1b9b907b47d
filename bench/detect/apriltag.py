"""The AprilTag 3 detector (libapriltag 3.4.5 from the apriltag-python wheel) through ctypes.

Any :class:`~deckmark.families.family.Family` is handed to the real detector as an
``apriltag_family_t`` built in memory (:class:`~deckmark.families.libapriltag.CFamily`), so
custom families (tagCustom24h13, generated layouts, subsets) need no recompiling.

The struct layouts below are those of AprilTag C 3.4.5 (``apriltag.h``, ``apriltag_pose.h``,
``common/zarray.h``, ``common/image_types.h``, ``common/matd.h``); the field offsets are
checked at run time against the defaults ``apriltag_detector_create`` writes (a layout that
does not match stops with a clear error rather than writing into the wrong field).

Lifetimes: the detector owns one ``CFamily`` per family (libapriltag keeps its decode table
in the family's ``impl`` and frees it in ``apriltag_detector_destroy``); each frame's
``zarray`` of detections is copied into Python records and freed at once with
``apriltag_detections_destroy``, by a small compiled readout (``apriltag_frame``: one call
a frame) or, where no C compiler is at hand, by :meth:`AprilTagDetector._read` in Python.

Memory: every family's decode table is sized before the library builds it
(:func:`decode_table_bytes`) and a configuration whose table exceeds the limit
(:func:`decode_table_limit_bytes`: ``DetectorConfig.max_decode_table_mb``, else
``$DECKMARK_MAX_DECODE_TABLE_MB``, else 1024 MiB) is refused with the size and its formula.

The functions are bound privately (``CDLL[name]`` gives a fresh function object), so code
elsewhere that re-declares the shared handle's ``argtypes``/``restype`` cannot change them.
"""

from __future__ import annotations

import ctypes
import math
import os
import struct
import threading
import time
from types import SimpleNamespace
from typing import Sequence

import numpy as np

from deckmark.errors import DeckmarkError, MissingToolError
from deckmark.families.family import Family
from deckmark.families.libapriltag import CFamily, apriltag_family_t, load_library
from deckmark.families.registry import load_family
from deckmark.families.theory import ENTRY_BYTES as DECODE_ENTRY_BYTES
from deckmark.families.theory import MAX_BITS_CORRECTED, decode_table_bytes

from . import apriltag_frame
from .config import CONFIG_SOURCE, DetectorConfig
from .interface import Detection, FreedOnCollect, FrameDetections, as_image_u8, homography_from_corners
from .refine import refine_detection

# MAX_BITS_CORRECTED (3): apriltag.c quick_decode_init: "maxhamming beyond 3 not supported";
# in 3.4.5 it then returns without building the table, leaving family->impl NULL, and the
# detector silently decodes nothing for that family (checked in tests/test_detect_apriltag.py).
# DECODE_ENTRY_BYTES (16): sizeof(struct quick_decode_entry); both from families.theory.
# The decode-table limit (MiB): fixed, not a share of the memory free at the moment, so a
# configuration runs or is refused the same way on every machine; overridable per config
# (DetectorConfig.max_decode_table_mb) or per process (this environment variable).
DEFAULT_MAX_DECODE_TABLE_MB = 1024.0
MAX_DECODE_TABLE_ENV = "DECKMARK_MAX_DECODE_TABLE_MB"
# quick_decode_entry.id is a uint16_t and 65535 marks "no decode".
MAX_CODES = 65535
INT32_MAX = 2**31 - 1
# smallest image side (pixels, after decimation) handed to the library; see detect()
MIN_DECIMATED_SIDE_PX = 4
# libapriltag's image coordinates put the centre of pixel (i, j) at (i + 0.5, j + 0.5);
# Detection records use OpenCV's (centre at (i, j)): subtract this on the way out.
LIBAPRILTAG_PIXEL_OFFSET = 0.5


class zarray_t(ctypes.Structure):
    """``struct zarray`` (common/zarray.h)."""

    _fields_ = [("el_sz", ctypes.c_size_t), ("size", ctypes.c_int), ("alloc", ctypes.c_int),
                ("data", ctypes.c_void_p)]


class image_u8_t(ctypes.Structure):
    """``struct image_u8`` (common/image_types.h)."""

    _fields_ = [("width", ctypes.c_int32), ("height", ctypes.c_int32), ("stride", ctypes.c_int32),
                ("buf", ctypes.c_void_p)]


class matd_t(ctypes.Structure):
    """``matd_t`` (common/matd.h of 3.4.5): the sizes, then a pointer to the row-major doubles.

    Older releases held the doubles in a flexible array member; 3.4.5 holds a pointer (read
    back and checked against a known matrix in ``_check_layout``).
    """

    _fields_ = [("nrows", ctypes.c_uint), ("ncols", ctypes.c_uint), ("data", ctypes.POINTER(ctypes.c_double))]


class apriltag_quad_thresh_params(ctypes.Structure):
    _fields_ = [
        ("min_cluster_pixels", ctypes.c_int),
        ("max_nmaxima", ctypes.c_int),
        ("critical_rad", ctypes.c_float),
        ("cos_critical_rad", ctypes.c_float),
        ("max_line_fit_mse", ctypes.c_float),
        ("min_white_black_diff", ctypes.c_int),
        ("deglitch", ctypes.c_int),
    ]


class apriltag_detector_t(ctypes.Structure):
    """``struct apriltag_detector`` up to the fields Python touches (the library allocates it)."""

    _fields_ = [
        ("nthreads", ctypes.c_int),
        ("quad_decimate", ctypes.c_float),
        ("quad_sigma", ctypes.c_float),
        ("refine_edges", ctypes.c_int),
        ("decode_sharpening", ctypes.c_double),
        ("debug", ctypes.c_int),
        ("qtp", apriltag_quad_thresh_params),
        ("tp", ctypes.c_void_p),
        ("nedges", ctypes.c_uint32),
        ("nsegments", ctypes.c_uint32),
        ("nquads", ctypes.c_uint32),
        ("tag_families", ctypes.POINTER(zarray_t)),
        ("wp", ctypes.c_void_p),
    ]


class apriltag_detection_t(ctypes.Structure):
    _fields_ = [
        ("family", ctypes.POINTER(apriltag_family_t)),
        ("id", ctypes.c_int),
        ("hamming", ctypes.c_int),
        ("decision_margin", ctypes.c_float),
        ("H", ctypes.POINTER(matd_t)),
        ("c", ctypes.c_double * 2),
        ("p", (ctypes.c_double * 2) * 4),
    ]


class apriltag_detection_info_t(ctypes.Structure):
    _fields_ = [("det", ctypes.POINTER(apriltag_detection_t)), ("tagsize", ctypes.c_double),
                ("fx", ctypes.c_double), ("fy", ctypes.c_double), ("cx", ctypes.c_double),
                ("cy", ctypes.c_double)]


class apriltag_pose_t(ctypes.Structure):
    _fields_ = [("R", ctypes.POINTER(matd_t)), ("t", ctypes.POINTER(matd_t))]


_PTR = ctypes.sizeof(ctypes.c_void_p)
_perf_counter = time.perf_counter
_U8P = ctypes.POINTER(ctypes.c_uint8)
_U8 = np.dtype(np.uint8)

# -- the per-frame readout in Python (where apriltag_frame.c cannot be built) --------------------
# Right after apriltag_detector_detect has run over a frame, the caches hold the image, not
# Python: each distinct kind of operation (a ctypes call, a struct unpack, a numpy function)
# then costs microseconds the first time. The readout therefore uses few kinds, each once per
# frame or in a loop: ctypes types made once to copy C memory, struct to parse and pack it,
# one numpy array per frame, and per detection a record of views of it (detect_speed.py).
_MATD_DATA_OFFSET = matd_t.data.offset
_DET_SIZE = ctypes.sizeof(apriltag_detection_t)
_ZARRAY_SIZE_OFFSET = zarray_t.size.offset
_ZARRAY_DATA_OFFSET = zarray_t.data.offset
# readers of C memory at an address: .value (an int) or .raw (the bytes)
_INT_AT = ctypes.c_int.from_address
_POINTER_AT = ctypes.c_void_p.from_address
_DET_BYTES = ctypes.c_char * _DET_SIZE
_H_BYTES = ctypes.c_char * (9 * 8)
# image_u8_t: width, height, stride, buf (packed per frame and handed to C as a bytes buffer)
_IMAGE_U8 = struct.Struct("@iiiP")
# A detection's record, parsed whole: family pointer, id, hamming, decision_margin, H pointer,
# c[2], p[4][2] (native layout, padding as in C); then its homography's 9 doubles (row-major).
_D = apriltag_detection_t
_DET_RECORD = struct.Struct("@Piif" + "x" * (_D.H.offset - _D.decision_margin.offset - 4) + "P"
                            + "x" * (_D.c.offset - _D.H.offset - _PTR) + "10d")
_H_DOUBLES = struct.Struct("@9d")
# One row per detection out, [c (2), p (8), H (9)] in deckmark's pixel convention.
# libapriltag puts pixel centres at +0.5 (apriltag.c value_for_pixel, the decimation rescale);
# OpenCV's convention puts them at integers: c - 0.5, p - 0.5 and H' = S @ H with
# S = [[1, 0, -0.5], [0, 1, -0.5], [0, 0, 1]] (H maps tag coordinates to pixels), done in
# plain float arithmetic: cheaper, right after the C call, than a numpy product.
_ROW = struct.Struct("@19d")
_ROW_DTYPE = np.dtype([("c", np.float64, (2,)), ("p", np.float64, (4, 2)), ("H", np.float64, (3, 3))])
# apriltag_detector_t's per-frame counters nedges, nsegments, nquads (consecutive uint32_t)
_COUNTS_OFFSET = apriltag_detector_t.nedges.offset
# the struct formats must read what the ctypes declarations describe (both native layout)
if not (_D.p.offset == _D.c.offset + 16 and _DET_RECORD.size == _DET_SIZE == _D.p.offset + 64
        and _ROW.size == _ROW_DTYPE.itemsize
        and _IMAGE_U8.size == ctypes.sizeof(image_u8_t) and image_u8_t.buf.offset == _IMAGE_U8.size - _PTR
        and apriltag_detector_t.nsegments.offset == _COUNTS_OFFSET + 4
        and apriltag_detector_t.nquads.offset == _COUNTS_OFFSET + 8):  # pragma: no cover - a platform ABI
    raise ImportError("deckmark.bench.detect.apriltag: struct formats disagree with the ctypes layouts")

# the sizes and offsets apriltag_frame.c must have been compiled with (its deckmark_frame_layout)
_FRAME_LAYOUT = (ctypes.sizeof(zarray_t), zarray_t.size.offset, zarray_t.data.offset, ctypes.sizeof(matd_t),
                 matd_t.data.offset, _DET_SIZE, _D.id.offset, _D.hamming.offset, _D.decision_margin.offset,
                 _D.H.offset, _D.c.offset, _D.p.offset, ctypes.sizeof(image_u8_t), image_u8_t.buf.offset)

_LIB: SimpleNamespace | None = None
_DECLARE_LOCK = threading.Lock()


def _bind(cdll: ctypes.CDLL, name: str, restype, argtypes) -> ctypes._CFuncPtr:
    # CDLL[name] makes a new function object; CDLL.name is shared with every other user of
    # the cached handle, who may re-declare its types.
    fn = cdll[name]
    fn.restype = restype
    fn.argtypes = argtypes
    return fn


def _lib() -> SimpleNamespace:
    """libapriltag's detector and pose functions, declared privately; layouts checked once."""
    global _LIB
    if _LIB is not None:
        return _LIB
    with _DECLARE_LOCK:
        if _LIB is not None:
            return _LIB
        cdll = load_library()
        P = ctypes.POINTER
        lib = SimpleNamespace(
            apriltag_detector_create=_bind(cdll, "apriltag_detector_create", P(apriltag_detector_t), []),
            apriltag_detector_destroy=_bind(cdll, "apriltag_detector_destroy", None, [P(apriltag_detector_t)]),
            apriltag_detector_add_family_bits=_bind(cdll, "apriltag_detector_add_family_bits", None,
                                                    [P(apriltag_detector_t), P(apriltag_family_t), ctypes.c_int]),
            apriltag_detector_detect=_bind(cdll, "apriltag_detector_detect", P(zarray_t),
                                           [P(apriltag_detector_t), P(image_u8_t)]),
            apriltag_detections_destroy=_bind(cdll, "apriltag_detections_destroy", None, [P(zarray_t)]),
            # the per-frame path: addresses as plain ints, no pointer objects built or checked
            detect_raw=_bind(cdll, "apriltag_detector_detect", ctypes.c_void_p, [ctypes.c_void_p, ctypes.c_void_p]),
            destroy_raw=_bind(cdll, "apriltag_detections_destroy", None, [ctypes.c_void_p]),
            matd_create_data=_bind(cdll, "matd_create_data", P(matd_t), [ctypes.c_int, ctypes.c_int, P(ctypes.c_double)]),
            matd_destroy=_bind(cdll, "matd_destroy", None, [P(matd_t)]),
            estimate_tag_pose_orthogonal_iteration=_bind(
                cdll, "estimate_tag_pose_orthogonal_iteration", None,
                [P(apriltag_detection_info_t), P(ctypes.c_double), P(apriltag_pose_t), P(ctypes.c_double),
                 P(apriltag_pose_t), ctypes.c_int]),
            apriltag_to_image=_bind(cdll, "apriltag_to_image", P(image_u8_t), [P(apriltag_family_t), ctypes.c_int]),
            image_u8_destroy=_bind(cdll, "image_u8_destroy", None, [P(image_u8_t)]),
        )
        _check_layout(lib)
        _LIB = lib
    return lib


def _check_layout(lib: SimpleNamespace) -> None:
    # apriltag_detector_create writes known defaults (apriltag.c); reading them back at the
    # offsets declared above proves the layout before anything is written through it.
    td = lib.apriltag_detector_create()
    if not td:
        raise MissingToolError("apriltag_detector_create returned NULL", source="libapriltag")
    try:
        d = td.contents
        got = (d.nthreads, d.quad_decimate, d.quad_sigma, d.refine_edges, d.decode_sharpening, d.debug,
               d.qtp.min_cluster_pixels, d.qtp.max_nmaxima, round(d.qtp.cos_critical_rad, 6),
               d.qtp.max_line_fit_mse, d.qtp.min_white_black_diff, d.qtp.deglitch,
               d.tag_families.contents.el_sz if d.tag_families else None, d.tag_families.contents.size)
        want = (1, 2.0, 0.0, 1, 0.25, 0, 5, 10, round(math.cos(math.radians(10)), 6), 10.0, 5, 0,
                ctypes.sizeof(ctypes.c_void_p), 0)
        if got != want or not d.tp:
            raise MissingToolError(f"libapriltag's apriltag_detector_t does not match AprilTag 3.4.5's layout "
                                   f"(read {got}, expected {want}); install apriltag-python 3.4.5",
                                   source="libapriltag")
    finally:
        lib.apriltag_detector_destroy(td)
    probe = np.arange(1.0, 7.0)
    m = lib.matd_create_data(2, 3, probe.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
    try:
        back = _matd_to_numpy(m)
    finally:
        lib.matd_destroy(m)
    if back.shape != (2, 3) or not np.array_equal(back.ravel(), probe):
        raise MissingToolError("libapriltag's matd_t does not match AprilTag 3.4.5's layout; install "
                               "apriltag-python 3.4.5", source="libapriltag")


def _capacity_formula(nbits: int, bits_corrected: int) -> str:
    terms = ["1", f"{nbits}", f"{nbits}*{nbits - 1}", f"{nbits}*{nbits - 1}*{nbits - 2}"]
    return " + ".join(terms[:bits_corrected + 1])


def _mib(nbytes: int) -> str:
    x = nbytes / 2**20
    return f"{x:.0f}" if x >= 10 else f"{x:.2g}" if x < 0.1 else f"{x:.2f}"


def decode_table_limit_bytes(max_decode_table_mb: float | None = None) -> int:
    """The largest decode table a detector may build, bytes.

    ``max_decode_table_mb`` (MiB, 2**20 bytes) if given, else the environment variable
    ``DECKMARK_MAX_DECODE_TABLE_MB``, else :data:`DEFAULT_MAX_DECODE_TABLE_MB` (1024 MiB):
    a fixed limit, so that whether a configuration runs does not depend on what else the
    machine is doing. The thesis's own configuration needs 0.42 MiB.

    Raises
    ------
    DeckmarkError
        The environment variable is not a positive number.
    """
    if max_decode_table_mb is None:
        env = os.environ.get(MAX_DECODE_TABLE_ENV)
        if env is None or not env.strip():
            max_decode_table_mb = DEFAULT_MAX_DECODE_TABLE_MB
        else:
            try:
                max_decode_table_mb = float(env)
            except ValueError:
                max_decode_table_mb = math.nan
            if not math.isfinite(max_decode_table_mb) or max_decode_table_mb <= 0:
                raise DeckmarkError(f"expected a positive number of MiB (2**20 bytes), got {env!r}",
                                    source="environment", field=MAX_DECODE_TABLE_ENV)
    return int(float(max_decode_table_mb) * 2**20)


def check_bits_corrected(family: Family, bits_corrected: int, *, max_table_bytes: int | None = None) -> int:
    """Validate ``bits_corrected`` for ``family`` against libapriltag's limits; returns the table size.

    Nothing is allocated: the size comes from :func:`decode_table_bytes`.

    Parameters
    ----------
    family : Family
    bits_corrected : int
    max_table_bytes : int, optional
        Refuse a larger decode table (default :func:`decode_table_limit_bytes`: 1024 MiB
        unless ``DECKMARK_MAX_DECODE_TABLE_MB`` says otherwise).

    Raises
    ------
    DeckmarkError
        Above the library's limit of 3 (it would accept the family and never decode it), a
        table whose slot count overflows the library's ``int``, or one larger than the limit.
    """
    if isinstance(bits_corrected, bool) or not isinstance(bits_corrected, (int, np.integer)) or bits_corrected < 0:
        raise DeckmarkError(f"expected a whole number from 0 to {MAX_BITS_CORRECTED}, got {bits_corrected!r}",
                            source=CONFIG_SOURCE, field="bits_corrected")
    if bits_corrected > MAX_BITS_CORRECTED:
        raise DeckmarkError(f"bits_corrected = {bits_corrected} for {family.name}; libapriltag 3.4.5 corrects at "
                            f"most {MAX_BITS_CORRECTED} bits (above that it accepts the family but never decodes "
                            f"it)", source=CONFIG_SOURCE, field="bits_corrected")
    if family.ncodes == 0:
        raise DeckmarkError(f"family {family.name} has no codes", source=family.name, field="codes")
    if family.ncodes > MAX_CODES:
        raise DeckmarkError(f"family {family.name} has {family.ncodes} codes; libapriltag decodes at most "
                            f"{MAX_CODES} (16-bit ids)", source=family.name, field="codes")
    k = int(bits_corrected)
    nbytes = decode_table_bytes(family.ncodes, family.nbits, k)
    slots = nbytes // DECODE_ENTRY_BYTES
    subset = f"'{family.base_name}[0-3]'"
    if slots > INT32_MAX:
        raise DeckmarkError(f"bits_corrected = {bits_corrected} for {family.name} ({family.ncodes} codes of "
                            f"{family.nbits} bits) needs {slots} decode-table slots, beyond libapriltag's int "
                            f"({INT32_MAX}); lower bits_corrected or use a subset, e.g. {subset}",
                            source=CONFIG_SOURCE, field="bits_corrected")
    limit = decode_table_limit_bytes() if max_table_bytes is None else int(max_table_bytes)
    if nbytes > limit:
        small = decode_table_bytes(min(4, family.ncodes), family.nbits, k)
        thesis = ", the thesis's configuration" if family.base_name == "tagCustom48h12" and k == 2 else ""
        raise DeckmarkError(
            f"bits_corrected = {k} for {family.name} ({family.ncodes} codes of {family.nbits} bits) builds a "
            f"decode table of {_mib(nbytes)} MiB ({nbytes / 1e9:.2f} GB): 3 slots x {DECODE_ENTRY_BYTES} "
            f"bytes x {family.ncodes} codes x ({_capacity_formula(family.nbits, k)}) = {nbytes} bytes "
            f"(libapriltag 3.4.5 quick_decode_init), above the limit of {_mib(limit)} MiB "
            f"(max_decode_table_mb, or ${MAX_DECODE_TABLE_ENV}; default {DEFAULT_MAX_DECODE_TABLE_MB:.0f}); lower "
            f"bits_corrected, load only the printed codes (e.g. {subset}: {_mib(small)} MiB{thesis}) or "
            f"raise max_decode_table_mb", source=CONFIG_SOURCE, field="bits_corrected")
    return nbytes


def check_config(config: DetectorConfig, *, max_decode_table_bytes: int | None = None) -> int:
    """Check an ``apriltag`` config without building anything; returns its decode-table bytes.

    For planners (a sweep can refuse a configuration before it renders a frame). Raises the
    DeckmarkError :class:`AprilTagDetector` would raise for the family or ``bits_corrected``.
    """
    if config.detector != "apriltag":
        raise DeckmarkError(f"detector {config.detector!r} is not 'apriltag'", source=CONFIG_SOURCE,
                            field="detector")
    if max_decode_table_bytes is None and config.max_decode_table_mb is not None:
        max_decode_table_bytes = decode_table_limit_bytes(config.max_decode_table_mb)
    return check_bits_corrected(load_family(config.family), config.bits_corrected,
                                max_table_bytes=max_decode_table_bytes)


def _matd_to_numpy(m: "ctypes._Pointer[matd_t]") -> np.ndarray:
    c = m.contents
    rows, cols = int(c.nrows), int(c.ncols)
    return np.ctypeslib.as_array(c.data, shape=(rows * cols,)).reshape(rows, cols).copy()


def tag_pose_orthogonal_iteration(corners_px: np.ndarray, tagsize_m: float, fx: float, fy: float, cx: float,
                                  cy: float, *, n_iters: int = 50) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """libapriltag's own tag pose: homography start, orthogonal iteration, and the second minimum.

    Parameters
    ----------
    corners_px : ndarray (4, 2)
        Undistorted corners in libapriltag's order (tag coordinates (-1, 1), (1, 1), (1, -1),
        (-1, -1); tag frame x right, y down, z into the tag).
    tagsize_m : float
        Side at the black/white border, metres.
    fx, fy, cx, cy : float
        Pinhole intrinsics, pixels.

    Returns
    -------
    list of (R (3, 3), t (3,) metres, object-space error)
        One or two solutions (``estimate_tag_pose_orthogonal_iteration``), T_cam_tag = [R | t];
        the first is the one refined from the homography estimate.
    """
    lib = _lib()
    corners = np.asarray(corners_px, dtype=float).reshape(4, 2)
    H = homography_from_corners(corners)
    h_data = np.ascontiguousarray(H.ravel())
    det = apriltag_detection_t()
    det.H = lib.matd_create_data(3, 3, h_data.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
    for i in range(4):
        det.p[i][0], det.p[i][1] = corners[i]
    det.c[0], det.c[1] = corners.mean(axis=0)
    info = apriltag_detection_info_t(det=ctypes.pointer(det), tagsize=float(tagsize_m), fx=float(fx), fy=float(fy),
                                     cx=float(cx), cy=float(cy))
    err1, err2 = ctypes.c_double(), ctypes.c_double()
    pose1, pose2 = apriltag_pose_t(), apriltag_pose_t()
    out = []
    try:
        lib.estimate_tag_pose_orthogonal_iteration(ctypes.byref(info), ctypes.byref(err1), ctypes.byref(pose1),
                                                   ctypes.byref(err2), ctypes.byref(pose2), int(n_iters))
        for pose, err in ((pose1, err1), (pose2, err2)):
            if pose.R and pose.t:
                out.append((_matd_to_numpy(pose.R), _matd_to_numpy(pose.t).reshape(3), float(err.value)))
    finally:
        for pose in (pose1, pose2):
            if pose.R:
                lib.matd_destroy(pose.R)
            if pose.t:
                lib.matd_destroy(pose.t)
        lib.matd_destroy(det.H)
    return out


def family_image(family: Family, tag_id: int) -> np.ndarray:
    """libapriltag's own rendering of one tag (``apriltag_to_image``), one pixel a cell.

    The reference for the library's orientation: this is what its decoder reads as ``tag_id``.
    """
    lib = _lib()
    cfam = CFamily(family)
    index = family.index_of(tag_id)
    im = lib.apriltag_to_image(cfam.ptr, index)
    try:
        c = im.contents
        buf = np.ctypeslib.as_array(ctypes.cast(c.buf, _U8P), shape=(c.height, c.stride))
        return buf[:, : c.width].copy()
    finally:
        lib.image_u8_destroy(im)


class AprilTagDetector(FreedOnCollect):
    """libapriltag's detector for one or more families.

    Parameters
    ----------
    families : Family or sequence of Family
    bits_corrected : int or sequence of int
        Per family (one value for all, or one each); at most 3 (the library's limit).
    quad_decimate, quad_sigma, refine_edges, decode_sharpening, nthreads
        ``apriltag_detector_t`` fields.
    min_cluster_pixels, max_nmaxima, critical_angle_deg, max_line_fit_mse, min_white_black_diff, deglitch
        ``apriltag_quad_thresh_params`` fields (the library keeps the cosine of the angle).
    corner_refinement : {"none", "edges"}
        See :class:`~deckmark.bench.detect.DetectorConfig`.
    camera : CameraModel, optional
        Lets the ``"edges"`` refinement undistort the sides before fitting them.
    max_decode_table_bytes : int, optional
        Refuse decode tables larger than this (default: ``config.max_decode_table_mb``, else
        :func:`decode_table_limit_bytes`).
    config : DetectorConfig, optional
        Kept as ``self.config`` (``from_config`` sets it).
    readout : {"auto", "c", "python"}, optional
        How each frame's detections are copied out (default ``$DECKMARK_APRILTAG_READOUT``,
        else ``"auto"``): see :mod:`deckmark.bench.detect.apriltag_frame`. The same records either
        way; ``self.readout`` says which one runs.
    """

    def __init__(self, families: Family | Sequence[Family], *, bits_corrected: int | Sequence[int] = 2,
                 quad_decimate: float = 2.0, quad_sigma: float = 0.0, refine_edges: bool = True,
                 decode_sharpening: float = 0.25, nthreads: int = 1, min_cluster_pixels: int = 5,
                 max_nmaxima: int = 10, critical_angle_deg: float = 10.0,
                 max_line_fit_mse: float = 10.0, min_white_black_diff: int = 5, deglitch: bool = False,
                 corner_refinement: str = "none", camera=None, max_decode_table_bytes: int | None = None,
                 config: DetectorConfig | None = None, readout: str | None = None):
        self._td = None
        self._reader = None
        self._cfamilies: list[CFamily] = []
        readout = apriltag_frame.readout_mode(readout)
        fams = [families] if isinstance(families, Family) else list(families)
        if not fams or not all(isinstance(f, Family) for f in fams):
            raise DeckmarkError("expected one or more Family objects (deckmark.families.registry.load_family)",
                                source=CONFIG_SOURCE, field="family")
        bits = [bits_corrected] * len(fams) if isinstance(bits_corrected, (int, np.integer)) else list(bits_corrected)
        if len(bits) != len(fams):
            raise DeckmarkError(f"{len(bits)} bits_corrected values for {len(fams)} families; expected one each",
                                source=CONFIG_SOURCE, field="bits_corrected")
        self.config = config or DetectorConfig(
            detector="apriltag", family=fams[0].name, bits_corrected=int(bits[0]), quad_decimate=quad_decimate,
            quad_sigma=quad_sigma, refine_edges=refine_edges, decode_sharpening=decode_sharpening,
            nthreads=nthreads, min_cluster_pixels=min_cluster_pixels, max_nmaxima=max_nmaxima,
            critical_angle_deg=critical_angle_deg, max_line_fit_mse=max_line_fit_mse,
            min_white_black_diff=min_white_black_diff, deglitch=deglitch, corner_refinement=corner_refinement)
        c = self.config
        if max_decode_table_bytes is None and c.max_decode_table_mb is not None:
            max_decode_table_bytes = decode_table_limit_bytes(c.max_decode_table_mb)
        # Everything is validated before the library allocates anything.
        self.decode_table_bytes = [check_bits_corrected(f, b, max_table_bytes=max_decode_table_bytes)
                                   for f, b in zip(fams, bits)]
        lib = _lib()
        self._lib = lib
        self.camera = camera
        self._lock = threading.Lock()
        self.families = fams
        self.bits_corrected = [int(b) for b in bits]
        self._detect = lib.detect_raw
        self._destroy = lib.destroy_raw
        # images that need no checking or copying: 8-bit, C-contiguous, large enough
        self._min_side_px = max(8.0, MIN_DECIMATED_SIDE_PX * max(1.0, c.quad_decimate))
        # apriltag_detector_detect blurs the undecimated input in place: work on a copy then
        self._copy_input = c.quad_sigma != 0.0 and c.quad_decimate <= 1.0
        self._refine_edges = c.corner_refinement == "edges"
        td = lib.apriltag_detector_create()
        if not td:
            raise MissingToolError("apriltag_detector_create returned NULL", source="libapriltag")
        self._td = td
        self._td_addr = ctypes.addressof(td.contents)
        # nedges, nsegments, nquads read in place (valid while the detector lives)
        self._counts = (ctypes.c_uint32 * 3).from_address(self._td_addr + _COUNTS_OFFSET)
        d = td.contents
        d.nthreads = c.nthreads
        d.quad_decimate = c.quad_decimate
        d.quad_sigma = c.quad_sigma
        d.refine_edges = int(c.refine_edges)
        d.decode_sharpening = c.decode_sharpening
        d.debug = 0
        d.qtp.min_cluster_pixels = c.min_cluster_pixels
        d.qtp.max_nmaxima = c.max_nmaxima
        d.qtp.critical_rad = math.radians(c.critical_angle_deg)
        d.qtp.cos_critical_rad = math.cos(math.radians(c.critical_angle_deg))
        d.qtp.max_line_fit_mse = c.max_line_fit_mse
        d.qtp.min_white_black_diff = c.min_white_black_diff
        d.qtp.deglitch = int(c.deglitch)
        # index in libapriltag's codes -> printed id, per family struct address
        self._ids: dict[int, tuple[str, list[int]]] = {}
        self._width_at_border = {f.base_name: f.layout.width_at_border for f in fams}
        try:
            for fam, b in zip(fams, self.bits_corrected):
                cfam = CFamily(fam)
                lib.apriltag_detector_add_family_bits(td, cfam.ptr, b)
                self._cfamilies.append(cfam)
                if not cfam.ptr.contents.impl:
                    raise DeckmarkError(f"libapriltag built no decode table for {fam.name} at bits_corrected = {b} "
                                        f"(out of memory?)", source=CONFIG_SOURCE, field="bits_corrected")
                self._ids[ctypes.addressof(cfam.ptr.contents)] = (fam.base_name, [int(i) for i in fam.ids])
            self.readout = "python"
            if readout != "python":
                try:
                    frame_lib = apriltag_frame.load(_FRAME_LAYOUT)
                except MissingToolError as e:
                    if readout == "c":
                        raise
                    apriltag_frame.warn_fallback(e)
                else:
                    self._reader = apriltag_frame.FrameReader(
                        frame_lib, ctypes.cast(lib.detect_raw, ctypes.c_void_p).value,
                        ctypes.cast(lib.destroy_raw, ctypes.c_void_p).value, self._td_addr, _COUNTS_OFFSET,
                        [(address, name, ids) for address, (name, ids) in self._ids.items()])
                    self.readout = "c"
        except BaseException:
            self.close()
            raise

    @classmethod
    def from_config(cls, config: DetectorConfig, *, board=None, camera=None,
                    max_decode_table_bytes: int | None = None, readout: str | None = None) -> "AprilTagDetector":
        # board: the registry passes every detector the same arguments; an AprilTag detector needs none
        if config.detector != "apriltag":
            raise DeckmarkError(f"detector {config.detector!r} is not 'apriltag'", source=CONFIG_SOURCE,
                                field="detector")
        family = load_family(config.family)
        return cls(family, bits_corrected=config.bits_corrected, camera=camera,
                   max_decode_table_bytes=max_decode_table_bytes, config=config, readout=readout)

    @classmethod
    def check_config(cls, config: DetectorConfig) -> int:
        """The registry's early check: :func:`check_config` (returns the decode-table bytes)."""
        return check_config(config)

    # -- detection --------------------------------------------------------------------------
    def detect(self, image: np.ndarray) -> FrameDetections:
        """Detect tags in an 8-bit grayscale image (H, W).

        A C-contiguous uint8 array is handed to the library as it is; anything else goes
        through :func:`~deckmark.bench.detect.as_image_u8` (checked, made contiguous).
        """
        # The checks cost microseconds with cold caches, so the common case is tested with the
        # fewest operations: a 2-D uint8 array large enough, whose buffer ctypes can take as it
        # is (from_buffer refuses a read-only or non-C-contiguous one).
        buf = None
        if type(image) is np.ndarray and image.dtype is _U8 and image.ndim == 2 and not self._copy_input:
            h, w = image.shape
            if h >= self._min_side_px and w >= self._min_side_px:
                try:
                    buf = ctypes.addressof(ctypes.c_char.from_buffer(image))
                except (TypeError, ValueError):
                    pass
        if buf is None:
            img = self._checked_image(image)
            if self._copy_input:
                img = img.copy()
            h, w = img.shape
            try:
                buf = ctypes.addressof(ctypes.c_char.from_buffer(img))
            except (TypeError, ValueError):  # a read-only array: the library only reads it
                buf = img.__array_interface__["data"][0]
        else:
            img = image
        with self._lock:
            if self._td is None:
                raise DeckmarkError("the detector is closed", source="detector")
            t0 = _perf_counter()
            if self._reader is not None:
                detections, nquads, nedges, nsegments = self._reader.read(w, h, buf)
            else:
                # image_u8_t packed into a bytes object: the library reads it during the call only
                za = self._detect(self._td_addr, _IMAGE_U8.pack(w, h, w, buf))
                if not za:
                    raise MissingToolError("apriltag_detector_detect returned NULL", source="libapriltag")
                try:
                    detections = self._read(za)
                finally:
                    self._destroy(za)
                nedges, nsegments, nquads = self._counts
            if self._refine_edges:
                detections = [refine_detection(img, d, self._width_at_border[d.family], camera=self.camera)
                              for d in detections]
            elapsed = _perf_counter() - t0
        return FrameDetections(detections, nquads, nedges, nsegments, elapsed, w, h)

    def _checked_image(self, image) -> np.ndarray:
        img = as_image_u8(image)
        if min(img.shape) < MIN_DECIMATED_SIDE_PX * max(1.0, self.config.quad_decimate):
            # libapriltag 3.4.5 crashes (segmentation fault) on a decimated image 2 pixels high
            raise DeckmarkError(f"image of {img.shape[1]}x{img.shape[0]} pixels is too small for quad_decimate = "
                                f"{self.config.quad_decimate:g}; expected at least {MIN_DECIMATED_SIDE_PX} pixels on "
                                f"each side after decimation", source="image", field="image")
        return img

    def _read(self, za: int) -> list[Detection]:
        """Copy the zarray of detections at address ``za`` into Detection records.

        Per detection: its record and its homography's 9 doubles, each read once through a
        ctypes type made in advance, parsed by one struct and moved to OpenCV's pixel centres
        (``_ROW``); per frame one numpy array of [c, p, H] rows, which the records view.
        """
        n = _INT_AT(za + _ZARRAY_SIZE_OFFSET).value
        if n == 0:
            return []
        unpack_record, unpack_h, pack_row = _DET_RECORD.unpack, _H_DOUBLES.unpack, _ROW.pack
        o = LIBAPRILTAG_PIXEL_OFFSET
        metas, rows = [], []
        for address in (ctypes.c_void_p * n).from_address(_POINTER_AT(za + _ZARRAY_DATA_OFFSET).value):
            family, index, hamming, margin, h_ptr, c0, c1, x0, y0, x1, y1, x2, y2, x3, y3 = unpack_record(
                _DET_BYTES.from_address(address).raw)
            metas.append((family, index, hamming, margin))
            h0, h1, h2, h3, h4, h5, h6, h7, h8 = unpack_h(
                _H_BYTES.from_address(_POINTER_AT(h_ptr + _MATD_DATA_OFFSET).value).raw)
            # c - o, p - o, H' = S @ H (see _ROW)
            rows.append(pack_row(c0 - o, c1 - o, x0 - o, y0 - o, x1 - o, y1 - o, x2 - o, y2 - o, x3 - o, y3 - o,
                                 h0 - o * h6, h1 - o * h7, h2 - o * h8, h3 - o * h6, h4 - o * h7, h5 - o * h8,
                                 h6, h7, h8))
        v = np.frombuffer(bytearray(b"".join(rows)), _ROW_DTYPE)
        centres, corners, hs = v["c"], v["p"], v["H"]
        ids_of = self._ids
        out = []
        for k, (family, index, hamming, margin) in enumerate(metas):
            name, ids = ids_of[family]
            out.append(Detection(name, ids[index], hamming, margin, corners[k], centres[k], hs[k]))
        return out

    # -- lifetime ---------------------------------------------------------------------------
    def close(self) -> None:
        """Free the detector and its decode tables (idempotent)."""
        lock = getattr(self, "_lock", None)
        if lock is None:
            self._td = None
            return
        with lock:
            if self._td is not None:
                if self._reader is not None:
                    self._reader.close()
                    self._reader = None
                self._lib.apriltag_detector_destroy(self._td)
                self._td = None
            self._cfamilies = []

    def __repr__(self) -> str:
        names = ", ".join(f.name for f in self.families) if hasattr(self, "families") else "?"
        return f"AprilTagDetector({names}, bits_corrected={getattr(self, 'bits_corrected', '?')})"
