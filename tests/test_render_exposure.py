"""Exposure, gain and the response curve (``render/sensor.py``) on real Mitsuba renders at 160x120.

- radiometry: sunlit white, black and deck patches give the digital numbers that
  irradiance x albedo / pi x exposure x responsivity x gain, through the response curve, predicts;
- the auto-exposure: its meter read again from the rendered radiance lands on the target,
  exposure time goes first and gain second, the limits hold, and the ground truth records the
  exposure the image was made with next to the shutter the blur was traced with;
- the ready scenarios' frames are exposed where a real camera's would be.
"""

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from deckmark.bench import scenario_run as sr
from deckmark.errors import DeckmarkError
from deckmark.render.frame import render_frame
from deckmark.render.geometry import rng_for, scene_geometry
from deckmark.render.load import load_scene
from deckmark.render.output import read_exr
from deckmark.render.sensor import (choose_exposure, decode, encode, exposure_for, noise_std_dn,
                                    responsivity_e_per_radiance_s, sensor_image)
from deckmark.scenario import load_scenario
from ready_scenarios import BENCH as READY, missing_extras

ROOT = Path(__file__).resolve().parents[1]
HOVER = ROOT / "scenarios/render/thesis-hover.yaml"
SMALL = {"camera.width_px": 160, "camera.height_px": 120}

# The face-on patch scene: a 60-degree pinhole 1 m above the 24-inch tag36h11 print (a cell is
# 8.4 px), sun at 55 degrees; nothing but sun and sky lights the deck's top.
E_SUN, E_SKY, SUN_ELEV = 500.0, 100.0, 55.0
RHO = {"black": 0.04, "deck": 0.25, "white": 0.85}


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return tmp_path_factory.mktemp("exposure")


def _read(rec) -> np.ndarray:
    return cv2.imread(str(rec.png_path), cv2.IMREAD_GRAYSCALE)


def _patch_scene(sensor: dict):
    return load_scene({"seed": 21, "camera": {"preset": "jevois-60deg", "width_px": 160, "height_px": 120},
                       "marker": {"array": "tag36h11_24in"},
                       "pose": {"range_m": 1.0, "elevation_deg": 90.0},
                       "sun": {"elevation_deg": SUN_ELEV, "azimuth_deg": 135.0, "irradiance_w_m2": E_SUN,
                               "sky_irradiance_w_m2": E_SKY},
                       # a uniform sky: cosine sampling finds it without noise, so 4 spp give flat patches
                       "sky": {"model": "uniform"},
                       "sensor": {"noise": False, **sensor}, "render": {"spp": 4, "max_depth": 2}})


def _interior_medians(img: np.ndarray, predicted: dict) -> dict:
    """Median DN of the pixels inside each kind of patch: pixels whose 5x5 neighbourhood is
    flat (within 1 DN), given to the patch whose predicted DN is nearest (a clipped patch takes
    the clipped pixels, so they are never given to another)."""
    flat = (cv2.dilate(img, np.ones((5, 5), np.uint8)).astype(int) - cv2.erode(img, np.ones((5, 5), np.uint8))) <= 1
    names = list(predicted)
    levels = np.array([predicted[n] for n in names])
    nearest = np.argmin(np.abs(img[..., None].astype(float) - levels), axis=-1)
    found = {}
    for i, name in enumerate(names):
        px = img[flat & (nearest == i)]
        if px.size >= 40:
            found[name] = float(np.median(px))
    return found


def test_srgb_curve_is_iec_61966_2_1():
    s = load_scene({}).sensor
    # IEC 61966-2-1: 18 % grey (the default target) encodes to 0.4614, i.e. 117.65 of 255
    assert float(encode(0.18, s)) == pytest.approx(1.055 * 0.18 ** (1 / 2.4) - 0.055, rel=1e-12)
    assert 255 * float(encode(0.18, s)) == pytest.approx(117.65, abs=0.01)
    # the linear toe and the power segment meet (continuous at 0.0031308 -> 0.04045)
    assert float(encode(0.0031308, s)) == pytest.approx(0.04045, abs=1e-5)
    for x in (0.0, 0.001, 0.0031308, 0.05, 0.18, 0.5, 1.0):
        assert decode(float(encode(x, s)), s) == pytest.approx(x, abs=1e-12)
    g = load_scene({"sensor": {"response": "gamma", "response_gamma": 2.2}}).sensor
    assert float(encode(0.5, g)) == pytest.approx(0.5 ** (1 / 2.2), rel=1e-12)


@pytest.mark.parametrize("response", ["srgb", "linear", "gamma"])
def test_sunlit_patches_give_the_digital_numbers_radiometry_predicts(out, response):
    spec = _patch_scene({"response": response})
    # Lambertian patch in sun and sky: L = rho (E_sun sin(elevation) + E_sky) / pi (W m^-2 sr^-1)
    E = E_SUN * math.sin(math.radians(SUN_ELEV)) + E_SKY
    L = {k: rho * E / math.pi for k, rho in RHO.items()}
    # responsivity from its definition: QE * A_pix * pi / (4 F^2) over the photon energy h c / lambda
    # at 550 nm (QE 0.6, 3.75 um pixels, f/2: the SensorSpec defaults)
    R = 0.6 * (3.75e-6) ** 2 * math.pi / (4 * 2.0 ** 2) / (6.62607015e-34 * 299792458.0 / 550e-9)
    assert responsivity_e_per_radiance_s(spec) == pytest.approx(R, rel=1e-12)
    gain, black, full_well = 2.0, 4.0, 10000.0
    # first the white print at 70 % of full scale; then, for the linear numbers, the black one at
    # 50 % (at 70 % white it would sit 8 DN above black, where rounding alone is over 3 %)
    exposures = {"white": 0.7 * full_well / (gain * R * L["white"]),
                 "black": 0.5 * full_well / (gain * R * L["black"])}
    settings = [(exposures["white"], ("white", "deck", "black") if response != "linear" else ("white", "deck"))]
    if response == "linear":
        settings.append((exposures["black"], ("black",)))
    sensor = spec.sensor
    for t, patches in settings:
        s = _patch_scene({"response": response, "exposure_s": t, "gain": gain, "black_level_dn": black})
        rec = render_frame(s, out)
        assert rec.truth["exposure"]["exposure_s"] == pytest.approx(t, rel=1e-12)
        assert rec.truth["exposure"]["gain"] == gain and rec.truth["exposure"]["shutter_s"] == rec.truth["exposure"]["exposure_s"]
        # DN = black + 255 f(L R t g / full well)
        predicted = {k: min(black + 255.0 * float(encode(L[k] * R * t * gain / full_well, sensor)), 255.0) for k in RHO}
        found = _interior_medians(_read(rec), predicted)
        for k in patches:
            assert k in found, (k, predicted)
            assert found[k] == pytest.approx(predicted[k], rel=0.03), (response, k, found[k], predicted[k])


def _centre_weights(h: int, w: int) -> np.ndarray:
    # the documented centre weighting: exp(-2 (dx^2 + dy^2)), distances in half-widths and half-heights
    v = (np.arange(h) - (h - 1) / 2) / (h / 2)
    u = (np.arange(w) - (w - 1) / 2) / (w / 2)
    wts = np.exp(-2 * (v[:, None] ** 2 + u[None, :] ** 2))
    return wts / wts.sum()


def test_auto_exposure_meters_the_render_onto_the_target_and_the_truth_says_so(out):
    s = load_scene(HOVER, overrides={**SMALL, "render.spp": 4, "sensor.noise": False})
    rec = render_frame(s, out)
    ex = rec.truth["exposure"]
    assert ex["mode"] == "auto" and ex["limit"] == "none" and ex["response"] == "srgb"
    assert ex["gain"] == 1.0     # a sunlit deck needs no gain: microseconds of exposure do
    L = read_exr(rec.exr_path).astype(np.float64)
    # the meter read again from the radiance: weighted mean signal, clipped at full scale
    k = responsivity_e_per_radiance_s(s) * ex["exposure_s"] * ex["gain"] / s.sensor.full_well_e
    signal = float(np.sum(_centre_weights(*L.shape) * np.minimum(L * k, 1.0)))
    # (the sensor meters in float32: its mean is good to about 1e-7)
    assert ex["metered_signal"] == pytest.approx(signal, rel=1e-6)
    assert signal == pytest.approx(0.18, rel=1e-6) and ex["target_signal"] == 0.18
    assert ex["metered_dn"] == pytest.approx(117.65, abs=0.01) and ex["target_dn"] == pytest.approx(117.65, abs=0.01)
    # the image is the sensor's at the recorded exposure and gain, bit for bit
    fixed = s.model_copy(update={"sensor": s.sensor.model_copy(update={"exposure_s": ex["exposure_s"],
                                                                       "gain": ex["gain"]})})
    again = sensor_image(read_exr(rec.exr_path), fixed, ex["exposure_s"], rng=rng_for(s.seed, "sensor"))
    assert np.array_equal(again, _read(rec))
    assert rec.truth["sensor"]["exposure_s"] == ex["exposure_s"] and rec.truth["sensor"]["gain"] == ex["gain"]
    assert ex["saturated_fraction"] == pytest.approx(float(np.mean(_read(rec) == 255)))
    # the blur was traced with the exposure fixed before the render (auto: a sunlit deck's), and
    # the truth says so: it is the ray model's shutter, and not the metered exposure
    geo = scene_geometry(s)
    assert ex["shutter_s"] == pytest.approx(geo.ray_model.exposure_s, rel=1e-12)
    assert ex["shutter_s"] == pytest.approx(exposure_for(s), rel=1e-12)
    assert abs(ex["exposure_s"] / ex["shutter_s"] - 1) > 0.05   # this frame meters away from a sunlit deck
    R = responsivity_e_per_radiance_s(s)
    E = 500 * math.sin(math.radians(55)) + 100
    # the planned shutter puts sunlit deck paint (0.25) at 18 % of full scale
    assert geo.exposure_s * R * 0.25 * E / math.pi / 10000 == pytest.approx(0.18, rel=1e-9)
    # the content-independent mode's shutter is its exposure
    white = render_frame(s.model_copy(update={"sensor": s.sensor.model_copy(update={"exposure_s": "sunlit-white"})}), out)
    assert white.truth["exposure"]["shutter_s"] == white.truth["exposure"]["exposure_s"]
    assert white.truth["exposure"]["mode"] == "sunlit-white" and white.truth["exposure"]["target_dn"] is None


def test_exposure_time_goes_first_then_gain_within_the_limits(out):
    s = load_scene(HOVER, overrides={**SMALL, "render.spp": 4, "sensor.noise": False})
    L = read_exr(render_frame(s, out).exr_path)
    base = choose_exposure(L, s, 1e-5)
    product = base.exposure_s * base.gain
    sensor = s.sensor
    # the same frame under dimmer light (radiance is linear in the sun and sky together)
    for dim in (1e-1, 1e-2, 1e-3, 1e-4, 1e-5):
        ex = choose_exposure(L * dim, s, 1e-5)
        want = product / dim
        if want <= sensor.max_exposure_s:           # exposure time alone
            # (the dimmed radiance is float32: 1e-7 of rounding)
            assert ex.gain == 1.0 and ex.exposure_s == pytest.approx(want, rel=1e-6) and ex.limit == "none"
        elif want <= sensor.max_exposure_s * sensor.max_gain:    # then gain, at the longest exposure
            assert ex.exposure_s == sensor.max_exposure_s and ex.gain == pytest.approx(want / ex.exposure_s, rel=1e-6)
            assert 1.0 < ex.gain <= 8.0 and ex.limit == "none"
        else:                                       # under-exposed at both limits
            assert (ex.exposure_s, ex.gain, ex.limit) == (sensor.max_exposure_s, 8.0, "max_gain")
            assert ex.metered_signal < 0.18
        if ex.limit == "none":
            assert ex.metered_signal == pytest.approx(0.18, rel=1e-6)
    assert {choose_exposure(L * d, s, 1e-5).limit for d in (1e-3, 1e-4, 1e-5)} == {"none", "max_gain"}
    # 1/54 s (the AR0135's 54 Hz frame, thesis section 3.2) and 8x (the AR0130 family's top analog stage)
    assert sensor.max_exposure_s == pytest.approx(1 / 54) and sensor.max_gain == 8.0
    # too bright for the shortest exposure: over-exposed at gain 1
    bright = choose_exposure(L * 1e3, s, 1e-5)
    assert (bright.exposure_s, bright.gain, bright.limit) == (sensor.min_exposure_s, 1.0, "min_exposure_s")
    assert bright.metered_signal > 0.18
    # a black frame: everything at its limit
    assert choose_exposure(np.zeros_like(L), s, 1e-5).limit == "max_gain"


def test_metering_window_reads_only_the_centre():
    s = load_scene({"sensor": {"auto_metering": "window", "auto_metering_window": 0.5}})
    L = np.full((120, 160), 1.0, np.float32)
    L[30:90, 40:120] = 40.0    # the centred half-width, half-height window
    win = choose_exposure(L, s, 1e-5)
    assert win.metered_radiance == pytest.approx(40.0, rel=1e-6)
    centre = choose_exposure(L, load_scene({}), 1e-5)
    weights = _centre_weights(120, 160)
    assert centre.metered_radiance == pytest.approx(float(np.sum(weights * L)), rel=1e-6)
    # the centre-weighted meter sees some of the dark surround, so it exposes longer
    assert 1.0 < centre.metered_radiance < 40.0 and centre.exposure_s > win.exposure_s


def test_the_meter_counts_clipped_pixels_at_full_scale():
    # 5 % of the frame 1000 times brighter than the rest: exposed for the plain mean, the rest
    # would sit at 0.35 % of full scale. A camera metering its own clipped output settles where
    # 0.05 * 1 + 0.95 * k = 0.18 (k the signal per unit radiance), the bright part clipped.
    s = load_scene({"sensor": {"auto_metering": "window", "auto_metering_window": 1.0, "response": "linear",
                               "auto_target_fraction": 0.18}})
    L = np.ones((120, 160), np.float32)
    L.ravel()[:: 20] = 1000.0
    ex = choose_exposure(L, s, 1e-5)
    k = responsivity_e_per_radiance_s(s) * ex.exposure_s * ex.gain / s.sensor.full_well_e
    assert k == pytest.approx((0.18 - 0.05) / 0.95, rel=1e-6)
    assert ex.metered_signal == pytest.approx(0.18, rel=1e-6) and ex.limit == "none"
    img = sensor_image(L, s.model_copy(update={"sensor": s.sensor.model_copy(update={"noise": False})}), 1e-5)
    assert np.mean(img == 255) == pytest.approx(0.05) and np.median(img) == round(255 * k)


def test_noise_through_the_srgb_curve_matches_its_slope():
    s = load_scene({"marker": {"array": "tag36h11_24in"}, "sensor": {"exposure_s": "sunlit-white", "read_noise_e": 8.0}})
    t = exposure_for(s)
    for level in (20.0, 60.0, 120.0):    # 870 to 5,200 electrons: 22 % to 60 % of the curve's input
        img = sensor_image(np.full((300, 300), level, np.float32), s, t, rng=rng_for(3, "sensor")).astype(float)
        signal = level * responsivity_e_per_radiance_s(s) * t / 1e4
        assert img.mean() == pytest.approx(255 * float(encode(signal, s.sensor)), abs=0.1)
        want = math.sqrt(noise_std_dn(255 * float(encode(signal, s.sensor)), s) ** 2 + 1 / 12)   # plus quantization
        assert img.std() == pytest.approx(want, rel=0.05)


@pytest.mark.parametrize("path", READY, ids=[p.stem for p in READY])
def test_ready_scenario_frames_are_exposed_like_a_camera(path, out):
    # One tiny frame of each ready scenario (its first, a negative for negatives.yaml), daylight
    # all of them. Under the old sunlit-white exposure with linear numbers 36-94 % of these
    # pixels were under 10 DN (the sea at 5 DN); the 125-degree lens leaves its corners beyond
    # the fold black, 12 % of the image, whatever the exposure.
    if missing_extras(path):
        pytest.skip(f"{path.name} needs the optional extra(s) {missing_extras(path)}, not installed here")
    plan = sr.build_plan(load_scenario(path))
    scene = load_scene(plan.scenes[0].to_dict(), overrides={**SMALL, "render.spp": 4})
    rec = render_frame(scene, out)
    img = _read(rec)
    assert rec.truth["exposure"]["limit"] == "none"
    assert np.mean(img < 10) <= 0.5, f"{path.stem}: {np.mean(img < 10):.2f} of the pixels under 10 DN"
    if path.stem == "thesis-hover":
        # The thesis hover in daylight: the median within 70-160 DN, 1.5 stops under to 1 stop over
        # 18 % grey through the sRGB curve (decode(70/255) = 0.063, decode(160/255) = 0.35)
        assert 70 <= np.median(img) <= 160, np.median(img)


@pytest.mark.parametrize("sensor, field", [
    ({"exposure_s": "bright"}, "sensor.exposure_s"),
    ({"exposure_s": -1e-3}, "sensor.exposure_s"),
    ({"min_exposure_s": 1e-2, "max_exposure_s": 1e-3}, "sensor.max_exposure_s"),
    ({"gain": 10.0}, "sensor.max_gain"),                      # above the default max_gain 8
    ({"auto_target_fraction": 1.0}, "sensor.auto_target_fraction"),
    ({"response": "log"}, "sensor.response"),
    ({"auto_metering": "spot"}, "sensor.auto_metering"),
    ({"auto_metering_window": 0.0}, "sensor.auto_metering_window"),
])
def test_bad_exposure_settings_name_the_field(sensor, field):
    with pytest.raises(DeckmarkError) as err:
        load_scene({"sensor": sensor})
    assert err.value.field == field
    # a fixed exposure takes any gain: max_gain bounds only the auto-exposure
    assert load_scene({"sensor": {"exposure_s": 1e-3, "gain": 10.0}}).sensor.gain == 10.0
