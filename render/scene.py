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

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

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
    elevation_deg: Angle = 55.0
    azimuth_deg: Angle = 135.0             # level frame, bow = 0, starboard = 90
    irradiance_w_m2: float = Field(500.0, ge=0)      # direct beam, normal to it, in the sensor's band
    sky_irradiance_w_m2: float = Field(100.0, ge=0)  # diffuse, on a horizontal plane (uniform sky)

    @model_validator(mode="after")
    def _check(self):
        if not 0.0 < self.elevation_deg <= 90.0:
            raise ValueError("elevation_deg: expected the sun above the horizon, in (0, 90] degrees")
        return self


class ShadowSpec(_Model):
    """An occluder (e.g. the vehicle) between the sun and the deck, placed to shade part of the array."""

    size_m: tuple[PositiveLength, PositiveLength] = (1.0, 1.0)
    height_m: PositiveLength = 1.0         # above the deck
    cover_fraction: Fraction = 0.5         # of the array's width, along from_azimuth_deg
    from_azimuth_deg: Angle = 0.0          # the side of the array the shadow comes in from (deck frame)
    reflectance: Fraction = 0.05


class SprayGeometry(_Model):
    density_m3: float = Field(0.0, ge=0)
    diameter_median_m: PositiveLength = 0.0015
    diameter_gsd: float = Field(1.6, ge=1.0)    # geometric standard deviation of a log-normal
    near_m: NonNegativeLength = 0.3             # from the camera, along its axis
    far_m: PositiveLength | None = None         # default: 0.2 m short of the array
    dome_drops: int = Field(0, ge=0, le=200)    # water drops on the camera's dome (defocused blobs)
    dome_drop_radius_px: float = Field(12.0, gt=0)
    max_drops: int = Field(20000, ge=0)


class HazeSpec(_Model):
    """Haze of a given meteorological visibility (``environment.py``).

    ``model: volume`` is a homogeneous participating medium path-traced by Mitsuba's
    ``volpath`` (exact, but noisy at low sample counts); ``model: koschmieder`` applies
    Koschmieder's law per pixel, L = L0 exp(-sigma_t d) + L_air (1 - exp(-sigma_t d)), from a
    rendered distance channel, with single-scattered sun and sky as the airlight (noise-free).
    """

    visibility_m: PositiveLength                 # meteorological visibility (2 % contrast)
    albedo: Fraction = 0.8
    layer_height_m: PositiveLength = 10.0        # haze from the sea up to this height above the deck
    model: Literal["volume", "koschmieder"] = "volume"
    phase_g: float = Field(0.7, gt=-1.0, lt=1.0)  # Henyey-Greenstein asymmetry


class RenderSpec(_Model):
    spp: int = Field(16, ge=1, le=MAX_SAMPLES_PER_PIXEL)
    max_depth: int = Field(4, ge=2, le=32)


class SceneSpec(_Model):
    name: str = "scene"
    seed: int = Field(0, ge=0, lt=2**31)
    camera: CameraSpec = CameraSpec()
    sensor: SensorSpec = SensorSpec()
    deck: DeckSpec = DeckSpec()
    marker: MarkerSpec | None = None
    pose: PoseSpec = PoseSpec()
    motion: MotionSpec = MotionSpec()
    sun: SunSpec = SunSpec()
    shadow: ShadowSpec | None = None
    spray: SprayGeometry | None = None
    haze: HazeSpec | None = None
    render: RenderSpec = RenderSpec()
    source: str | None = Field(None, exclude=True)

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
            samples = w * h * self.render.spp
            if samples > MAX_SAMPLES_PER_FRAME:
                raise ValueError(f"render: {w} x {h} pixels x {self.render.spp} spp = {samples:,} samples a frame; "
                                 f"expected at most {MAX_SAMPLES_PER_FRAME:,} (about 3.5 minutes a frame at the "
                                 f"5 million samples a second measured on 2 cores)")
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
