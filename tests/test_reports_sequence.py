"""The sequence report: Table 5.3 beside ours, timelines, from a tiny rendered run."""

from __future__ import annotations

import pandas as pd
import pytest
import yaml

from deckmark.bench.sequence.run import run_sequences
from deckmark.render.seastate import THESIS_TABLE_5_2
from deckmark.reports.sequence import THESIS_TABLE_5_3, build_sequence_report, table_5_3
from test_sequence_run import TINY


def test_table_5_3_rows_are_table_5_2s_conditions():
    # Thesis Table 5.3 lists the hovers by wave amplitude in Table 5.2's order
    assert list(THESIS_TABLE_5_3["amplitude_m"]) == [c.amplitude_m for c in THESIS_TABLE_5_2]
    assert THESIS_TABLE_5_3.loc[5, "thesis_pos_err_mean_m"] == pytest.approx(0.234)   # the 0.22 m irregular row


def test_report_from_a_tiny_run(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump({**TINY, "trajectory": {**TINY["trajectory"], "duration_s": 0.25}}))
    run_sequences(path, tmp_path / "run")
    summary = pd.read_csv(tmp_path / "run" / "sequence_summary.csv")
    t = table_5_3(summary)
    assert list(t["condition"]) == ["5.2:2"]
    assert t.loc[0, "thesis_pos_err_mean_m"] == pytest.approx(0.147)     # Table 5.3, 0.12 m row
    assert t.loc[0, "pos_err_mean_m"] == pytest.approx(summary.loc[0, "filt_pos_err_m_mean"])
    assert t.loc[0, "pos_err_mean_m_lo"] <= t.loc[0, "pos_err_mean_m"] <= t.loc[0, "pos_err_mean_m_hi"]
    report = build_sequence_report(tmp_path / "run")
    assert "table_5_3" in report.tables and "timeline_tiny-sequence_5_2-2" in report.figures
    assert "n = 3 frames" in report.figures["timeline_tiny-sequence_5_2-2"] and "error_vs_range" in report.figures
    assert "key_frames" in report.figures
    out = report.write(tmp_path / "seq.html")
    assert out.exists() and (tmp_path / "seq.table_5_3.csv").exists()


def test_thesis_report_gains_table_5_3_from_a_sequence_summary(tmp_path):
    import reports_fixture as fx
    from deckmark.reports.load import load_results
    from deckmark.reports.thesis import build_thesis_report

    folder = fx.write_folder(tmp_path / "run", fx.make_tables(emulated=False, negatives=0))
    report = build_thesis_report(load_results(folder))
    assert "table_5_3" not in report.tables and any("Table 5.3" in m for m in report.missing)
    assert "landings" not in report.tables and any("landing sequence" in m for m in report.missing)
    row = {"condition": "5.2:4", "frames": 181, "frame_rate_hz": 6.0, "filt_pos_err_m_n": 181}
    for col, v in (("filt_pos_err_m_mean", 0.02), ("filt_pos_err_m_std", 0.005), ("filt_rot_err_deg_mean", 0.4),
                   ("filt_rot_err_deg_std", 0.1)):
        row.update({col: v, f"{col}_lo": 0.9 * v, f"{col}_hi": 1.1 * v})
    pd.DataFrame([row]).to_csv(folder / "sequence_summary.csv", index=False)
    report = build_thesis_report(load_results(folder))
    t = report.tables["table_5_3"]
    # Table 5.3's 0.24 m row: 0.113 m and 3.137 degrees
    assert list(t["condition"]) == ["5.2:4"] and t.loc[0, "thesis_pos_err_mean_m"] == pytest.approx(0.113)
    assert t.loc[0, "rot_ratio_to_thesis"] == pytest.approx(0.4 / 3.137)
    # and the landing comparison, once the folder holds a landing run too
    from deckmark.bench.sequence.metrics import sequence_summary
    frames, _ = _landing_frames(folder, ["0", "0,1", "1", ""], [[0, 1, 2]] * 3 + [[]], [True, True, True, False])
    land = {"sequence": "landing", "condition": "6.1:5", "frame_rate_hz": 2.0, **sequence_summary(frames)}
    pd.DataFrame([row, land]).to_csv(folder / "sequence_summary.csv", index=False)
    frames.to_parquet(folder / "sequences.parquet")
    report = build_thesis_report(load_results(folder))
    assert list(report.tables["landings"]["condition"]) == ["6.1:5"]
    assert report.tables["landings"].loc[0, "handover_s"] == pytest.approx(1.0)      # frame 2: tag 1 alone
    assert list(report.tables["table_5_3"]["condition"]) == ["5.2:4"]


def _landing_frames(tmp_path, detected: list[str], in_view: list[list[int]], updated: list[bool]):
    """A Table 6.1 landing's per-frame table and its truth records (frames/<id>.json), written as a run writes them."""
    import json
    import numpy as np

    (tmp_path / "frames").mkdir(exist_ok=True)
    n = len(detected)
    rows = []
    for i in range(n):
        fid = f"f{i:03d}"
        # a recursive array: id 0 the outer tag (level 0), ids 1 and 2 nested inside it
        tags = [{"id": k, "level": k, "corners_in_image": [k in in_view[i]] * 4} for k in (0, 1, 2)]
        (tmp_path / "frames" / f"{fid}.json").write_text(json.dumps({"tags": tags}))
        rows.append({"sequence": "landing", "condition": "6.1:5", "frame_id": fid, "t_s": 0.5 * i,
                     "range_m": 3.0 - 0.3 * i, "ids_detected": detected[i], "detected": detected[i] != "",
                     "updated": updated[i], "filt_pos_err_m": 0.01 * (i + 1), "raw_pos_err_m": 0.01,
                     "filt_rot_err_deg": 0.1 * i, "raw_rot_err_deg": 0.2, "sigma_pos_m": 0.02 * (i + 1),
                     "locked": True, "resets": 0, "false_positives": 0, "nees": 12.0, "sigma_rot_deg": 0.5,
                     "filt_vel_err_mps": 0.01, "tags_detected": len(detected[i].split(",")) if detected[i] else 0,
                     "amplitude_m": 0.10,
                     "frame_index": i})
    return pd.DataFrame(rows).astype({"range_m": float}), np.arange(n)


def test_landing_table_finds_lock_handover_and_touchdown(tmp_path):
    from deckmark.bench.sequence.metrics import sequence_summary
    from deckmark.reports.sequence import landing_error_by_range, landing_table

    # outer alone (frames 0-2), outer with an inner tag (3), inner tags only (4-6), nothing (7-9)
    detected = ["0", "0", "0", "0,1", "1", "1,2", "2", "", "", ""]
    in_view = [[0, 1, 2]] * 4 + [[1, 2]] * 3 + [[]] * 3
    updated = [d != "" for d in detected]
    frames, _ = _landing_frames(tmp_path, detected, in_view, updated)
    summary = pd.DataFrame([{"sequence": "landing", "condition": "6.1:5", "frame_rate_hz": 2.0,
                             **sequence_summary(frames)}])
    t = landing_table(tmp_path, frames, summary)
    assert len(t) == 1
    r = t.iloc[0]
    assert r["thesis_landings"] == "2 of 2"                            # Table 6.1 row 5: 2 (2)
    assert r["outer_last_detected_s"] == pytest.approx(1.5) and r["outer_last_detected_range_m"] == pytest.approx(2.1)
    assert r["inner_first_detected_s"] == pytest.approx(1.5)
    assert r["handover_s"] == pytest.approx(2.0) and r["handover_range_m"] == pytest.approx(1.8)
    assert r["outer_in_view_until_s"] == pytest.approx(1.5) and r["any_tag_in_view_until_s"] == pytest.approx(3.0)
    # the last update at frame 6 (3.0 s), 1.5 s before the end: lost near touchdown
    assert bool(r["lost_near_touchdown"]) and r["last_update_before_end_s"] == pytest.approx(1.5)
    assert r["range_at_last_update_m"] == pytest.approx(1.2)
    assert r["touchdown_filt_pos_err_m"] == pytest.approx(0.10) and r["touchdown_range_m"] == pytest.approx(0.3)
    assert r["time_to_first_lock_s"] == 0.0 and r["dropouts"] == 1
    by = landing_error_by_range(frames)
    # ranges 3.0 .. 0.3 in 0.3 m steps: over 2 m 3.0-2.1 (4 frames), 1-2 m 1.8-1.2 (3), 0.5-1 m 0.9, 0.6 (2), 0.3
    assert dict(zip(by["range_band"], by["frames"])) == {"over 2 m": 4, "1-2 m": 3, "0.5-1 m": 2, "0-0.5 m": 1}
    # a hover run has no landing rows
    assert landing_table(tmp_path, frames, summary.assign(condition="5.2:1")).empty
    # the sequence report and the thesis report show it from a run folder
    from deckmark.reports.sequence import build_sequence_report
    frames.to_parquet(tmp_path / "sequences.parquet")
    summary.to_csv(tmp_path / "sequence_summary.csv", index=False)
    report = build_sequence_report(tmp_path)
    assert report.tables["landings"].loc[0, "handover_s"] == pytest.approx(2.0)
    assert "landing_error_by_range" in report.tables and "landing_error_vs_time_to_touchdown" in report.figures
