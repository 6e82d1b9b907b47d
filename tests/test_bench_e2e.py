"""End to end: the tiny scenario rendered (Mitsuba, 160x120), detected (libapriltag), scored.

Also: an interrupted run (SIGKILL) resumed gives the results of an uninterrupted one without
rendering any frame twice, and a real ``distributed.LocalCluster`` of 2 worker processes gives
the same results as the default in-process cluster.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

from deckmark.bench import schema
from deckmark.bench.results import table_columns
from deckmark.bench.sweep import run_scenario
from deckmark.scenario import load_scenario
from run_tables import assert_same_run

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "scenarios" / "tiny-test.yaml"
DECKMARK = [sys.executable, "-m", "deckmark"]

# Columns that measure this machine's wall time, not the result: they differ run to run.


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny")
    proc = subprocess.run(DECKMARK + ["bench", str(TINY), "-o", str(out), "--no-progress"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, proc.stdout


def _tables(out):
    return {name: pd.read_parquet(out / f"{name}.parquet") for name in ("results", "frames", "poses")}


def test_outputs_have_the_documented_columns(tiny_run):
    out, stdout = tiny_run
    for name in ("results.parquet", "frames.parquet", "poses.parquet", "summary.csv", "recall_vs_range.csv",
                 "hamming_tradeoff.csv", "pose_by_wave.csv", "run.json", "scenario.json"):
        assert (out / name).is_file(), name
    tables = _tables(out)
    for name, df in tables.items():
        assert schema.check_columns(name, df.columns) == []
        assert list(df.columns) == list(table_columns(name))
    summary = pd.read_csv(out / "summary.csv")
    assert schema.check_columns("summary", summary.columns) == []
    run = json.loads((out / "run.json").read_text())
    assert run["scenario"] == "tiny-test" and run["frames"] == 6 and run["spp"] == 16
    assert run["camera"] == "jevois-ar0135-125deg" and run["render_variant"]
    assert {"machine", "deckmark_version", "started_utc", "finished_utc"} <= set(run)
    assert json.loads((out / "scenario.json").read_text()) == load_scenario(TINY).to_dict()
    assert "recall" in stdout and "tag36h11" in stdout  # the printed summary table


def test_recall_pose_and_negatives(tiny_run):
    out, _ = tiny_run
    t = _tables(out)
    fr = t["frames"]
    assert len(fr) == 2 * 6  # 2 configurations x (4 positives + 2 negatives)
    pos = fr[~fr["is_negative"]]
    near, far = pos[pos["range_m"].round(3) == 1.0], pos[pos["range_m"].round(3) == 8.0]
    assert len(near) == 4 and len(far) == 4
    # face-on at 1 m a cell is about 5.7 px: found every time, with either bits setting
    assert near["array_detected"].all()
    # at 8 m a cell is under one pixel: never found
    res = t["results"]
    tags = res[res["row_kind"] == "tag"]
    far_tags = tags[tags["frame_id"].isin(far["frame_id"])]
    assert (far_tags["px_per_bit"] < 1.0).all() and not far_tags["detected"].any()
    assert not far["array_detected"].any()
    near_tags = tags[tags["frame_id"].isin(near["frame_id"])]
    assert (near_tags["px_per_bit"] > 5.0).all()
    assert (near_tags["hamming"] == 0).all() and (near_tags["corner_err_px"] < 1.0).all()
    # pose at 1 m, face-on: errors small (a 47 px tag at 160x120)
    po = t["poses"]
    near_pose = po[po["frame_id"].isin(near["frame_id"])]
    assert set(near_pose["pose_method"]) == {"largest_tag", "joint"}
    assert near_pose["pose_ok"].all() and (near_pose["trans_err_m"] < 0.05).all()
    assert (near_pose["rot_err_deg"] < 3.0).all() and not near_pose["flip"].any()
    assert not po[po["frame_id"].isin(far["frame_id"])]["pose_ok"].any()
    # negatives give no detections at bits corrected 0
    neg0 = fr[fr["is_negative"] & (fr["bits_corrected"] == 0)]
    assert len(neg0) == 2 and (neg0["false_positives"] == 0).all()
    assert (res[res["row_kind"] == "false_positive"].shape[0]) == int(fr["false_positives"].sum())
    summary = pd.read_csv(out / "summary.csv")
    assert (summary["recall"] == 0.5).all() and (summary["max_reliable_range_m"] == 1.0).all()
    assert (summary["false_positives_per_frame"][summary["bits_corrected"] == 0] == 0).all()


def test_rerun_does_nothing_and_rewrites_no_part(tiny_run, tmp_path):
    out, _ = tiny_run
    parts = sorted(p for p in (out / "parts").iterdir() if not p.name.startswith("."))  # not .claims
    stamps = {p: (p / "results.parquet").stat().st_mtime_ns for p in parts}
    before = _tables(out)
    result = run_scenario(TINY, out, progress=False)
    assert result.frames_rendered == 0 and result.parts_written == 0 and result.parts_skipped == len(parts)
    assert {p: (p / "results.parquet").stat().st_mtime_ns for p in parts} == stamps
    for name, df in _tables(out).items():
        pd.testing.assert_frame_equal(df, before[name])


def test_bad_scenario_writes_nothing(tmp_path):
    data = yaml.safe_load(TINY.read_text())
    data["sweep"]["grid"] = {"pose.rnage_m": [1.0]}
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    proc = subprocess.run(DECKMARK + ["bench", str(bad), "-o", str(out)], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: ") and "pose.rnage_m" in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()



def _resume_scenario(tmp_path):
    # more, smaller parts than tiny-test so that the kill lands midway
    data = yaml.safe_load(TINY.read_text())
    data.update(name="tiny-resume", part_frames=1)
    data["sweep"]["grid"] = {"pose.range_m": [1.0, 2.0, 8.0]}
    path = tmp_path / "tiny-resume.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _kill_when(scenario, out, done) -> None:
    """Start ``deckmark bench`` on ``scenario`` and SIGKILL it as soon as ``done()`` holds."""
    proc = subprocess.Popen(DECKMARK + ["bench", str(scenario), "-o", str(out), "--no-progress"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline:
            if done() or proc.poll() is not None:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be interrupted"
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "results.parquet").exists()


def test_killed_run_resumes_to_the_same_results(tmp_path):
    scenario = _resume_scenario(tmp_path)
    out = tmp_path / "killed"
    total_frames = 3 * 2 + 2

    def frames_done():
        # a frame is finished once its truth JSON is written (last, see render.output); the kill
        # may land between its PNG and its JSON, and such a frame is rightly rendered again
        return {p: p.stat().st_mtime_ns for p in (out / "frames").glob("*.png") if p.with_suffix(".json").is_file()}

    def parts_done():
        return {p: (p / "results.parquet").stat().st_mtime_ns for p in (out / "parts").glob("*")
                if not p.name.startswith(".") and (p / "results.parquet").is_file()} if (out / "parts").is_dir() else {}

    # the bench renders every frame before it scores any: killed once while rendering, once
    # while scoring (the second run renders only the frames the first did not finish)
    _kill_when(scenario, out, lambda: len(frames_done()) >= 2)
    first = frames_done()
    assert 0 < len(first) < total_frames and not parts_done()
    _kill_when(scenario, out, lambda: len(parts_done()) >= 2)
    assert {p: t for p, t in frames_done().items() if p in first} == first
    frames_kept, parts_kept = frames_done(), parts_done()
    assert len(frames_kept) == total_frames and parts_kept
    resumed = run_scenario(scenario, out, progress=False)
    # nothing finished is rendered again or rewritten
    assert resumed.frames_rendered == total_frames - len(frames_kept)
    assert {p: p.stat().st_mtime_ns for p in frames_kept} == frames_kept
    assert {p: (p / "results.parquet").stat().st_mtime_ns for p in parts_kept} == parts_kept
    assert resumed.parts_skipped >= len(parts_kept)
    assert len(list((out / "frames").glob("*.png"))) == total_frames
    # an uninterrupted run on the same (cached) frames gives the same results
    clean = tmp_path / "clean"
    full = run_scenario(scenario, clean, frames_dir=out, progress=False)
    assert full.frames_rendered == 0 and full.parts_skipped == 0
    assert_same_run(out, clean)


def test_dask_local_cluster_of_processes_gives_the_same_results(tiny_run, tmp_path):
    from distributed import Client, LocalCluster

    out, _ = tiny_run
    other = tmp_path / "dask"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        # the --scheduler path: the bench connects to the cluster by its address
        # the workers render the frames themselves (same content hashes, same pixels) and score them
        result = run_scenario(load_scenario(TINY), other, scheduler=cluster.scheduler_address, progress=False)
        workers = client.scheduler_info()["workers"]
        scored_on = {w for w in client.run(lambda: __import__("os").getpid()).values()}
    assert len(workers) == 2 and os.getpid() not in scored_on
    assert result.frames_rendered == 6 and result.parts_written == 6
    assert sorted(p.name for p in (other / "frames").glob("*.png")) == sorted(p.name for p in (out / "frames").glob("*.png"))
    assert_same_run(out, other)
    assert json.loads((other / "run.json").read_text())["scheduler"] == cluster.scheduler_address


def test_emulated_cost_of_a_sampled_frame(tiny_run, tmp_path):
    from deckmark.bench.armcost.toolchain import find_tools
    from deckmark.errors import MissingToolError

    try:
        find_tools()
    except MissingToolError as exc:
        pytest.skip(f"ARM cross tools not installed (scripts/setup.d/30-armcost.sh installs them): {exc}")
    out, _ = tiny_run
    data = yaml.safe_load(TINY.read_text())
    data.update(armcost={"enabled": True, "frames_per_config": 1}, detectors={"grid": {"bits_corrected": [0]}})
    sc = load_scenario(data, source=str(TINY)).with_frames(1, 0)
    result = run_scenario(sc, tmp_path / "cost", frames_dir=out, progress=False)
    assert result.frames_rendered == 0  # the 1 m frame of the tiny run
    fr = result.tables["frames"]
    assert len(fr) == 1 and bool(fr["emulated"].iloc[0])
    row = fr.iloc[0]
    assert row["emulated_time_s"] > 0 and row["emulated_fps"] == pytest.approx(1 / row["emulated_time_s"])
    assert row["peak_rss_mb"] > 0 and row["instructions_critical_path"] > 0
    assert bool(row["fits_budget"]) == (row["emulated_fps"] >= 48 and row["peak_rss_mb"] <= 256)
    s = result.summary.iloc[0]
    assert s["emulated_frames"] == 1 and s["emulated_fps_median"] == pytest.approx(row["emulated_fps"])
