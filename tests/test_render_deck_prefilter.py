"""The deck's map prefiltered to the frame's pixel footprint (``render/deck.py``), and the noise
measure that only counts the sampler's noise (``frame.measured_noise_ratio``).

The scene is the negatives scenario's base (a worn non-skid deck with markings and rust, the
AR0135's 125-degree lens) at 160x120 and 3 m, where a pixel covers 26 mm of deck or more
(about 40 of the map's 4 mm texels).
"""

import math

import numpy as np
import pytest
import yaml

from deckmark.render import deck
from deckmark.render.frame import measured_noise_ratio, render_radiance
from deckmark.render.geometry import scene_geometry
from deckmark.render.load import load_scene
from deckmark.render.samples import noise_ratio
from deckmark.render.sequence import SequenceRenderer
from deckmark.render.variant import ensure_variant
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SMALL = {"camera.width_px": 160, "camera.height_px": 120}


def _negatives_deck(**overrides):
    neg = yaml.safe_load((ROOT / "scenarios" / "negatives.yaml").read_text())
    return load_scene({**neg["scene"], "seed": neg["seed"]}, overrides={**SMALL, **overrides})


def test_footprint_is_range_over_focal_length_overhead():
    # straight down on the deck through an undistorted lens, the pixel's ground-sample distance
    # at the image centre is range / f; off axis it only grows (1 / cos^2 of the angle, and the
    # slant), so the smallest over the deck is the centre's
    s = load_scene({"camera": {"preset": "jevois-60deg", "width_px": 160, "height_px": 120}, "marker": None,
                    "pose": {"range_m": 2.0, "azimuth_deg": 180, "elevation_deg": 90}})
    geo = scene_geometry(s)
    p = deck.min_footprint_m(geo, geo.T_L_deck, *(x / 2 for x in s.deck.size_m), n=201)
    assert p == pytest.approx(2.0 / geo.camera.fx, rel=0.01)
    assert deck.prefilter_level(s, geo) == max(1, round(p * deck.FOOTPRINT_SHARE / deck.TEXEL_M))


def test_box_average_keeps_means_and_averages_the_grain_as_its_formula_says():
    s = load_scene({"deck": {"material": "non-skid", "reflectance": 0.3}, "marker": None})
    fine = deck.deck_reflectance_map(s)
    assert fine.std() / 0.3 == pytest.approx(deck.NONSKID_SIGMA, rel=0.05)   # the grain as drawn: +-12 %
    grain_px = deck.NONSKID_GRAIN_M / deck.TEXEL_M / 2
    for k in (3, 5, 15):      # whole blocks of the 750 x 375 texel map
        m = deck.deck_reflectance_map(s, k)
        assert m.shape == (fine.shape[0] // k, fine.shape[1] // k)
        # each texel is the mean of the fine texels it covers, so every region's mean is kept
        blocks = fine.reshape(m.shape[0], k, m.shape[1], k).mean(axis=(1, 3))
        assert np.allclose(m, blocks, atol=1e-6)
        # the grain's sigma after a k x k mean: sigma (sum_(|a|<k) (k - |a|) rho(a) / k^2) with
        # rho the fine grain's correlation (deck.averaged_sigma); about sigma / k for a grain
        # finer than a texel
        want = deck.averaged_sigma(deck.NONSKID_SIGMA, grain_px, k)
        assert m.std() / 0.3 == pytest.approx(want, rel=0.06)
        assert deck.NONSKID_SIGMA / k < want < 1.3 * deck.NONSKID_SIGMA / k
    # markings and rust: a region's mean is kept too (the box average of 5 x 5 texels)
    worn = load_scene({"deck": {"material": "non-skid", "markings": ["circle", "lines", "H"], "wear": 0.2,
                                "rust": 0.05}, "marker": None})
    f, c = deck.deck_reflectance_map(worn), deck.deck_reflectance_map(worn, 5)
    assert np.allclose(c, f.reshape(75, 5, 150, 5).mean(axis=(1, 3)), atol=1e-6)


def test_textured_deck_noise_ratio_is_the_samplers_and_falls_with_the_prefilter():
    ensure_variant()
    s = _negatives_deck()
    geo = scene_geometry(s)
    assert deck.prefilter_level(s, geo) >= 2        # the pixels here cover many texels
    plain = _negatives_deck(**{"deck.material": "plain", "deck.markings": [], "deck.wear": 0.0, "deck.rust": 0.0})
    r_plain, r = measured_noise_ratio(plain, 8), measured_noise_ratio(s, 8, geo)
    # Measured at 8 spp (bench/speed/deck_noise.py): plain deck 0.45; this deck 0.68 prefiltered,
    # 1.0 with the map at 4 mm, and 4.9 where the second render's world followed its seed (its
    # wear, grain and rust drawn anew). The textured deck may add noise of its own (its markings'
    # edges), not double it.
    assert r_plain < r < 0.8


def test_prefiltered_frame_integrates_what_the_fine_map_gives(monkeypatch):
    # the same frame with the map drawn at 4 mm (level 1) and prefiltered, each the mean of two
    # seeds at 64 spp: the frame's mean is kept and each pixel's mean changes by less than 0.4 of
    # the sensor's noise (rms), against 0.17 for two renders of the fine map alike
    ensure_variant()
    s = _negatives_deck()
    geo = scene_geometry(s)
    other = s.model_copy(update={"seed": s.seed + 1, "world_seed": s.world_rng_seed})
    pre = [render_radiance(x, geo, 64)[0] for x in (s, other)]
    monkeypatch.setattr(deck, "prefilter_level", lambda spec, g: 1)
    fine = [render_radiance(x, geo, 64)[0] for x in (s, other)]
    floor = noise_ratio(fine[0], fine[1], s, geo.exposure_s) / math.sqrt(2)   # the means' own noise
    change = noise_ratio((pre[0] + pre[1]) / 2, (fine[0] + fine[1]) / 2, s, geo.exposure_s) * math.sqrt(2)
    assert np.mean(pre) == pytest.approx(np.mean(fine), rel=0.003)
    assert floor < change < 0.4


def test_sequence_loads_afresh_when_the_level_changes_and_moves_within_one(tmp_path):
    ensure_variant()
    seq = SequenceRenderer()
    levels = []
    for r in (3.0, 3.05, 1.0):
        s = load_scene({"camera": {"preset": "jevois-60deg", "width_px": 160, "height_px": 120}, "marker": None,
                        "deck": {"material": "non-skid", "markings": ["circle"]}, "render": {"spp": 2},
                        "pose": {"range_m": r, "azimuth_deg": 180, "elevation_deg": 90}})
        geo = scene_geometry(s)
        levels.append(deck.prefilter_level(s, geo))
        img, _ = seq.render(s, geo, 2)
        ref, _ = render_radiance(s, geo, 2, force_plugin=True)
        assert np.allclose(img, ref, rtol=1e-4, atol=1e-6)   # as a fresh build of that frame
    assert levels[0] == levels[1] > levels[2]
    assert (seq.rebuilds, seq.updates) == (2, 1)
