"""Per-sequence figures of the per-frame table: lock, dropouts, errors, consistency.

Every figure carries its n and, where it is an estimate from frames, a 95 % interval
(deckmark/stats.py): rates by Clopper-Pearson, means and standard deviations by a bootstrap
over blocks of consecutive frames (the frames of one sequence are correlated in time, so
single frames would claim too narrow an interval).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import stats as sps

from deckmark import stats

NEES_DOF = 12
BLOCK_S = 2.0          # bootstrap block length: a few deck periods of the thesis's waves


def dropouts(t_s: np.ndarray, updated: np.ndarray) -> list[tuple[float, float]]:
    """(start_s, duration_s) of every run of frames without a measurement update after the first lock.

    A dropout starts at the first frame without an update and lasts until the next frame with
    one (or the sequence's end).
    """
    t_s, updated = np.asarray(t_s, float), np.asarray(updated, bool)
    out, start = [], None
    first = np.flatnonzero(updated)
    if not len(first):
        return out
    for t, u in zip(t_s[first[0]:], updated[first[0]:]):
        if not u and start is None:
            start = t
        elif u and start is not None:
            out.append((start, t - start))
            start = None
    if start is not None:
        out.append((start, t_s[-1] - start))
    return out


def _block_bootstrap(values: np.ndarray, t_s: np.ndarray, fn) -> tuple[float, float, float]:
    values = np.asarray(values, float)
    ok = np.isfinite(values)
    values, t_s = values[ok], np.asarray(t_s, float)[ok]
    if len(values) == 0:
        return math.nan, math.nan, math.nan
    blocks = np.floor((t_s - t_s[0]) / BLOCK_S).astype(int)
    groups = [values[blocks == b] for b in np.unique(blocks)]
    rng = np.random.default_rng(stats.BOOTSTRAP_SEED)
    reps = [fn(np.concatenate([groups[j] for j in rng.integers(0, len(groups), len(groups))]))
            for _ in range(stats.N_RESAMPLES)]
    lo, hi = np.nanpercentile(reps, [2.5, 97.5])
    return float(fn(values)), float(lo), float(hi)


def sequence_summary(frames: pd.DataFrame, *, touchdown_window_s: float = 1.0) -> dict:
    """One row of figures for one sequence's per-frame table (bench/sequence/run.py's columns)."""
    f = frames.sort_values("t_s")
    t = f["t_s"].to_numpy()
    upd = f["updated"].to_numpy(bool)
    n = len(f)
    lock = t[np.argmax(upd)] - t[0] if upd.any() else math.nan
    drops = dropouts(t, upd)
    det = int(f["detected"].sum())
    det_lo, det_hi = stats.clopper_pearson(det, n)
    nees = f["nees"].to_numpy(float)
    band = sps.chi2.ppf([0.025, 0.975], NEES_DOF)
    locked = np.isfinite(nees) & f["locked"].to_numpy(bool)
    k_in = int(np.sum((nees[locked] > band[0]) & (nees[locked] < band[1])))
    in_lo, in_hi = stats.clopper_pearson(k_in, int(locked.sum())) if locked.any() else (math.nan, math.nan)
    row = {"frames": n, "detected_frames": det, "detection_rate": det / n if n else math.nan,
           "detection_rate_lo": float(det_lo), "detection_rate_hi": float(det_hi),
           "time_to_first_lock_s": lock, "dropouts": len(drops),
           "longest_dropout_s": max((d for _, d in drops), default=0.0),
           "last_update_before_end_s": (t[-1] - t[np.flatnonzero(upd)[-1]]) if upd.any() else math.nan,
           "lost_near_touchdown": bool(upd.any() and t[-1] - t[np.flatnonzero(upd)[-1]] > touchdown_window_s),
           "resets": int(f["resets"].max()) if n else 0,
           "false_positive_frames": int((f["false_positives"] > 0).sum()),
           "nees_locked_frames": int(locked.sum()), "nees_in_band": k_in / locked.sum() if locked.any() else math.nan,
           "nees_in_band_lo": float(in_lo), "nees_in_band_hi": float(in_hi)}
    # false-positive-driven jumps: a frame with a false positive whose filtered error grew by
    # more than three times the filter's own position sigma
    grew = f["filt_pos_err_m"].diff().to_numpy() > 3 * f["sigma_pos_m"].to_numpy()
    row["false_positive_jumps"] = int(np.sum(grew & (f["false_positives"].to_numpy() > 0)))
    for col in ("raw_pos_err_m", "filt_pos_err_m", "raw_rot_err_deg", "filt_rot_err_deg"):
        v = f[col].to_numpy(float)
        row[f"{col}_n"] = int(np.isfinite(v).sum())
        for name, fn in (("mean", np.mean), ("std", lambda x: np.std(x, ddof=1) if len(x) > 1 else math.nan)):
            est, lo, hi = _block_bootstrap(v, t, fn)
            row[f"{col}_{name}"], row[f"{col}_{name}_lo"], row[f"{col}_{name}_hi"] = est, lo, hi
    return row
