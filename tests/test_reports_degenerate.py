"""Every report on thin data: it says what is missing and still shows what it can."""

from __future__ import annotations

import pytest

import reports_fixture as fx
from deckmark.reports.layout import build_layout_report
from deckmark.reports.lens import build_lens_report
from deckmark.reports.load import load_results
from deckmark.reports.sweep import build_sweep_report
from deckmark.reports.thesis import build_thesis_report

BUILDERS = {"layout": build_layout_report, "sweep": build_sweep_report, "lens": build_lens_report,
            "thesis": build_thesis_report}
CASES = {
    "one_layout": dict(layouts={"single36h11": fx.LAYOUTS["single36h11"]}),
    "no_negatives": dict(negatives=0),
    "no_emulation": dict(emulated=False),
    "nothing_detected": dict(threshold_px_per_bit=1000.0),
    "only_negatives": dict(ranges_m=()),
}


@pytest.mark.parametrize("case", list(CASES) + ["no_poses", "no_results", "empty_poses"])
@pytest.mark.parametrize("kind", list(BUILDERS))
def test_thin_data_gives_a_report(tmp_path, kind, case):
    small = dict(layouts={k: fx.LAYOUTS[k] for k in ("rec48h12", "aruco_grid")}, ranges_m=(0.5, 2.0, 6.0),
                 frames_per_range=2)
    folder = fx.write_folder(tmp_path / "run", fx.make_tables(**{**small, **CASES.get(case, {})}))
    if case == "no_poses":
        (folder / "poses.parquet").unlink()
    if case == "no_results":
        (folder / "results.parquet").unlink()
    if case == "empty_poses":
        import pandas as pd
        pd.read_parquet(folder / "poses.parquet").iloc[:0].to_parquet(folder / "poses.parquet")
    report = BUILDERS[kind](load_results(folder))
    page = fx.check_page(report, report.write(tmp_path / f"{kind}.html"))
    if case in ("no_poses", "no_results", "only_negatives", "no_emulation") and kind != "lens":
        assert page.missing, f"{kind}/{case}: nothing said to be missing"
    if case == "no_results" and kind == "lens":
        assert any("results.parquet" in m for m in page.missing)
    if case == "nothing_detected" and kind == "layout":
        assert page.answer.startswith("No layout meets")


def test_pages_show_no_rest_markup_and_say_counts_in_words(tmp_path):
    from deckmark.reports.common import plain_text, provenance

    assert plain_text("``is_negative`` and :mod:`deckmark.stats`") == "is_negative and deckmark.stats"
    data = load_results(fx.write_folder(tmp_path / "run", fx.make_tables()))
    for build in (build_layout_report, build_lens_report, build_sweep_report, build_thesis_report):
        text = build(data).render_html()
        assert "``" not in text and ":mod:" not in text, build.__name__
    only_negatives = provenance(data, data.negatives)
    assert "rendered frames without the marker" in only_negatives and "0 rendered" not in only_negatives
