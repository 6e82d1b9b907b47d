"""Samples and bounces by need (render/samples.py): measured on tiny renders (160x120)."""

import numpy as np

from deckmark.render.frame import measured_noise_ratio, render_frame, render_radiance, spp_for_noise_ratio
from deckmark.render.geometry import scene_geometry
from deckmark.render.load import load_scene
from deckmark.render.samples import NOISE_RATIO, path_depth
from deckmark.render.sensor import choose_exposure, dn_per_electron, electrons, noise_std_dn
from deckmark.render.variant import ensure_variant

HOVER = "scenarios/render/thesis-hover.yaml"
TINY = {"camera.width_px": 160, "camera.height_px": 120}


def test_the_light_beyond_the_chosen_depth_is_under_the_noise_budget():
    # a sun-lit deck: one bounce (depth 3) leaves out under 0.4 of the sensor's noise at the
    # 99.9th percentile pixel, direct light alone (depth 2) does not
    ensure_variant()
    spec = load_scene(HOVER, overrides=TINY)
    assert path_depth(spec) == 3
    geo = scene_geometry(spec)
    at = {d: render_radiance(spec.model_copy(update={"render": spec.render.model_copy(update={"max_depth": d})}),
                             geo, 16)[0] for d in (2, 3, 8)}
    exposure = choose_exposure(at[8], spec, geo.exposure_s)
    g = dn_per_electron(spec, exposure.gain)
    budget = NOISE_RATIO * noise_std_dn(float(np.median(electrons(at[8], spec, exposure.exposure_s) * g)), spec,
                                        gain=exposure.gain)
    beyond = {d: np.quantile(electrons(at[8] - at[d], spec, exposure.exposure_s) * g, 0.999) for d in (2, 3)}
    assert beyond[3] < budget < beyond[2], (beyond, budget)


def test_spray_and_an_explicit_depth():
    assert path_depth(load_scene(HOVER, overrides={**TINY, "spray.density_m3": 100})) == 4
    assert path_depth(load_scene(HOVER, overrides={**TINY, "render.max_depth": 7})) == 7


def test_the_chosen_spp_meets_the_noise_target():
    spec = load_scene(HOVER, overrides=TINY)
    spp, ratio = spp_for_noise_ratio([spec])
    assert spp > 4 and measured_noise_ratio(spec, 4) > NOISE_RATIO        # 4 spp is too few here
    assert abs(measured_noise_ratio(spec, spp) - ratio) < 1e-6 and ratio <= NOISE_RATIO
    assert measured_noise_ratio(spec, max(spp // 2, 1)) > NOISE_RATIO   # and half as many would not do


def test_the_truth_names_the_spp_depth_and_sampler(tmp_path):
    rec = render_frame(load_scene(HOVER, overrides=TINY), tmp_path, spp=3)
    assert rec.truth["render"]["spp"] == 3 and rec.truth["render"]["max_depth"] == 3
    assert rec.truth["render"]["sampler"] == "multijitter" and rec.truth["scene"]["render"]["max_depth"] == 3
