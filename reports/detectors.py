"""Detector comparison: every detector configuration on the same frames, per marker family.

Candidates are the bench's detector configurations (one per layout and configuration),
grouped by the marker family they were scored on (``results.parquet``'s tag family: the
family printed, whatever name the detector gives its dictionary). Within a family group
each candidate's figures are taken over the positive frames every candidate of the group
scored (the bench renders frame i of every layout with the same marker under the same
conditions, so these are identical images); frames without a marker are shared by all.

Per candidate: array recall with its Clopper-Pearson interval, per range bin and per bin of
pixels per cell (tag recall, fully visible tags); the largest reliable range (recall at or
above ``min_recall``) with its bootstrap interval; corner error against the rendered truth
(RMS of the four corners, pixels; median and 95th percentile, bootstrap over detected tags)
over all its detections and over the tags every candidate in the running (below) detected; pose error
of the joint pose; false detections per frame without the marker and per candidate quad where
the detector counts quads; host time per frame (the bench's timing of each detect call on this
machine, in the same run, on the same frames; median with its bootstrap interval); and the
emulated JeVois A33 frame rate where the ARM model can cost the detector (libapriltag only;
every other detector is "not costed", with what costing it would take).

Three verdicts per family group (``reports.verdict``), each the pick against its runner-up, the
best candidate of another detector:

- longest reliable range within the budget: candidates whose costed frame rate fails the
  budget are out; a not-costed pick is named with its budget state "not costed";
- most accurate: lowest 95th-percentile corner error on the tags every candidate in the
  running detected (the same tags, so a detector that finds only the easy ones gains
  nothing), at least ``stats.MIN_FRAMES`` of them;
- fastest: lowest median host time per frame among the candidates in the running.

In the running (``in_running``): a candidate whose recall is not decidedly below the family's
best (its interval reaches the best's lower end); one that finds far fewer tags is neither
the most accurate nor the fastest detector to fly.

A verdict is decided when the two intervals do not overlap and the bins behind them hold at
least ``stats.MIN_FRAMES`` frames; otherwise it says "not decided" and what would decide it.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from deckmark import stats

from . import measure, style, verdict
from .common import fill_meta, frame_rate_basis, plain_text, provenance
from .html import Report
from .load import BenchData

# Geometric bins of pixels per cell (the side of one cell of the tag in the image)
PX_PER_CELL_EDGES = (0.0, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0, 32.0, np.inf)
FULLY_VISIBLE = 0.999

# What each registered detector is run as by default in deckmark (its best practice), the
# pixel offset its wrapper removes to reach deckmark's convention (OpenCV's: pixel (0, 0)'s
# centre at (0, 0)), and whether the emulated A33 can cost it and what costing it would take.
DETECTOR_NOTES = {
    "apriltag": dict(
        best_practice="libapriltag 3.4.5 as the thesis ran it: quad_decimate 2, refine_edges on, "
                      "decode_sharpening 0.25, bits_corrected 2",
        offset="-0.5 px (libapriltag puts pixel centres at +0.5; removed in apriltag_frame.c)",
        arm="costable: libapriltag 3.4.5 cross-built for the Cortex-A7 and counted under QEMU (bench/armcost; "
            "a scenario's armcost.enabled)"),
    "wpilib": dict(
        best_practice="WPILib's AprilTag 3 fork with libapriltag's settings written field by field "
                      "(WPILib's own defaults, 300 cluster pixels and 45 degrees, never apply)",
        offset="-0.5 px (libapriltag's convention)",
        arm="not costed: it is WPILib's copy of the AprilTag 3 C library; cross-building allwpilib's apriltag "
            "sources for armv7 with bench/armcost's toolchain and driving them with its driver would cost it "
            "as libapriltag is costed"),
    "aruco": dict(
        best_practice="OpenCV ArucoDetector with CORNER_REFINE_SUBPIX (OpenCV's advice whenever corners feed a "
                      "pose); DICT_APRILTAG_* is OpenCV's own decoder of the AprilTag families",
        offset="0 px (OpenCV's convention); under CORNER_REFINE_APRILTAG OpenCV keeps the AprilTag quads' "
               "+0.5 px, which deckmark removes (-0.5 px)",
        arm="not costed: OpenCV's objdetect module (C++) would need a cross-build for armv7-a (CMake with an "
            "arm-linux-gnueabihf toolchain) and a driver calling ArucoDetector::detectMarkers under the "
            "counting QEMU plugin"),
    "charuco": dict(
        best_practice="OpenCV CharucoDetector with CORNER_REFINE_SUBPIX for its markers",
        offset="0 px (OpenCV's convention)",
        arm="not costed: as aruco, an armv7 build of OpenCV's objdetect module and a driver"),
    "rapidtag": dict(
        best_practice="rapidtag's defaults but the corner refinement the scenario sets; its contour modes find "
                      "nothing on deckmark's rendered frames, its CORNER_REFINE_APRILTAG mode does",
        offset="0 px; -0.5 px under CORNER_REFINE_APRILTAG (libapriltag's quads)",
        arm="not costed: a Rust crate; building its core without the PyO3 binding with cargo for "
            "armv7-unknown-linux-gnueabihf, plus a small driver binary, would let the counting QEMU plugin "
            "cost it"),
    "napa": dict(
        best_practice="napa-vision's defaults (min_tag_px 32, min_contrast 20) unless the scenario sets them; "
                      "an optional extra under the PolyForm Noncommercial 1.0.0 licence (deckmark[napa])",
        offset="0 px (its documented convention; checked on rendered frames)",
        arm="not costed: its wheel ships an x86-64 binary only, no source; an ARM build would have to come from "
            "its author (PolyForm Noncommercial 1.0.0)"),
}


def _detector_note(detector: str, key: str) -> str:
    return DETECTOR_NOTES.get(detector, {}).get(key, "not stated for this detector")


def marker_families(data: BenchData) -> pd.Series:
    """The family printed on the marker each configuration was scored on (config_id -> family)."""
    res = data.results
    if res is not None and len(res):
        tags = res[res["row_kind"] == "tag"]
        fam = tags.groupby("config_id")["family"].agg(lambda x: ", ".join(sorted(set(map(str, x)))))
    else:
        fam = pd.Series(dtype=str)
    out = {}
    for cid, family in data.frames.drop_duplicates("config_id")[["config_id", "family"]].itertuples(index=False):
        out[cid] = fam.get(cid, str(family).split("[")[0])
    return pd.Series(out, name="marker_family")


def shared_frames(frames: pd.DataFrame, groups: pd.Series) -> tuple[pd.DataFrame, dict]:
    """Frames kept: negatives, and per group the positive frame ids every candidate scored.

    Where a group's candidates share no positive frame, each keeps its own. Returns the kept
    rows and, per group, (shared positive frames, positive frames of any).
    """
    pos = frames[~frames["is_negative"]]
    keep = frames["is_negative"].copy()
    counts = {}
    for group in sorted(set(groups)):
        cids = [c for c, g in groups.items() if g == group]
        sets = [set(pos.loc[pos["config_id"] == c, "frame_id"]) for c in cids]
        sets = [s for s in sets if s]
        common = set.intersection(*sets) if sets else set()
        union = set.union(*sets) if sets else set()
        counts[group] = (len(common), len(union))
        # no frame in common (runs of different scenes): each keeps its own, and the report says so
        keep |= frames["config_id"].isin(cids) & frames["frame_id"].isin(common or union)
    return frames[keep], counts


def px_per_cell_bins(px: pd.Series) -> pd.DataFrame:
    """Bin edges (low, high) and the geometric centre of each value's bin of pixels per cell."""
    edges = np.asarray(PX_PER_CELL_EDGES)
    v = pd.to_numeric(px, errors="coerce").to_numpy(float)
    idx = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, len(edges) - 2)
    lo, hi = edges[idx], edges[idx + 1]
    centre = np.where(np.isfinite(hi) & (lo > 0), np.sqrt(lo * hi), np.where(np.isfinite(hi), hi / 2, lo * 1.5))
    return pd.DataFrame({"px_per_cell_lo": lo, "px_per_cell_hi": hi, "px_per_cell_bin": centre}, index=px.index)


def tag_rows(data: BenchData, frames: pd.DataFrame) -> pd.DataFrame:
    """The tag rows of the kept positive frames (fully visible or not), with the range joined."""
    res = data.results
    if res is None or res.empty:
        return pd.DataFrame(columns=["config_id", "frame_id", "tag_id", "detected", "corner_err_px", "px_per_bit",
                                     "visible_fraction", "range_m"])
    tags = res[res["row_kind"] == "tag"]
    pos = frames[~frames["is_negative"]][["config_id", "frame_id", "range_m"]]
    return tags.merge(pos, on=["config_id", "frame_id"], how="inner")


def recall_by_px_per_cell(tags: pd.DataFrame) -> pd.DataFrame:
    """Tag recall of fully visible tags per bin of pixels per cell, with Clopper-Pearson intervals."""
    full = tags[pd.to_numeric(tags["visible_fraction"], errors="coerce") >= FULLY_VISIBLE]
    cols = ["config_id", "px_per_cell_lo", "px_per_cell_hi", "px_per_cell_bin", "tags", "tags_detected",
            "tag_recall", "tag_recall_lo", "tag_recall_hi", "few_frames"]
    if full.empty:
        return pd.DataFrame(columns=cols)
    full = pd.concat([full, px_per_cell_bins(full["px_per_bit"])], axis=1)
    out = full.groupby(["config_id", "px_per_cell_lo", "px_per_cell_hi", "px_per_cell_bin"])["detected"].agg(
        tags="size", tags_detected="sum").reset_index()
    out["tags_detected"] = out["tags_detected"].astype(int)
    out = stats.with_rate_interval(out, "tags_detected", "tags", "tag_recall")
    out["few_frames"] = out["tags"] < stats.MIN_FRAMES
    return out[cols]


def corner_error_stats(tags: pd.DataFrame, prefix: str = "corner_err") -> pd.DataFrame:
    """Median and 95th percentile corner error (px) of detected tags per candidate, bootstrap intervals."""
    det = tags[tags["detected"].astype(bool)]
    rows = []
    for cid, g in det.groupby("config_id"):
        median, p95 = stats.bootstrap_quantiles(pd.to_numeric(g["corner_err_px"], errors="coerce"), [0.5, 0.95])
        row = {"config_id": cid, f"{prefix}_tags": median.n}
        for name, iv in (("median", median), ("p95", p95)):
            row[f"{prefix}_{name}_px"], row[f"{prefix}_{name}_px_lo"], row[f"{prefix}_{name}_px_hi"] = (
                iv.value, iv.lo, iv.hi)
        rows.append(row)
    cols = ["config_id", f"{prefix}_tags"] + [f"{prefix}_{q}_px{s}" for q in ("median", "p95") for s in ("", "_lo", "_hi")]
    return pd.DataFrame(rows, columns=cols)


def common_tags(tags: pd.DataFrame, groups: pd.Series) -> pd.DataFrame:
    """Tag rows of the tags (frame, id) that every candidate of their family group detected."""
    det = tags[tags["detected"].astype(bool)].copy()
    det["group"] = det["config_id"].map(groups)
    keep = []
    for group, g in det.groupby("group"):
        n = sum(1 for v in groups.values if v == group)
        hits = g.groupby(["frame_id", "tag_id"])["config_id"].nunique()
        both = set(hits[hits == n].index)
        keep.append(g[[k in both for k in zip(g["frame_id"], g["tag_id"])]])
    return pd.concat(keep, ignore_index=True) if keep else det.iloc[:0]


def host_times(frames: pd.DataFrame) -> pd.DataFrame:
    """Host time per frame (ms) per candidate: median with its bootstrap interval, 95th percentile."""
    rows = []
    for cid, g in frames.groupby("config_id"):
        t = pd.to_numeric(g["host_time_s"], errors="coerce").to_numpy(float)
        median, p95 = stats.bootstrap_quantiles(1e3 * t, [0.5, 0.95])
        rows.append({"config_id": cid, "host_frames": median.n, "host_time_median_ms": median.value,
                     "host_time_median_ms_lo": median.lo, "host_time_median_ms_hi": median.hi,
                     "host_time_p95_ms": p95.value})
    return pd.DataFrame(rows, columns=["config_id", "host_frames", "host_time_median_ms", "host_time_median_ms_lo",
                                       "host_time_median_ms_hi", "host_time_p95_ms"])


def false_positives(frames: pd.DataFrame) -> pd.DataFrame:
    """False detections on frames without the marker; per quad only where the detector counts quads."""
    fp = measure.false_positive_rates(frames)
    if fp.empty:
        return fp
    neg = frames[frames["is_negative"]]
    counted = neg.groupby("config_id")["quads_found"].agg(lambda q: bool((q >= 0).all()))
    uncounted = ~fp["config_id"].map(counted).fillna(False).astype(bool)
    fp.loc[uncounted, ["quads", "fp_per_mquad", "fp_per_mquad_lo", "fp_per_mquad_hi"]] = np.nan
    fp["quads_counted"] = ~uncounted
    return fp


def _settings_text(g: pd.DataFrame, detector: str) -> str:
    row = g.iloc[0]
    parts = [f"family={row['family']}"]
    if detector in ("apriltag", "wpilib"):
        parts += [f"{c}={row[c]}" for c in ("bits_corrected", "quad_decimate", "quad_sigma", "refine_edges",
                                             "decode_sharpening")]
    elif detector == "napa":
        parts.append(f"bits_corrected={row['bits_corrected']}")
    params = str(row.get("aruco_params", "") or "")
    if params and params not in ("{}", "nan"):
        parts.append(f"parameters {params}")
    # OpenCV's ArUco reads no thread count of the config: it runs on OpenCV's own pool
    parts += ["threads: OpenCV's pool" if detector in ("aruco", "charuco") else f"nthreads={row['nthreads']}",
              f"corner_refinement={row['corner_refinement']}"]
    return ", ".join(parts)


def detector_table(frames: pd.DataFrame) -> pd.DataFrame:
    """One row per detector: its package, licence, the settings it ran at, its offset, its ARM cost."""
    from deckmark.bench.detect.registry import DETECTORS, detector_info

    rows = []
    for detector, g in frames.groupby("detector", sort=True):
        info = detector_info(detector) if detector in DETECTORS else None
        rows.append({"detector": detector, "package": info.package if info else "",
                     "installed": (info.installed or "not installed") if info else "",
                     "licence": info.licence if info else "",
                     "optional_extra": f"deckmark[{info.extra}]" if info and info.extra else "",
                     "settings_run": "; ".join(sorted({_settings_text(c, detector) for _, c in g.groupby("config_id")})),
                     "best_practice": _detector_note(detector, "best_practice"),
                     "pixel_offset": _detector_note(detector, "offset"),
                     "arm_cost": _detector_note(detector, "arm")})
    return pd.DataFrame(rows)


def _labels(cand: pd.DataFrame) -> list[str]:
    out = []
    for _, row in cand.iterrows():
        label = str(row["label"])
        out.append(label if str(row["detector"]) in label else f"{row['detector']} {label}")
    return out


def in_running(table: pd.DataFrame) -> pd.Series:
    """Whether each candidate's recall is not decidedly below its family's best: its
    Clopper-Pearson interval reaches the best's lower end (the module's "in the running")."""
    best = table.loc[table.groupby("marker_family")["recall"].idxmax(), ["marker_family", "recall_lo"]]
    floor = table["marker_family"].map(dict(zip(best["marker_family"], best["recall_lo"])))
    return table["recall_hi"] >= floor


def comparison_table(data: BenchData, *, budget_hz: float, min_recall: float) -> tuple[pd.DataFrame, dict]:
    """One row per (detector configuration, marker family), with every figure, its interval and n."""
    groups = marker_families(data)
    frames, sharing = shared_frames(data.frames, groups)
    table = measure.candidates(frames)
    table["label"] = _labels(table)
    table.insert(1, "marker_family", table["config_id"].map(groups))
    extent = measure.range_extent(frames, min_recall)
    table = table.merge(extent, on="config_id", how="left")
    table["range_fewest_frames"] = table["fewest_frames_in_a_bin"]
    tags = tag_rows(data, frames)
    full = tags[pd.to_numeric(tags["visible_fraction"], errors="coerce") >= FULLY_VISIBLE]
    smallest = full[full["detected"].astype(bool)].groupby("config_id")["px_per_bit"].min().rename(
        "min_detected_px_per_cell")
    table = table.merge(smallest, on="config_id", how="left")
    table = table.merge(corner_error_stats(tags), on="config_id", how="left")
    table["in_running"] = in_running(table)
    running = groups[groups.index.isin(table.loc[table["in_running"], "config_id"])]
    common = common_tags(tags[tags["config_id"].isin(running.index)], running)
    table = table.merge(corner_error_stats(common, "common_corner_err"), on="config_id", how="left")
    method = measure.pick_pose_method(data.poses)
    pose_cols = ["poses", "trans_err_median_m", "trans_err_p95_m", "trans_err_p95_m_lo", "trans_err_p95_m_hi",
                 "rot_err_median_deg", "rot_err_p95_deg", "rot_err_p95_deg_lo", "rot_err_p95_deg_hi"]
    if method is not None:
        joined = measure.poses_with_conditions(data.poses, frames, method)
        table = table.merge(measure.pose_error_stats(joined, ["config_id"])[["config_id", *pose_cols]],
                            on="config_id", how="left")
    else:
        for c in pose_cols:
            table[c] = np.nan
    fp = false_positives(frames)
    if fp.empty:
        fp = pd.DataFrame(columns=["config_id"])
    table = table.merge(fp, on="config_id", how="left")
    pos = frames[~frames["is_negative"]]
    fp_pos = pos.groupby("config_id")["false_positives"].mean().rename("fp_per_positive_frame")
    table = table.merge(fp_pos, on="config_id", how="left")
    table = table.merge(host_times(frames), on="config_id", how="left")
    rates = measure.frame_rates(frames)[["config_id", "emulated_frames", "emulated_fps_median",
                                         "emulated_fps_median_lo", "emulated_fps_median_hi"]]
    table = table.merge(rates, on="config_id", how="left")
    emulated = bool(table["emulated_frames"].fillna(0).gt(0).any())
    table["budget_state"] = ["not costed" if not (n > 0) else measure.bin_state(lo, hi, budget_hz)
                             for n, lo, hi in zip(table["emulated_frames"].fillna(0), table["emulated_fps_median_lo"],
                                                  table["emulated_fps_median_hi"])]
    table["arm_cost"] = [(f"costed ({int(n)} emulated frames)" if n > 0 else
                          "not costed in this run (armcost not enabled); " + _detector_note(d, "arm")
                          if d == "apriltag" else _detector_note(d, "arm"))
                         for n, d in zip(table["emulated_frames"].fillna(0), table["detector"])]
    table = table.sort_values(["marker_family", "label"], kind="mergesort").reset_index(drop=True)
    facts = {"pose_method": method, "emulated": emulated, "sharing": sharing, "frames": frames,
             "groups": groups, "tags": tags}
    return table, facts


RANGE = verdict.Figure("largest reliable range", "max_reliable_range_m", "frames_with_marker", True, 1.0, " m")
ACCURACY = verdict.Figure("95th-percentile corner error on the tags all in the running detected",
                          "common_corner_err_p95_px",
                          "common_corner_err_tags", False, 1.0, " px")
SPEED = verdict.Figure("median host time per frame", "host_time_median_ms", "host_frames", False, 1.0, " ms")


def _rank(rows: pd.DataFrame, figure: verdict.Figure, *tie: str) -> pd.DataFrame:
    key = rows[figure.column].astype(float)
    key = -key if figure.higher_is_better else key
    order = rows.assign(_k=key.fillna(np.inf))
    for i, col in enumerate(tie):
        order[f"_t{i}"] = -order[col].astype(float).fillna(-np.inf)
    return order.sort_values(["_k", *[f"_t{i}" for i in range(len(tie))], "label"], kind="mergesort")


def _decide(best: pd.Series, runner: pd.Series, figure: verdict.Figure, n_col: str) -> verdict.Decision:
    """``verdict.decide``, with the thin-data rule said in the figure's own unit of count."""
    if figure is RANGE:
        fewest = (int(best[n_col] or 0), int(runner[n_col] or 0))
        return verdict.decide(best, runner, figure, best_name=best["label"], runner_name=runner["label"],
                              fewest_frames=fewest)
    decision = verdict.decide(best, runner, figure, best_name=best["label"], runner_name=runner["label"])
    fewest = min(int(best[n_col] or 0), int(runner[n_col] or 0))
    if fewest >= stats.MIN_FRAMES:
        return decision
    what = "tags" if figure is ACCURACY else "frames"
    thin = f"only {fewest} {what} lie behind one of them (fewer than {stats.MIN_FRAMES})"
    body = decision.sentence.split(": ", 1)[1].replace("frames per candidate would", f"{what} per candidate would")
    # the bootstrap projection can ask for fewer than the rule's floor: the floor is what is needed
    body = re.sub(r"about (\d+) (tags|frames) per candidate",
                  lambda m: f"about {max(int(m.group(1)), stats.MIN_FRAMES)} {m.group(2)} per candidate", body)
    if decision.decided:
        return verdict.Decision(False, f"not decided: {body}; {thin}", decision.margin)
    return verdict.Decision(False, f"not decided: {body.replace('; the 95 % intervals overlap', f'; {thin} and the 95 % intervals overlap', 1)}",
                            decision.margin)


def use_verdicts(table: pd.DataFrame, facts: dict) -> pd.DataFrame:
    """The three verdicts per marker family: pick, runner-up, decided or not, and the sentence."""
    rows = []
    for family, g in table.groupby("marker_family", sort=True):
        uses = []
        # longest reliable range within the budget: a costed rate that fails it is out
        eligible = g[g["budget_state"] != "fails"]
        uses.append(("longest reliable range within the budget", RANGE, _rank(eligible, RANGE, "recall"),
                     "range_fewest_frames"))
        # most accurate, on the same tags
        acc = g[g["in_running"].astype(bool) & (g["common_corner_err_tags"].fillna(0) > 0)]
        uses.append(("most accurate", ACCURACY, _rank(acc, ACCURACY), "common_corner_err_tags"))
        # fastest among those whose recall is not decidedly below the best
        uses.append(("fastest", SPEED, _rank(g[g["in_running"].astype(bool)], SPEED), "host_frames"))
        for use, figure, ranked, n_col in uses:
            ranked = ranked[ranked[figure.column].notna()]
            row = {"marker_family": family, "use": use, "figure": figure.name, "candidates": len(ranked)}
            if ranked.empty:
                rows.append({**row, "pick": "", "runner_up": "", "decided": False,
                             "sentence": f"not decided: no candidate has a {figure.name}"})
                continue
            best = ranked.iloc[0]
            row.update(pick=best["label"], pick_config_id=best["config_id"], pick_value=best[figure.column],
                       pick_lo=best.get(f"{figure.column}_lo"), pick_hi=best.get(f"{figure.column}_hi"),
                       pick_budget_state=best["budget_state"])
            # the runner-up is another detector's best: two settings of one detector (threads)
            # can give identical detections, which no number of frames would separate
            others = ranked[ranked["detector"] != best["detector"]]
            if others.empty:
                rows.append({**row, "runner_up": "", "decided": False,
                             "sentence": f"not decided: {best['detector']} is the only detector with a {figure.name}"})
                continue
            runner = others.iloc[0]
            decision = _decide(best, runner, figure, n_col)
            sentence = decision.sentence
            if figure is RANGE and facts["emulated"] and best["budget_state"] != "meets":
                sentence += (f"; its emulated A33 rate is {best['budget_state']} against the budget, so whether it "
                             "fits is not known" if best["budget_state"] != "not costed" else
                             f"; {best['label']} is not costed on the emulated A33, so whether it fits the budget "
                             "is not known")
            rows.append({**row, "runner_up": runner["label"], "runner_up_config_id": runner["config_id"],
                         "runner_up_value": runner[figure.column], "runner_up_lo": runner.get(f"{figure.column}_lo"),
                         "runner_up_hi": runner.get(f"{figure.column}_hi"), "margin": decision.margin,
                         "decided": decision.decided, "sentence": sentence})
    cols = ["marker_family", "use", "figure", "candidates", "pick", "pick_value", "pick_lo", "pick_hi",
            "pick_budget_state", "runner_up", "runner_up_value", "runner_up_lo", "runner_up_hi", "margin", "decided",
            "sentence", "pick_config_id", "runner_up_config_id"]
    out = pd.DataFrame(rows)
    return out.reindex(columns=cols)


def build_detectors_report(data: BenchData, *, budget_hz: float = 48.0, min_recall: float = 0.95) -> Report:
    """The detector comparison against a frame-rate budget (Hz) and a reliable recall (fraction)."""
    report = Report("detectors", "Detector comparison")
    fill_meta(report, data)
    report.footer = f"{plain_text(__doc__.strip())}\n\n{report.footer}"
    report.meta("frame-rate budget", f"{budget_hz:g} Hz (emulated JeVois A33)")
    report.meta("reliable recall", f"{100 * min_recall:g} %")
    if data.positives.empty:
        report.answer("No comparison: the data holds no frames with the marker.", ok=False)
        report.note_missing("frames with the marker (is_negative false) — recall, range and corner error cannot be "
                            "measured")
        return report
    table, facts = comparison_table(data, budget_hz=budget_hz, min_recall=min_recall)
    verdicts = use_verdicts(table, facts)
    for family, (common, union) in facts["sharing"].items():
        if 0 < common < union:
            report.note_missing(f"identical frames for every {family} candidate: {common} of {union} positive frames "
                                f"were scored by all of them; the others are left out of the comparison")
        elif common < union:
            report.note_missing(f"identical frames for the {family} candidates: they share none of their {union} "
                                f"positive frames, so each is measured on its own and the comparison is not like "
                                f"for like")
    if table["detector"].nunique() < 2:
        report.note_missing("a second detector: the data holds only "
                            f"{table['detector'].iloc[0]}, so there is nothing to compare it with")
    if not facts["emulated"]:
        report.note_missing("emulated A33 cost (emulated_fps is NaN everywhere): the budget was not applied, and "
                            "no detector is costed")
    if facts["pose_method"] is None:
        report.note_missing("poses.parquet rows: pose error was not measured")
    if data.negatives.empty:
        report.note_missing("frames without the marker: false positives per frame were not measured")

    # the answer: the range verdict of the family with the most candidates
    sizes = table.groupby("marker_family").size()
    main_family = sorted(sizes.index, key=lambda f: (-sizes[f], f))[0]
    main = verdicts[(verdicts["marker_family"] == main_family)].set_index("use")
    prov = provenance(data, facts["frames"])
    lines = []
    for use in ("longest reliable range within the budget", "most accurate", "fastest"):
        v = main.loc[use]
        head = f"{v['pick']}" if v["pick"] else "none"
        lines.append(f"{use}: {head} — {v['sentence']}")
    decided = bool(main.loc["longest reliable range within the budget", "decided"])
    report.answer(f"{main_family}, {int(sizes[main_family])} detector configurations on the same frames. "
                  + " | ".join(lines), ok=decided)

    report.section("Verdicts", "Per marker family, the pick for each use against its runner-up (95 % intervals).")
    report.table("verdicts", verdicts, f"One row per (marker family, use). pick_value / runner_up_value: the figure "
                 f"that ranks them, with its 95 % interval (ranges and times: bootstrap over frames; corner errors: "
                 f"bootstrap over tags); decided when the intervals do not overlap and at least {stats.MIN_FRAMES} "
                 f"frames (tags) lie behind each. Reliable: recall ≥ {100 * min_recall:g} %; budget {budget_hz:g} Hz "
                 f"on the emulated A33 (a costed rate that fails it excludes the candidate from the range verdict). "
                 f"Measured on {prov}.")

    report.section("Detectors and their settings")
    report.table("detector_settings", detector_table(facts["frames"]),
                 "Each detector's package and licence (napa-vision is PolyForm Noncommercial 1.0.0: an optional extra, "
                 "never a dependency), the settings it ran at here, deckmark's best practice for it, the pixel "
                 "offset its wrapper removes to give OpenCV's convention (pixel (0, 0)'s centre at (0, 0)), and "
                 "whether the emulated JeVois A33 can cost it and what it would take.")
    if facts["emulated"]:
        report.paragraph(frame_rate_basis(facts["frames"]))

    columns = ["marker_family", "label", "detector", "family", "corner_refinement", "aruco_params",
               "frames_with_marker", "recall", "recall_lo", "recall_hi",
               "max_reliable_range_m", "max_reliable_range_m_lo", "max_reliable_range_m_hi", "range_bins",
               "range_fewest_frames", "max_detected_range_m", "min_detected_px_per_cell", "in_running",
               "corner_err_tags", "corner_err_median_px", "corner_err_median_px_lo", "corner_err_median_px_hi",
               "corner_err_p95_px", "corner_err_p95_px_lo", "corner_err_p95_px_hi",
               "common_corner_err_tags", "common_corner_err_median_px", "common_corner_err_p95_px",
               "common_corner_err_p95_px_lo", "common_corner_err_p95_px_hi",
               "poses", "trans_err_median_m", "trans_err_p95_m", "trans_err_p95_m_lo", "trans_err_p95_m_hi",
               "rot_err_median_deg", "rot_err_p95_deg", "rot_err_p95_deg_lo", "rot_err_p95_deg_hi",
               "negative_frames", "false_positives", "fp_per_frame", "fp_frame_fraction", "fp_frame_fraction_lo",
               "fp_frame_fraction_hi", "quads_counted", "quads", "fp_per_mquad", "fp_per_mquad_lo", "fp_per_mquad_hi",
               "fp_per_positive_frame",
               "host_frames", "host_time_median_ms", "host_time_median_ms_lo", "host_time_median_ms_hi",
               "host_time_p95_ms", "emulated_frames", "emulated_fps_median", "emulated_fps_median_lo",
               "emulated_fps_median_hi", "budget_state", "arm_cost", "config_id"]
    report.section("Comparison", "One row per detector configuration and marker family, each on the frames every "
                   "candidate of its family scored.")
    report.table("comparison", table[[c for c in columns if c in table.columns]],
                 f"Recall: frames with the marker in which the array was detected (a tag with the right id), "
                 f"Clopper-Pearson; reliable range: the largest range bin with recall ≥ {100 * min_recall:g} %, "
                 f"bootstrap over each bin's frames; min_detected_px_per_cell: the smallest cell (pixels) of a fully "
                 f"visible tag it decoded. Corner error: RMS over the four corners against the rendered truth, "
                 f"pixels, of every detection (corner_err_*) and of the tags every candidate in the running detected "
                 f"(common_corner_err_*; in_running: recall not decidedly below the family's best), bootstrap over "
                 f"tags. Pose: the {facts['pose_method']} method. False "
                 f"positives: detections on frames without the marker, per frame (fp_frame_fraction: frames with "
                 f"any, Clopper-Pearson) and per million candidate quads where the detector counts them "
                 f"(quads_counted; libapriltag does, WPILib, rapidtag and Napa do not); fp_per_positive_frame: "
                 f"detections that match no tag on frames with the marker. Host time: the bench's timing of each "
                 f"detect call on this machine, all detectors in the same run on the same frames (median with its "
                 f"bootstrap interval over frames; the bench's workers may run side by side, so the times include "
                 f"that load evenly, not a quiet machine's). ARM: median emulated JeVois A33 rate where costed. "
                 f"Measured on {prov}.")

    _plots(report, table, facts, min_recall, prov)
    return report


def _plots(report: Report, table: pd.DataFrame, facts: dict, min_recall: float, prov: str) -> None:
    frames = facts["frames"]
    curve = measure.recall_by_range(frames).merge(table[["config_id", "label", "marker_family"]], on="config_id")
    report.section("Recall against range and pixels per cell")
    families = sorted(table["marker_family"].unique())
    with style.figure(1, len(families), size=(6.4 * len(families), 3.8)) as (fig, axes):
        for ax, family in zip(axes[0], families):
            labels = list(table.loc[table["marker_family"] == family, "label"])
            ax.axhline(min_recall, color="grey", ls="--", lw=1, label=f"{100 * min_recall:g} % recall")
            for i, label in enumerate(labels):
                c = curve[curve["label"] == label].sort_values("range_bin_m")
                ax.plot(c["range_bin_m"], c["recall"], marker="o", color=style.colour(i), label=label)
                ax.fill_between(c["range_bin_m"], c["recall_lo"], c["recall_hi"], color=style.colour(i), alpha=0.12)
            n_per_bin = curve[curve["marker_family"] == family].groupby("range_bin_m")["frames"].min()
            for r, n in n_per_bin.items():
                ax.annotate(f"n={n}", (r, -0.02), fontsize=6, ha="center", va="bottom", color="grey")
            ax.set_title(family)
            ax.set_xlabel("range, camera to array centre (m)")
            ax.set_ylabel("array recall (fraction of frames)")
            ax.set_ylim(-0.03, 1.03)
            ax.legend(loc="lower left", fontsize=6.5)
        report.figure("recall_vs_range", fig,
                      "Array recall per range bin for each detector configuration, one panel per marker family, on "
                      "the same frames: frames in which a tag of the array was detected with the right id; bands: "
                      f"95 % Clopper-Pearson intervals; n: frames per bin. Measured on {prov}.")
    report.table("recall_vs_range", curve[["marker_family", "label", "range_bin_m", "frames", "detected", "recall",
                                           "recall_lo", "recall_hi", "few_frames", "config_id"]],
                 f"The points of the plot above; few_frames: fewer than {stats.MIN_FRAMES} frames in the bin.",
                 collapsed=True)

    px = recall_by_px_per_cell(facts["tags"]).merge(table[["config_id", "label", "marker_family"]], on="config_id")
    with style.figure(1, len(families), size=(6.4 * len(families), 3.8)) as (fig, axes):
        for ax, family in zip(axes[0], families):
            labels = list(table.loc[table["marker_family"] == family, "label"])
            for i, label in enumerate(labels):
                c = px[px["label"] == label].sort_values("px_per_cell_bin")
                err = [(c["tag_recall"] - c["tag_recall_lo"]).clip(lower=0), (c["tag_recall_hi"] - c["tag_recall"]).clip(lower=0)]
                ax.errorbar(c["px_per_cell_bin"], c["tag_recall"], yerr=err, marker="o", capsize=2,
                            color=style.colour(i), label=label)
            ax.set_xscale("log")
            ax.set_title(family)
            ax.set_xlabel("pixels per cell (side of one cell in the image)")
            ax.set_ylabel("tag recall (fraction of fully visible tags)")
            ax.set_ylim(-0.03, 1.03)
            ax.legend(loc="lower right", fontsize=6.5)
        report.figure("recall_vs_px_per_cell", fig,
                      "Tag recall of fully visible tags per bin of pixels per cell (bins "
                      f"{', '.join(f'{e:g}' for e in PX_PER_CELL_EDGES[1:-1])} px; plotted at the bin's geometric "
                      f"centre), with 95 % Clopper-Pearson error bars. Measured on {prov}.")
    report.table("recall_vs_px_per_cell", px[["marker_family", "label", "px_per_cell_lo", "px_per_cell_hi",
                                              "px_per_cell_bin", "tags", "tags_detected", "tag_recall", "tag_recall_lo",
                                              "tag_recall_hi", "few_frames", "config_id"]],
                 "The points of the plot above, per bin [px_per_cell_lo, px_per_cell_hi); few_frames: fewer than "
                 f"{stats.MIN_FRAMES} tags in the bin.", collapsed=True)

    report.section("Corner error and host time")
    with style.figure(1, 2, size=(12.5, 0.9 + 0.38 * len(table))) as (fig, axes):
        y = np.arange(len(table))
        # one colour per candidate within its family, as in the recall panels
        colours = [style.colour(i) for i in table.groupby("marker_family").cumcount()]
        ax = axes[0, 0]
        for col, marker, name in (("corner_err_median_px", "o", "median"), ("corner_err_p95_px", "s", "95th percentile")):
            v = table[col]
            ax.errorbar(v, y, xerr=[(v - table[f"{col}_lo"]).clip(lower=0).fillna(0),
                                    (table[f"{col}_hi"] - v).clip(lower=0).fillna(0)], fmt=marker, color="k",
                        ecolor="grey", capsize=2, label=name, mfc="white" if marker == "s" else "k")
        ax.set_yticks(y, [label.replace(" [", "\n[") for label in table["label"]], fontsize=7.5)
        ax.invert_yaxis()
        ax.set_xlabel("corner error against the truth (px, RMS of 4 corners)")
        ax.legend(loc="lower right", fontsize=7)
        ax = axes[0, 1]
        med = table["host_time_median_ms"]
        ax.barh(y, med, color=colours, xerr=[(med - table["host_time_median_ms_lo"]).clip(lower=0).fillna(0)
                                             .clip(upper=0.99 * med),
                                             (table["host_time_median_ms_hi"] - med).clip(lower=0).fillna(0)], capsize=3)
        ax.set_yticks(y, [""] * len(y))
        ax.invert_yaxis()
        ax.set_xscale("log")  # detectors differ a thousandfold
        ax.set_xlabel("host time per frame (ms, median; log scale)")
        report.figure("corner_error_and_host_time", fig,
                      "Left: median and 95th-percentile corner error of every detection against the rendered truth "
                      "(bootstrap 95 % intervals over detected tags). Right: median host time per frame of the "
                      "detect call in the bench run, every detector on the same frames (bootstrap 95 % interval "
                      f"over frames). Measured on {prov}.")

