"""Drawn tags and ready arrays decoded by the real detectors (libapriltag 3.4.5, OpenCV ArUco).

libapriltag is reached two ways: the apriltag-python wheel's own binding (built-in families)
and a minimal ctypes detector over F1's ``CFamily`` (any family, tagCustom24h13 included).
"""

from __future__ import annotations

import ctypes
from ctypes import POINTER, c_bool, c_double, c_float, c_int, c_int32, c_size_t, c_uint8, c_void_p
from pathlib import Path

import cv2
import numpy as np
import pytest

from deckmark.families.libapriltag import BUILTIN_NAMES, CFamily, apriltag_family_t
from deckmark.families.registry import load_family
from deckmark.markers.draw import cells_to_image, family_geometry, tag_cells, tag_image
from deckmark.markers.spec import load_array_spec
from deckmark.markers.texture import array_texture, array_to_pixels, rasterize


def _private_library():
    # A CDLL object of our own: setting restype/argtypes on the shared load_library() handle
    # would change the function types every other user of it relies on.
    from deckmark.families.libapriltag import library_path
    return ctypes.CDLL(str(library_path()))

READY = Path(__file__).resolve().parents[1] / "scenarios" / "markers"
# libapriltag puts pixel (0, 0)'s centre at (0.5, 0.5) (AprilRobotics/apriltag issue 121);
# the spec and textures use OpenCV's convention (centre at (0, 0)). Measured below.
APRILTAG_PIXEL_OFFSET = 0.5
CORNER_TOL_PX = 0.3
MIN_CELL_PX = 3


# --- a minimal ctypes detector (the full wrapper is the detector helper's, in bench/) -------------

class _DetectorHead(ctypes.Structure):
    # the leading fields of struct apriltag_detector (apriltag.h, AprilTag 3.4.5)
    _fields_ = [("nthreads", c_int), ("quad_decimate", c_float), ("quad_sigma", c_float),
                ("refine_edges", c_bool), ("decode_sharpening", c_double), ("debug", c_bool)]


class _Image(ctypes.Structure):
    _fields_ = [("width", c_int32), ("height", c_int32), ("stride", c_int32), ("buf", POINTER(c_uint8))]


class _Zarray(ctypes.Structure):
    _fields_ = [("el_sz", c_size_t), ("size", c_int), ("alloc", c_int), ("data", c_void_p)]


class _Detection(ctypes.Structure):
    _fields_ = [("family", c_void_p), ("id", c_int), ("hamming", c_int), ("decision_margin", c_float),
                ("H", c_void_p), ("c", c_double * 2), ("p", (c_double * 2) * 4)]


class MiniDetector:
    """libapriltag's detector for one family (a ``Family``), decimation 1, no blur, no bit correction."""

    def __init__(self, family, *, decimate: float = 1.0):
        self.lib = lib = _private_library()
        lib.apriltag_detector_create.restype = c_void_p
        lib.apriltag_detector_add_family_bits.argtypes = [c_void_p, c_void_p, c_int]
        lib.apriltag_detector_detect.restype = POINTER(_Zarray)
        lib.apriltag_detector_detect.argtypes = [c_void_p, POINTER(_Image)]
        lib.apriltag_detections_destroy.argtypes = [POINTER(_Zarray)]
        lib.apriltag_detector_destroy.argtypes = [c_void_p]
        self.family = load_family(family) if isinstance(family, str) else family
        self.td = lib.apriltag_detector_create()
        head = ctypes.cast(self.td, POINTER(_DetectorHead)).contents
        head.nthreads, head.quad_decimate, head.quad_sigma, head.refine_edges = 1, float(decimate), 0.0, True
        self.cfamily = CFamily(self.family)
        lib.apriltag_detector_add_family_bits(self.td, ctypes.cast(self.cfamily.ptr, c_void_p), 0)

    def detect(self, img: np.ndarray) -> list[dict]:
        img = np.ascontiguousarray(img, dtype=np.uint8)
        im = _Image(img.shape[1], img.shape[0], img.shape[1], img.ctypes.data_as(POINTER(c_uint8)))
        za = self.lib.apriltag_detector_detect(self.td, ctypes.byref(im))
        out = []
        z = za.contents
        for i in range(z.size):
            d = ctypes.cast(z.data + i * z.el_sz, POINTER(POINTER(_Detection))).contents.contents
            out.append({"id": int(self.family.ids[d.id]), "hamming": int(d.hamming),
                        "corners": np.array([[d.p[k][0], d.p[k][1]] for k in range(4)])})
        self.lib.apriltag_detections_destroy(za)
        return out

    def close(self) -> None:
        if getattr(self, "td", None):
            self.lib.apriltag_detector_destroy(self.td)
            self.td = None

    def __del__(self):
        self.close()


@pytest.fixture(scope="module")
def detectors():
    made: dict[str, MiniDetector] = {}

    def get(family: str) -> MiniDetector:
        if family not in made:
            made[family] = MiniDetector(family)
        return made[family]

    yield get
    for d in made.values():
        d.close()


# --- a tag as cells: the library's own drawing, OpenCV's, and decoding -------------------------

class _ImageU8(ctypes.Structure):
    _fields_ = [("width", c_int32), ("height", c_int32), ("stride", c_int32), ("buf", POINTER(c_uint8))]


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_drawn_cells_equal_libapriltag_apriltag_to_image(name):
    lib = _private_library()
    create = getattr(lib, f"{name}_create")
    create.restype = POINTER(apriltag_family_t)
    destroy = getattr(lib, f"{name}_destroy")
    destroy.argtypes = [POINTER(apriltag_family_t)]
    lib.apriltag_to_image.restype = POINTER(_ImageU8)
    lib.apriltag_to_image.argtypes = [POINTER(apriltag_family_t), ctypes.c_uint32]
    lib.image_u8_destroy.argtypes = [POINTER(_ImageU8)]
    fam = create()
    try:
        ncodes = fam.contents.ncodes
        for tag_id in sorted({0, 1, 7, ncodes // 2, ncodes - 1}):
            ptr = lib.apriltag_to_image(fam, tag_id)
            im = ptr.contents
            ref = np.ctypeslib.as_array(im.buf, shape=(im.height, im.stride))[:, :im.width].copy()
            lib.image_u8_destroy(ptr)
            cells = tag_cells(name, tag_id)
            printed = cells >= 0
            # the library paints cells outside the tag (x) black; ours leaves them empty
            assert np.array_equal(np.where(cells == 1, 255, 0)[printed], ref[printed]), (name, tag_id)
            assert cells.shape == ref.shape
    finally:
        destroy(fam)


@pytest.mark.parametrize("name,dict_name,n", [("tag36h11", "DICT_APRILTAG_36h11", 8),
                                              ("tag16h5", "DICT_APRILTAG_16h5", 6),
                                              ("tag25h9", "DICT_APRILTAG_25h9", 7)])
def test_opencv_draws_apriltags_turned_180_degrees(name, dict_name, n, detectors):
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dict_name))
    for tag_id in (0, 3, 17):
        cv = (cv2.aruco.generateImageMarker(d, tag_id, n, borderBits=1) > 127).astype(np.int8)
        ours = tag_cells(name, tag_id)[1:-1, 1:-1]  # drop the white ring OpenCV does not draw
        assert np.array_equal(cv, np.rot90(ours, 2))
        assert not np.array_equal(cv, ours)
        # both decode to the same id; libapriltag's first corner follows the tag, so on OpenCV's
        # drawing it is the image's top-right corner, on ours the bottom-left
        k = 8
        for img, first in ((cells_to_image(cv, k, margin_cells=2), "top-right"),
                           (tag_image(name, tag_id, k, margin_cells=1), "bottom-left")):
            (det,) = [x for x in detectors(name).detect(img) if x["id"] == tag_id]
            c = det["corners"]
            centre = c.mean(axis=0)
            corner0 = c[0] - centre
            assert (corner0[0] > 0) == (first == "top-right") and (corner0[1] < 0) == (first == "top-right")


def _check_detection(det, spec_corners_px):
    assert det["hamming"] == 0
    err = np.abs(det["corners"] - APRILTAG_PIXEL_OFFSET - spec_corners_px).max()
    assert err <= CORNER_TOL_PX, err


@pytest.mark.parametrize("name", list(BUILTIN_NAMES) + ["tagCustom24h13"])
def test_drawn_tag_decodes_with_right_id_and_corner_order(name, detectors):
    import apriltag

    from deckmark.markers.boards import single_tag

    geom = family_geometry(name)
    binding = apriltag.apriltag(name, maxhamming=0) if name in BUILTIN_NAMES else None
    for tag_id in sorted({0, 1, geom.ncodes - 1}):
        spec = single_tag(name, tag_id, 0.1)
        t = spec.tags[0]
        for k in (3, 5):
            pad = 2 * t.cell_m
            img, A = rasterize(spec, k / t.cell_m, window_m=(-0.05 - pad, -0.05 - pad, 0.05 + pad, 0.05 + pad))
            expected = array_to_pixels(A, t.corners_m)
            # the spec's order is bottom-left, bottom-right, top-right, top-left in the image
            assert expected[0, 0] < expected[1, 0] and expected[0, 1] > expected[3, 1]
            (det,) = [x for x in detectors(name).detect(img) if x["id"] == tag_id]
            _check_detection(det, expected)
            if binding is not None:
                (b,) = [x for x in binding.detect(img) if x["id"] == tag_id]
                assert b["hamming"] == 0
                _check_detection({"hamming": 0, "corners": np.asarray(b["lb-rb-rt-lt"])}, expected)
        # turn the print a quarter turn: the first corner must follow the tag's own bottom-left
        img = tag_image(name, tag_id, 6, margin_cells=2)
        rot = np.ascontiguousarray(np.rot90(img))  # counter-clockwise: bottom-left goes to bottom-right
        (det,) = [x for x in detectors(name).detect(rot) if x["id"] == tag_id]
        c0 = det["corners"][0] - det["corners"].mean(axis=0)
        assert c0[0] > 0 and c0[1] > 0


def test_library_corners_use_half_pixel_offset(detectors):
    # A tag36h11 with 10-pixel cells and a 2-cell margin: the border starts at cell 3, i.e. at the
    # edge between pixels 29 and 30, 29.5 in OpenCV's convention. libapriltag reports 30.0.
    img = tag_image("tag36h11", 3, 10, margin_cells=2)
    (det,) = detectors("tag36h11").detect(img)
    assert np.allclose(np.sort(np.unique(np.round(det["corners"], 3))), [30.0, 110.0], atol=1e-3)


def test_aruco_cells_equal_opencv_and_decode():
    from deckmark.markers.boards import single_tag

    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_100)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    det = cv2.aruco.ArucoDetector(d, params)
    for tag_id in (0, 42, 99):
        cells = tag_cells("aruco:DICT_5X5_100", tag_id)
        assert np.array_equal(cells, (cv2.aruco.generateImageMarker(d, tag_id, 7, borderBits=1) > 127))
        spec = single_tag("aruco:DICT_5X5_100", tag_id, 0.07, quiet_zone_m=0.02)
        img, A = array_texture(spec, 8)
        corners, ids, _ = det.detectMarkers(img)
        assert ids is not None and list(ids.ravel()) == [tag_id]
        err = np.abs(corners[0].reshape(4, 2) - array_to_pixels(A, spec.tags[0].corners_m)).max()
        assert err <= CORNER_TOL_PX


# --- the ready specs -------------------------------------------------------------------------

def _ready(name):
    return load_array_spec(READY / f"{name}.array.json")


def _scales(spec):
    """Pixels per metre at which some level's cells are 3, 4 and 6 pixels wide (all edges on pixel edges)."""
    cells = sorted({t.cell_m for t in spec.tags}, reverse=True)
    return [k / c for c in cells for k in (MIN_CELL_PX, 4, 6)]


MAX_FULL_PX = 5400


@pytest.mark.parametrize("name", ["thesis_48h12_24in", "thesis_24h13_24in", "tag36h11_24in",
                                  "tagStandard41h12_24in"])
def test_ready_apriltag_arrays_decode_at_every_scale(name, detectors):
    spec = _ready(name)
    family = spec.tags[0].family
    detector = detectors(family)
    outer = spec.tags[0]
    checked = 0
    for ppm in _scales(spec):
        if spec.width_m * ppm <= MAX_FULL_PX:
            # the whole print on a white table two outer cells wide
            pad = 2 * outer.cell_m
            windows = [((-spec.width_m / 2 - pad, -spec.height_m / 2 - pad, spec.width_m / 2 + pad,
                         spec.height_m / 2 + pad), spec.tags)]
        else:
            # too large to draw whole: a window around each tag small enough to draw, with half
            # its width of the surrounding print on each side
            windows = []
            for t in spec.tags:
                x0, y0, x1, y1 = t.extent_m
                m = t.total_size_m / 2
                if (x1 - x0 + 2 * m) * ppm <= MAX_FULL_PX:
                    windows.append(((x0 - m, y0 - m, x1 + m, y1 + m), [t]))
        for window, tags in windows:
            img, A = rasterize(spec, ppm, window_m=window)
            found = {d["id"]: d for d in detector.detect(img)}
            for t in tags:
                if t.cell_m * ppm < MIN_CELL_PX - 1e-9:
                    continue
                assert t.id in found, (name, t.level, t.cell_m * ppm)
                _check_detection(found[t.id], array_to_pixels(A, t.corners_m))
                checked += 1
    # every level was decoded at three scales at least
    assert checked >= 3 * len(spec.tags)


def _aruco_detector(spec):
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, spec.board["dictionary"]))
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    return d, params


@pytest.mark.parametrize("name", ["aruco_grid_4x4_24in"])
def test_ready_aruco_grid_decodes_with_opencv(name):
    spec = _ready(name)
    d, params = _aruco_detector(spec)
    det = cv2.aruco.ArucoDetector(d, params)
    for k in (3, 5, 8):
        img, A = array_texture(spec, k)
        corners, ids, _ = det.detectMarkers(img)
        assert ids is not None and sorted(ids.ravel()) == sorted(t.id for t in spec.tags)
        for c, i in zip(corners, ids.ravel()):
            t = spec.tag(spec.tags[0].family, int(i))
            assert np.abs(c.reshape(4, 2) - array_to_pixels(A, t.corners_m)).max() <= CORNER_TOL_PX


@pytest.mark.parametrize("name", ["charuco_8x8_24in", "thesis_charuco_8x5_a4"])
def test_ready_charuco_decodes_with_opencv(name):
    from deckmark.markers.boards import opencv_board

    spec = _ready(name)
    d, params = _aruco_detector(spec)
    board = opencv_board(spec)
    charuco = cv2.aruco.CharucoDetector(board, detectorParams=params)
    corner_xyz = {c["id"]: np.array(c["xyz_m"]) for c in spec.board["chessboard_corners"]}
    for k in (3, 5, 8):
        img, A = array_texture(spec, k)
        img = np.pad(img, 20, constant_values=255)  # a white table around the print
        A = A @ np.array([[1, 0, -20], [0, 1, -20], [0, 0, 1]], dtype=float)
        ch_corners, ch_ids, m_corners, m_ids = charuco.detectBoard(img)
        assert m_ids is not None and sorted(m_ids.ravel()) == sorted(t.id for t in spec.tags)
        for c, i in zip(m_corners, m_ids.ravel()):
            t = spec.tag(spec.tags[0].family, int(i))
            assert np.abs(c.reshape(4, 2) - array_to_pixels(A, t.corners_m)).max() <= CORNER_TOL_PX
        assert ch_ids is not None and len(ch_ids) == len(corner_xyz)
        for c, i in zip(ch_corners.reshape(-1, 2), ch_ids.ravel()):
            assert np.abs(c - array_to_pixels(A, corner_xyz[int(i)][None])[0]).max() <= CORNER_TOL_PX


def test_custom_family_with_a_hole_nests_and_decodes(tmp_path):
    # Any family with a hole nests: a 9 x 9 layout (a data ring outside a black ring and a white
    # ring around a 3 x 3 hole), so each level is 1/3 of its parent; random codes at least 8 bits
    # apart in all rotations.
    from deckmark.families.codes import min_distance
    from deckmark.families.family import Family, save_family
    from deckmark.families.layout import layout_from_string
    from deckmark.markers.recursive import nested_fraction, recursive_array

    n = 9
    i = np.arange(n)
    ring = np.minimum.outer(np.minimum(i, n - 1 - i), np.minimum(i, n - 1 - i))
    string = "".join(np.where(ring == 1, "b", np.where(ring == 2, "w", np.where(ring >= 3, "x", "d"))).ravel())
    layout = layout_from_string(string)
    assert layout.hole == (3, 3) and layout.nbits == 32
    rng = np.random.default_rng(5)
    for _ in range(50):
        codes = rng.integers(0, 2 ** 32, size=3, dtype=np.uint64)
        if min_distance(codes, layout) >= 8:
            break
    fam = Family(name="tagTestHole32", layout=layout, h=8, codes=codes, ids=None)
    path = str(save_family(fam, tmp_path / "tagTestHole32.json"))
    assert nested_fraction(path) == pytest.approx(1 / 3)
    spec = recursive_array(path, [2, 0, 1], 0.3)
    detector = MiniDetector(path)
    try:
        for t in spec.tags:
            for k in (3, 5):
                ppm = k / t.cell_m
                pad = 2 * spec.tags[0].cell_m
                img, A = rasterize(spec, ppm, window_m=(-0.15 - pad, -0.15 - pad, 0.15 + pad, 0.15 + pad))
                found = {d["id"]: d for d in detector.detect(img)}
                for u in spec.tags:
                    if u.cell_m * ppm >= MIN_CELL_PX:
                        _check_detection(found[u.id], array_to_pixels(A, u.corners_m))
    finally:
        detector.close()
