"""The thesis lens at its own 640x480: rendered tag corners against the ground truth.

The outer tag (id 0, 0.366 m at the border) of the thesis's 24-inch tagCustom48h12 array at
2 m through the JeVois AR0135 125-degree lens (thesis Table 3.2), no sensor noise. Three
measurements per frame, each against the ground truth (``CameraModel.project``):

- ``raw``: libapriltag (the apriltag-python wheel) on the rendered image, its 0.5 px pixel
  offset removed. It fits straight lines to the tag's sides, which the lens curves, so part
  of its error is real and grows off axis;
- ``flat``: libapriltag on the image undistorted by ``cv2.undistort``, against the
  undistorted ground truth (straight sides again);
- ``edges``: ``deckmark.bench.detect``'s ``corner_refinement="edges"`` with the camera
  (sides located to sub-pixel, undistorted, fitted as lines, intersected, distorted back).

A wrong ray model (a rotation, a swapped tangential term) would show in ``flat`` and
``edges``; the line-fit bias shows only in ``raw``. Measured (llvm_ad_mono, 16 spp, the
off-axis frame below): rendered with the thesis lens's p1 and p2 swapped, ``edges`` is 0.52 px
from the true lens's truth; with them negated, 1.50 px; with the right lens, 0.017 px.
"""

import math
from pathlib import Path

import apriltag
import cv2
import numpy as np
import pytest

from deckmark.bench.detect import DetectorConfig, make_detector
from deckmark.render.frame import render_frame
from deckmark.render.load import load_scene

ROOT = Path(__file__).resolve().parents[1]
FACEON = ROOT / "scenarios/render/thesis-faceon.yaml"
SPP = 16
# camera turned 18 deg off the array and rolled 18 deg: the tag sits 20 deg off axis, toward
# an image corner, where the 125-degree lens bends its sides most
OFF_AXIS = {"pose.camera_pitch_deg": -72.0, "pose.camera_roll_deg": 18.0}


def _libapriltag(img: np.ndarray) -> dict:
    # the wheel's binding reports pixel (0, 0)'s centre at (0.5, 0.5); the truth uses OpenCV's (0, 0)
    return {d["id"]: np.array(d["lb-rb-rt-lt"]) - 0.5 for d in apriltag.apriltag("tagCustom48h12").detect(img)}


def _rotation_deg(found: np.ndarray, truth: np.ndarray) -> float:
    """Rotation (degrees) of the best-fitting similarity taking the true corners to the found ones."""
    a, b = truth - truth.mean(axis=0), found - found.mean(axis=0)
    return math.degrees(math.atan2(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), np.sum(a * b)))


# a check of the ray model, not of the sensor: linear numbers at the content-independent
# exposure, so that the sensor's response curve (sRGB by default) does not move the edges
LINEAR_SENSOR = {"sensor.response": "linear", "sensor.exposure_s": "sunlit-white"}


def measure(overrides: dict, out: Path) -> dict:
    s = load_scene(FACEON, overrides={"render.spp": SPP, **LINEAR_SENSOR, **overrides})
    rec = render_frame(s, out)
    cam = s.camera_model()
    img = cv2.imread(str(rec.png_path), cv2.IMREAD_GRAYSCALE)
    truth = np.array(rec.truth["tags"][0]["corners_px"])
    assert all(rec.truth["tags"][0]["corners_in_image"])
    raw = _libapriltag(img)
    assert 0 in raw, f"tag 0 not found with {overrides}"
    res = {"raw": np.abs(raw[0] - truth).max(), "raw_rotation_deg": _rotation_deg(raw[0], truth),
           "view_deg": rec.truth["view_angle_deg"]}
    with make_detector(DetectorConfig(corner_refinement="edges"), camera=cam) as det:
        found = det.detect(img).find("tagCustom48h12", 0)
    assert found is not None
    res["edges"] = np.abs(found.corners_px - truth).max()
    res["edges_rotation_deg"] = _rotation_deg(found.corners_px, truth)
    if cam.has_distortion:
        flat = _libapriltag(cv2.undistort(img, cam.K, cam.dist))
        assert 0 in flat
        res["flat"] = np.abs(flat[0] - cam.undistort_to_pixels(truth)).max()
    print(overrides, {k: round(float(v), 4) for k, v in res.items()})
    return res


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return tmp_path_factory.mktemp("lens640")


def test_face_on_and_tilted_corners_match_the_truth(out):
    # Measured (llvm_ad_mono, 16 spp), max |error| of a coordinate, px (at 32 spp edges
    # fell to 0.005 and 0.010: what is left at 16 spp is Monte Carlo noise on the edges):
    #   face-on          raw 0.095  flat 0.084  edges 0.019   best-fit rotation 0.009 deg
    #   deck tilted 30   raw 0.134  flat 0.063  edges 0.046   best-fit rotation 0.026 deg
    for overrides, raw_limit in (({}, 0.15), ({"pose.deck_pitch_deg": 30.0}, 0.2)):
        r = measure(overrides, out)
        assert r["raw"] < raw_limit and r["flat"] < 0.12 and r["edges"] < 0.08
        # the reported 0.45-degree rotation is not in the renders: the corners' best-fit
        # rotation is under 0.05 degrees (0.03 px at the tag's 36 px half-width)
        assert abs(r["raw_rotation_deg"]) < 0.05 and abs(r["edges_rotation_deg"]) < 0.05


def test_off_axis_line_fit_bias_is_physical(out):
    # Measured (llvm_ad_mono, 16 spp), max |error| of a coordinate, px:
    #   20 deg off axis, deck tilted 30   raw 0.386  flat 0.068  edges 0.017
    #   the same without distortion        raw 0.044              edges 0.035
    # libapriltag's straight lines miss the curved sides by ~0.4 px here (the size of the
    # bench's report); undistorted first, or refined with the lens, the corners are on the truth.
    lens = measure({**OFF_AXIS, "pose.deck_roll_deg": 30.0}, out)
    assert lens["raw"] > 0.2 and lens["flat"] < 0.12 and lens["edges"] < 0.08
    assert abs(lens["edges_rotation_deg"]) < 0.05
    pinhole = measure({**OFF_AXIS, "pose.deck_roll_deg": 30.0, "camera.distortion": False}, out)
    assert pinhole["raw"] < 0.08 and pinhole["edges"] < 0.08
