"""Sequence report: landing approaches as time series, and the thesis's Table 5.3 like-for-like.

Reads a sequence run's folder (bench/sequence/run.py: ``sequences.parquet``, one row per
frame, and ``sequence_summary.csv``, one row per sequence) and shows, per sequence, the
timeline (range, ids detected, raw and filtered position and rotation error against time,
the filter's 3-sigma), the error against range, and, for the hover sequences of Table 5.2's
conditions, the thesis's Table 5.3 beside ours: the mean and standard deviation over the
hover of the filtered position error (its eq. 5.9) and rotation error (eq. 5.10), now from
the same estimator on the same kind of data (a time series through the UKF, not single
frames). Intervals: 95 % block bootstrap over 2 s blocks (bench/sequence/metrics.py).

``WHY_DIFFERENT`` says where and why ours differ from the thesis's, on the page.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from deckmark.errors import DeckmarkError

from . import style
from .html import Report

# Thesis Table 5.3 (line ~1008): wave amplitude (m, model scale, Table 5.2's rows in order),
# mean and standard deviation of the filtered position error (m) and rotation error (deg).
THESIS_TABLE_5_3 = pd.DataFrame({
    "condition": [f"5.2:{i}" for i in range(7)],
    "amplitude_m": [0.0, 0.06, 0.12, 0.18, 0.24, 0.22, 0.33],
    "thesis_pos_err_mean_m": [0.083, 0.158, 0.147, 0.114, 0.113, 0.234, 0.092],
    "thesis_pos_err_std_m": [0.0057, 0.0080, 0.0088, 0.0137, 0.0164, 0.0096, 0.0163],
    "thesis_rot_err_mean_deg": [1.832, 1.833, 2.312, 2.314, 3.137, 1.966, 2.393],
    "thesis_rot_err_std_deg": [0.2090, 0.3735, 0.5123, 0.5339, 0.7270, 0.3434, 0.4754],
})


WHY_DIFFERENT = (
    "Where and why ours differ from the thesis's: its ground truth was motion capture and its camera mount "
    "was set by hand (it names mount error and the motion capture's y-axis uncertainty as systematic "
    "error, section 5.3.2.5); ours is the render's exact truth with the mount exactly known, so ours "
    "holds no systematic error of that kind and is expected below its means. Its camera ran at 48 Hz, "
    "ours at the scenario's stride (frame_rate_hz); its vehicle's sway is not characterised, ours is a "
    "stated model (bench/sequence/trajectory.py).")


def load_sequence_run(folder) -> tuple[pd.DataFrame, pd.DataFrame]:
    folder = Path(folder)
    try:
        return pd.read_parquet(folder / "sequences.parquet"), pd.read_csv(folder / "sequence_summary.csv")
    except (OSError, ValueError) as exc:
        raise DeckmarkError(f"expected a sequence run's sequences.parquet and sequence_summary.csv "
                            f"({exc.__class__.__name__})", source=str(folder)) from None


def table_5_3(summary: pd.DataFrame) -> pd.DataFrame:
    """Thesis Table 5.3 beside the filtered errors of the hover sequences of the same rows."""
    cols = {"filt_pos_err_m_mean": "pos_err_mean_m", "filt_pos_err_m_std": "pos_err_std_m",
            "filt_rot_err_deg_mean": "rot_err_mean_deg", "filt_rot_err_deg_std": "rot_err_std_deg"}
    keep = ["condition", "frames", "frame_rate_hz", "filt_pos_err_m_n"]
    for c in cols:
        keep += [c, f"{c}_lo", f"{c}_hi"]
    ours = summary[summary["condition"].str.startswith("5.2:")][keep]
    ours = ours.rename(columns={**{c: v for c, v in cols.items()},
                                **{f"{c}_lo": f"{v}_lo" for c, v in cols.items()},
                                **{f"{c}_hi": f"{v}_hi" for c, v in cols.items()},
                                "filt_pos_err_m_n": "frames_scored"})
    t = THESIS_TABLE_5_3.merge(ours, on="condition", how="inner")
    t["pos_ratio_to_thesis"] = t["pos_err_mean_m"] / t["thesis_pos_err_mean_m"]
    t["rot_ratio_to_thesis"] = t["rot_err_mean_deg"] / t["thesis_rot_err_mean_deg"]
    return t


def _timeline(report: Report, name: str, f: pd.DataFrame, caption: str) -> None:
    with style.figure(4, 1, size=(9.6, 8.4), sharex=True) as (fig, axes):
        t = f["t_s"]
        axes[0, 0].plot(t, f["range_m"], color=style.colour(0))
        axes[0, 0].set_ylabel("range (m)")
        ids = [(tt, int(i)) for tt, s in zip(t, f["ids_detected"]) for i in str(s).split(",") if s]
        if ids:
            axes[1, 0].scatter([a for a, _ in ids], [b for _, b in ids], s=6, color=style.colour(1))
        fp = f[f["false_positives"] > 0]
        axes[1, 0].scatter(fp["t_s"], np.full(len(fp), -1), s=10, marker="x", color="#D55E00", label="false positive")
        axes[1, 0].set_ylabel("ids detected")
        for ax, raw, filt, sig, unit, scale in (
                (axes[2, 0], "raw_pos_err_m", "filt_pos_err_m", "sigma_pos_m", "position error (cm)", 100.0),
                (axes[3, 0], "raw_rot_err_deg", "filt_rot_err_deg", "sigma_rot_deg", "rotation error (deg)", 1.0)):
            ax.plot(t, scale * f[raw], ".", ms=3, color=style.colour(5), label="raw (camera)")
            ax.plot(t, scale * f[filt], color=style.colour(0), label="filtered (UKF)")
            ax.plot(t, 3 * scale * f[sig], ls="--", color="grey", label="filter 3 sigma")
            ax.set_ylabel(unit)
        axes[2, 0].legend()
        axes[3, 0].set_xlabel("time (s)")
        report.figure(name, fig, caption)


def _key_frames(report: Report, folder: Path, frames: pd.DataFrame) -> None:
    """A sheet of each sequence's key frames from its overlays: first, first lock, worst filtered error, last."""
    import matplotlib.image as mpimg

    sheets = []
    for (seq, cond), f in frames.groupby(["sequence", "condition"], sort=False):
        f = f.sort_values("t_s").reset_index(drop=True)
        picks = {"first": 0, "first lock": int(f["updated"].to_numpy().argmax()),
                 "worst filtered": int(f["filt_pos_err_m"].to_numpy().argmax()), "last": len(f) - 1}
        paths = {k: folder / "sequences" / seq / cond.replace(":", "-") / "overlay" / f"{int(f.loc[i, 'frame_index']):05d}.png"
                 for k, i in picks.items()}
        if all(p.exists() for p in paths.values()):
            sheets.append((seq, cond, f, picks, paths))
    if not sheets:
        report.note_missing("no frame overlays in the run folder (video: false): no key-frame sheet")
        return
    report.section("Key frames", "Truth corners green, detected corners and ids orange, the array where the "
                   "filter puts it blue (bench/sequence/video.py); each sequence is also an MP4 beside its parts.")
    with style.figure(len(sheets), 4, size=(12.0, 2.4 * len(sheets))) as (fig, axes):
        for r, (seq, cond, f, picks, paths) in enumerate(sheets):
            for c, (label, i) in enumerate(picks.items()):
                ax = axes[r, c]
                ax.imshow(mpimg.imread(paths[label]))
                ax.set_axis_off()
                ax.set_title(f"{cond} {label}, t {f.loc[i, 't_s']:.2f} s", fontsize=9)
        report.figure("key_frames", fig, f"Key frames of {len(sheets)} sequences (one row each): the first, the "
                      "first with a measurement update, the one with the largest filtered position error, the last.")


def build_sequence_report(folder) -> Report:
    """The sequence report of a run folder."""
    frames, summary = load_sequence_run(folder)
    report = Report("sequence", "Landing approaches as image sequences, the thesis's UKF scored on them")
    n_seq = len(summary)
    basis = (f"{len(frames)} rendered frames in {n_seq} sequences of {', '.join(sorted(set(frames['sequence'])))} "
             f"(run folder {Path(folder).name})")
    worst = summary.loc[summary["filt_pos_err_m_mean"].idxmax()] if n_seq else None
    if worst is not None:
        report.answer(f"Filtered position error, mean over each sequence, at most "
                      f"{100 * worst['filt_pos_err_m_mean']:.1f} cm [{100 * worst['filt_pos_err_m_mean_lo']:.1f}, "
                      f"{100 * worst['filt_pos_err_m_mean_hi']:.1f}] (condition {worst['condition']}, "
                      f"n = {int(worst['filt_pos_err_m_n'])} frames); {int(summary['resets'].sum())} filter resets, "
                      f"{int(summary['lost_near_touchdown'].sum())} sequences lost lock near the end.",
                      ok=bool(summary["resets"].sum() == 0))
    t53 = table_5_3(summary)
    report.section("Table 5.3 like-for-like", WHY_DIFFERENT)
    if t53.empty:
        report.note_missing("no hover sequence of a Table 5.2 condition: Table 5.3 cannot be compared")
    else:
        report.table("table_5_3", t53,
                     "Thesis Table 5.3 (mean and standard deviation over a 35 s hover of the UKF's position "
                     "error, eq. 5.9, and rotation error, eq. 5.10, against motion capture) beside ours: the "
                     "same estimator (chapter 4) on rendered sequences of the same wave rows, against the "
                     f"render's truth, with 95 % block-bootstrap intervals and n frames. Measured on {basis}.")
    report.section("Per sequence", "One row per sequence (bench/sequence/metrics.py): detection rate (Clopper-"
                   "Pearson), time to first lock, dropouts, resets, NEES inside its 95 % chi-square band (12 dof).")
    report.table("sequence_summary", summary, f"Measured on {basis}.", collapsed=True)
    for (seq, cond), f in frames.groupby(["sequence", "condition"], sort=False):
        f = f.sort_values("t_s")
        _timeline(report, f"timeline_{seq}_{cond}".replace(":", "-").replace(".", "_"), f,
                  f"{seq}, condition {cond}: range, ids detected (crosses at -1: frames with a false positive), "
                  f"raw and filtered errors (thesis eqs. 5.9-5.10) and the filter's 3 sigma against time; "
                  f"n = {len(f)} frames.")
    _key_frames(report, Path(folder), frames)
    with style.figure(1, 2, size=(9.6, 3.4)) as (fig, axes):
        axes[0, 0].plot(frames["range_m"], 100 * frames["raw_pos_err_m"], ".", ms=3, color=style.colour(5), label="raw")
        axes[0, 0].plot(frames["range_m"], 100 * frames["filt_pos_err_m"], ".", ms=3, color=style.colour(0),
                        label="filtered")
        axes[0, 1].plot(frames["range_m"], frames["raw_rot_err_deg"], ".", ms=3, color=style.colour(5))
        axes[0, 1].plot(frames["range_m"], frames["filt_rot_err_deg"], ".", ms=3, color=style.colour(0))
        axes[0, 0].set_ylabel("position error (cm)")
        axes[0, 1].set_ylabel("rotation error (deg)")
        for ax in axes[0]:
            ax.set_xlabel("range, camera to array (m)")
        axes[0, 0].legend()
        report.section("Error against range")
        report.figure("error_vs_range", fig, f"Every frame's raw and filtered error against range; n = "
                      f"{len(frames)} frames. Measured on {basis}.")
    return report

