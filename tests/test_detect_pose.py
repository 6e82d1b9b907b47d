"""Tag and array pose against exact ground truth: markers' rasters warped through known poses.

The images are made by ``bench.pose.render_planar_view``: every pixel inverse-mapped through
the thesis's camera (Table 3.2 intrinsics and distortion, 640x480) onto the array texture of
``markers.texture.array_texture`` (exact to its cells), 3x3 jittered samples a pixel. The
true corners are ``camera.project`` of the spec's 3D corners.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from deckmark.bench.detect import Detection, DetectorConfig, make_detector
from deckmark.camera import CameraModel, load_camera
from deckmark.errors import DeckmarkError
from deckmark.frames import invert_T, make_T, pose_error, transform_points
from deckmark.markers.boards import grid_array
from deckmark.markers.recursive import recursive_array
from deckmark.markers.texture import array_texture
from deckmark.bench.detect.pose import (T_deck_array_top_to_bow, T_vehicle_cam_thesis, deck_pose_in_vehicle,
                                 estimate_array_pose, estimate_tag_pose, look_at_T_cam_array, render_planar_view,
                                 tag_object_points)

CAM = load_camera("jevois-ar0135-125deg")
SS = 3


@pytest.fixture(scope="module")
def thesis_array():
    # The thesis's 24-inch recursive array of tagCustom48h12 ids 0..3 (its Figure 3.4).
    spec = recursive_array("tagCustom48h12", [0, 1, 2, 3], 0.6096)
    tex, A = array_texture(spec, 4)
    return spec, tex, A


def _true_corners(spec, T, tag):
    return CAM.project(transform_points(T, tag.corners_m))


def _visible_side_px(spec, T, tag):
    c = _true_corners(spec, T, tag)
    return float(np.mean(np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)))


VIEWS_2M = [[0.0, 0.0, -2.0], [0.3, -0.2, -1.97], [0.8, 0.5, -1.77], [-1.0, 0.3, -1.7]]


@pytest.mark.parametrize("refinement, decimate", [("none", 1.0), ("edges", 2.0)])
def test_thesis_array_at_two_metres(thesis_array, refinement, decimate):
    spec, tex, A = thesis_array
    cfg = DetectorConfig(family="tagCustom48h12[0-3]", bits_corrected=2, quad_decimate=decimate,
                         corner_refinement=refinement)
    worst_corner = 0.0
    with make_detector(cfg, camera=CAM) as det:
        for pos in VIEWS_2M:
            T = look_at_T_cam_array(pos)
            assert abs(np.linalg.norm(pos) - 2.0) < 0.05
            img = render_planar_view(tex, A, T, CAM, supersample=4)
            fr = det.detect(img)
            # every tag large enough to decode (border >= 12 px) is found with its id
            want = {t.id for t in spec.tags if _visible_side_px(spec, T, t) >= 12.0}
            assert want <= {d.id for d in fr}, (pos, want, [d.id for d in fr])
            for d in fr:
                err = np.linalg.norm(d.corners_px - _true_corners(spec, T, spec.tag(d.family, d.id)), axis=1)
                worst_corner = max(worst_corner, float(err.max()))
            if refinement == "edges":
                for method in ("largest_tag", "joint"):
                    p = estimate_array_pose(fr, spec, CAM, method=method)
                    dt, dr = pose_error(p.T_cam_array, T)
                    assert dt < 0.005 and math.degrees(dr) < 0.2, (pos, method, dt, math.degrees(dr))
    # libapriltag's own corners are within 0.3 px of the truth; the edge refinement within 0.2
    assert worst_corner < (0.3 if refinement == "none" else 0.2), worst_corner


def _views(seed: int, n: int):
    rng = np.random.default_rng(seed)
    for k in range(n):
        rng_m = 0.5 + 0.9 * rng.random()
        tilt = math.radians(20 + 35 * rng.random())
        az = 2 * math.pi * rng.random()
        pos = rng_m * np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), -math.cos(tilt)])
        T = look_at_T_cam_array(pos, target_array_m=rng.normal(0, 0.05, 3) * [1, 1, 0], roll_rad=rng.normal(0, 0.3))
        yield k, T, rng


def _compare_methods(spec, tex, A, cfg, seed, n, occlude):
    errs = {"largest_tag": [], "joint": []}
    with make_detector(cfg, camera=CAM) as det:
        for k, T, rng in _views(seed, n):
            occ = []
            if k % 2 == 1:
                # a box over one corner of the largest tag (a foot, a shadowed strap ...)
                c = _true_corners(spec, T, occlude(spec))[rng.integers(4)]
                occ = [(c[0] - 25, c[1] - 25, c[0] + 25, c[1] + 25)]
            fr = det.detect(render_planar_view(tex, A, T, CAM, supersample=SS, occluders_px=occ))
            for m in errs:
                p = estimate_array_pose(fr, spec, CAM, method=m)
                errs[m].append((1.0, math.pi) if p is None else pose_error(p.T_cam_array, T))
    return {m: np.median(np.asarray(v), axis=0) for m, v in errs.items()}


def test_joint_at_least_as_accurate_as_largest_tag_on_thesis_array(thesis_array):
    spec, tex, A = thesis_array
    cfg = DetectorConfig(family="tagCustom48h12[0-3]", bits_corrected=2, quad_decimate=2.0)
    med = _compare_methods(spec, tex, A, cfg, seed=5, n=12, occlude=lambda s: s.tags[0])
    assert med["joint"][0] <= med["largest_tag"][0], med
    assert med["joint"][1] <= med["largest_tag"][1], med


def test_joint_beats_largest_tag_on_a_grid():
    spec = grid_array("tag36h11", [0, 1, 2, 3], 2, 2, 0.2, 0.05)
    tex, A = array_texture(spec, 4)
    cfg = DetectorConfig(family="tag36h11", bits_corrected=1, quad_decimate=2.0, corner_refinement="edges")
    med = _compare_methods(spec, tex, A, cfg, seed=11, n=8, occlude=lambda s: s.tags[0])
    assert med["joint"][0] <= med["largest_tag"][0], med
    assert med["joint"][1] <= med["largest_tag"][1], med


def test_joint_leaves_out_a_tag_that_disagrees(thesis_array):
    spec, tex, A = thesis_array
    T = look_at_T_cam_array([0.3, 0.2, -1.0])
    cfg = DetectorConfig(family="tagCustom48h12[0-3]", bits_corrected=2)
    with make_detector(cfg) as det:
        fr = det.detect(render_planar_view(tex, A, T, CAM, supersample=SS))
    d0 = fr.find("tagCustom48h12", 0)
    assert d0 is not None and fr.find("tagCustom48h12", 1) is not None
    bad = Detection(d0.family, d0.id, d0.hamming, d0.decision_margin, d0.corners_px + [[6.0, -4.0], [0, 0], [0, 0],
                                                                                       [0, 0]],
                    d0.center_px, d0.homography)
    dets = [bad if d is d0 else d for d in fr]
    p = estimate_array_pose(dets, spec, CAM, method="joint")
    assert p.extra["outlier_tags"] == [("tagCustom48h12", 0)]
    dt, dr = pose_error(p.T_cam_array, T)
    assert dt < 0.01 and math.degrees(dr) < 1.0
    q = estimate_array_pose(dets, spec, CAM, method="joint", outlier_px=1e6)
    assert pose_error(q.T_cam_array, T)[0] > dt


def _flip_case():
    """A small, distant, nearly face-on tag whose noisy corners make the mirror pose fit best."""
    cam = CameraModel("pin", 640, 480, 400.0, 400.0, 319.5, 239.5)
    spec = grid_array("tag36h11", [0], 1, 1, 0.1, 0.0)
    tag = spec.tags[0]
    T = look_at_T_cam_array([0.25, 0.1, -2.5])
    true = cam.project(transform_points(T, tag.corners_m))
    for seed in range(400):
        noisy = true + np.random.default_rng(seed).normal(0, 0.35, true.shape)
        det = Detection("tag36h11", 0, 0, 50.0, noisy, noisy.mean(axis=0), np.eye(3))
        p = estimate_array_pose([det], spec, cam, method="joint")
        if (math.degrees(pose_error(p.T_cam_array, T)[1]) > 5.0 and p.T_alt is not None
                and math.degrees(pose_error(p.T_alt, T)[1]) < 3.0):
            return cam, spec, T, det, p
    raise AssertionError("no flipped solution found among 400 noise draws")


def test_tracked_pose_resolves_the_flip():
    cam, spec, T, det, p = _flip_case()
    assert p.ambiguous
    q = estimate_array_pose([det], spec, cam, method="joint_tracked", previous=T)
    assert math.degrees(pose_error(q.T_cam_array, T)[1]) < 3.0
    # without a previous pose it is the joint pose
    r = estimate_array_pose([det], spec, cam, method="joint_tracked")
    assert np.allclose(r.T_cam_array, p.T_cam_array)


@pytest.mark.parametrize("method", ["apriltag", "ippe_square"])
def test_tag_pose_both_solutions(thesis_array, method):
    spec, tex, A = thesis_array
    T = look_at_T_cam_array([0.6, -0.3, -1.3])
    with make_detector(DetectorConfig(family="tagCustom48h12[0-3]", bits_corrected=2, quad_decimate=1.0,
                                      corner_refinement="edges"), camera=CAM) as det:
        fr = det.detect(render_planar_view(tex, A, T, CAM, supersample=SS))
    d = fr.find("tagCustom48h12", 0)
    place = spec.tag("tagCustom48h12", 0)
    tp = estimate_tag_pose(d, place.size_at_border_m, CAM, method=method)
    assert len(tp.solutions) == 2 and tp.solutions[0].reproj_err_px <= tp.solutions[1].reproj_err_px
    assert not tp.ambiguous and tp.reproj_err_px < 0.2
    T_cam_tag_true = T @ make_T(None, place.center_m)
    dt, dr = pose_error(tp.T_cam_tag, T_cam_tag_true)
    assert dt < 0.005 and math.degrees(dr) < 0.3
    # the other solution is the mirror: far off in rotation
    assert math.degrees(pose_error(tp.alternative.T, T_cam_tag_true)[1]) > 5.0
    if method == "apriltag":
        assert np.isfinite(tp.solutions[0].object_err)


def test_aruco_order_tag_pose_matches_object_points():
    cam = CameraModel("pin", 640, 480, 400.0, 400.0, 319.5, 239.5)
    T = look_at_T_cam_array([0.1, -0.2, -0.8])
    obj = tag_object_points("aruco:DICT_4X4_50", 0.1)
    c = cam.project(transform_points(T, obj))
    det = Detection("aruco:DICT_4X4_50", 3, -1, float("nan"), c, c.mean(axis=0), np.eye(3))
    tp = estimate_tag_pose(det, 0.1, cam)
    dt, dr = pose_error(tp.T_cam_tag, T)
    assert dt < 1e-6 and dr < 1e-6


def test_thesis_mount_points_the_camera_forward_and_down():
    # Nicholson 2022 eq. 4.6-4.7 and section 5.1: 45 degrees down from the long axis.
    T = T_vehicle_cam_thesis()
    assert np.allclose(T[:3, 3], [0.0938, 0.0, 0.0883])
    optical_axis = T[:3, :3] @ [0, 0, 1]
    assert np.allclose(optical_axis, [math.sqrt(0.5), 0.0, math.sqrt(0.5)], atol=1e-12)
    assert np.allclose(T[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)  # image right = starboard
    assert abs(np.linalg.det(T[:3, :3]) - 1.0) < 1e-12


def test_deck_pose_in_vehicle_composes_frames():
    T_cam_array = look_at_T_cam_array([0.2, 0.1, -1.5])
    T_deck_array = T_deck_array_top_to_bow([0.4, -0.1, 0.0])
    T_vd = deck_pose_in_vehicle(T_cam_array, T_deck_array=T_deck_array)
    p_deck = np.array([[0.5, 0.2, 0.0]])
    p_vehicle = transform_points(T_vd, p_deck)
    expected = transform_points(T_vehicle_cam_thesis() @ T_cam_array @ invert_T(T_deck_array), p_deck)
    assert np.allclose(p_vehicle, expected)
    # array x (right on the print) is starboard, array y (down the print) is aft
    R = T_deck_array[:3, :3]
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0]) and np.allclose(R @ [0, 1, 0], [-1, 0, 0])


def test_bad_pose_inputs(thesis_array, tmp_path):
    spec, _, _ = thesis_array
    det = Detection("tagCustom48h12", 0, 0, 10.0, np.array([[0, 10], [10, 10], [10, 0], [0, 0.0]]) + 300,
                    np.array([305, 305.0]), np.eye(3))
    with pytest.raises(DeckmarkError, match="method"):
        estimate_array_pose([det], spec, CAM, method="median")
    with pytest.raises(DeckmarkError, match="CameraModel"):
        estimate_array_pose([det], spec, {"fx": 400})
    with pytest.raises(DeckmarkError, match="size"):
        estimate_tag_pose(det, -0.1, CAM)
    assert estimate_array_pose([], spec, CAM) is None
    cam_file = tmp_path / "cam.yaml"
    cam_file.write_text("width_px: 640\nheight_px: 480\ncx: 320\n")
    with pytest.raises(DeckmarkError) as e:
        load_camera(cam_file)
    assert e.value.field == "fx" and str(cam_file) in str(e.value)
