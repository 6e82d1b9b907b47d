"""AprilTag 3.4.5's own test photos and a matcher, shared by the tests of the other detectors."""

from __future__ import annotations

import re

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
