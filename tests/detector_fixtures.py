"""Shared by the tests of the other detectors: AprilTag 3.4.5's own test photos, a corner
matcher, and a tiny rendered frame of a tag36h11."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from deckmark.errors import MissingToolError


def upstream_photos():
    """(name, grey image, [(id, corners in OpenCV's convention)]) for AprilTag 3.4.5's test photos."""
    from deckmark.bench.armcost.toolchain import fetch_source

    try:
        data = fetch_source() / "test" / "data"
    except MissingToolError as exc:
        pytest.skip(f"AprilTag 3.4.5's source (its test photos) is not at hand: {exc}")
    photos = []
    for jpg in sorted(data.glob("*.jpg")):
        rows = []
        for line in jpg.with_suffix(".txt").read_text().splitlines():
            numbers = [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?", line)]
            # libapriltag's corners, pixel centres at +0.5
            rows.append((int(numbers[0]), np.array(numbers[1:9]).reshape(4, 2) - 0.5))
        photos.append((jpg.stem, cv2.imread(str(jpg), cv2.IMREAD_GRAYSCALE), rows))
    assert len(photos) == 3
    return photos


def match(found, reference, tol):
    """Pair every detection with a reference one of the same id, corners within ``tol``; returns the errors."""
    left = list(reference)
    errors = []
    for d in found:
        best = min(range(len(left)), key=lambda j: np.abs(left[j][1] - d.corners_px).max(), default=None)
        assert best is not None, f"detection of id {d.id} at {d.center_px} has no reference left"
        ref_id, ref_corners = left.pop(best)
        err = float(np.abs(ref_corners - d.corners_px).max())
        assert d.id == ref_id and err < tol, (d.id, ref_id, err)
        errors.append(err)
    return errors, left


ROOT = Path(__file__).resolve().parents[1]


def render_tiny_frame(out_dir: Path):
    """A 160x120 render (8 spp) of the 24-inch tag36h11 face-on at 1.5 m: (grey image, its tag's truth)."""
    import deckmark.render  # noqa: F401  (before mitsuba: it finds the LLVM Dr.Jit needs)
    from deckmark.render.frame import render_frame
    from deckmark.render.load import load_scene

    scene = load_scene(ROOT / "scenarios/render/thesis-faceon.yaml",
                       overrides={"camera.width_px": 160, "camera.height_px": 120, "camera.preset": "jevois-60deg",
                                  "marker.array": "tag36h11_24in", "pose.range_m": 1.5, "render.spp": 8})
    rec = render_frame(scene, out_dir)
    return cv2.imread(str(rec.png_path), cv2.IMREAD_GRAYSCALE), rec.truth["tags"][0]
