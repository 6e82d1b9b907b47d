"""Scoring detections against ground truth: pure functions over plain records.

Per frame, the render's ground truth lists every tag of the array with its true corners in
pixels (distorted, the array spec's corner order) and the detector reports what it found.
:func:`match_detections` pairs them; everything after that is counting, in
:func:`summarize` and friends, over the tidy tables of ``bench/schema.py``.

Matching rule (one frame)
    A detection *matches* a tag of the array when its family (without a subset suffix) and id
    are the tag's and its centre lies within ``match_radius`` (default 0.35) tag sides of the
    true quad's centre. If several detections match one tag the one with the smallest corner
    error is the detection, the others are false detections. Every detection that matches no
    tag is a false detection; it is a *wrong id* when its centre lies within
    ``match_radius`` sides of a tag whose size is within a factor 2 of its own (a tag of the
    array decoded to another id), and that tag's row is flagged ``wrong_id``; a second
    detection of a tag with its own id is a false detection but not a wrong id.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np
import pandas as pd

from deckmark import stats
from deckmark.frames import pose_error

FLIP_ROT_DEG = 30.0  # schema: a pose more than 30 degrees off is the mirror (ambiguous) solution


def base_family(name: str) -> str:
    """A family name without a subset suffix: ``"tagCustom48h12[0-3]"`` -> ``"tagCustom48h12"``."""
    name = str(name).strip()
    return name.split("[", 1)[0] if name.endswith("]") else name


def quad_side_px(corners_px: np.ndarray) -> float:
    """Mean side of a quad (4, 2), pixels (NaN if any corner is NaN)."""
    c = np.asarray(corners_px, dtype=float).reshape(4, 2)
    return float(np.mean(np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)))


def corner_rms_px(corners_a: np.ndarray, corners_b: np.ndarray) -> float:
    """RMS distance between corresponding corners of two quads, pixels."""
    a = np.asarray(corners_a, dtype=float).reshape(4, 2)
    b = np.asarray(corners_b, dtype=float).reshape(4, 2)
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


@dataclass
class TagScore:
    """One tag of the array in one frame (a ``row_kind='tag'`` row)."""

    family: str
    tag_id: int
    level: int
    detected: bool
    wrong_id: bool
    hamming: int
    decision_margin: float
    corner_err_px: float
    px_per_bit: float
    visible_fraction: float
    tag_in_shadow_fraction: float


@dataclass
class FalseDetection:
    """A detection matching no tag of the array (a ``row_kind='false_positive'`` row)."""

    family: str
    tag_id: int
    hamming: int
    decision_margin: float
    wrong_id: bool            # it sits on a tag of the array that it decoded wrongly
    on_tag_id: int            # that tag's id, -1 if it sits on none


def _get(obj: Any, name: str, default: Any = None) -> Any:
    return obj.get(name, default) if isinstance(obj, dict) else getattr(obj, name, default)


def _truth_geometry(tag: dict) -> tuple[np.ndarray, np.ndarray, float]:
    corners = np.asarray(tag["corners_px"], dtype=float).reshape(4, 2)
    return corners, corners.mean(axis=0), quad_side_px(corners)


def match_detections(truth_tags: Sequence[dict], detections: Iterable[Any], *, match_radius: float = 0.35
                     ) -> tuple[list[TagScore], list[FalseDetection], list[Any]]:
    """Pair one frame's detections with the array's true tags.

    Parameters
    ----------
    truth_tags : list of dict
        The ground truth's ``tags``: ``family``, ``id``, ``level``, ``corners_px`` (4x2, the
        array spec's corner order), ``visible_fraction``, ``shadow_fraction``, ``px_per_cell``.
        Empty for a negative frame.
    detections : iterable
        Objects (or dicts) with ``family``, ``id``, ``hamming``, ``decision_margin``,
        ``corners_px`` (4, 2) and ``center_px`` (2,).
    match_radius : float
        How far (in tag sides) a detection's centre may lie from the true centre.

    Returns
    -------
    tag_scores : list of TagScore
        One per true tag, in the truth's order.
    false_detections : list of FalseDetection
    matched : list
        For each true tag its matching detection, or None.
    """
    detections = list(detections)
    geometry = [_truth_geometry(t) for t in truth_tags]
    dets = [(base_family(_get(d, "family")), int(_get(d, "id")),
             np.asarray(_get(d, "corners_px"), dtype=float).reshape(4, 2),
             np.asarray(_get(d, "center_px"), dtype=float).reshape(2)) for d in detections]
    used = [False] * len(dets)
    matched: list[Any] = [None] * len(truth_tags)
    errors = [math.nan] * len(truth_tags)
    for ti, tag in enumerate(truth_tags):
        _, centre, side = geometry[ti]
        if not math.isfinite(side) or side <= 0:
            continue
        family, tag_id = base_family(tag["family"]), int(tag["id"])
        best, best_err = None, math.inf
        for di, (dfam, did, dcorners, dcentre) in enumerate(dets):
            if used[di] or dfam != family or did != tag_id:
                continue
            if np.linalg.norm(dcentre - centre) > match_radius * side:
                continue
            err = corner_rms_px(dcorners, geometry[ti][0])
            if err < best_err:
                best, best_err = di, err
        if best is not None:
            used[best] = True
            matched[ti] = detections[best]
            errors[ti] = best_err
    wrong_on = [False] * len(truth_tags)
    false: list[FalseDetection] = []
    for di, (dfam, did, dcorners, dcentre) in enumerate(dets):
        if used[di]:
            continue
        dside = quad_side_px(dcorners)
        on = -1
        for ti in range(len(truth_tags)):
            _, centre, side = geometry[ti]
            if not (math.isfinite(side) and side > 0):
                continue
            same = base_family(truth_tags[ti]["family"]) == dfam and int(truth_tags[ti]["id"]) == did
            if not same and np.linalg.norm(dcentre - centre) <= match_radius * side and 0.5 <= dside / side <= 2.0:
                on = ti
                break
        if on >= 0:
            wrong_on[on] = True
        d = detections[di]
        false.append(FalseDetection(family=dfam, tag_id=did, hamming=int(_get(d, "hamming", -1)),
                                    decision_margin=float(_get(d, "decision_margin", math.nan)),
                                    wrong_id=on >= 0,
                                    on_tag_id=int(truth_tags[on]["id"]) if on >= 0 else -1))
    scores = []
    for ti, tag in enumerate(truth_tags):
        d = matched[ti]
        px_per_cell = tag.get("px_per_cell")
        scores.append(TagScore(
            family=base_family(tag["family"]), tag_id=int(tag["id"]), level=int(tag.get("level", 0)),
            detected=d is not None, wrong_id=wrong_on[ti],
            hamming=int(_get(d, "hamming", -1)) if d is not None else -1,
            decision_margin=float(_get(d, "decision_margin", math.nan)) if d is not None else math.nan,
            corner_err_px=errors[ti],
            px_per_bit=float(px_per_cell) if px_per_cell is not None else math.nan,
            visible_fraction=float(tag.get("visible_fraction", math.nan)),
            tag_in_shadow_fraction=float(tag.get("shadow_fraction", math.nan)),
        ))
    return scores, false, matched


def pose_errors(T_est: np.ndarray | None, T_true: np.ndarray) -> tuple[float, float, bool]:
    """Translation error (m), rotation error (deg) and flip flag of an estimated pose.

    ``T_est`` None (no pose) gives NaN, NaN, False.
    """
    if T_est is None:
        return math.nan, math.nan, False
    trans, rot_rad = pose_error(T_est, T_true)
    rot_deg = math.degrees(rot_rad)
    return trans, rot_deg, rot_deg > FLIP_ROT_DEG


# -- summaries ---------------------------------------------------------------------------------

def range_bins(ranges_m: np.ndarray, edges_m: Sequence[float] | None = None, *, max_distinct: int = 30
               ) -> tuple[np.ndarray, np.ndarray]:
    """Bin index per frame and each bin's (low, high) edges, metres.

    With ``edges_m`` the bins are ``[e_i, e_{i+1})`` (frames outside get -1). Without, each
    distinct range (to 1 mm) is its own bin when there are at most ``max_distinct`` of them (a
    grid sweep), else 12 bins of equal width span the ranges.
    """
    r = np.asarray(ranges_m, dtype=float)
    if edges_m is not None:
        e = np.asarray(edges_m, dtype=float)
        idx = np.searchsorted(e, r, side="right") - 1
        idx[(idx < 0) | (idx >= len(e) - 1)] = -1
        return idx, np.stack([e[:-1], e[1:]], axis=1)
    finite = r[np.isfinite(r)]
    if finite.size == 0:
        return np.full(r.shape, -1), np.zeros((0, 2))
    distinct = np.unique(np.round(finite, 3))
    if distinct.size <= max_distinct:
        idx = np.full(r.shape, -1)
        ok = np.isfinite(r)
        idx[ok] = np.searchsorted(distinct, np.round(r[ok], 3))
        return idx, np.stack([distinct, distinct], axis=1)
    e = np.linspace(finite.min(), finite.max(), 13)
    idx = np.clip(np.searchsorted(e, r, side="right") - 1, 0, 11)
    idx[~np.isfinite(r)] = -1
    return idx, np.stack([e[:-1], e[1:]], axis=1)


GROUP = ["scenario", "layout", "config_id"]


def recall_vs_range(frames: pd.DataFrame, edges_m: Sequence[float] | None = None) -> pd.DataFrame:
    """Array recall per configuration and range bin, over the positive frames.

    Columns: scenario, layout, config_id, range_lo_m, range_hi_m, range_max_seen_m (the
    largest range of a frame in the bin), frames, detected, recall and its 95 %
    Clopper-Pearson ``recall_lo``, ``recall_hi``.
    """
    pos = frames[~frames["is_negative"].astype(bool)]
    cols = GROUP + ["range_lo_m", "range_hi_m", "range_max_seen_m", "frames", "detected", "recall",
                    "recall_lo", "recall_hi"]
    if pos.empty:
        return pd.DataFrame(columns=cols)
    idx, edges = range_bins(pos["range_m"].to_numpy(), edges_m)
    pos = pos.assign(_bin=idx)
    pos = pos[pos["_bin"] >= 0]
    rows = []
    for key, g in pos.groupby(GROUP + ["_bin"], sort=True):
        b = int(key[-1])
        rows.append((*key[:-1], float(edges[b, 0]), float(edges[b, 1]), float(g["range_m"].max()),
                     int(len(g)), int(g["array_detected"].astype(bool).sum())))
    out = pd.DataFrame(rows, columns=cols[:-3])
    return stats.with_rate_interval(out, "detected", "frames", "recall")[cols]


def max_reliable_range(recall_bins: pd.DataFrame, threshold: float = 0.95) -> float:
    """The largest range (``range_max_seen_m``) of a bin whose recall is at least ``threshold``; NaN if none."""
    ok = recall_bins[recall_bins["recall"] >= threshold]
    return float(ok["range_max_seen_m"].max()) if not ok.empty else math.nan


def _quantile(values: pd.Series, q: float) -> float:
    v = values.dropna()
    return float(v.quantile(q)) if not v.empty else math.nan


def _quantiles(values: pd.Series, name: str, unit: str, qs=(("median", 0.5), ("p95", 0.95))) -> dict[str, float]:
    """``{name}_{q}{unit}`` and its bootstrap ``_lo``/``_hi`` (frames resampled) for each quantile."""
    out = {}
    for (label, _), iv in zip(qs, stats.bootstrap_quantiles(pd.to_numeric(values, errors="coerce"), [q for _, q in qs])):
        out[f"{name}_{label}{unit}"], out[f"{name}_{label}{unit}_lo"], out[f"{name}_{label}{unit}_hi"] = iv.value, iv.lo, iv.hi
    return out


def _rate(k: float, n: float, name: str, scale: float = 1.0) -> dict[str, float]:
    """``name = scale k / n`` with its Clopper-Pearson ``name_lo``, ``name_hi`` (NaN when n = 0)."""
    if not n or not np.isfinite(n):
        return {name: math.nan, f"{name}_lo": math.nan, f"{name}_hi": math.nan}
    k = min(float(k), float(n))
    lo, hi = stats.clopper_pearson(k, n)
    return {name: scale * k / n, f"{name}_lo": scale * lo, f"{name}_hi": scale * hi}


def summarize(frames: pd.DataFrame, poses: pd.DataFrame, *, edges_m: Sequence[float] | None = None,
              recall_threshold: float = 0.95, pose_method: str = "joint") -> pd.DataFrame:
    """One row per (scenario, layout, configuration): the ``SUMMARY`` columns of the schema.

    Pose errors are over the positive frames where ``pose_method`` gave a pose; false-positive
    rates over the negative frames (NaN when there are none); ``fits_budget`` over the frames
    that were emulated (NA when none were).
    """
    from .schema import CONFIG

    bins = recall_vs_range(frames, edges_m)
    method_poses = poses[poses["pose_method"] == pose_method]  # once, not per configuration
    rows = []
    for key, g in frames.groupby(GROUP, sort=True):
        pos = g[~g["is_negative"].astype(bool)]
        neg = g[g["is_negative"].astype(bool)]
        first = g.iloc[0]
        row: dict[str, Any] = dict(zip(GROUP, key))
        row["array_name"] = pos["array_name"].iloc[0] if not pos.empty else pd.NA
        for c in CONFIG:
            row[c] = first[c]
        row["frames"] = int(len(g))
        row["positive_frames"] = int(len(pos))
        row["negative_frames"] = int(len(neg))
        row.update(_rate(pos["array_detected"].astype(bool).sum(), len(pos), "recall"))
        b = bins[(bins["scenario"] == key[0]) & (bins["layout"] == key[1]) & (bins["config_id"] == key[2])]
        row["max_reliable_range_m"] = max_reliable_range(b, recall_threshold)
        # its interval: each bin's frames resampled, the limit read again (stats.resample_bin_counts)
        boot = stats.resample_bin_counts(b["detected"], b["frames"]) / np.maximum(b["frames"].to_numpy(float), 1)
        seen = b["range_max_seen_m"].to_numpy(float)
        limits = np.where(boot >= recall_threshold, seen, -np.inf).max(axis=1) if len(b) else np.array([np.nan])
        limits = np.where(np.isfinite(limits), limits, np.nan)
        finite = limits[np.isfinite(limits)]
        lo_hi = np.quantile(finite, [0.025, 0.975]) if len(finite) >= len(limits) / 2 and len(finite) else (math.nan,) * 2
        row["max_reliable_range_m_lo"], row["max_reliable_range_m_hi"] = float(lo_hi[0]), float(lo_hi[1])
        det = pos[pos["array_detected"].astype(bool)]
        row["min_range_m"] = float(det["range_m"].min()) if not det.empty else math.nan
        p = method_poses[(method_poses["scenario"] == key[0]) & (method_poses["config_id"] == key[2])
                         & method_poses["frame_id"].isin(pos["frame_id"])]
        ok = p[p["pose_ok"].astype(bool)]
        row.update(_rate(len(ok), len(pos), "pose_ok_fraction"))
        row["poses"] = int(len(ok))
        row.update(_quantiles(ok["trans_err_m"], "trans_err", "_m"))
        row.update(_quantiles(ok["rot_err_deg"], "rot_err", "_deg"))
        row.update(_rate(ok["flip"].astype(bool).sum(), len(ok), "flip_fraction"))
        fp = float(neg["false_positives"].sum()) if not neg.empty else math.nan
        quads = float(neg["quads_found"].clip(lower=0).sum()) if not neg.empty else math.nan
        row["false_positives"] = fp
        row["quads_on_negatives"] = quads
        row["false_positives_per_frame"] = fp / len(neg) if len(neg) else math.nan
        row.update(_rate((neg["false_positives"] > 0).sum(), len(neg), "false_positive_frame_fraction"))
        row.update(_rate(fp, quads, "false_positives_per_mquad", scale=1e6))
        row["wrong_id_per_frame"] = float(pos["wrong_ids"].mean()) if not pos.empty else math.nan
        row["host_time_median_s"] = _quantile(g["host_time_s"], 0.5)
        emulated = g[g["emulated"].astype(bool)] if "emulated" in g else g[g["emulated_time_s"].notna()]
        row["emulated_frames"] = int(len(emulated))
        row.update(_quantiles(emulated["emulated_fps"], "emulated_fps", "", (("median", 0.5), ("p05", 0.05))))
        row["emulated_fps_worst"] = float(emulated["emulated_fps"].min()) if not emulated.empty else math.nan
        row.update(_rate(emulated["fits_budget"].fillna(False).astype(bool).sum(), len(emulated), "fits_budget_fraction"))
        row["fits_budget"] = bool(emulated["fits_budget"].fillna(False).astype(bool).all()) if not emulated.empty else pd.NA
        rows.append(row)
    out = pd.DataFrame(rows)
    if not out.empty:
        out["fits_budget"] = out["fits_budget"].astype("boolean")
    return out


def hamming_tradeoff(frames: pd.DataFrame, theory: Any = None) -> pd.DataFrame:
    """False-positive rate and recall against bits corrected, per layout and family.

    One row per (scenario, layout, detector, family, bits_corrected), over every other
    configuration field pooled. Measured: false detections per negative frame and per
    candidate quad on the negatives; wrong-id detections per positive frame; array recall on
    clear, spray (``spray_density_m3 > 0``)
    and shadow (``shadow_fraction > 0``) positives, and each recall's gain over the smallest
    bits_corrected of the same layout and family. ``theory``, when given, is a callable
    ``theory(family, bits_corrected) -> dict`` whose entries become columns (the families
    issue's per-quad rate with and without the 4 rotations).
    """
    keys = ["scenario", "layout", "detector", "family", "bits_corrected"]
    rows = []
    for key, g in frames.groupby(keys, sort=True):
        pos = g[~g["is_negative"].astype(bool)]
        neg = g[g["is_negative"].astype(bool)]
        row = dict(zip(keys, key))
        row["negative_frames"] = int(len(neg))
        fp = float(neg["false_positives"].sum()) if not neg.empty else math.nan
        quads = float(neg["quads_found"].clip(lower=0).sum()) if not neg.empty else math.nan
        row["false_positives"] = fp
        row["quads_on_negatives"] = quads
        row["false_positives_per_frame"] = fp / len(neg) if len(neg) else math.nan
        row.update(_rate(fp, quads, "false_positive_rate_per_quad"))
        row["positive_frames"] = int(len(pos))
        row["wrong_ids_per_positive_frame"] = float(pos["wrong_ids"].mean()) if len(pos) else math.nan
        spray = pos["spray_density_m3"].fillna(0) > 0
        shadow = pos["shadow_fraction"].fillna(0) > 0
        for name, mask in (("clear", ~spray & ~shadow), ("spray", spray), ("shadow", shadow)):
            sel = pos[mask]
            row.update(_rate(sel["array_detected"].astype(bool).sum(), len(sel), f"recall_{name}"))
            row[f"frames_{name}"] = int(len(sel))
        if theory is not None:
            row.update(theory(key[3], int(key[4])))
        rows.append(row)
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    # each row's baseline: the row of its (scenario, layout, detector, family) with the fewest bits corrected
    base_row = out.groupby(keys[:-1], sort=False, dropna=False)["bits_corrected"].transform("idxmin")
    for name in ("clear", "spray", "shadow"):
        recall = out[f"recall_{name}"]
        out[f"recall_gain_{name}"] = recall.to_numpy() - recall.loc[base_row].to_numpy()
    return out


def pose_by_wave(frames: pd.DataFrame, poses: pd.DataFrame, reference: Sequence[dict] | None = None) -> pd.DataFrame:
    """Pose errors per wave condition (kind and model-scale amplitude), per configuration and method.

    One row per (scenario, layout, config_id, pose_method, wave_kind, wave_amplitude_m) over
    the positive frames: frames, poses found, mean / standard deviation / median / 95th
    percentile of the translation (m) and rotation (deg) errors. With ``reference`` (rows with
    ``amplitude_m`` and other fields, e.g. the thesis's Table 5.3), its fields are joined on the
    amplitude (to 1 mm) with a ``thesis_`` prefix. The thesis's figures are its filtered (UKF)
    estimates against motion capture; these are single-frame vision poses against exact truth.
    """
    keys = ["scenario", "layout", "config_id", "pose_method", "wave_kind", "wave_amplitude_m"]
    pos = frames[~frames["is_negative"].astype(bool)][["scenario", "layout", "config_id", "frame_id", "wave_kind",
                                                        "wave_amplitude_m", "range_m"]]
    if pos.empty or poses.empty:
        return pd.DataFrame(columns=keys)
    joined = poses.merge(pos, on=["scenario", "layout", "config_id", "frame_id"], how="inner")
    rows = []
    for key, g in joined.groupby(keys, sort=True):
        ok = g[g["pose_ok"].astype(bool)]
        row = dict(zip(keys, key))
        row.update(frames=int(len(g)), poses=int(len(ok)), range_min_m=float(g["range_m"].min()),
                   range_max_m=float(g["range_m"].max()))
        for col, name in (("trans_err_m", "trans_err"), ("rot_err_deg", "rot_err")):
            unit = "_m" if col.endswith("_m") else "_deg"
            v = ok[col].dropna()
            row[f"{name}_mean{unit}"] = float(v.mean()) if len(v) else math.nan
            row[f"{name}_sd{unit}"] = float(v.std(ddof=1)) if len(v) > 1 else math.nan
            row.update(_quantiles(v, name, unit))
        rows.append(row)
    out = pd.DataFrame(rows)
    if reference:
        ref = pd.DataFrame(list(reference))
        if "amplitude_m" in ref:
            ref = ref.rename(columns={c: f"thesis_{c}" for c in ref.columns if c != "amplitude_m"})
            ref["_amp"] = ref.pop("amplitude_m").astype(float).round(3)
            out["_amp"] = out["wave_amplitude_m"].astype(float).round(3)
            out = out.merge(ref, on="_amp", how="left").drop(columns="_amp")
    return out
