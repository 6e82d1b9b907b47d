"""The local cluster renders every frame before it scores any (bench/sweep.py's layout)."""

import math
from pathlib import Path

from deckmark.bench.sweep import run_scenario

TINY = Path(__file__).resolve().parents[1] / "scenarios" / "tiny-test.yaml"


def test_every_frame_is_rendered_before_the_first_part_is_scored(tmp_path):
    # tiny-test scores parts of 2 frames: scored as soon as their frames exist (the order
    # before), 4 of its 6 parts were written before its last frame on this machine
    out = run_scenario(TINY, tmp_path, progress=False)
    frames = [p.stat().st_mtime_ns for p in (tmp_path / "frames").glob("*.json")]
    parts = [p.stat().st_mtime_ns for p in (tmp_path / "parts").glob("*/manifest.json")]
    assert out.frames_rendered == len(frames) == 6 and len(parts) == out.parts_written > 1
    assert min(parts) > max(frames)
    assert math.isfinite(out.render_wall_s) and out.render_wall_s > 0
