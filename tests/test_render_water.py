"""The sea as water: sun glint where the mean sea plane mirrors the sun, its radiance as Cox & Munk
predict, wave slopes from the motion's spectrum, and glint in the negatives' frames."""

import math

import cv2
import numpy as np
import pytest

from deckmark.bench.scenario_run import frame_plans
from deckmark.errors import DeckmarkError
from deckmark.render import water
from deckmark.render.frame import render_frame
from deckmark.render.geometry import scene_geometry
from deckmark.render.groundtruth import ground_truth
from deckmark.render.load import load_scene
from deckmark.render.output import read_exr
from deckmark.scenario import load_scenario

SMALL = {"width_px": 160, "height_px": 120}


def _glint_scene(wind_mps: float, **extra):
    # camera 2.6 m above the deck looking toward the sun, 30 degrees down: the sun's mirror image
    # off the mean sea plane is on the optical axis, about 4 m beyond the deck
    return load_scene({
        "seed": 3, "camera": {"preset": "jevois-60deg", **SMALL}, "sensor": {"noise": False}, "marker": None,
        "pose": {"range_m": 3.0, "azimuth_deg": 180, "elevation_deg": 60, "camera_pitch_deg": -30},
        "sun": {"elevation_deg": 30, "azimuth_deg": 0}, "sea": {"wind_speed_mps": wind_mps},
        "render": {"spp": 16}, **extra})


def _pixel_rays_L(geo):
    cam = geo.camera
    vv, uu = np.mgrid[0:cam.height_px, 0:cam.width_px]
    n = cam.undistort_pixels(np.stack([uu.ravel(), vv.ravel()], 1).astype(float))
    d = np.c_[n, np.ones(len(n))] @ geo.T_L_cam[:3, :3].T
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_cox_munk_roughness_follows_the_wind():
    # Cox & Munk (1954), clean surface: sigma^2 = 0.003 + 5.12e-3 U; at 10 m/s 0.0542
    assert water.cox_munk_mss(10.0) == pytest.approx(0.0542)
    assert water.surface_alpha(10.0, None) == pytest.approx(math.sqrt(0.0542))
    assert water.surface_alpha(0.0, None) == pytest.approx(math.sqrt(0.003))


@pytest.mark.parametrize("wind", [0.0, 2.0])
def test_glint_peak_sits_at_the_suns_mirror_image_and_has_cox_munk_radiance(tmp_path, wind):
    s = _glint_scene(wind)
    rec = render_frame(s, tmp_path)
    L = read_exr(rec.exr_path).astype(np.float64)
    geo = scene_geometry(s)
    g = rec.truth["glint"]
    assert g["specular_in_image"]
    u0, v0 = g["specular_px"]
    assert (u0, v0) == pytest.approx((79.5, 59.5), abs=0.05)     # on the optical axis, by construction
    Lb = cv2.GaussianBlur(L.astype(np.float32), (0, 0), 1.0)
    v, u = np.unravel_index(np.argmax(Lb), L.shape)
    # Across the sun's azimuth the glint is symmetric: its peak is on the mirror image's column.
    assert abs(u - u0) <= 1.0
    # Along it the peak moves toward the horizon by the Cox-Munk model's own off-specular shift
    # (1 / cos(theta_view) and Fresnel grow toward the horizon): the analytic mean glint radiance
    # E rho(omega) p / (4 cos(theta_v) cos^4(beta)) of the mean plane puts it at the same row
    # within 2 px, and that row within 1.5 sigma of slope (the reflected ray turns by twice the
    # facet's tilt) of the mirror image.
    d = _pixel_rays_L(geo)
    mss = water.cox_munk_mss(wind)
    A = np.zeros(len(d))
    down = d[:, 2] > 0
    A[down] = water.glint_radiance(d[down], geo.sun_dir_L, s.sun.irradiance_w_m2, mss)
    A = A.reshape(L.shape)
    va, ua = np.unravel_index(np.argmax(A), A.shape)
    assert abs(v - va) <= 2 and abs(u - ua) <= 1
    fy = geo.camera.fy
    assert abs(v - v0) <= 1.5 * 2 * math.sqrt(mss / 2) * fy + 1.0
    # and the glint's radiance is Cox and Munk's within 5 % (the sky's reflection and the water
    # body add about 1-2 % here)
    core = A > 0.5 * A.max()
    assert np.median(L[core] / A[core]) == pytest.approx(1.0, abs=0.05)


def test_water_brightens_toward_the_horizon_and_diffuse_does_not(tmp_path):
    # the sun behind the camera, no glint in view: the sky's reflection follows Fresnel's law
    # a uniform sky: the brightening is the water's (Fresnel), not the sky's own horizon
    s = _glint_scene(5.0, **{"sun": {"elevation_deg": 40, "azimuth_deg": 180}, "sky": {"model": "uniform"}})
    s = s.model_copy(update={"pose": s.pose.model_copy(update={"camera_pitch_deg": -20.0})})
    L = read_exr(render_frame(s, tmp_path).exr_path).astype(np.float64)
    geo = scene_geometry(s)
    d = _pixel_rays_L(geo).reshape(L.shape + (3,))
    col = 10      # beside the deck
    rows = [r for r in range(L.shape[0]) if d[r, col, 2] > 0.05]
    near, far = rows[-3:], rows[:3]   # steep (bottom of the image) and toward the horizon
    mu_near, mu_far = d[near, col, 2].mean(), d[far, col, 2].mean()
    assert water.fresnel_dielectric(mu_far) > 2 * water.fresnel_dielectric(mu_near)
    assert L[far, col].mean() > 1.5 * L[near, col].mean()
    flat = load_scene({**s.to_dict(), "sea": {"surface": "diffuse"}})
    Lf = read_exr(render_frame(flat, tmp_path).exr_path).astype(np.float64)
    # a Lambertian sea under a uniform sky has one radiance whatever the view angle
    assert Lf[far, col].mean() == pytest.approx(Lf[near, col].mean(), rel=0.1)


def test_wave_slopes_come_from_the_motions_spectrum():
    # the thesis's sea state 5 (Table 6.1 row 6): a regular wave of 0.15 m at 0.5 Hz: slope
    # amplitude k A with deep-water k = (2 pi f)^2 / g, so mean-square slope (k A)^2 / 2
    s = load_scene({"motion": {"sea_state": 5}, "marker": None})
    wave, direction = water.scene_wave(s)
    slopes, side = water.wave_field(wave, direction, 0.0, 1)
    k = (2 * math.pi * 0.5) ** 2 / water.G
    # a tile of whole wavelengths along (7, -4) texel periods, 2.3 degrees off the wave's 30 degrees
    assert side == pytest.approx(math.hypot(7, 4) * 2 * math.pi / k)
    assert water.resolved_mss(slopes) == pytest.approx((k * 0.15) ** 2 / 2, rel=0.02)
    # irregular: Pierson-Moskowitz at significant amplitude A: the heights' variance is (A/2)^2
    irr = {"kind": "irregular", "amplitude_m": 0.3, "frequency_hz": 0.4, "spectrum": "pierson-moskowitz",
           "peak_enhancement": 3.3}
    sl, side = water.wave_field(irr, 30.0, 0.0, 2)
    n = sl.shape[0]
    kk = 2 * math.pi * np.fft.fftfreq(n, d=side / n)
    KU, KV = np.meshgrid(kk, kk)
    k2 = KU ** 2 + KV ** 2
    k2[0, 0] = 1.0
    # heights back from the slopes' divergence: eta_hat = -i (k . s_hat) / k^2
    eta = np.real(np.fft.ifft2(-1j * (KU * np.fft.fft2(sl[..., 0]) + KV * np.fft.fft2(sl[..., 1])) / k2))
    assert 2 * eta.std() == pytest.approx(0.3, rel=0.02)
    # the waves run toward 30 degrees (starboard of the bow): on the rectangle (v = port) -30
    # the slopes' principal axis (cos^2 spreading is symmetric about the mean direction)
    w, vec = np.linalg.eigh(np.cov(sl.reshape(-1, 2).T))
    axis = math.degrees(math.atan2(vec[1, 1], vec[0, 1])) % 180.0
    assert min(abs(axis - 150.0), abs(axis - 150.0 + 180.0)) < 8.0
    assert w[1] > 2 * w[0]
    # the map's resolved slopes leave the Cox-Munk remainder to the microfacets
    res = water.resolved_mss(sl)
    assert water.surface_alpha(20.0, sl) == pytest.approx(math.sqrt(water.cox_munk_mss(20.0) - res))
    assert water.surface_alpha(0.0, sl) == pytest.approx(math.sqrt(0.003))


def test_the_sea_field_is_checked():
    with pytest.raises(DeckmarkError) as exc:
        load_scene({"sea": {"surface": "glass"}}, source="x.yaml")
    assert exc.value.field == "sea.surface"
    with pytest.raises(DeckmarkError) as exc:
        load_scene({"sea": {"wind_speed_mps": -1}}, source="x.yaml")
    assert exc.value.field == "sea.wind_speed_mps"


def test_negative_deck_frame_glints(tmp_path):
    s = load_scene("scenarios/render/negative-deck.yaml", overrides={"camera.width_px": 160, "camera.height_px": 120})
    truth = ground_truth(s, scene_geometry(s))
    assert truth["glint"]["specular_in_image"] and truth["glint"]["fraction"] > 0.02
    rec = render_frame(s.model_copy(update={"render": s.render.model_copy(update={"spp": 8})}), tmp_path)
    L = read_exr(rec.exr_path)
    u, v = rec.truth["glint"]["specular_px"]
    # the glint outshines the sunlit deck paint in the render, too
    paint = s.sun.irradiance_w_m2 * math.sin(math.radians(s.sun.elevation_deg)) * s.deck.reflectance / math.pi
    patch = L[int(v) - 2:int(v) + 3, int(u) - 2:int(u) + 3]
    assert np.median(patch) > paint


def test_negatives_scenario_frames_contain_glint():
    sc = load_scenario("scenarios/negatives.yaml")
    counts = []
    for f in frame_plans(sc):
        if f.is_negative:
            s = load_scene(sc.scene, overrides=f.overrides)
            counts.append(ground_truth(s, scene_geometry(s))["glint"]["fraction"] > 0.005)
    # the sun and camera drawn at random: a glint in view in a third or more of the 24 frames
    assert len(counts) == 24 and sum(counts) >= 8


@pytest.mark.parametrize("direction_deg", [0.0, 45.0])
def test_rendered_sea_carries_the_waves_wavelength_and_direction(tmp_path, direction_deg):
    # a regular wave of 1 Hz travelling toward the bow (or 45 degrees to starboard of it):
    # deep-water wavelength g / (2 pi f^2) = 1.56 m; seen obliquely under a uniform sky,
    # Fresnel makes the radiance follow the slope along the view
    f_hz = 1.0
    s = load_scene({
        "seed": 2, "camera": {"preset": "jevois-60deg", **SMALL}, "sensor": {"noise": False}, "marker": None,
        "pose": {"range_m": 4.0, "azimuth_deg": 0, "elevation_deg": 30, "camera_pitch_deg": -30,
                 "camera_yaw_deg": 180},
        "motion": {"wave": {"amplitude_m": 0.03, "frequency_hz": f_hz, "direction_deg": direction_deg}},
        "sun": {"elevation_deg": 50, "azimuth_deg": 180}, "sky": {"model": "uniform"},
        "sea": {"wind_speed_mps": 0.0}, "render": {"spp": 8}})
    L = read_exr(render_frame(s, tmp_path).exr_path).astype(np.float64).ravel()
    geo = scene_geometry(s)
    d = _pixel_rays_L(geo)
    o = geo.T_L_cam[:3, 3]
    t = (s.deck.freeboard_m - o[2]) / np.where(d[:, 2] > 1e-3, d[:, 2], np.nan)
    x, y = o[0] + t * d[:, 0], o[1] + t * d[:, 1]
    # the sea 2-7 m ahead of the camera (farther, a pixel spans more than half a wavelength)
    sea = np.isfinite(t) & (x > s.deck.size_m[0] / 2 + 0.2) & (x < 12.0)
    assert sea.sum() > 3000
    k = (2 * math.pi * f_hz) ** 2 / water.G
    xs, ys = x[sea], y[sea]
    v = L[sea] - np.polyval(np.polyfit(xs, L[sea], 3), xs)   # less Fresnel's own rise toward the horizon

    def amplitude(kx, ky=0.0):
        return abs(np.mean(v * np.exp(-1j * (kx * xs + ky * ys))))
    # the window is about 6.7 m long: the peak's half-width is about 0.25 k
    c, sn = math.cos(math.radians(direction_deg)), math.sin(math.radians(direction_deg))
    a = amplitude(k * c, k * sn)
    others = [amplitude(0.6 * k * c, 0.6 * k * sn), amplitude(1.5 * k * c, 1.5 * k * sn),
              amplitude(k * c, -k * sn) if sn else amplitude(0.0, k)]   # the mirror image: port, not starboard
    assert a > 3 * max(others)
