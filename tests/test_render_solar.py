"""The sun from date, time and place (render/solar.py), the clear and overcast sky, and the
scene's ``sun`` fields that use them: published values, NREL's SPA and pvlib's models (pvlib is
a test-only dependency, an independent implementation), and a real render."""

import math
from datetime import datetime, timedelta, timezone

import numpy as np
import pandas as pd
import pytest

from deckmark.errors import DeckmarkError
from deckmark.render import solar
from deckmark.render.environment import sun_direction_L
from deckmark.render.load import load_scene

try:   # the independent implementations (NREL's SPA, Ineichen-Perez, ASTM G173): the [test] extra
    import pvlib
except ImportError:
    pvlib = None
needs_pvlib = pytest.mark.skipif(pvlib is None, reason="pvlib (a test extra) is not installed")

BASE = {"marker": {"array": "thesis_48h12_24in"}}
# the thesis's State College, PA (40.8 N, 77.9 W), on the June solstice
STATE_COLLEGE = {"time_utc": "2026-06-21T12:00Z", "latitude_deg": 40.8, "longitude_deg": -77.9, "ship_heading_deg": 0}
UTC = timezone.utc

# The stated accuracy checked against SPA: Meeus gives 0.01 degree for the low-accuracy Sun's
# longitude; with Smart's equation of time the position on the sky stays within 0.02 degree.
POSITION_TOL_DEG = 0.02


def _unit(elevation_deg, azimuth_deg):
    e, a = np.radians(elevation_deg), np.radians(azimuth_deg)
    return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1)


# -- published values ---------------------------------------------------------------------------

def test_meeus_example_25a_sun_low_accuracy():
    # Meeus, Astronomical Algorithms (2nd ed. 1998), Example 25.a: 1992 October 13.0 TD,
    # JDE 2448908.5: apparent longitude 199.90895, obliquity 23.43999, right ascension
    # 198.38083, declination -7.78507 degrees, R = 0.99766 AU (printed to 5 decimals)
    sun = solar.sun_ephemeris(2448908.5)
    assert sun.julian_century == pytest.approx(-0.072183436, abs=1e-9)
    assert sun.apparent_longitude_deg == pytest.approx(199.90895, abs=2e-5)
    assert sun.obliquity_deg == pytest.approx(23.43999, abs=1e-5)
    assert sun.right_ascension_deg == pytest.approx(198.38083, abs=1e-5)
    assert sun.declination_deg == pytest.approx(-7.78507, abs=1e-5)
    assert sun.distance_au == pytest.approx(0.99766, abs=1e-5)


def test_meeus_example_28b_equation_of_time():
    # Meeus Example 28.b, the same instant through eq. 28.3: E = +13 min 42.7 s (printed to 0.1 s)
    sun = solar.sun_ephemeris(2448908.5)
    assert sun.equation_of_time_min * 60 == pytest.approx(13 * 60 + 42.7, abs=0.1)


def test_julian_day_of_j2000_and_the_meeus_example():
    # J2000.0 is JD 2451545.0 (2000 January 1, 12h); Meeus Example 7.a: 1957 October 4.81 = JD 2436116.31
    assert solar.julian_day(datetime(2000, 1, 1, 12, tzinfo=UTC)) == 2451545.0
    t = datetime(1957, 10, 4, tzinfo=UTC) + timedelta(days=0.81)
    assert solar.julian_day(t) == pytest.approx(2436116.31, abs=1e-6)
    assert solar.julian_day(datetime(2000, 1, 1, 12)) == 2451545.0   # naive: UTC


def test_spa_worked_example_golden_colorado():
    # Reda & Andreas, Solar Position Algorithm for Solar Radiation Applications (NREL/TP-560-34302,
    # 2008), worked example: 2003 October 17, 12:30:30 local (UTC-7), 39.742476 N, 105.1786 W,
    # 820 hPa, 11 degC: topocentric zenith 50.11162, azimuth 194.34024 degrees (from north)
    p = solar.solar_position(datetime(2003, 10, 17, 12, 30, 30, tzinfo=timezone(timedelta(hours=-7))),
                             39.742476, -105.1786, pressure_hpa=820, temperature_c=11)
    assert 90 - p.elevation_deg == pytest.approx(50.11162, abs=POSITION_TOL_DEG)
    assert p.azimuth_deg == pytest.approx(194.34024, abs=POSITION_TOL_DEG)
    assert p.time_utc == "2003-10-17T19:30:30Z"


@pytest.mark.parametrize("instant", [datetime(2026, 3, 20, 14, 46, tzinfo=UTC),
                                     datetime(2026, 9, 23, 0, 5, tzinfo=UTC)])
def test_the_sun_crosses_the_equator_at_the_published_equinoxes(instant):
    # USNO "Earth's Seasons and Apsides" / IMCCE: the 2026 equinoxes at March 20 14:46 and
    # September 23 00:05 UT. 0.01 degree of the Sun's longitude (Meeus's accuracy) is 14.6
    # minutes of its motion, so the declination must change sign within 15 minutes of them.
    before = solar.sun_ephemeris(solar.julian_day(instant - timedelta(minutes=15))).declination_deg
    after = solar.sun_ephemeris(solar.julian_day(instant + timedelta(minutes=15))).declination_deg
    assert before * after < 0


def test_refraction_is_saemundsson_at_the_standard_atmosphere():
    # Meeus eq. 16.4: R = 1.02' / tan(h + 10.3 / (h + 5.11)); 28.98' at h = 0, 1.01' at 45 degrees
    assert solar.refraction_deg(0.0) * 60 == pytest.approx(1.02 / math.tan(math.radians(10.3 / 5.11)), rel=1e-12)
    assert solar.refraction_deg(45.0) * 60 == pytest.approx(1.0127, abs=1e-4)
    assert solar.refraction_deg(-1.5) == 0.0
    # pressure and temperature scale it as P / 1010 hPa x 283 / (273 + T)
    assert solar.refraction_deg(10.0, 505.0, 10.0) == pytest.approx(solar.refraction_deg(10.0) / 2, rel=1e-12)
    # Bennett's formula (Meeus 16.3), R from the apparent altitude, is 16.4's counterpart: the two
    # agree within half an arcminute everywhere above the horizon
    for h in np.linspace(-0.5, 89.0, 400):
        r = solar.refraction_deg(h)
        h0 = h + r
        bennett = 1.0 / math.tan(math.radians(h0 + 7.31 / (h0 + 4.4))) / 60.0
        assert abs(r - bennett) < 0.5 / 60


# -- against NREL's SPA (pvlib) -------------------------------------------------------------------

SITES = [
    ("State College", 40.8, -77.9),
    ("Longyearbyen (polar day and night)", 78.22, 15.65),
    ("McMurdo (southern polar day)", -77.85, 166.67),
    ("Cape Town", -33.92, 18.42),
    ("Hobart", -42.88, 147.33),
    ("Ushuaia", -54.8, -68.3),
    ("Equator at the date line", 0.0, 180.0),
    ("Singapore Strait", 1.25, 103.8),
    ("North Sea", 57.0, 3.0),
    ("Near the North Pole", 89.5, -40.0),
]


def _instants():
    # 1900-2100, every month, hours spread over the day (a fixed pseudo-random draw)
    rng = np.random.default_rng(7)
    years = rng.integers(1900, 2101, 240)
    starts = pd.to_datetime([f"{y}-{m:02d}-01" for y, m in zip(years, rng.integers(1, 13, 240))], utc=True)
    return starts + pd.to_timedelta(rng.integers(0, 28 * 86400, 240), unit="s")


@needs_pvlib
@pytest.mark.parametrize("name, lat, lon", SITES)
def test_position_within_0_02_degree_of_spa(name, lat, lon):
    times = _instants()
    ref = pvlib.solarposition.spa_python(times, lat, lon, altitude=0.0, pressure=101000.0, temperature=10.0,
                                         delta_t=None)
    mine = [solar.solar_position(t.to_pydatetime(), lat, lon) for t in times]
    e_true = np.array([p.true_elevation_deg for p in mine])
    e_app = np.array([p.elevation_deg for p in mine])
    az = np.array([p.azimuth_deg for p in mine])
    sep = np.degrees(np.arccos(np.clip(np.sum(_unit(e_true, az) * _unit(ref["elevation"].values, ref["azimuth"].values),
                                              axis=1), -1.0, 1.0)))
    assert sep.max() < POSITION_TOL_DEG, (name, sep.max())
    assert np.abs(e_true - ref["elevation"].values).max() < POSITION_TOL_DEG
    # refraction: SPA applies the same Saemundsson formula while the sun's true altitude is above -0.83 deg
    up = ref["elevation"].values > -0.8
    if up.any():
        spa_refraction = (ref["apparent_elevation"] - ref["elevation"]).values[up]
        mine_refraction = [solar.refraction_deg(h) for h in ref["elevation"].values[up]]
        assert np.allclose(mine_refraction, spa_refraction, atol=1e-7)
        assert np.abs(e_app - ref["apparent_elevation"].values)[up].max() < POSITION_TOL_DEG
    # above and below the horizon agree wherever the sun is clearly on one side of it
    clear = np.abs(ref["apparent_elevation"].values) > POSITION_TOL_DEG
    assert np.array_equal(e_app[clear] > 0, ref["apparent_elevation"].values[clear] > 0)


@needs_pvlib
def test_sun_earth_distance_matches_spa():
    times = _instants()
    ref = pvlib.solarposition.nrel_earthsun_distance(times, delta_t=None).values
    mine = np.array([solar.sun_ephemeris(solar.julian_day(t.to_pydatetime())).distance_au for t in times])
    assert np.abs(mine - ref).max() < 1e-4   # 0.02 % of I0 = 1361 / R^2


# -- the level frame: the ship's heading ----------------------------------------------------------

def test_level_frame_azimuth_is_true_azimuth_less_heading():
    assert solar.deck_azimuth_deg(90.0, 90.0) == 0.0     # bow east, sun east: dead ahead
    assert solar.deck_azimuth_deg(180.0, 90.0) == 90.0   # bow east, sun south: to starboard
    assert solar.deck_azimuth_deg(10.0, 350.0) == 20.0
    assert solar.deck_azimuth_deg(350.0, 10.0) == 340.0  # port bow


@pytest.mark.parametrize("heading", [0.0, 37.5, 90.0, 181.0, 300.0])
def test_sun_direction_in_level_frame_is_the_ned_direction_turned_by_the_heading(heading):
    s = load_scene({**BASE, "sun": {**STATE_COLLEGE, "ship_heading_deg": heading}})
    p = solar.solar_position(datetime(2026, 6, 21, 12, tzinfo=UTC), 40.8, -77.9)
    e, a = math.radians(p.elevation_deg), math.radians(p.azimuth_deg)
    ned = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), -math.sin(e)])   # north, east, down
    h = math.radians(heading)
    R_ned_L = np.array([[math.cos(h), -math.sin(h), 0.0], [math.sin(h), math.cos(h), 0.0], [0.0, 0.0, 1.0]])
    assert np.allclose(sun_direction_L(s), R_ned_L.T @ ned, atol=1e-12)


def test_southern_noon_sun_is_north_and_astern_of_a_ship_heading_south():
    # Cape Town at the June solstice, true solar noon: the sun is due north, 90 - 33.92 - 23.44 degrees up
    eot = solar.sun_ephemeris(solar.julian_day(datetime(2026, 6, 21, 11, tzinfo=UTC))).equation_of_time_min
    t = datetime(2026, 6, 21, 12, tzinfo=UTC) - timedelta(minutes=4 * 18.42 + eot)
    s = load_scene({**BASE, "sun": {"time_utc": t.isoformat(), "latitude_deg": -33.92, "longitude_deg": 18.42,
                                    "ship_heading_deg": 180}})
    rec = s.sun.record()
    assert min(rec["true_azimuth_deg"], 360 - rec["true_azimuth_deg"]) < 0.2
    assert rec["true_elevation_deg"] == pytest.approx(90 - 33.92 - 23.44, abs=0.02)
    assert min(s.sun.azimuth_deg, 360 - s.sun.azimuth_deg) == pytest.approx(180, abs=0.2)   # astern


# -- clear and overcast sky ---------------------------------------------------------------------

@needs_pvlib
def test_air_mass_is_kasten_young_as_pvlib_computes_it():
    e = np.array([0.0, 0.5, 2.0, 5.0, 10.0, 30.0, 41.81, 60.0, 90.0])
    ref = pvlib.atmosphere.get_relative_airmass(90 - e, model="kastenyoung1989")
    assert np.allclose([solar.relative_air_mass(x) for x in e], ref, rtol=1e-12)
    assert solar.relative_air_mass(90.0) == pytest.approx(1.0, abs=5e-4)


@needs_pvlib
@pytest.mark.parametrize("turbidity", [1.0, 2.0, 3.0, 4.5, 7.0])
def test_ineichen_perez_matches_pvlib(turbidity):
    for e in (0.2, 1.0, 3.0, 10.0, 25.0, 41.8, 55.0, 75.0, 90.0):
        mine = solar.ineichen_perez(e, turbidity, extraterrestrial_w_m2=1340.0)
        am = pvlib.atmosphere.get_relative_airmass(90 - e)   # sea level: absolute = relative
        ref = pvlib.clearsky.ineichen(90 - e, am, turbidity, altitude=0, dni_extra=1340.0)
        assert mine.ghi_w_m2 == pytest.approx(float(ref["ghi"]), rel=1e-9)
        assert mine.dni_w_m2 == pytest.approx(float(ref["dni"]), rel=1e-9)
        assert mine.dhi_w_m2 == pytest.approx(float(ref["dhi"]), rel=1e-9, abs=1e-9)


def test_ineichen_perez_formula_and_its_properties():
    # Ineichen & Perez 2002 at sea level, sun overhead (Kasten-Young AM = 0.99971), T_L = 3:
    # GHI = 0.868 I0 exp(-0.0387 AM T_L), DNI = 0.827 I0 exp(-0.09 AM (T_L - 1)), DHI = GHI - DNI
    am = solar.relative_air_mass(90.0)
    sky = solar.ineichen_perez(90.0, 3.0, extraterrestrial_w_m2=1361.0)
    assert sky.ghi_w_m2 == pytest.approx(0.868 * 1361 * math.exp(-0.0387 * am * 3), rel=1e-12)
    assert sky.dni_w_m2 == pytest.approx(0.827 * 1361 * math.exp(-0.09 * am * 2), rel=1e-12)
    assert sky.dhi_w_m2 == pytest.approx(sky.ghi_w_m2 - sky.dni_w_m2, rel=1e-12)
    for e in (2.0, 20.0, 60.0):
        skies = [solar.ineichen_perez(e, tl) for tl in (2.0, 3.0, 5.0)]
        for s in skies:
            assert s.ghi_w_m2 == pytest.approx(s.dhi_w_m2 + s.dni_w_m2 * math.sin(math.radians(e)), rel=1e-12)
            assert 0 < s.dhi_w_m2 < s.ghi_w_m2
        assert skies[0].dni_w_m2 > skies[1].dni_w_m2 > skies[2].dni_w_m2   # more turbid: weaker beam
    night = solar.ineichen_perez(-1.0, 3.0)
    assert night.ghi_w_m2 == night.dni_w_m2 == night.dhi_w_m2 == 0.0


def test_overcast_is_kasten_czeplak_at_eight_oktas():
    # Kasten & Czeplak 1980: G / G_clear = 1 - 0.75 (N/8)^3.4, D / G = 0.3 + 0.7 (N/8)^2; N = 8
    clear = solar.sky_model("clear-sky", 40.0, 3.0)
    cloudy = solar.sky_model("overcast", 40.0, 3.0)
    assert cloudy.ghi_w_m2 == pytest.approx(clear.ghi_w_m2 * (1 - 0.75 * 1.0 ** 3.4), rel=1e-12)
    assert cloudy.dhi_w_m2 == pytest.approx(cloudy.ghi_w_m2 * (0.3 + 0.7 * 1.0 ** 2), rel=1e-12)
    assert cloudy.dni_w_m2 == 0.0
    assert solar.in_band(cloudy) == (0.0, pytest.approx(cloudy.ghi_w_m2 * solar.BAND_FRACTION_GLOBAL))


@needs_pvlib
def test_band_fractions_are_the_astm_g173_shares_of_400_to_700_nm():
    # ASTM G173-03 reference spectra (air mass 1.5), as pvlib ships them; trapezoid integrals
    spectra = pvlib.spectrum.get_reference_spectra(standard="ASTM G173-03")
    wl = spectra.index.values

    def share(y):
        band = (wl >= solar.BAND_NM[0]) & (wl <= solar.BAND_NM[1])
        return np.trapezoid(y[band], wl[band]) / np.trapezoid(y, wl)

    # the standard's sun: 48.236 degrees from the zenith, on a 37-degree tilt facing it
    incidence = math.radians(48.236 - 37.0)
    diffuse = spectra["global"].values - spectra["direct"].values * math.cos(incidence)
    assert np.trapezoid(spectra["direct"].values, wl) == pytest.approx(900.1, abs=0.1)   # the standard's totals
    assert np.trapezoid(spectra["global"].values, wl) == pytest.approx(1000.4, abs=0.1)
    assert share(spectra["direct"].values) == pytest.approx(solar.BAND_FRACTION_DIRECT, abs=5e-5)
    assert share(spectra["global"].values) == pytest.approx(solar.BAND_FRACTION_GLOBAL, abs=5e-5)
    assert share(diffuse) == pytest.approx(solar.BAND_FRACTION_DIFFUSE, abs=5e-5)


# -- the scene's sun fields -----------------------------------------------------------------------

@needs_pvlib
def test_sun_placed_by_time_and_place_matches_spa_and_the_clear_sky():
    s = load_scene({**BASE, "sun": STATE_COLLEGE})
    ref = pvlib.solarposition.spa_python(pd.DatetimeIndex(["2026-06-21 12:00"], tz="UTC"), 40.8, -77.9,
                                         pressure=101000.0, temperature=10.0, delta_t=None)
    assert s.sun.elevation_deg == pytest.approx(float(ref["apparent_elevation"].iloc[0]), abs=POSITION_TOL_DEG)
    assert s.sun.azimuth_deg == pytest.approx(float(ref["azimuth"].iloc[0]), abs=POSITION_TOL_DEG)   # heading 0
    rec = s.sun.record()
    assert rec["placed_by"] == "time-and-place" and rec["irradiance_model"] == "clear-sky" and rec["turbidity"] == 3.0
    dni_extra = solar.SOLAR_CONSTANT_W_M2 / rec["distance_au"] ** 2
    am = pvlib.atmosphere.get_relative_airmass(90 - s.sun.elevation_deg)
    cs = pvlib.clearsky.ineichen(90 - s.sun.elevation_deg, am, 3.0, altitude=0, dni_extra=dni_extra)
    assert s.sun.irradiance_w_m2 == pytest.approx(float(cs["dni"]) * solar.BAND_FRACTION_DIRECT, rel=1e-9)
    assert s.sun.sky_irradiance_w_m2 == pytest.approx(float(cs["dhi"]) * solar.BAND_FRACTION_DIFFUSE, rel=1e-9)
    assert rec["dni_w_m2"] == pytest.approx(float(cs["dni"]), rel=1e-9)


def test_defaults_and_the_angle_path_are_unchanged():
    s = load_scene(BASE)
    assert (s.sun.elevation_deg, s.sun.azimuth_deg, s.sun.irradiance_w_m2, s.sun.sky_irradiance_w_m2) == \
        (55.0, 135.0, 500.0, 100.0)
    assert s.sun.irradiance_model == "given" and s.sun.turbidity is None
    given = load_scene({**BASE, "sun": {"elevation_deg": 30, "azimuth_deg": 200, "irradiance_w_m2": 321.5,
                                        "sky_irradiance_w_m2": 12.25}})
    assert (given.sun.elevation_deg, given.sun.azimuth_deg, given.sun.irradiance_w_m2,
            given.sun.sky_irradiance_w_m2) == (30.0, 200.0, 321.5, 12.25)
    assert given.sun.record() == {"placed_by": "angles", "elevation_deg": 30.0, "azimuth_deg": 200.0,
                                  "irradiance_model": "given", "irradiance_w_m2": 321.5, "sky_irradiance_w_m2": 12.25}


def test_clear_sky_from_a_given_elevation_and_overcast():
    s = load_scene({**BASE, "sun": {"elevation_deg": 55, "irradiance_model": "clear-sky", "turbidity": 2.0}})
    sky = solar.ineichen_perez(55.0, 2.0)   # no date: the Sun at 1 AU
    assert (s.sun.irradiance_w_m2, s.sun.sky_irradiance_w_m2) == solar.in_band(sky)
    grey = load_scene({**BASE, "sun": {**STATE_COLLEGE, "irradiance_model": "overcast"}})
    clear = load_scene({**BASE, "sun": STATE_COLLEGE})
    assert grey.sun.irradiance_w_m2 == 0.0
    assert grey.sun.sky_irradiance_w_m2 == pytest.approx(0.25 * clear.sun.record()["ghi_w_m2"]
                                                         * solar.BAND_FRACTION_GLOBAL, rel=1e-12)
    fixed = load_scene({**BASE, "sun": {**STATE_COLLEGE, "irradiance_model": "given", "irradiance_w_m2": 400}})
    assert (fixed.sun.irradiance_w_m2, fixed.sun.sky_irradiance_w_m2) == (400.0, 100.0)


def test_polar_day_is_a_daytime_scene_and_polar_night_is_refused():
    # Longyearbyen at midnight on the June solstice: the sun is about 12 degrees up, to the north
    s = load_scene({**BASE, "sun": {"time_utc": "2026-06-21T23:00:00Z", "latitude_deg": 78.22,
                                    "longitude_deg": 15.65, "ship_heading_deg": 0}})
    assert 10 < s.sun.elevation_deg < 14 and min(s.sun.azimuth_deg, 360 - s.sun.azimuth_deg) < 10
    with pytest.raises(DeckmarkError) as exc:   # noon in the polar night
        load_scene({**BASE, "sun": {"time_utc": "2026-12-21T11:00:00Z", "latitude_deg": 78.22,
                                    "longitude_deg": 15.65, "ship_heading_deg": 0}})
    assert exc.value.field == "sun.time_utc"
    assert "degrees below the horizon at 2026-12-21T11:00:00Z (78.22 N, 15.65 E)" in exc.value.message
    assert "expected a daytime scene" in exc.value.message


@pytest.mark.parametrize("sun, field, words", [
    ({**STATE_COLLEGE, "elevation_deg": 30}, "sun.elevation_deg", "not both"),
    ({**STATE_COLLEGE, "azimuth_deg": 30}, "sun.azimuth_deg", "not both"),
    ({"time_utc": "2026-06-21T12:00Z"}, "sun.latitude_deg",
     "needs time_utc, latitude_deg, longitude_deg and ship_heading_deg"),
    ({"latitude_deg": 40.8, "longitude_deg": -77.9}, "sun.time_utc", "got only latitude_deg, longitude_deg"),
    ({"ship_heading_deg": 90}, "sun.time_utc", "needs time_utc"),
    ({**STATE_COLLEGE, "time_utc": "2026-06-21T03:00Z"}, "sun.time_utc", "below the horizon"),
    ({**STATE_COLLEGE, "time_utc": "2026-06-21"}, "sun.time_utc", "ISO 8601 date and time"),
    ({**STATE_COLLEGE, "time_utc": "midday"}, "sun.time_utc", "ISO 8601 date and time"),
    ({**STATE_COLLEGE, "time_utc": 1782043200}, "sun.time_utc", "ISO 8601 date and time"),
    ({**STATE_COLLEGE, "time_utc": "1850-06-21T12:00Z"}, "sun.time_utc", "1900-2100"),
    ({**STATE_COLLEGE, "latitude_deg": 91}, "sun.latitude_deg", "[-90, 90]"),
    ({**STATE_COLLEGE, "longitude_deg": 282.1}, "sun.longitude_deg", "[-180, 180]"),
    ({**STATE_COLLEGE, "latitude_deg": "40m"}, "sun.latitude_deg", "expected an angle"),
    ({**STATE_COLLEGE, "irradiance_w_m2": 500}, "sun.irradiance_w_m2", "irradiance_model: given"),
    ({**STATE_COLLEGE, "sky_irradiance_w_m2": 50}, "sun.sky_irradiance_w_m2", "irradiance_model: given"),
    ({"elevation_deg": 40, "turbidity": 3}, "sun.turbidity", "clear-sky and overcast"),
    ({**STATE_COLLEGE, "turbidity": 0.5}, "sun.turbidity", "greater than or equal to 1"),
    ({**STATE_COLLEGE, "irradiance_model": "cloudy"}, "sun.irradiance_model", "'given', 'clear-sky' or 'overcast'"),
    ({"elevation_deg": 0}, "sun.elevation_deg", "above the horizon"),
])
def test_bad_sun_input_names_the_field(sun, field, words):
    with pytest.raises(DeckmarkError) as exc:
        load_scene({**BASE, "sun": sun})
    assert exc.value.field == field
    assert words in exc.value.message


def test_time_forms_all_read_as_the_same_utc_instant():
    forms = ["2026-06-21T12:00Z", "2026-06-21T12:00:00+00:00", "2026-06-21T08:00-04:00", "2026-06-21 12:00",
             datetime(2026, 6, 21, 12, tzinfo=UTC), datetime(2026, 6, 21, 12)]   # YAML gives datetimes
    suns = [load_scene({**BASE, "sun": {**STATE_COLLEGE, "time_utc": t}}).sun for t in forms]
    assert {s.time_utc for s in suns} == {"2026-06-21T12:00:00Z"}
    assert len({s.elevation_deg for s in suns}) == 1


def test_the_dump_keeps_what_was_given_and_validates_to_the_same_sun():
    s = load_scene({**BASE, "sun": STATE_COLLEGE})
    d = s.to_dict()["sun"]
    assert d["elevation_deg"] is None and d["irradiance_w_m2"] is None and d["irradiance_model"] is None
    assert d["time_utc"] == "2026-06-21T12:00:00Z" and d["ship_heading_deg"] == 0.0
    again = load_scene(s.to_dict())
    assert again.sun == s.sun and again.sun.record() == s.sun.record()
    # a default scene's dump takes a time and place in an override, and a timed one refuses an angle
    timed = load_scene(load_scene(BASE).to_dict(), overrides={f"sun.{k}": v for k, v in STATE_COLLEGE.items()})
    assert timed.sun.elevation_deg == s.sun.elevation_deg and timed.sun.irradiance_model == "clear-sky"
    with pytest.raises(DeckmarkError, match="not both"):
        load_scene(s.to_dict(), overrides={"sun.elevation_deg": 40})
    # a value changed after validation is dumped, not mistaken for the default it replaced
    moved = load_scene(BASE).sun.model_copy(update={"elevation_deg": 30.0})
    assert moved.model_dump()["elevation_deg"] == 30.0 and moved.model_dump()["azimuth_deg"] is None


# -- a real render ------------------------------------------------------------------------------

def test_a_timed_frame_renders_as_its_angles_and_irradiances_given_directly(tmp_path):
    from deckmark.render.frame import render_frame
    from deckmark.render.output import read_exr

    tiny = {"seed": 5, "camera": {"preset": "jevois-60deg", "width_px": 160, "height_px": 120},
            "marker": {"array": "thesis_48h12_24in"}, "pose": {"range_m": 1.5, "elevation_deg": 70},
            "shadow": {"size_m": [0.6, 0.6], "height_m": 0.6, "cover_fraction": 0.4}, "render": {"spp": 4}}
    timed = load_scene({**tiny, "sun": STATE_COLLEGE})
    sun = timed.sun
    direct = load_scene({**tiny, "sun": {"elevation_deg": sun.elevation_deg, "azimuth_deg": sun.azimuth_deg,
                                         "irradiance_w_m2": sun.irradiance_w_m2,
                                         "sky_irradiance_w_m2": sun.sky_irradiance_w_m2}})
    a, b = render_frame(timed, tmp_path), render_frame(direct, tmp_path)
    assert a.frame_id != b.frame_id and a.rendered and b.rendered   # two scenes, two renders
    ra, rb = read_exr(a.exr_path), read_exr(b.exr_path)
    assert ra.max() > 0 and np.array_equal(ra, rb)
    import cv2
    png_a, png_b = (cv2.imread(str(r.png_path), cv2.IMREAD_UNCHANGED) for r in (a, b))
    assert np.array_equal(png_a, png_b)
    for key in ("tags", "T_cam_array", "exposure", "shadow_fraction"):
        assert a.truth[key] == b.truth[key]
    # the ground truth says where the sun came from
    src = a.truth["sun"]
    assert src["placed_by"] == "time-and-place" and src["time_utc"] == "2026-06-21T12:00:00Z"
    assert (src["latitude_deg"], src["longitude_deg"], src["ship_heading_deg"]) == (40.8, -77.9, 0.0)
    assert src["elevation_deg"] == a.truth["sun_elevation_deg"] == sun.elevation_deg
    assert src["irradiance_model"] == "clear-sky" and src["sky_model"].startswith("Ineichen & Perez 2002")
    assert src["irradiance_w_m2"] == sun.irradiance_w_m2 and src["dni_w_m2"] > src["irradiance_w_m2"]
    assert b.truth["sun"]["placed_by"] == "angles"
