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
``apriltag_detections_destroy``.
"""

from __future__ import annotations

import ctypes
import math
import struct
import threading
import time
from typing import Sequence

import numpy as np

from deckmark.errors import DeckmarkError, MissingToolError
from deckmark.families.family import Family, load_family
from deckmark.families.libapriltag import CFamily, apriltag_family_t, load_library

from .detect import (CONFIG_SOURCE, Detection, DetectorConfig, FrameDetections, as_image_u8, homography_from_corners,
                     refine_detection)

# apriltag.c quick_decode_init: "maxhamming beyond 3 not supported"; in 3.4.5 it then returns
# without building the table, leaving family->impl NULL, and the detector silently decodes
# nothing for that family (checked in tests/test_detect_apriltag.py).
MAX_BITS_CORRECTED = 3
# struct quick_decode_entry {uint64_t rcode; uint16_t id; uint8_t hamming; uint8_t rotation;}
# padded to 16 bytes; the table holds 3 entries per slot of capacity (apriltag.c).
DECODE_ENTRY_BYTES = 16
# quick_decode_entry.id is a uint16_t and 65535 marks "no decode".
MAX_CODES = 65535
INT32_MAX = 2**31 - 1
# smallest image side (pixels, after decimation) handed to the library; see detect()
MIN_DECIMATED_SIDE_PX = 4
# libapriltag's image coordinates put the centre of pixel (i, j) at (i + 0.5, j + 0.5);
# Detection records use OpenCV's (centre at (i, j)): subtract this on the way out.
LIBAPRILTAG_PIXEL_OFFSET = 0.5
_TO_PIXEL_CENTRES = np.array([[1.0, 0.0, -LIBAPRILTAG_PIXEL_OFFSET], [0.0, 1.0, -LIBAPRILTAG_PIXEL_OFFSET],
                              [0.0, 0.0, 1.0]])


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
_U8P = ctypes.POINTER(ctypes.c_uint8)
# numpy views of apriltag_detection_t and matd_t, offsets taken from the ctypes structs
_DET_DTYPE = np.dtype({
    "names": ["family", "id", "hamming", "decision_margin", "H", "c", "p"],
    "formats": [np.uintp, np.int32, np.int32, np.float32, np.uintp, (np.float64, (2,)), (np.float64, (4, 2))],
    "offsets": [getattr(apriltag_detection_t, f).offset for f in ("family", "id", "hamming", "decision_margin", "H",
                                                                  "c", "p")],
    "itemsize": ctypes.sizeof(apriltag_detection_t)})
_MATD_DATA_OFFSET = matd_t.data.offset
_DET_SIZE = ctypes.sizeof(apriltag_detection_t)
# c[2] then p[4][2] are contiguous doubles; their index among the record's 8-byte words
_C_WORD = apriltag_detection_t.c.offset // 8
_C_OFFSET = apriltag_detection_t.c.offset
# libapriltag puts pixel centres at +0.5 (apriltag.c value_for_pixel, the decimation rescale);
# deckmark's convention (OpenCV's) puts them at integers. On [c, p, H (row-major)] that is
# c - 0.5, p - 0.5 and H' = S @ H with S = [[1, 0, -0.5], [0, 1, -0.5], [0, 0, 1]]: one
# affine map, v' = v @ _READOUT_M + _READOUT_B.
_READOUT_M = np.eye(19)
_READOUT_B = np.zeros(19)
_READOUT_B[:10] = -LIBAPRILTAG_PIXEL_OFFSET
for _row in (0, 1):
    for _col in range(3):
        _READOUT_M[10 + 6 + _col, 10 + 3 * _row + _col] = -LIBAPRILTAG_PIXEL_OFFSET
# family pointer, id, hamming, decision_margin, H pointer (native layout, padding as in C)
_DET_STRUCT = struct.Struct("@Piif" + "x" * (apriltag_detection_t.H.offset - apriltag_detection_t.decision_margin.offset - 4)
                            + "P" + "x" * (_DET_SIZE - apriltag_detection_t.H.offset - _PTR))
assert apriltag_detection_t.p.offset == apriltag_detection_t.c.offset + 16 and _DET_SIZE % 8 == 0

_DECLARED = False
_DECLARE_LOCK = threading.Lock()


def _lib() -> ctypes.CDLL:
    """libapriltag with the detector and pose functions declared, layouts checked once."""
    global _DECLARED
    lib = load_library()
    if _DECLARED:
        return lib
    with _DECLARE_LOCK:
        if _DECLARED:
            return lib
        P = ctypes.POINTER
        lib.apriltag_detector_create.restype = P(apriltag_detector_t)
        lib.apriltag_detector_create.argtypes = []
        lib.apriltag_detector_destroy.restype = None
        lib.apriltag_detector_destroy.argtypes = [P(apriltag_detector_t)]
        lib.apriltag_detector_add_family_bits.restype = None
        lib.apriltag_detector_add_family_bits.argtypes = [P(apriltag_detector_t), P(apriltag_family_t), ctypes.c_int]
        lib.apriltag_detector_detect.restype = P(zarray_t)
        lib.apriltag_detector_detect.argtypes = [P(apriltag_detector_t), P(image_u8_t)]
        lib.apriltag_detections_destroy.restype = None
        lib.apriltag_detections_destroy.argtypes = [P(zarray_t)]
        lib.matd_create_data.restype = P(matd_t)
        lib.matd_create_data.argtypes = [ctypes.c_int, ctypes.c_int, P(ctypes.c_double)]
        lib.matd_destroy.restype = None
        lib.matd_destroy.argtypes = [P(matd_t)]
        lib.estimate_tag_pose_orthogonal_iteration.restype = None
        lib.estimate_tag_pose_orthogonal_iteration.argtypes = [
            P(apriltag_detection_info_t), P(ctypes.c_double), P(apriltag_pose_t), P(ctypes.c_double),
            P(apriltag_pose_t), ctypes.c_int]
        lib.apriltag_to_image.restype = P(image_u8_t)
        lib.apriltag_to_image.argtypes = [P(apriltag_family_t), ctypes.c_int]
        lib.image_u8_destroy.restype = None
        lib.image_u8_destroy.argtypes = [P(image_u8_t)]
        _check_layout(lib)
        _DECLARED = True
    return lib


def _check_layout(lib: ctypes.CDLL) -> None:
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


def decode_table_bytes(ncodes: int, nbits: int, bits_corrected: int) -> int:
    """Bytes libapriltag 3.4.5 allocates for one family's decode table.

    Follows ``quick_decode_init``: capacity ncodes * (1 + nbits + nbits(nbits-1) +
    nbits(nbits-1)(nbits-2)) up to the level corrected, three slots per entry of capacity,
    16 bytes a slot. tagCustom48h12 (42211 codes, 48 bits) at 2 bits: 4.67e9 bytes.
    """
    capacity = ncodes
    if bits_corrected >= 1:
        capacity += ncodes * nbits
    if bits_corrected >= 2:
        capacity += ncodes * nbits * (nbits - 1)
    if bits_corrected >= 3:
        capacity += ncodes * nbits * (nbits - 1) * (nbits - 2)
    return 3 * capacity * DECODE_ENTRY_BYTES


def default_decode_table_limit_bytes() -> int:
    """Half the memory available now: a table larger than that would push the machine into swap."""
    try:
        import psutil

        return int(psutil.virtual_memory().available // 2)
    except Exception:  # pragma: no cover - psutil is a dependency
        return 4 * 2**30


def check_bits_corrected(family: Family, bits_corrected: int, *, max_table_bytes: int | None = None) -> int:
    """Validate ``bits_corrected`` for ``family`` against libapriltag's limits; returns the table size.

    Raises
    ------
    DeckmarkError
        Above the library's limit of 3 (it would accept the family and never decode it), a
        table whose slot count overflows the library's ``int``, or one larger than
        ``max_table_bytes`` (default: half the available memory).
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
    nbytes = decode_table_bytes(family.ncodes, family.nbits, int(bits_corrected))
    slots = nbytes // DECODE_ENTRY_BYTES
    if slots > INT32_MAX:
        raise DeckmarkError(f"bits_corrected = {bits_corrected} for {family.name} ({family.ncodes} codes of "
                            f"{family.nbits} bits) needs {slots} decode-table slots, beyond libapriltag's int "
                            f"({INT32_MAX}); lower bits_corrected or use a subset, e.g. "
                            f"'{family.base_name}[0-3]'", source=CONFIG_SOURCE, field="bits_corrected")
    limit = default_decode_table_limit_bytes() if max_table_bytes is None else int(max_table_bytes)
    if nbytes > limit:
        raise DeckmarkError(f"bits_corrected = {bits_corrected} for {family.name} ({family.ncodes} codes of "
                            f"{family.nbits} bits) builds a {nbytes / 1e9:.2f} GB decode table, above the "
                            f"limit of {limit / 1e9:.2f} GB; lower bits_corrected, use a subset (e.g. "
                            f"'{family.base_name}[0-3]') or raise max_decode_table_bytes",
                            source=CONFIG_SOURCE, field="bits_corrected")
    return nbytes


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


class AprilTagDetector:
    """libapriltag's detector for one or more families.

    Parameters
    ----------
    families : Family or sequence of Family
    bits_corrected : int or sequence of int
        Per family (one value for all, or one each); at most 3 (the library's limit).
    quad_decimate, quad_sigma, refine_edges, decode_sharpening, nthreads
        ``apriltag_detector_t`` fields.
    min_cluster_pixels, max_nmaxima, critical_angle_rad, max_line_fit_mse, min_white_black_diff, deglitch
        ``apriltag_quad_thresh_params`` fields (the library keeps the cosine of the angle).
    corner_refinement : {"none", "edges"}
        See :class:`~deckmark.bench.detect.DetectorConfig`.
    camera : CameraModel, optional
        Lets the ``"edges"`` refinement undistort the sides before fitting them.
    max_decode_table_bytes : int, optional
        Refuse decode tables larger than this (default: half the available memory).
    config : DetectorConfig, optional
        Kept as ``self.config`` (``from_config`` sets it).
    """

    def __init__(self, families: Family | Sequence[Family], *, bits_corrected: int | Sequence[int] = 2,
                 quad_decimate: float = 2.0, quad_sigma: float = 0.0, refine_edges: bool = True,
                 decode_sharpening: float = 0.25, nthreads: int = 1, min_cluster_pixels: int = 5,
                 max_nmaxima: int = 10, critical_angle_rad: float = math.radians(10.0),
                 max_line_fit_mse: float = 10.0, min_white_black_diff: int = 5, deglitch: bool = False,
                 corner_refinement: str = "none", camera=None, max_decode_table_bytes: int | None = None,
                 config: DetectorConfig | None = None):
        self._td = None
        self._cfamilies: list[CFamily] = []
        fams = [families] if isinstance(families, Family) else list(families)
        if not fams or not all(isinstance(f, Family) for f in fams):
            raise DeckmarkError("expected one or more Family objects (deckmark.families.family.load_family)",
                                source=CONFIG_SOURCE, field="family")
        bits = [bits_corrected] * len(fams) if isinstance(bits_corrected, (int, np.integer)) else list(bits_corrected)
        if len(bits) != len(fams):
            raise DeckmarkError(f"{len(bits)} bits_corrected values for {len(fams)} families; expected one each",
                                source=CONFIG_SOURCE, field="bits_corrected")
        self.config = config or DetectorConfig(
            detector="apriltag", family=fams[0].name, bits_corrected=int(bits[0]), quad_decimate=quad_decimate,
            quad_sigma=quad_sigma, refine_edges=refine_edges, decode_sharpening=decode_sharpening,
            nthreads=nthreads, min_cluster_pixels=min_cluster_pixels, max_nmaxima=max_nmaxima,
            critical_angle_rad=critical_angle_rad, max_line_fit_mse=max_line_fit_mse,
            min_white_black_diff=min_white_black_diff, deglitch=deglitch, corner_refinement=corner_refinement)
        c = self.config
        # Everything is validated before the library allocates anything.
        self.decode_table_bytes = [check_bits_corrected(f, b, max_table_bytes=max_decode_table_bytes)
                                   for f, b in zip(fams, bits)]
        lib = _lib()
        self._lib = lib
        self.camera = camera
        self._lock = threading.Lock()
        self.families = fams
        self.bits_corrected = [int(b) for b in bits]
        self._im = image_u8_t(0, 0, 0, None)
        self._im_ref = ctypes.pointer(self._im)
        self._detect = lib.apriltag_detector_detect
        self._destroy = lib.apriltag_detections_destroy
        td = lib.apriltag_detector_create()
        if not td:
            raise MissingToolError("apriltag_detector_create returned NULL", source="libapriltag")
        self._td = td
        d = td.contents
        d.nthreads = c.nthreads
        d.quad_decimate = c.quad_decimate
        d.quad_sigma = c.quad_sigma
        d.refine_edges = int(c.refine_edges)
        d.decode_sharpening = c.decode_sharpening
        d.debug = 0
        d.qtp.min_cluster_pixels = c.min_cluster_pixels
        d.qtp.max_nmaxima = c.max_nmaxima
        d.qtp.critical_rad = c.critical_angle_rad
        d.qtp.cos_critical_rad = math.cos(c.critical_angle_rad)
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
        except BaseException:
            self.close()
            raise

    @classmethod
    def from_config(cls, config: DetectorConfig, *, camera=None,
                    max_decode_table_bytes: int | None = None) -> "AprilTagDetector":
        if config.detector != "apriltag":
            raise DeckmarkError(f"detector {config.detector!r} is not 'apriltag'", source=CONFIG_SOURCE,
                                field="detector")
        family = load_family(config.family)
        return cls(family, bits_corrected=config.bits_corrected, camera=camera,
                   max_decode_table_bytes=max_decode_table_bytes, config=config)

    # -- detection --------------------------------------------------------------------------
    def detect(self, image: np.ndarray) -> FrameDetections:
        """Detect tags in an 8-bit grayscale image (H, W)."""
        img = as_image_u8(image)
        c = self.config
        if min(img.shape) < MIN_DECIMATED_SIDE_PX * max(1.0, c.quad_decimate):
            # libapriltag 3.4.5 crashes (segmentation fault) on a decimated image 2 pixels high
            raise DeckmarkError(f"image of {img.shape[1]}x{img.shape[0]} pixels is too small for quad_decimate = "
                                f"{c.quad_decimate:g}; expected at least {MIN_DECIMATED_SIDE_PX} pixels on each side "
                                f"after decimation", source="image", field="image")
        if c.quad_sigma != 0.0 and c.quad_decimate <= 1.0:
            # apriltag_detector_detect blurs the undecimated input in place: work on a copy.
            img = img.copy()
        h, w = img.shape
        im = self._im
        with self._lock:
            if self._td is None:
                raise DeckmarkError("the detector is closed", source="detector")
            t0 = time.perf_counter()
            im.width, im.height, im.stride = w, h, img.strides[0]
            im.buf = img.__array_interface__["data"][0]
            za = self._detect(self._td, self._im_ref)
            try:
                detections = self._read(za)
            finally:
                self._destroy(za)
                im.buf = None
            if c.corner_refinement == "edges":
                detections = [refine_detection(img, d, self._width_at_border[d.family], camera=self.camera)
                              for d in detections]
            elapsed = time.perf_counter() - t0
            d = self._td.contents
            counts = d.nquads, d.nedges, d.nsegments
        return FrameDetections(detections, counts[0], counts[1], counts[2], elapsed, w, h)

    def _read(self, za) -> list[Detection]:
        # One copy of each C record and its homography into one buffer, one affine map for
        # every number, then plain Python values: a ctypes field access or a numpy call per
        # value would cost more than decoding a small frame.
        arr = za.contents
        n = arr.size
        if n == 0:
            return []
        string_at = ctypes.string_at
        unpack = _DET_STRUCT.unpack_from
        addr_of = ctypes.c_void_p.from_address
        metas, blobs = [], []
        for a in (ctypes.c_void_p * n).from_address(arr.data):
            rec = string_at(a, _DET_SIZE)
            m = unpack(rec)
            metas.append(m)
            blobs.append(rec[_C_OFFSET:_C_OFFSET + 80])
            blobs.append(string_at(addr_of(m[4] + _MATD_DATA_OFFSET).value, 72))
        # [c (2), p (8), H (9)] per detection, moved to OpenCV's pixel centres (see _READOUT)
        v = np.frombuffer(b"".join(blobs), dtype=np.float64).reshape(n, 19) @ _READOUT_M + _READOUT_B
        centres = v[:, :2]
        corners = v[:, 2:10].reshape(n, 4, 2)
        hs = v[:, 10:].reshape(n, 3, 3)
        ids_of = self._ids
        out = []
        for k, m in enumerate(metas):
            name, ids = ids_of[m[0]]
            out.append(Detection(name, ids[m[1]], m[2], m[3], corners[k], centres[k], hs[k]))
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
                self._lib.apriltag_detector_destroy(self._td)
                self._td = None
            self._cfamilies = []

    def __enter__(self) -> "AprilTagDetector":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    def __repr__(self) -> str:
        names = ", ".join(f.name for f in self.families) if hasattr(self, "families") else "?"
        return f"AprilTagDetector({names}, bits_corrected={getattr(self, 'bits_corrected', '?')})"
