"""Faults of the machine, not of the input: a full disk and signals, on a real filesystem and
real child processes (a tiny scenario: 160x120 at 1 sample per pixel).

A full disk is a tmpfs mounted small (root only; skipped with the reason otherwise): the run
stops with one "cannot write ... (disk full)" line, leaves nothing half-written, and once the
mount is grown (space freed, nothing deleted) the same command finishes equal to a clean run.
SIGINT and SIGTERM at the render, the detect-and-score and the table-merging phases leave
nothing half-written, and the rerun resumes to a clean run's tables.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

from deckmark import store
from deckmark.bench.results import PART_FILES
from deckmark.bench.sweep import run_scenario
from deckmark.render.frame import cached_truth
from run_tables import assert_same_run

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "scenarios" / "tiny-test.yaml"
DECKMARK = [sys.executable, "-m", "deckmark"]
FRAMES, PARTS = 4, 8   # 3 ranges and a negative, each scored with 2 settings, a part per frame


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    data = yaml.safe_load(TINY.read_text())
    data.update(name="tiny-faults", part_frames=1, spp=1)
    data["sweep"] = {"grid": {"pose.range_m": [1.0, 2.0, 8.0]}, "samples": 1}
    data["negatives"]["frames"] = 1
    path = tmp_path_factory.mktemp("faults") / "tiny-faults.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def clean(scenario, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("clean")
    run_scenario(scenario, out, progress=False)
    return out



def _nothing_half_written(out: Path) -> None:
    """No temporary file or staging folder is left, and every frame and part there verifies."""
    stray = [p for p in out.rglob(".*") if ".claims" not in p.parts]
    assert not stray, stray
    frames = out / "frames"
    for truth in frames.glob("*.json") if frames.is_dir() else []:
        assert cached_truth(frames, truth.stem, report=False) is not None, truth
    parts = out / "parts"
    for part in parts.iterdir() if parts.is_dir() else []:
        if not part.name.startswith("."):
            assert store.verify_manifest(part, PART_FILES) == [], part
    for table in out.glob("*.parquet"):
        pd.read_parquet(table)


def _one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err and len(lines) == 1, err[-3000:]
    return lines[0]


# -- a full disk --------------------------------------------------------------------------------

class _SmallDisk:
    """A tmpfs of its own, mounted small; ``grow`` frees space without deleting a file."""

    def __init__(self, path: Path):
        self.path = path

    def _mount(self, kib: int, opts: str = "") -> None:
        proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"{opts}size={kib}k", "tmpfs", str(self.path)],
                              capture_output=True, text=True)
        if proc.returncode:
            pytest.skip(f"cannot mount a small tmpfs to fill (needs root): {proc.stderr.strip()}")

    def mount(self, kib: int) -> None:
        self._mount(kib)

    def grow(self, kib: int) -> None:
        self._mount(kib, "remount,")


@pytest.fixture
def small_disk(tmp_path):
    disk = _SmallDisk(tmp_path / "disk")
    disk.path.mkdir()
    yield disk
    subprocess.run(["umount", str(disk.path)], capture_output=True)


# 40 KiB fill up while the first frames are written (an EXR, a PNG or a truth JSON); 200 KiB
# hold every frame and fill up while parts are scored
@pytest.mark.parametrize("kib", [40, 200], ids=["while-rendering", "while-scoring"])
def test_a_full_disk_is_one_line_and_the_rerun_after_freeing_space_equals_a_clean_run(
        scenario, clean, small_disk, kib):
    small_disk.mount(kib)
    out = small_disk.path / "run"
    argv = DECKMARK + ["bench", str(scenario), "-o", str(out), "--no-progress"]
    full = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=180)
    line = _one_line(full.stderr)
    assert full.returncode == 2 and line.startswith("error: ") and "cannot write" in line and "disk full" in line
    assert not (out / "results.parquet").exists()
    _nothing_half_written(out)
    small_disk.grow(16 * 1024)
    again = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert again.returncode == 0, again.stderr[-3000:]
    _nothing_half_written(out)
    assert_same_run(out, clean)


def test_render_on_a_full_disk_is_one_line_and_resumes(small_disk, tmp_path):
    scene = tmp_path / "scene.yaml"
    scene.write_text(yaml.safe_dump({"camera": {"preset": "jevois-ar0135-125deg", "width_px": 160, "height_px": 120},
                                     "marker": {"array": "tag36h11_24in"}, "render": {"spp": 1}}))
    small_disk.mount(32)
    out = small_disk.path / "frames"
    argv = DECKMARK + ["render", str(scene), "-o", str(out), "--sweep", "pose.range_m=1,2,3,4", "--quiet"]
    full = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=180)
    line = _one_line(full.stderr)
    assert full.returncode == 2 and "cannot write" in line and "disk full" in line, line
    _nothing_half_written(out)
    small_disk.grow(8 * 1024)
    again = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert again.returncode == 0, again.stderr[-3000:]
    reference = tmp_path / "reference"
    subprocess.run(argv[:-4] + [str(reference), *argv[-3:]], cwd=ROOT, check=True, capture_output=True, timeout=180)
    pngs = sorted(p.name for p in (out / "frames").glob("*.png"))
    assert len(pngs) == 4 and pngs == sorted(p.name for p in (reference / "frames").glob("*.png"))
    for name in pngs:
        assert (out / "frames" / name).read_bytes() == (reference / "frames" / name).read_bytes(), name


# -- signals ----------------------------------------------------------------------------------

def _parts(out: Path) -> list[Path]:
    parts = out / "parts"
    return [p for p in parts.iterdir() if not p.name.startswith(".")] if parts.is_dir() else []


PHASES = {
    # a frame rendered and more to come
    "render": lambda out: len(list((out / "frames").glob("*.json"))) >= 1 if (out / "frames").is_dir() else False,
    # a part detected and scored, more to come
    "score": lambda out: len(_parts(out)) >= 1,
    # every part scored: the tables are being merged from them
    "merge": lambda out: len(_parts(out)) >= PARTS,
}


@pytest.mark.parametrize("phase, sig", [("render", signal.SIGINT), ("render", signal.SIGTERM),
                                        ("score", signal.SIGINT), ("merge", signal.SIGTERM)],
                         ids=["render-SIGINT", "render-SIGTERM", "score-SIGINT", "merge-SIGTERM"])
def test_a_signal_leaves_nothing_half_written_and_the_rerun_equals_a_clean_run(scenario, clean, tmp_path, phase,
                                                                               sig):
    out = tmp_path / "run"
    # Ctrl-C as a user's shell delivers it: a runner started in the background (a non-interactive
    # shell's "cmd &") passes SIGINT on ignored, and the child would never see it
    proc = subprocess.Popen(DECKMARK + ["bench", str(scenario), "-o", str(out), "--no-progress"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 240
    try:
        while proc.poll() is None and not PHASES[phase](out) and time.monotonic() < deadline:
            time.sleep(0.005)
        assert proc.poll() is None, f"the run ended before the {phase} phase could be interrupted"
        proc.send_signal(sig)
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=60)
        stopped_s = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    words = "interrupted" if sig == signal.SIGINT else "terminated"
    assert proc.returncode == (130 if sig == signal.SIGINT else 143), err[-3000:]
    assert _one_line(err) == f"{words}; rerun the same command to resume"
    assert stopped_s < 30
    assert not (out / "run.json").exists()  # written last: the run did not finish
    _nothing_half_written(out)
    # a frame is finished once its truth JSON is written, last
    done_frames = {p.name: p.stat().st_mtime_ns for p in (out / "frames").glob("*.png")
                   if p.with_suffix(".json").is_file()}
    done_parts = {p.name: (p / "results.parquet").stat().st_mtime_ns for p in _parts(out)}
    resumed = run_scenario(scenario, out, progress=False)
    # what was finished before the signal is kept, not made again
    assert resumed.frames_rendered == FRAMES - len(done_frames)
    assert {p.name: p.stat().st_mtime_ns for p in (out / "frames").glob("*.png") if p.name in done_frames} \
        == done_frames
    assert resumed.parts_skipped == len(done_parts)
    _nothing_half_written(out)
    assert_same_run(out, clean)
    assert json.loads((out / "run.json").read_text())


def test_the_fixtures_scenario_has_the_frames_and_parts_the_phases_count(clean):
    assert len(list((clean / "frames").glob("*.png"))) == FRAMES and len(_parts(clean)) == PARTS


# -- a cluster lost mid-run -------------------------------------------------------------------

def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_scheduler_killed_mid_run_is_one_line_and_the_rerun_equals_a_clean_run(scenario, clean, tmp_path):
    """A real scheduler and worker on 127.0.0.1; the scheduler is SIGKILLed once a frame is done."""
    dask = Path(sys.executable).with_name("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = open(tmp_path / "cluster.log", "wb")
    scheduler = subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                  "--no-dashboard"], cwd=ROOT, stdout=logs, stderr=logs, start_new_session=True)
    worker = subprocess.Popen([str(dask), "worker", address, "--nthreads", "1", "--nworkers", "1",
                               "--no-dashboard", "--host", "127.0.0.1", "--local-directory", str(tmp_path / "w")],
                              cwd=ROOT, stdout=logs, stderr=logs, start_new_session=True)
    out = tmp_path / "run"
    bench = None
    try:
        bench = subprocess.Popen(DECKMARK + ["bench", str(scenario), "-o", str(out), "--scheduler", address,
                                             "--no-progress"], cwd=ROOT, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True, start_new_session=True)
        deadline = time.monotonic() + 180
        while bench.poll() is None and not PHASES["render"](out) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert bench.poll() is None, bench.communicate()[1][-3000:]
        scheduler.kill()
        t0 = time.monotonic()
        _, err = bench.communicate(timeout=90)
        lost_s = time.monotonic() - t0
    finally:
        for proc in (bench, worker, scheduler):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
        logs.close()
    line = _one_line(err)
    assert bench.returncode == 2 and line.startswith("error: ") and "--scheduler" in line, err[-3000:]
    assert "failed mid-run" in line and "run the same command again to resume" in line
    assert lost_s < 60
    _nothing_half_written(out)
    # resumed on the in-process cluster: only what is missing is done, equal to a clean run
    resumed = run_scenario(scenario, out, progress=False)
    assert resumed.frames_rendered < FRAMES
    assert_same_run(out, clean)
