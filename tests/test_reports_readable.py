"""What makes a report readable, each on the report it concerns: numbers without exponents,
intervals in one column, coinciding series apart, outliers that do not squash an axis, small
changes not drawn as steep lines."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import reports_fixture as fx
from deckmark.cli import main
from deckmark.errors import DeckmarkError
from deckmark.reports import style
from deckmark.reports.html import Report, cell_text, display_columns, format_value, unit_of
from deckmark.reports.layout import build_layout_report
from deckmark.reports.lens import build_lens_report
from deckmark.reports.load import load_results


def test_numbers_read_without_exponents_and_with_si_prefixes():
    assert style.number(2670.3) == "2670" and style.number(2670.3, unit="px") == "2670 px"
    assert style.number(0.0125) == "0.0125" and style.number(1.0) == "1" and style.number(0.0) == "0"
    assert style.number(3.69e-7) == "369 × 10⁻⁹" and style.number(12345.0) == "12.3 × 10³"
    assert style.number(4.67e9, unit="B") == "4.67 GB" and style.number(1.35e9, unit="Hz") == "1.35 GHz"
    assert style.number(9999.6) == "10 × 10³"  # the notation follows the rounded number
    assert style.number(float("nan")) == "—" and style.number(float("inf")) == "∞"
    for v in (2.67e3, 1e-9, 123456.0, 0.5, 7.3e12):
        assert "e+" not in style.number(v) and "e-" not in style.number(v)
    # a table cell: the unit from the column's name, written only where a prefix is needed
    assert unit_of("emulated_clock_hz") == "Hz" and unit_of("trans_err_p95_m_lo") == "m" and unit_of("poses") == ""
    assert format_value(1.35e9, 3, unit_of("emulated_clock_hz")) == "1.35 GHz"
    assert format_value(0.05, 3, "m") == "0.05" and format_value(10_005_467) == "10,005,467"


def test_an_interval_is_one_column_and_the_csv_keeps_three(tmp_path):
    frame = pd.DataFrame({"label": ["a"], "recall": [0.9], "recall_lo": [0.8], "recall_hi": [0.95], "frames": [20]})
    assert display_columns(frame, list(frame.columns)) == [("label", ["label"]),
                                                           ("recall [95 %]", ["recall", "recall_lo", "recall_hi"]),
                                                           ("frames", ["frames"])]
    assert cell_text([0.9, 0.8, 0.95], 3) == "0.9 [0.8, 0.95]" and cell_text([float("nan")] * 3, 3) == "—"
    report = Report("t", "t")
    report.table("x", frame, "caption", shown=["label", "recall", "recall_lo", "recall_hi"])
    page = report.write(tmp_path / "t.html")
    text = page.read_text()
    assert "recall [95 %]" in text and "0.9 [0.8, 0.95]" in text and ">frames<" not in text
    assert list(pd.read_csv(tmp_path / "t.x.csv").columns) == list(frame.columns)
    with pytest.raises(ValueError):
        report.table("y", frame, "caption", shown=["nope"])


def test_coinciding_series_are_drawn_apart():
    x = np.array([1.0, 2.0, 3.0, 5.0])
    shifted = [style.dodge(x, i, 4) for i in range(4)]
    offsets = [s[0] - x[0] for s in shifted]
    assert len({round(o, 9) for o in offsets}) == 4 and math.isclose(sum(offsets), 0.0, abs_tol=1e-12)
    assert max(offsets) - min(offsets) < 0.1 * (x.max() - x.min())  # small: the true x stays readable
    assert np.array_equal(style.dodge(x, 0, 1), x) and len({style.marker(i) for i in range(4)}) == 4


def test_an_outlier_is_marked_at_the_edge_and_steady_growth_is_not_clipped():
    with style.figure() as (_, axes):
        ax = axes[0, 0]
        errors = np.array([0.4, 1.0, 2.2, 4.5, 8.0, 12.0, 18.0, 23.0, 110.0])  # cm, one 110 cm outlier
        ax.plot(np.arange(9), errors)
        top = style.pose_axis(ax, errors, "clip")
        assert top is not None and 23.0 < top < 110.0 and ax.get_ylim()[1] == pytest.approx(top)
        style.mark_clipped(ax, [(8.0, 110.0, "k"), (2.0, 2.2, "k")], top, unit="cm")
        marks = [ln for ln in ax.get_lines() if ln.get_marker() == "^"]
        assert len(marks) == 1 and marks[0].get_ydata()[0] == pytest.approx(top)
        assert [t.get_text() for t in ax.texts] == ["110 cm"]
    with style.figure() as (_, axes):
        growth = 0.4 * np.arange(1, 9) ** 2  # a pose error growing as the square of the range: no outlier
        assert style.pose_axis(axes[0, 0], growth, "clip") is None
        style.pose_axis(axes[0, 0], growth, "log")
        assert axes[0, 0].get_yscale() == "log"
    with pytest.raises(DeckmarkError):
        style.check_pose_axis("squash")


def test_a_small_change_keeps_a_sane_span():
    with style.figure() as (_, axes):
        ax = axes[0, 0]
        rates = [50.000, 50.004]  # Hz: a 4 mHz difference
        ax.plot([0, 1], rates)
        style.keep_min_span(ax, rates, 10.0)
        lo, hi = ax.get_ylim()
        assert hi - lo >= 10.0 and lo < 50.0 < 50.004 < hi


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    tables = fx.make_tables(layouts={k: fx.LAYOUTS[k] for k in ("rec48h12", "single36h11")},
                            ranges_m=(1.0, 2.0, 4.0), frames_per_range=3)
    poses = tables["poses"]
    first = poses.index[poses["pose_ok"]][0]
    poses.loc[first, "trans_err_m"] = 1.10  # a 110 cm outlier
    return fx.write_folder(tmp_path_factory.mktemp("readable"), tables)


def test_the_layout_page_has_one_rank_and_no_label_layout_pair(folder, tmp_path):
    report = build_layout_report(load_results(folder))
    page = fx.check_page(report, report.write(tmp_path / "layout.html"))
    header = page.tables["ranking"]["header"]
    assert header.count("rank") == 1 and "layout_rank" not in header
    assert "label" in header and "layout" not in header
    assert "envelope_recall [95 %]" in header and "envelope_recall_lo" not in header
    # the CSV keeps every column
    assert {"layout", "label", "envelope_recall_lo"} <= set(pd.read_csv(tmp_path / "layout.ranking.csv").columns)
    assert "pose_axis: clip" in report.figures["pose_error_vs_range"]


def test_the_pose_axis_option_changes_the_plot(folder, tmp_path):
    data = load_results(folder)
    clip = build_layout_report(data, pose_axis="clip")
    log = build_layout_report(data, pose_axis="log")
    png = {name: next(i.png for s in r.sections for i in s.items if getattr(i, "name", "") == "pose_error_vs_range")
           for name, r in (("clip", clip), ("log", log))}
    assert png["clip"] != png["log"] and "Log axes" in log.figures["pose_error_vs_range"]
    assert "pose_axis: linear" in build_lens_report(data, pose_axis="linear").figures["pose_error_by_camera"]
    out = tmp_path / "r.html"
    assert main(["report", "layout", str(folder), "-o", str(out), "--pose-axis", "squash"]) == 2 and not out.exists()
    assert main(["report", "layout", str(folder), "-o", str(out), "--pose-axis", "log"]) == 0 and out.exists()


def test_counts_of_rendered_frames_are_the_frames_there(folder):
    from deckmark.reports.common import provenance

    data = load_results(folder)
    positives = data.positives.drop_duplicates(["scenario", "frame_id"])
    assert f"{len(positives)} rendered frames with the marker" in provenance(data)
    one = data.frames[data.frames["layout"] == "rec48h12"]
    n_one = len(one[~one["is_negative"]].drop_duplicates(["scenario", "frame_id"]))
    assert 0 < n_one < len(positives) and f"{n_one} rendered frames with the marker" in provenance(data, one)
