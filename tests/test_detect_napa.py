"""Napa (napa-vision, PolyForm Noncommercial 1.0.0): an optional extra, listed with its licence.

Without the package (deckmark's default install) the registry lists the detector, checks its
configs and refuses to build one with an error that says how to install it and under what
licence. The tests that build a detector run only where napa-vision is installed
(``pip install 'deckmark[napa]'``), which the default install and CI do not do.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from deckmark.bench import scenario_run as sr
from deckmark.bench.detect import DetectorConfig, make_detector
from deckmark.bench.detect import napa
from deckmark.bench.detect import registry
from deckmark.errors import DeckmarkError, MissingToolError
from deckmark.scenario import load_scenario

INSTALLED = importlib.util.find_spec("napa_vision") is not None
ROOT = Path(__file__).resolve().parents[1]


def ncfg(family="tag36h11", params=(), **settings) -> DetectorConfig:
    return DetectorConfig(detector="napa", family=family, aruco_params=dict(params), **settings)


def test_the_registry_lists_it_with_its_licence_as_an_extra():
    info = registry.detector_info("napa")
    assert (info.package, info.licence, info.extra) == ("napa-vision", "PolyForm-Noncommercial-1.0.0", "napa")
    assert (info.installed is None) == (not INSTALLED)
    # every other detector is a default dependency under a free licence
    for name in registry.DETECTORS:
        other = registry.detector_info(name)
        if name != "napa":
            assert other.extra is None and other.licence in ("BSD-2-Clause", "BSD-3-Clause", "Apache-2.0"), other


@pytest.mark.skipif(INSTALLED, reason="napa-vision is installed here")
def test_without_the_package_building_one_says_how_to_install_it_and_its_licence():
    config = ncfg(bits_corrected=2)
    # the plan's check refuses it too, before any frame is rendered
    for call in (make_detector, registry.check_config):
        with pytest.raises(MissingToolError) as e:
            call(config)
        message = str(e.value)
        assert "pip install 'deckmark[napa]'" in message and "napa-vision==0.4.1" in message
        assert "PolyForm Noncommercial License 1.0.0" in message and "noncommercial use only" in message
        assert e.value.field == "detector"
    data = {"name": "t", "scene": {"marker": {"array": "tag36h11_24in"}},
            "layouts": [{"name": "a", "detector": {"detector": "napa", "family": "tag36h11"}}]}
    with pytest.raises(DeckmarkError, match=r"pip install 'deckmark\[napa\]'") as e:
        sr.build_plan(load_scenario(data, source="zoo.yaml"))
    assert e.value.field == "detectors.detector"


def test_its_families_are_napas_builtins():
    assert registry.decodes("napa", "tagCustom48h12[0-3]")  # the thesis's printed codes
    assert registry.decodes("napa", "tagStandard41h12") and registry.decodes("napa", "tag16h5")
    for family in ("tagCustom24h13", "DICT_4X4_50"):
        assert not registry.decodes("napa", family)
    with pytest.raises(DeckmarkError) as e:
        registry.check_config(ncfg("tagCustom24h13"))
    assert e.value.field == "family" and e.value.message.endswith("detectors that can: apriltag")


def test_a_scenario_with_an_impossible_pairing_fails_before_rendering():
    data = {"name": "t", "scene": {"marker": {"array": "thesis_24h13_24in"}},
            "layouts": [{"name": "a", "detector": {"detector": "napa", "family": "tagCustom24h13"}}]}
    with pytest.raises(DeckmarkError, match="detectors that can: apriltag") as e:
        sr.build_plan(load_scenario(data, source="zoo.yaml"))
    assert e.value.field == "detectors.family"


def test_settings_map_onto_napas_arguments():
    settings = napa.napa_settings(
        ncfg("tagCustom48h12[0-3]", bits_corrected=1, decode_sharpening=0.5,
             params={"min_tag_px": 12, "min_contrast": 10, "min_border_cells": 20, "max_detections": 16}))
    assert settings == {"family": "tagCustom48h12", "max_hamming": 1, "sharpening": 0.5, "min_tag_px": 12,
                        "min_contrast": 10, "min_border_cells": 20, "max_detections": 16}


@pytest.mark.parametrize("changes, field", [
    ({"nthreads": 2}, "nthreads"),
    ({"bits_corrected": 4}, "bits_corrected"),
    ({"decode_sharpening": 1.5}, "decode_sharpening"),
    ({"params": {"min_tag_px": 4}}, "aruco_params.min_tag_px"),
    ({"params": {"min_contrast": 2.5}}, "aruco_params.min_contrast"),
    ({"params": {"cornerRefinementMethod": "CORNER_REFINE_SUBPIX"}}, "aruco_params.cornerRefinementMethod"),
    ({"family": "tagNoSuch99h9"}, "family"),
])
def test_bad_settings_name_the_field(changes, field):
    config = ncfg(**{"bits_corrected": 2, **changes})
    with pytest.raises(DeckmarkError) as e:
        registry.check_config(config)
    assert e.value.field == field
    with pytest.raises(DeckmarkError) as e:
        make_detector(config)  # refused before the package is looked for
    assert e.value.field == field and not isinstance(e.value, MissingToolError)


# -- with the package (pip install 'deckmark[napa]') ------------------------------------------------

needs_napa = pytest.mark.skipif(not INSTALLED, reason="napa-vision (PolyForm Noncommercial) is not installed")


@needs_napa
def test_its_family_list_is_napas():
    import napa_vision

    assert set(napa_vision.families()) == set(napa.NAPA_FAMILIES)


@needs_napa
@pytest.mark.parametrize("family", ["tag36h11", "tagStandard41h12", "tagCustom48h12"])
def test_drawn_tags_decode_at_their_known_corners(family):
    from deckmark.markers.boards import single_tag
    from deckmark.markers.draw import family_geometry
    from deckmark.markers.texture import array_to_pixels, rasterize

    cell_m = 0.1 / family_geometry(family).total_width
    with make_detector(ncfg(family, bits_corrected=0)) as det:
        for tag_id in (0, 1):
            spec = single_tag(family, tag_id, 0.1, quiet_zone_m=2 * cell_m)
            t = spec.tags[0]
            edge = 0.05 + 4 * cell_m
            img, A = rasterize(spec, 6 / cell_m, window_m=(-edge, -edge, edge, edge))
            fr = det.detect(img)
            (d,) = fr.detections
            assert (d.family, d.id) == (family, tag_id)
            assert np.abs(d.corners_px - array_to_pixels(A, t.corners_m)).max() < 0.3
            assert (fr.nquads, fr.nedges, fr.nsegments) == (-1, -1, -1)


@needs_napa
def test_upstream_photos_give_libapriltags_ids():
    import cv2

    from deckmark.bench.armcost.toolchain import fetch_source

    try:
        data = fetch_source() / "test" / "data"
    except MissingToolError as exc:
        pytest.skip(f"AprilTag 3.4.5's source (its test photos) is not at hand: {exc}")
    for jpg in sorted(data.glob("*.jpg")):
        img = cv2.imread(str(jpg), cv2.IMREAD_GRAYSCALE)
        with make_detector(DetectorConfig(family="tag36h11", bits_corrected=2, quad_decimate=1.0,
                                          refine_edges=False)) as det:
            ours = det.detect(img)
        # the photos' tags are 12-45 px across: under Napa's default 32 px floor
        with make_detector(ncfg(bits_corrected=2, params={"min_tag_px": 8})) as det:
            found = det.detect(img)
        assert {d.id for d in found} == {0}
        close = [d for d in found if min(np.abs(o.corners_px - d.corners_px).max() for o in ours) < 1.0]
        assert len(close) >= 0.7 * len(ours), jpg.name


@needs_napa
def test_rendered_tiny_frame_decodes_with_the_right_id(tmp_path):
    import cv2

    import deckmark.render  # noqa: F401
    from deckmark.render.frame import render_frame
    from deckmark.render.load import load_scene

    scene = load_scene(ROOT / "scenarios/render/thesis-faceon.yaml",
                       overrides={"camera.width_px": 160, "camera.height_px": 120, "camera.preset": "jevois-60deg",
                                  "marker.array": "tag36h11_24in", "pose.range_m": 1.5, "render.spp": 8})
    rec = render_frame(scene, tmp_path)
    img = cv2.imread(str(rec.png_path), cv2.IMREAD_GRAYSCALE)
    truth = rec.truth["tags"][0]
    with make_detector(ncfg(bits_corrected=2, params={"min_tag_px": 16})) as det:
        (d,) = det.detect(img)
    assert d.id == truth["id"]
    assert np.abs(d.corners_px - np.array(truth["corners_px"])).max() < 0.5
    assert math.isfinite(d.decision_margin)
