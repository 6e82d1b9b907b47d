"""Parameter-sweep report: Pareto front, budget, recommendation and per-parameter effects from the data."""

from __future__ import annotations

import pandas as pd
import scipy.stats
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reports_fixture as fx
from deckmark.reports import measure
from deckmark.reports.load import load_results
from deckmark.reports.sweep import build_sweep_report


def _sweep(tmp_path, budget_hz=48.0, **kw):
    tables = fx.make_tables(layouts={"rec48h12": fx.LAYOUTS["rec48h12"]}, configs=fx.sweep_configs(), **kw)
    folder = fx.write_folder(tmp_path / "run", tables)
    data = load_results(folder)
    report = build_sweep_report(data, budget_hz=budget_hz)
    path = report.write(tmp_path / "out" / "sweep.html")
    return folder, report, fx.check_page(report, path), path


def test_sweep_report_numbers_come_from_the_frames(tmp_path):
    folder, report, page, path = _sweep(tmp_path)
    assert {"recall_vs_fps", "pose_error_vs_fps"} <= set(report.figures)
    # one small plot per parameter that the sweep varies, and only those
    assert {n for n in report.figures if n.startswith("effect_")} == {
        "effect_quad_decimate", "effect_refine_edges", "effect_bits_corrected"}
    frames = pd.read_parquet(folder / "frames.parquet")
    pos = frames[~frames["is_negative"]]
    recall = pos.groupby("config_id")["array_detected"].mean()
    fps = frames.groupby("config_id")["emulated_fps"].median()
    table = pd.read_csv(report.csv_path(path, "configurations"))
    assert len(table) == frames["config_id"].nunique() == 12
    for _, row in table.iterrows():
        assert row["recall"] == pytest.approx(recall[row["config_id"]])
        assert row["emulated_fps_median"] == pytest.approx(fps[row["config_id"]])
    # the recommendation: the highest recall among configurations that meet the budget
    ok = table[table["emulated_fps_median"] >= 48.0]
    best = table.iloc[0]
    assert best["recall"] == ok["recall"].max()
    assert f"{100 * best['recall']:.3g} [{100 * best['recall_lo']:.3g}, {100 * best['recall_hi']:.3g}] %" in page.answer
    # the runner-up comparison is in the answer, decided or not
    assert "Over the runner-up, " in page.answer
    # Pareto flags against a brute-force check
    for i, row in table.iterrows():
        dominated = ((table["recall"] >= row["recall"]) & (table["emulated_fps_median"] >= row["emulated_fps_median"])
                     & ((table["recall"] > row["recall"]) | (table["emulated_fps_median"] > row["emulated_fps_median"])))
        assert bool(row["pareto_recall"]) == (not dominated.any())


def test_budget_moves_the_recommendation(tmp_path):
    _, low, _, _ = _sweep(tmp_path / "a", budget_hz=48.0)
    _, high, page, _ = _sweep(tmp_path / "b", budget_hz=120.0)
    assert low.tables["configurations"].iloc[0]["quad_decimate"] == 1.0
    best = high.tables["configurations"].iloc[0]
    assert best["emulated_fps_median"] >= 120.0 and best["quad_decimate"] == 2.0
    _, none, page, _ = _sweep(tmp_path / "c", budget_hz=1000.0)
    assert page.answer.startswith("No configuration meets 1000 Hz")


def test_effect_alone_is_one_at_a_time(tmp_path):
    _, report, _, _ = _sweep(tmp_path)
    effects = report.tables["parameter_effects"]
    best = report.tables["configurations"].iloc[0]
    dec = effects[effects["parameter"] == "quad_decimate"]
    assert (dec["read_as"] == "alone").all() and (dec["configurations"] == 1).all()
    table = report.tables["configurations"]
    for _, e in dec.iterrows():
        match = table[(table["quad_decimate"].astype(str) == e["value"])
                      & (table["refine_edges"] == best["refine_edges"])
                      & (table["bits_corrected"] == best["bits_corrected"])]
        assert e["recall"] == pytest.approx(match["recall"].iloc[0])


def test_no_emulated_cost_gives_a_report(tmp_path):
    _, report, page, _ = _sweep(tmp_path, emulated=False)
    assert any("emulated A33 cost" in m for m in page.missing)
    assert "recall_vs_fps" not in report.figures


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1), st.floats(1, 100)), min_size=1, max_size=12))
def test_pareto_front_matches_brute_force(points):
    t = pd.DataFrame(points, columns=["a", "b"])
    front = measure.pareto_front(t, ["a"], ["b"])
    for i, (a, b) in enumerate(points):
        dominated = any(a2 >= a and b2 <= b and (a2 > a or b2 < b) for a2, b2 in points)
        assert bool(front.iloc[i]) == (not dominated)
    assert front.any()


def test_fits_budget_fraction_counts_emulated_frames_only():
    # 2 of 4 frames emulated, both within the budget: the fraction is 1, not 2/4 (load_results
    # reads the other frames' missing verdict as False)
    nan = float("nan")
    frames = pd.DataFrame({"config_id": ["a"] * 4, "emulated_fps": [50.0, 60.0, nan, nan],
                           "fits_budget": [True, True, False, False], "host_time_s": [0.01, 0.02, 0.03, 0.04]})
    rates = measure.frame_rates(frames).set_index("config_id").loc["a"]
    assert rates["emulated_frames"] == 2 and rates["emulated_fps_median"] == 55.0
    assert rates["fits_budget_fraction"] == 1.0 and rates["host_time_median_s"] == pytest.approx(0.025)
    # 2 of 2: the exact interval's lower end, from scipy (0.025 ** (1 / 2))
    ref = scipy.stats.binomtest(2, 2).proportion_ci(method="exact")
    assert rates["fits_budget_fraction_lo"] == pytest.approx(ref.low) and rates["fits_budget_fraction_hi"] == 1.0
    assert rates["emulated_fps_worst"] == 50.0 and 50.0 <= rates["emulated_fps_median_lo"] <= 55.0
    frames["fits_budget"] = pd.array([True, False, None, None], dtype="boolean")  # as the bench writes it
    assert measure.frame_rates(frames)["fits_budget_fraction"].iloc[0] == 0.5
