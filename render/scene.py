"""The scene specification: typed and validated, before anything renders.

One YAML file (or dict, read by ``load.load_scene``) says what to render: the deck, the marker, where the camera is, the
sun and sky, a cast shadow, spray, haze, the camera and its sensor, and the seed. Every field
is checked here; a bad one raises :class:`deckmark.errors.DeckmarkError` naming the file and
the dotted field (``pose.range_m``) and saying what was expected.

Units: a field named ``*_m`` is a length in metres; it takes a number (metres) or a string
with a unit (``"24in"``, ``"3 m"``); sizes, distances and heights must be positive, offsets and
heave may be negative (``"-5cm"``). NaN and infinities are refused everywhere. A field named
``*_deg`` is an angle; a number is degrees, a string may say ``deg`` or ``rad``. A length given
to an angle field, or an angle to a length field, is refused.

Frames (ARCHITECTURE.md): the level frame L is the deck's mean frame (x bow, y starboard,
z down, origin at the landing-area centre, sea level ``freeboard_m`` below it). The deck
moves in L by roll, pitch and heave; the camera is placed in L relative to the array.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_serializer, model_validator

from deckmark.camera import PRESETS, CameraModel, load_camera
from deckmark.errors import DeckmarkError
from deckmark.limits import MAX_IMAGE_PIXELS, MAX_IMAGE_SIDE_PX, MAX_RANGE_M, MAX_SAMPLES_PER_FRAME, MAX_SAMPLES_PER_PIXEL
from deckmark.units import parse_length

from .seastate import thesis_condition

_REPO_ROOT = Path(__file__).resolve().parents[1]
MARKER_DIRS = (_REPO_ROOT / "scenarios" / "markers",)

_ANGLE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(deg|degrees|rad|radians|°)?\s*$")


def _length(value: Any) -> float:
    if isinstance(value, bool):
        raise ValueError(f"expected a length (metres, or a string with a unit), got {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        if _ANGLE.match(value) and re.search(r"(deg|rad|°)", value):
            raise ValueError(f"{value!r} is an angle; expected a length such as '3m' or '24in'")
        # parse_length takes sizes (never negative); offsets and heave may be: the sign is ours,
        # and the fields that must be positive say so themselves (PositiveLength)
        text = value.strip()
        sign = -1.0 if text.startswith("-") else 1.0
        try:
            return sign * parse_length(text[1:] if sign < 0 else text, allow_zero=True)
        except DeckmarkError as exc:
            raise ValueError(exc.message) from None
    raise ValueError(f"expected a length (metres, or a string with a unit), got {value!r}")


def _angle(value: Any) -> float:
    """Degrees."""
    if isinstance(value, bool):
        raise ValueError(f"expected an angle in degrees, got {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        match = _ANGLE.match(value)
        if not match:
            raise ValueError(f"expected an angle such as 45 or '45deg' or '0.79rad', got {value!r}")
        number, unit = float(match.group(1)), (match.group(2) or "deg")
        return math.degrees(number) if unit.startswith("rad") else number
    raise ValueError(f"expected an angle in degrees, got {value!r}")


Length = Annotated[float, BeforeValidator(_length)]
PositiveLength = Annotated[float, BeforeValidator(_length), Field(gt=0)]
NonNegativeLength = Annotated[float, BeforeValidator(_length), Field(ge=0)]
Angle = Annotated[float, BeforeValidator(_angle)]
Fraction = Annotated[float, Field(ge=0.0, le=1.0)]


class _Model(BaseModel):
    # NaN or an infinity in any field is refused: it would only surface later as a NaN pose
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class CameraSpec(_Model):
    """The lens and geometry: a preset, optionally rescaled or with fields replaced."""

    preset: str | None = "jevois-ar0135-125deg"
    file: str | None = None
    width_px: int | None = Field(None, gt=0, le=MAX_IMAGE_SIDE_PX)
    height_px: int | None = Field(None, gt=0, le=MAX_IMAGE_SIDE_PX)
    fov_x_deg: Angle | None = None
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    k1: float | None = None
    k2: float | None = None
    p1: float | None = None
    p2: float | None = None
    k3: float | None = None
    distortion: bool = True   # False: the preset's intrinsics with every coefficient zero
    # The lens's opening (``dome.py``): ``pinhole`` (every ray through one point, as before);
    # ``thin-lens``, an aperture of diameter focal length / ``sensor.f_number``, the focal length
    # fx x ``sensor_width_m`` / the image's width in pixels; ``auto``: thin-lens where drops on the
    # dome refract (``spray.dome_drop_model: refract``), else pinhole
    aperture: Literal["auto", "pinhole", "thin-lens"] = "auto"
    # thin-lens: the distance (m, along the optical axis) in focus; None: infinity, as a fixed-focus
    # M12 lens is set (its hyperfocal distance, f^2 / (N c), is 0.6 m at f = 2.95 mm, f/2, c = 7.5 um)
    focus_distance_m: PositiveLength | None = None
    # the sensor's active width (m) behind the lens: the AR0135's 1280 columns of 3.75 um (onsemi's
    # datasheet), which the JeVois bins 2x2 to 640 columns
    sensor_width_m: PositiveLength = 4.8e-3


class SensorSpec(_Model):
    """The image sensor behind the lens (electrons -> 8-bit numbers), see ``sensor.py``.

    The defaults are assumed values for a small global-shutter monochrome sensor like the
    AR0135 (3.75 um pixels): they are not from the thesis. The exposure limits come from what
    the project knows of the JeVois's AR0135 (``sensor.py``, "Exposure"), stated there.

    ``exposure_s`` is ``auto`` (the default: the sensor meters the rendered radiance and sets
    its exposure time, then its gain, toward ``auto_target_fraction``), ``sunlit-white`` (the time
    that puts a sunlit white print at ``auto_white_fraction`` of the full well, whatever the
    frame holds, at ``gain``) or a fixed time in seconds (at ``gain``).
    """

    exposure_s: float | Literal["auto", "sunlit-white"] = "auto"
    auto_white_fraction: Fraction = 0.6     # sunlit-white: a sunlit white print at this fraction of full well
    # auto: the metered mean's aim, a fraction of full scale before the response curve: 0.18 is
    # mid-grey (118 DN through the sRGB curve, 46 DN linear)
    auto_target_fraction: float = Field(0.18, gt=0, lt=1)
    auto_metering: Literal["centre-weighted", "window"] = "centre-weighted"
    auto_metering_window: float = Field(0.5, gt=0, le=1)   # window: its width and height, fractions of the image's
    min_exposure_s: float = Field(1e-6, gt=0)     # auto: shortest exposure time (s)
    max_exposure_s: float = Field(1 / 54, gt=0)   # auto: longest (s): the frame period at the AR0135's 54 Hz
    gain: float = Field(1.0, gt=0)           # analog gain (1 maps full well to 255); auto: the gain it starts from
    max_gain: float = Field(8.0, gt=0)       # auto: highest analog gain, used once the exposure is at max_exposure_s
    # what the digital numbers encode: the signal itself (linear) or a gamma-encoded signal:
    # the sRGB curve (IEC 61966-2-1) or a pure power DN = 255 x^(1 / response_gamma)
    response: Literal["srgb", "gamma", "linear"] = "srgb"
    response_gamma: float = Field(2.2, ge=1.0, le=4.0)
    full_well_e: float = Field(10000.0, gt=0)
    read_noise_e: float = Field(6.0, ge=0)
    black_level_dn: float = Field(0.0, ge=0, le=64)
    noise: bool = True
    pixel_pitch_m: PositiveLength = 3.75e-6
    f_number: float = Field(2.0, gt=0)
    quantum_efficiency: Fraction = 0.6
    shutter: Literal["global", "rolling"] = "global"
    line_time_s: float = Field(30e-6, ge=0)  # rolling shutter: time between the starts of two rows

    @model_validator(mode="before")
    @classmethod
    def _exposure_word(cls, data):
        # a misspelt mode would otherwise be reported as a number that failed to parse
        value = data.get("exposure_s") if isinstance(data, dict) else None
        if isinstance(value, str) and value not in ("auto", "sunlit-white"):
            try:
                float(value)
            except ValueError:
                raise ValueError(f"exposure_s: expected 'auto', 'sunlit-white' or a time in seconds, "
                                 f"got {value!r}") from None
        return data

    @model_validator(mode="after")
    def _check(self):
        if isinstance(self.exposure_s, (int, float)) and not 0 < self.exposure_s < 10:
            raise ValueError(f"exposure_s: expected 'auto', 'sunlit-white' or a time in seconds between 0 and 10, "
                             f"got {self.exposure_s!r}")
        if self.max_exposure_s <= self.min_exposure_s:
            raise ValueError(f"max_exposure_s: expected a longest exposure above min_exposure_s "
                             f"({self.min_exposure_s} s), got {self.max_exposure_s} s")
        if self.exposure_s == "auto" and self.max_gain < self.gain:
            raise ValueError(f"max_gain: expected at least gain ({self.gain}), the auto-exposure's starting gain, "
                             f"got {self.max_gain}")
        return self


class WetSpec(_Model):
    """A film of water on the deck (and marker): a smooth dielectric layer over the paint."""

    enabled: bool = True
    roughness: float = Field(0.05, gt=0, le=1)   # GGX alpha of the film's surface
    ior: float = Field(1.33, gt=1.0)


class ImageSpec(_Model):
    """A user's image (PNG or EXR, ``images.py``) and the physical size it covers."""

    file: str                                              # a path, relative to the scene file or the working folder
    size_m: tuple[PositiveLength, PositiveLength]          # width (columns) and height (rows) it covers, m


class OcclusionSpec(_Model):
    """Something on or over the marker (``deck.py``): a chain (a strip across it) or a deck fitting
    (a block) lying on the print, or the shadow of a person standing on the deck beside it."""

    kind: Literal["chain", "fitting", "person-shadow"] = "chain"
    # share of the array's area it hides (chain, fitting) or shades from the sun (person-shadow)
    fraction: float = Field(0.1, gt=0.0, le=0.9)
    height_m: PositiveLength = 0.01                # a chain's or fitting's top above the print
    reflectance: Fraction = 0.08                   # dark, dirty steel; a person's dark work clothes
    person_height_m: PositiveLength = 1.75         # the person (person-shadow): a box this tall,
    person_width_m: PositiveLength = 0.45          # this wide across the sun (shoulders),
    person_depth_m: PositiveLength = 0.25          # this deep toward the sun


class DeckSpec(_Model):
    size_m: tuple[PositiveLength, PositiveLength] = (3.0, 1.5)   # thesis 5.3.2.1: flat deck about 3 m long, 1.5 m wide
    reflectance: Fraction = 0.25                  # grey non-skid paint
    freeboard_m: PositiveLength = 0.5             # deck above sea level
    sea_reflectance: Fraction = 0.03
    wet: WetSpec | None = None
    clutter: int = Field(0, ge=0, le=200)         # random painted patches and boxes on the deck
    # Printed panels of random black and white cells, half of them inside a black border
    # ring: every quad a detector finds there holds random bits, the harshest false-positive
    # test (the thesis saw false detections from quads "fit to noise", section 4.2).
    random_textures: int = Field(0, ge=0, le=50)
    # the deck's top (``deck.py``): plain paint of ``reflectance``, or non-skid (its grit: +-12 %, 3 mm grain)
    material: Literal["plain", "non-skid"] = "plain"
    # white painted landing markings: any of circle (touchdown ring), lines (edges, centre line), H
    markings: tuple[Literal["circle", "lines", "H"], ...] = ()
    marking_reflectance: Fraction = 0.75
    wear: Fraction = 0.0      # share of the markings worn off (dimensionless)
    rust: Fraction = 0.0      # share of the deck rusted, most at its edges (dimensionless)
    texture: ImageSpec | None = None   # the user's own deck image (reflectances), centred on the deck


class SeaSpec(_Model):
    """The sea around the deck (``water.py``).

    ``surface: water`` (default) is a rough dielectric (n = 1.33) over the water body's
    ``deck.sea_reflectance``, normal-mapped with waves from the motion's spectrum
    (``waves``), roughened by Cox-Munk slopes for ``wind_speed_mps``: the sun glints and the
    sky's reflection brightens toward the horizon. ``diffuse`` is a matte plane of
    ``deck.sea_reflectance`` (no glint), as before.
    """

    surface: Literal["water", "diffuse"] = "water"
    # wind at 12.5 m above the sea (m/s); None: the middle of the sea state's WMO wind range, else 5
    wind_speed_mps: float | None = Field(None, ge=0.0, le=60.0)
    waves: bool = True      # draw the motion's waves as surface slopes (a normal map)


class MarkerSpec(_Model):
    array: str                                     # a *.array.json path, or a name in scenarios/markers/
    black_reflectance: Fraction = 0.04
    white_reflectance: Fraction = 0.85             # printed white is about 0.8-0.9, not 1.0
    finish: Literal["matte", "gloss"] = "matte"    # gloss: laminated, a dielectric coat over the print
    gloss_roughness: float = Field(0.08, gt=0, le=1)
    yaw_deg: Angle = 0.0                           # array x from the deck's x (bow) toward y
    offset_m: tuple[Length, Length] = (0.0, 0.0)   # array centre in the deck frame
    thickness_m: PositiveLength = 0.003175         # thesis 5.3.2.1: laminated to 1/8 inch plywood
    texture_max_px: int = Field(4096, ge=256, le=8192)
    image: ImageSpec | None = None            # the user's own print of the array, at the array's size
    occlusion: OcclusionSpec | None = None    # a chain or fitting on the print, or a person's shadow over it


class PoseSpec(_Model):
    """Where the camera is, relative to the array centre, in the level frame."""

    range_m: Annotated[float, BeforeValidator(_length), Field(gt=0, le=MAX_RANGE_M)] = 2.0
    azimuth_deg: Angle = 180.0          # from the array toward the camera, bow = 0, starboard = 90
    elevation_deg: Angle = 90.0         # above the deck plane; 90 = overhead
    camera_pitch_deg: Angle | None = None   # optical axis above the horizontal (negative = down); None aims at the array
    camera_yaw_deg: Angle = 0.0         # relative to facing the array
    camera_roll_deg: Angle = 0.0
    deck_roll_deg: Angle = 0.0
    deck_pitch_deg: Angle = 0.0
    deck_heave_m: Length = 0.0          # positive up

    @model_validator(mode="after")
    def _check(self):
        if self.range_m <= 0:
            raise ValueError("range_m: expected a positive distance from the array centre")
        if not -90.0 < self.elevation_deg <= 90.0:
            raise ValueError("elevation_deg: expected an angle in (-90, 90] degrees")
        return self


class WaveSpec(_Model):
    """The waves that move the deck (model scale).

    ``regular``: one sinusoid of ``amplitude_m`` (m) and ``frequency_hz`` (Hz), the deck rolling
    and pitching with ``roll_amplitude_deg`` / ``pitch_amplitude_deg`` (degrees).
    ``irregular``: a sea of ``components`` sinusoids from a Pierson-Moskowitz or JONSWAP
    (``peak_enhancement``: gamma) spectrum peaking at ``frequency_hz``, whose *significant*
    amplitudes, ``2 sqrt(m0)`` (half of H_s = 4 sqrt(m0)), are the given heave, roll and pitch
    amplitudes (``render.seastate.deck_motion``).
    """

    kind: Literal["regular", "irregular"] = "regular"
    amplitude_m: NonNegativeLength = 0.15
    frequency_hz: float = Field(0.5, gt=0)
    roll_amplitude_deg: Angle = 0.0
    pitch_amplitude_deg: Angle = 0.0
    # Recorded with the frame only: the roll and pitch amplitudes already say how the deck
    # answers a wave from this direction, so the motion model does not use it.
    direction_deg: Angle = 0.0
    # irregular: the amplitudes are significant ones (2 sqrt(m0)) of a sea with this spectrum
    components: int = Field(64, ge=1, le=400)
    spectrum: Literal["pierson-moskowitz", "jonswap"] = "pierson-moskowitz"
    peak_enhancement: float = Field(3.3, ge=1.0, le=10.0)   # JONSWAP gamma


class MotionSpec(_Model):
    """Deck motion from waves at ``time_s``, and the camera's own motion (for blur)."""

    sea_state: int | None = Field(None, ge=0, le=9)
    wave: WaveSpec | None = None
    time_s: float = 0.0
    camera_velocity_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)        # level frame
    camera_angular_velocity_deg_s: tuple[float, float, float] = (0.0, 0.0, 0.0)  # camera frame

    @model_validator(mode="after")
    def _check(self):
        if self.sea_state is not None and self.wave is not None:
            raise ValueError("give sea_state or wave, not both")
        if self.sea_state is not None:
            try:
                thesis_condition(self.sea_state)   # a code the thesis tested no wave in
            except DeckmarkError as exc:
                raise ValueError(f"sea_state: {exc.message}") from None
        return self


class SunSpec(_Model):
    """The sun and the sky: where the sun is, and how much light each gives (``environment.py``).

    The sun is placed in one of two ways, not both:

    - by angle: ``elevation_deg`` (apparent, above the horizon) and ``azimuth_deg`` in the level
      frame (bow = 0, starboard = 90); 55 and 135 degrees when neither way is given;
    - by date, time and place: ``time_utc`` (ISO 8601; a time without an offset is UTC),
      ``latitude_deg`` (north positive), ``longitude_deg`` (east positive) and
      ``ship_heading_deg`` (the bow's true heading, clockwise from north), all four. The
      apparent elevation and true azimuth come from NOAA's solar calculator equations with
      Saemundsson's refraction (``solar.py``: within 0.02 degree of NREL's SPA, 1900-2100);
      the level frame's azimuth is the true azimuth less the heading. A sun at or below the
      horizon is refused (no night scenes).

    The light, by ``irradiance_model``: ``given`` takes ``irradiance_w_m2`` (direct beam,
    normal to it) and ``sky_irradiance_w_m2`` (diffuse, on a horizontal plane, uniform sky), in
    the sensor's band, 500 and 100 W/m^2 unless given; ``clear-sky`` computes both from the
    sun's elevation and the Linke ``turbidity`` (Ineichen & Perez 2002), ``overcast`` gives no
    beam and a sky of a quarter of the clear sky's global irradiance (Kasten & Czeplak 1980,
    8 oktas); both scaled to the sensor's 400-700 nm band (``solar.in_band``). The default is
    ``clear-sky`` for a sun placed by time and place, ``given`` otherwise.

    After validation the fields hold what the renderer uses (the computed elevation, azimuth
    and irradiances included); ``model_dump`` writes back only what was given (the computed
    ones as null), so a dumped spec validates again to the same sun. :meth:`record` says where
    the sun came from, for the ground truth.
    """

    # placed by angle (degrees)
    elevation_deg: Angle | None = None     # apparent elevation above the horizon (deg); 55 if not placed by time
    azimuth_deg: Angle | None = None       # level frame, bow = 0, starboard = 90 (deg); 135 if not placed by time
    # placed by date, time and place (all four, instead of elevation_deg / azimuth_deg)
    time_utc: str | None = None            # ISO 8601 date-time, e.g. 2026-06-21T12:00Z; no offset = UTC
    latitude_deg: Angle | None = None      # degrees north of the equator (south negative)
    longitude_deg: Angle | None = None     # degrees east of Greenwich (west negative)
    ship_heading_deg: Angle | None = None  # the bow's true heading, degrees clockwise from north
    # the light; no model: clear-sky if placed by time, else given
    irradiance_model: Literal["given", "clear-sky", "overcast"] | None = None
    # given: direct beam, normal to it, in the sensor's band (W/m^2); 500
    irradiance_w_m2: float | None = Field(None, ge=0)
    # given: diffuse, on a horizontal plane (uniform sky), in the sensor's band (W/m^2); 100
    sky_irradiance_w_m2: float | None = Field(None, ge=0)
    # clear-sky, overcast: Linke turbidity at air mass 2 (dimensionless); 3, a clear maritime sky
    turbidity: float | None = Field(None, ge=1.0, le=10.0)

    # private (not fields, not dumped): what validation filled in, for the dump and ``record``
    _filled: dict = {}                     # field -> the default or computed value put in it
    _position: Any = None                  # solar.SolarPosition, where placed by time and place
    _sky: Any = None                       # solar.SkyIrradiance, where an irradiance model computed the light

    @model_validator(mode="before")
    @classmethod
    def _read_time(cls, data):
        # an ISO 8601 string, or the datetime YAML makes of an unquoted one, to "YYYY-MM-DDTHH:MM:SSZ"
        if not isinstance(data, dict) or data.get("time_utc") is None:
            return data
        from datetime import date, datetime, timezone

        value = data["time_utc"]
        expected = "expected an ISO 8601 date and time such as '2026-06-21T12:00Z' (no offset: UTC)"
        if isinstance(value, str):
            text = value.strip()
            if not re.match(r"^\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}", text):
                raise ValueError(f"time_utc: {expected}, got {value!r}")
            try:
                value = datetime.fromisoformat(text)
            except ValueError:
                raise ValueError(f"time_utc: {expected}, got {text!r}") from None
        elif isinstance(value, date) and not isinstance(value, datetime):
            raise ValueError(f"time_utc: {expected}, got the date {value.isoformat()} without a time")
        elif not isinstance(value, datetime):
            raise ValueError(f"time_utc: {expected}, got {value!r}")
        value = value.replace(tzinfo=timezone.utc) if value.tzinfo is None else value.astimezone(timezone.utc)
        if not 1900 <= value.year <= 2100:
            raise ValueError(f"time_utc: expected a date in 1900-2100, the span the solar position is checked "
                             f"over, got {value.isoformat().replace('+00:00', 'Z')}")
        return {**data, "time_utc": value.isoformat().replace("+00:00", "Z")}

    @model_validator(mode="after")
    def _resolve(self):
        from datetime import datetime

        from . import solar

        place_fields = ("time_utc", "latitude_deg", "longitude_deg", "ship_heading_deg")
        given = {name for name in type(self).model_fields if getattr(self, name) is not None}
        place = [name for name in place_fields if name in given]
        fill: dict[str, Any] = {}
        position = None
        if place:
            angles = [name for name in ("elevation_deg", "azimuth_deg") if name in given]
            if angles:
                raise ValueError(f"{angles[0]}: give the sun's elevation_deg and azimuth_deg (level frame) or its "
                                 f"time_utc, latitude_deg, longitude_deg and ship_heading_deg, not both")
            missing = [name for name in place_fields if name not in given]
            if missing:
                raise ValueError(f"{missing[0]}: the sun placed by date, time and place needs time_utc, latitude_deg, "
                                 f"longitude_deg and ship_heading_deg; got only {', '.join(place)}")
            if not -90.0 <= self.latitude_deg <= 90.0:
                raise ValueError(f"latitude_deg: expected degrees north in [-90, 90], got {self.latitude_deg}")
            if not -180.0 <= self.longitude_deg <= 180.0:
                raise ValueError(f"longitude_deg: expected degrees east in [-180, 180] (west negative), "
                                 f"got {self.longitude_deg}")
            position = solar.solar_position(datetime.fromisoformat(self.time_utc), self.latitude_deg,
                                            self.longitude_deg)
            if position.elevation_deg <= 0.0:
                where = (f"{abs(self.latitude_deg):.2f} {'N' if self.latitude_deg >= 0 else 'S'}, "
                         f"{abs(self.longitude_deg):.2f} {'E' if self.longitude_deg >= 0 else 'W'}")
                raise ValueError(f"time_utc: the sun is {-position.elevation_deg:.1f} degrees below the horizon at "
                                 f"{self.time_utc} ({where}); expected a daytime scene: a time_utc, latitude_deg and "
                                 f"longitude_deg with the sun above the horizon (night is not modelled)")
            fill["elevation_deg"] = position.elevation_deg
            fill["azimuth_deg"] = solar.deck_azimuth_deg(position.azimuth_deg, self.ship_heading_deg)
        else:
            fill["elevation_deg"] = 55.0 if self.elevation_deg is None else self.elevation_deg
            fill["azimuth_deg"] = 135.0 if self.azimuth_deg is None else self.azimuth_deg
            if not 0.0 < fill["elevation_deg"] <= 90.0:
                raise ValueError("elevation_deg: expected the sun above the horizon, in (0, 90] degrees")
        model = self.irradiance_model or ("clear-sky" if place else "given")
        fill["irradiance_model"] = model
        sky = None
        if model == "given":
            if self.turbidity is not None:
                raise ValueError("turbidity: only the clear-sky and overcast irradiance models use it; expected "
                                 "irradiance_model: clear-sky or overcast, or no turbidity")
            fill["irradiance_w_m2"] = 500.0 if self.irradiance_w_m2 is None else self.irradiance_w_m2
            fill["sky_irradiance_w_m2"] = 100.0 if self.sky_irradiance_w_m2 is None else self.sky_irradiance_w_m2
        else:
            fixed = [name for name in ("irradiance_w_m2", "sky_irradiance_w_m2") if name in given]
            if fixed:
                raise ValueError(f"{fixed[0]}: irradiance_model {model} computes it from the sun's elevation and "
                                 f"turbidity; expected irradiance_model: given to set it, or no {fixed[0]}")
            fill["turbidity"] = 3.0 if self.turbidity is None else self.turbidity
            sky = solar.sky_model(model, fill["elevation_deg"], fill["turbidity"],
                                  position.distance_au if position is not None else 1.0)
            fill["irradiance_w_m2"], fill["sky_irradiance_w_m2"] = solar.in_band(sky)
        fill = {name: value for name, value in fill.items() if name not in given}
        for name, value in fill.items():   # frozen: set once, here, before anyone reads the spec
            object.__setattr__(self, name, value)
        self._filled, self._position, self._sky = fill, position, sky
        return self

    @model_serializer(mode="wrap")
    def _as_given(self, handler):
        # what was given; what validation filled in (defaults, computed values) as null, so the
        # dump validates again to the same sun and takes another placement in an override
        data = handler(self)
        for name, value in self._filled.items():
            if data.get(name) == value:
                data[name] = None
        return data

    def record(self) -> dict:
        """Where the sun came from and what it gives, for the frame's ground truth.

        Returns
        -------
        dict
            ``placed_by`` (``angles`` or ``time-and-place``), the level frame's ``elevation_deg``
            and ``azimuth_deg`` (degrees), ``irradiance_model`` and the in-band
            ``irradiance_w_m2`` / ``sky_irradiance_w_m2`` (W/m^2). Placed by time and place, also
            the time, place and heading, the true azimuth, true elevation, refraction,
            declination, hour angle (degrees), equation of time (minutes), Sun-Earth distance
            (AU) and the models. With a clear-sky or overcast model, also the turbidity, air
            mass, broadband DNI, DHI and GHI (W/m^2), the band (nm) and the band fractions.
        """
        from . import solar

        out: dict[str, Any] = {
            "placed_by": "time-and-place" if self._position is not None else "angles",
            "elevation_deg": self.elevation_deg, "azimuth_deg": self.azimuth_deg,
            "irradiance_model": self.irradiance_model,
            "irradiance_w_m2": self.irradiance_w_m2, "sky_irradiance_w_m2": self.sky_irradiance_w_m2,
        }
        p = self._position
        if p is not None:
            out.update({
                "time_utc": self.time_utc, "latitude_deg": self.latitude_deg, "longitude_deg": self.longitude_deg,
                "ship_heading_deg": self.ship_heading_deg, "true_azimuth_deg": p.azimuth_deg,
                "true_elevation_deg": p.true_elevation_deg, "refraction_deg": p.refraction_deg,
                "declination_deg": p.declination_deg, "hour_angle_deg": p.hour_angle_deg,
                "equation_of_time_min": p.equation_of_time_min, "distance_au": p.distance_au,
                "position_model": solar.POSITION_MODEL, "refraction_model": solar.REFRACTION_MODEL,
            })
        s = self._sky
        if s is not None:
            out.update({
                "turbidity": self.turbidity, "air_mass": s.air_mass, "extraterrestrial_w_m2": s.extraterrestrial_w_m2,
                "dni_w_m2": s.dni_w_m2, "dhi_w_m2": s.dhi_w_m2, "ghi_w_m2": s.ghi_w_m2,
                "sky_model": solar.SKY_MODELS[s.model], "band_nm": list(solar.BAND_NM),
                "band_fraction_beam": solar.BAND_FRACTION_DIRECT,
                "band_fraction_sky": solar.BAND_FRACTION_GLOBAL if s.model == "overcast" else solar.BAND_FRACTION_DIFFUSE,
            })
        return out


class SkySpec(_Model):
    """How the sky's light is spread over the hemisphere (``sky.py``); its total is the sun's
    ``sky_irradiance_w_m2`` on a horizontal plane whatever the model.

    ``auto``: the CIE overcast sky under ``sun.irradiance_model: overcast``, else ``perez``
    (clear sky: Perez's distribution, Preetham's coefficients for ``turbidity``);
    ``cie-overcast``; ``uniform`` (one radiance everywhere).
    """

    model: Literal["auto", "perez", "cie-overcast", "uniform"] = "auto"
    turbidity: float = Field(3.0, ge=1.7, le=10.0)   # Preetham's turbidity (dimensionless): 2 very clear, 3 clear


class ShadowSpec(_Model):
    """An occluder (e.g. the vehicle) between the sun and the deck, placed to shade part of the array."""

    size_m: tuple[PositiveLength, PositiveLength] = (1.0, 1.0)
    height_m: PositiveLength = 1.0         # above the deck
    cover_fraction: Fraction = 0.5         # of the array's width, along from_azimuth_deg
    from_azimuth_deg: Angle = 0.0          # the side of the array the shadow comes in from (deck frame)
    reflectance: Fraction = 0.05


class SprayGeometry(_Model):
    """Drops between the camera and the deck (``spray.py``): ``source: given`` takes
    ``density_m3``; ``whitecap`` scales it from ``reference_wind_mps`` to the sea's wind by
    the whitecap coverage (Monahan & O'Muircheartaigh 1980)."""

    density_m3: float = Field(0.0, ge=0)           # drops per m^3 (at reference_wind_mps for whitecap)
    source: Literal["given", "whitecap"] = "given"
    reference_wind_mps: float = Field(15.0, gt=0, le=60.0)   # m/s at 10 m, where density_m3 holds
    diameter_median_m: PositiveLength = 0.0015
    diameter_gsd: float = Field(1.6, ge=1.0)    # geometric standard deviation of a log-normal
    near_m: NonNegativeLength = 0.3             # from the camera, along its axis
    far_m: PositiveLength | None = None         # default: 0.2 m short of the array
    dome_drops: int = Field(0, ge=0, le=200)    # water drops on the camera's dome (defocused blobs)
    dome_drop_radius_px: float = Field(12.0, gt=0)
    # how a dome drop is rendered (``dome.py``): ``blur``, a disk of blurred radiance painted on the
    # rendered frame; ``refract``, a cap of water (n = 1.33) on the dome, traced by Mitsuba
    dome_drop_model: Literal["blur", "refract"] = "blur"
    # refract: the dome's radius (m) about the lens's centre: 1 cm, a window just clearing an M12
    # lens barrel (12 mm thread) with its wall (the thesis's acrylic dome, 5.1, gives no size)
    dome_radius_m: PositiveLength = 0.01
    # refract: the drop's contact angle on the dome (degrees): about 70 for water on clean acrylic (PMMA)
    dome_drop_contact_angle_deg: Annotated[float, BeforeValidator(_angle), Field(gt=0, lt=180)] = 70.0
    max_drops: int = Field(20000, ge=0)


class HazeSpec(_Model):
    """Haze of a given meteorological visibility (``environment.py``).

    ``model: koschmieder`` (the default) applies Koschmieder's law per pixel,
    L = L0 exp(-sigma_t d) + L_air (1 - exp(-sigma_t d)), from a rendered distance channel, with
    single-scattered sun and sky as the airlight: it adds no Monte Carlo noise (thesis hover in
    a 20 m fog: 1.06x a haze-free frame, -1.4 DN in the mean against the converged volume).
    ``model: volume`` is a homogeneous participating medium path-traced by Mitsuba's
    ``volpath`` to depth 16: the reference, exact where it converges, but far from converged at a
    bench's sample counts (that fog's Monte Carlo noise 15 times the sensor's at 16 spp and 7.9
    times at 64, where a haze-free frame's is 0.19 at 16; README's "Measured speed").
    """

    visibility_m: PositiveLength                 # meteorological visibility (2 % contrast)
    albedo: Fraction = 0.8
    layer_height_m: PositiveLength = 10.0        # haze from the sea up to this height above the deck
    model: Literal["koschmieder", "volume"] = "koschmieder"
    phase_g: float = Field(0.7, gt=-1.0, lt=1.0)  # Henyey-Greenstein asymmetry


def _spp_value(v):
    """A whole number of samples per pixel, or ``auto``: one message for both (not a union's two)."""
    if v == "auto":
        return v
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MAX_SAMPLES_PER_PIXEL:
        raise ValueError(f"expected a whole number of samples per pixel from 1 to {MAX_SAMPLES_PER_PIXEL} or 'auto'")
    return v


AUTO_MAX_SPP = 64     # the most samples per pixel ``spp: auto`` chooses (and the frame-size check assumes)


def traced_spp(spp: int) -> int:
    """The samples per pixel Mitsuba's multijitter sampler traces when asked for ``spp``: a grid of
    floor(sqrt(spp)) rows and as many columns as cover ``spp`` (it rounds 22 up to 24, 5 to 6)."""
    rows = max(1, math.isqrt(int(spp)))
    return rows * -(-int(spp) // rows)


class RenderSpec(_Model):
    """How a frame is traced.

    ``spp`` is samples per pixel, or ``auto``: the fewest that keep the Monte Carlo noise's rms at
    most ``target_noise_ratio`` times the sensor's own noise's rms (dimensionless), measured by
    pilot renders (``frame.choose_spp``; at most :data:`AUTO_MAX_SPP`). ``integrator``: ``auto``,
    ``path`` or ``deckpath`` (``integrator.py``; surfaces only, so not with a volume haze).
    """

    spp: Annotated[int | Literal["auto"], BeforeValidator(_spp_value)] = 16
    target_noise_ratio: float = Field(0.4, gt=0.0, le=10.0)   # samples.NOISE_RATIO; only for spp: auto
    max_depth: int | None = Field(None, ge=2, le=32)   # None: from the scene's content (samples.path_depth)
    # Mitsuba's path (one emitter per vertex) or deckpath (each, integrator.py); auto: deckpath
    # under an envmap sky without a volume on the JIT variants, else path (volpath in a volume)
    integrator: Literal["auto", "path", "deckpath"] = "auto"
    # samples in all at the frame's edge pixels, traced in a second pass (refine.py); None: every
    # pixel at ``spp``. Set by ``spp: auto``; a fixed ``spp`` may name it too
    edge_spp: int | None = Field(None, ge=2, le=MAX_SAMPLES_PER_PIXEL)

    @model_validator(mode="after")
    def _edge_spp_above_spp(self):
        if self.edge_spp is not None and self.spp != "auto":
            extra = self.edge_spp - int(self.spp)
            if extra < 1 or traced_spp(extra) != extra:
                raise ValueError(f"edge_spp: expected more than spp ({self.spp}) by a count the "
                                 f"multi-jittered sampler traces as asked (a rows x columns grid: 1-4, 6, 8, 9, 12, 15, 16, 20, ...), got {self.edge_spp}")
        return self

    @property
    def spp_bound(self) -> int:
        """The most samples per pixel a frame of this spec may trace (``auto``: :data:`AUTO_MAX_SPP`)."""
        return AUTO_MAX_SPP if self.spp == "auto" else int(self.spp)


class SceneSpec(_Model):
    name: str = "scene"
    seed: int = Field(0, ge=0, lt=2**31)
    # what belongs to the world rather than the frame draws from this seed (None: ``seed``): the
    # waves' phases (deck motion and sea surface), the deck's texture, the occluder, clutter and
    # its textures, the drops on the dome. The frames of one sequence keep one world seed, so
    # they see one world moving on in time, while each frame's noise and spray follow ``seed``
    world_seed: int | None = Field(None, ge=0, lt=2**31)
    camera: CameraSpec = CameraSpec()
    sensor: SensorSpec = SensorSpec()
    deck: DeckSpec = DeckSpec()
    sea: SeaSpec = SeaSpec()
    marker: MarkerSpec | None = None
    pose: PoseSpec = PoseSpec()
    motion: MotionSpec = MotionSpec()
    sun: SunSpec = SunSpec()
    sky: SkySpec = SkySpec()
    shadow: ShadowSpec | None = None
    spray: SprayGeometry | None = None
    haze: HazeSpec | None = None
    render: RenderSpec = RenderSpec()
    source: str | None = Field(None, exclude=True)

    @property
    def world_rng_seed(self) -> int:
        """The seed of the world's random draws: ``world_seed``, else ``seed``."""
        return self.seed if self.world_seed is None else self.world_seed

    @model_validator(mode="after")
    def _bounded(self):
        # the frame's size and samples, checked before Mitsuba is asked for them (deckmark/limits.py)
        c = self.camera
        base = PRESETS.get(c.preset) if c.preset else None
        w = c.width_px or (base.width_px if base else None)
        h = c.height_px or (base.height_px if base else None)
        if w and h:
            if w * h > MAX_IMAGE_PIXELS:
                raise ValueError(f"camera: {w} x {h} = {w * h:,} pixels; expected at most {MAX_IMAGE_PIXELS:,} "
                                 f"(4096 x 4096)")
            samples = w * h * self.render.spp_bound
            if samples > MAX_SAMPLES_PER_FRAME:
                raise ValueError(f"render: {w} x {h} pixels x {self.render.spp_bound} spp = {samples:,} samples a frame; "
                                 f"expected at most {MAX_SAMPLES_PER_FRAME:,} (about 3.5 minutes a frame at the "
                                 f"5 million samples a second measured on 2 cores)")
        return self

    @model_validator(mode="after")
    def _integrator(self):
        if self.render.integrator == "deckpath" and self.haze is not None and self.haze.model == "volume":
            raise ValueError("render.integrator: deckpath traces surfaces only; a volume haze needs 'auto' or "
                             "'path' (volpath)")
        return self

    @model_validator(mode="after")
    def _images(self):
        # the user's images: read and checked here, so a scene that validates renders (images.py)
        if self.deck.texture is not None or (self.marker is not None and self.marker.image is not None):
            from .images import check_images

            check_images(self, load_marker(self) if self.marker is not None and self.marker.image is not None else None)
        return self

    def to_dict(self) -> dict:
        return self.model_dump(mode="json", exclude={"source"})

    def camera_model(self) -> CameraModel:
        return build_camera(self.camera, source=self.source)


def build_camera(spec: CameraSpec, *, source: str | None = None) -> CameraModel:
    """The CameraModel a CameraSpec describes; DeckmarkError naming ``camera.<field>`` if inconsistent."""
    src = source or "scene"
    if spec.file is not None:
        base = load_camera(spec.file)
    elif spec.preset is not None:
        if spec.preset not in PRESETS:
            raise DeckmarkError(f"unknown camera preset {spec.preset!r}; expected one of {sorted(PRESETS)}",
                                source=src, field="camera.preset")
        base = PRESETS[spec.preset]
    else:
        base = None
    data: dict[str, Any] = base.to_dict() if base is not None else {"name": "camera"}
    if base is not None and (spec.width_px or spec.height_px):
        w, h = spec.width_px or base.width_px, spec.height_px or base.height_px
        if abs(w / h - base.width_px / base.height_px) > 1e-6:
            raise DeckmarkError(f"{w}x{h} has another aspect ratio than the preset's "
                                f"{base.width_px}x{base.height_px}; give the intrinsics instead",
                                source=src, field="camera.width_px")
        data = base.scaled(w, h).to_dict()
    given = {k: getattr(spec, k) for k in ("width_px", "height_px", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
             if getattr(spec, k) is not None}
    if base is None:
        data.update(given)
    else:
        data.update({k: v for k, v in given.items() if k not in ("width_px", "height_px")})
    if spec.fov_x_deg is not None:
        data["fov_x_deg"] = spec.fov_x_deg
        if "fx" not in given and base is not None:
            data.pop("fx"), data.pop("fy")
        if "cx" not in given and base is not None:
            data.pop("cx"), data.pop("cy")
    if not spec.distortion:
        data.update(k1=0.0, k2=0.0, p1=0.0, p2=0.0, k3=0.0)
    try:
        return CameraModel.from_dict(data, source=src)
    except DeckmarkError as exc:
        raise DeckmarkError(exc.message, source=src, field=f"camera.{exc.field}" if exc.field else "camera") from None


def resolve_array_path(name: str, *, source: str | None = None) -> Path:
    """The array spec file a scene's ``marker.array`` names (a path, or a name in scenarios/markers/)."""
    candidates = [Path(name)]
    if source and not Path(name).is_absolute():
        candidates.append(Path(source).parent / name)
    for folder in MARKER_DIRS:
        candidates += [folder / name, folder / f"{name}.array.json"]
    for c in candidates:
        if c.is_file():
            return c
    have = sorted(p.name.removesuffix(".array.json") for d in MARKER_DIRS if d.is_dir() for p in d.glob("*.array.json"))
    raise DeckmarkError(f"no array spec {name!r} (a path to a .array.json, or one of {have})",
                        source=source or "scene", field="marker.array")


def load_marker(spec: SceneSpec):
    """The ArraySpec of the scene's marker (None for a negative frame)."""
    if spec.marker is None:
        return None
    from deckmark.markers.spec import load_array_spec

    return load_array_spec(resolve_array_path(spec.marker.array, source=spec.source))
