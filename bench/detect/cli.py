"""``deckmark detect IMAGE...``: run a detector on images, print what it found, and the array pose.

Examples::

    deckmark detect frame.png --family tagCustom48h12[0-3] --bits-corrected 2 \\
        --array scenarios/markers/thesis_48h12_24in.array.json --camera jevois-ar0135-125deg
    deckmark detect a.png b.png --detector aruco --family DICT_4X4_50 --aruco-param cornerRefinementMethod=CORNER_REFINE_SUBPIX --json out.json

Every input is checked before anything runs (images readable and 8-bit, family, array spec,
camera, settings, that the JSON path can be a file); the JSON file is written atomically at
the end.
"""

from __future__ import annotations

import math
from pathlib import Path

import click
import numpy as np

from deckmark.cli import refuse_renamed
from deckmark.errors import DeckmarkError
from deckmark.frames import matrix_to_euler321
from deckmark.images import imread_quiet
from deckmark.store import check_output_file

from .config import CONFIG_SOURCE, CORNER_REFINEMENTS, PARAMETER_HELP, RENAMED_FLAGS, DetectorConfig
from .interface import FrameDetections, as_image_u8
from .pose import ARRAY_METHODS, TAG_METHODS, deck_pose_in_vehicle, estimate_array_pose
from .registry import DETECTORS, make_detector


def read_image(path: str) -> np.ndarray:
    """An image file as 8-bit grayscale; colour is converted (OpenCV's BGR weights), other depths refused."""
    import cv2

    p = Path(path)
    if not p.is_file():
        raise DeckmarkError("no such image file; expected an 8-bit image (PNG, JPEG, PGM, TIFF ...)", source=path,
                            field="image")
    img = imread_quiet(p)
    if img is None:
        raise DeckmarkError("cannot read the image (expected PNG, JPEG, PGM, TIFF ... of at most 2^30 pixels)",
                            source=path, field="image")
    if img.ndim == 3 and img.shape[2] in (3, 4) and img.dtype == np.uint8:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    return as_image_u8(img, source=path)


def _page_scales(frames, cam, dpi: float | None) -> dict:
    """Images that are not the camera's size, each with its dpi (``--dpi``, else a PNG's own, else None).

    Where any image is not the default camera's size, all are taken as images of a print.
    """
    from deckmark.markers.printout import png_dpi

    if all(img.shape == (cam.height_px, cam.width_px) for _, img in frames):
        return {}
    if dpi is not None and not (math.isfinite(dpi) and dpi > 0):
        raise DeckmarkError(f"expected a positive number of pixels per inch, got {dpi:g}", source="command line",
                            field="--dpi")
    return {path: dpi or (png_dpi(path) if Path(path).suffix.lower() == ".png" else None) for path, _ in frames}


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


# DetectorConfig fields and the options that set them (errors name the option)
_OPTION_OF = {"detector": "--detector", "family": "--family", "bits_corrected": "--bits-corrected",
              "quad_decimate": "--quad-decimate", "quad_sigma": "--quad-sigma", "refine_edges": "--refine-edges",
              "decode_sharpening": "--decode-sharpening", "nthreads": "--nthreads",
              "min_cluster_pixels": "--min-cluster-pixels",
              "max_nmaxima": "--max-nmaxima", "max_line_fit_mse": "--max-line-fit-mse",
              "critical_angle_deg": "--critical-angle-deg", "min_white_black_diff": "--min-white-black-diff",
              "deglitch": "--deglitch", "corner_refinement": "--corner-refinement"}
DEFAULT_CAMERA = "jevois-ar0135-125deg"
_D = DetectorConfig()          # the defaults: the thesis's detector (bench.detect)
_H = PARAMETER_HELP


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("images", nargs=-1, required=True)
@click.option("--detector", type=click.Choice(list(DETECTORS)), default=_D.detector, show_default=True,
              help="libapriltag 3.4.5 (apriltag) or OpenCV (aruco, charuco: needs --array of a ChArUco board).")
@click.option("--family", default=_D.family, show_default=True, help=_H["family"])
@click.option("--bits-corrected", type=int, default=_D.bits_corrected, show_default=True, help=_H["bits_corrected"])
@click.option("--quad-decimate", "quad_decimate", type=float, default=_D.quad_decimate, show_default=True,
              help=_H["quad_decimate"])
@click.option("--quad-sigma", "quad_sigma", type=float, default=_D.quad_sigma, show_default=True, help=_H["quad_sigma"])
@click.option("--refine-edges/--no-refine-edges", default=_D.refine_edges, show_default=True,
              help=_H["refine_edges"])
@click.option("--decode-sharpening", "decode_sharpening", type=float, default=_D.decode_sharpening, show_default=True,
              help=_H["decode_sharpening"])
@click.option("--nthreads", "nthreads", type=int, default=_D.nthreads, show_default=True, help=_H["nthreads"])
@click.option("--min-cluster-pixels", type=int, default=_D.min_cluster_pixels, show_default=True,
              help=_H["min_cluster_pixels"])
@click.option("--max-nmaxima", type=int, default=_D.max_nmaxima, show_default=True, help=_H["max_nmaxima"])
@click.option("--max-line-fit-mse", type=float, default=_D.max_line_fit_mse, show_default=True,
              help=_H["max_line_fit_mse"])
@click.option("--critical-angle-deg", type=float, default=_D.critical_angle_deg,
              show_default=True,
              help=_H["critical_angle_deg"])
@click.option("--min-white-black-diff", type=int, default=_D.min_white_black_diff, show_default=True,
              help=_H["min_white_black_diff"])
@click.option("--deglitch/--no-deglitch", default=_D.deglitch, show_default=True, help=_H["deglitch"])
@click.option("--corner-refinement", type=click.Choice(CORNER_REFINEMENTS), default=_D.corner_refinement,
              show_default=True, help=_H["corner_refinement"])
@click.option("--aruco-param", "aruco_param", multiple=True,
              help="OpenCV aruco/charuco only: a cv2.aruco.DetectorParameters field as NAME=VALUE, in that "
                   "field's own unit (repeatable); constants by name (cornerRefinementMethod=CORNER_REFINE_SUBPIX).")
@click.option("--array", "array_spec", default=None,
              help="Array spec (*.array.json, tag corners in metres) for the array pose (images of the camera's "
                   "size) and the ChArUco board.")
@click.option("--camera", default=None,
              help="Camera preset or YAML/JSON file (size and fx fy cx cy in pixels, k1 k2 p1 p2 k3); corners are "
                   f"undistorted with it for the pose and the edges refinement. Default {DEFAULT_CAMERA}; without "
                   "--camera, images of another size (a print's own PNG) are measured on the page, without pose.")
@click.option("--dpi", type=float, default=None,
              help="Pixels per inch of an image of a print, for tag sizes in mm on the page; default the PNG's own "
                   "resolution (pHYs).")
@click.option("--pose", "pose_methods", multiple=True, type=click.Choice(ARRAY_METHODS),
              help="Array pose method (repeatable); default largest_tag and joint. joint_tracked uses the previous "
                   "image's pose.")
@click.option("--tag-pose", type=click.Choice(TAG_METHODS), default="apriltag", show_default=True,
              help="Tag pose solver used by largest_tag: libapriltag's orthogonal iteration or OpenCV's IPPE.")
@click.option("--mount", type=click.Choice(["none", "thesis"]), default="none", show_default=True,
              help="Also give the deck pose in the vehicle frame (metres, degrees) through this camera mount "
                   "(thesis: eq. 4.6-4.7).")
@click.option("--json", "json_path", default=None,
              help="Write everything found (pixels, metres, degrees) to this JSON file, atomically.")
@click.option("--overlay", "overlay_dir", default=None, metavar="DIR",
              help="Write each image with its detections drawn on it (corners, ids, corner error in pixels) to "
                   "DIR/<image name>.overlay.png; with a rendered frame's truth JSON beside the image "
                   "(frames/<id>.json) the true corners and ids too, missed tags and false detections marked.")
@refuse_renamed(RENAMED_FLAGS)
def cli(images, detector, family, bits_corrected, quad_decimate, quad_sigma, refine_edges, decode_sharpening,
        nthreads, min_cluster_pixels, max_nmaxima, max_line_fit_mse, critical_angle_deg, min_white_black_diff,
        deglitch, corner_refinement, aruco_param, array_spec, camera, dpi, pose_methods, tag_pose, mount, json_path,
        overlay_dir):
    """Detect tags in IMAGES; with --array, estimate the array pose per image."""
    from deckmark.camera import load_camera

    if json_path:
        check_output_file(json_path, "--json")
    if not 0.0 <= critical_angle_deg <= 90.0:
        raise DeckmarkError(f"expected an angle from 0 to 90 degrees, got {critical_angle_deg:g}",
                            source="command line", field="--critical-angle-deg")
    if aruco_param and detector not in ("aruco", "charuco"):
        # the apriltag detector would ignore them without a word
        raise DeckmarkError(f"OpenCV detector parameters do not apply to --detector {detector}; expected them with "
                            f"--detector aruco or charuco", source="command line", field="--aruco-param")
    try:
        config = DetectorConfig(detector=detector, family=family, bits_corrected=bits_corrected,
                                quad_decimate=quad_decimate, quad_sigma=quad_sigma, refine_edges=refine_edges,
                                decode_sharpening=decode_sharpening, nthreads=nthreads,
                                min_cluster_pixels=min_cluster_pixels, max_nmaxima=max_nmaxima,
                                max_line_fit_mse=max_line_fit_mse, critical_angle_deg=critical_angle_deg,
                                min_white_black_diff=min_white_black_diff, deglitch=deglitch,
                                corner_refinement=corner_refinement, aruco_params=_aruco_params(aruco_param))
    except DeckmarkError as exc:
        # name the option the user typed, not only the config field behind it
        if exc.source == CONFIG_SOURCE and exc.field in _OPTION_OF:
            raise DeckmarkError(exc.message, source="command line",
                                field=f"{_OPTION_OF[exc.field]} ({exc.field})") from None
        raise
    cam = load_camera(camera or DEFAULT_CAMERA)
    spec = None
    if array_spec is not None:
        from deckmark.markers.spec import load_array_spec

        spec = load_array_spec(array_spec)
    if detector == "charuco" and spec is None:
        raise DeckmarkError("the charuco detector needs the board; expected --array BOARD.array.json of a ChArUco "
                            "board", source="command line", field="--array")
    frames = [(path, read_image(path)) for path in images]
    # images of a print (no --camera, not the camera's size) are measured on the page: no camera model, no pose
    on_page = {} if camera else _page_scales(frames, cam, dpi)
    if on_page:
        cam = None
    elif dpi is not None:
        raise DeckmarkError("--dpi is for images of a print, measured on the page; these are camera frames (give "
                            "no --camera, or leave --dpi out)", source="command line", field="--dpi")
    if overlay_dir is not None:
        from . import overlay

        overlay_paths = overlay.check_overlay_folder(overlay_dir, images)
        truths = {path: overlay.read_truth_beside(path, img.shape[::-1]) for path, img in frames}
    # the camera model is used on the pixels for the pose and for the edges refinement
    if cam is not None and (spec is not None or corner_refinement == "edges"):
        for path, img in frames:
            if img.shape != (cam.height_px, cam.width_px):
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
                if on_page.get(path):
                    px_per_mm = on_page[path] / 25.4
                    det_rows[-1].update({"u_mm": d.center_px[0] / px_per_mm, "v_mm": d.center_px[1] / px_per_mm,
                                         "side_mm": d.side_px / px_per_mm})
            entry = {"image": path, **fr.to_dict(), "poses": {}}
            if path in on_page:  # the mm columns of this image's rows: where each tag lies on the page
                entry["page"] = {"dpi": on_page[path], "tags": [
                    {k: r[k] for k in ("family", "id", "u_mm", "v_mm", "side_mm")}
                    for r in det_rows if r["image"] == path and "side_mm" in r]}
            if spec is not None and cam is not None:
                for m in methods:
                    pose = estimate_array_pose(fr, spec, cam, method=m, previous=previous, tag_method=tag_pose)
                    row = _pose_row(path, m, pose, mount)
                    pose_rows.append(row)
                    entry["poses"][m] = row
                    if m == "joint_tracked" and pose is not None:
                        previous = pose
            out_images.append(entry)
            if overlay_dir is not None:
                overlay.write_overlay(overlay_paths[path], overlay.draw_overlay(img, fr.detections, truths[path],
                                                                                title=Path(path).name))
    click.echo(_table(det_rows, [("image", "image", ""), ("family", "family", ""), ("id", "id", "d"),
                                 ("hamming", "hamming", "d"), ("margin", "margin", ".1f"), ("u_px", "u_px", ".2f"),
                                 ("v_px", "v_px", ".2f"), ("side_px", "side_px", ".1f")]
                        + ([("side_mm", "side_mm", ".2f")] if any(on_page.values()) else [])))
    for path, d in on_page.items():
        click.echo(f"{path}: not a frame of the {DEFAULT_CAMERA} camera and no --camera given: measured on the page"
                   + (f" at {d:g} dpi (side_mm: tag size at the border)" if d else " (no dpi: pixels only)")
                   + ", no pose")
    if spec is None and not det_rows:
        click.echo("(no detections)")
    if pose_rows:
        click.echo("")
        click.echo(_table(pose_rows, [("image", "image", ""), ("method", "method", ""), ("x_m", "x_m", ".4f"),
                                      ("y_m", "y_m", ".4f"), ("z_m", "z_m", ".4f"), ("range_m", "range_m", ".4f"),
                                      ("roll_deg", "roll_deg", ".2f"), ("pitch_deg", "pitch_deg", ".2f"),
                                      ("yaw_deg", "yaw_deg", ".2f"), ("reproj_px", "reproj_err_px", ".3f"),
                                      ("tags", "tags", "")]))
    if json_path:
        from deckmark.store import write_json

        write_json(json_path, {"config": config.to_dict(), "config_id": config.config_id,
                               "camera": None if cam is None else cam.to_dict(),
                               "array": None if spec is None else spec.name, "mount": mount, "images": out_images})
        click.echo(f"wrote {json_path}")
    if overlay_dir is not None:
        click.echo(f"wrote {len(images)} overlay(s) to {overlay_dir}")
