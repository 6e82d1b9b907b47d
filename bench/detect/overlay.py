"""A frame with its detections drawn against the ground truth, so a user sees why a tag was missed.

Colours (Okabe-Ito, tellable apart by colour-blind readers and in grey print):

- truth: sky blue outline, round corners; its id, and how much of it was visible when partly hidden;
- a detection of a true tag: orange outline, square corners, with ``id N  e.ee px`` (the RMS
  distance of its corners to the true ones, in pixels of the frame, as ``corner_err_px`` of the
  bench's results);
- a true tag nobody detected: vermilion, crossed, ``id N missed``;
- a false detection (no true tag of its family and id under it): reddish purple, crossed, ``false id N``.

A detection is paired with a true tag as the bench pairs them (``bench/metrics.py``): same
family without a subset suffix, same id, centre within ``match_radius`` tag sides of the true
centre, the smallest corner error winning; the pairing here only decides what is drawn.

A frame under ``min_width_px`` wide is enlarged by a whole factor (nearest neighbour, each
frame pixel a block) before drawing, so that text stays legible on a 160x120 frame; frame
pixel (u, v) (OpenCV's convention, centres at integers) lands at ``((u + 0.5) s - 0.5,
(v + 0.5) s - 0.5)``. A legend strip is added below the frame.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from deckmark.errors import DeckmarkError

TRUTH_RGB = (86, 180, 233)        # sky blue
DETECTED_RGB = (230, 159, 0)      # orange
MISSED_RGB = (213, 94, 0)         # vermilion
FALSE_RGB = (204, 121, 167)       # reddish purple
MIN_WIDTH_PX = 480                # below this a frame is enlarged for legible text
_SHIFT = 4                        # OpenCV draws at 1/16 px with shift=4: sub-pixel corners stay put


def _get(obj: Any, name: str, default: Any = None) -> Any:
    return obj.get(name, default) if isinstance(obj, dict) else getattr(obj, name, default)


def _base(family: str) -> str:
    family = str(family).strip()
    return family.split("[", 1)[0] if family.endswith("]") else family


def corner_rms_px(a: np.ndarray, b: np.ndarray) -> float:
    """RMS distance between corresponding corners of two quads (4, 2), pixels."""
    return float(np.sqrt(np.mean(np.sum((np.asarray(a, float) - np.asarray(b, float)) ** 2, axis=1))))


def pair_detections(truth_tags: Sequence[dict], detections: Sequence[Any], match_radius: float = 0.35
                    ) -> tuple[list[int | None], list[int]]:
    """For each true tag the index of its detection (or None), and the indices of false detections.

    Parameters
    ----------
    truth_tags : sequence of dict
        ``family``, ``id`` and ``corners_px`` (4x2, pixels) of each tag, as a frame's truth JSON holds them.
    detections : sequence
        Detection records or dicts with ``family``, ``id`` and ``corners_px`` (4x2, pixels).
    match_radius : float
        How far a detection's centre may lie from the true centre, in tag sides.
    """
    quads = [np.asarray(_get(d, "corners_px"), float).reshape(4, 2) for d in detections]
    used = [False] * len(quads)
    paired: list[int | None] = []
    for tag in truth_tags:
        true = np.asarray(tag["corners_px"], float).reshape(4, 2)
        side = float(np.mean(np.linalg.norm(true - np.roll(true, -1, axis=0), axis=1)))
        best, best_err = None, math.inf
        for j, (d, quad) in enumerate(zip(detections, quads)):
            if used[j] or _base(_get(d, "family")) != _base(tag["family"]) or int(_get(d, "id")) != int(tag["id"]):
                continue
            if not np.isfinite(side) or np.linalg.norm(quad.mean(0) - true.mean(0)) > match_radius * side:
                continue
            err = corner_rms_px(quad, true)
            if err < best_err:
                best, best_err = j, err
        if best is not None:
            used[best] = True
        paired.append(best)
    return paired, [j for j, u in enumerate(used) if not u]


def overlay_scale(width_px: int, min_width_px: int = MIN_WIDTH_PX) -> int:
    """The whole factor a frame ``width_px`` wide is enlarged by before drawing (1 when wide enough)."""
    return max(1, math.ceil(min_width_px / max(1, int(width_px))))


def _rgb(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"expected an 8-bit image, got {img.dtype}")
    if img.ndim == 2:
        return np.repeat(img[..., None], 3, axis=2)
    if img.ndim == 3 and img.shape[2] in (3, 4):
        return np.ascontiguousarray(img[..., :3])
    raise ValueError(f"expected a grey or RGB image, got shape {img.shape}")


def _draw_quad(canvas, quad_px: np.ndarray, scale: int, colour, thickness: int, *, squares: bool, cross: bool) -> None:
    import cv2

    if not np.all(np.isfinite(quad_px)):
        return
    pts = np.round(((quad_px + 0.5) * scale - 0.5) * (1 << _SHIFT)).astype(np.int32)
    cv2.polylines(canvas, [pts.reshape(-1, 1, 2)], True, colour, thickness, cv2.LINE_AA, _SHIFT)
    r = max(2, thickness + 1) << _SHIFT
    for p in pts:
        if squares:
            cv2.rectangle(canvas, tuple(p - r), tuple(p + r), colour, thickness, cv2.LINE_AA, _SHIFT)
        else:
            cv2.circle(canvas, tuple(p), r, colour, thickness, cv2.LINE_AA, _SHIFT)
    if cross:
        for a, b in ((0, 2), (1, 3)):
            cv2.line(canvas, tuple(pts[a]), tuple(pts[b]), colour, thickness, cv2.LINE_AA, _SHIFT)


def _text(canvas, text: str, anchor: tuple[float, float], colour, font_scale: float) -> None:
    """Text on a dark box (legible on white paint and on dark deck alike), kept inside the canvas."""
    import cv2

    thickness = max(1, round(font_scale * 2))
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, font_scale, thickness)
    pad = 2 + thickness
    x = int(min(max(anchor[0], pad), canvas.shape[1] - w - pad))
    y = int(min(max(anchor[1], h + pad), canvas.shape[0] - base - pad))
    cv2.rectangle(canvas, (x - pad, y - h - pad), (x + w + pad, y + base + pad // 2), (25, 25, 25), -1)
    cv2.putText(canvas, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, font_scale, colour, thickness, cv2.LINE_AA)


def draw_overlay(image: np.ndarray, detections: Iterable[Any], truth_tags: Sequence[dict] | None = None, *,
                 match_radius: float = 0.35, min_width_px: int = MIN_WIDTH_PX, title: str = "") -> np.ndarray:
    """The frame as an RGB image with the detections, and the truth when given, drawn on it.

    Parameters
    ----------
    image : ndarray
        The frame, 8-bit grey (H, W) or RGB (H, W, 3).
    detections : iterable
        What the detector reported: Detection records or dicts with ``family``, ``id`` and
        ``corners_px`` (4x2, pixels, OpenCV's convention).
    truth_tags : sequence of dict, optional
        The frame's true tags (``tags`` of the render's ``frames/<id>.json``): ``family``, ``id``,
        ``corners_px`` and optionally ``visible_fraction``. Without it only the detections are drawn.
    match_radius : float
        Pairing distance, in tag sides (see the module's text).
    min_width_px : int
        Frames narrower than this are enlarged by a whole factor (:func:`overlay_scale`).
    title : str
        A line of text for the top of the frame (frame id, range); empty for none.

    Returns
    -------
    ndarray
        (H s + legend, W s, 3) uint8 RGB, ``s = overlay_scale(W, min_width_px)``.
    """
    rgb = _rgb(image)
    detections = list(detections)
    scale = overlay_scale(rgb.shape[1], min_width_px)
    canvas = np.ascontiguousarray(np.kron(rgb, np.ones((scale, scale, 1), np.uint8)) if scale > 1 else rgb.copy())
    width = canvas.shape[1]
    font = max(0.45, width / 1000.0)
    thick = max(1, round(width / 640.0))
    truth_tags = list(truth_tags or [])
    paired, false = pair_detections(truth_tags, detections, match_radius) if truth_tags else ([], list(range(len(detections))))

    def label_at(quad: np.ndarray) -> tuple[float, float]:
        # above the quad's top edge, at its left: where the text covers least of the tag
        q = (quad + 0.5) * scale - 0.5
        return float(np.nanmin(q[:, 0])), float(np.nanmin(q[:, 1])) - 4 * thick

    # false detections first, one step wider, and labelled below their quad: one that sits on a
    # true tag (a wrong id) stays visible under that tag's outline and label
    known = bool(truth_tags)
    for j in false:
        quad = np.asarray(_get(detections[j], "corners_px"), float).reshape(4, 2)
        colour = FALSE_RGB if known else DETECTED_RGB
        _draw_quad(canvas, quad, scale, colour, thick + 1 if known else thick, squares=True, cross=known)
        q = (quad + 0.5) * scale - 0.5
        _text(canvas, f"{'false ' if known else ''}id {int(_get(detections[j], 'id'))}",
              (float(np.nanmin(q[:, 0])), float(np.nanmax(q[:, 1])) + 16 * font / 0.45 + 4 * thick), colour, font)
    for tag, j in zip(truth_tags, paired):
        true = np.asarray(tag["corners_px"], float).reshape(4, 2)
        if not np.all(np.isfinite(true)):
            continue
        visible = _get(tag, "visible_fraction")
        hidden = f" ({100 * visible:.0f} % visible)" if visible is not None and visible < 0.99 else ""
        if j is None:
            _draw_quad(canvas, true, scale, MISSED_RGB, thick, squares=False, cross=True)
            _text(canvas, f"id {int(tag['id'])} missed{hidden}", label_at(true), MISSED_RGB, font)
            continue
        found = np.asarray(_get(detections[j], "corners_px"), float).reshape(4, 2)
        # the detection under the truth, one step wider: where the two coincide both stay visible
        _draw_quad(canvas, found, scale, DETECTED_RGB, thick + 1, squares=True, cross=False)
        _draw_quad(canvas, true, scale, TRUTH_RGB, thick, squares=False, cross=False)
        _text(canvas, f"id {int(tag['id'])}  {corner_rms_px(found, true):.2f} px{hidden}", label_at(true),
              DETECTED_RGB, font)
    if title:
        _text(canvas, title, (4, 0), (255, 255, 255), font)
    return np.concatenate([canvas, _legend(width, font, thick, with_truth=bool(truth_tags))], axis=0)


def _legend(width: int, font: float, thick: int, *, with_truth: bool) -> np.ndarray:
    """A white strip naming the colours, wrapped onto as many rows as the width needs."""
    import cv2

    entries = ([("truth", TRUTH_RGB), ("detected (corner RMS error)", DETECTED_RGB), ("missed", MISSED_RGB),
                ("false detection", FALSE_RGB)] if with_truth else [("detected (no truth given)", DETECTED_RGB)])
    weight = max(1, round(font * 2))
    box = 14 * thick
    (_, text_h), _ = cv2.getTextSize("Ag", cv2.FONT_HERSHEY_SIMPLEX, font, weight)
    row_h = max(text_h, box) + 10
    rows, row, x = [], [], 6
    for text, colour in entries:
        w = box + 4 + cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, font, weight)[0][0] + 14
        if row and x + w > width:
            rows.append(row)
            row, x = [], 6
        row.append((x, text, colour))
        x += w
    rows.append(row)
    strip = np.full((row_h * len(rows) + 4, width, 3), 255, np.uint8)
    for r, items in enumerate(rows):
        mid = r * row_h + row_h // 2 + 2
        for x, text, colour in items:
            cv2.rectangle(strip, (x, mid - box // 2), (x + box, mid + box // 2), colour, -1)
            cv2.putText(strip, text, (x + box + 4, mid + text_h // 2), cv2.FONT_HERSHEY_SIMPLEX, font, (0, 0, 0),
                        weight, cv2.LINE_AA)
    return strip


def read_truth_beside(image_path: str | Path, size_px: tuple[int, int] | None = None) -> list[dict] | None:
    """The true tags of a rendered frame from the truth JSON beside it (``frames/<id>.json``), or None.

    A JSON file there that is not a frame's truth (no ``tags`` list) is not used; one that cannot
    be read, or whose camera is another size than ``size_px`` (width, height of the image), is refused.
    """
    import json

    path = Path(image_path).with_suffix(".json")
    if not path.is_file():
        return None
    try:
        truth = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DeckmarkError(f"the truth JSON beside the image cannot be read: {exc}", source=str(path)) from None
    if not isinstance(truth, dict) or not isinstance(truth.get("tags"), list):
        return None
    camera = truth.get("camera") if isinstance(truth.get("camera"), dict) else {}
    if size_px is not None and {"width_px", "height_px"} <= set(camera) \
            and (int(camera["width_px"]), int(camera["height_px"])) != tuple(size_px):
        raise DeckmarkError(f"the truth is of a {camera['width_px']}x{camera['height_px']} frame, the image beside it "
                            f"{size_px[0]}x{size_px[1]}; expected the frame's own truth", source=str(path),
                            field="camera")
    tags = truth["tags"]
    for i, tag in enumerate(tags):
        if not isinstance(tag, dict) or not {"family", "id", "corners_px"} <= set(tag) \
                or np.asarray(tag["corners_px"], dtype=object).shape != (4, 2):
            raise DeckmarkError("expected family, id and corners_px (4 x 2 pixels) in each tag of a frame's truth",
                                source=str(path), field=f"tags[{i}]")
    return tags


def check_overlay_folder(folder: str | Path, images: Sequence[str]) -> dict[str, Path]:
    """Where each image's overlay goes (``DIR/<image name>.overlay.png``), refusing before any work
    a DIR that cannot be a folder and two images that would write one file."""
    from deckmark.store import check_output_folder

    check_output_folder(folder, "--overlay")
    out: dict[str, Path] = {}
    for image in images:
        target = Path(folder) / f"{Path(image).stem}.overlay.png"
        if target in out.values():
            raise DeckmarkError(f"two images named {Path(image).stem!r} would write one overlay, {target}; "
                                "expected images with distinct names", source=image, field="--overlay")
        out[image] = target
    return out


def write_overlay(path: str | Path, rgb: np.ndarray) -> Path:
    """An RGB overlay as a PNG, written atomically (its folder made if missing)."""
    import cv2

    from deckmark.store import atomic_write_bytes

    ok, png = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:
        raise DeckmarkError("OpenCV could not encode the overlay as PNG", source=str(path), field="--overlay")
    return atomic_write_bytes(path, png.tobytes())
