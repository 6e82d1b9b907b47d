"""The sweep's detectors: edge refinement gets the frame's camera, and detectors are keyed by it."""

import dataclasses

import cv2
import numpy as np
import pytest

from deckmark.bench import sweep
from deckmark.bench.detect import DetectorConfig, make_detector
from deckmark.camera import JEVOIS_60DEG

# a 320x240 pinhole with strong barrel distortion (k1 = -0.35): a tag near the corner bends
CAMERA = dataclasses.replace(JEVOIS_60DEG.scaled(320, 240), k1=-0.35, k2=0.1)
_DICT = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
X0, CELL_PX, PAD_PX = 30, 20, 16   # tag36h11 as OpenCV draws it: 8 cells, black border 1 cell


def distorted_tag_image(camera=CAMERA):
    """tag36h11 id 5 near the top-left corner, seen through ``camera``; and its true outer corners (px)."""
    w, h = camera.width_px, camera.height_px
    side = 8 * CELL_PX
    ideal = np.full((h, w), 140, np.float32)
    tag = np.pad(cv2.aruco.generateImageMarker(_DICT, 5, side), PAD_PX, constant_values=255)
    ideal[X0:X0 + tag.shape[0], X0:X0 + tag.shape[1]] = tag
    # each distorted pixel samples the undistorted picture where its ray lands
    ys, xs = np.mgrid[0:h, 0:w]
    und = camera.undistort_to_pixels(np.stack([xs.ravel(), ys.ravel()], axis=1).astype(float))
    image = cv2.remap(ideal, und[:, 0].reshape(h, w).astype(np.float32), und[:, 1].reshape(h, w).astype(np.float32),
                      cv2.INTER_LINEAR, borderValue=140)
    lo, hi = X0 + PAD_PX - 0.5, X0 + PAD_PX + side - 0.5      # pixel centres at integers (OpenCV)
    square = np.array([[lo, lo], [hi, lo], [hi, hi], [lo, hi]])
    xd, yd = camera.distort_normalized((square[:, 0] - camera.cx) / camera.fx, (square[:, 1] - camera.cy) / camera.fy)
    truth = np.stack([camera.fx * xd + camera.cx, camera.fy * yd + camera.cy], axis=1)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8), truth


def corner_errors_px(detection, truth):
    c = detection.corners_px
    return np.linalg.norm(c[:, None, :] - truth[None], axis=2).min(axis=1)


@pytest.fixture(autouse=True)
def fresh_detectors():
    sweep._local.detectors = {}
    yield
    for det in sweep._local.detectors.values():
        det.close()
    sweep._local.detectors = {}


def test_edge_refinement_in_the_sweep_uses_the_frames_camera():
    image, truth = distorted_tag_image()
    config = DetectorConfig(family="tag36h11", bits_corrected=1, corner_refinement="edges")
    got = sweep._detector(config, None, CAMERA).detect(image)
    with make_detector(config, camera=CAMERA) as det:
        want = det.detect(image)
    with make_detector(config) as det:
        blind = det.detect(image)
    assert [d.id for d in got] == [d.id for d in want] == [5]
    assert np.array_equal(got[0].corners_px, want[0].corners_px)
    # measured on this image: 0.04-0.13 px with the camera, 1.9-3.0 px without it
    assert corner_errors_px(got[0], truth).max() < 0.3
    assert corner_errors_px(blind[0], truth).min() > 1.0


def test_detectors_are_keyed_by_the_camera_where_it_matters():
    edges = DetectorConfig(family="tag36h11", bits_corrected=1, corner_refinement="edges")
    plain = edges.replace(corner_refinement="none")
    pinhole = dataclasses.replace(CAMERA, k1=0.0, k2=0.0)
    a = sweep._detector(edges, None, CAMERA)
    assert sweep._detector(edges, None, dataclasses.replace(CAMERA)) is a    # equal camera, same detector
    b = sweep._detector(edges, None, pinhole)
    assert b is not a and a.camera == CAMERA and b.camera == pinhole
    # without the refinement the camera changes nothing: one detector (one decode table) for all
    p = sweep._detector(plain, None, CAMERA)
    assert sweep._detector(plain, None, pinhole) is p and p.camera is None
