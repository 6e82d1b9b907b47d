"""Frame sheets: the worst frames of each range bin, detections drawn against the truth.

For a configuration, the frames with the marker are grouped by range bin (``measure.range_bins``)
and ordered worst first: the array not detected, then the most tags of the array missed, then
the largest position error of the pose method the report uses (a frame without a pose counts
as worse than any with one). The first ``per_bin`` of each bin are drawn: the frame's PNG and
truth JSON from ``frames/`` of the bench folder that holds them, the detector run again with
the configuration the bench ran (read from the folder's ``scenario.json``, else rebuilt from
the frame's configuration columns when that gives the same configuration id), and the overlay
of ``bench.detect.overlay`` as a thumbnail. A rerun that finds another number of tags than the
bench did is said in the caption.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from deckmark.bench import schema
from deckmark.errors import DeckmarkError

from . import measure
from .load import BenchData

PER_BIN = 2


@dataclass
class Thumb:
    """One drawn frame of a sheet: the image (JPEG bytes), its caption and what it shows."""

    frame_id: str
    config_id: str
    range_bin_m: float
    image: bytes
    caption: str


def worst_frames(data: BenchData, config_id: str, *, pose_method: str | None, per_bin: int = PER_BIN) -> pd.DataFrame:
    """The ``per_bin`` worst frames with the marker of each range bin for ``config_id`` (see the module's text).

    Returns the frames' rows with ``range_bin_m``, ``tags_total``, ``tags_missed`` and
    ``trans_err_m`` (NaN without a pose), worst first within each bin, bins by range.
    """
    pos = data.positives
    pos = pos[pos["config_id"] == config_id].drop_duplicates(["scenario", "frame_id"]).copy()
    if pos.empty:
        return pos.assign(range_bin_m=[], tags_total=[], tags_missed=[], trans_err_m=[])
    pos["range_bin_m"] = measure.range_bins(pos["range_m"])
    keys = ["scenario", "frame_id", "config_id"]
    if data.results is not None:
        tags = data.results[(data.results["row_kind"] == "tag") & (data.results["config_id"] == config_id)]
        counts = tags.groupby(keys)["detected"].agg(tags_total="size", tags_found="sum").reset_index()
        pos = pos.merge(counts, on=keys, how="left")
        pos["tags_total"] = pos["tags_total"].fillna(0).astype(int)
        pos["tags_missed"] = pos["tags_total"] - pos["tags_found"].fillna(0).astype(int)
    else:
        pos["tags_total"], pos["tags_missed"] = 0, 0
    pos["trans_err_m"] = np.nan
    if pose_method is not None and data.poses is not None:
        p = data.poses[(data.poses["pose_method"] == pose_method) & data.poses["pose_ok"].astype(bool)]
        pos = pos.drop(columns="trans_err_m").merge(p[keys + ["trans_err_m"]].drop_duplicates(keys), on=keys,
                                                    how="left")
    # worst first: not detected, most tags missed, no pose, then the largest error
    pos = pos.assign(_det=pos["array_detected"].astype(bool), _miss=-pos["tags_missed"],
                     _err=-pos["trans_err_m"].fillna(np.inf))
    pos = pos.sort_values(["range_bin_m", "_det", "_miss", "_err", "frame_id"], kind="mergesort")
    return pos.groupby("range_bin_m", sort=True).head(per_bin).drop(columns=["_det", "_miss", "_err"])


def _settings_of(row: pd.Series) -> dict:
    out = {}
    for c in schema.CONFIG:
        v = row[c]
        out[c] = v.item() if hasattr(v, "item") else v
    text = str(out.get("aruco_params") or "")
    out["aruco_params"] = json.loads(text) if text else {}
    return out


def detector_configs(data: BenchData) -> dict[str, object]:
    """config_id -> the DetectorConfig the bench ran it with (those that can be rebuilt exactly)."""
    from deckmark.bench.detect.config import DetectorConfig
    from deckmark.bench.scenario_run import config_plans, layout_config_id
    from deckmark.scenario import load_scenario

    out: dict[str, object] = {}
    for folder in data.sources:
        path = Path(folder) / "scenario.json"
        if not path.is_file():
            continue
        try:
            for plan in config_plans(load_scenario(path)):
                dc = DetectorConfig.from_dict(dict(plan.settings))
                out[layout_config_id(plan.layout, dc)] = dc
        except DeckmarkError:
            continue  # a scenario.json of another version: the columns below may still do
    name_col = "layout" if "layout" in data.frames.columns else "array_name"
    for _, row in data.frames.drop_duplicates("config_id").iterrows():
        if row["config_id"] in out:
            continue
        try:
            dc = DetectorConfig.from_dict(_settings_of(row))
        except (DeckmarkError, ValueError):
            continue
        if layout_config_id(str(row[name_col]), dc) == row["config_id"]:
            out[row["config_id"]] = dc
    return out


def _frame_files(data: BenchData, frame_id: str) -> tuple[Path, Path] | None:
    for folder in data.sources:
        png = Path(folder) / "frames" / f"{frame_id}.png"
        if png.is_file() and png.with_suffix(".json").is_file():
            return png, png.with_suffix(".json")
    return None


def _what_went_wrong(row: pd.Series, found: int) -> str:
    total, missed = int(row["tags_total"]), int(row["tags_missed"])
    if not bool(row["array_detected"]):
        text = f"array not detected ({missed} of {total} tags missed)" if total else "array not detected"
    elif missed:
        text = f"{missed} of {total} tags missed"
    else:
        text = f"all {total} tags found" if total > 1 else "its tag found"
    err = row["trans_err_m"]
    text += f"; position error {100 * err:.1f} cm" if pd.notna(err) else ("; no pose" if row["array_detected"] else "")
    if total and found != total - missed:
        text += f" (this redraw found {found} of the tags, the bench {total - missed})"
    return text


def frame_sheet(data: BenchData, config_id: str, *, pose_method: str | None, per_bin: int = PER_BIN
                ) -> tuple[list[Thumb], list[str]]:
    """The drawn worst frames of each range bin for ``config_id``, and what could not be drawn (in words)."""
    import cv2

    from deckmark.bench.detect.overlay import draw_overlay, pair_detections
    from deckmark.bench.detect.registry import make_detector
    from deckmark.camera import CameraModel

    rows = worst_frames(data, config_id, pose_method=pose_method, per_bin=per_bin)
    configs = detector_configs(data)
    config = configs.get(config_id)
    # without the bench's detector every tag would be drawn as missed: no sheet rather than a wrong one
    if config is None:
        why = (f"the detector settings of configuration {config_id[:8]} cannot be rebuilt from the bench folder "
               "(no scenario.json that gives its id), so its frames are not redrawn")
        return [], [why] if len(rows) else []
    if config.detector == "charuco":
        return [], ["ChArUco boards are not redrawn (the detector needs the board's spec)"]
    thumbs, problems, absent, detector = [], [], 0, None
    try:
        for _, row in rows.iterrows():
            files = _frame_files(data, str(row["frame_id"]))
            if files is None:
                absent += 1
                continue
            png, truth_path = files
            image = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
            truth = json.loads(truth_path.read_text())
            if detector is None:
                cam = None
                if config.corner_refinement == "edges" and isinstance(truth.get("camera"), dict):
                    cam = CameraModel.from_dict(dict(truth["camera"]), source=str(truth_path))
                detector = make_detector(config, camera=cam)
            detections = list(detector.detect(image))
            found = sum(j is not None for j in pair_detections(truth.get("tags") or [], detections)[0])
            range_m = float(row["range_m"])
            title = f"{row['frame_id']}  {range_m:.2f} m"
            rgb = draw_overlay(image, detections, truth.get("tags") or [], title=title)
            ok, jpg = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, 88])
            if not ok:
                raise DeckmarkError("OpenCV could not encode a frame-sheet thumbnail", source=str(png))
            caption = (f"frame {row['frame_id']}, {range_m:.2f} m (bin {float(row['range_bin_m']):g} m): "
                       f"{_what_went_wrong(row, found)}")
            thumbs.append(Thumb(str(row["frame_id"]), config_id, float(row["range_bin_m"]), jpg.tobytes(), caption))
    finally:
        if detector is not None:
            detector.close()
    if absent:
        problems.append(f"{absent} of the {len(rows)} worst frames have no frames/<id>.png and .json in "
                        f"{', '.join(map(str, data.sources))} (rendered with --frames-dir elsewhere, or removed)")
    return thumbs, problems


def add_sheet(report, data: BenchData, config_ids: list[tuple[str, str]], *, pose_method: str | None,
              per_bin: int = PER_BIN) -> None:
    """A section with one frame sheet per (label, config_id): the worst frames of each range bin."""
    report.section("Worst frames per range bin",
                   f"For each range bin, its {f'{per_bin} worst frames' if per_bin > 1 else 'worst frame'} "
                   "with the marker: the array not detected first, then the most tags missed, then the largest "
                   f"position error{f' ({pose_method} pose)' if pose_method else ''}. Truth in blue (round corners), "
                   "detections in orange (square corners, corner RMS error in frame pixels), missed tags in "
                   "vermilion (crossed), false detections in purple; the detector was run again on the bench's "
                   "frame with the bench's settings.")
    if not any((Path(folder) / "frames").is_dir() for folder in data.sources):
        report.paragraph(f"No frame images beside the results (no frames/ folder in "
                         f"{', '.join(map(str, data.sources))}; a run with --frames-dir keeps them there): "
                         "no frame sheet.")
        return
    for label, config_id in config_ids:
        thumbs, problems = frame_sheet(data, config_id, pose_method=pose_method, per_bin=per_bin)
        for text in problems:
            report.paragraph(f"{label}: {text}.")
        if thumbs:
            report.sheet(f"sheet_{config_id}", thumbs, f"{label}: {len(thumbs)} frames, "
                         f"{len({t.range_bin_m for t in thumbs})} range bins.")
        elif not problems:
            report.paragraph(f"{label}: no frame with the marker to draw.")
