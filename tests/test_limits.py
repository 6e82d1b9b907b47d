"""The loaders, fuzzed: any input gives a result or one DeckmarkError, within a time and a memory
bound. (The bad inputs that used to hang, eat memory, crash or pass silently through the command
line are cases of the fault catalogue, tests/fault_cases.py.)"""

from __future__ import annotations

import time

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from deckmark import limits
from deckmark.errors import DeckmarkError

# -- the loaders, fuzzed: a result or one DeckmarkError, never another exception -------------

_json_values = st.recursive(st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats() | st.text(max_size=8),
                            lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=12), inner,
                                                                                        max_size=5),
                            max_leaves=25)


def _keys_of(model_fields: list[str]):
    return st.dictionaries(st.sampled_from(model_fields), _json_values, max_size=6)


FUZZ = settings(max_examples=150, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
FUZZ_PEAK_BYTES = 64 * 2**20   # Python allocations of one call; the blow-ups were gigabytes


def _within_bounds(call, *args, **kwargs):
    """``call``'s result or its one DeckmarkError (None), with its peak Python memory bounded
    (the time is bounded by hypothesis's deadline)."""
    import tracemalloc

    tracemalloc.start()
    try:
        return call(*args, **kwargs)
    except DeckmarkError:
        return None
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert peak < FUZZ_PEAK_BYTES, f"{call.__name__} peaked at {peak / 2**20:.0f} MiB"


@FUZZ
@given(st.text(max_size=300) | st.binary(max_size=300))
def test_document_loader_gives_content_or_one_error(text):
    _within_bounds(limits.load_document, text, source="fuzz", what="fuzz")


@FUZZ
@given(_keys_of(["name", "seed", "scene", "layouts", "sweep", "negatives", "detectors", "frames", "spp",
                 "armcost", "summary", "part_frames", "overrides", "reference", "pose_methods"]))
def test_scenario_loader_gives_a_scenario_or_one_error(data):
    from deckmark.scenario import load_scenario

    _within_bounds(load_scenario, data, source="fuzz.yaml")


@FUZZ
@given(_keys_of(["name", "seed", "camera", "sensor", "deck", "marker", "pose", "motion", "sun", "shadow",
                 "spray", "haze", "render"]))
def test_scene_loader_gives_a_scene_or_one_error(data):
    from deckmark.render.load import load_scene

    _within_bounds(load_scene, data, source="fuzz.yaml")


@FUZZ
@given(_keys_of(["format", "name", "layout", "nbits", "h", "codes", "ids", "ncodes", "generator"]))
def test_family_loader_gives_a_family_or_one_error(data):
    from deckmark.families.family import Family

    _within_bounds(Family.from_dict, data, source="fuzz.json")


@FUZZ
@given(_keys_of(["name", "tags", "units", "frame", "format", "description", "size_m"]))
def test_array_spec_loader_gives_a_spec_or_one_error(data):
    from deckmark.markers.spec import spec_from_dict

    _within_bounds(spec_from_dict, data, source="fuzz.array.json")


@FUZZ
@given(st.text(alphabet="0123456789-, x[]", max_size=40))
def test_id_ranges_give_ids_or_one_error_without_expanding(text):
    from deckmark.families.family import parse_ids

    t0 = time.monotonic()
    ids = _within_bounds(parse_ids, text)
    assert ids is None or len(ids) <= limits.MAX_IDS
    assert time.monotonic() - t0 < 1.0
