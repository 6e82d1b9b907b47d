"""The sky: Perez's clear sky and the CIE overcast sky as an environment map scaled to the
irradiance model's sky irradiance, checked on real renders."""

import math

import numpy as np
import pytest

from deckmark.render import sky
from deckmark.render.frame import render_frame
from deckmark.render.geometry import scene_geometry
from deckmark.render.load import load_scene
from deckmark.render.output import read_exr

SMALL = {"width_px": 160, "height_px": 120}


def _sun(elev_deg, az_deg=0.0):
    e, a = math.radians(elev_deg), math.radians(az_deg)
    return np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), -math.sin(e)])


def test_mitsubas_sunsky_needs_rgb_so_mono_uses_the_map():
    # the reason for sky.py: a mono variant cannot instantiate sunsky
    import mitsuba as mi

    from deckmark.render.variant import ensure_variant
    v = ensure_variant(None)
    if "mono" not in v:
        pytest.skip(f"renders with {v}")
    with pytest.raises(RuntimeError, match="Spectral or RGB"):
        mi.load_dict({"type": "sunsky"})


def test_cie_overcast_is_three_times_brighter_at_the_zenith_than_the_horizon():
    # Moon & Spencer (1942), the CIE standard overcast sky: L(theta) = L_z (1 + 2 cos theta) / 3
    assert sky.cie_overcast_relative(1.0) == pytest.approx(1.0)
    assert sky.cie_overcast_relative(0.0) == pytest.approx(1 / 3)
    L = sky.sky_radiance_map("cie-overcast", _sun(40), 3.0, 120.0)
    d, TH = sky.env_directions()
    zen, hor = L[0].mean(), L[np.argmin(np.abs(TH[:, 0] - math.pi / 2))].mean()
    assert hor / zen == pytest.approx(1 / 3, rel=0.03)
    # and its horizontal irradiance integral: L_z = 9 E / (7 pi) for this distribution
    assert zen == pytest.approx(9 * 120.0 / (7 * math.pi), rel=0.01)


def test_auto_sky_follows_the_irradiance_model():
    assert sky.sky_model(load_scene({"sun": {"irradiance_model": "overcast"}})) == "cie-overcast"
    assert sky.sky_model(load_scene({"sun": {"irradiance_model": "clear-sky"}})) == "perez"
    assert sky.sky_model(load_scene({})) == "perez"
    assert sky.sky_model(load_scene({"sky": {"model": "uniform"}})) == "uniform"


def test_perez_clear_sky_is_bright_near_the_sun_and_darkest_about_90_degrees_away():
    s = _sun(30)
    L = sky.sky_radiance_map("perez", s, 3.0, 100.0)
    d, TH = sky.env_directions()
    above = TH < math.pi / 2 - 0.05
    gamma = np.degrees(np.arccos(np.clip(d @ s, -1, 1)))
    assert L[above & (gamma < 10)].mean() > 3 * L[above & (gamma > 80) & (gamma < 100)].mean()
    # Preetham et al. (1999) fig. 2 / Perez: the darkest sky lies on the anti-solar side, 60-110
    # degrees from the sun
    i = np.argmin(np.where(above, L, np.inf))
    assert 60 < gamma.ravel()[i] < 110
    # the zenith is 1 in Perez's normalisation, F(theta=0, gamma=theta_s) / F(0, theta_s)
    assert sky.perez_relative(1.0, math.radians(60), math.radians(60), 3.0) == pytest.approx(1.0)


@pytest.mark.parametrize("model", ["perez", "cie-overcast", "uniform"])
def test_a_white_patch_under_the_sky_alone_gives_rho_e_sky_over_pi(tmp_path, model):
    E_sky, rho = 150.0, 0.8
    s = load_scene({
        "seed": 1, "camera": {"preset": "jevois-60deg", **SMALL}, "sensor": {"noise": False}, "marker": None,
        "deck": {"reflectance": rho, "size_m": [8.0, 8.0]}, "sea": {"surface": "diffuse"},
        "pose": {"range_m": 1.0, "azimuth_deg": 180, "elevation_deg": 90},
        "sun": {"elevation_deg": 35, "azimuth_deg": 90, "irradiance_w_m2": 0.0, "sky_irradiance_w_m2": E_sky},
        "sky": {"model": model}, "render": {"spp": 64, "max_depth": 2}})
    L = read_exr(render_frame(s, tmp_path).exr_path).astype(np.float64)
    assert np.median(L[40:80, 60:100]) == pytest.approx(rho * E_sky / math.pi, rel=0.03)


def test_rendered_sky_brightens_toward_the_sun(tmp_path):
    base = {"seed": 1, "camera": {"preset": "jevois-60deg", **SMALL}, "sensor": {"noise": False}, "marker": None,
            "pose": {"range_m": 2.0, "azimuth_deg": 180, "elevation_deg": 45, "camera_pitch_deg": 20},
            "sun": {"elevation_deg": 25, "azimuth_deg": 0}, "render": {"spp": 8}}
    toward = render_frame(load_scene(base), tmp_path)
    away = render_frame(load_scene({**base, "sun": {"elevation_deg": 25, "azimuth_deg": 180}}), tmp_path)
    a, b = read_exr(toward.exr_path), read_exr(away.exr_path)
    geo = scene_geometry(load_scene(base))
    assert geo.T_L_cam[2, 2] < 0            # looking up: the top rows are sky
    assert np.median(a[:20]) > 1.5 * np.median(b[:20])
    assert "sky" in toward.truth and toward.truth["sky"]["model"] == "perez"
