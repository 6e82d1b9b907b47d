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
