"""Thesis reproduction: the bench's numbers side by side with Nicholson (Penn State, 2022).

What is compared (thesis text: /work/shared/reference/000_f8e61ff3cf5e0d3f.txt):

- Table 3.1 (theoretical false-positive rate against bits corrected, tagCustom48h12 and
  tagCustom24h13) against :mod:`deckmark.families.theory` and against the false detections
  measured on frames without the marker;
- Tables 5.1, 5.2 and 6.1 (WMO sea states, scaled wave conditions) against Froude scaling
  with N = 25.9 (:mod:`deckmark.render.seastate`), flagging printed values that do not follow;
- "error ... less than 23 cm translationally and 5 degrees rotationally from distances less
  than 5 m" (its conclusion) against the measured pose error within 5 m;
- "detected and localized at 48 Hz" (abstract; section 3.3: 640x480, the 24-inch array)
  against the emulated JeVois A33 frame rate.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from deckmark import stats
from deckmark.bench.metrics import base_family

from . import measure, style
from .common import fill_meta, frame_rate_basis, numeric_targets, plain_text, provenance
from .html import Report
from .load import BenchData

# Thesis Table 3.1 as printed (percent; "—" = not printed), strings kept so that the number of
# decimals printed is known (the rounding check needs it).
TABLE_3_1_PRINTED = {
    "tagCustom48h12": ["0.0000001", "0.00000073", "0.00001765", "0.00027703", "0.00319502", "0.02887335", None],
    "tagCustom24h13": ["0.00001192", "0.00029802", "0.00358820", "0.02771616", "0.15438795", "0.66107512",
                       "2.26558447"],
}
THESIS_FAMILY = "tagCustom48h12"
THESIS_BITS_CORRECTED = 2        # section 3.3: "the maximum hamming distance was set to two"
THESIS_RANGE_M = 5.0             # conclusion: "from distances less than 5 m"
THESIS_TRANS_ERR_M = 0.23        # conclusion: "less than 23 cm translationally"
THESIS_ROT_ERR_DEG = 5.0         # conclusion: "and 5 degrees rotationally"
THESIS_RATE_HZ = 48.0            # abstract and section 3.3: 48 Hz at 640x480
FROUDE_N = 25.9                  # eq. 5.3


def _decimals(text: str) -> int:
    return len(text.split(".")[1]) if "." in text else 0


def table_3_1() -> tuple[pd.DataFrame | None, str | None]:
    """Printed Table 3.1 beside the theory (percent)."""
    try:
        from deckmark.families.registry import load_family
        from deckmark.families.theory import false_positive_rate
    except ModuleNotFoundError as exc:  # pragma: no cover - only before families.theory exists
        return None, f"deckmark.families.theory ({exc.name}): the theory column is left out"
    rows = []
    for family, printed in TABLE_3_1_PRINTED.items():
        fam = load_family(family)
        for k, text in enumerate(printed):
            theory = 100.0 * false_positive_rate(fam.nbits, fam.ncodes, k)
            theory4 = 100.0 * false_positive_rate(fam.nbits, fam.ncodes, k, rotations=4)
            row = {"family": family, "bits_corrected": k, "printed": text or "—",
                   "printed_pct": float(text) if text else np.nan,
                   "printed_decimals": _decimals(text) if text else np.nan, "theory_pct": theory,
                   "theory_4_rotations_pct": theory4}
            if text:
                rounded = round(theory, _decimals(text))
                row["theory_rounded_as_printed"] = f"{rounded:.{_decimals(text)}f}"
                row["matches_to_rounding"] = math.isclose(rounded, float(text), abs_tol=10 ** -(_decimals(text) + 3))
            else:
                row["theory_rounded_as_printed"] = "—"
                row["matches_to_rounding"] = np.nan
            rows.append(row)
    table = pd.DataFrame(rows)
    table["flag"] = table["matches_to_rounding"].eq(False)
    return table, None


def measured_false_positives(data: BenchData) -> pd.DataFrame:
    """False detections per candidate quad on frames without the marker, per family as run and
    bits corrected, beside the theory for the codes that family actually holds (percent)."""
    from deckmark.errors import DeckmarkError
    from deckmark.families.registry import load_family
    from deckmark.families.theory import false_positive_rate

    neg = data.negatives
    if neg.empty:
        return pd.DataFrame()
    rows = []
    for (family, k), g in neg.groupby(["family", "bits_corrected"]):
        quads, fps = int(g["quads_found"].clip(lower=0).sum()), int(g["false_positives"].sum())
        lo, hi = stats.clopper_pearson(min(fps, quads), quads) if quads else (np.nan, np.nan)
        row = {"family": family, "detector": ", ".join(sorted(map(str, g["detector"].unique()))),
               "bits_corrected": int(k), "negative_frames": len(g), "quads": quads, "false_positives": fps,
               "measured_pct_per_quad": 100.0 * fps / quads if quads else np.nan,
               "measured_pct_per_quad_lo": 100.0 * lo, "measured_pct_per_quad_hi": 100.0 * hi,
               "ncodes": np.nan, "theory_pct": np.nan, "theory_4_rotations_pct": np.nan, "theory_vs_measured": ""}
        try:
            fam = load_family(str(family))
            row.update(ncodes=fam.ncodes, theory_pct=100.0 * false_positive_rate(fam.nbits, fam.ncodes, int(k)),
                       theory_4_rotations_pct=100.0 * false_positive_rate(fam.nbits, fam.ncodes, int(k), rotations=4))
            row["theory_vs_measured"] = theory_against_interval(row["theory_4_rotations_pct"],
                                                                row["measured_pct_per_quad_lo"],
                                                                row["measured_pct_per_quad_hi"])
        except DeckmarkError:
            pass  # an OpenCV dictionary or a family file not at hand: no theory for it
        rows.append(row)
    return pd.DataFrame(rows)


def theory_against_interval(theory: float, lo: float, hi: float) -> str:
    """Whether a theoretical rate lies inside a measured 95 % interval, or which side of it."""
    if not all(np.isfinite([theory, lo, hi])):
        return ""
    if theory < lo:
        return "measured above theory"
    if theory > hi:
        return "measured below theory"
    return "agrees (theory inside the interval)"


def _agrees(computed: float, printed: float, sig: int) -> float:
    """Deviation of ``printed`` from ``computed`` in units of the printed value's last significant digit."""
    unit = 10.0 ** (math.floor(math.log10(abs(printed))) - (sig - 1))
    return abs(printed - computed) / unit


def wave_tables() -> tuple[pd.DataFrame | None, pd.DataFrame | None, str | None]:
    """WMO Table 5.1 with model-scale amplitudes, and Tables 5.2/6.1 re-scaled, flagged where off."""
    try:
        from deckmark.render.seastate import (THESIS_TABLE_5_2, THESIS_TABLE_6_1, WMO_SEA_STATES, froude_scale,
                                              sea_state_code)
    except ModuleNotFoundError as exc:  # pragma: no cover - only before render.seastate exists
        return None, None, f"deckmark.render.seastate ({exc.name}): the wave tables are left out"
    wmo = []
    for code, row in WMO_SEA_STATES.items():
        lo, hi = row["amplitude_m"]
        wmo.append({"sea_state": code, "amplitude_lo_m": lo, "amplitude_hi_m": hi,
                    "wind_lo_mps": row["wind_mps"][0], "wind_hi_mps": row["wind_mps"][1],
                    "model_amplitude_lo_m": lo / FROUDE_N, "model_amplitude_hi_m": hi / FROUDE_N})
    rows = []
    for cond in (*THESIS_TABLE_5_2, *THESIS_TABLE_6_1):
        if cond.frequency_hz is None:
            continue
        amp, freq = froude_scale(cond.amplitude_m, cond.frequency_hz, N=FROUDE_N)
        f_units = _agrees(freq, cond.frequency_scaled_hz, 3)
        a_units = _agrees(amp, cond.amplitude_scaled_m, 2)
        rows.append({"table": cond.table, "row": cond.row, "kind": cond.kind, "amplitude_m": cond.amplitude_m,
                     "printed_scaled_amplitude_m": cond.amplitude_scaled_m, "froude_amplitude_m": amp,
                     "amplitude_off_last_digits": a_units, "frequency_hz": cond.frequency_hz,
                     "printed_scaled_frequency_hz": cond.frequency_scaled_hz, "froude_frequency_hz": freq,
                     "frequency_off_last_digits": f_units, "sea_state_of_scaled": sea_state_code(amp),
                     "roll_amplitude_deg": cond.roll_amplitude_deg, "pitch_amplitude_deg": cond.pitch_amplitude_deg,
                     "landings": f"{cond.landings[0]}/{cond.landings[1]}" if cond.landings else "—",
                     "flag": bool(f_units > 1.5 or a_units > 1.5)})
    return pd.DataFrame(wmo), pd.DataFrame(rows), None


def _thesis_frames(data: BenchData) -> tuple[pd.DataFrame, str]:
    """Frames of the thesis's configuration if present (48h12, 2 bits corrected), else what is closest."""
    f = data.frames
    base = f["family"].astype(str).map(base_family)
    sel = f[(base == THESIS_FAMILY) & (f["bits_corrected"] == THESIS_BITS_CORRECTED)]
    if len(sel):
        return sel, f"{THESIS_FAMILY} with bits_corrected = {THESIS_BITS_CORRECTED} (the thesis's set-up)"
    sel = f[base == THESIS_FAMILY]
    if len(sel):
        return sel, f"{THESIS_FAMILY} (no run with bits_corrected = {THESIS_BITS_CORRECTED}; all its configurations)"
    return f, "all layouts (the data holds no tagCustom48h12 run)"


def accuracy_within(data: BenchData, frames: pd.DataFrame) -> pd.DataFrame:
    """Recall and pose error within THESIS_RANGE_M per pose method, against 23 cm and 5 degrees."""
    pos = frames[~frames["is_negative"] & measure.in_span(frames["range_m"], None, THESIS_RANGE_M)]
    if data.poses is None or pos.empty:
        return pd.DataFrame()
    joined = measure.poses_with_conditions(data.poses, pos, None)
    frames_n = len(pos.drop_duplicates(["scenario", "frame_id", "config_id"]))
    detected = int(pos["array_detected"].astype(bool).sum())
    rec_lo, rec_hi = stats.clopper_pearson(detected, len(pos))
    rows = []
    for method, g in joined.groupby("pose_method"):
        ok = g[g["pose_ok"]]
        row = {"pose_method": method, "frames": frames_n, "recall": detected / len(pos), "recall_lo": rec_lo,
               "recall_hi": rec_hi, "poses": len(ok)}
        for err, unit in (("trans_err", "m"), ("rot_err", "deg")):
            median, p95 = stats.bootstrap_quantiles(ok[f"{err}_{unit}"], [0.5, 0.95])
            row[f"{err}_median_{unit}"] = median.value
            row.update({f"{err}_p95_{unit}": p95.value, f"{err}_p95_{unit}_lo": p95.lo, f"{err}_p95_{unit}_hi": p95.hi})
            row[f"{err}_max_{unit}"] = ok[f"{err}_{unit}"].max()
        row["within_thesis_bound_p95"] = bool(row["trans_err_p95_m"] < THESIS_TRANS_ERR_M
                                              and row["rot_err_p95_deg"] < THESIS_ROT_ERR_DEG)
        # decided only when the whole interval lies on one side of both bounds
        if row["trans_err_p95_m_hi"] < THESIS_TRANS_ERR_M and row["rot_err_p95_deg_hi"] < THESIS_ROT_ERR_DEG \
                and len(ok) >= stats.MIN_FRAMES:
            row["bound_verdict"] = "within (decided)"
        elif (row["trans_err_p95_m_lo"] > THESIS_TRANS_ERR_M or row["rot_err_p95_deg_lo"] > THESIS_ROT_ERR_DEG) \
                and len(ok) >= stats.MIN_FRAMES:
            row["bound_verdict"] = "not within (decided)"
        else:
            row["bound_verdict"] = "not decided"
        row["within_thesis_bound_max"] = bool(row["trans_err_max_m"] < THESIS_TRANS_ERR_M
                                              and row["rot_err_max_deg"] < THESIS_ROT_ERR_DEG)
        rows.append(row)
    return pd.DataFrame(rows)


def rate_verdict(frames: pd.DataFrame) -> tuple[bool | None, str]:
    """The 48 Hz claim against the emulated rates of ``frames``: at the IPC the data was costed
    at (nominal unless the scenario set one), and at the IPC the thesis's 48 Hz implies for the
    same frames (the rate scales with the IPC: time = instructions / (IPC x clock)).

    Returns (verdict, sentence): True / False when decided (the median's bootstrap interval
    wholly above / below 48 Hz on at least ``stats.MIN_FRAMES`` frames), None when not decided.
    """
    fps = pd.to_numeric(frames["emulated_fps"], errors="coerce")
    emulated = frames[np.isfinite(fps)]
    e_fps = fps[np.isfinite(fps)].to_numpy(float)
    median, p05 = stats.bootstrap_quantiles(e_fps, [0.5, 0.05])
    detected = emulated["array_detected"].astype(bool) & ~emulated["is_negative"].astype(bool)
    det_med = float(emulated.loc[detected, "emulated_fps"].median()) if detected.any() else np.nan
    ipcs = sorted({float(v) for v in emulated.get("emulated_ipc", pd.Series(dtype=float)).dropna()})
    ipc = ipcs[0] if len(ipcs) == 1 else np.nan
    state = measure.bin_state(median.lo, median.hi, THESIS_RATE_HZ)
    verdict = {"meets": True, "fails": False}.get(state) if len(e_fps) >= stats.MIN_FRAMES else None
    words = {True: "≥ 48 Hz (decided)", False: "< 48 Hz (decided)", None: "against 48 Hz: not decided"}[verdict]
    sizes = sorted({f"{w}x{h}" for w, h in emulated[["width_px", "height_px"]].drop_duplicates().itertuples(index=False)})
    size_note = "" if sizes == ["640x480"] else f" at {', '.join(sizes)}, not the thesis's 640x480"
    text = (f"emulated A33 rate {stats.interval_text(median.value, median.lo, median.hi, len(e_fps), unit=' Hz')} "
            f"(median over frames{size_note}; 5th percentile {p05.value:.0f} Hz, worst {np.min(e_fps):.0f} Hz; "
            f"frames with the array detected {det_med:.0f} Hz, {int(detected.sum())} of them) {words}")
    if len(e_fps) < stats.MIN_FRAMES:
        text += f" — {len(e_fps)} emulated frames, fewer than {stats.MIN_FRAMES}"
    if np.isfinite(ipc) and np.isfinite(det_med):
        implied = ipc * THESIS_RATE_HZ / det_med
        text += (f"; the verdict uses IPC {ipc:g} ({', '.join(sorted(set(emulated['emulated_ipc_source'].dropna())))}); "
                 f"the thesis's 48 Hz on the detected frames implies an IPC of {implied:.2f}, at which the "
                 f"5th-percentile frame would run at {p05.value * implied / ipc:.0f} Hz")
    return verdict, text


def _pose_figure(report: Report, pose_stats: pd.DataFrame, prov: str) -> None:
    with style.figure(1, 2, size=(9.6, 3.8)) as (fig, axes):
        groups = list(pose_stats.groupby("pose_method"))
        span = float(np.ptp(pose_stats["range_bin_m"])) or 1.0
        for i, (m, s) in enumerate(groups):
            s = s.sort_values("range_bin_m")
            # pose methods often agree: each its marker, side by side, so that none hides another
            x = style.dodge(s["range_bin_m"], i, len(groups), span=span)
            axes[0, 0].plot(x, 100 * s["trans_err_p95_m"], marker=style.marker(i), mfc="white", color=style.colour(i),
                            label=f"{m} 95th pct")
            axes[0, 1].plot(x, s["rot_err_p95_deg"], marker=style.marker(i), mfc="white", color=style.colour(i), label=m)
        axes[0, 0].axhline(100 * THESIS_TRANS_ERR_M, color="#D55E00", ls="--", label="thesis bound 23 cm")
        axes[0, 1].axhline(THESIS_ROT_ERR_DEG, color="#D55E00", ls="--", label="thesis bound 5°")
        for ax in axes[0]:
            ax.axvline(THESIS_RANGE_M, color="grey", ls=":", lw=1)
            ax.set_xlabel("range (m)")
        axes[0, 0].set_ylabel("95th-percentile position error (cm)")
        axes[0, 1].set_ylabel("95th-percentile rotation error (degrees)")
        style.legend_below(axes[0, 0], ncol=3)
        report.figure("pose_error_vs_thesis", fig,
                      f"95th-percentile pose error per range bin and pose method, with the thesis's bounds "
                      f"(dashed) and its 5 m limit (dotted); methods drawn side by side, shifted by "
                      f"{100 * style.DODGE_FRACTION:g} % of the range axis each. Measured on {prov}.")


def _table_5_3_section(report: Report, data: BenchData) -> None:
    """Table 5.3 like-for-like, where a folder also holds a sequence run (bench/sequence/run.py)."""
    from .sequence import WHY_DIFFERENT, table_5_3

    found = [f / "sequence_summary.csv" for f in data.sources if (f / "sequence_summary.csv").exists()]
    report.section("Table 5.3: filtered pose error in hover, like-for-like",
                   "Thesis: the UKF's relative deck pose error over hovers in each Table 5.2 wave condition, "
                   "against motion capture. Here: the same estimator (its chapter 4) on rendered hover sequences "
                   "(scenarios/thesis-hover-sequence.yaml), against the render's truth. " + WHY_DIFFERENT)
    t = table_5_3(pd.concat([pd.read_csv(f) for f in found], ignore_index=True)) if found else pd.DataFrame()
    if t.empty:
        report.note_missing("no hover sequence run in these folders (sequence_summary.csv with Table 5.2 rows): "
                            "Table 5.3 is not compared; run scenarios/thesis-hover-sequence.yaml into the folder")
        return
    report.table("table_5_3", t, "Thesis Table 5.3 beside the filtered errors of the hover sequences, means and "
                                 "standard deviations with 95 % block-bootstrap intervals and n frames "
                                 f"(reports/sequence.py). Measured on {', '.join(str(f.parent) for f in found)}.")


def _landing_section(report: Report, data: BenchData) -> None:
    """Table 6.1's landings, where a folder also holds a landing sequence run (scenarios/thesis-landing.yaml)."""
    from .sequence import WHY_LANDING_DIFFERENT, landing_table, load_sequence_run

    found = [f for f in data.sources if (f / "sequence_summary.csv").exists() and (f / "sequences.parquet").exists()]
    tables = []
    for f in found:
        frames, summary = load_sequence_run(f)
        tables.append(landing_table(f, frames, summary))
    t = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()
    report.section("Table 6.1: landings as image sequences", "Thesis: 15 landings on the moving model deck in "
                   "the Table 6.1 wave conditions, the UKF on the onboard camera and IMU. Here: the same "
                   "estimator on rendered tau-guided descents to touchdown (scenarios/thesis-landing.yaml). "
                   + WHY_LANDING_DIFFERENT)
    if t.empty:
        report.note_missing("no landing sequence run in these folders (sequence_summary.csv with Table 6.1 rows): "
                            "the landings are not compared; run scenarios/thesis-landing.yaml into the folder")
        return
    report.table("landings", t, "One row per rendered landing of a Table 6.1 condition beside the thesis's landings "
                                "made of those tried (reports/sequence.py landing_table: lock, dropouts, loss of "
                                "lock near touchdown, errors along the descent and at touchdown, the handover from "
                                f"the outer tag to the inner ones). Measured on {', '.join(str(f) for f in found)}.")


def build_thesis_report(data: BenchData) -> Report:
    """The thesis-reproduction report."""
    report = Report("thesis", "Thesis reproduction (Nicholson 2022)")
    fill_meta(report, data)
    report.footer = f"{plain_text(__doc__.strip())}\n\n{report.footer}"
    prov = provenance(data)
    verdicts = []

    frames, which = _thesis_frames(data)
    report.section("Pose accuracy within 5 m",
                   f"Thesis: pose error under {100 * THESIS_TRANS_ERR_M:.0f} cm and {THESIS_ROT_ERR_DEG:g} degrees from "
                   f"distances under {THESIS_RANGE_M:g} m (flight tests against motion capture). Here: {which}.")
    acc = accuracy_within(data, frames)
    if acc.empty:
        report.note_missing("pose rows of frames with the marker within 5 m: the accuracy claim cannot be checked")
    else:
        method = "largest_tag" if "largest_tag" in set(acc["pose_method"]) else acc["pose_method"].iloc[0]
        a = acc[acc["pose_method"] == method].iloc[0]
        state = a["bound_verdict"]
        ok = {"within (decided)": True, "not within (decided)": False}.get(state)
        rule = f"{method}, the thesis's largest-tag rule" + ("" if method == "largest_tag" else " not in the data")
        if a["poses"] == 0:
            verdicts.append((False, f"pose within 5 m ({rule}): no pose produced (recall {100 * a['recall']:.0f} %)"))
        else:
            verdicts.append((ok, f"pose within 5 m ({rule}): 95th percentile "
                                 f"{stats.interval_text(a['trans_err_p95_m'], a['trans_err_p95_m_lo'], a['trans_err_p95_m_hi'], scale=100, unit=' cm')} "
                                 f"and {stats.interval_text(a['rot_err_p95_deg'], a['rot_err_p95_deg_lo'], a['rot_err_p95_deg_hi'], unit='°')} "
                                 f"over {int(a['poses'])} poses: {state} against 23 cm and 5°"))
        report.table("accuracy_within_5m", acc,
                     f"Frames with the marker at ranges up to {THESIS_RANGE_M:g} m (the thesis: 'less than 5 m'); "
                     f"pose error of T_cam_array against the rendered ground truth, per pose method, over frames where a pose was produced; bound "
                     f"columns: 95th percentile / maximum under {100 * THESIS_TRANS_ERR_M:.0f} cm and "
                     f"{THESIS_ROT_ERR_DEG:g}°. Measured on {provenance(data, frames)}.")
        joined = measure.poses_with_conditions(data.poses, frames, None)
        joined = joined[joined["pose_ok"]]
        joined["range_bin_m"] = measure.range_bins(joined["range_m"])
        pose_stats = measure.pose_error_stats(joined, ["pose_method", "range_bin_m"])
        if not pose_stats.empty:
            _pose_figure(report, pose_stats, provenance(data, frames))

    report.section("Frame rate against 48 Hz",
                   "Thesis: the 24-inch array detected and localized at 48 Hz at 640x480 on the JeVois A33 "
                   "(quad-core Cortex-A7).")
    fps = pd.to_numeric(frames["emulated_fps"], errors="coerce")
    fps = fps[np.isfinite(fps)]
    if fps.empty:
        report.note_missing("emulated A33 cost (emulated_fps is NaN): the 48 Hz claim cannot be checked")
    else:
        rates = measure.frame_rates(frames, ["config_id", "width_px", "height_px"])
        rates = numeric_targets(measure.candidates(frames)[["config_id", "label"]].merge(rates, on="config_id"))
        rates["thesis_rate_hz"] = THESIS_RATE_HZ
        rates["ratio_to_thesis"] = rates["emulated_fps_median"] / THESIS_RATE_HZ
        verdicts.append(rate_verdict(frames))
        report.paragraph(frame_rate_basis(frames))
        report.table("frame_rate", rates,
                     f"Median over frames of 1 / emulated JeVois A33 detection time with its 95 % bootstrap interval, "
                     f"5th percentile and worst frame, and frames with and without the array detected apart, {which}. "
                     f"{frame_rate_basis(frames)} Measured on {provenance(data, frames)}.",
                     shown=[c for c in rates.columns if c != "config_id"])

    report.section("Table 3.1: false-positive rate against bits corrected")
    t31, why = table_3_1()
    if t31 is None:
        report.note_missing(why)
    else:
        n_match = int(t31["matches_to_rounding"].eq(True).sum())
        n_cells = int(t31["matches_to_rounding"].notna().sum())
        verdicts.append((True, f"Table 3.1: theory matches {n_match} of {n_cells} printed cells to their rounding"))
        report.table("table_3_1", t31,
                     "Printed: the thesis's Table 3.1 (percent). Theory: n * sum_{i<=k} C(nbits, i) / 2^nbits "
                     "(deckmark.families.theory; the thesis's formula, no factor for rotations) and the same times 4 "
                     "(the detector tries four rotations; union bound). Rounding: the theory rounded to the decimals "
                     "the thesis printed; the 48h12 k = 0 cell prints 0.0000001 % for 1.5e-8 % (rounded up, not to "
                     "its 7 decimals). Flagged: a printed cell that is not the theory rounded.",
                     flag_column="flag", digits={"printed_pct": 8, "theory_pct": 6, "theory_4_rotations_pct": 6})
        measured = measured_false_positives(data)
        if measured.empty:
            report.note_missing("frames without the marker: false-positive rates were not measured")
        else:
            report.table("false_positives_measured", measured,
                         "False detections per candidate quad (quads_found) on frames rendered without the marker, "
                         "percent, per family as the bench ran it (a subset such as tagCustom48h12[0-3] holds fewer "
                         "codes, so its theory is lower) and bits corrected, beside the theory for the codes it holds; "
                         "*_lo, *_hi: the 95 % Clopper-Pearson interval (a zero count gives only an upper bound); "
                         "theory_vs_measured: where the 4-rotation theory lies against that interval. "
                         f"Measured on {provenance(data, data.negatives)}.",
                         digits={"theory_pct": 6, "theory_4_rotations_pct": 6, "measured_pct_per_quad": 4,
                                 "measured_pct_per_quad_lo": 4, "measured_pct_per_quad_hi": 4})
        with style.figure() as (fig, ax):
            ax = ax[0, 0]
            for i, (fam, g) in enumerate(t31.groupby("family")):
                ax.semilogy(g["bits_corrected"], g["theory_pct"], marker="o", color=style.colour(i), label=f"{fam} theory")
                ax.semilogy(g["bits_corrected"], g["printed_pct"], marker="x", ls="none", color="black",
                            label="thesis Table 3.1" if i == 0 else None)
            if not measured.empty:
                meas = measured[measured["measured_pct_per_quad"] > 0]
                for j, (fam, g) in enumerate(meas.groupby("family")):
                    ax.semilogy(g["bits_corrected"], g["measured_pct_per_quad"], marker="s", ls="--",
                                color=style.colour(j + 2), label=f"{fam} measured per quad")
            ax.set_xlabel("bits corrected (maximum Hamming distance)")
            ax.set_ylabel("false-positive rate (percent)")
            ax.legend(fontsize=7)
            report.figure("table_3_1", fig, "Theoretical false-positive rate (lines), the thesis's printed Table 3.1 "
                                            "(crosses) and the measured rate per candidate quad of each family as run, "
                                            "where any false detection occurred (squares). Measured on "
                                            f"{provenance(data, data.negatives) if len(data.negatives) else prov}.")

    report.section("Tables 5.1, 5.2 and 6.1: wave conditions and Froude scaling (N = 25.9)")
    wmo, waves, why = wave_tables()
    if waves is None:
        report.note_missing(why)
    else:
        flagged = waves[waves["flag"]]
        verdicts.append((flagged.empty, f"wave tables: {len(flagged)} of {len(waves)} printed scaled rows do not follow "
                                        f"from Froude scaling ({', '.join(f'Table {t} row {r}' for t, r in zip(flagged['table'], flagged['row'])) or 'none'})"))
        report.table("table_5_1", wmo, "Thesis Table 5.1 (WMO code 3700) as printed, with the amplitudes a 1:25.9 "
                                       "model basin must make (amplitude / N).")
        report.table("tables_5_2_6_1", waves,
                     "Thesis Tables 5.2 and 6.1: printed model-scale waves and their printed full-scale values, "
                     "against Froude scaling (amplitude x N, frequency / sqrt(N), N = 25.9, eqs. 5.5-5.6). "
                     "*_off_last_digits: how far the printed value is from the computed one, in units of its last "
                     "printed digit (3 significant figures for frequencies, 2 for amplitudes); rows over 1.5 are "
                     "flagged. Table 6.1 prints its frequency column with the unit 'm'; it is Hz.",
                     flag_column="flag")

    _table_5_3_section(report, data)
    _landing_section(report, data)

    if data.frames["sea_state"].max() >= 0:
        report.section("Detection by sea state")
        pos = data.positives
        by = pos.groupby("sea_state")["array_detected"].agg(frames="size", detected="sum").reset_index()
        by["sea_state"] = by["sea_state"].map(lambda code: "none (no waves)" if code < 0 else f"WMO {code}")
        by = stats.with_rate_interval(by, "detected", "frames", "recall")
        report.table("recall_by_sea_state", by, f"Recall per WMO sea state of the rendered deck motion, with 95 % "
                                                f"Clopper-Pearson intervals. Measured on {prov}.")

    checks = [v for v in verdicts if not v[1].startswith("Table 3.1") and not v[1].startswith("wave")]
    if not verdicts:
        report.answer("Nothing in this data can be compared with the thesis.", ok=False)
    else:
        passed = sum(ok is True for ok, _ in checks)
        open_ = sum(ok is None for ok, _ in checks)
        head = (f"{passed} of {len(checks)} measured claims reproduced" if checks else
                "no measured claim could be checked")
        if open_:
            head += f", {open_} not decided"
        report.answer(f"{head}: " + "; ".join(text for _, text in verdicts) + ".",
                      ok=bool(checks) and passed == len(checks))
    return report
