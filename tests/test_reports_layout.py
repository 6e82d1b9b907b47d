"""Layout-selection report: rendered from the fixture, every number traced back to the tables."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import reports_fixture as fx
from deckmark.reports.layout import build_layout_report
from deckmark.reports.load import load_results


@pytest.fixture()
def folder(tmp_path):
    # 12 frames a range bin: above the 10 that a verdict needs (deckmark.stats.MIN_FRAMES)
    return fx.write_folder(tmp_path / "run", fx.make_tables(frames_per_range=12))


def _report(folder, tmp_path, **kw):
    data = load_results(folder)
    report = build_layout_report(data, **kw)
    path = report.write(tmp_path / "out" / "layout.html")
    return data, report, fx.check_page(report, path), path


def test_every_plot_and_table_present_and_from_data(folder, tmp_path):
    data, report, page, path = _report(folder, tmp_path)
    assert set(report.figures) == {"recall_vs_range", "pose_error_vs_range", "frame_rate"}
    assert set(report.tables) == {"ranking", "recall_vs_range", "pose_error_vs_range", "false_positives"}
    assert not page.missing

    # recompute recall per (layout, range) straight from frames.parquet
    frames = pd.read_parquet(folder / "frames.parquet")
    pos = frames[~frames["is_negative"]]
    expect = pos.assign(r=pos["range_m"].round(6)).groupby(["layout", "r"])["array_detected"].mean()
    curve = pd.read_csv(report.csv_path(path, "recall_vs_range"))
    for _, row in curve.iterrows():
        assert row["recall"] == pytest.approx(expect[(row["label"], row["range_bin_m"])])

    # pose error p95 in the envelope, false positives per negative frame, median frame rate
    poses = pd.read_parquet(folder / "poses.parquet")
    joint = poses[(poses["pose_method"] == "joint") & poses["pose_ok"]].merge(
        pos[["frame_id", "config_id", "range_m"]], on=["frame_id", "config_id"])
    joint = joint[joint["range_m"].round(6).between(1.0, 5.0)]
    ranking = pd.read_csv(report.csv_path(path, "ranking")).set_index("label")
    for name, g in joint.groupby("layout"):
        assert ranking.loc[name, "trans_err_p95_m"] == pytest.approx(np.percentile(g["trans_err_m"], 95))
        assert ranking.loc[name, "rot_err_median_deg"] == pytest.approx(g["rot_err_deg"].median())
    neg = frames[frames["is_negative"]]
    for name, g in neg.groupby("layout"):
        assert ranking.loc[name, "fp_per_frame"] == pytest.approx(g["false_positives"].mean())
    for name, g in frames.groupby("layout"):
        assert ranking.loc[name, "emulated_fps_median"] == pytest.approx(g["emulated_fps"].median())
        det = g[g["array_detected"] & ~g["is_negative"]]["range_m"]
        assert ranking.loc[name, "max_detected_range_m"] == det.max()
        assert ranking.loc[name, "min_detected_range_m"] == det.min()


def test_recommendation_follows_the_data(tmp_path):
    # 95th-percentile error ranks qualifying layouts: rec48h12 has the smallest pose_k of those in budget
    base = fx.make_tables(frames_per_range=40)
    f1 = fx.write_folder(tmp_path / "a", base)
    _, r1, p1, _ = _report(f1, tmp_path / "a")
    first = r1.tables["ranking"].iloc[0]
    assert first["label"] == "rec48h12"
    assert f"{100 * first['trans_err_p95_m']:.1f} cm" in p1.answer
    assert f"{first['emulated_fps_median']:.0f} Hz" in p1.answer
    assert p1.answer.startswith("Recommended") and "decided:" in p1.answer and "not decided" not in p1.answer

    # make the 48h12 array too slow for the budget: the recommendation moves on, and says why
    layouts = {k: dict(v) for k, v in fx.LAYOUTS.items()}
    layouts["rec48h12"]["fps_base"] = 30.0
    f2 = fx.write_folder(tmp_path / "b", fx.make_tables(layouts=layouts, frames_per_range=40))
    _, r2, p2, _ = _report(f2, tmp_path / "b")
    assert r2.tables["ranking"].iloc[0]["label"] == "rec24h13"
    assert "rec24h13" in p2.answer.split("—")[0]
    row = r2.tables["ranking"].set_index("label").loc["rec48h12"]
    assert not row["qualifies"] and row["emulated_fps_median"] < 48.0

    # a range envelope nobody covers: no recommendation, the closest named, the verdict says it fails
    _, r3, p3, _ = _report(f1, tmp_path / "c", range_min_m=1.0, range_max_m=8.0)
    assert p3.answer.startswith("No layout meets")
    assert r3.tables["ranking"]["qualifies"].sum() == 0


@pytest.mark.parametrize("case", ["one_layout", "no_negatives", "no_emulation", "no_poses", "no_run_json"])
def test_degenerate_data_says_what_is_missing(tmp_path, case):
    kw = {}
    if case == "one_layout":
        kw["layouts"] = {"rec48h12": fx.LAYOUTS["rec48h12"]}
    if case == "no_negatives":
        kw["negatives"] = 0
    if case == "no_emulation":
        kw["emulated"] = False
    tables = fx.make_tables(**kw)
    folder = fx.write_folder(tmp_path / "run", tables, run=None if case == "no_run_json" else fx.RUN)
    if case == "no_poses":
        (folder / "poses.parquet").unlink()
    _, report, page, _ = _report(folder, tmp_path)
    words = {"one_layout": "only one layout", "no_negatives": "without the marker", "no_emulation": "emulated A33 cost",
             "no_poses": "poses.parquet", "no_run_json": "run.json"}[case]
    assert any(words in m for m in page.missing), page.missing
    if case == "no_emulation":
        assert "frame_rate" not in report.figures
    if case == "no_poses":
        assert "pose_error_vs_range" not in report.figures


def test_no_frames_with_marker(tmp_path):
    tables = fx.make_tables(ranges_m=())
    folder = fx.write_folder(tmp_path / "run", tables)
    _, report, page, _ = _report(folder, tmp_path)
    assert page.answer.startswith("No recommendation")


def test_several_configurations_per_layout(tmp_path):
    folder = fx.write_folder(tmp_path / "run", fx.make_tables(configs=fx.sweep_configs()[:4]))
    _, report, page, path = _report(folder, tmp_path)
    ranking, full = report.tables["ranking"], report.tables["all_configurations"]
    assert len(ranking) == 4 and ranking["layout"].is_unique
    assert len(full) == 16
    # each layout's row is its best-ranked configuration; its rank is among layouts (one rank on the page)
    assert list(ranking["rank"]) == [1, 2, 3, 4]
    for _, row in ranking.iterrows():
        same = full[full["layout"] == row["layout"]]
        assert row["config_id"] == same.loc[same["rank"].idxmin(), "config_id"]
    # the runner-up the verdict compares with is the second layout, not another configuration of the first
    assert f"for {ranking.iloc[1]['label']} (margin" in page.answer


def test_few_frames_per_bin_leave_the_pick_not_decided(tmp_path):
    folder = fx.write_folder(tmp_path / "run", fx.make_tables(frames_per_range=4))
    _, report, page, _ = _report(folder, tmp_path)
    assert page.answer.startswith("Not decided") and "rec48h12 leads" in page.answer
    assert "only 4 frames (fewer than 10)" in page.answer
    assert any("at least 10 frames in every envelope range bin" in m for m in page.missing)


def test_overlapping_intervals_leave_the_pick_not_decided_and_say_what_would_decide(tmp_path):
    layouts = {"a": dict(fx.LAYOUTS["rec48h12"]), "b": dict(fx.LAYOUTS["rec48h12"], pose_k=0.00402)}
    folder = fx.write_folder(tmp_path / "run", fx.make_tables(layouts=layouts, frames_per_range=40))
    _, report, page, _ = _report(folder, tmp_path)
    assert page.answer.startswith("Not decided") and "the 95 % intervals overlap" in page.answer
    assert "frames per candidate would separate them" in page.answer
    ranking = report.tables["ranking"].set_index("label")
    # the margin stated is the difference of the two points, in cm
    margin = 100 * (ranking.loc["b", "trans_err_p95_m"] - ranking.loc["a", "trans_err_p95_m"])
    assert f"(margin {margin:+.3g} cm)" in page.answer


def test_every_rate_interval_is_the_exact_binomial_one(folder, tmp_path):
    from scipy.stats import binomtest

    _, report, _, path = _report(folder, tmp_path)
    ranking = pd.read_csv(report.csv_path(path, "ranking"))
    for _, row in ranking.iterrows():
        n = int(row["envelope_frames"])
        k = int(round(row["envelope_recall"] * n))
        ci = binomtest(k, n).proportion_ci(method="exact")
        assert (row["envelope_recall_lo"], row["envelope_recall_hi"]) == pytest.approx((ci.low, ci.high))
    fp = pd.read_csv(report.csv_path(path, "false_positives"))
    for _, row in fp.iterrows():
        ci = binomtest(int(row["false_positives"]), int(row["quads"])).proportion_ci(method="exact")
        assert (row["fp_per_mquad_lo"], row["fp_per_mquad_hi"]) == pytest.approx((1e6 * ci.low, 1e6 * ci.high))
        ci = binomtest(int(row["fp_frames"]), int(row["negative_frames"])).proportion_ci(method="exact")
        assert (row["fp_frame_fraction_lo"], row["fp_frame_fraction_hi"]) == pytest.approx((ci.low, ci.high))
    curve = pd.read_csv(report.csv_path(path, "recall_vs_range"))
    for _, row in curve.iterrows():
        ci = binomtest(int(row["detected"]), int(row["frames"])).proportion_ci(method="exact")
        assert (row["recall_lo"], row["recall_hi"]) == pytest.approx((ci.low, ci.high))
        assert row["few_frames"] == (row["frames"] < 10)
    # bootstrap intervals hold their point estimate
    for col in ("trans_err_p95_m", "emulated_fps_median", "max_reliable_range_m"):
        assert (ranking[f"{col}_lo"] <= ranking[col] + 1e-12).all() and (ranking[col] <= ranking[f"{col}_hi"] + 1e-12).all()


def test_a_layout_the_arm_model_cannot_cost_is_not_costed_never_does_not_fit(tmp_path):
    from deckmark.reports.layout import layout_table

    tables = fx.make_tables(frames_per_range=12)
    frames = tables["frames"]
    aruco = frames["detector"] == "aruco"
    frames.loc[aruco, "emulated_fps"] = np.nan
    frames["fits_budget"] = frames["fits_budget"].astype("boolean")
    frames.loc[aruco, "fits_budget"] = pd.NA
    data = load_results(fx.write_folder(tmp_path / "run", tables))
    table, _ = layout_table(data, range_min_m=1.0, range_max_m=5.0, budget_hz=48.0)
    row = table.set_index("layout").loc["aruco_grid"]
    assert row["budget_state"] == "not costed"
    # it does not cover the envelope (too small), but the budget is not what rules it out
    assert row["qualifies"] == bool(row["covers_envelope"])
    assert set(table.loc[table["layout"] != "aruco_grid", "budget_state"]) <= {"meets", "fails", "open"}


@pytest.mark.parametrize("frames_per_range, head", [(4, "Not decided"), (12, "Recommended")])
def test_a_lone_layout_is_recommended_only_on_enough_frames(tmp_path, frames_per_range, head):
    tables = fx.make_tables(layouts={"rec48h12": fx.LAYOUTS["rec48h12"]}, frames_per_range=frames_per_range)
    _, report, page, _ = _report(fx.write_folder(tmp_path / "run", tables), tmp_path)
    assert page.answer.startswith(head)
    assert ("only 4 frames" in page.answer) == (frames_per_range == 4)
