"""Sequence report: landing approaches as time series, and the thesis's Table 5.3 like-for-like.

Reads a sequence run's folder (bench/sequence/run.py: ``sequences.parquet``, one row per
frame, and ``sequence_summary.csv``, one row per sequence) and shows, per sequence, the
timeline (range, ids detected, raw and filtered position and rotation error against time,
the filter's 3-sigma), the error against range, and, for the hover sequences of Table 5.2's
conditions, the thesis's Table 5.3 beside ours: the mean and standard deviation over the
hover of the filtered position error (its eq. 5.9) and rotation error (eq. 5.10), now from
the same estimator on the same kind of data (a time series through the UKF, not single
frames). Intervals: 95 % block bootstrap over 2 s blocks (bench/sequence/metrics.py).

For the landings of Table 6.1's conditions, a landing table (lock, dropouts, loss of lock near
touchdown, error along the descent and at touchdown, the handover from the outer tag to the
inner ones) beside what the thesis's chapter 6 reports of them.

``WHY_DIFFERENT`` and ``WHY_LANDING_DIFFERENT`` say where and why ours differ from the thesis's,
on the page.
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


# What the thesis's chapter 6 reports of its landings (lines ~1020-1100): per Table 6.1 row only the
# landings made out of those tried (render/seastate.py keeps them); Figures 6.2-6.3 plot one landing's
# UKF estimate against motion capture (Table 6.1 row 5, 0.10 m at 0.5 Hz, quartering) without
# printing a figure; Figure 6.9's text: "in some of the landings, the smallest marker in the AprilTag
# array was still detected after touchdown"; section 7.1 bounds the error by 23 cm and 5 degrees
# within 5 m; section 7.2: shadows of the vehicle on the marker "may have caused some missed
# detections". Its procedure (6.1.1): a waypoint 3.5 m above and behind the deck, 10 s wait, an
# approach point 0.5 m above and behind, 10 s wait, then the final descent.
THESIS_LANDING_FIGURE_ROW = "6.1:5"
THESIS_LANDING_BOUND_M, THESIS_LANDING_BOUND_DEG = 0.23, 5.0

WHY_LANDING_DIFFERENT = (
    "Where and why ours differ from the thesis's chapter 6: it prints no error figure per landing or per "
    "condition, only landings made of those tried (Table 6.1), one landing's estimate against motion capture "
    "as plots (Figures 6.2-6.3, row 5), that the smallest tag was sometimes still detected after touchdown "
    "(Figure 6.9) and a bound of 23 cm and 5 degrees within 5 m (section 7.1); so the thesis column is those "
    "facts, not a number to set against ours. Our approach is one tau descent (tau dot 0.4) from 3.5 m out "
    "along the camera's 45 degree line to touchdown in 10 s; the thesis's stopped 10 s at a waypoint 3.5 m "
    "up and 10 s at 0.5 m above and behind the deck before its final descent (section 6.1.1), so its filter "
    "had converged on the inner tags before the last metre and ours has not. We touch down with the IMU "
    "0.2 m straight above the array centre and the camera looking 45 degrees down and ahead, which puts the "
    "array behind the lens in the last few tens of centimetres: the loss of lock near touchdown is that "
    "geometry (the tags leave the image: see any_tag_in_view_until_s), which the thesis's landing spot, not "
    "printed, may not have shared. Our truth is the render's, exact; its was motion capture with a hand-set "
    "camera mount (section 5.3.2.5). Our landings do not fly a controller on the estimate: the path is the "
    "stated one whatever the filter says, so an estimate that drifts is scored, not flown into the deck.")


def tag_levels(folder, frames: pd.DataFrame) -> tuple[dict[int, int], pd.DataFrame]:
    """Each tag id's nesting level (0: the outer tag) and, per frame, the truth's tags fully in the image.

    Read from the run's truth records (``frames/<frame_id>.json``, render/frame.py): the per-frame
    table keeps the ids detected, the truth knows which tags were in view and how they nest.
    Returns the levels and a table (frame_id, in_view_ids) of the frames whose record exists.
    """
    import json

    levels, rows = {}, []
    for fid in frames["frame_id"].unique():
        path = Path(folder) / "frames" / f"{fid}.json"
        if not path.exists():
            continue
        tags = json.loads(path.read_text()).get("tags") or []
        for t in tags:
            levels[int(t["id"])] = int(t["level"])
        rows.append({"frame_id": fid, "in_view_ids": ",".join(str(t["id"]) for t in tags
                                                               if all(t.get("corners_in_image") or [False]))})
    return levels, pd.DataFrame(rows, columns=["frame_id", "in_view_ids"])


def _ids(s) -> list[int]:
    return [int(i) for i in str(s).split(",") if i not in ("", "nan", "None")]


def landing_table(folder, frames: pd.DataFrame, summary: pd.DataFrame) -> pd.DataFrame:
    """One row per landing of a Table 6.1 condition: lock, dropouts, touchdown, handover, errors.

    Columns: the wave row and the thesis's landings (successful of attempts); ``time_to_first_lock_s``,
    ``dropouts``, ``longest_dropout_s``; ``lost_near_touchdown`` (no update in the last 1 s),
    ``last_update_before_end_s`` and ``range_at_last_update_m``; the filtered and raw position
    (m) and rotation (deg) error means over the descent with 95 % block-bootstrap intervals;
    at touchdown (the last frame) the filtered errors, the filter's position sigma and the range;
    the handover: ``outer_last_detected_s`` and its range, ``inner_first_detected_s`` and its
    range, ``handover_s`` (the first frame whose largest detected tag is an inner one),
    ``outer_in_view_until_s`` (the last frame with the outer tag's four corners in the image,
    from the truth) and ``any_tag_in_view_until_s`` (the last with any tag's four corners in
    it): a loss of lock after the latter is the array leaving the image, not the detector.
    """
    from deckmark.render.seastate import THESIS_TABLE_6_1

    land = summary[summary["condition"].str.startswith("6.1:")]
    if land.empty:
        return pd.DataFrame()
    levels, view = tag_levels(folder, frames)
    outer = {i for i, lv in levels.items() if lv == 0}
    out = []
    for _, srow in land.iterrows():
        f = frames[(frames["condition"] == srow["condition"]) & (frames["sequence"] == srow["sequence"])]
        f = f.sort_values("t_s").merge(view, on="frame_id", how="left").reset_index(drop=True)
        wave = THESIS_TABLE_6_1[int(srow["condition"].split(":")[1])]
        det = [_ids(s) for s in f["ids_detected"]]
        t, rng = f["t_s"].to_numpy(), f["range_m"].to_numpy()
        has_outer = np.array([bool(outer & set(d)) for d in det])
        has_inner = np.array([any(levels.get(i, 0) > 0 for i in d) for d in det])
        largest_inner = np.array([bool(d) and min(levels.get(i, 0) for i in d) > 0 for d in det])
        in_view = np.array([bool(outer & set(_ids(s))) for s in f["in_view_ids"].fillna("")])
        upd = np.flatnonzero(f["updated"].to_numpy(bool))

        def at(mask, last=False):
            k = np.flatnonzero(mask)
            return (np.nan, np.nan) if not len(k) else (float(t[k[-1 if last else 0]]), float(rng[k[-1 if last else 0]]))

        row = {"condition": srow["condition"], "amplitude_m": wave.amplitude_m, "frequency_hz": wave.frequency_hz,
               "direction_deg": wave.direction_deg,
               "thesis_landings": f"{wave.landings[0]} of {wave.landings[1]}" if wave.landings else "",
               "frames": int(srow["frames"]), "frame_rate_hz": srow["frame_rate_hz"],
               "detected_frames": int(srow["detected_frames"]),
               "time_to_first_lock_s": srow["time_to_first_lock_s"], "dropouts": int(srow["dropouts"]),
               "longest_dropout_s": srow["longest_dropout_s"],
               "lost_near_touchdown": bool(srow["lost_near_touchdown"]),
               "last_update_before_end_s": srow["last_update_before_end_s"],
               "range_at_last_update_m": float(rng[upd[-1]]) if len(upd) else np.nan,
               "resets": int(srow["resets"])}
        for col in ("filt_pos_err_m", "raw_pos_err_m", "filt_rot_err_deg", "raw_rot_err_deg"):
            for suf in ("", "_lo", "_hi"):
                row[f"{col}_mean{suf}"] = srow[f"{col}_mean{suf}"]
        row |= {"touchdown_filt_pos_err_m": float(f["filt_pos_err_m"].iloc[-1]),
                "touchdown_filt_rot_err_deg": float(f["filt_rot_err_deg"].iloc[-1]),
                "touchdown_sigma_pos_m": float(f["sigma_pos_m"].iloc[-1]),
                "touchdown_range_m": float(rng[-1])}
        row["outer_last_detected_s"], row["outer_last_detected_range_m"] = at(has_outer, last=True)
        row["inner_first_detected_s"], row["inner_first_detected_range_m"] = at(has_inner)
        row["handover_s"], row["handover_range_m"] = at(largest_inner)
        row["outer_in_view_until_s"] = at(in_view, last=True)[0]
        row["any_tag_in_view_until_s"] = at(f["in_view_ids"].fillna("").to_numpy() != "", last=True)[0]
        out.append(row)
    return pd.DataFrame(out)


RANGE_BANDS_M = (0.0, 0.5, 1.0, 2.0, np.inf)


def landing_error_by_range(frames: pd.DataFrame) -> pd.DataFrame:
    """Filtered and raw error along each Table 6.1 descent by range band (m): mean and n frames."""
    f = frames[frames["condition"].str.startswith("6.1:")].copy()
    if f.empty:
        return pd.DataFrame()
    edges = list(RANGE_BANDS_M)
    labels = [f"{lo:g}-{hi:g} m" if np.isfinite(hi) else f"over {lo:g} m" for lo, hi in zip(edges[:-1], edges[1:])]
    f["range_band"] = pd.cut(f["range_m"], edges, labels=labels, right=False)
    g = f.groupby(["condition", "range_band"], observed=True)
    t = g.agg(frames=("t_s", "size"), detected_frames=("detected", "sum"),
              filt_pos_err_m_mean=("filt_pos_err_m", "mean"), raw_pos_err_m_mean=("raw_pos_err_m", "mean"),
              filt_rot_err_deg_mean=("filt_rot_err_deg", "mean"), raw_rot_err_deg_mean=("raw_rot_err_deg", "mean"),
              sigma_pos_m_mean=("sigma_pos_m", "mean")).reset_index()
    t["range_band"] = t["range_band"].astype(str)
    return t


def _landing_timelines(report: Report, frames: pd.DataFrame) -> None:
    """Filtered and raw position error of every landing against time to touchdown, one figure."""
    f = frames[frames["condition"].str.startswith("6.1:")]
    if f.empty:
        return
    with style.figure(1, 2, size=(10.0, 3.6)) as (fig, axes):
        for k, (cond, g) in enumerate(f.groupby("condition")):
            g = g.sort_values("t_s")
            to_go = g["t_s"].max() - g["t_s"]
            axes[0, 0].semilogy(to_go, 100 * g["filt_pos_err_m"], color=style.colour(k % 8), label=cond)
            axes[0, 1].semilogy(to_go, 100 * g["raw_pos_err_m"], ".", ms=3, color=style.colour(k % 8))
        for ax, title in ((axes[0, 0], "filtered (UKF)"), (axes[0, 1], "raw (camera, largest tag)")):
            ax.axhline(100 * THESIS_LANDING_BOUND_M, color="#D55E00", ls="--", lw=1)
            ax.invert_xaxis()
            ax.set_xlabel("time to touchdown (s)")
            ax.set_title(title, fontsize=10)
        axes[0, 0].set_ylabel("position error (cm)")
        style.legend_below(axes[0, 0], ncol=4)
        report.figure("landing_error_vs_time_to_touchdown", fig,
                      f"Position error of every Table 6.1 landing against time to touchdown, filtered (left) and "
                      f"raw (right, frames with a pose only), with the thesis's 23 cm bound (section 7.1, dashed); "
                      f"n = {len(f)} frames.")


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
    land = landing_table(folder, frames, summary)
    if not land.empty:
        report.section("Table 6.1 landings", WHY_LANDING_DIFFERENT)
        report.table("landings", land,
                     "One row per tau-guided landing of a Table 6.1 condition (landing_table's docstring says "
                     "each column), beside the thesis's landings made of those tried; means with 95 % "
                     f"block-bootstrap intervals. Measured on {basis}.")
        report.table("landing_error_by_range", landing_error_by_range(frames),
                     f"Mean filtered and raw error along each descent by camera-to-array range band. Measured on {basis}.")
        _landing_timelines(report, frames)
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

