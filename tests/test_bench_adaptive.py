"""bench --until-decided: real tiny renders, frames added only where recall is not decided."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from deckmark.bench import adaptive
from deckmark.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "scenarios" / "tiny-test.yaml"


def _scenario(tmp_path: Path, threshold: float = 0.5) -> Path:
    # one configuration; a tag at 1 m always decodes and at 8 m never (a cell under a pixel), so
    # against 50 % both points are decided once they hold 10 frames
    data = yaml.safe_load(TINY.read_text())
    data.update(name="tiny-adaptive", part_frames=4)
    data["detectors"] = {}
    data["summary"] = {"recall_threshold": threshold}
    path = tmp_path / "tiny-adaptive.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_point_states_follow_the_exact_interval():
    frames = pd.DataFrame({"layout": "a", "config_id": "c", "is_negative": False,
                           "frame_id": [f"f{i}" for i in range(30)],
                           "array_detected": [True] * 10 + [True] * 9 + [False] + [False] * 10})
    point_of = {f"f{i}": i // 10 for i in range(30)}
    st = adaptive.point_states(frames, point_of, 0.5).set_index("point")
    # 10/10: [0.69, 1] meets 0.5; 9/10: [0.555, 0.997] meets; 0/10: [0, 0.31] fails
    assert list(st["state"]) == ["meets", "meets", "fails"]
    st = adaptive.point_states(frames, point_of, 0.9).set_index("point")
    assert list(st["state"]) == ["open", "open", "fails"]
    few = adaptive.point_states(frames.iloc[:5], point_of, 0.5)
    assert list(few["state"]) == ["open"]  # 5 frames: under the 10 a verdict needs


def test_allocation_stays_within_the_budget():
    assert adaptive._allocate({0: 8, 1: 8}, 100) == {0: 8, 1: 8}
    cut = adaptive._allocate({0: 8, 1: 4}, 6)
    assert sum(cut.values()) == 6 and cut[0] >= cut[1] >= 1
    assert adaptive._allocate({0: 8, 1: 8, 2: 8}, 2) == {0: 1, 1: 1}
    assert adaptive._allocate({0: 3}, 0) == {}


def test_topup_is_the_grid_cut_to_one_point_with_new_seeds():
    sc = load_scenario(TINY)
    top = adaptive.topup_scenario(sc, 1, 5, 1)
    assert top.sweep.grid == {"pose.range_m": [8.0]} and top.positive_frames_per_layout == 5
    assert top.negatives.frames == 0 and top.seed != sc.seed
    assert adaptive.topup_scenario(sc, 1, 5, 2).seed != top.seed


def test_until_decided_adds_frames_where_open_then_stops_and_resumes(tmp_path):
    path = _scenario(tmp_path)
    out = tmp_path / "out"
    record = adaptive.run_until_decided(path, out, frame_budget=40, progress=False)
    # 4 frames first (2 a point), then each point brought to 10: decided in one round
    assert record["decided"] and record["open_points"] == []
    assert [r["frames"] for r in record["rounds"]] == [8, 8] and record["frames_per_layout"] == 20
    frames = pd.read_parquet(out / "frames.parquet")
    pos = frames[~frames["is_negative"]]
    assert len(pos) == 20 and pos["frame_id"].is_unique
    by_range = pos.groupby(pos["range_m"].round(3))["array_detected"].agg(["size", "mean"])
    assert list(by_range["size"]) == [10, 10] and list(by_range["mean"]) == [1.0, 0.0]
    assert (out / "rounds" / "1-0" / "results.parquet").is_file()
    assert json.loads((out / "adaptive.json").read_text()) == record
    # the summary is of all rounds: recall over 20 frames with its exact interval
    summary = pd.read_csv(out / "summary.csv")
    assert summary["positive_frames"].iloc[0] == 20 and summary["recall"].iloc[0] == pytest.approx(0.5)

    # run again: the same rounds, found done; nothing rendered again
    stamps = {p: p.stat().st_mtime_ns for p in (out / "frames").glob("*.png")}
    again = adaptive.run_until_decided(path, out, frame_budget=40, progress=False)
    assert again == record
    assert {p: p.stat().st_mtime_ns for p in (out / "frames").glob("*.png")} == stamps


def test_a_small_budget_stops_undecided_and_says_so(tmp_path):
    path = _scenario(tmp_path)
    record = adaptive.run_until_decided(path, tmp_path / "out", frame_budget=8, progress=False)
    assert not record["decided"] and "budget of 8 per layout spent" in record["reason"]
    assert record["frames_per_layout"] == 8 and sorted(record["open_points"]) == [0, 1]


def test_command_line_flags_go_together(tmp_path):
    cmd = [sys.executable, "-m", "deckmark", "bench", str(TINY), "-o", str(tmp_path / "o")]
    for extra, word in ((["--until-decided"], "--frame-budget"), (["--frame-budget", "10"], "--until-decided")):
        proc = subprocess.run(cmd + extra, capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert proc.returncode == 2 and word in proc.stderr and "Traceback" not in proc.stderr
    proc = subprocess.run(cmd + ["--until-decided", "--frame-budget", "3"], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert proc.returncode == 2 and "more than the budget of 3" in proc.stderr
    assert not (tmp_path / "o").exists()
