"""The columns of the bench's tidy results: the contract between bench and reports.

Three tables, one observation type each, units in the column names:

- ``results.parquet``: one row per (frame, detector configuration, tag of the array) and
  one per false detection (``row_kind``).
- ``frames.parquet``: one row per (frame, detector configuration): what the frame was,
  what the detector did with it, and its emulated JeVois A33 cost.
- ``poses.parquet``: one row per (frame, detector configuration, pose method).

``summary.csv`` holds one row per detector configuration (and layout), see ``SUMMARY``.
In it and in ``recall_vs_range.csv``, ``hamming_tradeoff.csv`` and ``pose_by_wave.csv`` every
rate ``X`` has its exact 95 % interval ``X_lo``, ``X_hi`` (Clopper-Pearson) and every range,
percentile and pose error its 95 % bootstrap interval over frames (``deckmark.stats``), next
to the count it rests on (``frames``, ``positive_frames``, ``poses``, ``quads_on_negatives``,
``emulated_frames``).
Every table carries the keys ``scenario``, ``frame_id`` and ``config_id`` so they join.
"""

from __future__ import annotations

# column -> (pandas dtype, meaning with unit)
KEYS = {
    "scenario": ("string", "scenario name"),
    "frame_id": ("string", "content hash of the rendered frame"),
    "config_id": ("string", "content hash of the detector configuration"),
}

# What the frame was: copied from the render's ground truth, the same in all three tables'
# joins (kept in frames.parquet; results and poses join on frame_id for them).
FRAME_CONDITIONS = {
    "array_name": ("string", "marker array spec name (the layout compared)"),
    "range_m": ("float64", "distance from the camera centre to the array centre, metres"),
    "height_m": ("float64", "camera height above the deck plane, metres"),
    "view_angle_deg": ("float64", "angle between the array normal and the line of sight to the array centre, degrees"),
    "tilt_deg": ("float64", "deck tilt relative to level (roll and pitch combined), degrees"),
    "spray_density_m3": ("float64", "spray droplets per cubic metre (0 = none)"),
    "shadow_fraction": ("float64", "fraction of the array area in cast shadow"),
    "haze_visibility_m": ("float64", "meteorological visibility, metres (inf = clear)"),
    "sun_elevation_deg": ("float64", "sun elevation above the horizon, degrees"),
    "sea_state": ("int64", "WMO sea state code of the deck motion (-1 = none)"),
    "camera": ("string", "camera model name"),
    "width_px": ("int64", "image width, pixels"),
    "height_px": ("int64", "image height, pixels"),
    "is_negative": ("bool", "frame rendered without a marker (false-positive test)"),
}

# The detector configuration: the parameters a sweep varies.
CONFIG = {
    "detector": ("string", "the detector (bench.detect.registry: apriltag, aruco, charuco, wpilib, rapidtag, napa)"),
    "family": ("string", "family (or OpenCV dictionary) searched for"),
    "bits_corrected": ("int64", "maximum Hamming distance corrected (AprilTag)"),
    "quad_decimate": ("float64", "AprilTag quad_decimate"),
    "quad_sigma": ("float64", "AprilTag quad_sigma, pixels"),
    "refine_edges": ("bool", "AprilTag refine_edges"),
    "decode_sharpening": ("float64", "AprilTag decode_sharpening"),
    "nthreads": ("int64", "detector threads"),
    # the quad threshold settings too, so that a sweep over any of them is told apart by its
    # columns, not only by config_id
    "min_cluster_pixels": ("int64", "AprilTag min_cluster_pixels, pixels"),
    "max_nmaxima": ("int64", "AprilTag max_nmaxima"),
    "critical_angle_deg": ("float64", "AprilTag critical angle, degrees"),
    "max_line_fit_mse": ("float64", "AprilTag max_line_fit_mse, pixels squared"),
    "min_white_black_diff": ("int64", "AprilTag min_white_black_diff, grey levels"),
    "deglitch": ("bool", "AprilTag deglitch"),
    "corner_refinement": ("string", "'none' (the detector's own corners) or 'edges' (deckmark's sub-pixel edge refit)"),
    "aruco_params": ("string", "OpenCV DetectorParameters set (JSON; ArUco gets CORNER_REFINE_SUBPIX unless told); '' for AprilTag"),
}

RESULTS = {
    **KEYS,
    "row_kind": ("string", "'tag' (a tag of the array, detected or not) or 'false_positive'"),
    "family": ("string", "family of the tag (or of the false detection)"),
    "tag_id": ("int64", "id of the array's tag; for a false positive the id decoded"),
    "level": ("int64", "nesting level of the tag in its array (0 = outermost; -1 for false positives)"),
    "detected": ("bool", "the tag was reported with the right id"),
    "wrong_id": ("bool", "a detection on this tag's quad decoded to another id"),
    "hamming": ("int64", "bits corrected in the detection (-1 if not detected)"),
    "decision_margin": ("float64", "libapriltag decision margin (NaN if not detected or ArUco)"),
    "corner_err_px": ("float64", "RMS distance of the detected corners to the true ones, pixels"),
    "px_per_bit": ("float64", "side of one cell of the tag in the image, pixels (from the true corners)"),
    "visible_fraction": ("float64", "fraction of the tag inside the image and not hidden"),
    "tag_in_shadow_fraction": ("float64", "fraction of the tag's area in cast shadow"),
}

FRAMES = {
    **KEYS,
    **FRAME_CONDITIONS,
    **CONFIG,
    "array_detected": ("bool", "at least one tag of the array detected with the right id"),
    "tags_detected": ("int64", "tags of the array detected with the right id"),
    "false_positives": ("int64", "detections not matching any tag of the array"),
    "quads_found": ("int64", "candidate quads the detector examined (libapriltag's nquads)"),
    "host_time_s": ("float64", "detector wall time on the host for this frame, seconds"),
    "emulated_time_s": ("float64", "emulated JeVois A33 time for this frame, seconds (NaN if not emulated)"),
    "emulated_fps": ("float64", "1 / emulated_time_s, Hz"),
    "peak_rss_mb": ("float64", "peak resident memory of the emulated detector, MB"),
    "fits_budget": ("bool", "emulated rate and memory within the budget"),
    "emulated_cores": ("float64", "A33 cores the emulated threads were scheduled on (NaN if not emulated)"),
    "emulated_clock_hz": ("float64", "A33 core clock the emulated time assumes, Hz"),
    "emulated_ipc": ("float64", "instructions per cycle the emulated time assumes"),
    "emulated_ipc_source": ("string", "where that IPC comes from (nominal, or set by the scenario's budget)"),
}

POSES = {
    **KEYS,
    "pose_method": ("string", "'largest_tag' (the thesis's rule), 'joint', 'joint_tracked', ..."),
    "pose_ok": ("bool", "the method produced a pose"),
    "trans_err_m": ("float64", "translation error of T_cam_array, metres"),
    "rot_err_deg": ("float64", "rotation error of T_cam_array, degrees"),
    "flip": ("bool", "the pose is the mirror (ambiguous) solution: rotation error above 30 degrees"),
    "reproj_err_px": ("float64", "RMS reprojection error of the solve, pixels"),
}

SUMMARY = {
    "scenario": ("string", "scenario name"),
    "config_id": ("string", "detector configuration"),
    "array_name": ("string", "layout"),
    **CONFIG,
    "frames": ("int64", "frames scored"),
    "recall": ("float64", "fraction of positive frames where the array was detected"),
    "max_reliable_range_m": ("float64", "largest range bin with array recall >= 0.95, metres"),
    "min_range_m": ("float64", "smallest range at which the array was still detected, metres"),
    "trans_err_median_m": ("float64", "median translation error (joint method), metres"),
    "trans_err_p95_m": ("float64", "95th percentile translation error (joint method), metres"),
    "rot_err_median_deg": ("float64", "median rotation error (joint method), degrees"),
    "rot_err_p95_deg": ("float64", "95th percentile rotation error (joint method), degrees"),
    "false_positives_per_frame": ("float64", "false detections per negative frame"),
    "false_positives_per_mquad": ("float64", "false detections per million candidate quads"),
    "emulated_fps_median": ("float64", "median emulated A33 frame rate, Hz"),
    "fits_budget": ("bool", "every frame within the budget"),
}

TABLES = {"results": RESULTS, "frames": FRAMES, "poses": POSES, "summary": SUMMARY}


def check_columns(table: str, columns) -> list[str]:
    """Names of the documented columns of ``table`` missing from ``columns``."""
    return [c for c in TABLES[table] if c not in set(columns)]
