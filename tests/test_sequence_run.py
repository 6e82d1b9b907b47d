"""A tiny rendered sequence end to end: frames, libapriltag, the UKF, the tidy table, resuming."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest
import yaml

from deckmark.bench.sequence.metrics import dropouts, sequence_summary
from deckmark.bench.sequence.run import load_sequence_scenario, run_sequences
from deckmark.errors import DeckmarkError

TINY = {
    "name": "tiny-sequence", "seed": 3, "spp": 4,
    "scene": {"camera": {"preset": "jevois-ar0135-125deg", "width_px": 160, "height_px": 120},
              "marker": {"array": "tag36h11_24in"}, "sun": {"elevation_deg": 60.0, "azimuth_deg": 135.0}},
    "detector": {"family": "tag36h11", "nthreads": 1},
    "pose_method": "largest_tag",
    # 1 m behind and above the array (the camera about 1.25 m from it): the mount's 45 degrees puts it mid-image
    "trajectory": {"kind": "hover", "duration_s": 0.5, "point_m": [-1.0, 0.0, -1.0], "stride": 6,
                   "sway": {"sigma_m": [0.02, 0.02, 0.01]}},
    "conditions": ["5.2:2"],
    "part_frames": 2,
}


def test_dropouts_are_runs_without_updates():
    t = np.arange(8) * 0.1
    upd = np.array([0, 1, 1, 0, 0, 1, 0, 0], bool)
    got = dropouts(t, upd)
    assert len(got) == 2 and got[0][0] == pytest.approx(0.3) and got[0][1] == pytest.approx(0.2)
    assert got[1][1] == pytest.approx(0.1)


def test_tiny_sequence_runs_scores_and_resumes(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    table = run_sequences(path, tmp_path / "out")
    assert len(table) == 5 and list(table["frame_index"]) == list(range(5))
    assert np.allclose(np.diff(table["t_s"]), 6 / 48)
    # the 24-inch tag at 1.25 m is seen in every frame: the filter locks at once and follows
    assert table["detected"].all() and table["updated"].all() and (table["ids_detected"] == "0").all()
    assert (table["raw_pos_err_m"] < 0.1).all() and (table["range_m"].between(1.1, 1.4)).all()
    # the first update pulls the estimate from eq. 4.11's start to the measurement
    assert table["filt_pos_err_m"].iloc[-1] < 0.1 and table["sigma_pos_m"].iloc[-1] < table["sigma_pos_m"].iloc[0] * 1.01
    parts = sorted((tmp_path / "out" / "sequences" / "tiny-sequence" / "5.2-2").glob("part-*.parquet"))
    assert len(parts) == 3
    import cv2
    video = cv2.VideoCapture(str(tmp_path / "out" / "sequences" / "tiny-sequence" / "5.2-2.mp4"))
    assert video.get(cv2.CAP_PROP_FRAME_COUNT) == 5 and video.get(cv2.CAP_PROP_FPS) == pytest.approx(8.0)
    summary = pd.read_csv(tmp_path / "out" / "sequence_summary.csv")
    assert summary.loc[0, "frames"] == 5 and summary.loc[0, "time_to_first_lock_s"] == 0.0
    # the run says what it cost: five frames rendered now, CPU and wall seconds per frame
    assert summary.loc[0, "frames_run"] == 5 and summary.loc[0, "cpu_s"] > 0 and summary.loc[0, "wall_s"] > 0
    assert summary.loc[0, "cpu_s_per_frame"] == pytest.approx(summary.loc[0, "cpu_s"] / 5, rel=1e-4)   # the CSV keeps 6 digits
    assert summary.loc[0, "load_start"] >= 0
    # a rerun renders nothing and gives the same table; a part whose state is gone is redone
    state = parts[1].with_suffix("").with_suffix(".state.json")
    saved = json.loads(state.read_text())
    shutil.rmtree(tmp_path / "out" / "frames")
    again = run_sequences(path, tmp_path / "out")
    pd.testing.assert_frame_equal(again, table)
    assert not (tmp_path / "out" / "frames").exists()
    resumed = pd.read_csv(tmp_path / "out" / "sequence_summary.csv")
    assert resumed.loc[0, "frames_run"] == 0 and np.isnan(resumed.loc[0, "cpu_s_per_frame"])
    state.unlink()
    redone = run_sequences(path, tmp_path / "out")
    pd.testing.assert_frame_equal(redone, table)
    assert len(list((tmp_path / "out" / "frames").glob("*.png"))) == 2     # part 1's two frames only
    assert json.loads(state.read_text()) == saved
    assert pd.read_csv(tmp_path / "out" / "sequence_summary.csv").loc[0, "frames_run"] == 2
    row = sequence_summary(table)
    assert row["filt_pos_err_m_n"] == 5 and row["filt_pos_err_m_mean_lo"] <= row["filt_pos_err_m_mean"]


def test_sequence_scenario_checks(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**TINY, "conditions": ["5.9:1"]}))
    with pytest.raises(DeckmarkError):
        load_sequence_scenario(bad)
    bad.write_text(yaml.safe_dump({**TINY, "trajectory": {"kind": "loop"}}))
    with pytest.raises(DeckmarkError):
        load_sequence_scenario(bad)
    from deckmark.bench.sequence.run import build_trajectory
    with pytest.raises(DeckmarkError, match="sway"):
        build_trajectory({**TINY["trajectory"], "sway": {"sigma_yaw": 1.0}}, None, 0)
    # a value the trajectory refuses only when evaluated names the scenario file, before any frame
    bad.write_text(yaml.safe_dump({**TINY, "trajectory": {"kind": "tau", "duration_s": 1.0, "tau_dot": 1.5}}))
    with pytest.raises(DeckmarkError) as err:
        run_sequences(bad, tmp_path / "out")
    assert err.value.source == str(bad) and err.value.field == "trajectory.tau_dot"
    assert not list((tmp_path / "out").rglob("*.png"))


def test_irregular_sea_renders_the_trajectory_deck(tmp_path):
    # an irregular sea's phases come from the scene's seed: the run hands it to the trajectory,
    # and checks every rendered frame's deck and camera against the trajectory's
    path = tmp_path / "irregular.yaml"
    path.write_text(yaml.safe_dump({**TINY, "conditions": ["5.2:5"], "video": False}))
    table = run_sequences(path, tmp_path / "out", max_frames=2)
    assert len(table) == 2 and table["detected"].all() and (table["raw_pos_err_m"] < 0.1).all()


def test_overlay_leaves_out_outlines_too_far_to_draw():
    # a truth corner projected from just in front of the lens lies ~1e9 px out (the landing run's
    # outer tag near touchdown): drawn through int32 it would wrap into a stray line
    import warnings
    from deckmark.bench.sequence.video import _poly
    img = np.zeros((120, 160, 3), np.uint8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not _poly(img, [[10, 10], [2.3e9, 40], [50, -3e9], [10, 40]], (0, 200, 0))
        assert not _poly(img, [[10, 10], [np.nan, 40], [50, 50]], (0, 200, 0))
    assert img.max() == 0
    assert _poly(img, [[10, 10], [100, 10], [100, 80], [10, 80]], (0, 200, 0)) and img[10, 50, 1] > 0
