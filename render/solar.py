"""The sun from date, time and place, and the clear or overcast sky's irradiance.

Position
--------
NOAA's solar calculator equations (NOAA Global Monitoring Laboratory, "Solar Calculation
Details" and its spreadsheets), which are J. Meeus, *Astronomical Algorithms* (2nd ed.,
Willmann-Bell 1998): chapter 25's low-accuracy Sun (geometric mean longitude and anomaly,
equation of the centre, nutation and aberration folded into the apparent longitude, the
obliquity corrected by the same lunar-node term) and eq. 28.3 (W. M. Smart's series) for the
equation of time. Meeus states the low-accuracy Sun's longitude to 0.01 degree; Smart's
equation of time adds a few seconds of time. Against NREL's SPA (Reda & Andreas 2008,
+-0.0003 degree, through pvlib) this implementation is within 0.02 degree of angle on the
sky over 1900-2100 (0.018 degree at worst on 3000 random instants and places, polar and
southern sites included; ``tests/test_render_solar.py``).

Simplifications, each under the stated accuracy:

- the time is UTC, used as UT1 (|UT1 - UTC| < 0.9 s) and as the dynamical time of the series
  (Delta T, about 69 s in 2026, moves the Sun by 0.0008 degree along the ecliptic);
- the position is geocentric: the solar parallax (8.8 arcsec at most) is left out.

Refraction is on: the apparent elevation is the true one plus Saemundsson's refraction
(Sky & Telescope 72:70, 1986; Meeus eq. 16.4), R = 1.02' / tan(h + 10.3 / (h + 5.11)) for
the true altitude h in degrees, scaled by (P / 1010 hPa) (283 K / (273 K + T)), at the
standard atmosphere P = 1010 hPa, T = 10 degC (the formula NREL's SPA uses). It is applied
down to a true altitude of -1 degree, where the sun is below the horizon whatever the
refraction; R is 29' at a true altitude of 0, 5.4' at 10 degrees, 1.0' at 45 degrees.

The level frame's azimuth (bow = 0, starboard = 90) is the true azimuth less the ship's true
heading: the level frame is the ship's mean attitude, its x along the bow's heading.

Irradiance
----------
Clear sky: Ineichen & Perez (2002), "A new airmass independent formulation for the Linke
turbidity coefficient", Solar Energy 73(3):151-157, at sea level, with the Linke turbidity
T_L (at air mass 2):

- GHI = 0.868 I0 sin(e) exp(-0.0387 AM (1 + (T_L - 1)))          (fh1 = fh2 = 1 at sea level)
- DNI = min(b I0 exp(-0.09 AM (T_L - 1)),  GHI (1 - (0.1 - 0.2 exp(-T_L)) / (0.1 + 0.882)) / sin(e)),
  b = 0.664 + 0.163
- DHI = GHI - DNI sin(e)

with e the apparent elevation, AM Kasten & Young's (1989, Applied Optics 28:4735) relative
optical air mass 1 / (sin e + 0.50572 (e + 6.07995 deg)^-1.6364) (sea level: absolute = relative),
and I0 = 1361 W/m^2 (Kopp & Lean 2011, Geophys. Res. Lett. 38, L01706) / R^2, R the Sun's
distance in AU (1 AU where the sun is placed by angle, without a date). The enhancement
factor exp(0.01 AM^1.8) on GHI of Perez et al. (2002, Solar Energy 73:307-317) is not applied
(pvlib's default: it misbehaves at high air mass). Reno, Hansen & Stein (Sandia SAND2012-2389,
2012) found this model among the best of the simple clear-sky models; its error is mostly the
turbidity's: DNI changes by a factor exp(-0.09 AM) per unit of T_L (10 % at 55 degrees'
elevation, 19 % at 25 degrees).

Overcast: Kasten & Czeplak (1980), "Solar and terrestrial radiation dependent on the amount
and type of cloud", Solar Energy 24:177-189: G / G_clear = 1 - 0.75 (N / 8)^3.4 and
D / G = 0.3 + 0.7 (N / 8)^2; at full cover (N = 8 oktas) the global irradiance is 0.25 of
the clear sky's and all of it diffuse: no direct beam, sky = 0.25 GHI_clear.

The sensor's band: the renderer's irradiances are "in the sensor's band", turned into
photons at 550 nm (``sensor.py``). The band assumed here is 400-700 nm (a monochrome sensor
behind an IR-cut filter, centred on the 550 nm the sensor counts photons at). Its share of
broadband irradiance, from the ASTM G173-03 reference spectra (air mass 1.5): direct
0.4164 (the ``direct`` spectrum), diffuse sky 0.5294 (``global`` on the 37-degree tilt less
``direct`` times the cosine of its 11.24-degree incidence: the diffuse sky is bluer), and
0.4297 of ``global`` for an overcast sky (cloud light is about as white as global light).
Fixed shares are a simplification: a low sun's beam is redder than at air mass 1.5.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from datetime import datetime, timezone

SOLAR_CONSTANT_W_M2 = 1361.0      # total solar irradiance at 1 AU (Kopp & Lean 2011: 1360.8 +- 0.5)
STANDARD_PRESSURE_HPA = 1010.0    # refraction's reference pressure (Saemundsson; NREL SPA)
STANDARD_TEMPERATURE_C = 10.0     # refraction's reference temperature
REFRACTION_FLOOR_DEG = -1.0       # no refraction below this true altitude (the sun is set anyway)

BAND_NM = (400.0, 700.0)          # the sensor's band assumed for irradiances "in band"
# shares of broadband irradiance in BAND_NM, trapezoid integrals of ASTM G173-03 (280-4000 nm)
BAND_FRACTION_DIRECT = 0.4164     # direct-normal spectrum
BAND_FRACTION_DIFFUSE = 0.5294    # global-tilt less direct x cos(11.24 deg): the diffuse sky
BAND_FRACTION_GLOBAL = 0.4297     # global-tilt spectrum: an overcast sky's light

OVERCAST_GLOBAL_FRACTION = 0.25   # Kasten & Czeplak 1980 at N = 8 oktas: 1 - 0.75 (8/8)^3.4

# what the ground truth names as the sources (``scene.SunSpec.record``)
POSITION_MODEL = "NOAA solar calculator equations (Meeus 1998, ch. 25 low accuracy, eq. 28.3)"
REFRACTION_MODEL = "Saemundsson 1986 (Meeus eq. 16.4) at 1010 hPa, 10 degC"
SKY_MODELS = {"clear-sky": "Ineichen & Perez 2002, sea level, Kasten & Young 1989 air mass",
              "overcast": "Kasten & Czeplak 1980 at 8 oktas: 0.25 x Ineichen & Perez 2002 GHI, all diffuse"}

_UNIX_EPOCH_JD = 2440587.5        # Julian day of 1970-01-01T00:00:00Z
_J2000_JD = 2451545.0             # Julian day of 2000-01-01T12:00:00 (J2000.0)


def julian_day(time_utc: datetime) -> float:
    """Julian day (days) of a UTC date-time; a naive one is taken as UTC."""
    if time_utc.tzinfo is None:
        time_utc = time_utc.replace(tzinfo=timezone.utc)
    return _UNIX_EPOCH_JD + time_utc.timestamp() / 86400.0


@dataclass(frozen=True)
class SunEphemeris:
    """The Sun's geocentric place at one instant (NOAA / Meeus ch. 25, 28)."""

    julian_century: float           # centuries of 36525 days since J2000.0
    apparent_longitude_deg: float   # ecliptic longitude, with nutation and aberration (degrees)
    obliquity_deg: float            # true obliquity of the ecliptic (degrees)
    declination_deg: float          # apparent declination (degrees)
    right_ascension_deg: float      # apparent right ascension (degrees, 0-360)
    equation_of_time_min: float     # apparent minus mean solar time (minutes)
    distance_au: float              # Sun-Earth distance (AU)


def sun_ephemeris(jd: float) -> SunEphemeris:
    """The Sun's apparent place at a Julian day (NOAA's equations, after Meeus ch. 25 and eq. 28.3).

    Parameters
    ----------
    jd : float
        Julian day (days). The series is in dynamical time; NOAA, and this module, pass UT.

    Returns
    -------
    SunEphemeris
    """
    t = (jd - _J2000_JD) / 36525.0
    mean_longitude = (280.46646 + t * (36000.76983 + 0.0003032 * t)) % 360.0           # L0, Meeus 25.2
    mean_anomaly = 357.52911 + t * (35999.05029 - 0.0001537 * t)                     # M, 25.3
    eccentricity = 0.016708634 - t * (0.000042037 + 0.0000001267 * t)                # e, 25.4
    m = math.radians(mean_anomaly)
    centre = (math.sin(m) * (1.914602 - t * (0.004817 + 0.000014 * t))                # C
              + math.sin(2 * m) * (0.019993 - 0.000101 * t) + math.sin(3 * m) * 0.000289)
    true_longitude = mean_longitude + centre
    true_anomaly = math.radians(mean_anomaly + centre)
    distance = 1.000001018 * (1 - eccentricity ** 2) / (1 + eccentricity * math.cos(true_anomaly))  # 25.5
    node = math.radians(125.04 - 1934.136 * t)                                        # Omega
    apparent_longitude = true_longitude - 0.00569 - 0.00478 * math.sin(node)          # lambda
    mean_obliquity = 23.0 + (26.0 + (21.448 - t * (46.8150 + t * (0.00059 - t * 0.001813))) / 60.0) / 60.0  # 22.2
    obliquity = mean_obliquity + 0.00256 * math.cos(node)                             # 25.8
    lam, eps = math.radians(apparent_longitude), math.radians(obliquity)
    declination = math.degrees(math.asin(math.sin(eps) * math.sin(lam)))             # 25.7
    right_ascension = math.degrees(math.atan2(math.cos(eps) * math.sin(lam), math.cos(lam))) % 360.0  # 25.6
    # the equation of time, Meeus eq. 28.3 (Smart), as NOAA's spreadsheets use it
    y = math.tan(eps / 2) ** 2
    l0 = math.radians(mean_longitude)
    eot_rad = (y * math.sin(2 * l0) - 2 * eccentricity * math.sin(m)
               + 4 * eccentricity * y * math.sin(m) * math.cos(2 * l0)
               - 0.5 * y * y * math.sin(4 * l0) - 1.25 * eccentricity ** 2 * math.sin(2 * m))
    return SunEphemeris(julian_century=t, apparent_longitude_deg=apparent_longitude % 360.0,
                        obliquity_deg=obliquity, declination_deg=declination,
                        right_ascension_deg=right_ascension,
                        equation_of_time_min=4.0 * math.degrees(eot_rad), distance_au=distance)


def refraction_deg(true_elevation_deg: float, pressure_hpa: float = STANDARD_PRESSURE_HPA,
                   temperature_c: float = STANDARD_TEMPERATURE_C) -> float:
    """Atmospheric refraction (degrees) lifting the sun seen at a true altitude (degrees).

    Saemundsson (1986), Meeus eq. 16.4: R = 1.02' / tan(h + 10.3 / (h + 5.11)), scaled by
    (P / 1010 hPa) (283 K / (273 K + T)). 0 below a true altitude of -1 degree.
    """
    h = float(true_elevation_deg)
    if h < REFRACTION_FLOOR_DEG:
        return 0.0
    arcmin = 1.02 / math.tan(math.radians(h + 10.3 / (h + 5.11)))
    return arcmin / 60.0 * (pressure_hpa / 1010.0) * (283.0 / (273.0 + temperature_c))


@dataclass(frozen=True)
class SolarPosition:
    """Where the sun is seen from a place at an instant (angles in degrees)."""

    time_utc: str                  # ISO 8601, UTC
    latitude_deg: float            # north positive
    longitude_deg: float           # east positive
    declination_deg: float
    equation_of_time_min: float    # minutes
    hour_angle_deg: float          # west of the meridian positive, in (-180, 180]
    true_elevation_deg: float      # geometric, without refraction
    refraction_deg: float
    elevation_deg: float           # apparent: true elevation plus refraction
    azimuth_deg: float             # true azimuth, clockwise from north, in [0, 360)
    distance_au: float             # Sun-Earth distance (AU)

    def to_dict(self) -> dict:
        return asdict(self)


def solar_position(time_utc: datetime, latitude_deg: float, longitude_deg: float, *,
                   pressure_hpa: float = STANDARD_PRESSURE_HPA,
                   temperature_c: float = STANDARD_TEMPERATURE_C) -> SolarPosition:
    """The sun's apparent elevation and true azimuth seen from a place at an instant.

    Parameters
    ----------
    time_utc : datetime
        The instant; a naive datetime is UTC, an aware one is converted to UTC.
    latitude_deg : float
        Degrees north (negative south), in [-90, 90].
    longitude_deg : float
        Degrees east (negative west).
    pressure_hpa, temperature_c : float
        The air the refraction is computed for (hPa, degC); the standard 1010 hPa and 10 degC
        by default.

    Returns
    -------
    SolarPosition
        Apparent elevation (true plus Saemundsson's refraction) and azimuth clockwise from
        true north, to NOAA's / Meeus's 0.01 degree.
    """
    if time_utc.tzinfo is None:
        time_utc = time_utc.replace(tzinfo=timezone.utc)
    time_utc = time_utc.astimezone(timezone.utc)
    jd = julian_day(time_utc)
    sun = sun_ephemeris(jd)
    minutes_utc = ((jd + 0.5) % 1.0) * 1440.0
    true_solar_time = minutes_utc + sun.equation_of_time_min + 4.0 * longitude_deg     # minutes
    hour_angle = (true_solar_time / 4.0) % 360.0 - 180.0      # degrees, 0 at true solar noon
    phi, delta, h_ang = math.radians(latitude_deg), math.radians(sun.declination_deg), math.radians(hour_angle)
    sin_e = math.sin(phi) * math.sin(delta) + math.cos(phi) * math.cos(delta) * math.cos(h_ang)
    true_elevation = math.degrees(math.asin(max(-1.0, min(1.0, sin_e))))
    # azimuth from north through east: atan2 of the east and north parts of the sun's direction
    east = -math.cos(delta) * math.sin(h_ang)
    north = math.sin(delta) * math.cos(phi) - math.cos(delta) * math.sin(phi) * math.cos(h_ang)
    azimuth = math.degrees(math.atan2(east, north)) % 360.0
    refr = refraction_deg(true_elevation, pressure_hpa, temperature_c)
    return SolarPosition(time_utc=time_utc.isoformat().replace("+00:00", "Z"),
                         latitude_deg=float(latitude_deg), longitude_deg=float(longitude_deg),
                         declination_deg=sun.declination_deg, equation_of_time_min=sun.equation_of_time_min,
                         hour_angle_deg=hour_angle, true_elevation_deg=true_elevation, refraction_deg=refr,
                         elevation_deg=min(true_elevation + refr, 90.0), azimuth_deg=azimuth,
                         distance_au=sun.distance_au)


def deck_azimuth_deg(true_azimuth_deg: float, ship_heading_deg: float) -> float:
    """The sun's azimuth in the level frame (bow = 0, starboard = 90, degrees in [0, 360)).

    Parameters
    ----------
    true_azimuth_deg : float
        The sun's azimuth, degrees clockwise from true north.
    ship_heading_deg : float
        The bow's true heading, degrees clockwise from true north.
    """
    return (true_azimuth_deg - ship_heading_deg) % 360.0


def relative_air_mass(apparent_elevation_deg: float) -> float:
    """Kasten & Young (1989) relative optical air mass at an apparent solar elevation (degrees).

    AM = 1 / (sin e + 0.50572 (e + 6.07995)^-1.6364); 1.0 at the zenith, 38 at the horizon.
    """
    e = float(apparent_elevation_deg)
    if e <= -6.07995:
        raise ValueError(f"apparent_elevation_deg: expected the sun above -6.08 degrees, got {e}")
    return 1.0 / (math.sin(math.radians(e)) + 0.50572 * (e + 6.07995) ** -1.6364)


def extraterrestrial_irradiance_w_m2(distance_au: float = 1.0) -> float:
    """The solar beam above the atmosphere, normal to it (W/m^2), at a distance (AU) from the Sun."""
    return SOLAR_CONSTANT_W_M2 / distance_au ** 2


@dataclass(frozen=True)
class SkyIrradiance:
    """Broadband irradiances of a sky model (W/m^2) and the inputs that gave them."""

    model: str                        # "clear-sky" (Ineichen-Perez) or "overcast" (Kasten-Czeplak N = 8)
    elevation_deg: float              # apparent solar elevation used (degrees)
    linke_turbidity: float            # T_L at air mass 2
    air_mass: float                   # Kasten-Young relative air mass (sea level: absolute)
    extraterrestrial_w_m2: float      # I0, normal to the beam above the atmosphere
    dni_w_m2: float                   # direct beam, normal to it
    dhi_w_m2: float                   # diffuse sky on a horizontal plane
    ghi_w_m2: float                   # global on a horizontal plane: DHI + DNI sin(e)

    def to_dict(self) -> dict:
        return asdict(self)


def ineichen_perez(apparent_elevation_deg: float, linke_turbidity: float, *,
                   extraterrestrial_w_m2: float = SOLAR_CONSTANT_W_M2) -> SkyIrradiance:
    """Clear-sky irradiance at sea level after Ineichen & Perez (2002).

    Parameters
    ----------
    apparent_elevation_deg : float
        The sun's apparent elevation (degrees); at or below 0 every irradiance is 0.
    linke_turbidity : float
        Linke turbidity T_L at air mass 2 (1: a clean, dry atmosphere; 2-3 clear; 5+ hazy).
    extraterrestrial_w_m2 : float
        I0 (W/m^2): the solar constant over the squared Sun-Earth distance in AU.

    Returns
    -------
    SkyIrradiance
        DNI, DHI and GHI (W/m^2), broadband.
    """
    e, tl, i0 = float(apparent_elevation_deg), float(linke_turbidity), float(extraterrestrial_w_m2)
    if e <= 0.0:
        return SkyIrradiance("clear-sky", e, tl, math.inf, i0, 0.0, 0.0, 0.0)
    am = relative_air_mass(e)
    sin_e = math.sin(math.radians(e))
    # sea level: fh1 = exp(-h / 8000) = 1, fh2 = exp(-h / 1250) = 1, cg1 = 0.868, cg2 = 0.0387
    ghi = 0.868 * i0 * sin_e * math.exp(-0.0387 * am * (1.0 + (tl - 1.0)))
    beam = (0.664 + 0.163) * i0 * math.exp(-0.09 * am * (tl - 1.0))
    beam_limit = ghi * (1.0 - (0.1 - 0.2 * math.exp(-tl)) / (0.1 + 0.882)) / sin_e
    dni = max(min(beam, beam_limit), 0.0)
    return SkyIrradiance("clear-sky", e, tl, am, i0, dni, ghi - dni * sin_e, ghi)


def overcast(clear: SkyIrradiance) -> SkyIrradiance:
    """A fully overcast sky (8 oktas) after Kasten & Czeplak (1980): no beam, 0.25 of clear GHI as diffuse."""
    ghi = OVERCAST_GLOBAL_FRACTION * clear.ghi_w_m2
    return SkyIrradiance("overcast", clear.elevation_deg, clear.linke_turbidity, clear.air_mass,
                         clear.extraterrestrial_w_m2, 0.0, ghi, ghi)


def sky_model(model: str, apparent_elevation_deg: float, linke_turbidity: float,
              distance_au: float = 1.0) -> SkyIrradiance:
    """Broadband irradiance of the ``clear-sky`` or ``overcast`` model (W/m^2)."""
    clear = ineichen_perez(apparent_elevation_deg, linke_turbidity,
                           extraterrestrial_w_m2=extraterrestrial_irradiance_w_m2(distance_au))
    if model == "clear-sky":
        return clear
    if model == "overcast":
        return overcast(clear)
    raise ValueError(f"irradiance_model: expected 'clear-sky' or 'overcast', got {model!r}")


def in_band(sky: SkyIrradiance) -> tuple[float, float]:
    """The renderer's (beam, sky) irradiances in the sensor's band (W/m^2).

    Beam: DNI x BAND_FRACTION_DIRECT, normal to the beam. Sky: DHI x BAND_FRACTION_DIFFUSE on a
    horizontal plane, or x BAND_FRACTION_GLOBAL under an overcast.
    """
    sky_share = BAND_FRACTION_GLOBAL if sky.model == "overcast" else BAND_FRACTION_DIFFUSE
    return sky.dni_w_m2 * BAND_FRACTION_DIRECT, sky.dhi_w_m2 * sky_share
