"""deckmark: a synthetic-image benchmark and fiducial design suite for ship-deck landing.

The spine (this package) holds what every area shares: errors, units, frames and
transforms, content-hashed atomic file output and the command line. It imports none
of the areas (``deckmark.families``, ``markers``, ``render``, ``bench``, ``reports``).

``import deckmark as dm`` also gives the Python API, ``deckmark.api`` (``dm.load_family``,
``dm.render_frame``, ``dm.detect``, ``dm.run_bench``, ``dm.load_results``,
``dm.recall_by_range``, ``dm.make_report`` ...): the names below are looked up in that
module when first used, by name, as the command line loads its sub-commands, so importing
``deckmark`` imports no area and the spine holds no import of one.
"""

__version__ = "0.1.0"

# The public names of deckmark.api, resolved on first use (tests/test_api.py checks that this
# list is deckmark.api.__all__).
API_MODULE = "deckmark.api"
API_NAMES = (
    "SCENARIOS_DIR", "REPORT_KINDS", "DeckmarkError",
    "load_family", "family_theory",
    "load_scene", "scene_grid", "render_frame", "render_folder", "RenderedFrame",
    "DetectorConfig", "make_detector", "detect", "read_image", "load_camera", "load_array_spec", "estimate_pose",
    "load_scenario", "run_bench",
    "load_results", "recall_by_range", "range_extent", "pose_errors", "false_positive_rates", "frame_rates",
    "make_report",
)


def __getattr__(name: str):
    if name in API_NAMES:
        import importlib

        value = getattr(importlib.import_module(API_MODULE), name)
        globals()[name] = value  # looked up once
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(API_NAMES))
