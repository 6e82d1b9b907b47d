"""``deckmark bench --plan``: counts are the plan's, intervals deckmark.stats', timing real, nothing written."""

import json
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml

from deckmark.cli import main
from deckmark.scenario import load_scenario
from deckmark.stats import MIN_FRAMES, expected_interval_width
from deckmark.bench import plan as bp
from deckmark.bench import scenario_run as sr

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
W50, W90 = "ci95_width_frac_p50", "ci95_width_frac_p90"


def _bins(counts, layout, axis):
    b = counts.bins
    return b[(b["layout"] == layout) & (b["axis"] == axis)]


@pytest.mark.parametrize("name, frames, negatives", [("lens-sweep", 7, 3), ("range-sweep", None, None),
                                                     ("sun-sweep", 13, None)])
def test_counts_are_the_frames_build_plan_renders(name, frames, negatives):
    sc = load_scenario(SCENARIOS / f"{name}.yaml")
    if frames is not None or negatives is not None:
        sc = sc.with_frames(frames, negatives)
    report = bp.plan_report(sc, measure=False)
    plan = sr.build_plan(sc)
    plans = sr.frame_plans(sc)
    assert [p.overrides for p in plans] == [f.overrides for f in plan.frames]
    per_layout = Counter(p.layout for p in plans)
    lay = report.counts.layouts.set_index("layout")
    assert lay["frames"].to_dict() == dict(per_layout)
    configs = Counter(c.layout for c in sr.config_plans(sc))
    for layout, row in lay.iterrows():
        expected = len(plan.configs) if row["is_negative"] else configs[layout]
        assert row["configurations"] == expected and row["scored"] == row["frames"] * expected
    for layout in sc.layouts:
        own = [p for p in plans if p.layout == layout.name]
        for axis, values in sc.sweep.grid.items():
            rows = _bins(report.counts, layout.name, axis)
            assert list(rows["frames"]) == [sum(p.overrides[axis] == v for p in own) for v in values]
            assert rows["frames"].sum() == len(own)
        # the range bins hold every frame, at the ranges the scenes are rendered at
        ranges = Counter(round(float(s.pose.range_m), 6) for f, s in zip(plan.frames, plan.scenes)
                         if f.layout == layout.name)
        rows = _bins(report.counts, layout.name, bp.RANGE_AXIS)
        assert dict(zip(rows["bin"].astype(float), rows["frames"])) == dict(ranges)
    negatives_row = lay.loc["negatives"] if "negatives" in lay.index else None
    assert (negatives_row is None) == (sc.negatives.frames == 0)
    if negatives_row is not None:
        assert _bins(report.counts, "negatives", bp.RANGE_AXIS)["frames"].sum() == sc.negatives.frames


def test_random_ranges_fall_in_fifteen_equal_bins_as_the_reports_bin_them():
    sc = load_scenario({"name": "r", "scene": {"marker": {"array": "tag36h11_24in"}}, "frames": 60,
                        "layouts": [{"name": "a", "detector": {"family": "tag36h11"}}],
                        "sweep": {"random": {"pose.range_m": {"uniform": [1.0, 10.0]}}}},
                       source=str(SCENARIOS / "r.yaml"))
    report = bp.plan_report(sc, measure=False)
    ranges = np.array([p.overrides["pose.range_m"] for p in sr.frame_plans(sc)])
    counts, edges = np.histogram(ranges, bins=bp.MAX_EXACT_BINS, range=(ranges.min(), ranges.max()))
    rows = _bins(report.counts, "a", bp.RANGE_AXIS)
    assert list(rows["frames"]) == [int(c) for c in counts if c]
    assert np.allclose(rows["range_lo_m"], edges[:-1][counts > 0])
    assert np.allclose(rows["range_hi_m"], edges[1:][counts > 0])
    assert np.allclose(rows["bin"].astype(float), ((edges[:-1] + edges[1:]) / 2)[counts > 0], atol=1e-6)


def test_few_distinct_ranges_are_a_bin_each():
    centre, lo, hi = bp.range_bins([1.0, 0.9999999999999999, 4.0, np.nan, 2.5])
    assert centre[:3].tolist() == [1.0, 1.0, 4.0] and np.isnan(centre[3]) and (lo[:3] == hi[:3]).all()


def test_interval_widths_are_deckmark_stats_and_small_bins_are_flagged():
    sc = load_scenario(SCENARIOS / "lens-sweep.yaml").with_frames(53, 4)
    bins = bp.plan_report(sc, measure=False).counts.bins
    # 10 or 11 frames per camera and per range; the 4 negatives all at the base scene's 3 m
    assert set(bins["frames"]) == {4, 10, 11}
    assert bins["below_min_frames"].any() and not bins["below_min_frames"].all()
    for _, row in bins.iterrows():
        assert row[W50] == pytest.approx(float(expected_interval_width(row["frames"], p=0.5)))
        assert row[W90] == pytest.approx(float(expected_interval_width(row["frames"], p=0.9)))
        assert row["below_min_frames"] == (row["frames"] < MIN_FRAMES)
    # the widest case is p = 0.5, and more frames give narrower intervals
    assert (bins[W50] >= bins[W90]).all()
    by_n = bins.groupby("frames")[W50].first().sort_index()
    assert by_n.is_monotonic_decreasing


def test_calibration_takes_the_ends_and_the_middle_resolution():
    sizes = [(640, 480), (320, 240), (1280, 960), (160, 120), (640, 480), (800, 600)]
    assert bp._calibration_resolutions(sizes) == [(160, 120), (640, 480), (1280, 960)]
    assert bp._calibration_resolutions([(320, 240), (320, 240)]) == [(320, 240)]


def _tmp_root(monkeypatch, tmp_path):
    """Send the plan's temporary folder under tmp_path, to see that it is removed."""
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    return scratch


def test_plan_times_a_real_render_and_writes_nothing(tmp_path, monkeypatch, capsys):
    scratch = _tmp_root(monkeypatch, tmp_path)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)  # the default output folder is out/<name> under the working folder
    out = tmp_path / "out"
    assert main(["bench", str(SCENARIOS / "tiny-test.yaml"), "--plan", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert not out.exists() and list(work.iterdir()) == [] and list(scratch.iterdir()) == []
    assert "6 frames to render (4 per layout x 1 layout(s), 2 without a marker)" in text
    assert "estimated wall time on this machine" in text and f"fewer than {MIN_FRAMES}: no verdict" in text
    assert "at 16 spp" in text and "160x120" in text

    # the same as JSON, resized and at fewer samples: --frames, --negatives and --spp are honoured
    assert main(["bench", str(SCENARIOS / "tiny-test.yaml"), "--plan", "--json", "--frames", "3", "--negatives", "1",
                 "--spp", "2", "--workers", "1"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert list(work.iterdir()) == [] and list(scratch.iterdir()) == []
    assert data["positive_frames_per_layout"] == 3 and data["negative_frames"] == 1 and data["spp"] == 2
    assert {r["layout"]: r["frames"] for r in data["layouts"]} == {"tag36h11": 3, "negatives": 1}
    t = data["timing"]
    assert t["workers"] == 1 and t["armcost"].startswith("not asked for")
    stages = {}
    for r in t["stages"]:
        stages.setdefault(r["stage"], []).append(r)
    assert sum(r["units"] for r in stages["render"]) == 4
    assert sum(r["units"] for r in stages["detect"]) == 2 * (3 + 1)  # two configurations, own frames + negatives
    measured = {(r["stage"], r["item"]): r["time_s"] for r in t["measured"]}
    render_s = measured[("render", "160x120")]
    assert render_s > 0 and all(r["time_per_unit_s"] == render_s for r in stages["render"])
    assert all(r["time_s"] > 0 for r in t["measured"] if r["stage"] == "detect")
    assert t["total_s"] == pytest.approx(sum(r["total_s"] for r in t["stages"]))
    assert t["total_s"] >= 4 * render_s  # renders run one at a time
    assert any("at 2 spp" in n for n in t["notes"]) and any("core" in n for n in t["notes"])


def test_plan_times_one_emulated_arm_run_when_asked(tmp_path, monkeypatch):
    _tmp_root(monkeypatch, tmp_path)
    data = yaml.safe_load((SCENARIOS / "tiny-test.yaml").read_text())
    data["armcost"] = {"enabled": True, "frames_per_config": 1}
    path = SCENARIOS / "tiny-test.yaml"
    sc = load_scenario(data, source=str(path))  # paths resolve as the tiny scenario's own
    timing = bp.plan_report(sc).timing
    if timing.armcost.startswith("not measured"):
        assert "not available" in timing.armcost  # the toolchain is missing here: said, not guessed
        assert "armcost" not in set(timing.stages["stage"])
        return
    assert timing.armcost == "measured"
    arm = timing.stages[timing.stages["stage"] == "armcost"]
    assert int(arm["units"].sum()) == 2  # one emulated frame for each of the two configurations
    run = timing.measured[timing.measured["stage"] == "armcost"]
    assert len(run) == 1 and float(run["time_s"].iloc[0]) > 0
    assert any(n.startswith("armcost: one emulated A33 run") for n in timing.notes)


def test_bad_options_name_the_option(capsys):
    assert main(["bench", str(SCENARIOS / "tiny-test.yaml"), "--json"]) == 2
    assert "--json" in capsys.readouterr().err
    assert main(["bench", str(SCENARIOS / "tiny-test.yaml"), "--plan", "--spp", "0"]) == 2
    assert "--spp" in capsys.readouterr().err
    assert main(["bench", str(SCENARIOS / "tiny-test.yaml"), "--plan", "--frames", "0"]) == 2
    assert "--frames" in capsys.readouterr().err


def test_plan_with_spp_auto_measures_the_count_and_renders_its_calibration_at_it(capsys):
    import re

    assert main(["bench", str(SCENARIOS / "tiny-test.yaml"), "--plan", "--json", "--frames", "1", "--negatives", "0",
                 "--spp", "auto", "--target-noise-ratio", "0.8", "--workers", "1"]) == 0
    notes = json.loads(capsys.readouterr().out)["timing"]["notes"]
    chosen = [re.match(r"spp auto: (\d+) spp keeps the Monte Carlo noise at ([\d.]+) .*target 0.8", n) for n in notes]
    chosen = [m for m in chosen if m]
    assert len(chosen) == 1 and float(chosen[0].group(2)) <= 0.8
    assert any(f"rendered now at {chosen[0].group(1)} spp" in n for n in notes)
