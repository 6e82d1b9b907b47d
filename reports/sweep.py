"""Detector parameter sweep: recall and pose error against emulated A33 frame rate.

Each (layout, detector configuration) of the data is one point. The recommended
configuration is, among those whose median emulated frame rate meets the budget, the one
with the highest recall; ties go to the lower 95th-percentile position error, then the
fewer false detections per million quads, then the higher frame rate. The effect of each parameter alone is read from configurations that
differ from the recommended one in that parameter only; where the sweep holds none, from
the mean over all configurations at each value of the parameter (the caption says which).

The pick is compared with the runner-up on recall (Clopper-Pearson intervals) or, when their
recalls are equal, on the 95th-percentile position error (bootstrap intervals); it is
"not decided" while those intervals overlap (``reports.verdict``). A configuration the ARM
model cannot cost is "not costed", never outside the budget.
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


def sweep_table(data: BenchData, *, budget_hz: float, range_min_m: float | None = None,
                range_max_m: float | None = None) -> tuple[pd.DataFrame, dict]:
    """One row per configuration with recall, pose error, frame rate, Pareto flags and rank."""
    frames = frames_used(data, range_min_m, range_max_m)
    table = measure.candidates(frames)
    pos = frames[~frames["is_negative"]]
    rec = pos.groupby(measure.CANDIDATE)["array_detected"].agg(frames_with_marker="size", detected="sum").reset_index()
    rec = stats.with_rate_interval(rec, "detected", "frames_with_marker", "recall")
    table = table.merge(rec, on=measure.CANDIDATE, how="left")
    method = measure.pick_pose_method(data.poses)
    if method is not None:
        joined = measure.poses_with_conditions(data.poses, frames, method)
        table = table.merge(measure.pose_error_stats(joined, measure.CANDIDATE), on=measure.CANDIDATE, how="left")
    else:
        for c in ("poses", "trans_err_median_m", "trans_err_p95_m", "rot_err_median_deg", "rot_err_p95_deg"):
            table[c] = np.nan
    table = table.merge(measure.frame_rates(frames), on=measure.CANDIDATE, how="left")
    table = table.merge(measure.false_positive_rates(frames), on=measure.CANDIDATE, how="left")
    emulated = bool(table["emulated_frames"].fillna(0).gt(0).any())
    costed = table["emulated_frames"].fillna(0) > 0
    table["budget_state"] = [("not costed" if not c else measure.bin_state(lo, hi, budget_hz)) for c, lo, hi in
                             zip(costed, table["emulated_fps_median_lo"], table["emulated_fps_median_hi"])]
    # not costed is not "outside the budget": such a configuration stays in the running, flagged
    table["within_budget"] = ((table["emulated_fps_median"] >= budget_hz) | ~costed) if emulated else True
    table["pareto_recall"] = measure.pareto_front(table, ["recall", "emulated_fps_median"])
    table["pareto_pose"] = measure.pareto_front(table, ["emulated_fps_median"], ["trans_err_p95_m"])
    order = table.assign(_b=~table["within_budget"], _r=-table["recall"].fillna(-1),
                         _e=table["trans_err_p95_m"].fillna(np.inf), _fp=table["fp_per_mquad"].fillna(np.inf),
                         _f=-table["emulated_fps_median"].fillna(-np.inf))
    table = table.loc[order.sort_values(["_b", "_r", "_e", "_fp", "_f", "label"], kind="mergesort").index]
    table = table.reset_index(drop=True)
    table.insert(0, "rank", np.arange(1, len(table) + 1))
    return table, {"pose_method": method, "emulated": emulated}


# columns the configurations table keeps for its CSV only (label repeats layout and settings)
SWEEP_HIDDEN = ("label", "config_id", "host_time_median_s", "emulated_fps_p05", "emulated_fps_worst",
                "trans_err_median_m", "quads")
MIN_FPS_SPAN = 0.2  # of the mean rate: the least span of a frame-rate axis in the effect plots
RECALL = verdict.Figure("recall", "recall", "frames_with_marker", True, 100.0, " %", rate=True)
POSITION_ERROR = verdict.Figure("95th-percentile position error", "trans_err_p95_m", "poses", False, 100.0, " cm")


def frames_used(data: BenchData, range_min_m: float | None, range_max_m: float | None) -> pd.DataFrame:
    """The frames the sweep table is made of: negatives, and positives within the span."""
    frames = data.frames
    if range_min_m is None and range_max_m is None:
        return frames
    return frames[frames["is_negative"] | measure.in_span(frames["range_m"], range_min_m, range_max_m)]


def _varying(table: pd.DataFrame) -> list[str]:
    return [p for p in measure.CONFIG_PARAMS if table[p].astype(str).nunique() > 1]


def parameter_effects(table: pd.DataFrame, baseline: pd.Series) -> dict[str, tuple[str, pd.DataFrame]]:
    """For each varying parameter: ('alone' | 'mean', table of value -> recall, p95 error, fps)."""
    out = {}
    same_layout = table[table["layout"] == baseline["layout"]]
    varying = _varying(same_layout)
    for p in varying:
        others = [q for q in varying if q != p]
        alone = same_layout
        for q in others:
            alone = alone[alone[q].astype(str) == str(baseline[q])]
        if alone[p].astype(str).nunique() >= 2:
            mode, rows = "alone", alone
        else:
            mode, rows = "mean", same_layout
        effect = rows.groupby(p).agg(configurations=("config_id", "size"), frames_with_marker=("frames_with_marker", "sum"),
                                     recall=("recall", "mean"),
                                     trans_err_p95_m=("trans_err_p95_m", "mean"),
                                     emulated_fps_median=("emulated_fps_median", "mean")).reset_index()
        effect.insert(0, "parameter", p)
        effect = effect.rename(columns={p: "value"})
        effect["value"] = effect["value"].astype(str)
        out[p] = (mode, effect)
    return out


def build_sweep_report(data: BenchData, *, budget_hz: float = 48.0, range_min_m: float | None = None,
                       range_max_m: float | None = None, pose_axis: str = "clip") -> Report:
    """The parameter-sweep report against a frame-rate budget (Hz), optionally within a range span (m).

    ``pose_axis``: how the pose-error axis is scaled, one of ``style.POSE_AXES``.
    """
    style.check_pose_axis(pose_axis)
    report = Report("sweep", "Detector parameter sweep")
    fill_meta(report, data)
    report.footer = f"{plain_text(__doc__.strip())}\n\n{report.footer}"
    report.meta("frame-rate budget", f"{budget_hz:g} Hz (emulated JeVois A33)")
    span = "all ranges" if range_min_m is None and range_max_m is None else (
        f"ranges {range_min_m if range_min_m is not None else 0:g} – {range_max_m if range_max_m is not None else np.inf:g} m")
    report.meta("frames used", span)
    if data.positives.empty:
        report.answer("No recommendation: the data holds no frames with the marker.", ok=False)
        report.note_missing("frames with the marker (is_negative false) — recall and pose cannot be measured")
        return report
    table, facts = sweep_table(data, budget_hz=budget_hz, range_min_m=range_min_m, range_max_m=range_max_m)
    if len(table) < 2:
        report.note_missing("only one detector configuration is in the data; there is no sweep to compare")
    if not facts["emulated"]:
        report.note_missing("emulated A33 cost (emulated_fps is NaN everywhere): no budget line, no Pareto front, "
                            "and the recommendation ignores the budget")
    if facts["pose_method"] is None:
        report.note_missing("poses.parquet rows: pose error was not measured")
    prov = provenance(data)
    best = table.iloc[0]
    varying = _varying(table) or measure.CONFIG_PARAMS
    best_text = measure.describe_config(best, varying)
    err = best["trans_err_p95_m"]
    err_text = (f", 95th-percentile position error {stats.interval_text(err, best['trans_err_p95_m_lo'], best['trans_err_p95_m_hi'], int(best['poses']), scale=100, unit=' cm')}"
                if pd.notna(err) else "")
    fps_text = (f" at {stats.interval_text(best['emulated_fps_median'], best['emulated_fps_median_lo'], best['emulated_fps_median_hi'], int(best['emulated_frames']), unit=' Hz')} emulated"
                if pd.notna(best["emulated_fps_median"]) else "")
    runner_up = table.iloc[1] if len(table) > 1 else None
    decision = None
    if runner_up is not None:
        figure = RECALL if best["recall"] != runner_up["recall"] else POSITION_ERROR
        decision = verdict.decide(best, runner_up, figure, best_name=measure.describe_config(best, varying),
                                  runner_name=measure.describe_config(runner_up, varying))
    versus = f" Over the runner-up, {decision.sentence}." if decision is not None else ""
    decided = decision is None or decision.decided
    if bool(best["within_budget"]) and facts["emulated"]:
        costed = "" if best["budget_state"] != "not costed" else " (not costed on the A33: its rate is not known)"
        report.answer(f"{'Recommended' if decided else 'Not decided; leading'} configuration: {best_text} "
                      f"({best['layout']}){costed} — the highest recall ({stats.interval_text(best['recall'], best['recall_lo'], best['recall_hi'], int(best['frames_with_marker']), scale=100, unit=' %')} "
                      f"over {span}{err_text}) of the {int(table['within_budget'].sum())} configurations that meet "
                      f"{budget_hz:g} Hz{fps_text}.{versus}", ok=decided and not costed)
    elif facts["emulated"]:
        fastest = table.loc[table["emulated_fps_median"].idxmax()]
        report.answer(f"No configuration meets {budget_hz:g} Hz; the fastest is "
                      f"{measure.describe_config(fastest, varying)} at {fastest['emulated_fps_median']:.0f} Hz emulated "
                      f"(recall {100 * fastest['recall']:.1f} %); the highest recall is {best_text} "
                      f"({100 * best['recall']:.1f} %{fps_text}).", ok=False)
    else:
        report.answer(f"Highest recall (budget not applied, no emulated cost): {best_text} "
                      f"({best['layout']}), recall {100 * best['recall']:.1f} %{err_text}.{versus}", ok=False)
    report.paragraph(detector_settings(frames_used(data, range_min_m, range_max_m)))
    if facts["emulated"]:
        report.paragraph(frame_rate_basis(data.frames))

    report.section("Recall and pose error against frame rate")
    if facts["emulated"]:
        for name, ycol, ylabel, scale, front in (
                ("recall_vs_fps", "recall", "recall (fraction of frames with the marker)", 1.0, "pareto_recall"),
                ("pose_error_vs_fps", "trans_err_p95_m", "95th-percentile position error (cm)", 100.0, "pareto_pose")):
            with style.figure(size=(7.6, 4.4)) as (fig, ax):
                ax = ax[0, 0]
                for i, (layout, g) in enumerate(table.groupby("layout", sort=False)):
                    # hollow markers, one shape a layout: configurations on the same point stay visible
                    ax.scatter(g["emulated_fps_median"], scale * g[ycol], facecolors="none", edgecolors=style.colour(i),
                               marker=style.marker(i), s=30, linewidths=1.3,
                               label=f"{layout} configuration" if table["layout"].nunique() > 1 else "configuration")
                f = table[table[front]].sort_values("emulated_fps_median")
                ax.plot(f["emulated_fps_median"], scale * f[ycol], color="grey", lw=1, marker="s", ms=8, mfc="none",
                        label="Pareto front")
                ax.axvline(budget_hz, color="#D55E00", ls="--", label=f"budget {budget_hz:g} Hz")
                ax.scatter([best["emulated_fps_median"]], [scale * best[ycol]], marker="*", s=160, color="#D55E00",
                           zorder=5, label="recommended")
                if ycol == "recall":
                    ax.set_ylim(-0.03, 1.03)
                else:
                    top = style.pose_axis(ax, scale * table[ycol], pose_axis)
                    style.mark_clipped(ax, list(zip(table["emulated_fps_median"], scale * table[ycol],
                                                    [style.colour(0)] * len(table))), top, unit="cm")
                ax.set_xlabel("median emulated JeVois A33 frame rate (Hz)")
                ax.set_ylabel(ylabel)
                style.legend_below(ax, ncol=3)
                what = ("recall (array detected, over frames with the marker)" if ycol == "recall" else
                        f"95th-percentile translation error of the {facts['pose_method']} pose")
                axis = "" if ycol == "recall" else f" {style.POSE_AXIS_WORDS[pose_axis]}"
                report.figure(name, fig, f"Each point one configuration (hollow, so that equal ones show through): "
                                         f"{what} against the median over frames of 1 / emulated A33 time. Pareto "
                                         f"front: configurations no other beats in both.{axis} Frames: {span}. "
                                         f"Measured on {prov}.")
    else:
        report.paragraph("Without emulated cost there is no frame-rate axis; the table below ranks by recall.")
    cols = ["rank", "label", "layout", *measure.CONFIG_PARAMS, "frames_with_marker", "recall", "recall_lo", "recall_hi",
            "poses", "trans_err_median_m", "trans_err_p95_m", "trans_err_p95_m_lo", "trans_err_p95_m_hi",
            "rot_err_p95_deg", "rot_err_p95_deg_lo", "rot_err_p95_deg_hi", "emulated_frames", "emulated_fps_median",
            "emulated_fps_median_lo", "emulated_fps_median_hi", "emulated_fps_p05", "emulated_fps_worst",
            "host_time_median_s", "quads", "fp_per_mquad", "fp_per_mquad_lo", "fp_per_mquad_hi", "budget_state",
            "within_budget", "pareto_recall", "pareto_pose", "config_id"]
    # the page: the settings that vary, one rank, the figures with their intervals; the CSV holds all
    varying_cols = _varying(table)
    shared = [p for p in measure.CONFIG_PARAMS if p not in varying_cols and p in table.columns]
    page_cols = [c for c in cols if c in table.columns and c not in (*shared, *SWEEP_HIDDEN)
                 and (c != "layout" or table["layout"].nunique() > 1)]
    report.table("configurations", table[[c for c in cols if c in table.columns]],
                 f"One row per configuration (settings shared by all: {measure.describe_config(best, shared) or 'none'}), "
                 f"ranked: within the budget first, then by recall, then by 95th-percentile "
                 f"position error, then false detections per million quads, then frame rate. *_lo, *_hi: 95 % "
                 f"intervals (rates Clopper-Pearson; errors and frame rates bootstrap over frames, "
                 f"{stats.N_RESAMPLES} resamples); n: frames_with_marker, poses, emulated_frames, quads. "
                 f"Measured on {prov}.", shown=page_cols)

    report.section("Effect of each parameter")
    effects = parameter_effects(table, best)
    if not effects:
        report.paragraph("No parameter varies in this data.")
    rows = []
    for p, (mode, effect) in effects.items():
        rows.append(effect.assign(read_as=mode))
        with style.figure(size=(4.2, 2.6)) as (fig, ax):
            ax = ax[0, 0]
            x = np.arange(len(effect))
            ax.plot(x, effect["recall"], marker="o", color=style.colour(0), label="recall")
            ax.set_xticks(x, effect["value"])
            ax.set_xlabel(p)
            ax.set_ylabel("recall (fraction)", color=style.colour(0))
            ax.set_ylim(-0.03, 1.03)
            if facts["emulated"]:
                ax2 = ax.twinx()
                ax2.plot(x, effect["emulated_fps_median"], marker="s", ls="--", color=style.colour(1), label="frame rate")
                ax2.set_ylabel("emulated A33 rate (Hz)", color=style.colour(1))
                ax2.grid(False)
                # a change of a few mHz is no slope: the axis spans at least MIN_FPS_SPAN of the mean rate
                style.keep_min_span(ax2, effect["emulated_fps_median"],
                                    MIN_FPS_SPAN * float(np.nanmean(effect["emulated_fps_median"]) or 1.0))
            how = ("configurations equal to the recommended one except in this parameter" if mode == "alone" else
                   "mean over all configurations at each value (the sweep has no one-at-a-time variation here)")
            report.figure(f"effect_{p}", fig, f"{p}: recall (solid) and median emulated frame rate (dashed) from {how}; "
                                              f"the rate axis spans at least {100 * MIN_FPS_SPAN:g} % of the mean rate. "
                                              f"Measured on {prov}.")
    if rows:
        report.table("parameter_effects", pd.concat(rows, ignore_index=True),
                     "The points of the parameter plots; read_as: 'alone' (one at a time from the recommended "
                     "configuration) or 'mean' (over all configurations).", collapsed=True)
    add_sheet(report, data, [(f"recommended: {best_text}", best["config_id"])], pose_method=facts["pose_method"])
    return report
