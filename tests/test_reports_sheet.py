"""Frame sheets in the layout and sweep reports: the worst frames of each range bin of a real
(tiny) bench run, redrawn with the truth."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from deckmark.reports.layout import build_layout_report
from deckmark.reports.load import load_results
from deckmark.reports.sheet import frame_sheet, worst_frames
from deckmark.reports.sweep import build_sweep_report

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """scenarios/tiny-test.yaml benched: tag36h11 at 1 m (found) and 8 m (under a pixel a cell: missed)."""
    out = tmp_path_factory.mktemp("sheet") / "tiny"
    proc = subprocess.run([sys.executable, "-m", "deckmark", "bench", str(ROOT / "scenarios" / "tiny-test.yaml"),
                           "-o", str(out), "--no-progress"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def _missed(data, config_id):
    pos = data.positives[data.positives["config_id"] == config_id]
    return set(pos.loc[~pos["array_detected"], "frame_id"])


def test_sweep_sheet_draws_the_missed_frames_of_each_bin(run, tmp_path):
    data = load_results(run)
    report = build_sweep_report(data)
    (name, thumbs), = report.sheets.items()
    best = name.removeprefix("sheet_")
    assert len(thumbs) == 4  # 2 range bins x 2 frames
    far = [t for t in thumbs if t.range_bin_m == 8.0]
    assert {t.frame_id for t in far} == _missed(data, best) and len(far) == 2
    assert all("array not detected" in t.caption and "8.00 m" in t.caption for t in far)
    page = report.write(tmp_path / "sweep.html").read_text()
    assert page.count("<figure class='thumb'") == 4 and "data:image/jpeg;base64," in page
    for t in thumbs:
        assert t.image[:2] == b"\xff\xd8" and f"data-frame='{t.frame_id}'" in page


def test_layout_sheet_has_one_frame_per_bin(run):
    data = load_results(run)
    report = build_layout_report(data)
    (thumbs,) = report.sheets.values()
    assert sorted(t.range_bin_m for t in thumbs) == [1.0, 8.0]
    assert next(t for t in thumbs if t.range_bin_m == 8.0).frame_id in _missed(data, thumbs[0].config_id)


def test_the_worst_frame_is_the_one_with_a_miss_then_the_largest_error(run):
    data = load_results(run)
    cid = data.frames["config_id"].iloc[0]
    near = data.positives[(data.positives["config_id"] == cid) & (data.positives["range_m"].round(3) == 1.0)]
    assert near["array_detected"].all() and len(near) == 2
    poses = data.poses[(data.poses["config_id"] == cid) & (data.poses["pose_method"] == "joint")]
    errors = poses.set_index("frame_id")["trans_err_m"].reindex(near["frame_id"])
    pick = worst_frames(data, cid, pose_method="joint", per_bin=1)
    assert pick.loc[pick["range_bin_m"] == 1.0, "frame_id"].item() == errors.idxmax()
    # the other frame, as if the bench had missed its tag: now it is the worst of the bin
    other = errors.idxmin()
    hit = (data.frames["config_id"] == cid) & (data.frames["frame_id"] == other)
    data.frames.loc[hit, "array_detected"] = False
    tag = (data.results["config_id"] == cid) & (data.results["frame_id"] == other) & (data.results["row_kind"] == "tag")
    data.results.loc[tag, "detected"] = False
    pick = worst_frames(data, cid, pose_method="joint", per_bin=1)
    assert pick.loc[pick["range_bin_m"] == 1.0, "frame_id"].item() == other
    thumbs, problems = frame_sheet(data, cid, pose_method="joint", per_bin=1)
    assert not problems
    drawn = next(t for t in thumbs if t.frame_id == other)
    # the detector run again finds the tag the doctored table says was missed, and says so
    assert "array not detected" in drawn.caption and "this redraw found 1 of the tags, the bench 0" in drawn.caption


def test_no_frames_folder_says_so(run, tmp_path):
    import shutil

    bare = tmp_path / "bare"
    shutil.copytree(run, bare, ignore=shutil.ignore_patterns("frames"))
    report = build_sweep_report(load_results(bare))
    assert not report.sheets
    assert "no frame sheet" in report.render_html()


def test_settings_rebuilt_from_the_columns_without_scenario_json(run, tmp_path):
    import shutil

    bare = tmp_path / "no_scenario"
    shutil.copytree(run, bare)
    (bare / "scenario.json").unlink()
    data = load_results(bare)
    cid = data.frames["config_id"].iloc[0]
    thumbs, problems = frame_sheet(data, cid, pose_method="joint", per_bin=1)
    assert not problems and len(thumbs) == 2
    # a configuration id the columns do not give back is not redrawn (every tag would read as missed)
    data.frames.loc[data.frames["config_id"] == cid, "quad_sigma"] = 0.8
    thumbs, problems = frame_sheet(data, cid, pose_method="joint", per_bin=1)
    assert thumbs == [] and "cannot be rebuilt" in problems[0]
