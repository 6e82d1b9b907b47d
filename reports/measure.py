"""The numbers every report is made of, computed from the bench tables alone.

Each function takes tidy tables (columns of :mod:`deckmark.bench.schema`) and returns a
tidy table; the reports only arrange and plot these. Definitions (stated again in the
captions):

- recall: fraction of frames *with the marker* (``is_negative`` false) in which the array
  was detected (``array_detected``: at least one of its tags with the right id);
- range bins: the distinct ``range_m`` values when there are few (a scenario rendered at
  set ranges), otherwise equal-width bins, each named by its centre;
- maximum/minimum reliable range: the largest/smallest range bin with recall at or above
  ``min_recall``; maximum/minimum detected range: the largest/smallest ``range_m`` at which
  the array was detected at all;
- pose error: ``trans_err_m``/``rot_err_deg`` of the rows with ``pose_ok``, median and
  95th percentile (linear interpolation), over frames with the marker;
- false-positive rate: false detections per frame *without* the marker, and per million
  candidate quads (``quads_found``) of those frames;
- emulated frame rate: median of ``emulated_fps`` over the frames that were emulated.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from deckmark.bench import schema

# A candidate is one detector configuration of one layout: the bench's config ids are per
# layout, and frames without a marker carry no array_name, so the id alone is the key.
CANDIDATE = ["config_id"]
CONFIG_PARAMS = list(schema.CONFIG)
MAX_EXACT_BINS = 15


RANGE_TOL_M = 1e-6  # ranges come from transforms (0.9999999999999999 for 1 m): compare with slack


def in_span(range_m: pd.Series, lo: float | None, hi: float | None) -> pd.Series:
    """Whether each range lies in [lo, hi] (m), within RANGE_TOL_M; None leaves that end open."""
    r = pd.to_numeric(range_m, errors="coerce").astype(float)
    ok = pd.Series(True, index=r.index)
    if lo is not None:
        ok &= r >= lo - RANGE_TOL_M
    if hi is not None:
        ok &= r <= hi + RANGE_TOL_M
    return ok


def range_bins(range_m: pd.Series, max_bins: int = MAX_EXACT_BINS) -> pd.Series:
    """Range bin centre (m) of each value: the value itself if few distinct, else equal-width bins."""
    values = pd.to_numeric(range_m, errors="coerce").astype(float)
    finite = values[np.isfinite(values)]
    # set ranges come back with rounding noise (0.9999999999999999): count them at a micrometre
    if finite.empty or finite.round(6).nunique() <= max_bins:
        return values.round(6)
    lo, hi = float(finite.min()), float(finite.max())
    edges = np.linspace(lo, hi, max_bins + 1)
    index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, max_bins - 1)
    centres = (edges[:-1] + edges[1:]) / 2.0
    return pd.Series(np.where(np.isfinite(values), centres[index], np.nan), index=values.index).round(6)


def describe_config(row: pd.Series | dict, params: list[str] | None = None) -> str:
    """``family bits_corrected=2 quad_decimate=2 ...`` for the named (default: all) parameters."""
    params = CONFIG_PARAMS if params is None else params
    parts = []
    for p in params:
        v = row[p]
        if isinstance(v, (float, np.floating)) and float(v).is_integer():
            v = int(v)
        parts.append(f"{p}={v}")
    return " ".join(parts)


def candidates(frames: pd.DataFrame) -> pd.DataFrame:
    """One row per (layout, detector configuration) with its parameters and a readable label.

    ``layout`` is the scenario's layout name (the bench's ``layout`` column, else the
    ``array_name`` of its frames with the marker); the label is that name when each layout was run with one configuration; otherwise the layout
    name followed by the parameters that differ between that layout's configurations.
    """
    name_col = "layout" if "layout" in frames.columns else "array_name"
    params = [p for p in CONFIG_PARAMS if p in frames.columns]
    table = frames[list(dict.fromkeys(CANDIDATE + params))].drop_duplicates(CANDIDATE)
    pos = frames[~frames["is_negative"].astype(bool)]
    arrays = pos.groupby("config_id")["array_name"].first()
    names = frames.groupby("config_id")[name_col].agg(lambda x: next((v for v in x if isinstance(v, str) and v), ""))
    table["array_name"] = [str(arrays.get(c, "")) for c in table["config_id"]]
    table["layout"] = [str(names.get(c, "")) for c in table["config_id"]]
    table["layout"] = table["layout"].where(table["layout"] != "", table["config_id"].str[:8])
    table = table.sort_values(["layout", "config_id"]).reset_index(drop=True)
    labels = []
    for _, row in table.iterrows():
        same = table[table["layout"] == row["layout"]]
        if len(same) == 1:
            labels.append(str(row["layout"]))
            continue
        varying = [p for p in params if same[p].astype(str).nunique() > 1]
        labels.append(f"{row['layout']} [{describe_config(row, varying)}]" if varying
                      else f"{row['layout']} [{row['config_id'][:8]}]")
    table["label"] = labels
    return table


def recall_by_range(frames: pd.DataFrame, by: list[str] = CANDIDATE) -> pd.DataFrame:
    """Recall per range bin: ``by`` + ``range_bin_m``, ``frames``, ``detected``, ``recall``."""
    pos = frames[~frames["is_negative"].astype(bool)].copy()
    if pos.empty:
        return pd.DataFrame(columns=[*by, "range_bin_m", "frames", "detected", "recall"])
    pos["range_bin_m"] = range_bins(pos["range_m"])
    grouped = pos.groupby([*by, "range_bin_m"], observed=True, dropna=False)["array_detected"]
    out = grouped.agg(frames="size", detected="sum").reset_index()
    out["detected"] = out["detected"].astype(int)
    out["recall"] = out["detected"] / out["frames"]
    return out


def range_extent(frames: pd.DataFrame, min_recall: float, by: list[str] = CANDIDATE,
                 envelope: tuple[float, float] | None = None) -> pd.DataFrame:
    """Reliable and detected range limits per group, and the recall over ``envelope`` (m) if given."""
    curve = recall_by_range(frames, by)
    pos = frames[~frames["is_negative"].astype(bool)]
    rows = []
    for key, group in pos.groupby(by, observed=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        c = curve
        for col, val in zip(by, key):
            c = c[c[col] == val]
        reliable = c[c["recall"] >= min_recall]["range_bin_m"]
        detected = group[group["array_detected"].astype(bool)]["range_m"]
        row = dict(zip(by, key))
        row.update(frames_with_marker=len(group), recall=float(group["array_detected"].mean()),
                   max_reliable_range_m=float(reliable.max()) if len(reliable) else np.nan,
                   min_reliable_range_m=float(reliable.min()) if len(reliable) else np.nan,
                   max_detected_range_m=float(detected.max()) if len(detected) else np.nan,
                   min_detected_range_m=float(detected.min()) if len(detected) else np.nan)
        if envelope is not None:
            lo, hi = envelope
            inside = c[in_span(c["range_bin_m"], lo, hi)]
            row["envelope_bins"] = len(inside)
            row["envelope_bins_reliable"] = int((inside["recall"] >= min_recall).sum())
            row["envelope_worst_recall"] = float(inside["recall"].min()) if len(inside) else np.nan
        rows.append(row)
    return pd.DataFrame(rows)


def pick_pose_method(poses: pd.DataFrame | None, prefer: str = "joint") -> str | None:
    """``prefer`` if present, else the method with the most rows; None when there are no poses."""
    if poses is None or poses.empty:
        return None
    methods = poses["pose_method"].value_counts()
    return prefer if prefer in methods.index else str(methods.index[0])


def poses_with_conditions(poses: pd.DataFrame, frames: pd.DataFrame, method: str | None = None) -> pd.DataFrame:
    """Pose rows of frames with the marker, joined to their frame's conditions and configuration."""
    keep = [c for c in frames.columns if c in schema.FRAME_CONDITIONS or c in schema.CONFIG or c in schema.KEYS]
    keep = [c for c in keep + ["emulated_fps"] if c in schema.KEYS or c not in poses.columns]
    cond = frames[keep].drop_duplicates(list(schema.KEYS))
    joined = poses.merge(cond, on=list(schema.KEYS), how="inner", suffixes=("", "_frame"))
    joined = joined[~joined["is_negative"].astype(bool)]
    if method is not None:
        joined = joined[joined["pose_method"] == method]
    return joined


def _p95(x: pd.Series) -> float:
    x = pd.to_numeric(x, errors="coerce").dropna()
    return float(np.percentile(x, 95)) if len(x) else np.nan


def pose_error_stats(joined: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    """Median and 95th percentile pose errors of ``pose_ok`` rows, per group."""
    ok = joined[joined["pose_ok"].astype(bool)]
    cols = [*by, "poses", "trans_err_median_m", "trans_err_p95_m", "rot_err_median_deg", "rot_err_p95_deg",
            "flip_fraction"]
    if ok.empty:
        return pd.DataFrame(columns=cols)
    g = ok.groupby(by, observed=True, dropna=False)
    out = pd.DataFrame({
        "poses": g.size(),
        "trans_err_median_m": g["trans_err_m"].median(),
        "trans_err_p95_m": g["trans_err_m"].agg(_p95),
        "rot_err_median_deg": g["rot_err_deg"].median(),
        "rot_err_p95_deg": g["rot_err_deg"].agg(_p95),
        "flip_fraction": g["flip"].mean(),
    }).reset_index()
    return out[cols]


def false_positive_rates(frames: pd.DataFrame, by: list[str] = CANDIDATE) -> pd.DataFrame:
    """False detections on frames without the marker, per group (empty when there are none)."""
    neg = frames[frames["is_negative"].astype(bool)]
    cols = [*by, "negative_frames", "false_positives", "fp_per_frame", "quads", "fp_per_mquad"]
    if neg.empty:
        return pd.DataFrame(columns=cols)
    g = neg.groupby(by, observed=True, dropna=False)
    out = pd.DataFrame({"negative_frames": g.size(), "false_positives": g["false_positives"].sum(),
                        "quads": g["quads_found"].sum()}).reset_index()
    out["fp_per_frame"] = out["false_positives"] / out["negative_frames"]
    out["fp_per_mquad"] = np.where(out["quads"] > 0, out["false_positives"] / out["quads"].where(out["quads"] > 0) * 1e6, np.nan)
    return out[cols]


def frame_rates(frames: pd.DataFrame, by: list[str] = CANDIDATE) -> pd.DataFrame:
    """Median emulated A33 frame rate and host time per group, how many frames were emulated, and
    the fraction of those (not of all frames: the others carry no budget verdict) within the budget."""
    g = frames.groupby(by, observed=True, dropna=False)
    fps = pd.to_numeric(frames["emulated_fps"], errors="coerce")
    was_emulated = np.isfinite(fps)
    emulated = frames.assign(_fps=fps.where(was_emulated),
                             _fits=frames["fits_budget"].astype(float).where(was_emulated))
    ge = emulated.groupby(by, observed=True, dropna=False)
    out = pd.DataFrame({
        "emulated_frames": ge["_fps"].count(),
        "emulated_fps_median": ge["_fps"].median(),
        "host_time_median_s": g["host_time_s"].median(),
        "fits_budget_fraction": ge["_fits"].mean(),
    }).reset_index()
    return out


def pareto_front(table: pd.DataFrame, maximize: list[str], minimize: list[str] = ()) -> pd.Series:
    """Whether each row is on the Pareto front (no other row at least as good in all, better in one).

    Rows with a NaN in any objective are never on the front.
    """
    cols = list(maximize) + list(minimize)
    values = table[cols].to_numpy(dtype=float).copy()
    values[:, len(maximize):] *= -1.0  # all objectives maximized
    valid = np.all(np.isfinite(values), axis=1)
    on = np.zeros(len(table), dtype=bool)
    other = values[valid]
    for i in np.flatnonzero(valid):
        dominated = np.any(np.all(other >= values[i], axis=1) & np.any(other > values[i], axis=1))
        on[i] = not dominated
    return pd.Series(on, index=table.index)
