"""Physics checks on real renders: shadow vs sun/sky ratio, haze transmittance, exposure, spray."""

import math

import numpy as np
import pytest

from deckmark.frames import invert_T, transform_points
from deckmark.markers.texture import array_texture
from deckmark.render.environment import parallel_rect_view_factor, sigma_t_per_m
from deckmark.render.frame import render_frame
from deckmark.render.geometry import scene_geometry
from deckmark.render.groundtruth import _rays_hit_rect
from deckmark.render.load import load_scene
from deckmark.render.output import read_exr

SMALL = {"width_px": 160, "height_px": 120}


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return tmp_path_factory.mktemp("physics")


def _pixel_points(geo, uv):
    """Array-frame points (N, 3) seen through pixel positions (N, 2) of an undistorted camera."""
    cam = geo.camera
    d = np.stack([(uv[:, 0] - cam.cx) / cam.fx, (uv[:, 1] - cam.cy) / cam.fy, np.ones(len(uv))], axis=1)
    T = invert_T(geo.T_cam_array)
    o = T[:3, 3]
    dirs = d @ T[:3, :3].T
    t = -o[2] / dirs[:, 2]
    return o + dirs * t[:, None]


def test_shadowed_white_print_is_darker_by_the_sun_sky_ratio(out):
    E_sun, E_sky, elev = 600.0, 150.0, 50.0
    s = load_scene({
        "seed": 11, "camera": {"preset": "jevois-60deg", **SMALL}, "sensor": {"noise": False},
        "marker": {"array": "tag36h11_24in", "white_reflectance": 0.85},
        # camera on the port side, sun and occluder on the starboard side: the occluder is out of view
        "pose": {"range_m": 1.3, "azimuth_deg": 270, "elevation_deg": 65},
        "sun": {"elevation_deg": elev, "azimuth_deg": 90, "irradiance_w_m2": E_sun, "sky_irradiance_w_m2": E_sky},
        "sky": {"model": "uniform"},   # the view factor below blocks a uniform sky's share
        "shadow": {"size_m": [1.2, 1.2], "height_m": 0.5, "cover_fraction": 0.5, "from_azimuth_deg": 90},
        "render": {"spp": 32, "max_depth": 2},   # direct light only: no bounces from the deck
    })
    rec = render_frame(s, out)
    L = read_exr(rec.exr_path).astype(np.float64)
    geo = scene_geometry(s)
    arr = geo.array
    tex, A = array_texture(arr, 8)
    white = tex > 128
    H, W = L.shape
    vv, uu = np.mgrid[0:H, 0:W]
    centres = np.stack([uu.ravel(), vv.ravel()], 1).astype(float)
    # a pixel counts if its whole footprint is white print, all lit or all in shadow
    lit_all, shade_all, white_all = np.ones(len(centres), bool), np.ones(len(centres), bool), np.ones(len(centres), bool)
    T_L_array = geo.T_L_array
    for du, dv in [(-0.6, -0.6), (0.6, -0.6), (-0.6, 0.6), (0.6, 0.6), (0, 0)]:
        p = _pixel_points(geo, centres + [du, dv])
        tuv = np.round((np.linalg.inv(A) @ np.c_[p[:, 0], p[:, 1], np.ones(len(p))].T)[:2].T).astype(int)
        inside = (tuv[:, 0] >= 0) & (tuv[:, 0] < tex.shape[1]) & (tuv[:, 1] >= 0) & (tuv[:, 1] < tex.shape[0])
        w = np.zeros(len(p), bool)
        w[inside] = white[tuv[inside, 1], tuv[inside, 0]]
        white_all &= w
        pL = transform_points(T_L_array, p)
        sh = _rays_hit_rect(pL, np.broadcast_to(geo.sun_dir_L, pL.shape), geo.occluder)
        lit_all &= ~sh
        shade_all &= sh
    p = transform_points(T_L_array, _pixel_points(geo, centres))
    occ = geo.occluder
    # sky blocked by the occluder, seen from each point (the occluder is parallel to the print)
    F = np.array([parallel_rect_view_factor(abs(float((occ.center - q) @ np.array([0, 0, -1.0]))),
                                            float((q - occ.center) @ -occ.axis_u) - occ.half_u,
                                            float((q - occ.center) @ -occ.axis_u) + occ.half_u,
                                            float((q - occ.center) @ -occ.axis_v) - occ.half_v,
                                            float((q - occ.center) @ -occ.axis_v) + occ.half_v, n=60)
                  for q in p[(lit_all | shade_all) & white_all]])
    rho = s.marker.white_reflectance
    Lpix = L.ravel()[(lit_all | shade_all) & white_all]
    is_lit = lit_all[(lit_all | shade_all) & white_all]
    sky = rho / math.pi * E_sky * (1 - F)
    sun = rho / math.pi * E_sun * math.sin(math.radians(elev))
    expected = np.where(is_lit, sun + sky, sky)
    ratio = Lpix / expected
    assert is_lit.sum() > 30 and (~is_lit).sum() > 30
    for group in (is_lit, ~is_lit):
        r = ratio[group]
        sem = r.std() / math.sqrt(len(r))
        assert abs(r.mean() - 1.0) < max(4 * sem, 0.01), (r.mean(), sem)
    measured_contrast = Lpix[is_lit].mean() / Lpix[~is_lit].mean()
    implied = expected[is_lit].mean() / expected[~is_lit].mean()
    print(f"shadow contrast measured {measured_contrast:.4f}, implied {implied:.4f}")
    assert measured_contrast == pytest.approx(implied, rel=0.03)
    assert implied > 2.5   # sun 600 W/m2 at 50 deg plus sky 150 over sky alone


def _hazed_deck_centre(out, rng_m, haze, spp):
    """The centre 40x40 pixels of a bare deck seen straight down through haze at ``rng_m``,
    and exp(-sigma_t d) for the distance d from the camera to the deck point each pixel sees."""
    s = load_scene({"seed": 3, "camera": {"preset": "jevois-60deg", **SMALL}, "sensor": {"noise": False},
                    "marker": None, "deck": {"size_m": [12.0, 12.0]},
                    "pose": {"range_m": rng_m, "elevation_deg": 90},
                    "haze": {"albedo": 0.0, "layer_height_m": 8.0, **haze},
                    "render": {"spp": spp, "max_depth": 2}})
    L = read_exr(render_frame(s, out).exr_path).astype(np.float64)
    cam = scene_geometry(s).camera
    H, W = L.shape
    vv, uu = np.mgrid[H // 2 - 20:H // 2 + 20, W // 2 - 20:W // 2 + 20]
    d = rng_m * np.sqrt(1 + ((uu - cam.cx) / cam.fx) ** 2 + ((vv - cam.cy) / cam.fy) ** 2)
    return L[vv, uu], np.exp(-sigma_t_per_m(haze["visibility_m"]) * d)


def test_haze_transmittance_follows_exp_minus_sigma_d(out):
    vis = 25.0
    sigma = sigma_t_per_m(vis)
    means = {}
    for rng_m in (1.0, 4.0):
        L, t = _hazed_deck_centre(out, rng_m, {"visibility_m": vis, "model": "volume"}, spp=64)
        means[rng_m] = (L.mean(), t.mean(), L.std() / math.sqrt(L.size))
    (l1, t1, e1), (l4, t4, e4) = means[1.0], means[4.0]
    measured, expected = l4 / l1, t4 / t1
    print(f"haze transmittance 1 m -> 4 m: measured {measured:.4f}, exp(-sigma_t d) {expected:.4f}")
    assert expected == pytest.approx(math.exp(-sigma * 3.0), rel=0.02)
    assert measured == pytest.approx(expected, abs=max(4 * math.hypot(e1 / l1, e4 / l4) * measured, 0.01))


def test_image_mean_scales_with_exposure_until_it_saturates(out):
    # linear digital numbers, so that twice the exposure is twice the mean (the default sRGB
    # curve is checked in test_render_exposure.py)
    base = {"camera": {"preset": "jevois-60deg", **SMALL}, "marker": {"array": "tag36h11_24in"},
            "pose": {"range_m": 1.0}, "render": {"spp": 4}, "seed": 5}
    means = []
    for t in (2e-6, 4e-6, 8e-6, 1e-3):
        rec = render_frame(load_scene({**base, "sensor": {"noise": False, "exposure_s": t, "response": "linear"}}), out)
        import cv2

        means.append(cv2.imread(str(rec.png_path), cv2.IMREAD_GRAYSCALE).astype(float))
    m = [x.mean() for x in means]
    assert m[1] / m[0] == pytest.approx(2.0, rel=0.03) and m[2] / m[1] == pytest.approx(2.0, rel=0.03)
    assert means[2].max() < 255
    assert m[3] < m[2] * (1e-3 / 8e-6) / 4 and np.mean(means[3] == 255) > 0.5   # saturated


def test_spray_density_zero_renders_the_same_image_as_no_spray(out):
    base = {"camera": {"preset": "jevois-60deg", **SMALL}, "marker": {"array": "tag36h11_24in"},
            "pose": {"range_m": 1.5, "elevation_deg": 60}, "render": {"spp": 4}, "seed": 9}
    a = render_frame(load_scene(base), out)
    b = render_frame(load_scene({**base, "spray": {"density_m3": 0}}), out)
    c = render_frame(load_scene({**base, "spray": {"density_m3": 2000, "diameter_median_m": "3mm"}}), out)
    assert a.frame_id != b.frame_id
    assert np.array_equal(read_exr(a.exr_path), read_exr(b.exr_path))
    assert a.png_path.read_bytes() == b.png_path.read_bytes()
    assert c.truth["spray_drops"] > 100
    assert not np.array_equal(read_exr(a.exr_path), read_exr(c.exr_path))


def test_sensor_noise_matches_shot_plus_read_plus_quantization():
    from deckmark.render.geometry import rng_for
    from deckmark.render.sensor import dn_per_electron, exposure_for, noise_std_dn, responsivity_e_per_radiance_s, sensor_image

    # the content-independent exposure and linear numbers: the noise in electrons, as read out
    linear = {"read_noise_e": 8.0, "exposure_s": "sunlit-white", "response": "linear"}
    s = load_scene({"marker": {"array": "tag36h11_24in"}, "sensor": linear})
    t = exposure_for(s)
    # sunlit-white exposure: a sunlit white print at 60 % of the full well
    L_white = 0.85 * (500 * math.sin(math.radians(55)) + 100) / math.pi
    assert L_white * responsivity_e_per_radiance_s(s) * t == pytest.approx(0.6 * 10000, rel=1e-9)
    hi_gain = load_scene({"marker": {"array": "tag36h11_24in"}, "sensor": {**linear, "gain": 20.0}})
    # (scene, radiance): 20 electrons at 0.51 DN/e (the Poisson branch), then 2,600 and 5,200 at 0.0255 DN/e
    for spec, level in ((hi_gain, 20 / (responsivity_e_per_radiance_s(s) * t)), (s, 60.0), (s, 120.0)):
        flat = np.full((300, 300), level, np.float32)
        img = sensor_image(flat, spec, t, rng=rng_for(1, "sensor")).astype(float)
        mean_e = level * responsivity_e_per_radiance_s(spec) * t
        assert img.mean() == pytest.approx(mean_e * dn_per_electron(spec), abs=0.05)
        want = math.sqrt(noise_std_dn(img.mean(), spec) ** 2 + 1 / 12)   # plus uniform quantization
        assert img.std() == pytest.approx(want, rel=0.04)
    same = sensor_image(np.full((50, 50), 5.0, np.float32), s, t, rng=rng_for(2, "sensor"))
    again = sensor_image(np.full((50, 50), 5.0, np.float32), s, t, rng=rng_for(2, "sensor"))
    assert np.array_equal(same, again)


def test_koschmieder_haze_follows_exp_minus_sigma_d_without_noise(out):
    res = {rng_m: _hazed_deck_centre(out, rng_m, {"visibility_m": 25.0, "model": "koschmieder"}, spp=4)
           for rng_m in (1.0, 4.0)}
    # per pixel: the 4 m image over the 1 m one is the ratio of transmittances (albedo 0: no airlight)
    (l1, t1), (l4, t4) = res[1.0], res[4.0]
    assert np.allclose(l4 / l1, t4 / t1, rtol=2e-3)
    # with scattering, the airlight fills in toward the sky's brightness as transmittance falls
    s = load_scene({"seed": 3, "camera": {"preset": "jevois-60deg", **SMALL}, "marker": None,
                    "pose": {"range_m": 3.0, "elevation_deg": 30},
                    "haze": {"visibility_m": 5.0, "model": "koschmieder"}, "render": {"spp": 4}})
    L = read_exr(render_frame(s, out).exr_path)
    clear = read_exr(render_frame(s.model_copy(update={"haze": None}), out).exr_path)
    assert L.std() < clear.std()
