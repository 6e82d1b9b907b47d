"""Camera/lens sizing: the px/bit threshold, the lens geometry and the candidate table."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import reports_fixture as fx
from deckmark.camera import PRESETS, camera_from_fov
from deckmark.reports import lens
from deckmark.reports.load import load_results


def test_threshold_of_a_known_step():
    # every tag at or above 3.0 px/bit decodes, none below: the threshold is 3.0 with no spread
    ppb = np.linspace(0.5, 12, 231)
    obs = pd.DataFrame({"px_per_bit": ppb, "detected": ppb >= 3.0})
    t = lens.measure_threshold(obs, 0.95)
    assert t["threshold_px_per_bit"] == 3.0
    assert t["threshold_px_per_bit_lo"] == t["threshold_px_per_bit_hi"] == 3.0
    assert t["bracket_low_px_per_bit"] == 3.0  # the bin [2.5, 3) fails, [3, 3.5) holds
    # a failing top bin leaves no reliable span: no threshold, said as NaN
    obs2 = pd.DataFrame({"px_per_bit": ppb, "detected": (ppb >= 3.0) & (ppb < 11.5)})
    assert math.isnan(lens.measure_threshold(obs2, 0.95)["threshold_px_per_bit"])


def test_view_angles_and_ranges():
    pin = camera_from_fov("pin", 640, 480, 90.0)
    hx, hy, folds = lens.view_half_angles(pin)
    assert math.degrees(2 * hx) == pytest.approx(2 * math.degrees(math.atan(320.0 / pin.fx)), abs=0.02)
    assert math.degrees(2 * hy) == pytest.approx(2 * math.degrees(math.atan(240.0 / pin.fy)), abs=0.02)
    assert not folds
    # the thesis's 125-degree lens (Table 3.2): its polynomial turns back before the left/right edges
    hx, hy, folds = lens.view_half_angles(PRESETS["jevois-ar0135-125deg"])
    assert folds and math.degrees(2 * hx) > math.degrees(2 * math.atan(320 / 393.9))
    assert lens.max_range_m(400.0, 0.06, 4.0) == pytest.approx(6.0)
    assert lens.min_range_m(pin, 0.6) == pytest.approx(0.3 / math.tan(hy := lens.view_half_angles(pin)[1]))


def test_lens_report_from_the_data(tmp_path):
    folder = fx.write_folder(tmp_path / "run", fx.make_tables(threshold_px_per_bit=4.0))
    data = load_results(folder)
    report = lens.build_lens_report(data, array_name="rec48h12")
    path = report.write(tmp_path / "out" / "lens.html")
    page = fx.check_page(report, path)
    assert {"threshold", "max_range", "min_range", "pose_error_by_camera"} <= set(report.figures)
    # the bins, recomputed from results.parquet
    res = pd.read_parquet(folder / "results.parquet")
    frames = pd.read_parquet(folder / "frames.parquet")
    tags = res[res["row_kind"] == "tag"].merge(frames[["frame_id", "config_id"]], on=["frame_id", "config_id"])
    tags = tags[(tags["layout"] == "rec48h12") & (tags["visible_fraction"] >= 0.99)]
    bins = pd.read_csv(report.csv_path(path, "threshold_bins"))
    lo = np.floor(tags["px_per_bit"] / 0.5) * 0.5
    for _, b in bins.iterrows():
        sel = tags[np.isclose(lo, b["bin_lo_px"])]
        assert b["tags"] == len(sel) and b["detected"] == sel["detected"].sum()
    T = report.tables["threshold"]["threshold_px_per_bit"].iloc[0]
    # the model's threshold is 4 px/bit with +-0.6 jitter: every tag from 4.6 px/bit decodes
    assert 4.0 <= T <= 4.6
    assert f"{T:g} px/bit" in page.answer
    cams = report.tables["cameras"].set_index("camera")
    assert "jevois-ar0135-125deg" in cams.index
    assert cams.loc["jevois-ar0135-125deg", "max_range_m"] == pytest.approx(393.9 * 0.06096 / T)
    assert cams.loc["jevois-ar0135-125deg", "max_range_5px_m"] == pytest.approx(393.9 * 0.06096 / 5.0)
    # the pick is conservative: coverage is judged at the interval's high end of the threshold
    thr = report.tables["threshold"].iloc[0]
    T_hi = thr["threshold_px_per_bit_hi"]
    assert thr["threshold_px_per_bit_lo"] <= T <= T_hi and thr["resamples"] == 1000
    assert thr["frames"] == tags.drop_duplicates(["frame_id"]).shape[0]
    assert np.allclose(cams["max_range_conservative_m"], cams["fx_px"] * 0.06096 / max(T, T_hi))
    assert (cams["covers_envelope"] == ((cams["min_range_m"] <= 1.0) & (cams["max_range_conservative_m"] >= 5.0))).all()
    assert f"{max(T, T_hi):g} px/bit" in page.answer and "conservative end" in page.answer
    # one camera in the data: the distortion comparison says what it needs
    assert any("more than one camera" in m for m in page.missing)

    # a harder detector in the data moves the threshold and the ranges with it
    folder2 = fx.write_folder(tmp_path / "run2", fx.make_tables(threshold_px_per_bit=7.0))
    r2 = lens.build_lens_report(load_results(folder2), array_name="rec48h12")
    assert r2.tables["threshold"]["threshold_px_per_bit"].iloc[0] > T
    assert r2.tables["cameras"].set_index("camera").loc["jevois-ar0135-125deg", "max_range_m"] < cams.loc[
        "jevois-ar0135-125deg", "max_range_m"]


def test_lens_report_without_results(tmp_path):
    folder = fx.write_folder(tmp_path / "run", fx.make_tables())
    (folder / "results.parquet").unlink()
    report = lens.build_lens_report(load_results(folder))
    page = fx.check_page(report, report.write(tmp_path / "lens.html"))
    assert any("results.parquet" in m for m in page.missing)
    assert "rule of thumb" in page.answer


def test_lens_sizing_in_a_buyers_terms(tmp_path):
    # the thesis camera: fx 393.9 px at 640x480 of the AR0135's 4.8 mm wide array (1280 x 3.75 um,
    # binned 2x2: 7.5 um pixels): 393.9 x 7.5 um = 2.954 mm, nearest stock M12 lens 3.0 mm
    assert lens.focal_length_mm(393.9, 640) == pytest.approx(393.9 * 7.5e-3)
    assert lens.nearest_stock_focal_mm(2.954) == 3.0
    assert lens.nearest_stock_focal_mm(2.85) == 2.8 and lens.nearest_stock_focal_mm(2.85, at_least=True) == 3.0
    w = lens.focal_length_window(4.0, cell_m=0.06096, width_m=0.6096, range_min_m=1.0, range_max_m=5.0)
    row = w.set_index("width_px").loc[640]
    # reach: f = 5 m x 4 px/bit / 6.096 cm = 328 px; view: f = 240 px x 1 m / 0.3048 m = 787 px
    assert row["focal_min_mm"] == pytest.approx(5.0 * 4.0 / 0.06096 * 7.5e-3)
    assert row["focal_max_mm"] == pytest.approx(240 * 1.0 / 0.3048 * 7.5e-3)
    assert row["stock_m12_mm"] == "2.5, 2.8, 3, 3.6, 4, 4.3"

    folder = fx.write_folder(tmp_path / "run", fx.make_tables())
    data = load_results(folder)
    report = lens.build_lens_report(data, array_name="rec48h12")
    cams = report.tables["cameras"].set_index("camera")
    assert cams.loc["jevois-ar0135-125deg", "focal_length_mm"] == pytest.approx(393.9 * 4.8 / 640)
    pick = next(c for c in cams.index if report.answer_text.split(" (focal length")[0].endswith(c))
    assert f"focal length {cams.loc[pick, 'focal_length_mm']:.2f} mm on a 4.8 mm wide sensor" in report.answer_text
    # a nested array is seen close in while its inner tag is: a smaller minimum range
    nested = lens.build_lens_report(data, array_name="rec48h12", inner_marker_width_m=0.12)
    assert (nested.tables["cameras"]["min_range_m"] < report.tables["cameras"]["min_range_m"]).all()
    # --array filters the pose section too: another layout's pose rows are not in it
    poses = report.tables["pose_error_by_camera"]
    everyone = lens.build_lens_report(data).tables["pose_error_by_camera"]
    assert poses["poses"].sum() < everyone["poses"].sum()
