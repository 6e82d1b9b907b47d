"""OpenCV ArUco / ChArUco behind the one interface: dictionaries, parameters, names, corner order."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from deckmark.bench.detect.apriltag import family_image
from deckmark.camera import CameraModel
from deckmark.errors import DeckmarkError
from deckmark.families.registry import load_family
from deckmark.frames import pose_error, transform_points
from deckmark.markers.boards import aruco_grid_board, charuco_board
from deckmark.markers.texture import array_texture_at
from deckmark.bench.detect.aruco import (detector_parameter_names, detector_parameters, dictionary_from_family,
                                           predefined_dictionaries)
from deckmark.bench.detect import DetectorConfig, make_detector
from deckmark.bench.detect.pose import estimate_array_pose, look_at_T_cam_array, render_planar_view

CAM = CameraModel("pin", 640, 480, 450.0, 450.0, 319.5, 239.5)


def _libapriltag_scene(family_name: str, tag_id: int, turns: int = 1) -> np.ndarray:
    fam = load_family(family_name)
    img = np.full((400, 400), 255, np.uint8)
    a = np.kron(family_image(fam, tag_id), np.ones((20, 20), np.uint8))
    img[50:50 + a.shape[0], 100:100 + a.shape[1]] = a
    return np.ascontiguousarray(np.rot90(img, turns))


def test_predefined_dictionary_ids_and_opencv_corner_order():
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    marker = cv2.aruco.generateImageMarker(d, 17, 120)
    img = np.full((300, 300), 255, np.uint8)
    img[60:180, 90:210] = marker
    with make_detector(DetectorConfig(detector="aruco", family="DICT_4X4_50",
                                      aruco_params={"cornerRefinementMethod": "CORNER_REFINE_SUBPIX"})) as det:
        (found,) = det.detect(img)
    assert (found.family, found.id, found.hamming) == ("aruco:DICT_4X4_50", 17, -1)
    assert math.isnan(found.decision_margin)
    # top-left, top-right, bottom-right, bottom-left on the outer black edge (pixel edges at -0.5)
    lo_x, hi_x, lo_y, hi_y = 89.5, 209.5, 59.5, 179.5
    assert np.allclose(found.corners_px, [[lo_x, lo_y], [hi_x, lo_y], [hi_x, hi_y], [lo_x, hi_y]], atol=0.6)
    assert np.allclose(found.center_px, [149.5, 119.5], atol=0.6)


@pytest.mark.parametrize("family", ["DICT_APRILTAG_36h11", "tag36h11", "tag36h11[40,7]"])
@pytest.mark.parametrize("turns", [0, 1, 3])
def test_apriltag_families_come_out_as_libapriltag_reports_them(family, turns):
    img = _libapriltag_scene("tag36h11", 7, turns)
    with make_detector(DetectorConfig(family="tag36h11", bits_corrected=1)) as det:
        (ref,) = det.detect(img)
    with make_detector(DetectorConfig(detector="aruco", family=family)) as det:
        (got,) = det.detect(img)
    assert (got.family, got.id) == ("tag36h11", 7)
    # same corners in the same order (OpenCV's contour corners sit up to half a pixel inside)
    assert np.max(np.abs(got.corners_px - ref.corners_px)) < 0.75


def test_exported_dictionary_holds_the_family_codes():
    fam = load_family("tag25h9")
    d = dictionary_from_family(fam)
    assert d.bytesList.shape[0] == fam.ncodes and d.markerSize == 5 and d.maxCorrectionBits == 4
    theirs = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_25h9)
    # OpenCV's own AprilTag dictionary is the same codes read turned 180 degrees
    for k in (0, 3, 30):
        ours = cv2.aruco.Dictionary.getBitsFromByteList(d.bytesList[k:k + 1], 5)
        cv = cv2.aruco.Dictionary.getBitsFromByteList(theirs.bytesList[k:k + 1], 5)
        assert np.array_equal(np.rot90(ours, 2), cv)
    with pytest.raises(DeckmarkError, match="classic"):
        dictionary_from_family(load_family("tagCustom48h12[0-3]"))


def test_every_detector_parameter_is_settable():
    names = detector_parameter_names()
    assert "cornerRefinementMethod" in names and "useAruco3Detection" in names and len(names) > 30
    base = cv2.aruco.DetectorParameters()
    p = detector_parameters({n: getattr(base, n) for n in names})
    for n in names:
        assert getattr(p, n) == getattr(base, n)
    changed = detector_parameters({"adaptiveThreshWinSizeMin": 5, "minMarkerPerimeterRate": 0.01,
                                   "detectInvertedMarker": True, "cornerRefinementMethod": "CORNER_REFINE_CONTOUR"})
    assert changed.adaptiveThreshWinSizeMin == 5 and changed.minMarkerPerimeterRate == pytest.approx(0.01)
    assert changed.detectInvertedMarker is True
    assert changed.cornerRefinementMethod == cv2.aruco.CORNER_REFINE_CONTOUR
    for mode in ("CORNER_REFINE_NONE", "CORNER_REFINE_SUBPIX", "CORNER_REFINE_CONTOUR", "CORNER_REFINE_APRILTAG"):
        img = _libapriltag_scene("tag36h11", 7)
        with make_detector(DetectorConfig(detector="aruco", family="DICT_APRILTAG_36h11",
                                          aruco_params={"cornerRefinementMethod": mode})) as det:
            assert [d.id for d in det.detect(img)] == [7], mode


@pytest.mark.parametrize("params, field", [({"noSuchField": 1}, "aruco_params.noSuchField"),
                                           ({"adaptiveThreshWinSizeMin": 2.5}, "aruco_params.adaptiveThreshWinSizeMin"),
                                           ({"cornerRefinementMethod": "CORNER_REFINE_MAGIC"},
                                            "aruco_params.cornerRefinementMethod")])
def test_bad_detector_parameters_name_the_field(params, field):
    with pytest.raises(DeckmarkError) as e:
        make_detector(DetectorConfig(detector="aruco", family="DICT_4X4_50", aruco_params=params))
    assert e.value.field == field


def test_unknown_dictionary():
    with pytest.raises(DeckmarkError, match="DICT_4X4_50"):
        make_detector(DetectorConfig(detector="aruco", family="DICT_9X9_7"))
    assert "DICT_APRILTAG_36h11" in predefined_dictionaries()


def test_grid_board_pose_through_the_same_spec():
    spec = aruco_grid_board("DICT_4X4_50", 3, 2, 0.06, 0.015, margin_m=0.02)
    tex, A = array_texture_at(spec, 4000.0)
    T = look_at_T_cam_array([0.12, -0.08, -0.45])
    img = render_planar_view(tex, A, T, CAM, supersample=3, background=200)
    with make_detector(DetectorConfig(detector="aruco", family="DICT_4X4_50", corner_refinement="edges")) as det:
        fr = det.detect(img)
    assert sorted(d.id for d in fr) == list(range(6))
    for d in fr:
        true = CAM.project(transform_points(T, spec.tag(d.family, d.id).corners_m))
        assert np.max(np.linalg.norm(d.corners_px - true, axis=1)) < 0.3
    p = estimate_array_pose(fr, spec, CAM, method="joint")
    dt, dr = pose_error(p.T_cam_array, T)
    assert dt < 0.002 and math.degrees(dr) < 0.2 and len(p.tags_used) == 6


def test_charuco_detector_finds_markers_and_chessboard_corners():
    spec = charuco_board("DICT_4X4_50", 5, 4, 0.04, 0.03, margin_m=0.01)
    tex, A = array_texture_at(spec, 4000.0)
    T = look_at_T_cam_array([0.05, 0.03, -0.35])
    img = render_planar_view(tex, A, T, CAM, supersample=3, background=200)
    with make_detector(DetectorConfig(detector="charuco", family="DICT_4X4_50"), board=spec) as det:
        fr = det.detect(img)
    assert sorted(d.id for d in fr) == sorted(t.id for t in spec.tags)
    ids = fr.extra["charuco_ids"]
    assert len(ids) == 12  # (5 - 1) x (4 - 1) interior corners
    xyz = {c["id"]: np.array(c["xyz_m"]) for c in spec.board["chessboard_corners"]}
    true = CAM.project(transform_points(T, np.array([xyz[int(i)] for i in ids])))
    assert np.max(np.linalg.norm(fr.extra["charuco_corners_px"] - true, axis=1)) < 0.3
    with pytest.raises(DeckmarkError, match="board"):
        make_detector(DetectorConfig(detector="charuco", family="DICT_4X4_50"))


def test_opencv_failure_on_a_tiny_image_is_a_clear_error():
    with make_detector(DetectorConfig(detector="aruco", family="DICT_4X4_50",
                                      aruco_params={"useAruco3Detection": True})) as det:
        with pytest.raises(DeckmarkError, match="OpenCV failed on a 9x9 image") as e:
            det.detect(np.zeros((9, 9), np.uint8))
    assert e.value.field == "image"


def _subpixel_marker(scale: int = 8, offset=(3, 5)) -> tuple[np.ndarray, np.ndarray]:
    """A DICT_4X4_50 marker drawn 8x finer and area-averaged: true corners off the pixel grid."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    side = 96 * scale
    big = np.full((320 * scale, 320 * scale), 255, np.uint8)
    y0, x0 = 100 * scale + offset[0], 90 * scale + offset[1]
    big[y0:y0 + side, x0:x0 + side] = cv2.aruco.generateImageMarker(d, 17, side)
    small = big.reshape(320, scale, 320, scale).mean(axis=(1, 3))
    small = cv2.GaussianBlur(small, (0, 0), 0.8).astype(np.uint8)
    # a fine pixel k covers [k*s, (k+1)*s) and its coarse centre is at (k + 0.5) / s - 0.5
    lo_x, lo_y = x0 / scale - 0.5, y0 / scale - 0.5
    hi_x, hi_y = (x0 + side) / scale - 0.5, (y0 + side) / scale - 0.5
    return small, np.array([[lo_x, lo_y], [hi_x, lo_y], [hi_x, hi_y], [lo_x, hi_y]])


def test_aruco_runs_with_subpixel_corner_refinement_unless_told_otherwise():
    from deckmark.bench.detect.config import ARUCO_BEST_PRACTICE

    default = DetectorConfig(detector="aruco", family="DICT_4X4_50")
    assert default.aruco_params_dict == ARUCO_BEST_PRACTICE == {"cornerRefinementMethod": "CORNER_REFINE_SUBPIX"}
    off = DetectorConfig(detector="aruco", family="DICT_4X4_50", aruco_params={"cornerRefinementMethod": "CORNER_REFINE_NONE"})
    assert off.aruco_params_dict == {"cornerRefinementMethod": "CORNER_REFINE_NONE"} and off.config_id != default.config_id
    # libapriltag configurations are left alone
    assert DetectorConfig(family="tag36h11").aruco_params == ()
    img, truth = _subpixel_marker()
    errors = {}
    for name, config in (("subpix", default), ("none", off)):
        with make_detector(config) as det:
            (found,) = det.detect(img)
        errors[name] = float(np.sqrt(np.mean(np.sum((found.corners_px - truth) ** 2, axis=1))))
    # the refinement is what makes ArUco corners fit for a pose: several times closer here
    assert errors["subpix"] < 0.3 and errors["none"] > 3 * errors["subpix"], errors


# -- a rendered frame: each corner-refinement mode's pixel convention ---------------------------

def test_apriltag_mode_corners_are_libapriltags_quads_on_a_rendered_frame(tmp_path):
    # OpenCV's CORNER_REFINE_APRILTAG hands back its AprilTag 2 quads with libapriltag's pixel
    # centres (+0.5); deckmark removes that once. Then they are libapriltag 3.4.5's own unrefined
    # quads (decimation 1, no edge refinement), as rapidtag's AprilTag mode is; before the fix
    # they sat +0.50 px off in x and y on this frame (the "+0.87 / +0.13" seen earlier on a
    # drawn tag: half a pixel of convention plus the unrefined quad's half pixel inside the border)
    from detector_fixtures import render_tiny_frame

    img, truth = render_tiny_frame(tmp_path)
    true = np.array(truth["corners_px"])
    with make_detector(DetectorConfig(family="tag36h11", bits_corrected=2, quad_decimate=1.0,
                                      refine_edges=False)) as det:
        (quad,) = det.detect(img)
    with make_detector(DetectorConfig(detector="aruco", family="DICT_APRILTAG_36h11",
                                      aruco_params={"cornerRefinementMethod": "CORNER_REFINE_APRILTAG"})) as det:
        (d,) = det.detect(img)
    assert (d.family, d.id) == ("tag36h11", truth["id"])
    assert np.abs(d.corners_px - quad.corners_px).max() < 1e-3
    # no net shift left against the truth: the unrefined quad is symmetric about the tag, so
    # its corners' mean is the truth's (a +0.5 px convention error would show here in x and y)
    assert np.abs((d.corners_px - true).mean(axis=0)).max() < 0.1
    # and the sub-pixel mode (deckmark's default for aruco), in OpenCV's convention as it is
    with make_detector(DetectorConfig(detector="aruco", family="DICT_APRILTAG_36h11")) as det:
        (s,) = det.detect(img)
    assert np.abs((s.corners_px - true).mean(axis=0)).max() < 0.1
    assert np.sqrt(((s.corners_px - true) ** 2).sum(axis=1).mean()) < 0.6
