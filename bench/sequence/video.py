"""Each sequence as an MP4: the rendered frames with truth, detections and the filtered pose drawn on.

Per frame (written while the run has the detections in hand, ``overlay_frame``): the
ground-truth tag corners (green), the detected corners and ids (orange), the array's
outline where the filter puts it (blue: the UKF's deck pose through the camera mount and
the array's place on the deck, projected through the camera model), and a line of text:
time, range, raw and filtered position error. ``write_mp4`` joins a sequence's overlays at
the rate they were sampled, through OpenCV's video writer (MPEG-4 Part 2, ``mp4v``, in the
FFmpeg OpenCV's wheel carries: no further dependency).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.frames import invert_T, transform_points

GREEN, ORANGE, BLUE = (0, 200, 0), (0, 140, 255), (255, 120, 0)      # BGR
# beyond this many pixels from the origin a point does not fit OpenCV's int32 drawing (a tag
# corner projected from just in front of the lens): such an outline is left out, not drawn
# as a stray line from a wrapped coordinate
MAX_DRAW_PX = 1e6


def _poly(img, pts, colour, closed=True) -> bool:
    """Draw a polyline of pixel points; False (nothing drawn) if any point is not finite or too far out."""
    import cv2

    pts = np.asarray(pts, float)
    if not (np.all(np.isfinite(pts)) and np.all(np.abs(pts) < MAX_DRAW_PX)):
        return False
    cv2.polylines(img, [np.round(pts).astype(np.int32).reshape(-1, 1, 2)], closed, colour, 1, cv2.LINE_AA)
    return True


def overlay_frame(image: np.ndarray, truth: dict, detections, camera, T_cam_array_filtered: np.ndarray | None,
                  array, text: str) -> np.ndarray:
    """The frame (gray, uint8) as BGR with truth, detections and the filtered array outline drawn."""
    import cv2

    img = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    for tag in truth.get("tags") or []:
        _poly(img, tag["corners_px"], GREEN)
    for d in detections:
        _poly(img, d.corners_px, ORANGE)
        c = np.asarray(d.center_px, float)
        cv2.putText(img, str(d.id), (int(c[0]) + 3, int(c[1]) - 3), cv2.FONT_HERSHEY_SIMPLEX, 0.4, ORANGE, 1,
                    cv2.LINE_AA)
    if T_cam_array_filtered is not None and array is not None:
        w, h = array.width_m / 2, array.height_m / 2
        edge = np.concatenate([np.stack([np.linspace(a[0], b[0], 16), np.linspace(a[1], b[1], 16), np.zeros(16)], 1)
                               for a, b in (((-w, -h), (w, -h)), ((w, -h), (w, h)), ((w, h), (-w, h)),
                                            ((-w, h), (-w, -h)))])
        p = transform_points(T_cam_array_filtered, edge)
        if np.all(p[:, 2] > 0.01):
            _poly(img, camera.project(p), BLUE)
    cv2.putText(img, text, (4, img.shape[0] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.35 if img.shape[1] < 400 else 0.5,
                (255, 255, 255), 1, cv2.LINE_AA)
    return img


def filtered_T_cam_array(x: np.ndarray, T_V_C: np.ndarray, T_deck_array: np.ndarray) -> np.ndarray:
    """The array's pose in the camera where the filter's state puts the deck."""
    from .ukf import pose_from_state

    return invert_T(T_V_C) @ pose_from_state(x) @ T_deck_array


def write_mp4(frames: list[Path], path: Path, fps: float) -> Path:
    """Join overlay PNGs into an MP4 at ``fps`` frames per second."""
    import cv2

    if not frames:
        raise DeckmarkError("no frames to write", source=str(path))
    first = cv2.imread(str(frames[0]))
    h, w = first.shape[:2]
    tmp = path.with_name(path.stem + ".part.mp4")
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    if not writer.isOpened():
        raise DeckmarkError("OpenCV cannot write MP4 here (its FFmpeg backend is missing)", source=str(path))
    try:
        for f in frames:
            writer.write(cv2.imread(str(f)))
    finally:
        writer.release()
    tmp.replace(path)
    return path
