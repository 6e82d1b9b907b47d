"""Layout selection: which marker layout covers the user's range envelope within the budget.

Candidates are the (layout, detector configuration) pairs in the bench data. A candidate
*qualifies* when every range bin of the envelope that the data holds has recall at or above
``min_recall`` and its median emulated A33 frame rate is at or above ``budget_hz``.
Qualifying candidates rank by their 95th-percentile position error inside the envelope
(lower first), then false detections per million quads, then frame rate; the others follow,
ranked by how many envelope bins they cover, then the same keys.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from . import measure, style
from .common import fill_meta, provenance
from .html import Report
from .load import BenchData


def layout_table(data: BenchData, *, range_min_m: float, range_max_m: float, budget_hz: float,
                 min_recall: float = 0.95) -> tuple[pd.DataFrame, dict]:
    """The ranked comparison table (one row per candidate) and facts about the data."""
    frames = data.frames
    cand = measure.candidates(frames)
    extent = measure.range_extent(frames, min_recall, envelope=(range_min_m, range_max_m))
    table = cand.merge(extent, on=measure.CANDIDATE, how="left")
    pos = data.positives
    inside = pos[measure.in_span(pos["range_m"], range_min_m, range_max_m)]
    env_recall = inside.groupby(measure.CANDIDATE)["array_detected"].agg(envelope_frames="size", envelope_recall="mean")
    table = table.merge(env_recall.reset_index(), on=measure.CANDIDATE, how="left")
    method = measure.pick_pose_method(data.poses)
    facts = {"pose_method": method}
    if method is not None:
        joined = measure.poses_with_conditions(data.poses, frames, method)
        joined = joined[measure.in_span(joined["range_m"], range_min_m, range_max_m)]
        stats = measure.pose_error_stats(joined, measure.CANDIDATE)
        table = table.merge(stats, on=measure.CANDIDATE, how="left")
    else:
        for c in ("poses", "trans_err_median_m", "trans_err_p95_m", "rot_err_median_deg", "rot_err_p95_deg"):
            table[c] = np.nan
    fp = measure.false_positive_rates(frames)
    table = table.merge(fp, on=measure.CANDIDATE, how="left")
    rates = measure.frame_rates(frames)
    table = table.merge(rates, on=measure.CANDIDATE, how="left")
    facts["emulated"] = bool(table["emulated_frames"].fillna(0).gt(0).any())
    facts["negatives"] = bool(len(data.negatives))
    table["covers_envelope"] = (table["envelope_bins"].fillna(0) > 0) & (
        table["envelope_bins_reliable"] == table["envelope_bins"])
    table["within_budget"] = table["emulated_fps_median"] >= budget_hz
    ignore_budget = not facts["emulated"]
    table["qualifies"] = table["covers_envelope"] & (table["within_budget"] | ignore_budget)
    order = table.assign(
        _q=~table["qualifies"], _cov=-table["envelope_bins_reliable"].fillna(0), _b=~table["within_budget"],
        _e=table["trans_err_p95_m"].fillna(np.inf), _fp=table["fp_per_mquad"].fillna(np.inf),
        _f=-table["emulated_fps_median"].fillna(-np.inf))
    order = order.sort_values(["_q", "_cov", "_b", "_e", "_fp", "_f", "label"], kind="mergesort")
    table = table.loc[order.index].reset_index(drop=True)
    table.insert(0, "rank", np.arange(1, len(table) + 1))
    return table, facts


def _reason(row: pd.Series, lo: float, hi: float, budget_hz: float, min_recall: float, facts: dict) -> str:
    err = row["trans_err_p95_m"]
    err_text = (f"a 95th-percentile position error of {100 * err:.1f} cm there ({facts['pose_method']} pose)"
                if pd.notna(err) else "no pose error measured")
    fps = row["emulated_fps_median"]
    fps_text = (f"a median emulated A33 rate of {fps:.0f} Hz (budget {budget_hz:g} Hz)" if pd.notna(fps)
                else "no emulated frame rate in the data")
    n = int(row["envelope_bins"])
    bins = "the one range bin" if n == 1 else f"all {n} range bins"
    return (f"it detects the array in at least {100 * min_recall:.0f} % of frames in {bins} the data holds "
            f"from {lo:g} to {hi:g} m, with {err_text} and {fps_text}.")


def build_layout_report(data: BenchData, *, range_min_m: float = 1.0, range_max_m: float = 5.0,
                        budget_hz: float = 48.0, min_recall: float = 0.95) -> Report:
    """The layout-selection report for a range envelope (m) and a frame-rate budget (Hz)."""
    lo, hi = range_min_m, range_max_m
    report = Report("layout", "Layout selection")
    fill_meta(report, data)
    report.footer = f"{__doc__.strip()}\n\n{report.footer}"
    report.meta("range envelope", f"{lo:g} – {hi:g} m")
    report.meta("frame-rate budget", f"{budget_hz:g} Hz (emulated JeVois A33)")
    report.meta("reliable recall", f"{100 * min_recall:g} %")
    if data.positives.empty:
        report.answer("No recommendation: the data holds no frames with the marker.", ok=False)
        report.note_missing("frames with the marker (is_negative false) — recall, range and pose cannot be measured")
        return report
    table, facts = layout_table(data, range_min_m=lo, range_max_m=hi, budget_hz=budget_hz, min_recall=min_recall)
    n_layouts = table["layout"].nunique()
    if n_layouts < 2:
        report.note_missing(f"only one layout ({table['layout'].iloc[0]}) is in the data; "
                            "the report describes it but there is nothing to compare it with")
    if not facts["emulated"]:
        report.note_missing("emulated A33 cost (emulated_fps is NaN everywhere): the budget was not applied")
    else:
        unknown = sorted(set(table.loc[table["emulated_frames"].fillna(0) == 0, "layout"]))
        if unknown:
            report.note_missing(f"emulated A33 cost for {', '.join(unknown)}: with no frame rate they cannot "
                                f"qualify against the {budget_hz:g} Hz budget")
    if not facts["negatives"]:
        report.note_missing("frames without the marker: false-positive rates were not measured")
    if facts["pose_method"] is None:
        report.note_missing("poses.parquet rows: pose error was not measured")
    if table["envelope_bins"].fillna(0).max() == 0:
        report.note_missing(f"frames between {lo:g} and {hi:g} m: the envelope is outside the data")

    full = table
    # one line per layout in the plots and the ranking: its best-ranked configuration (the
    # ranking is already ordered); every configuration stays in the table 'all_configurations'
    table = full.drop_duplicates("layout").reset_index(drop=True)
    table["layout_rank"] = np.arange(1, len(table) + 1)
    best = table.iloc[0]
    budget_words = f"≥ {budget_hz:g} Hz" if facts["emulated"] else "any budget (no emulated cost)"
    if best["qualifies"]:
        second = table.iloc[1]["label"] if len(table) > 1 else None
        tail = f" Next: {second}." if second is not None else ""
        report.answer(f"Recommended for {lo:g}–{hi:g} m at {budget_words}: {best['label']} — "
                      f"{_reason(best, lo, hi, budget_hz, min_recall, facts)}{tail}")
    else:
        why = []
        if not best["covers_envelope"]:
            why.append(f"reaches {100 * min_recall:.0f} % recall in only {int(best['envelope_bins_reliable'] or 0)} "
                       f"of {int(best['envelope_bins'] or 0)} range bins")
        if facts["emulated"] and not best["within_budget"]:
            why.append(f"runs at {best['emulated_fps_median']:.0f} Hz emulated")
        report.answer(f"No layout meets {lo:g}–{hi:g} m at {budget_words}; the closest is {best['label']}, which "
                      + " and ".join(why) + ".", ok=False)

    prov = provenance(data)
    columns = ["rank", "label", "layout", "array_name", "detector", "family", "qualifies", "envelope_frames", "envelope_recall",
                  "max_reliable_range_m", "min_reliable_range_m", "max_detected_range_m", "min_detected_range_m",
                  "trans_err_median_m", "trans_err_p95_m", "rot_err_median_deg", "rot_err_p95_deg",
                  "negative_frames", "fp_per_frame", "fp_per_mquad", "emulated_fps_median", "config_id"]
    show = table[["layout_rank", *columns]]
    report.section("Ranking", "Candidates that qualify (recall in every envelope range bin and within the budget) "
                   "come first, by 95th-percentile position error in the envelope. One row per layout: its "
                   "best-ranked detector configuration (rank: among all configurations).")
    report.table("ranking", show,
                 f"One row per layout and detector configuration. Recall: fraction of frames with the marker in "
                 f"which at least one tag of the array was detected with the right id. Reliable range: range bins "
                 f"with recall ≥ {100 * min_recall:g} %; detected range: any detection. Pose errors "
                 f"({facts['pose_method']} method) over frames from {lo:g} to {hi:g} m. False positives: "
                 f"detections on frames rendered without the marker. Frame rate: median emulated JeVois A33 rate. "
                 f"Measured on {prov}.", digits={"emulated_fps_median": 3})
    if len(full) > len(table):
        report.table("all_configurations", full[columns], "Every layout and detector configuration, ranked by the "
                     "same rule (the plots show each layout's first).", collapsed=True)

    curve = measure.recall_by_range(data.frames)
    curve = curve.merge(table[["config_id", "label"]], on=measure.CANDIDATE)
    report.section("Recall against range")
    with style.figure() as (fig, ax):
        ax = ax[0, 0]
        ax.axvspan(lo, hi, color="#0072B2", alpha=0.07, label="range envelope")
        ax.axhline(min_recall, color="grey", ls="--", lw=1, label=f"{100 * min_recall:g} % recall")
        for i, label in enumerate(table["label"]):
            c = curve[curve["label"] == label].sort_values("range_bin_m")
            ax.plot(c["range_bin_m"], c["recall"], marker="o", color=style.colour(i), label=label)
        ax.set_xlabel("range, camera to array centre (m)")
        ax.set_ylabel("recall (fraction of frames)")
        ax.set_ylim(-0.03, 1.03)
        ax.legend(loc="lower left", fontsize=7)
        report.figure("recall_vs_range", fig,
                      f"Array recall per range bin for each layout (its best-ranked configuration): frames in which at least one tag was detected "
                      f"with the right id, over frames with the marker in that bin. Measured on {prov}.")
    report.table("recall_vs_range", curve[["label", "range_bin_m", "frames", "detected", "recall", "config_id"]],
                 "The points of the plot above.", collapsed=True)

    report.section("Pose error against range")
    if facts["pose_method"] is None:
        report.paragraph("No pose rows in the data.")
    else:
        joined = measure.poses_with_conditions(data.poses, data.frames, facts["pose_method"])
        joined["range_bin_m"] = measure.range_bins(joined["range_m"])
        stats = measure.pose_error_stats(joined, [*measure.CANDIDATE, "range_bin_m"])
        stats = stats.merge(table[["config_id", "label"]], on=measure.CANDIDATE)
        with style.figure(1, 2, size=(9.6, 3.6)) as (fig, axes):
            for i, label in enumerate(table["label"]):
                s = stats[stats["label"] == label].sort_values("range_bin_m")
                for ax, col, scale in ((axes[0, 0], "trans_err", 100.0), (axes[0, 1], "rot_err", 1.0)):
                    unit = "_m" if col == "trans_err" else "_deg"
                    ax.plot(s["range_bin_m"], scale * s[f"{col}_median{unit}"], marker="o", color=style.colour(i),
                            label=f"{label} median")
                    ax.plot(s["range_bin_m"], scale * s[f"{col}_p95{unit}"], ls="--", color=style.colour(i),
                            label=f"{label} 95th pct")
            axes[0, 0].set_ylabel("position error (cm)")
            axes[0, 1].set_ylabel("rotation error (degrees)")
            for ax in axes[0]:
                ax.set_xlabel("range (m)")
                ax.axvspan(lo, hi, color="#0072B2", alpha=0.07)
            axes[0, 1].legend(fontsize=6.5, ncol=1)
            report.figure("pose_error_vs_range", fig,
                          f"Error of the estimated camera-to-array pose ({facts['pose_method']} method) against the "
                          f"rendered ground truth, per range bin: median (solid) and 95th percentile (dashed) of the "
                          f"frames where a pose was produced. Measured on {prov}.")
        report.table("pose_error_vs_range",
                     stats[["label", "range_bin_m", "poses", "trans_err_median_m", "trans_err_p95_m",
                            "rot_err_median_deg", "rot_err_p95_deg", "flip_fraction", "config_id"]],
                     "The points of the plot above; flip_fraction: share of poses that are the mirror solution.", collapsed=True)

    report.section("Frame rate and false positives")
    if facts["emulated"]:
        with style.figure(size=(6.4, 0.5 + 0.4 * len(table))) as (fig, ax):
            ax = ax[0, 0]
            y = np.arange(len(table))
            ax.barh(y, table["emulated_fps_median"], color=[style.colour(i) for i in range(len(table))])
            ax.axvline(budget_hz, color="#D55E00", ls="--", label=f"budget {budget_hz:g} Hz")
            ax.set_yticks(y, table["label"])
            ax.invert_yaxis()
            ax.set_xlabel("median emulated JeVois A33 frame rate (Hz)")
            ax.legend(loc="lower right")
            report.figure("frame_rate", fig,
                          f"Median over frames of 1 / emulated A33 detection time (emulated_fps) per candidate. "
                          f"Measured on {prov}.")
    else:
        report.paragraph("No emulated A33 cost in the data, so no frame rate is shown.")
    report.table("false_positives", table[["label", "negative_frames", "false_positives", "quads", "fp_per_frame",
                                           "fp_per_mquad", "config_id"]],
                 f"Detections on frames rendered without the marker, per frame and per million candidate quads "
                 f"that the detector examined. Measured on {prov}.")
    return report
