"""Spray physics: density from the wind by whitecap coverage, and the print's contrast through
the drops falling by Beer-Lambert with their geometric cross-section."""

import math

import numpy as np
import pytest

from deckmark.errors import DeckmarkError
from deckmark.render import spray
from deckmark.render.frame import render_frame
from deckmark.render.load import load_scene
from deckmark.render.output import read_exr


def test_whitecap_scaling_follows_monahan_and_omuircheartaigh():
    # W = 3.84e-6 U^3.41 (Monahan & O'Muircheartaigh 1980): about 1 % at 10 m/s
    assert spray.whitecap_fraction(10.0) == pytest.approx(3.84e-6 * 10 ** 3.41)
    assert spray.whitecap_fraction(10.0) == pytest.approx(0.00987, rel=0.001)
    s = load_scene({"sea": {"wind_speed_mps": 7.5}, "marker": None,
                    "spray": {"density_m3": 400, "source": "whitecap", "reference_wind_mps": 15.0}})
    assert spray.drop_density_m3(s) == pytest.approx(400 * 0.5 ** 3.41)
    # the wind of the sea state when none is given: sea state 5's WMO wind, 13.9-17.1 m/s
    s5 = load_scene({"motion": {"sea_state": 5}, "marker": None,
                     "spray": {"density_m3": 400, "source": "whitecap", "reference_wind_mps": 15.5}})
    assert spray.drop_density_m3(s5) == pytest.approx(400.0)
    assert spray.record(s5)["wind_speed_mps"] == pytest.approx(15.5)
    given = load_scene({"sea": {"wind_speed_mps": 7.5}, "marker": None, "spray": {"density_m3": 400}})
    assert spray.drop_density_m3(given) == 400.0


def test_lognormal_cross_section():
    # <d^2> of a log-normal is d_med^2 exp(2 ln^2 gsd)
    rng = np.random.default_rng(0)
    d = 2e-3 * 1.5 ** rng.standard_normal(400_000)
    assert spray.mean_cross_section_m2(2e-3, 1.5) == pytest.approx(np.mean(math.pi * d ** 2 / 4), rel=0.01)


def test_a_bad_reference_wind_is_refused():
    with pytest.raises(DeckmarkError) as exc:
        load_scene({"spray": {"density_m3": 10, "source": "whitecap", "reference_wind_mps": 0}}, source="s.yaml")
    assert exc.value.field == "spray.reference_wind_mps"


def test_print_contrast_through_spray_follows_beer_lambert(tmp_path):
    # a face-on print 1.5 m below a 60-degree pinhole; drops fill the view from 0.3 m to 1.3 m
    base = {"seed": 9, "camera": {"preset": "jevois-60deg", "width_px": 160, "height_px": 120},
            "sensor": {"noise": False}, "marker": {"array": "tag36h11_24in"}, "sea": {"surface": "diffuse"},
            "sky": {"model": "uniform"}, "pose": {"range_m": 1.5, "azimuth_deg": 180, "elevation_deg": 90},
            "sun": {"elevation_deg": 60, "azimuth_deg": 90}, "render": {"spp": 16, "max_depth": 6}}
    wet = {"density_m3": 25000, "diameter_median_m": "3mm", "diameter_gsd": 1.3, "near_m": 0.3, "far_m": 1.3,
           "max_drops": 40000}
    clear = read_exr(render_frame(load_scene(base), tmp_path).exr_path).astype(np.float64)
    s = load_scene({**base, "spray": wet})
    rec = render_frame(s, tmp_path)
    L = read_exr(rec.exr_path).astype(np.float64)
    lo, hi = np.quantile(clear, [0.2, 0.8])
    white, black = clear >= 0.9 * hi, clear <= 1.1 * lo
    # along each line of sight the spray is 1.0 m deep (times 1 / cos of the ray's angle, at most
    # 1.25 at this lens's corners; about 1.1 on the print)
    T = spray.contrast_transmittance(s, 1.1)
    assert 0.6 < T < 0.9
    ratio = (L[white].mean() - L[black].mean()) / (clear[white].mean() - clear[black].mean())
    assert ratio == pytest.approx(T, abs=0.05)
    # and the truth's share of the tag seen past the drops is the same Beer-Lambert transmittance
    assert rec.truth["tags"][0]["visible_fraction"] == pytest.approx(T, abs=0.05)
    assert rec.truth["spray"]["extinction_per_m"] == pytest.approx(-math.log(T) / 1.1)


def test_instanced_drops_render_the_merged_drops(monkeypatch):
    # the drops as instances of one unit icosphere are the same surfaces as the merged mesh:
    # one seed's renders agree to float rounding (a drop's triangles moved by 1e-7 m at most)
    # (a few drops: on LLVM each instance adds about 0.1 s to the first kernel build)
    from deckmark.render import build
    from deckmark.render.frame import render_radiance
    from deckmark.render.geometry import scene_geometry
    from deckmark.render.variant import ensure_variant

    ensure_variant()
    spec = load_scene("scenarios/render/thesis-hover.yaml",
                      overrides={"camera.width_px": 160, "camera.height_px": 120, "camera.distortion": False,
                                 "spray.density_m3": 40.0, "pose.range_m": 1.5})
    geo = scene_geometry(spec)
    assert len(geo.drops.radii_m) >= 5
    images = {}
    for kind in ("merged", "instanced"):
        monkeypatch.setattr(build, "SPRAY_GEOMETRY", kind)
        d = build.scene_dict(spec, geo)
        assert ("spray" in d) == (kind == "merged") and ("spray_drop" in d) == (kind == "instanced")
        images[kind], _ = render_radiance(spec, geo, 4)
    with_none = spec.model_copy(update={"spray": None})
    assert not any(k.startswith("spray") for k in build.scene_dict(with_none, scene_geometry(with_none)))
    images["none"], _ = render_radiance(with_none, scene_geometry(with_none), 4)
    ref = float(np.percentile(images["merged"], 99))

    def differ(a, b):
        return float(np.mean(np.abs(images[a] - images[b]) > 1e-3 * ref))

    # the drops change a share of the pixels, and the instanced ones change the same pixels alike
    assert differ("merged", "none") > 0.001     # 37 drops: about 35 of the 19,200 pixels
    assert differ("merged", "instanced") < 0.1 * differ("merged", "none")
