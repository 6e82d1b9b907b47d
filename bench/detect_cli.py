"""``deckmark detect IMAGE...``: run a detector on images, print what it found, and the array pose.

Examples::

    deckmark detect frame.png --family tagCustom48h12[0-3] --bits-corrected 2 \\
        --array scenarios/markers/thesis_48h12_24in.array.json --camera jevois-ar0135-125deg
    deckmark detect a.png b.png --detector aruco --family DICT_4X4_50 --aruco-param cornerRefinementMethod=CORNER_REFINE_SUBPIX --json out.json

Every input is checked before anything runs (images readable and 8-bit, family, array spec,
camera, settings); the JSON file is written atomically at the end.
"""

from __future__ import annotations

import math
from pathlib import Path

import click
import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.frames import matrix_to_euler321

from .detect import CORNER_REFINEMENTS, DETECTORS, DetectorConfig, FrameDetections, as_image_u8, make_detector
from .pose import ARRAY_METHODS, TAG_METHODS, deck_pose_in_vehicle, estimate_array_pose

_ARUCO_HELP = "cv2.aruco.DetectorParameters field, NAME=VALUE (repeatable); constants by name"


def read_image(path: str) -> np.ndarray:
    """An image file as 8-bit grayscale; colour is converted (OpenCV's BGR weights), other depths refused."""
    import cv2

    p = Path(path)
    if not p.is_file():
        raise DeckmarkError("no such image file", source=path)
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DeckmarkError("cannot read the image (expected PNG, JPEG, PGM, TIFF ...)", source=path)
    if img.ndim == 3 and img.shape[2] in (3, 4) and img.dtype == np.uint8:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    return as_image_u8(img, source=path)


def _parse_value(text: str):
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text.strip()


def _aruco_params(items: tuple[str, ...]) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise DeckmarkError(f"expected NAME=VALUE, got {item!r}", source="command line", field="--aruco-param")
        k, v = item.split("=", 1)
        out[k.strip()] = _parse_value(v)
    return out


def _pose_row(image: str, method: str, pose, mount: str) -> dict:
    row = {"image": image, "method": method, "ok": pose is not None}
    if pose is None:
        return row
    T = pose.T_cam_array
    yaw, pitch, roll = matrix_to_euler321(T[:3, :3])
    row.update({"x_m": T[0, 3], "y_m": T[1, 3], "z_m": T[2, 3], "range_m": float(np.linalg.norm(T[:3, 3])),
                "roll_deg": math.degrees(roll), "pitch_deg": math.degrees(pitch), "yaw_deg": math.degrees(yaw),
                "reproj_err_px": pose.reproj_err_px, "ambiguous": pose.ambiguous,
                "tags": " ".join(f"{i}" for _, i in pose.tags_used), "pose": pose.to_dict()})
    if mount == "thesis":
        Tv = deck_pose_in_vehicle(T)
        vy, vp, vr = matrix_to_euler321(Tv[:3, :3])
        row["T_vehicle_deck"] = Tv.tolist()
        row["deck_in_vehicle"] = {"x_m": Tv[0, 3], "y_m": Tv[1, 3], "z_m": Tv[2, 3], "roll_deg": math.degrees(vr),
                                  "pitch_deg": math.degrees(vp), "yaw_deg": math.degrees(vy)}
    return row


def _table(rows: list[dict], columns: list[tuple[str, str, str]]) -> str:
    """Plain fixed-width table: (header, key, format)."""
    cells = [[h for h, _, _ in columns]]
    for r in rows:
        cells.append([("" if r.get(k) is None else format(r[k], f)) for _, k, f in columns])
    widths = [max(len(c[i]) for c in cells) for i in range(len(columns))]
    return "\n".join("  ".join(c[i].rjust(widths[i]) for i in range(len(columns))) for c in cells)


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("images", nargs=-1, required=True)
@click.option("--detector", type=click.Choice(DETECTORS), default="apriltag", show_default=True,
              help="libapriltag 3.4.5 (apriltag) or OpenCV (aruco, charuco).")
@click.option("--family", default="tagCustom48h12[0-3]", show_default=True,
              help="Family, family JSON, subset (NAME[0-3]) or OpenCV dictionary (DICT_4X4_50).")
@click.option("--bits-corrected", type=int, default=2, show_default=True,
              help="Most bit errors corrected (AprilTag; the library accepts 0-3; the decode table grows with it).")
@click.option("--decimate", "quad_decimate", type=float, default=2.0, show_default=True,
              help="quad_decimate: quads are found on an image this many times smaller (>= 1).")
@click.option("--sigma", "quad_sigma", type=float, default=0.0, show_default=True, help="quad_sigma, pixels.")
@click.option("--refine-edges/--no-refine-edges", default=True, show_default=True,
              help="Snap quad edges to the strongest gradient of the full-resolution image.")
@click.option("--sharpening", "decode_sharpening", type=float, default=0.25, show_default=True,
              help="decode_sharpening: sharpening of the sampled bits (dimensionless, 0 = none).")
@click.option("--threads", "nthreads", type=int, default=1, show_default=True, help="Detector threads.")
@click.option("--min-cluster-pixels", type=int, default=5, show_default=True,
              help="Smallest edge cluster kept as a quad candidate, pixels.")
@click.option("--max-line-fit-mse", type=float, default=10.0, show_default=True,
              help="Largest mean squared error of a quad side's line fit, pixels^2.")
@click.option("--critical-angle-deg", type=float, default=10.0, show_default=True,
              help="Quads with a corner angle within this of 0 or 180 degrees are rejected, degrees.")
@click.option("--min-white-black-diff", type=int, default=5, show_default=True,
              help="Least difference between white and black sides of an edge, 8-bit levels.")
@click.option("--corner-refinement", type=click.Choice(CORNER_REFINEMENTS), default="none", show_default=True,
              help="edges: re-estimate each corner from sub-pixel border edges (host-side, after the detector).")
@click.option("--aruco-param", "aruco_param", multiple=True, help=_ARUCO_HELP)
@click.option("--array", "array_spec", default=None, help="Array spec (*.array.json) for the array pose.")
@click.option("--camera", default="jevois-ar0135-125deg", show_default=True,
              help="Camera preset or YAML/JSON file (intrinsics, k1 k2 p1 p2 k3).")
@click.option("--pose", "pose_methods", multiple=True, type=click.Choice(ARRAY_METHODS),
              help="Array pose method(s); default largest_tag and joint.")
@click.option("--tag-pose", type=click.Choice(TAG_METHODS), default="apriltag", show_default=True,
              help="Tag pose used by largest_tag.")
@click.option("--mount", type=click.Choice(["none", "thesis"]), default="none", show_default=True,
              help="Also give the deck pose in the vehicle frame through this camera mount.")
@click.option("--json", "json_path", default=None, help="Write everything found to this JSON file.")
def cli(images, detector, family, bits_corrected, quad_decimate, quad_sigma, refine_edges, decode_sharpening,
        nthreads, min_cluster_pixels, max_line_fit_mse, critical_angle_deg, min_white_black_diff, corner_refinement,
        aruco_param, array_spec, camera, pose_methods, tag_pose, mount, json_path):
    """Detect tags in IMAGES; with --array, estimate the array pose per image."""
    from deckmark.camera import load_camera

    config = DetectorConfig(detector=detector, family=family, bits_corrected=bits_corrected,
                            quad_decimate=quad_decimate, quad_sigma=quad_sigma, refine_edges=refine_edges,
                            decode_sharpening=decode_sharpening, nthreads=nthreads,
                            min_cluster_pixels=min_cluster_pixels, max_line_fit_mse=max_line_fit_mse,
                            critical_angle_rad=math.radians(critical_angle_deg),
                            min_white_black_diff=min_white_black_diff, corner_refinement=corner_refinement,
                            aruco_params=_aruco_params(aruco_param))
    cam = load_camera(camera)
    spec = None
    if array_spec is not None:
        from deckmark.markers.spec import load_array_spec

        spec = load_array_spec(array_spec)
    frames = [(path, read_image(path)) for path in images]
    for path, img in frames:
        if img.shape != (cam.height_px, cam.width_px) and spec is not None:
            raise DeckmarkError(f"image is {img.shape[1]}x{img.shape[0]} but camera {cam.name} is "
                                f"{cam.width_px}x{cam.height_px}; give the camera these images came from",
                                source=path, field="camera")
    methods = list(pose_methods) or ["largest_tag", "joint"]
    det_rows, pose_rows, out_images = [], [], []
    previous = None
    with make_detector(config, board=spec, camera=cam) as det:
        for path, img in frames:
            fr: FrameDetections = det.detect(img)
            for d in fr:
                det_rows.append({"image": path, "family": d.family, "id": d.id, "hamming": d.hamming,
                                 "margin": d.decision_margin, "u_px": d.center_px[0], "v_px": d.center_px[1],
                                 "side_px": d.side_px})
            entry = {"image": path, **fr.to_dict(), "poses": {}}
            entry.pop("extra", None)
            if spec is not None:
                for m in methods:
                    pose = estimate_array_pose(fr, spec, cam, method=m, previous=previous, tag_method=tag_pose)
                    row = _pose_row(path, m, pose, mount)
                    pose_rows.append(row)
                    entry["poses"][m] = row
                    if m == "joint_tracked" and pose is not None:
                        previous = pose
            out_images.append(entry)
    click.echo(_table(det_rows, [("image", "image", ""), ("family", "family", ""), ("id", "id", "d"),
                                 ("hamming", "hamming", "d"), ("margin", "margin", ".1f"), ("u_px", "u_px", ".2f"),
                                 ("v_px", "v_px", ".2f"), ("side_px", "side_px", ".1f")]))
    if spec is None and not det_rows:
        click.echo("(no detections)")
    if spec is not None:
        click.echo("")
        click.echo(_table(pose_rows, [("image", "image", ""), ("method", "method", ""), ("x_m", "x_m", ".4f"),
                                      ("y_m", "y_m", ".4f"), ("z_m", "z_m", ".4f"), ("range_m", "range_m", ".4f"),
                                      ("roll_deg", "roll_deg", ".2f"), ("pitch_deg", "pitch_deg", ".2f"),
                                      ("yaw_deg", "yaw_deg", ".2f"), ("reproj_px", "reproj_err_px", ".3f"),
                                      ("tags", "tags", "")]))
    if json_path:
        from deckmark.store import write_json

        write_json(json_path, {"config": config.to_dict(), "config_id": config.config_id, "camera": cam.to_dict(),
                               "array": None if spec is None else spec.name, "mount": mount, "images": out_images})
        click.echo(f"wrote {json_path}")
