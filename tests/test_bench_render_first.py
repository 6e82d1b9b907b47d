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


def test_auto_spp_renders_every_frame_at_the_measured_count(tmp_path):
    # spp="auto": the fewest samples that keep the Monte Carlo noise under 0.4 of the sensor's
    # on the plan's nearest and farthest frames, measured, and every frame rendered at it
    import json

    from deckmark.bench.scenario_run import build_plan
    from deckmark.render.frame import measured_noise_ratio
    from deckmark.render.samples import NOISE_RATIO
    from deckmark.scenario import load_scenario

    out = run_scenario(TINY, tmp_path, spp="auto", progress=False)
    counts = {(r["spp"], r["edge_spp"]) for r in (json.loads(p.read_text())["render"]
                                                   for p in (tmp_path / "frames").glob("*.json"))}
    assert out.frames_rendered == 6 and len(counts) == 1
    spp, edge_spp = counts.pop()
    plan = build_plan(load_scenario(TINY))
    positives = [s for f, s in zip(plan.frames, plan.scenes) if not f.is_negative]
    probes = [min(positives, key=lambda s: s.pose.range_m), max(positives, key=lambda s: s.pose.range_m)]

    def at(s, n, m):
        return s.model_copy(update={"render": s.render.model_copy(update={"spp": n, "edge_spp": m})})

    assert max(measured_noise_ratio(at(s, spp, edge_spp), spp) for s in probes) <= NOISE_RATIO
    # the cheaper choices would not do: the first pass alone, or half its samples with the same edges
    assert max(measured_noise_ratio(at(s, spp, None), spp) for s in probes) > NOISE_RATIO or edge_spp is None
    if edge_spp is None and spp > 4:
        assert max(measured_noise_ratio(at(s, spp // 2, None), spp // 2) for s in probes) > NOISE_RATIO
    # the choice is kept in the run folder and named in run.json and every frame's truth
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["spp"] == spp and meta["edge_spp"] == edge_spp and meta["spp_auto"]["target_noise_ratio"] == NOISE_RATIO
    assert meta["mean_spp"] >= spp
    assert len(list((tmp_path / "spp_auto").glob("*.json"))) == 1


def test_a_resumed_auto_run_measures_nothing_again(tmp_path):
    # the scenario's own spp: auto; a second run finds the choice (and every frame) in the folder
    import json

    from deckmark.render.frame import SPP_AUTO_DIR
    from deckmark.scenario import load_scenario

    sc = load_scenario(TINY)
    sc = sc.model_copy(update={"spp": "auto", "target_noise_ratio": 0.6})
    first = run_scenario(sc, tmp_path, progress=False)
    (choice,) = (tmp_path / SPP_AUTO_DIR).glob("*.json")
    stamp = choice.stat().st_mtime_ns
    again = run_scenario(sc, tmp_path, progress=False)
    assert first.frames_rendered == 6 and again.frames_rendered == 0
    assert choice.stat().st_mtime_ns == stamp
    truth = json.loads(next((tmp_path / "frames").glob("*.json")).read_text())
    assert truth["render"]["spp_auto"]["target_noise_ratio"] == 0.6
    assert truth["render"]["spp"] == json.loads(choice.read_text())["spp"]
