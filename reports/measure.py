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
- emulated frame rate: median of ``emulated_fps`` over the frames that were emulated, with
  its 5th percentile and worst frame, and the median of detected and not-detected frames
  apart.

Every rate carries its n and its exact (Clopper-Pearson) 95 % interval as ``*_lo``/``*_hi``;
every range, percentile and pose error a percentile-bootstrap 95 % interval over frames
(``deckmark.stats``: seeded, 1000 resamples). A bin with fewer than 10 frames is flagged
``few_frames``: no verdict rests on it.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from deckmark import stats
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
    """Recall per range bin: ``by`` + ``range_bin_m``, ``frames``, ``detected``, ``recall``,
    ``recall_lo``, ``recall_hi`` (Clopper-Pearson) and ``few_frames`` (fewer than
    ``stats.MIN_FRAMES``)."""
    pos = frames[~frames["is_negative"].astype(bool)].copy()
    if pos.empty:
        return pd.DataFrame(columns=[*by, "range_bin_m", "frames", "detected", "recall", "recall_lo", "recall_hi",
                                     "few_frames"])
    pos["range_bin_m"] = range_bins(pos["range_m"])
    grouped = pos.groupby([*by, "range_bin_m"], observed=True, dropna=False)["array_detected"]
    out = grouped.agg(frames="size", detected="sum").reset_index()
    out["detected"] = out["detected"].astype(int)
    out = stats.with_rate_interval(out, "detected", "frames", "recall")
    out["few_frames"] = out["frames"] < stats.MIN_FRAMES
    return out


def bin_state(lo: float, hi: float, min_recall: float) -> str:
    """``"meets"`` when a bin's whole recall interval is at or above ``min_recall``,
    ``"fails"`` when it is wholly below, ``"open"`` when the interval straddles it."""
    if np.isfinite(lo) and lo >= min_recall:
        return "meets"
    if np.isfinite(hi) and hi < min_recall:
        return "fails"
    return "open"


def _reliable_limits(centres: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Largest and smallest bin centre with ``ok`` along the last axis (NaN where none)."""
    big = np.where(ok, centres, -np.inf).max(axis=-1)
    small = np.where(ok, centres, np.inf).min(axis=-1)
    return np.where(np.isfinite(big), big, np.nan), np.where(np.isfinite(small), small, np.nan)


def _interval(values: np.ndarray) -> tuple[float, float]:
    """The bootstrap percentile interval of resampled estimates (NaN when half are undefined)."""
    finite = values[np.isfinite(values)]
    if len(finite) < len(values) / 2:
        return np.nan, np.nan
    alpha = 1.0 - stats.CONFIDENCE
    lo, hi = np.quantile(finite, [alpha / 2.0, 1.0 - alpha / 2.0])
    return float(lo), float(hi)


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
        c = c.sort_values("range_bin_m")
        centres = c["range_bin_m"].to_numpy(float)
        reliable_hi, reliable_lo = _reliable_limits(centres, c["recall"].to_numpy(float) >= min_recall)
        # the limits' intervals: each bin's frames resampled (stratified by bin), limits re-read
        boot = stats.resample_bin_counts(c["detected"], c["frames"])
        boot_hi, boot_lo = _reliable_limits(centres, boot / c["frames"].to_numpy(float) >= min_recall)
        detected = group[group["array_detected"].astype(bool)]["range_m"]
        n_det = int(group["array_detected"].astype(bool).sum())
        rec_lo, rec_hi = stats.clopper_pearson(n_det, len(group))
        row = dict(zip(by, key))
        row.update(frames_with_marker=len(group), recall=n_det / len(group), recall_lo=rec_lo, recall_hi=rec_hi,
                   max_reliable_range_m=float(reliable_hi), min_reliable_range_m=float(reliable_lo),
                   max_detected_range_m=float(detected.max()) if len(detected) else np.nan,
                   min_detected_range_m=float(detected.min()) if len(detected) else np.nan,
                   range_bins=len(c), fewest_frames_in_a_bin=int(c["frames"].min()) if len(c) else 0)
        row["max_reliable_range_m_lo"], row["max_reliable_range_m_hi"] = _interval(boot_hi)
        row["min_reliable_range_m_lo"], row["min_reliable_range_m_hi"] = _interval(boot_lo)
        if envelope is not None:
            lo, hi = envelope
            inside = c[in_span(c["range_bin_m"], lo, hi)]
            states = [bin_state(a, b, min_recall) for a, b in zip(inside["recall_lo"], inside["recall_hi"])]
            row["envelope_bins"] = len(inside)
            row["envelope_bins_reliable"] = int((inside["recall"] >= min_recall).sum())
            row["envelope_bins_meeting"] = states.count("meets")
            row["envelope_bins_failing"] = states.count("fails")
            row["envelope_fewest_frames"] = int(inside["frames"].min()) if len(inside) else 0
            worst = inside.sort_values(["recall", "frames"]).head(1)
            row["envelope_worst_recall"] = float(worst["recall"].iloc[0]) if len(worst) else np.nan
            row["envelope_worst_recall_lo"] = float(worst["recall_lo"].iloc[0]) if len(worst) else np.nan
            row["envelope_worst_recall_hi"] = float(worst["recall_hi"].iloc[0]) if len(worst) else np.nan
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


POSE_STATS = [(f"{err}_{name}_{unit}", f"{err}_{unit}", q) for err, unit in (("trans_err", "m"), ("rot_err", "deg"))
              for name, q in (("median", 0.5), ("p95", 0.95))]


def pose_error_stats(joined: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    """Median and 95th percentile pose errors of ``pose_ok`` rows, per group, each with its
    bootstrap interval (``*_lo``, ``*_hi``; one pose row per frame, so frames are resampled);
    ``flip_fraction`` with its Clopper-Pearson interval."""
    ok = joined[joined["pose_ok"].astype(bool)]
    cols = [*by, "poses"] + [c for name, _, _ in POSE_STATS for c in (name, f"{name}_lo", f"{name}_hi")] + [
        "flip_fraction", "flip_fraction_lo", "flip_fraction_hi"]
    if ok.empty:
        return pd.DataFrame(columns=cols)
    rows = []
    for key, g in ok.groupby(by, observed=True, dropna=False):
        row = dict(zip(by, key if isinstance(key, tuple) else (key,)))
        row["poses"] = len(g)
        for column in ("trans_err", "rot_err"):
            unit = "m" if column == "trans_err" else "deg"
            median, p95 = stats.bootstrap_quantiles(pd.to_numeric(g[f"{column}_{unit}"], errors="coerce"), [0.5, 0.95])
            for name, iv in (("median", median), ("p95", p95)):
                row[f"{column}_{name}_{unit}"], row[f"{column}_{name}_{unit}_lo"] = iv.value, iv.lo
                row[f"{column}_{name}_{unit}_hi"] = iv.hi
        row["flips"] = int(g["flip"].astype(bool).sum())
        rows.append(row)
    out = stats.with_rate_interval(pd.DataFrame(rows), "flips", "poses", "flip_fraction")
    return out[cols]


def false_positive_rates(frames: pd.DataFrame, by: list[str] = CANDIDATE) -> pd.DataFrame:
    """False detections on frames without the marker, per group (empty when there are none).

    ``fp_frame_fraction``: share of negative frames with at least one false detection;
    ``fp_per_mquad``: false detections per million candidate quads (a quad yields at most one
    detection, so it is a binomial rate over quads); both with Clopper-Pearson intervals; a
    zero count gives the upper bound only. ``fp_per_frame`` is the mean count per frame.
    """
    neg = frames[frames["is_negative"].astype(bool)]
    cols = [*by, "negative_frames", "false_positives", "fp_per_frame", "fp_frames", "fp_frame_fraction",
            "fp_frame_fraction_lo", "fp_frame_fraction_hi", "quads", "fp_per_mquad", "fp_per_mquad_lo", "fp_per_mquad_hi"]
    if neg.empty:
        return pd.DataFrame(columns=cols)
    neg = neg.assign(_hit=neg["false_positives"] > 0, _quads=neg["quads_found"].clip(lower=0))
    g = neg.groupby(by, observed=True, dropna=False)
    out = pd.DataFrame({"negative_frames": g.size(), "false_positives": g["false_positives"].sum(),
                        "fp_frames": g["_hit"].sum(), "quads": g["_quads"].sum()}).reset_index()
    out["fp_per_frame"] = out["false_positives"] / out["negative_frames"]
    out = stats.with_rate_interval(out, "fp_frames", "negative_frames", "fp_frame_fraction")
    out = stats.with_rate_interval(out, "false_positives", "quads", "fp_per_mquad", scale=1e6)
    return out[cols]


# what every emulated rate is conditional on: the JeVois A33 model's settings, one column each
TARGET_COLUMNS = ("emulated_threads", "emulated_cores", "emulated_clock_hz", "emulated_ipc", "emulated_ipc_source")


def frame_rates(frames: pd.DataFrame, by: list[str] = CANDIDATE) -> pd.DataFrame:
    """Emulated A33 frame rate and host time per group.

    ``emulated_frames`` were emulated; ``emulated_fps_median`` (bootstrap interval),
    ``emulated_fps_p05`` (5th percentile: 19 frames in 20 are at least this fast) and
    ``emulated_fps_worst`` over them, and the median of frames where the array was detected and
    where it was not, apart (a frame without a detection skips the decode and pose work);
    ``fits_budget_fraction`` of the emulated frames (not of all: the others carry no budget
    verdict), Clopper-Pearson; and the target settings the rates assume (``TARGET_COLUMNS``,
    where the data holds them).
    """
    rows = []
    targets = [c for c in TARGET_COLUMNS if c in frames.columns]
    for key, g in frames.groupby(by, observed=True, dropna=False):
        row = dict(zip(by, key if isinstance(key, tuple) else (key,)))
        fps = pd.to_numeric(g["emulated_fps"], errors="coerce")
        emulated = g[np.isfinite(fps)]
        e_fps = fps[np.isfinite(fps)].to_numpy(float)
        median, p05 = stats.bootstrap_quantiles(e_fps, [0.5, 0.05])
        row.update(emulated_frames=len(emulated), emulated_fps_median=median.value,
                   emulated_fps_median_lo=median.lo, emulated_fps_median_hi=median.hi,
                   emulated_fps_p05=p05.value, emulated_fps_worst=float(e_fps.min()) if len(e_fps) else np.nan,
                   host_time_median_s=float(pd.to_numeric(g["host_time_s"], errors="coerce").median()))
        if {"array_detected", "is_negative"} <= set(emulated.columns):
            detected = emulated["array_detected"].astype(bool) & ~emulated["is_negative"].astype(bool)
            for name, part in (("detected", emulated[detected]), ("not_detected", emulated[~detected])):
                row[f"emulated_frames_{name}"] = len(part)
                row[f"emulated_fps_median_{name}"] = float(part["emulated_fps"].median()) if len(part) else np.nan
        row["fits_budget_frames"] = int(emulated["fits_budget"].fillna(False).astype(bool).sum())
        for c in targets:
            values = sorted({str(v) for v in emulated[c].dropna()})
            row[c] = ", ".join(values) if values else ""
        rows.append(row)
    out = pd.DataFrame(rows)
    out = stats.with_rate_interval(out, "fits_budget_frames", "emulated_frames", "fits_budget_fraction")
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
