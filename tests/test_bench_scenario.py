"""Scenario files: validation with clear errors, and the expansion into frames x configurations."""

from pathlib import Path

import pytest

from deckmark.errors import DeckmarkError
from deckmark.scenario import load_scenario
from deckmark.bench import scenario_run as sr

ROOT = Path(__file__).resolve().parents[1]
READY = sorted((ROOT / "scenarios").glob("*.yaml"))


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
    (_minimal(spp=0), "spp", "greater than or equal to 1"),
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
    # --frames thins the grid evenly, or repeats it with fresh draws
    thin = [p.overrides["pose.range_m"] for p in sr.frame_plans(sc.with_frames(3)) if p.layout == "a"]
    assert thin == [1.0, 2.0, 3.0]
    more = [p for p in sr.frame_plans(sc.with_frames(9)) if p.layout == "a"]
    assert [p.overrides["pose.range_m"] for p in more] == [1.0] * 3 + [2.0] * 3 + [3.0] * 3
    assert len({p.overrides["seed"] for p in more}) == 9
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
    # every frame through the render's own load_scene, every configuration through DetectorConfig
    plan = sr.build_plan(load_scenario(path))
    sc = plan.scenario
    assert len(plan.frames) == len(plan.scenes) == sc.positive_frames_per_layout * len(sc.layouts) + sc.negatives.frames
    assert len(set(plan.config_ids)) == len(plan.configs) >= len(sc.layouts)
    for f, scene in zip(plan.frames, plan.scenes):
        assert (scene.marker is None) == f.is_negative
        assert scene.seed == f.overrides["seed"]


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
