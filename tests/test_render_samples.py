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


def test_the_counts_named_are_the_counts_the_sampler_traces():
    # Mitsuba's multijitter sampler rounds a count up to a grid (22 -> 24): the rule picks only
    # counts it traces as asked, so the spp measured and recorded is the spp traced
    import mitsuba as mi

    from deckmark.render.samples import next_spp, traced_spp

    ensure_variant()
    for n in (1, 4, 5, 9, 10, 16, 17, 22, 25, 40, 64):
        s = mi.load_dict({"type": "multijitter", "sample_count": n})
        assert s.sample_count() == traced_spp(n), n
    for spp, ratio in ((4, 0.76), (9, 0.41), (16, 0.5), (4, 3.0)):
        n = next_spp(spp, ratio)
        assert traced_spp(n) == n and spp < n <= 64


def test_spp_auto_is_chosen_once_per_scene_class_and_kept_in_the_run_folder(tmp_path):
    # render.spp: auto over two ranges and two sun elevations: one choice per sun (a scene class),
    # both ranges of a class at its count, the count and its measured ratio in the truth; a second
    # run reads the choices back (no pilot render) and renders nothing
    import json

    from deckmark.render.batch import render_batch, scene_grid
    from deckmark.render.frame import SPP_AUTO_DIR, choose_spp

    base = load_scene(HOVER, overrides={**TINY, "render.spp": "auto"})
    specs = scene_grid(base, {"sun.elevation_deg": [30, 70], "pose.range_m": [1.5, 2.5]})
    records = render_batch(specs, tmp_path, progress=False)
    assert len(list((tmp_path / SPP_AUTO_DIR).glob("*.json"))) == 2
    by_sun = {}
    for spec, rec in zip(specs, records):
        r = rec.truth["render"]
        assert r["spp_auto"]["target_noise_ratio"] == NOISE_RATIO and r["spp_auto"]["noise_ratio"] <= NOISE_RATIO
        by_sun.setdefault(spec.sun.elevation_deg, set()).add(r["spp"])
        assert rec.truth["scene"]["render"]["spp"] == r["spp"]      # the count, not "auto", names the frame
    assert all(len(v) == 1 for v in by_sun.values())
    group = [s for s in specs if s.sun.elevation_deg == 30]
    again = choose_spp(group, tmp_path)
    assert again.cached and again.spp == by_sun[30].pop()
    assert not any(r.rendered for r in render_batch(specs, tmp_path, progress=False))
    rec = json.loads(next((tmp_path / SPP_AUTO_DIR).glob("*.json")).read_text())
    assert rec["spp"] >= 4 and rec["noise_ratio"] <= NOISE_RATIO


def test_a_looser_target_takes_fewer_samples(tmp_path):
    from deckmark.render.frame import choose_spp

    spec = load_scene(HOVER, overrides=TINY)
    tight, loose = choose_spp([spec], None, target=0.3), choose_spp([spec], None, target=0.8)
    assert loose.spp < tight.spp and tight.noise_ratio <= 0.3 and loose.noise_ratio <= 0.8


def test_spp_auto_and_its_target_in_the_scene_spec():
    from deckmark.errors import DeckmarkError

    spec = load_scene(HOVER, overrides={**TINY, "render.spp": "auto", "render.target_noise_ratio": 0.3})
    assert spec.render.spp == "auto" and spec.render.target_noise_ratio == 0.3
    assert load_scene(HOVER).render.target_noise_ratio == NOISE_RATIO
    for bad in ({"render.spp": "many"}, {"render.target_noise_ratio": 0}):
        try:
            load_scene(HOVER, overrides={**TINY, **bad})
        except DeckmarkError as exc:
            assert "render" in str(exc) and "thesis-hover.yaml" in str(exc), str(exc)
        else:
            raise AssertionError(bad)


def test_a_target_out_of_reach_stops_at_the_limit_and_says_so(capsys):
    from deckmark.render.frame import choose_spp

    spec = load_scene(HOVER, overrides=TINY)
    choice = choose_spp([spec], None, target=0.05, max_spp=6)
    assert choice.spp == 6 and choice.noise_ratio > 0.05
    assert "above the target 0.05" in capsys.readouterr().err
