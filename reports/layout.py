"""Layout selection: which marker layout covers the user's range envelope within the budget.

Candidates are the (layout, detector configuration) pairs in the bench data. A candidate
*qualifies* when every range bin of the envelope that the data holds has recall at or above
``min_recall`` and its median emulated A33 frame rate is at or above ``budget_hz``.
Qualifying candidates rank by their 95th-percentile position error inside the envelope
(lower first), then false detections per million quads, then frame rate; the others follow,
ranked by how many envelope bins they cover, then the same keys.

The pick is compared with the runner-up (the next layout) on the figure that ranks them: the
envelope recall when only the pick qualifies on recall, the frame rate when only it meets the
budget, the 95th-percentile position error when both qualify. It is *decided* when the two
95 % intervals do not overlap and every envelope bin holds at least 10 frames; otherwise the
answer says "not decided" and how many frames would decide it (``reports.verdict``).
Layouts are compared on the same frames (the bench renders frame i of every layout under the
same conditions) at the printed size each layout's array spec gives.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from deckmark import stats

from . import measure, style, verdict
from .common import detector_settings, fill_meta, frame_rate_basis, plain_text, provenance
from .html import Report
from .load import BenchData
from .sheet import add_sheet

# the ranking's columns on the page (the CSV holds every one): label names the layout and, where
# a layout ran several configurations, the settings that differ
RANKING_SHOWN = ["rank", "label", "family", "qualifies", "budget_state", "envelope_recall", "envelope_recall_lo",
                 "envelope_recall_hi", "envelope_fewest_frames", "envelope_worst_recall", "envelope_worst_recall_lo",
                 "envelope_worst_recall_hi", "max_reliable_range_m", "max_reliable_range_m_lo",
                 "max_reliable_range_m_hi", "poses", "trans_err_p95_m", "trans_err_p95_m_lo", "trans_err_p95_m_hi",
                 "rot_err_p95_deg", "rot_err_p95_deg_lo", "rot_err_p95_deg_hi", "fp_per_mquad", "fp_per_mquad_lo",
                 "fp_per_mquad_hi", "emulated_fps_median", "emulated_fps_median_lo", "emulated_fps_median_hi"]
SHEET_PER_BIN = 1   # one worst frame per range bin and layout: a sheet per layout stays one screen


def layout_table(data: BenchData, *, range_min_m: float, range_max_m: float, budget_hz: float,
                 min_recall: float = 0.95) -> tuple[pd.DataFrame, dict]:
    """The ranked comparison table (one row per candidate) and facts about the data."""
    frames = data.frames
    cand = measure.candidates(frames)
    extent = measure.range_extent(frames, min_recall, envelope=(range_min_m, range_max_m))
    table = cand.merge(extent, on=measure.CANDIDATE, how="left")
    pos = data.positives
    inside = pos[measure.in_span(pos["range_m"], range_min_m, range_max_m)]
    env_recall = inside.groupby(measure.CANDIDATE)["array_detected"].agg(envelope_frames="size",
                                                                         envelope_detected="sum").reset_index()
    env_recall = stats.with_rate_interval(env_recall, "envelope_detected", "envelope_frames", "envelope_recall")
    table = table.merge(env_recall, on=measure.CANDIDATE, how="left")
    method = measure.pick_pose_method(data.poses)
    facts = {"pose_method": method}
    if method is not None:
        joined = measure.poses_with_conditions(data.poses, frames, method)
        joined = joined[measure.in_span(joined["range_m"], range_min_m, range_max_m)]
        pose_stats = measure.pose_error_stats(joined, measure.CANDIDATE)
        table = table.merge(pose_stats, on=measure.CANDIDATE, how="left")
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
    table["budget_state"] = [
        "not costed" if not (n > 0) else measure.bin_state(lo, hi, budget_hz)
        for n, lo, hi in zip(table["emulated_frames"].fillna(0), table["emulated_fps_median_lo"],
                             table["emulated_fps_median_hi"])]
    ignore_budget = not facts["emulated"]
    # a layout the ARM model cannot cost is "not costed", never "does not fit": its verdict is open
    table["qualifies"] = table["covers_envelope"] & (table["within_budget"] | ignore_budget
                                                     | (table["budget_state"] == "not costed"))
    order = table.assign(
        _q=~table["qualifies"], _cov=-table["envelope_bins_reliable"].fillna(0), _b=~table["within_budget"],
        _e=table["trans_err_p95_m"].fillna(np.inf), _fp=table["fp_per_mquad"].fillna(np.inf),
        _f=-table["emulated_fps_median"].fillna(-np.inf))
    order = order.sort_values(["_q", "_cov", "_b", "_e", "_fp", "_f", "label"], kind="mergesort")
    table = table.loc[order.index].reset_index(drop=True)
    table.insert(0, "rank", np.arange(1, len(table) + 1))
    return table, facts


ENVELOPE_RECALL = verdict.Figure("envelope recall", "envelope_recall", "envelope_frames", True, 100.0, " %", rate=True)
POSITION_ERROR = verdict.Figure("95th-percentile position error", "trans_err_p95_m", "poses", False, 100.0, " cm")
FRAME_RATE = verdict.Figure("median emulated A33 rate", "emulated_fps_median", "emulated_frames", True, 1.0, " Hz")


def _reason(row: pd.Series, lo: float, hi: float, budget_hz: float, min_recall: float, facts: dict) -> str:
    err = row["trans_err_p95_m"]
    err_text = (f"a 95th-percentile position error of {100 * err:.1f} cm there "
                f"[{100 * row['trans_err_p95_m_lo']:.1f}, {100 * row['trans_err_p95_m_hi']:.1f}] "
                f"({facts['pose_method']} pose, n = {int(row['poses'])})" if pd.notna(err) else "no pose error measured")
    fps = row["emulated_fps_median"]
    fps_text = (f"a median emulated A33 rate of {fps:.0f} Hz [{row['emulated_fps_median_lo']:.0f}, "
                f"{row['emulated_fps_median_hi']:.0f}] (n = {int(row['emulated_frames'])}; budget {budget_hz:g} Hz)"
                if pd.notna(fps) else "not costed on the emulated A33")
    n = int(row["envelope_bins"])
    bins = "the one range bin" if n == 1 else f"all {n} range bins"
    worst = (f"; its weakest bin: {stats.interval_text(row['envelope_worst_recall'], row['envelope_worst_recall_lo'], row['envelope_worst_recall_hi'], scale=100, unit=' %')}"
             if pd.notna(row.get("envelope_worst_recall")) else "")
    return (f"it detects the array in at least {100 * min_recall:.0f} % of frames in {bins} the data holds "
            f"from {lo:g} to {hi:g} m{worst}, with {err_text} and {fps_text}.")


def pick_decision(best: pd.Series, runner_up: pd.Series | None, facts: dict) -> verdict.Decision | None:
    """The pick against the runner-up, on the figure that ranks them (see the module's text)."""
    if runner_up is None:
        return None
    if best["qualifies"] and runner_up["qualifies"]:
        figure = POSITION_ERROR
    elif best["covers_envelope"] and not runner_up["covers_envelope"]:
        figure = ENVELOPE_RECALL
    elif facts["emulated"] and best["within_budget"] and not runner_up["within_budget"] \
            and runner_up["budget_state"] != "not costed":
        figure = FRAME_RATE
    else:
        figure = ENVELOPE_RECALL
    fewest = (int(best.get("envelope_fewest_frames", 0) or 0), int(runner_up.get("envelope_fewest_frames", 0) or 0))
    decision = verdict.decide(best, runner_up, figure, best_name=best["label"], runner_name=runner_up["label"],
                              fewest_frames=fewest)
    if decision.decided and facts["emulated"] and best["budget_state"] == "not costed":
        return verdict.Decision(False, f"not decided: {best['label']} is not costed on the emulated A33, so whether "
                                       f"it meets the budget is not known ({decision.sentence})", decision.margin)
    return decision


def _span(bins: pd.Series) -> float:
    """The span of the range bins (m), 1 m for one bin: the unit of the series' side-by-side shift."""
    b = pd.to_numeric(bins, errors="coerce").dropna()
    return float(b.max() - b.min()) if b.nunique() > 1 else 1.0


def build_layout_report(data: BenchData, *, range_min_m: float = 1.0, range_max_m: float = 5.0,
                        budget_hz: float = 48.0, min_recall: float = 0.95, pose_axis: str = "clip") -> Report:
    """The layout-selection report for a range envelope (m) and a frame-rate budget (Hz).

    ``pose_axis``: how the pose-error axes are scaled, one of ``style.POSE_AXES`` (``clip``:
    outliers drawn as marked points at the top edge; ``log``; ``linear``).
    """
    style.check_pose_axis(pose_axis)
    lo, hi = range_min_m, range_max_m
    report = Report("layout", "Layout selection")
    fill_meta(report, data)
    report.footer = f"{plain_text(__doc__.strip())}\n\n{report.footer}"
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
    runner_up = table.iloc[1] if len(table) > 1 else None
    decision = pick_decision(best, runner_up, facts)
    thin = table[table["envelope_fewest_frames"].fillna(0) < stats.MIN_FRAMES]
    if len(thin):
        report.note_missing(f"at least {stats.MIN_FRAMES} frames in every envelope range bin: "
                            + ", ".join(f"{r['label']} has {int(r['envelope_fewest_frames'])}" for _, r in thin.iterrows())
                            + " in its thinnest bin, so no verdict rests on those bins (deckmark bench --plan sizes a run)")
    if best["qualifies"]:
        fewest = int(best.get("envelope_fewest_frames", 0) or 0)
        if decision is None and fewest < stats.MIN_FRAMES:
            head, tail, ok = "Not decided", (f" Not decided: an envelope range bin holds only {fewest} frames "
                                             f"(fewer than {stats.MIN_FRAMES}), too few to say it meets "
                                             f"{100 * min_recall:g} % there."), False
        elif decision is None:
            head, tail, ok = "Recommended", "", True
        elif decision.decided:
            head, tail, ok = "Recommended", f" Over the runner-up, {decision.sentence}.", True
        else:
            head, tail, ok = "Not decided", f" Over the runner-up, {decision.sentence}.", False
        lead = f"{best['label']} leads" if not ok else best["label"]
        report.answer(f"{head} for {lo:g}–{hi:g} m at {budget_words}: {lead} — "
                      f"{_reason(best, lo, hi, budget_hz, min_recall, facts)}{tail}", ok=ok)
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
    report.paragraph(detector_settings(data.frames))
    if facts["emulated"]:
        report.paragraph(frame_rate_basis(data.frames))
    columns = ["rank", "label", "layout", "array_name", "detector", "family", "qualifies", "budget_state",
               "envelope_frames", "envelope_recall", "envelope_recall_lo", "envelope_recall_hi",
               "envelope_fewest_frames", "envelope_worst_recall", "envelope_worst_recall_lo", "envelope_worst_recall_hi",
               "max_reliable_range_m", "max_reliable_range_m_lo", "max_reliable_range_m_hi",
               "min_reliable_range_m", "max_detected_range_m", "min_detected_range_m",
               "poses", "trans_err_median_m", "trans_err_median_m_lo", "trans_err_median_m_hi",
               "trans_err_p95_m", "trans_err_p95_m_lo", "trans_err_p95_m_hi",
               "rot_err_median_deg", "rot_err_p95_deg", "rot_err_p95_deg_lo", "rot_err_p95_deg_hi",
               "negative_frames", "fp_per_frame", "quads", "fp_per_mquad", "fp_per_mquad_lo", "fp_per_mquad_hi",
               "emulated_frames", "emulated_fps_median", "emulated_fps_median_lo", "emulated_fps_median_hi",
               "emulated_fps_p05", "emulated_fps_worst", "config_id"]
    columns = [c for c in columns if c in table.columns]
    # one rank on the page: among layouts here, among configurations in all_configurations
    show = table[["layout_rank", *[c for c in columns if c != "rank"]]].rename(columns={"layout_rank": "rank"})
    page_columns = [c for c in RANKING_SHOWN if c in show.columns]
    report.section("Ranking", "Candidates that qualify (recall in every envelope range bin and within the budget) "
                   "come first, by 95th-percentile position error in the envelope. One row per layout: its "
                   "best-ranked detector configuration (its rank among all configurations: the table "
                   "all_configurations).")
    report.table("ranking", show,
                 f"One row per layout and detector configuration. Recall: fraction of frames with the marker in "
                 f"which at least one tag of the array was detected with the right id. Reliable range: range bins "
                 f"with recall ≥ {100 * min_recall:g} %; detected range: any detection. Pose errors "
                 f"({facts['pose_method']} method) over frames from {lo:g} to {hi:g} m. False positives: "
                 f"detections on frames rendered without the marker. Frame rate: median emulated JeVois A33 rate; "
                 f"budget_state: meets / fails when its whole interval is above / below {budget_hz:g} Hz, open "
                 f"otherwise, not costed when the ARM model cannot cost the detector. *_lo, *_hi: 95 % intervals "
                 f"(rates: Clopper-Pearson; ranges, errors and frame rates: bootstrap over frames, "
                 f"{stats.N_RESAMPLES} resamples); n: envelope_frames, poses, negative_frames / quads, emulated_frames. "
                 f"Measured on {prov}.", digits={"emulated_fps_median": 3}, shown=page_columns)
    if len(full) > len(table):
        report.table("all_configurations", full[columns], "Every layout and detector configuration, ranked by the "
                     "same rule (the plots show each layout's first).", collapsed=True,
                     shown=[c for c in ("rank", *RANKING_SHOWN[1:]) if c in full.columns])

    curve = measure.recall_by_range(data.frames)
    curve = curve.merge(table[["config_id", "label"]], on=measure.CANDIDATE)
    report.section("Recall against range")
    span = _span(curve["range_bin_m"])
    with style.figure(size=(7.6, 4.2)) as (fig, ax):
        ax = ax[0, 0]
        ax.axvspan(lo, hi, color="#0072B2", alpha=0.07, label="range envelope")
        ax.axhline(min_recall, color="grey", ls="--", lw=1, label=f"{100 * min_recall:g} % recall")
        n = len(table)
        for i, label in enumerate(table["label"]):
            c = curve[curve["label"] == label].sort_values("range_bin_m")
            # layouts with equal recall would hide one another: each its marker, shifted a little
            x = style.dodge(c["range_bin_m"], i, n, span=span)
            ax.errorbar(x, c["recall"], yerr=[c["recall"] - c["recall_lo"], c["recall_hi"] - c["recall"]],
                        marker=style.marker(i), mfc="white", mew=1.4, capsize=2, elinewidth=0.8,
                        color=style.colour(i), label=label)
        n_per_bin = curve.groupby("range_bin_m")["frames"].min()
        last = -np.inf
        for r, n_bin in n_per_bin.items():
            if r - last >= 0.06 * span:  # a label per bin where they do not print over one another
                ax.annotate(f"n={n_bin}", (r, -0.02), fontsize=6, ha="center", va="bottom", color="grey")
                last = r
        ax.set_xlabel("range, camera to array centre (m)")
        ax.set_ylabel("recall (fraction of frames)")
        ax.set_ylim(-0.03, 1.03)
        style.legend_below(ax, ncol=2, fontsize=7)
        report.figure("recall_vs_range", fig,
                      f"Array recall per range bin for each layout (its best-ranked configuration): frames in which at least one tag was detected "
                      f"with the right id, over frames with the marker in that bin; bars: 95 % Clopper-Pearson "
                      f"intervals; n: the fewest frames of a layout in the bin. Layouts are drawn side by side, "
                      f"shifted by {100 * style.DODGE_FRACTION:g} % of the range axis each, so equal values stay "
                      f"visible; the table below has the true ranges. Measured on {prov}.")
    report.table("recall_vs_range", curve[["label", "range_bin_m", "frames", "detected", "recall", "recall_lo",
                                           "recall_hi", "few_frames", "config_id"]],
                 f"The points of the plot above; few_frames: fewer than {stats.MIN_FRAMES} frames in the bin.",
                 collapsed=True)

    report.section("Pose error against range")
    if facts["pose_method"] is None:
        report.paragraph("No pose rows in the data.")
    else:
        joined = measure.poses_with_conditions(data.poses, data.frames, facts["pose_method"])
        joined["range_bin_m"] = measure.range_bins(joined["range_m"])
        pose_stats = measure.pose_error_stats(joined, [*measure.CANDIDATE, "range_bin_m"])
        pose_stats = pose_stats.merge(table[["config_id", "label"]], on=measure.CANDIDATE)
        span = _span(pose_stats["range_bin_m"])
        with style.figure(1, 2, size=(11.0, 4.4)) as (fig, axes):
            n = len(table)
            panels = ((axes[0, 0], "trans_err", "_m", 100.0, "cm"), (axes[0, 1], "rot_err", "_deg", 1.0, "°"))
            drawn = {col: [] for _, col, *_ in panels}  # (x, y, colour) of every point, for the outliers
            for i, label in enumerate(table["label"]):
                s = pose_stats[pose_stats["label"] == label].sort_values("range_bin_m")
                x = style.dodge(s["range_bin_m"], i, n, span=span)
                for ax, col, unit, scale, _ in panels:
                    median, p95 = scale * s[f"{col}_median{unit}"], scale * s[f"{col}_p95{unit}"]
                    drawn[col] += [(a, b, style.colour(i)) for a, b in [*zip(x, median), *zip(x, p95)]]
                    ax.plot(x, median, marker=style.marker(i), mfc="white", color=style.colour(i),
                            label=f"{label} median")
                    ax.errorbar(x, p95, yerr=[(p95 - scale * s[f"{col}_p95{unit}_lo"]).clip(lower=0),
                                              (scale * s[f"{col}_p95{unit}_hi"] - p95).clip(lower=0)],
                                ls="--", marker=style.marker(i), color=style.colour(i), capsize=2,
                                label=f"{label} 95th pct")
            for ax, col, _, _, shown_unit in panels:
                top = style.pose_axis(ax, [y for _, y, _ in drawn[col]], pose_axis)
                style.mark_clipped(ax, drawn[col], top, unit=shown_unit)
            axes[0, 0].set_ylabel("position error (cm)")
            axes[0, 1].set_ylabel("rotation error (degrees)")
            for ax in axes[0]:
                ax.set_xlabel("range (m)")
                ax.axvspan(lo, hi, color="#0072B2", alpha=0.07)
            style.legend_below(axes[0, 0], ncol=2, fontsize=6.5)
            report.figure("pose_error_vs_range", fig,
                          f"Error of the estimated camera-to-array pose ({facts['pose_method']} method) against the "
                          f"rendered ground truth, per range bin: median (solid) and 95th percentile (dashed, with its "
                          f"95 % bootstrap interval) of the frames where a pose was produced; layouts side by side as "
                          f"above. {style.POSE_AXIS_WORDS[pose_axis]} Measured on {prov}.")
        report.table("pose_error_vs_range",
                     pose_stats[["label", "range_bin_m", "poses", "trans_err_median_m", "trans_err_median_m_lo",
                                 "trans_err_median_m_hi", "trans_err_p95_m", "trans_err_p95_m_lo", "trans_err_p95_m_hi",
                                 "rot_err_median_deg", "rot_err_p95_deg", "rot_err_p95_deg_lo", "rot_err_p95_deg_hi",
                                 "flip_fraction", "flip_fraction_lo", "flip_fraction_hi", "config_id"]],
                     "The points of the plot above; flip_fraction: share of poses that are the mirror solution.", collapsed=True)

    report.section("Frame rate and false positives")
    if facts["emulated"]:
        with style.figure(size=(8.4, 1.3 + 0.4 * len(table))) as (fig, ax):
            ax = ax[0, 0]
            y = np.arange(len(table))
            med = table["emulated_fps_median"]
            ax.barh(y, med, color=[style.colour(i) for i in range(len(table))],
                    xerr=[(med - table["emulated_fps_median_lo"]).clip(lower=0).fillna(0),
                          (table["emulated_fps_median_hi"] - med).clip(lower=0).fillna(0)], capsize=3)
            ax.plot(table["emulated_fps_worst"], y, "k|", ms=12, label="worst frame")
            for yi in y[~(table["emulated_frames"].fillna(0) > 0).to_numpy()]:
                ax.annotate("not costed on the A33 model", (0, yi), xytext=(4, 0), textcoords="offset points",
                            va="center", fontsize=8, color="#444")
            ax.axvline(budget_hz, color="#D55E00", ls="--", label=f"budget {budget_hz:g} Hz")
            ax.set_yticks(y, table["label"])
            ax.invert_yaxis()
            ax.set_xlabel("median emulated JeVois A33 frame rate (Hz)")
            style.legend_below(ax, ncol=2)
            report.figure("frame_rate", fig,
                          f"Median over frames of 1 / emulated A33 detection time (emulated_fps) per candidate, "
                          f"with its 95 % bootstrap interval and the worst frame. {frame_rate_basis(data.frames)} "
                          f"Measured on {prov}.")
    else:
        report.paragraph("No emulated A33 cost in the data, so no frame rate is shown.")
    fp_cols = ["label", "negative_frames", "false_positives", "fp_per_frame", "fp_frames", "fp_frame_fraction",
               "fp_frame_fraction_lo", "fp_frame_fraction_hi", "quads", "fp_per_mquad", "fp_per_mquad_lo",
               "fp_per_mquad_hi", "config_id"]
    report.table("false_positives", table[[c for c in fp_cols if c in table.columns]],
                 f"Detections on frames rendered without the marker: per frame, the share of frames with any "
                 f"(fp_frame_fraction) and per million candidate quads that the detector examined, with 95 % "
                 f"Clopper-Pearson intervals (a zero count still has an upper bound: 0 of n quads says under "
                 f"about 3.7 / n). Measured on {prov}.")
    add_sheet(report, data, list(zip(table["label"], table["config_id"])), pose_method=facts["pose_method"],
              per_bin=SHEET_PER_BIN)
    return report
