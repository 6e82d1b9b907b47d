"""BOP: the frames as a BOP-scenewise data set (the BOP toolkit's ``docs/bop_datasets_format.md``).

Layout of ``-o DIR``::

    DIR/camera.json                          # when every image shares one pinhole camera
    DIR/test_targets_bop19.json              # the images where the array is in view
    DIR/models/models_info.json              # each array's 3D bounding box and diameter, mm
    DIR/models/obj_<obj_id:06d>.ply          # each array as a flat rectangle (ASCII PLY, normals), mm
    DIR/<split>/<scene_id:06d>/scene_camera.json  # per image: cam_K, depth_scale, cam_R_w2c, cam_t_w2c
    DIR/<split>/<scene_id:06d>/scene_gt.json      # per image: obj_id, cam_R_m2c, cam_t_m2c (mm)
    DIR/<split>/<scene_id:06d>/scene_gt_tags.json # deckmark's own: each tag's corners in the pinhole image
    DIR/<split>/<scene_id:06d>/gray/<im_id:06d>.png   # (rgb/ for a colour image)
    DIR/deckmark_export.json                 # obj_id -> array, scene_id -> scenario and layout, image -> frame

Mapping:

- Object: one BOP object per marker array (obj_id from 1 in the arrays' sorted names), a flat
  rectangle of the printed size including the quiet zone. Its frame is deckmark's array frame
  (ARCHITECTURE.md): origin at the print's centre, x right, y down as the print is viewed,
  z into the print. That is the frame BOP's 3D bounding box is centred on; BOP's habit of
  "z up" is not followed, so that ``cam_R_m2c``/``cam_t_m2c`` are the truth's ``T_cam_array``
  unchanged (translation in mm) and poses compare with the bench's ``poses.parquet``. The model
  is untextured: no BOP symmetry is listed, since the codes break every one.
- Scenes: one per (scenario, layout) of a bench run, one per (scene name, array) of a render
  folder; frames without a marker form a scene of their own (``negatives``) with empty
  ``scene_gt`` entries. World frame (``cam_R_w2c``, ``cam_t_w2c``): the deck frame.
- Lens distortion: BOP's ``cam_K`` is a pinhole camera, and the toolkit projects, renders and
  scores with it alone (BOP 2024's ``cam_model`` replaces it only for the Hand Tracking
  Toolkit's fisheye models, which Brown-Conrady is not). A distortion coefficient in an extra
  field would be ignored, and the thesis lens (k1 = -0.428) moves a corner by tens of pixels
  near the edge, so every error the toolkit computes would be wrong there. The images are
  therefore undistorted (OpenCV, bilinear) to a stated pinhole K: the camera's own K with the
  focal lengths times ``pinhole_scale`` (below 1 keeps more of a wide lens's periphery, at
  a lower resolution in the centre), same principal point and size; pixels with no ray (outside
  the distorted image, beyond the lens's fold) are black. The ground-truth corners are moved
  into that image with the same model (``scene_gt_tags.json``). A camera without distortion
  at scale 1 keeps its images byte for byte.
- Depth: none is rendered, so there is no ``depth/`` folder; ``depth_scale`` is 1.0 (mm).
- Targets: ``test_targets_bop19.json`` lists the images in which the array is in front of the
  camera inside the pinhole image and some tag is at least partly visible in the truth.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Iterable

import numpy as np

from deckmark.errors import DeckmarkError

from .geometry import imaged, pinhole_K, to_camera, undistort_image, undistort_points
from .output import check_destination, place_file, staged_folder, write_json, write_json_rows
from .source import ExportFrame, ExportSource, load_source

M_TO_MM = 1000.0
TARGET_GRID = 9     # points per side of the array checked for being inside the pinhole image


def scene_key(frame: ExportFrame) -> tuple[str, str]:
    """The BOP scene a frame belongs to: (scenario or scene name, layout or array)."""
    return (frame.scenario if frame.scenario is not None else frame.truth["scene"]["name"], frame.layout)


def model_info(spec) -> dict:
    """BOP ``models_info`` entry of an array: its 3D bounding box and diameter, mm."""
    w, h = spec.width_m * M_TO_MM, spec.height_m * M_TO_MM
    return {"diameter": math.hypot(w, h), "min_x": -w / 2, "min_y": -h / 2, "min_z": 0.0,
            "size_x": w, "size_y": h, "size_z": 0.0}


def model_ply(spec) -> str:
    """The array as an ASCII PLY: a rectangle in the array frame's z = 0 plane, mm.

    The printed face is seen from z < 0 (z points into the print), so the normals are -z and
    the faces wind counter-clockwise seen from there.
    """
    w, h = spec.width_m * M_TO_MM / 2, spec.height_m * M_TO_MM / 2
    verts = [(-w, -h), (w, -h), (w, h), (-w, h)]
    lines = ["ply", "format ascii 1.0", f"comment deckmark marker array {spec.name}, array frame, mm",
             "element vertex 4", "property float x", "property float y", "property float z",
             "property float nx", "property float ny", "property float nz",
             "element face 2", "property list uchar int vertex_indices", "end_header"]
    lines += [f"{x:.6f} {y:.6f} 0 0 0 -1" for x, y in verts]
    lines += ["3 0 3 2", "3 0 2 1"]
    return "\n".join(lines) + "\n"


def pose_entry(T: np.ndarray) -> tuple[list[float], list[float]]:
    """(R row-wise, t in mm) of a 4x4 transform in metres, as BOP writes them."""
    return [float(v) for v in T[:3, :3].ravel()], [float(v) * M_TO_MM for v in T[:3, 3]]


def tag_corners(frame: ExportFrame, scale: float) -> list[dict]:
    """Each tag's truth corners moved into the pinhole image (OpenCV's pixel convention).

    A corner the lens does not image (behind the camera, beyond the fold) is null; ``in_image``
    says whether each lies inside the pinhole image.
    """
    cam = frame.camera
    out = []
    for tag in frame.tags:
        placed = frame.array.tag(tag["family"], tag["id"])
        ok = imaged(cam, to_camera(frame.T_cam_array, placed.corners_m))
        uv = np.array([[np.nan, np.nan] if c[0] is None or c[1] is None else c for c in tag["corners_px"]], float)
        pin, valid = undistort_points(cam, uv, scale)
        valid &= ok
        inside = valid & (pin[:, 0] >= -0.5) & (pin[:, 0] <= cam.width_px - 0.5) \
            & (pin[:, 1] >= -0.5) & (pin[:, 1] <= cam.height_px - 0.5)
        out.append({"family": tag["family"], "tag_id": int(tag["id"]), "level": int(tag["level"]),
                    "corners_px": [[float(u), float(v)] if good else None for (u, v), good in zip(pin, valid)],
                    "in_image": [bool(b) for b in inside], "visible_fraction": float(tag["visible_fraction"])})
    return out


def is_target(frame: ExportFrame, scale: float) -> bool:
    """Whether the array is in front of the camera inside the pinhole image and partly visible."""
    if frame.is_negative or not any(t["visible_fraction"] > 0 for t in frame.tags):
        return False
    spec = frame.array
    g = np.linspace(-0.5, 0.5, TARGET_GRID)
    X, Y = np.meshgrid(g * spec.width_m, g * spec.height_m)
    pc = to_camera(frame.T_cam_array, np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1))
    front = pc[:, 2] > 0
    if not front.any():
        return False
    K = pinhole_K(frame.camera, scale)
    uv = (pc[front] @ K.T)[:, :2] / pc[front, 2:3]
    w, h = frame.camera.width_px, frame.camera.height_px
    return bool(np.any((uv[:, 0] >= -0.5) & (uv[:, 0] <= w - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= h - 0.5)))


def _write_image(frame: ExportFrame, folder: Path, im_id: int, scale: float, link: bool) -> str:
    """The frame's image, undistorted to the pinhole K, into gray/ or rgb/; returns the subfolder."""
    import cv2

    cam = frame.camera
    image = cv2.imread(str(frame.png_path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DeckmarkError("cannot be decoded as a PNG; expected the frame's 8-bit image", source=str(frame.png_path))
    if image.shape[:2] != (cam.height_px, cam.width_px):
        raise DeckmarkError(f"is {image.shape[1]}x{image.shape[0]} px; expected the {cam.width_px}x{cam.height_px} "
                            "its truth's camera gives", source=str(frame.png_path))
    sub = "gray" if image.ndim == 2 else "rgb"
    dst = folder / sub / f"{im_id:06d}.png"
    if not cam.has_distortion and scale == 1.0:
        place_file(frame.png_path, dst, link=link)
        return sub
    ok, data = cv2.imencode(".png", undistort_image(image, cam, scale))
    if not ok:
        raise RuntimeError(f"PNG encoding failed for {frame.png_path}")
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_bytes(data.tobytes())
    return sub


def export_bop(run_dir: str | Path, out_dir: str | Path, *, split: str = "test", pinhole_scale: float = 1.0,
               link: bool = False, force: bool = False, frames_dir: str | Path | None = None,
               array_dirs: Iterable[Path] = (), progress: bool = True) -> dict:
    """Write a render folder or bench run as a BOP-scenewise data set.

    Parameters
    ----------
    run_dir : path
        A render folder or bench run (:func:`load_source`).
    out_dir : path
        The data set's folder; created whole or not at all.
    split : str
        The split folder the scenes go into (``test``, ``val``, ``train_pbr``, ...).
    pinhole_scale : float
        Focal lengths of the pinhole the images are undistorted to, as a multiple of the
        camera's, in (0, 4] (dimensionless); below 1 keeps more of a wide lens's edge.
    link : bool
        Hard-link images that need no undistortion instead of copying them.
    force : bool
        Replace ``out_dir`` if it exists and is not empty.
    frames_dir, array_dirs
        See :func:`load_source`.
    progress : bool
        Progress bars on stderr.

    Returns
    -------
    dict
        ``out_dir``, ``images``, ``scenes``, ``objects``, ``targets`` (counts).
    """
    from tqdm import tqdm

    if not re.fullmatch(r"[A-Za-z0-9_]+", split):
        raise DeckmarkError(f"is {split!r}; expected a BOP split name of letters, digits and underscores "
                            "(test, val, train_pbr)", source="--split")
    if not (isinstance(pinhole_scale, (int, float)) and math.isfinite(pinhole_scale) and 0 < pinhole_scale <= 4):
        raise DeckmarkError(f"is {pinhole_scale!r}; expected a factor in (0, 4] on the camera's focal lengths",
                            source="--pinhole-scale")
    scale = float(pinhole_scale)
    out = check_destination(out_dir, force=force, source=Path(run_dir))
    source: ExportSource = load_source(run_dir, frames_dir=frames_dir, array_dirs=array_dirs, progress=progress)
    arrays = source.arrays
    obj_id = {name: i for i, name in enumerate(arrays, start=1)}
    scene_ids: dict[tuple[str, str], int] = {}
    for f in source.frames:
        scene_ids.setdefault(scene_key(f), len(scene_ids) + 1)

    cameras: dict[int, dict] = {}
    gts: dict[int, dict] = {}
    tags: dict[int, dict] = {}
    images, targets, intrinsics = [], [], set()
    with staged_folder(out) as tmp:
        next_im: dict[int, int] = {}
        for frame in tqdm(source.frames, desc="export bop", unit="frame", disable=not progress, leave=False):
            sid = scene_ids[scene_key(frame)]
            im_id = next_im.get(sid, 0)
            next_im[sid] = im_id + 1
            folder = tmp / split / f"{sid:06d}"
            sub = _write_image(frame, folder, im_id, scale, link)
            K = pinhole_K(frame.camera, scale)
            intrinsics.add((tuple(float(v) for v in K.ravel()), frame.camera.width_px, frame.camera.height_px))
            R_w2c, t_w2c = pose_entry(frame.T_cam_deck)
            cameras.setdefault(sid, {})[str(im_id)] = {
                "cam_K": [float(v) for v in K.ravel()], "depth_scale": 1.0, "cam_R_w2c": R_w2c, "cam_t_w2c": t_w2c,
                "deckmark_frame_id": frame.frame_id}
            entries = []
            if not frame.is_negative:
                R, t = pose_entry(frame.T_cam_array)
                entries.append({"obj_id": obj_id[frame.array.name], "cam_R_m2c": R, "cam_t_m2c": t})
            gts.setdefault(sid, {})[str(im_id)] = entries
            tags.setdefault(sid, {})[str(im_id)] = (
                [] if frame.is_negative else [{"obj_id": obj_id[frame.array.name], **t}
                                              for t in tag_corners(frame, scale)])
            if is_target(frame, scale):
                targets.append({"im_id": im_id, "inst_count": 1, "obj_id": obj_id[frame.array.name],
                                "scene_id": sid})
            images.append({"scene_id": sid, "im_id": im_id, "file": f"{split}/{sid:06d}/{sub}/{im_id:06d}.png",
                           "frame_id": frame.frame_id, "name": frame.name, "scenario": frame.scenario,
                           "layout": frame.layout, "frame_index": frame.frame_index, "range_m": frame.range_m,
                           "camera": frame.camera.to_dict(), "undistorted": frame.camera.has_distortion or scale != 1})
        for sid in scene_ids.values():
            folder = tmp / split / f"{sid:06d}"
            write_json_rows(folder / "scene_camera.json", cameras[sid])
            write_json_rows(folder / "scene_gt.json", gts[sid])
            write_json_rows(folder / "scene_gt_tags.json", tags[sid])
        models = tmp / "models"
        write_json_rows(models / "models_info.json", {str(obj_id[n]): model_info(s) for n, s in arrays.items()})
        for name, spec in arrays.items():
            (models / f"obj_{obj_id[name]:06d}.ply").write_text(model_ply(spec), encoding="ascii")
        write_json_rows(tmp / "test_targets_bop19.json", targets)
        if len(intrinsics) == 1:
            (K, w, h), = intrinsics
            write_json(tmp / "camera.json", {"cx": K[2], "cy": K[5], "depth_scale": 1.0, "fx": K[0], "fy": K[4],
                                             "height": h, "width": w}, indent=1)
        spec_files = {f.array.name: str(f.array_file) for f in reversed(source.frames) if f.array is not None}
        write_json(tmp / "deckmark_export.json", indent=1, obj={
            "format": "bop-scenewise", "source": str(source.root), "source_kind": source.kind, "split": split,
            "pinhole": {"scale": scale, "K": "the camera's K with fx and fy times scale; same principal point "
                                              "and size; images undistorted with OpenCV (bilinear)"},
            "pixel_convention": "OpenCV: pixel (0, 0)'s centre at (0, 0), as BOP's cam_K",
            "object_frame": "deckmark's array frame: origin at the print's centre, x right, y down as viewed, "
                            "z into the print; mm",
            "world_frame": "deckmark's deck frame (cam_R_w2c, cam_t_w2c)",
            "objects": {str(obj_id[n]): {"array": n, "width_m": s.width_m, "height_m": s.height_m,
                                         "tags": len(s.tags), "spec_file": spec_files[n]}
                        for n, s in arrays.items()},
            "scenes": {str(sid): {"scenario": key[0], "layout": key[1]} for key, sid in scene_ids.items()},
            "images": images})
    return {"out_dir": str(out), "images": len(images), "scenes": len(scene_ids), "objects": len(arrays),
            "targets": len(targets)}
