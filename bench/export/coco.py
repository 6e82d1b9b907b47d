"""COCO keypoints: one image per frame, one annotation per visible tag, its 4 corners as keypoints.

Layout of ``-o DIR``::

    DIR/annotations/keypoints.json   # the COCO document
    DIR/images/<readable name>.png   # the frames' 8-bit images, copied (or hard-linked)

Conventions (also written into the document's ``info.deckmark``):

- Categories: one per tag family, the tag's id an attribute of the annotation (``tag_id``).
  A COCO keypoint category fixes a keypoint schema (names, skeleton) that every instance
  shares, and that schema is the family's corner order; the id says which code was printed,
  not where the corners are. Keypoint tools expect a handful of such categories (pycocotools
  evaluates OKS per category; trainers build one head per schema), while a family has up to
  tens of thousands of ids. Matching ids is the bench's job (``results.parquet``).
- Keypoints: the 4 corners in the family's corner order (``markers/spec.py``): AprilTag's
  bottom-left, bottom-right, top-right, top-left; OpenCV's top-left, top-right, bottom-right,
  bottom-left for ArUco dictionaries.
- Pixels: COCO puts (0, 0) at the top-left corner of the top-left pixel; deckmark's truth
  (OpenCV's convention) at that pixel's centre. Every position written is the truth's + 0.5.
- Visibility: v = 0 (and x = y = 0, as COCO writes unlabelled points) for a corner the truth
  marks as not in the image; v = 1 for a corner in the image on a tag that something (spray,
  dome drops, the shadow's occluder) hides in part, which the truth records per tag, not per
  corner: the tag's visible fraction falls short of the fraction of it inside the image; v = 2
  otherwise. A corner in cast shadow stays 2: it is darker, not hidden (``shadow_fraction``
  is kept on the annotation).
- Annotations: every tag of which the truth sees some part (``visible_fraction > 0``) and whose
  border square reaches into the image. ``segmentation`` is that square's outline as the lens
  images it (edges sampled and projected with the distortion, at the frame's pose at its middle
  row), clipped to the image; ``bbox`` and ``area`` are that polygon's. Frames without a marker
  are images without annotations.
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path
from typing import Iterable

from deckmark import __version__

from .geometry import clip_to_rect, imaged, in_image_fraction, polygon_area, square_samples, tag_outline, to_camera
from .output import check_destination, place_file, staged_folder, write_json
from .source import ExportFrame, ExportSource, load_source

ANNOTATIONS = Path("annotations") / "keypoints.json"
IMAGES = "images"
APRILTAG_KEYPOINTS = ["bottom_left", "bottom_right", "top_right", "top_left"]
OPENCV_KEYPOINTS = ["top_left", "top_right", "bottom_right", "bottom_left"]
SKELETON = [[1, 2], [2, 3], [3, 4], [4, 1]]   # 1-based, around the square
COCO_OFFSET_PX = 0.5                          # COCO's pixel convention minus deckmark's


def _grid() -> int:
    from deckmark.render.groundtruth import GRID

    return GRID


def categories(families: Iterable[str]) -> list[dict]:
    """COCO categories, one per family, ids from 1 in the families' sorted order."""
    from deckmark.markers.draw import is_aruco

    out = []
    for i, fam in enumerate(sorted(set(families)), start=1):
        aruco = is_aruco(fam)
        out.append({"id": i, "name": fam, "supercategory": "fiducial",
                    "keypoints": list(OPENCV_KEYPOINTS if aruco else APRILTAG_KEYPOINTS),
                    "skeleton": [list(e) for e in SKELETON],
                    "corner_order": "opencv" if aruco else "apriltag"})
    return out


def hidden_fraction(frame: ExportFrame, tag: dict) -> float:
    """Share of the tag inside the image yet hidden: its in-image fraction minus the truth's visible one.

    Counted on the grid the truth counts on, at the frame's pose; 0 where nothing in the frame
    can hide a tag (then a shortfall is the image's edge alone, or a rolling shutter's row times).
    """
    if not frame.may_hide:
        return 0.0
    placed = frame.array.tag(tag["family"], tag["id"])
    pts = square_samples(placed.center_m, placed.total_size_m / 2, _grid())
    return max(0.0, in_image_fraction(frame.camera, frame.T_cam_array, pts) - float(tag["visible_fraction"]))


def tag_annotation(frame: ExportFrame, tag: dict) -> dict | None:
    """The COCO annotation of one tag of a frame (no ids yet), or None where it is not to be annotated.

    Parameters
    ----------
    frame : ExportFrame
    tag : dict
        One of the frame's truth tags.

    Returns
    -------
    dict or None
        ``keypoints`` (12 numbers, COCO pixels), ``num_keypoints``, ``bbox`` ([x, y, w, h], COCO
        pixels), ``area`` (square pixels), ``segmentation`` (one polygon), ``iscrowd`` and the
        deckmark attributes ``family``, ``tag_id``, ``level``, ``visible_fraction``,
        ``hidden_fraction``, ``shadow_fraction``, ``corners_px`` (all four corners where the lens
        images them, COCO pixels, else null; beyond the image too) and ``px_per_cell``.
    """
    if tag["visible_fraction"] <= 0.0:
        return None
    cam = frame.camera
    placed = frame.array.tag(tag["family"], tag["id"])
    outline = tag_outline(cam, frame.T_cam_array, placed.corners_m) + COCO_OFFSET_PX
    clipped = clip_to_rect(outline, 0.0, 0.0, float(cam.width_px), float(cam.height_px))
    area = polygon_area(clipped)
    if len(clipped) < 3 or area <= 0.0:
        return None
    hidden = hidden_fraction(frame, tag)
    # half a grid sample: less is the sampling's own jitter, not a hidden part
    occluded = hidden > 0.5 / _grid() ** 2
    keypoints: list[float] = []
    for (u, v), inside in zip(tag["corners_px"], tag["corners_in_image"]):
        keypoints += [u + COCO_OFFSET_PX, v + COCO_OFFSET_PX, 1 if occluded else 2] if inside else [0.0, 0.0, 0]
    lens_images = imaged(cam, to_camera(frame.T_cam_array, placed.corners_m))
    corners = [[u + COCO_OFFSET_PX, v + COCO_OFFSET_PX] if ok and u is not None and v is not None else None
               for (u, v), ok in zip(tag["corners_px"], lens_images)]
    x0, y0 = clipped.min(axis=0)
    x1, y1 = clipped.max(axis=0)
    return {
        "keypoints": keypoints, "num_keypoints": int(sum(1 for k in keypoints[2::3] if k > 0)),
        "bbox": [float(x0), float(y0), float(x1 - x0), float(y1 - y0)], "area": area,
        "segmentation": [[float(c) for c in clipped.ravel()]], "iscrowd": 0,
        "family": tag["family"], "tag_id": int(tag["id"]), "level": int(tag["level"]),
        "visible_fraction": float(tag["visible_fraction"]), "hidden_fraction": hidden,
        "shadow_fraction": float(tag["shadow_fraction"]), "corners_px": corners,
        "px_per_cell": tag.get("px_per_cell"),
    }


def image_entry(frame: ExportFrame, image_id: int) -> dict:
    """The COCO image entry of a frame: its readable file name and where it came from."""
    return {"id": image_id, "file_name": f"{frame.name}.png", "width": frame.camera.width_px,
            "height": frame.camera.height_px, "deckmark_frame_id": frame.frame_id, "scenario": frame.scenario,
            "layout": frame.layout, "frame_index": frame.frame_index, "array_name": frame.truth["array_name"],
            "range_m": frame.range_m, "is_negative": frame.is_negative, "camera": frame.camera.name}


def coco_document(source: ExportSource, *, progress: bool = False) -> dict:
    """The COCO keypoints document of a checked source (images in its order, ids from 1)."""
    from tqdm import tqdm

    cats = categories(source.families)
    cat_id = {c["name"]: c["id"] for c in cats}
    images, annotations = [], []
    for image_id, frame in enumerate(tqdm(source.frames, desc="export coco", unit="frame", disable=not progress,
                                          leave=False), start=1):
        images.append(image_entry(frame, image_id))
        for tag in frame.tags:
            ann = tag_annotation(frame, tag)
            if ann is not None:
                annotations.append({"id": len(annotations) + 1, "image_id": image_id,
                                    "category_id": cat_id[tag["family"]], **ann})
    info = {"description": f"deckmark ground truth of {source.root}", "version": __version__,
            "year": _dt.date.today().year, "contributor": "deckmark",
            "date_created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "deckmark": {"source": str(source.root), "source_kind": source.kind,
                         "pixel_convention": "COCO: (0, 0) is the top-left corner of the top-left pixel; "
                                             "deckmark's truth + 0.5",
                         "categories": "one per tag family; the tag's id is the annotation's tag_id",
                         "visibility": "0 not in the image (x = y = 0); 1 in the image on a tag partly hidden "
                                       "(spray, dome drops, occluder); 2 visible (cast shadow included)",
                         "outline": "the tag's border square imaged through the lens distortion at the frame's "
                                    "middle-row pose, clipped to the image"}}
    return {"info": info, "licenses": [], "images": images, "annotations": annotations, "categories": cats}


def export_coco(run_dir: str | Path, out_dir: str | Path, *, link: bool = False, force: bool = False,
                frames_dir: str | Path | None = None, array_dirs: Iterable[Path] = (),
                progress: bool = True) -> dict:
    """Write a render folder or bench run as a COCO keypoints data set.

    Parameters
    ----------
    run_dir : path
        A render folder or bench run (:func:`load_source`).
    out_dir : path
        The data set's folder; created whole or not at all.
    link : bool
        Hard-link the images instead of copying them (copies where links are not possible).
    force : bool
        Replace ``out_dir`` if it exists and is not empty.
    frames_dir, array_dirs
        See :func:`load_source`.
    progress : bool
        Progress bars on stderr.

    Returns
    -------
    dict
        ``out_dir``, ``images``, ``annotations``, ``categories`` (counts) and ``annotations_file``.
    """
    out = check_destination(out_dir, force=force, source=Path(run_dir))
    source = load_source(run_dir, frames_dir=frames_dir, array_dirs=array_dirs, progress=progress)
    from tqdm import tqdm

    doc = coco_document(source, progress=progress)
    with staged_folder(out) as tmp:
        for frame in tqdm(source.frames, desc="export coco: images", unit="image", disable=not progress,
                          leave=False):
            place_file(frame.png_path, tmp / IMAGES / f"{frame.name}.png", link=link)
        write_json(tmp / ANNOTATIONS, doc, indent=None)
    return {"out_dir": str(out), "images": len(doc["images"]), "annotations": len(doc["annotations"]),
            "categories": len(doc["categories"]), "annotations_file": str(out / ANNOTATIONS)}
