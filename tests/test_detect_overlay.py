"""Detections drawn against the truth: on a real rendered frame, through libapriltag, and from
``deckmark detect --overlay``."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from deckmark.bench.detect import DetectorConfig, make_detector
from deckmark.bench.detect.overlay import (DETECTED_RGB, FALSE_RGB, MISSED_RGB, TRUTH_RGB, draw_overlay,
                                           overlay_scale)
from deckmark.cli import main
from detector_fixtures import render_tiny_frame


@pytest.fixture(scope="module")
def frame(tmp_path_factory):
    """A real 160x120 render of a tag36h11 at 1.5 m (frames/<id>.png and .json), and what libapriltag finds."""
    out = tmp_path_factory.mktemp("overlay")
    image, tag = render_tiny_frame(out)
    with make_detector(DetectorConfig(family="tag36h11", bits_corrected=1)) as det:
        found = det.detect(image)
    assert [d.id for d in found] == [tag["id"]]
    return out, image, tag, found


def _near(rgb, colour, tol=30):
    return np.abs(rgb.astype(int) - np.asarray(colour)).max(axis=2) <= tol


def _scaled(corners, s):
    return (np.asarray(corners, float) + 0.5) * s - 0.5


def _hits_at(mask, points, radius):
    """How many of ``points`` have a pixel of ``mask`` within ``radius`` px."""
    hits = 0
    for u, v in points:
        u0, v0 = int(round(u)), int(round(v))
        hits += bool(mask[max(0, v0 - radius):v0 + radius + 1, max(0, u0 - radius):u0 + radius + 1].any())
    return hits


def test_truth_and_detection_are_drawn_at_the_true_corners(frame):
    _, image, tag, found = frame
    s = overlay_scale(image.shape[1])
    assert s == 3  # a 160 px frame is enlarged for legible text
    rgb = draw_overlay(image, found.detections, [tag])
    h, w = image.shape
    assert rgb.shape[1] == w * s and rgb.shape[0] > h * s  # the legend strip below
    body = rgb[: h * s]
    corners = _scaled(tag["corners_px"], s)
    radius = 3 * s  # within a few frame pixels
    assert _hits_at(_near(body, TRUTH_RGB), corners, radius) == 4
    assert _hits_at(_near(body, DETECTED_RGB), corners, radius) == 4
    assert not _near(body, MISSED_RGB, 12).any() and not _near(body, FALSE_RGB, 12).any()
    # nothing coloured far from the tag: the drawing is where the tag is
    centre, side = corners.mean(axis=0), np.linalg.norm(corners[0] - corners[1])
    yy, xx = np.mgrid[0:h * s, 0:w * s]
    far = np.hypot(xx - centre[0], yy - centre[1]) > 1.5 * side
    far[: 20 * s] = False  # the title line at the top
    assert not (_near(body, TRUTH_RGB) & far).any()


def test_a_missed_tag_and_a_false_detection_are_marked(frame):
    _, image, tag, found = frame
    s = overlay_scale(image.shape[1])
    h = image.shape[0] * s
    corners = _scaled(tag["corners_px"], s)
    missed = draw_overlay(image, [], [tag])[:h]
    assert _hits_at(_near(missed, MISSED_RGB), corners, 3 * s) == 4
    assert not _near(missed, DETECTED_RGB, 12).any()
    # the same quad read as another id: the true tag is missed and the detection is false
    d = found.detections[0]
    wrong = {"family": d.family, "id": d.id + 1, "corners_px": d.corners_px}
    rgb = draw_overlay(image, [wrong], [tag])[:h]
    assert _hits_at(_near(rgb, FALSE_RGB), _scaled(d.corners_px, s), 3 * s) == 4
    assert _hits_at(_near(rgb, MISSED_RGB), corners, 3 * s) == 4
    # without the truth the detection is drawn as found, nothing called missed or false
    alone = draw_overlay(image, found.detections)[:h]
    assert _hits_at(_near(alone, DETECTED_RGB), _scaled(d.corners_px, s), 3 * s) == 4
    assert not _near(alone, MISSED_RGB, 12).any() and not _near(alone, TRUTH_RGB).any()


def test_a_wide_frame_is_drawn_at_its_own_size(frame):
    _, image, tag, found = frame
    big = cv2.resize(image, (640, 480), interpolation=cv2.INTER_NEAREST)
    scale = 4.0
    tag4 = {**tag, "corners_px": (np.asarray(tag["corners_px"]) + 0.5) * scale - 0.5}
    rgb = draw_overlay(big, [], [tag4])
    assert overlay_scale(640) == 1 and rgb.shape[1] == 640
    assert _hits_at(_near(rgb[:480], MISSED_RGB), tag4["corners_px"], 3) == 4


def test_detect_overlay_reads_the_truth_beside_the_image(frame, tmp_path, capsys):
    out, _, _, _ = frame
    (png,) = [p for p in out.rglob("*.png")]
    assert png.with_suffix(".json").is_file()  # the render's truth, as frames/<id>.json
    lone = tmp_path / "lone" / "copy.png"
    lone.parent.mkdir()
    shutil.copy(png, lone)
    dest = tmp_path / "overlays"
    rc = main(["detect", str(png), str(lone), "--family", "tag36h11", "--overlay", str(dest)])
    assert rc == 0, capsys.readouterr().err
    with_truth = cv2.imread(str(dest / f"{png.stem}.overlay.png"))[..., ::-1]
    without = cv2.imread(str(dest / "copy.overlay.png"))[..., ::-1]
    body = slice(0, 120 * overlay_scale(160))
    assert _near(with_truth[body], TRUTH_RGB).sum() > 20
    assert not _near(without[body], TRUTH_RGB).any() and _near(without[body], DETECTED_RGB).sum() > 20


def test_detect_overlay_refuses_a_bad_folder_in_one_line(frame, tmp_path, capsys):
    out, _, _, _ = frame
    (png,) = [p for p in out.rglob("*.png")]
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    rc = main(["detect", str(png), "--family", "tag36h11", "--overlay", str(blocker / "sub")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--overlay" in err and "Traceback" not in err
    assert blocker.read_text() == "not a folder"
    rc = main(["detect", str(png), str(png), "--family", "tag36h11", "--overlay", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "distinct names" in err and not (tmp_path / "o").exists()


def test_a_truth_of_another_frame_size_is_refused(frame, tmp_path, capsys):
    out, _, _, _ = frame
    (png,) = [p for p in out.rglob("*.png")]
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), cv2.imread(str(png))[:60, :80])
    shutil.copy(png.with_suffix(".json"), small.with_suffix(".json"))
    rc = main(["detect", str(small), "--family", "tag36h11", "--overlay", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "160x120" in err and "80x60" in err and not (tmp_path / "o").exists()
