"""Haze contrast follows Koschmieder's law: C / C0 = exp(-3.912 d / V) (V: meteorological
visibility, where contrast falls to 2 %; Koschmieder 1924, WMO No. 8)."""

import math
from pathlib import Path

import numpy as np
import pytest

from deckmark.render.frame import render_frame
from deckmark.render.load import load_scene
from deckmark.render.output import read_exr

V = 15.0
D1, D2 = 2.0, 6.0
HALF_WIDTH_M = 0.6        # the ground half-width both cameras see: the same point in every pixel
HOVER = Path(__file__).resolve().parents[1] / "scenarios" / "render" / "thesis-hover.yaml"


def _scene(range_m: float, haze: dict | None):
    fov = 2 * math.degrees(math.atan(HALF_WIDTH_M / range_m))
    return load_scene({
        "seed": 4, "camera": {"width_px": 160, "height_px": 120, "fov_x_deg": fov}, "sensor": {"noise": False},
        "marker": {"array": "tag36h11_24in"}, "pose": {"range_m": range_m, "azimuth_deg": 180, "elevation_deg": 90},
        "sun": {"elevation_deg": 70, "azimuth_deg": 90}, "sea": {"surface": "diffuse"}, "haze": haze,
        "render": {"spp": 64, "max_depth": 4}})


@pytest.mark.parametrize("model,tol", [("volume", 0.05), ("koschmieder", 0.01)])
def test_print_contrast_falls_with_distance_as_koschmieder_says(tmp_path, model, tol):
    haze = {"visibility_m": V, "model": model, "layer_height_m": 10.0}
    clear = read_exr(render_frame(_scene(D1, None), tmp_path).exr_path).astype(np.float64)
    # the print's white and black, from the haze-free view (the same ground point in every pixel)
    lo, hi = np.quantile(clear, [0.2, 0.8])
    white, black = clear >= 0.9 * hi, clear <= 1.1 * lo
    assert white.sum() > 500 and black.sum() > 500
    contrast = []
    for d in (D1, D2):
        L = read_exr(render_frame(_scene(d, haze), tmp_path).exr_path).astype(np.float64)
        contrast.append(L[white].mean() - L[black].mean())
    # the airlight adds the same to both patches; the difference is carried by the transmittance
    expected = math.exp(-3.912 * (D2 - D1) / V)
    assert contrast[1] / contrast[0] == pytest.approx(expected, rel=tol)


def test_a_volume_haze_is_traced_deep_enough_to_converge():
    # a fog scatters most light many times: at Mitsuba's depth 4 thesis hover in a 20 m fog was half
    # as bright as converged (160x120, 64 spp: -20.6 DN in the mean); samples.DEPTH_VOLUME is 16
    from deckmark.render.frame import render_radiance
    from deckmark.render.geometry import scene_geometry
    from deckmark.render.samples import path_depth

    over = {"camera.width_px": 80, "camera.height_px": 60, "camera.distortion": False, "haze.visibility_m": 20,
            "haze.model": "volume"}
    spec = load_scene(HOVER, overrides=over)
    depth = path_depth(spec)

    def mean(max_depth):
        s = load_scene(HOVER, overrides={**over, "render.max_depth": max_depth})
        return float(render_radiance(s, scene_geometry(s), 64)[0].mean())

    chosen, deep, shallow = mean(depth), mean(32), mean(4)
    assert abs(chosen / deep - 1.0) < 0.02, (chosen, deep)
    assert shallow < 0.75 * deep           # what the rule guards against


def test_the_default_haze_adds_no_monte_carlo_noise_where_the_volume_drowns_the_frame():
    # why Koschmieder is the default: in thesis hover's 20 m fog the volume's Monte Carlo noise
    # was 15 times the sensor's at 16 spp and 7.9 times at 64 (640x480, render_speed.py's
    # equal-quality table), so a bench frame at its usual counts is mostly noise
    from deckmark.render.frame import measured_noise_ratio
    from deckmark.render.samples import NOISE_RATIO

    over = {"camera.width_px": 160, "camera.height_px": 120, "camera.distortion": False, "haze.visibility_m": 20}
    default = load_scene(HOVER, overrides=over)
    assert default.haze.model == "koschmieder"
    volume = load_scene(HOVER, overrides={**over, "haze.model": "volume"})
    assert measured_noise_ratio(default, 16) <= NOISE_RATIO
    assert measured_noise_ratio(volume, 16) > 3 * NOISE_RATIO
