"""Scenario files: validation with clear errors, and the expansion into frames x configurations."""

import itertools
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from deckmark.errors import DeckmarkError
from deckmark.scenario import load_scenario
from deckmark.bench import scenario_run as sr
from ready_scenarios import BENCH as READY, SEQUENCES, missing_extras

ROOT = Path(__file__).resolve().parents[1]


def _minimal(**extra):
    return {"name": "t", "scene": {"marker": {"array": "tag36h11_24in"}},
            "layouts": [{"name": "a", "detector": {"family": "tag36h11"}}], **extra}


def test_ready_scenarios_load():
    names = {p.stem for p in READY}
    assert {"thesis-hover", "thesis-approach", "range-sweep", "tilt-sweep", "spray-sweep", "shadow-sweep",
            "sun-sweep", "lens-sweep", "negatives", "tiny-test"} <= names
    for path in READY:
        sc = load_scenario(path)
        assert sc.name == path.stem and sc.source == str(path)


@pytest.mark.parametrize("data, field, words", [
    ({"name": "t", "layouts": [{"name": "a"}]}, "scene", "missing"),
    (_minimal(sweep={"grdi": {}}), "sweep.grdi", "unknown field"),
    (_minimal(sweep={"grid": {"pose.range_m": []}}), "sweep.grid", "non-empty list"),
    (_minimal(sweep={"random": {"pose.range_m": {"uniform": [3, 1]}}}), "sweep.random.pose.range_m", "low <= high"),
    (_minimal(sweep={"random": {"x": {"uniform": [0, 1], "choice": [1]}}}), "sweep.random.x", "exactly one"),
    (_minimal(spp=0), "spp", "from 1 to 4096 or 'auto'"),
    (_minimal(spp="some"), "spp", "'auto'"),
    (_minimal(target_noise_ratio=0), "target_noise_ratio", "greater than 0"),
    (_minimal(layouts=[]), "layouts", "at least 1"),
    (_minimal(layouts=[{"name": "a"}, {"name": "a"}]), None, "unique"),
    (_minimal(layouts=[{"name": "negatives"}]), None, "reserved"),
    (_minimal(pose_methods=["best"]), "pose_methods.0", "largest_tag"),
    (_minimal(detectors={"grid": {"bits_corrected": [0, 1]}},
              layouts=[{"name": "a", "detector": {"bits_corrected": 2}}]), None, "one place"),
    (_minimal(overrides={"pose range": 1}), "overrides", "dotted field name"),
])
def test_bad_scenarios_name_the_field(data, field, words):
    with pytest.raises(DeckmarkError) as err:
        load_scenario(data, source="bad.yaml")
    text = str(err.value)
    assert text.startswith("bad.yaml") and words in text
    if field:
        assert f"field '{field}'" in text


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(DeckmarkError, match="no such scenario file"):
        load_scenario(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(DeckmarkError, match="not valid YAML"):
        load_scenario(bad)


def test_expansion_grid_random_seeds_and_resizing():
    sc = load_scenario(_minimal(
        seed=7, layouts=[{"name": "a", "scene": {"marker.array": "A"}}, {"name": "b", "scene": {"marker.array": "B"}}],
        sweep={"grid": {"pose.range_m": [1.0, 2.0, 3.0]}, "random": {"sun.elevation_deg": {"uniform": [10, 80]}},
               "samples": 2},
        negatives={"frames": 3, "random": {"deck.clutter": {"choice": [0, 5]}}}), source="t.yaml")
    plans = sr.frame_plans(sc)
    a = [p for p in plans if p.layout == "a"]
    b = [p for p in plans if p.layout == "b"]
    neg = [p for p in plans if p.is_negative]
    assert len(a) == len(b) == 6 and len(neg) == 3
    assert [p.overrides["pose.range_m"] for p in a] == [1.0, 1.0, 2.0, 2.0, 3.0, 3.0]
    # like for like: layouts share the conditions and seeds, only the marker differs
    for pa, pb in zip(a, b):
        assert {k: v for k, v in pa.overrides.items() if k != "marker.array"} == \
               {k: v for k, v in pb.overrides.items() if k != "marker.array"}
        assert (pa.overrides["marker.array"], pb.overrides["marker.array"]) == ("A", "B")
    assert len({p.overrides["seed"] for p in a}) == 6
    assert all(10 <= p.overrides["sun.elevation_deg"] <= 80 for p in a)
    assert all(p.overrides["marker"] is None and p.overrides["deck.clutter"] in (0, 5) for p in neg)
    assert {p.overrides["seed"] for p in neg}.isdisjoint({p.overrides["seed"] for p in a})
    # deterministic
    assert [p.overrides for p in sr.frame_plans(sc)] == [p.overrides for p in plans]
    # --frames a multiple of the grid repeats each point, with fresh draws and seeds
    once = [p.overrides["pose.range_m"] for p in sr.frame_plans(sc.with_frames(3)) if p.layout == "a"]
    assert once == [1.0, 2.0, 3.0]
    more = [p for p in sr.frame_plans(sc.with_frames(9)) if p.layout == "a"]
    assert [p.overrides["pose.range_m"] for p in more] == [1.0] * 3 + [2.0] * 3 + [3.0] * 3
    assert len({p.overrides["seed"] for p in more}) == 9
    # otherwise the grid is sampled stratified, never cut short: fewer frames than points
    # take distinct points, more take every point and spread the rest
    two = [p.overrides["pose.range_m"] for p in sr.frame_plans(sc.with_frames(2)) if p.layout == "a"]
    assert len(set(two)) == 2 and two == sorted(two)
    four = [p.overrides["pose.range_m"] for p in sr.frame_plans(sc.with_frames(4)) if p.layout == "a"]
    assert sorted(Counter(four).values()) == [1, 1, 2] and four == sorted(four)
    assert len([p for p in sr.frame_plans(sc.with_frames(negatives=0)) if p.is_negative]) == 0
    with pytest.raises(DeckmarkError, match="--frames"):
        sc.with_frames(0)


def test_mapping_values_are_not_shared_between_frames():
    sc = load_scenario(_minimal(sweep={"grid": {"motion": [{"sea_state": 3}]}, "samples": 2,
                                       "random": {"motion.time_s": {"uniform": [0, 30]}}}), source="t.yaml")
    p0, p1 = sr.frame_plans(sc)
    p0.overrides["motion"]["time_s"] = 99.0
    assert "time_s" not in p1.overrides["motion"]


def test_config_expansion_per_layout():
    sc = load_scenario(_minimal(
        layouts=[{"name": "a", "detector": {"family": "tag36h11"}},
                 {"name": "g", "detector": {"detector": "aruco", "family": "aruco:DICT_4X4_50"}, "grid": {}}],
        detectors={"base": {"quad_decimate": 1.0}, "grid": {"bits_corrected": [0, 1, 2]}}), source="t.yaml")
    plans = sr.config_plans(sc)
    a = [c for c in plans if c.layout == "a"]
    g = [c for c in plans if c.layout == "g"]
    assert [c.settings["bits_corrected"] for c in a] == [0, 1, 2]
    assert all(c.settings["quad_decimate"] == 1.0 and c.settings["family"] == "tag36h11" for c in a)
    assert len(g) == 1 and g[0].settings["detector"] == "aruco"


@pytest.mark.parametrize("path", READY, ids=[p.stem for p in READY])
def test_ready_scenarios_validate_against_the_render_and_detectors(path):
    # every frame through the render's own load_scene, every configuration through DetectorConfig;
    # a scenario of an optional extra's detector (Napa, a noncommercial licence) needs the extra
    extras = missing_extras(path)
    if extras:
        pytest.skip(f"{path.name} needs the optional extra(s) {extras}, not installed here")
    plan = sr.build_plan(load_scenario(path))
    sc = plan.scenario
    assert len(plan.frames) == len(plan.scenes) == sc.positive_frames_per_layout * len(sc.layouts) + sc.negatives.frames
    assert len(set(plan.config_ids)) == len(plan.configs) >= len(sc.layouts)
    for f, scene in zip(plan.frames, plan.scenes):
        assert (scene.marker is None) == f.is_negative
        assert scene.seed == f.overrides["seed"]


@pytest.mark.parametrize("path", SEQUENCES, ids=[p.stem for p in SEQUENCES])
def test_sequence_scenarios_load_as_sequences_and_are_refused_as_grids(path):
    from deckmark.bench.sequence.run import load_sequence_scenario

    sc = load_sequence_scenario(path)
    assert sc["trajectory"]["kind"] and sc["conditions"]
    # a grid run of a sequence scenario says what to run instead, in one line
    with pytest.raises(DeckmarkError) as err:
        load_scenario(path)
    assert "deckmark sequence" in str(err.value) and err.value.field == "trajectory"


def test_render_rejects_a_bad_override_naming_frame_and_field():
    sc = load_scenario(_minimal(sweep={"grid": {"pose.range_m": [1.0, -2.0]}}), source="t.yaml")
    with pytest.raises(DeckmarkError) as err:
        sr.build_plan(sc)
    text = str(err.value)
    assert text.startswith("t.yaml") and "pose.range_m" in text and "frame a/1" in text


def test_random_detector_configurations_are_seeded():
    sc = load_scenario(_minimal(detectors={"grid": {"bits_corrected": [0, 1]}, "samples": 3,
                                           "random": {"quad_sigma": {"uniform": [0.0, 1.5]},
                                                      "quad_decimate": {"choice": [1.0, 2.0, 3.0]}}}), source="t.yaml")
    plans = sr.config_plans(sc)
    assert len(plans) == 6 and [c.settings["bits_corrected"] for c in plans] == [0, 0, 0, 1, 1, 1]
    assert all(0.0 <= c.settings["quad_sigma"] <= 1.5 and c.settings["quad_decimate"] in (1.0, 2.0, 3.0)
               for c in plans)
    assert len({c.settings["quad_sigma"] for c in plans}) == 6
    assert [c.settings for c in sr.config_plans(sc)] == [c.settings for c in plans]
    with pytest.raises(DeckmarkError, match="samples > 1"):
        load_scenario(_minimal(detectors={"samples": 2}), source="t.yaml")


def test_an_oversized_decode_table_is_refused_before_rendering(tmp_path):
    # the full tagCustom48h12 family at 2 bits asks libapriltag 3.4.5 for 4.67 GB
    import yaml
    from deckmark.bench.scenario_run import build_plan
    from deckmark.scenario import load_scenario
    data = yaml.safe_load(open(ROOT / "scenarios" / "tiny-test.yaml"))
    data["scene"]["marker"] = {"array": "thesis_48h12_24in"}
    data["layouts"] = [{"name": "full-48h12", "scene": {"marker.array": "thesis_48h12_24in"},
                        "detector": {"family": "tagCustom48h12", "bits_corrected": 2}}]
    data.pop("detectors", None)
    path = tmp_path / "big.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(DeckmarkError, match="decode table"):
        build_plan(load_scenario(path))
    assert not (tmp_path / "frames").exists()


def test_identical_configurations_are_refused_naming_both():
    # a grid that repeats a value gives two configurations with one id: their parts would collide
    sc = load_scenario(_minimal(detectors={"grid": {"bits_corrected": [1, 0, 1]}}), source="t.yaml")
    with pytest.raises(DeckmarkError) as err:
        sr.build_plan(sc)
    assert err.value.field == "detectors.grid" and "configurations 0 and 2 are identical" in err.value.message


# -- the sampling design of --frames ---------------------------------------------------------

def _old_design(G, n):
    """The design before stratification: frame i at grid point floor(i * G / n)."""
    return [(i * G) // n for i in range(n)]


def test_lens_sweep_five_frames_cover_every_camera_and_every_range():
    # 5 cameras x 5 ranges, range the inner axis: five frames used to be five cameras at 1 m
    sc = load_scenario(ROOT / "scenarios" / "lens-sweep.yaml").with_frames(5)
    grid = sc.sweep.grid
    for layout in sc.layouts:
        frames = [p for p in sr.frame_plans(sc) if p.layout == layout.name]
        assert len(frames) == 5
        cameras = [grid["camera"].index(p.overrides["camera"]) for p in frames]
        ranges = [p.overrides["pose.range_m"] for p in frames]
        assert sorted(cameras) == [0, 1, 2, 3, 4]
        assert sorted(ranges) == sorted(grid["pose.range_m"])
    # and both layouts see the same five conditions
    a, b = ([p.overrides for p in sr.frame_plans(sc) if p.layout == layout.name] for layout in sc.layouts)
    assert [{k: v for k, v in x.items() if k != "marker.array"} for x in a] == \
           [{k: v for k, v in x.items() if k != "marker.array"} for x in b]


def test_lens_sweep_full_grid_is_unchanged():
    # the scenario's own 25 frames: exactly the design cached results were made with
    sc = load_scenario(ROOT / "scenarios" / "lens-sweep.yaml")
    points = list(itertools.product(sc.sweep.grid["camera"], sc.sweep.grid["pose.range_m"]))
    frames = [p for p in sr.frame_plans(sc) if p.layout == sc.layouts[0].name]
    assert [(p.overrides["camera"], p.overrides["pose.range_m"]) for p in frames] == points
    assert [p.overrides["seed"] for p in frames] == [sr.frame_seed(sc.seed, 0, i) for i in range(25)]


shapes = st.lists(st.integers(1, 6), min_size=1, max_size=4).filter(lambda s: math.prod(s) <= 400)


@settings(max_examples=200, deadline=None)
@given(sizes=shapes, n=st.integers(1, 900), seed=st.integers(0, 2**40))
def test_design_is_balanced_on_every_axis(sizes, n, seed):
    G = math.prod(sizes)
    design = sr.grid_design(sizes, n, seed, 0)
    assert len(design) == n and np.all(np.diff(design) >= 0) and design.min() >= 0 and design.max() < G
    per_point = np.bincount(design, minlength=G)
    full, left = divmod(n, G)
    # the whole grid n // G times, the rest on distinct points
    assert set(per_point.tolist()) <= {full, full + 1} and int((per_point == full + 1).sum()) == left
    coords = np.stack(np.unravel_index(design, sizes), axis=1)
    for axis, m in enumerate(sizes):
        counts = np.bincount(coords[:, axis], minlength=m)
        assert counts.max() - counts.min() <= 1, (axis, counts)
        if left >= max(sizes):
            extra = np.bincount(np.unravel_index(np.flatnonzero(per_point > full), sizes)[axis], minlength=m)
            assert extra.min() >= 1  # the leftover frames alone cover every value of every axis
    assert np.array_equal(design, sr.grid_design(sizes, n, seed, 0))  # from the seed alone


@settings(max_examples=100, deadline=None)
@given(sizes=shapes, k=st.integers(1, 5), seed=st.integers(0, 2**31))
def test_multiples_of_the_grid_keep_the_old_design(sizes, k, seed):
    G = math.prod(sizes)
    assert sr.grid_design(sizes, k * G, seed, 0).tolist() == _old_design(G, k * G)


@settings(max_examples=100, deadline=None)
@given(sizes=shapes, count=st.integers(0, 400), seed=st.integers(0, 2**31))
def test_balanced_points_are_distinct_and_balanced(sizes, count, seed):
    count = min(count, math.prod(sizes))
    points = sr.balanced_points(sizes, count, np.random.default_rng(seed))
    assert points.shape == (count, len(sizes))
    assert len({tuple(p) for p in points.tolist()}) == count
    for axis, m in enumerate(sizes):
        counts = np.bincount(points[:, axis], minlength=m)
        assert counts.max() - counts.min() <= 1
        assert (counts >= 1).all() == (count >= m)


def test_balanced_points_refuse_impossible_requests():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="count <= 6"):
        sr.balanced_points([2, 3], 7, rng)
    with pytest.raises(ValueError, match="at least one value"):
        sr.balanced_points([2, 0], 0, rng)


def test_leftover_points_depend_on_the_seed_and_spread_a_single_axis():
    # 4 of 12 ranges: one in each third of the axis (a stratified draw), the offset from the seed
    picks = {tuple(sr.grid_design([12], 4, seed, 0).tolist()) for seed in range(20)}
    assert len(picks) > 1
    for p in picks:
        assert [i // 3 for i in p] == [0, 1, 2, 3]
    # positives and negatives draw their leftover points apart
    assert any(sr.grid_design([12], 4, seed, 0).tolist() != sr.grid_design([12], 4, seed, 1).tolist()
               for seed in range(5))


@settings(max_examples=30, deadline=None)
@given(sizes=st.lists(st.integers(1, 4), min_size=1, max_size=3), n=st.integers(1, 60), seed=st.integers(0, 2**31))
def test_seeds_and_random_draws_stay_per_frame_index(sizes, n, seed):
    from deckmark.scenario import RandomParam, Sweep

    sweep = Sweep(grid={f"axis{k}.value": list(range(m)) for k, m in enumerate(sizes)},
                  random={"sun.elevation_deg": RandomParam(uniform=(10.0, 80.0))})
    frames = sr.sweep_overrides(sweep, n, seed, 0)
    design = sr.grid_design(sizes, n, seed, 0)
    for i, values in enumerate(frames):
        assert values["seed"] == sr.frame_seed(seed, 0, i)
        expected = float(np.random.default_rng(values["seed"]).uniform(10.0, 80.0))
        assert values["sun.elevation_deg"] == expected
        assert tuple(values[f"axis{k}.value"] for k in range(len(sizes))) == \
               tuple(int(c) for c in np.unravel_index(design[i], sizes))


def test_tiny_scenario_single_frame_is_its_cached_one_metre_frame():
    # tests/test_bench_e2e.py resizes the tiny scenario to one frame and finds it in the cache of
    # the full run: the leftover draw of seed 3 must keep picking frame 0's point, 1 m
    sc = load_scenario(ROOT / "scenarios" / "tiny-test.yaml")
    full = [p.overrides for p in sr.frame_plans(sc) if not p.is_negative]
    one = [p.overrides for p in sr.frame_plans(sc.with_frames(1, 0))]
    assert one == [full[0]] and one[0]["pose.range_m"] == 1.0


def test_emulated_frames_span_the_ranges():
    from deckmark.bench.sweep import _armcost_sample

    ranges = [r for r in (1.0, 2.0, 4.0, 8.0) for _ in range(6)]
    pick = _armcost_sample(ranges, 10)
    assert len(pick) == 10
    per_range = {r: sum(1 for i in pick if ranges[i] == r) for r in (1.0, 2.0, 4.0, 8.0)}
    # dealt in turn: every range, as evenly as possible (nearest first for the remainder)
    assert per_range == {1.0: 3, 2.0: 3, 4.0: 2, 8.0: 2}
    assert _armcost_sample(ranges, 100) == set(range(len(ranges)))
    assert _armcost_sample(ranges, 0) == set() and _armcost_sample([], 5) == set()


def test_spp_auto_and_its_target_have_defaults():
    sc = load_scenario(_minimal(spp="auto"), source="t.yaml")
    assert sc.spp == "auto" and sc.target_noise_ratio == 0.4   # the default ratio
    assert load_scenario(_minimal(), source="t.yaml").spp is None
