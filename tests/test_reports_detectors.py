"""Detector comparison report: a real tiny bench run (Mitsuba 160x120, libapriltag, OpenCV's AprilTag
decoder, WPILib, rapidtag on the same frames), its numbers recomputed from the run's tables, and
the verdict logic on tables where the answer is known."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.stats
import yaml
from click.testing import CliRunner

import reports_fixture as fx
from deckmark import stats
from deckmark.cli import main
from deckmark.errors import DeckmarkError
from deckmark.reports import detectors as dr
from deckmark.reports.cli import cli as report_cli
from deckmark.reports.load import load_results

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "scenarios" / "detector-compare-tiny.yaml"
# Napa joins where its optional extra (a noncommercial licence) is installed
NAPA = importlib.util.find_spec("napa_vision") is not None
DETECTORS = {"apriltag", "aruco", "wpilib", "rapidtag"} | ({"napa"} if NAPA else set())


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    pytest.importorskip("rapidtag", reason="rapidtag is not installed")
    pytest.importorskip("robotpy_apriltag", reason="robotpy-apriltag is not installed")
    scenario = yaml.safe_load(TINY.read_text())
    if NAPA:
        scenario["layouts"].append({"name": "napa-36h11", "scene": {"marker.array": "tag36h11_24in"},
                                    "detector": {"detector": "napa", "family": "tag36h11", "bits_corrected": 2}})
    path = tmp_path_factory.mktemp("scenario") / TINY.name
    path.write_text(yaml.safe_dump(scenario))
    out = tmp_path_factory.mktemp("detector-compare")
    proc = subprocess.run([sys.executable, "-m", "deckmark", "bench", str(path), "-o", str(out), "--no-progress"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def report(run, tmp_path_factory):
    rep = dr.build_detectors_report(load_results(run), budget_hz=48.0, min_recall=0.95)
    path = rep.write(tmp_path_factory.mktemp("page") / "detectors.html")
    return rep, fx.check_page(rep, path), run


def test_one_row_per_detector_on_the_same_frames(report):
    rep, page, run = report
    frames = pd.read_parquet(run / "frames.parquet")
    table = rep.tables["comparison"]
    assert set(table["detector"]) == DETECTORS and len(table) == len(DETECTORS)
    assert set(table["marker_family"]) == {"tag36h11"}
    # every layout shows the same marker: the bench rendered each frame once for all four
    pos = frames[~frames["is_negative"]]
    ids = [set(g["frame_id"]) for _, g in pos.groupby("config_id")]
    assert all(s == ids[0] for s in ids) and len(ids[0]) == 6
    assert (table["frames_with_marker"] == 6).all()
    assert page.answer.startswith(f"tag36h11, {len(DETECTORS)} detector configurations on the same frames.")


def test_recall_and_its_interval_recomputed(report):
    rep, _, run = report
    frames = pd.read_parquet(run / "frames.parquet")
    pos = frames[~frames["is_negative"]]
    for _, row in rep.tables["comparison"].iterrows():
        g = pos[pos["config_id"] == row["config_id"]]
        k, n = int(g["array_detected"].sum()), len(g)
        ci = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
        assert (row["recall"], row["frames_with_marker"]) == (pytest.approx(k / n), n)
        assert row["recall_lo"] == pytest.approx(ci.low, abs=1e-9)
        assert row["recall_hi"] == pytest.approx(ci.high, abs=1e-9)
    curve = rep.tables["recall_vs_range"]
    for _, row in curve.iterrows():
        g = pos[(pos["config_id"] == row["config_id"]) & (pos["range_m"].round(6) == row["range_bin_m"])]
        k, n = int(g["array_detected"].sum()), len(g)
        ci = scipy.stats.binomtest(k, n).proportion_ci(method="exact")
        assert (row["detected"], row["frames"]) == (k, n)
        assert (row["recall_lo"], row["recall_hi"]) == (pytest.approx(ci.low, abs=1e-9), pytest.approx(ci.high, abs=1e-9))


def test_corner_error_host_time_and_false_positives_recomputed(report):
    rep, _, run = report
    frames = pd.read_parquet(run / "frames.parquet")
    results = pd.read_parquet(run / "results.parquet")
    tags = results[(results["row_kind"] == "tag") & results["detected"]]
    for _, row in rep.tables["comparison"].iterrows():
        cid = row["config_id"]
        err = tags.loc[tags["config_id"] == cid, "corner_err_px"]
        assert row["corner_err_tags"] == len(err)
        assert row["corner_err_median_px"] == pytest.approx(np.median(err))
        assert row["corner_err_p95_px"] == pytest.approx(np.quantile(err, 0.95))
        assert row["corner_err_median_px_lo"] <= row["corner_err_median_px"] <= row["corner_err_median_px_hi"]
        t = frames.loc[frames["config_id"] == cid, "host_time_s"]
        assert row["host_frames"] == len(t) == 8
        assert row["host_time_median_ms"] == pytest.approx(1e3 * np.median(t))
        neg = frames[(frames["config_id"] == cid) & frames["is_negative"]]
        assert row["negative_frames"] == len(neg) == 2
        assert row["fp_per_frame"] == pytest.approx(neg["false_positives"].mean())
        # per candidate only where the detector counts its candidates
        counted = row["detector"] in ("apriltag", "aruco")
        assert bool(row["quads_counted"]) == counted
        assert np.isfinite(row["fp_per_mquad_hi"]) == counted
        # no emulated cost in this run: nothing is costed, and the others say what costing would take
        assert row["budget_state"] == "not costed"
        assert row["arm_cost"].startswith("not costed")


def test_records_match_the_truth_on_face_on_frames(report):
    # 1 and 2 m, within 15 degrees of face-on: every detector finds the tag, its corners within
    # half a pixel of the rendered truth once its library's pixel offset is removed (a convention
    # left in would add 0.5 px in x and y: 0.7 px RMS on its own)
    rep, _, run = report
    frames = pd.read_parquet(run / "frames.parquet")
    results = pd.read_parquet(run / "results.parquet")
    near = frames[~frames["is_negative"] & (frames["range_m"] < 2.5)]
    tags = results[results["row_kind"] == "tag"].merge(near[["config_id", "frame_id", "detector"]],
                                                       on=["config_id", "frame_id"])
    assert set(tags["detector"]) == DETECTORS and len(tags) == 4 * len(DETECTORS)
    assert tags["detected"].all()
    assert (tags["corner_err_px"] < 0.5).all(), tags.groupby("detector")["corner_err_px"].max()


def test_detector_settings_say_licence_offset_and_arm(report):
    rep, _, _ = report
    s = rep.tables["detector_settings"].set_index("detector")
    assert set(s.index) == DETECTORS
    assert s.loc["rapidtag", "licence"] == "Apache-2.0" and s.loc["wpilib", "licence"] == "BSD-3-Clause"
    assert "CORNER_REFINE_APRILTAG" in s.loc["rapidtag", "settings_run"]
    assert "CORNER_REFINE_SUBPIX" in s.loc["aruco", "settings_run"]
    assert s.loc["apriltag", "arm_cost"].startswith("costable") and "armv7" in s.loc["rapidtag", "arm_cost"]
    assert "-0.5" in s.loc["wpilib", "pixel_offset"]
    if NAPA:
        assert s.loc["napa", "licence"] == "PolyForm-Noncommercial-1.0.0" and s.loc["napa", "optional_extra"] == "deckmark[napa]"


def test_verdicts_of_the_tiny_run_are_not_decided(report):
    rep, page, _ = report
    v = rep.tables["verdicts"]
    assert list(v["use"]) == ["longest reliable range within the budget", "most accurate", "fastest"]
    # 2 frames a range, 8 frames a detector: far under 10, so nothing is decided, and it says so
    assert not v["decided"].any()
    assert all(s.startswith("not decided: ") for s in v["sentence"])
    assert "not decided" in page.answer and "fewer than 10" in page.answer
    table = rep.tables["comparison"].set_index("label")
    fastest = v.set_index("use").loc["fastest"]
    assert fastest["pick_value"] == table["host_time_median_ms"].min()


# -- the verdict logic, on tables whose answer is known -------------------------------------

def _row(label, *, rng, rng_lo, rng_hi, recall=1.0, recall_lo=0.9, recall_hi=1.0, n=40, fewest=20, err=0.3,
         err_lo=0.28, err_hi=0.32, tags=40, ms=5.0, ms_lo=4.8, ms_hi=5.2, budget_state="not costed"):
    return dict(marker_family="tag36h11", label=label, config_id=label, detector=label.split("-")[0],
                max_reliable_range_m=rng, max_reliable_range_m_lo=rng_lo, max_reliable_range_m_hi=rng_hi,
                frames_with_marker=n, range_fewest_frames=fewest, recall=recall, recall_lo=recall_lo,
                recall_hi=recall_hi, common_corner_err_p95_px=err, common_corner_err_p95_px_lo=err_lo,
                common_corner_err_p95_px_hi=err_hi, common_corner_err_tags=tags, host_time_median_ms=ms,
                host_time_median_ms_lo=ms_lo, host_time_median_ms_hi=ms_hi, host_frames=n,
                budget_state=budget_state)


def _verdicts(*rows, emulated=False):
    table = pd.DataFrame(rows)
    table["in_running"] = dr.in_running(table)
    return dr.use_verdicts(table, {"emulated": emulated}).set_index("use")


def test_a_decided_and_a_not_decided_range():
    far = _row("napa-a", rng=12.0, rng_lo=11.0, rng_hi=13.0)
    near = _row("apriltag-b", rng=6.0, rng_lo=5.0, rng_hi=7.0)
    v = _verdicts(near, far).loc["longest reliable range within the budget"]
    assert v["decided"] and v["pick"] == "napa-a" and v["runner_up"] == "apriltag-b"
    assert v["sentence"].startswith("decided: largest reliable range 12 [11, 13] m (n = 40)")
    assert v["margin"] == pytest.approx(6.0)
    # overlapping intervals: not decided, whichever leads
    close = _row("apriltag-b", rng=11.0, rng_lo=9.0, rng_hi=12.0)
    v = _verdicts(close, far).loc["longest reliable range within the budget"]
    assert not v["decided"] and v["pick"] == "napa-a" and "intervals overlap" in v["sentence"]
    # separated, but a bin under 10 frames: not decided
    thin = _row("napa-a", rng=12.0, rng_lo=11.0, rng_hi=13.0, fewest=stats.MIN_FRAMES - 1)
    v = _verdicts(near, thin).loc["longest reliable range within the budget"]
    assert not v["decided"] and "fewer than 10" in v["sentence"]


def test_the_runner_up_is_another_detectors_best():
    # one thread and four give the same detections: the pick is weighed against another detector
    one = _row("apriltag-1", rng=12.0, rng_lo=11.0, rng_hi=13.0)
    four = _row("apriltag-4", rng=12.0, rng_lo=11.0, rng_hi=13.0)
    other = _row("aruco-a", rng=6.0, rng_lo=5.0, rng_hi=7.0)
    v = _verdicts(one, four, other).loc["longest reliable range within the budget"]
    assert v["pick"] == "apriltag-1" and v["runner_up"] == "aruco-a" and v["decided"]
    v = _verdicts(one, four).loc["longest reliable range within the budget"]
    assert not v["decided"] and v["runner_up"] == "" and "only detector" in v["sentence"]


def test_budget_excludes_a_costed_failure_and_flags_a_not_costed_pick():
    slow = _row("apriltag-slow", rng=15.0, rng_lo=14.0, rng_hi=16.0, budget_state="fails")
    costed = _row("apriltag-fast", rng=6.0, rng_lo=5.0, rng_hi=7.0, budget_state="meets")
    uncosted = _row("napa-a", rng=12.0, rng_lo=11.0, rng_hi=13.0)
    v = _verdicts(slow, costed, uncosted, emulated=True).loc["longest reliable range within the budget"]
    assert v["pick"] == "napa-a" and v["runner_up"] == "apriltag-fast" and v["candidates"] == 2
    assert v["decided"] and "not costed on the emulated A33" in v["sentence"]


def test_accuracy_and_speed_verdicts():
    a = _row("apriltag-a", rng=6.0, rng_lo=5.0, rng_hi=7.0, err=0.20, err_lo=0.18, err_hi=0.22, ms=9.0, ms_lo=8.5,
             ms_hi=9.5)
    b = _row("aruco-b", rng=6.0, rng_lo=5.0, rng_hi=7.0, err=0.40, err_lo=0.36, err_hi=0.44, ms=3.0, ms_lo=2.8,
             ms_hi=3.2)
    # fastest of all, but its recall is decidedly below the best: not in the running for speed
    c = _row("rapidtag-c", rng=2.0, rng_lo=1.0, rng_hi=3.0, recall=0.3, recall_lo=0.2, recall_hi=0.4, ms=1.0,
             ms_lo=0.9, ms_hi=1.1, err=0.5, err_lo=0.45, err_hi=0.55)
    # c's recall [20, 40] % lies wholly below the best's lower end (90 %): out of the running
    assert list(dr.in_running(pd.DataFrame([a, b, c]))) == [True, True, False]
    v = _verdicts(a, b, c)
    acc, fast = v.loc["most accurate"], v.loc["fastest"]
    assert acc["pick"] == "apriltag-a" and acc["runner_up"] == "aruco-b" and acc["decided"]
    assert acc["margin"] == pytest.approx(0.2)
    assert fast["pick"] == "aruco-b" and fast["runner_up"] == "apriltag-a" and fast["decided"]
    assert fast["candidates"] == 2
    # the same intervals on 5 tags: not decided, and the reason is the count
    few = dict(a, common_corner_err_tags=5)
    acc = _verdicts(few, b).loc["most accurate"]
    assert not acc["decided"] and "only 5 tags" in acc["sentence"]


# -- the command line ---------------------------------------------------------------------------

def test_command_line_writes_beside_the_run_and_refuses_a_bad_name(tmp_path, capsys):
    tables = fx.make_tables(layouts={"single36h11": fx.LAYOUTS["single36h11"], "aruco_grid": fx.LAYOUTS["aruco_grid"]})
    folder = fx.write_folder(tmp_path / "run", tables)
    result = CliRunner().invoke(report_cli, ["detectors", str(folder)])
    assert result.exit_code == 0, result.output
    assert (folder / "detectors.html").is_file() and (folder / "detectors.verdicts.csv").is_file()
    result = CliRunner().invoke(report_cli, ["detectors", str(folder), "-o", str(tmp_path / "x.txt")])
    assert isinstance(result.exception, DeckmarkError) and result.exception.field == "-o"
    # bad input: one line naming the option, and the page already written stays as it was
    before = (folder / "detectors.html").read_text()
    assert main(["report", "detectors", str(folder), "--min-recall", "1.5"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--min-recall" in err
    assert (folder / "detectors.html").read_text() == before


def test_emulated_cost_and_frames_not_shared(tmp_path):
    # the fixture's model (not a measurement): two tag36h11 layouts of their own frames, emulated
    two = {"a": dict(fx.LAYOUTS["single36h11"]), "b": dict(fx.LAYOUTS["single36h11"], detector="wpilib")}
    tables = fx.make_tables(layouts=two)
    tables["frames"].loc[tables["frames"]["detector"] == "wpilib", ["emulated_fps", "emulated_time_s"]] = np.nan
    rep = dr.build_detectors_report(load_results(fx.write_folder(tmp_path / "run", tables)), budget_hz=48.0)
    fx.check_page(rep, rep.write(tmp_path / "out" / "detectors.html"))
    t = rep.tables["comparison"].set_index("detector")
    assert t.loc["apriltag", "arm_cost"] == "costed (40 emulated frames)"  # 9 ranges x 4 and 4 negatives
    assert t.loc["apriltag", "budget_state"] == "meets" and t.loc["wpilib", "budget_state"] == "not costed"
    assert any("share none of their 72 positive frames" in m for m in rep.missing)
    assert (t["frames_with_marker"] == 36).all()


THIN = {"one_layout": dict(layouts={"single36h11": fx.LAYOUTS["single36h11"]}), "no_negatives": dict(negatives=0),
        "nothing_detected": dict(threshold_px_per_bit=1000.0), "only_negatives": dict(ranges_m=()),
        "no_poses": {}, "no_results": {}}


@pytest.mark.parametrize("case", list(THIN))
def test_thin_data_gives_a_report_that_says_what_is_missing(tmp_path, case):
    # the fixture's model: two layouts of other families, few frames, each case taking something away
    small = dict(layouts={k: fx.LAYOUTS[k] for k in ("single36h11", "aruco_grid")}, ranges_m=(0.5, 2.0, 6.0),
                 frames_per_range=2)
    folder = fx.write_folder(tmp_path / "run", fx.make_tables(**{**small, **THIN[case]}))
    if case in ("no_poses", "no_results"):
        (folder / f"{case[3:]}.parquet").unlink()
    rep = dr.build_detectors_report(load_results(folder))
    page = fx.check_page(rep, rep.write(tmp_path / "detectors.html"))
    if case != "nothing_detected":
        assert page.missing, case
    if case in ("only_negatives", "nothing_detected"):
        assert "not decided" in page.answer or page.answer.startswith("No comparison")
