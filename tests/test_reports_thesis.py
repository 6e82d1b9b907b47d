"""Thesis-reproduction report: Table 3.1, the wave tables, accuracy within 5 m and 48 Hz."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import reports_fixture as fx
from deckmark.families.theory import false_positive_rate
from deckmark.reports.load import load_results
from deckmark.reports.thesis import build_thesis_report, wave_tables


def _thesis(tmp_path, **kw):
    folder = fx.write_folder(tmp_path / "run", fx.make_tables(**kw))
    report = build_thesis_report(load_results(folder))
    path = report.write(tmp_path / "out" / "thesis.html")
    return folder, report, fx.check_page(report, path), path


def test_table_3_1_against_theory_and_measurement(tmp_path):
    folder, report, page, path = _thesis(tmp_path)
    t = pd.read_csv(report.csv_path(path, "table_3_1"))
    assert len(t) == 14
    for _, row in t.iterrows():
        nbits, ncodes = {"tagCustom48h12": (48, 42211), "tagCustom24h13": (24, 2)}[row["family"]]
        assert row["theory_pct"] == pytest.approx(100 * false_positive_rate(nbits, ncodes, int(row["bits_corrected"])))
    # Thesis Table 3.1 (line ~556): every printed cell is the theory rounded to its decimals but the
    # 48h12 k = 0 cell, 0.0000001 % for 1.5e-8 % (ARCHITECTURE.md, "rounded up").
    off = t[t["matches_to_rounding"] == False]  # noqa: E712
    assert list(zip(off["family"], off["bits_corrected"])) == [("tagCustom48h12", 0)]
    # measured: false detections per quad on the negative frames, recomputed
    frames = pd.read_parquet(folder / "frames.parquet")
    m = pd.read_csv(report.csv_path(path, "false_positives_measured"))
    for _, row in m.iterrows():
        neg = frames[frames["is_negative"] & (frames["family"] == row["family"])
                     & (frames["bits_corrected"] == row["bits_corrected"])]
        assert row["measured_pct_per_quad"] == pytest.approx(100 * neg["false_positives"].sum()
                                                             / neg["quads_found"].sum())
    # an OpenCV dictionary has no AprilTag theory; the AprilTag families do
    assert m.set_index("family")["theory_pct"].isna().to_dict() == {
        "DICT_4X4_50": True, "tag36h11": False, "tagCustom24h13": False, "tagCustom48h12": False}


def test_thesis_family_subset_is_the_thesis_setup(tmp_path):
    # the thesis kept 4 of 42,211 codes (scenarios/thesis-hover.yaml: tagCustom48h12[0-3])
    layouts = {"thesis-48h12": dict(fx.LAYOUTS["rec48h12"], family="tagCustom48h12[0-3]")}
    folder, report, page, path = _thesis(tmp_path, layouts=layouts)
    assert "tagCustom48h12 with bits_corrected = 2 (the thesis's set-up)" in page.tables["frame_rate"]["caption"]
    assert len(report.tables["accuracy_within_5m"]) == 2
    m = report.tables["false_positives_measured"].iloc[0]
    assert m["ncodes"] == 4
    assert m["theory_pct"] == pytest.approx(100 * false_positive_rate(48, 4, 2))


def test_wave_tables_flag_rows_that_do_not_follow():
    wmo, waves, why = wave_tables()
    assert why is None and len(wmo) == 10
    flagged = waves[waves["flag"]]
    # Table 5.2 row 1: 0.660 Hz / sqrt(25.9) = 0.130 Hz, printed 0.100 Hz (ARCHITECTURE.md).
    # Table 6.1 row 4: 0.250 Hz / sqrt(25.9) = 0.0491 Hz, printed 0.0497 Hz (computed here:
    # 0.25 / 5.0892 = 0.049124, six units off in the printed last digit).
    assert list(zip(flagged["table"], flagged["row"])) == [("5.2", 1), ("6.1", 4)]
    r = waves[(waves["table"] == "5.2") & (waves["row"] == 2)].iloc[0]
    assert r["froude_frequency_hz"] == pytest.approx(0.5 / math.sqrt(25.9))
    assert r["froude_amplitude_m"] == pytest.approx(0.12 * 25.9)
    # the thesis's landing in "a scaled sea state of five" (Table 6.1 last row, 0.15 m -> 3.9 m)
    last = waves[(waves["table"] == "6.1") & (waves["row"] == 6)].iloc[0]
    assert last["sea_state_of_scaled"] == 5


def test_accuracy_and_rate_verdicts_follow_the_data(tmp_path):
    # 20 frames a range and a pose error well inside 23 cm: enough for the intervals to decide both claims
    good = {k: dict(v) for k, v in fx.LAYOUTS.items()}
    good["rec48h12"].update(pose_k=0.002)
    # (no frames at 5 m, where the fixture's largest-tag rotation error reaches 5.25 degrees)
    folder, report, page, path = _thesis(tmp_path / "a", layouts=good, frames_per_range=20,
                                         ranges_m=(0.3, 0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0))
    acc = pd.read_csv(report.csv_path(path, "accuracy_within_5m")).set_index("pose_method")
    poses = pd.read_parquet(folder / "poses.parquet")
    frames = pd.read_parquet(folder / "frames.parquet")
    thesis_frames = frames[(frames["family"] == "tagCustom48h12") & (frames["bits_corrected"] == 2)
                           & ~frames["is_negative"] & (frames["range_m"] <= 5.0)]
    p = poses.merge(thesis_frames[["frame_id", "config_id"]], on=["frame_id", "config_id"])
    p = p[p["pose_ok"] & (p["pose_method"] == "largest_tag")]
    assert acc.loc["largest_tag", "trans_err_p95_m"] == pytest.approx(np.percentile(p["trans_err_m"], 95))
    assert acc.loc["largest_tag", "rot_err_max_deg"] == pytest.approx(p["rot_err_deg"].max())
    assert page.answer.startswith("2 of 2 measured claims reproduced")
    a = acc.loc["largest_tag"]
    assert (f"95th percentile {100 * a['trans_err_p95_m']:.3g} [{100 * a['trans_err_p95_m_lo']:.3g}, "
            f"{100 * a['trans_err_p95_m_hi']:.3g}] cm") in page.answer
    assert a["bound_verdict"] == "within (decided)" and a["trans_err_p95_m_hi"] < 0.23
    # the rate verdict states its n, its interval, the IPC it uses and the IPC the thesis implies
    assert "≥ 48 Hz (decided)" in page.answer and "the verdict uses IPC" in page.answer
    assert "implies an IPC of" in page.answer
    rate = pd.read_csv(report.csv_path(path, "frame_rate"))
    assert rate["emulated_fps_median"].iloc[0] == pytest.approx(
        frames[(frames["family"] == "tagCustom48h12")]["emulated_fps"].median())

    # a worse pose and a slower detector: both claims fail, and the page says so
    layouts = {k: dict(v) for k, v in fx.LAYOUTS.items()}
    layouts["rec48h12"].update(pose_k=0.02, fps_base=30.0)
    _, r2, p2, _ = _thesis(tmp_path / "b", layouts=layouts, frames_per_range=20)
    assert p2.answer.startswith("0 of 2 measured claims reproduced")
    assert "not within (decided) against 23 cm" in p2.answer and "< 48 Hz (decided)" in p2.answer

    # few frames: 7 poses within 5 m decide nothing, and the answer says so
    _, r3, p3, _ = _thesis(tmp_path / "c", frames_per_range=1, negatives=0)
    assert ", 2 not decided" in p3.answer.split(":")[0]
    assert "not decided against 23 cm" in p3.answer and "fewer than 10" in p3.answer


def test_thesis_report_without_poses_or_cost(tmp_path):
    folder = fx.write_folder(tmp_path / "run", fx.make_tables(emulated=False, negatives=0))
    (folder / "poses.parquet").unlink()
    report = build_thesis_report(load_results(folder))
    page = fx.check_page(report, report.write(tmp_path / "t.html"))
    text = " ".join(page.missing)
    assert "accuracy claim" in text and "48 Hz claim" in text and "false-positive" in text
    assert page.answer.startswith("no measured claim could be checked")
