"""The image sensor: scene radiance -> electrons -> noisy, quantized 8-bit numbers.

Model (monochrome, one band):

- signal electrons per pixel  N = L * R * t, with L the radiance reaching the lens
  (W m^-2 sr^-1, in the sensor's band), t the exposure (s) and the responsivity
  R = QE * A_pix * pi / (4 F^2) / (h c / lambda): the on-axis image irradiance of a lens of
  f-number F (pi L / (4 F^2)) over a pixel of area A_pix, in photons at lambda = 550 nm;
- shot noise: Poisson(N) (its normal approximation above 50 electrons); read noise: Normal(0, read_noise_e); clipped at the full well;
- signal x = e * gain / full_well (1 = full scale), then the response curve f:
  DN = round(black_level + 255 f(min(x, 1))), clipped to 0..255. ``response: linear`` is
  f(x) = x; ``srgb`` (the default) the sRGB curve of IEC 61966-2-1 (12.92 x up to
  x = 0.0031308, 1.055 x^(1/2.4) - 0.055 above); ``gamma`` f(x) = x^(1 / response_gamma).
  A machine-vision camera's 8-bit output is usually gamma-encoded (its ISP maps the ADC's
  10-12 bits through such a curve); the JeVois's own curve is not known here, so sRGB it is.

Exposure (``sensor.exposure_s``):

- ``auto`` (the default): the sensor meters the rendered radiance as a camera meters its own
  frames, and settles where they would settle. The meter takes a weighted mean of the signal
  over the frame, ``centre-weighted`` (weights exp(-2 (dx^2 + dy^2)), dx and dy the distance
  from the image centre in half-widths and half-heights: 0.14 at the middle of an edge, 0.02
  in a corner; the marker is usually near the centre) or a centred ``window``
  (``auto_metering_window`` of the width and height). Clipped pixels count as full scale,
  as they do when a camera meters its own output. The aim is ``auto_target_fraction`` of full
  scale, 0.18 by default: mid-grey, the grey a reflected-light meter renders any scene's mean
  as (118 DN through the sRGB curve, 46 DN with linear numbers). Exposure time goes first,
  from ``min_exposure_s`` to ``max_exposure_s`` at ``gain``; only then the analog gain, up to
  ``max_gain``; past either limit the frame stays over- or under-exposed (the ground truth
  says which). Exposure and gain are continuous (no register steps).
- ``sunlit-white``: the exposure that puts a sunlit white print (sun and sky on the deck, no
  shadow; the sun's beam dimmed by any haze layer above the deck) at ``auto_white_fraction``
  of the full well, at ``gain``: content-independent, so a frame's exposure does not change
  when spray or a shadow is added (the only mode before the metered one).
- a number: that exposure time (s), at ``gain``.

The limits are those of the JeVois's AR0135 as far as this project knows it: the thesis gives
its 640x480 rate as an advertised 54 Hz (Nicholson 2022, section 3.2), and a global-shutter
exposure is no longer than the frame, so ``max_exposure_s`` = 1/54 s = 18.5 ms; the AR0135's
own datasheet was not at hand, and its family's (onsemi AR0130, the same column-parallel
design) gives a first analog gain stage of 1x, 2x, 4x or 8x, so ``max_gain`` = 8. The shortest
time, 1 us, is assumed: that family integrates for whole rows plus a fine part counted in pixel
clocks (13.5 ns at 74.25 MHz), and no minimum was found. In this model's sunlight (500 W/m^2
in band at f/2) a sunlit deck meters to about 10 us, so the 1 us floor binds only for a frame
filled with sunlit white print under a stronger sun.

Which exposure drives the motion blur: the renderer traces the shutter (motion blur, rolling
shutter) before the frame exists, while the metering needs the frame. ``exposure_for`` fixes
that shutter time first (``Geometry.exposure_s``): for ``auto``, the time the auto-exposure
would choose for a frame of sunlit deck paint (the same limits); for the other modes it is the
sensor's exposure itself. The sensor then meters the rendered radiance and chooses its own
time and gain. The rendered radiance is the mean over the shutter interval, so its level does
not depend on that interval's length; only the blur's length does, and a frame's corners in
the ground truth (mid-exposure of their rows) do not at all. The ground truth's ``exposure``
record holds both: ``exposure_s`` and ``gain`` (what the sensor integrated and amplified) and
``shutter_s`` (what the blur was traced with); they are equal in the fixed and sunlit-white
modes and differ in ``auto`` by the ratio of the frame's metered radiance to a sunlit deck's.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .scene import SceneSpec, SensorSpec

PLANCK_J_S = 6.62607015e-34
LIGHT_M_S = 299792458.0
WAVELENGTH_M = 550e-9

# IEC 61966-2-1 (sRGB): the linear segment's end, in signal and in encoded value
_SRGB_X0 = 0.0031308
_SRGB_Y0 = 0.04045
_SRGB_SLOPE = 12.92

# Newton steps for the exposure at which the meter's clipped mean meets the target: the mean
# is piecewise linear in the exposure, so Newton ends exactly once the clipped set stops
# changing: 1-3 passes on the ready scenarios' first frames.
_METER_STEPS = 30


def responsivity_e_per_radiance_s(spec: SceneSpec) -> float:
    """Electrons per second per unit radiance (W m^-2 sr^-1) for one pixel."""
    s = spec.sensor
    photon_j = PLANCK_J_S * LIGHT_M_S / WAVELENGTH_M
    return s.quantum_efficiency * s.pixel_pitch_m ** 2 * math.pi / (4.0 * s.f_number ** 2) / photon_j


def deck_irradiance_w_m2(spec: SceneSpec, T_L_deck: np.ndarray | None = None) -> float:
    """Sun plus sky irradiance on the (possibly tilted) deck, unshadowed (W/m^2)."""
    from .environment import sun_beam_transmittance, sun_direction_L

    sun = sun_direction_L(spec)
    up = np.array([0.0, 0.0, -1.0]) if T_L_deck is None else -T_L_deck[:3, 2]

    # the direct beam crosses any haze layer above the deck
    beam = spec.sun.irradiance_w_m2 * sun_beam_transmittance(spec)
    return beam * max(float(sun @ up), 0.0) + spec.sun.sky_irradiance_w_m2


# -- the response curve -------------------------------------------------------------------------

def encode(signal: np.ndarray | float, sensor: SensorSpec) -> np.ndarray:
    """The response curve f: signal (fraction of full scale, clipped to 0..1) -> encoded value (0..1)."""
    x = np.clip(np.asarray(signal, dtype=np.float64), 0.0, 1.0)
    if sensor.response == "linear":
        return x
    if sensor.response == "gamma":
        return x ** (1.0 / sensor.response_gamma)
    return np.where(x <= _SRGB_X0, _SRGB_SLOPE * x, 1.055 * x ** (1 / 2.4) - 0.055)


def decode(value: float, sensor: SensorSpec) -> float:
    """The inverse of :func:`encode`: encoded value (0..1) -> signal (fraction of full scale)."""
    y = min(max(float(value), 0.0), 1.0)
    if sensor.response == "linear":
        return y
    if sensor.response == "gamma":
        return y ** sensor.response_gamma
    return y / _SRGB_SLOPE if y <= _SRGB_Y0 else ((y + 0.055) / 1.055) ** 2.4


def encode_slope(signal: float, sensor: SensorSpec) -> float:
    """df/dx of the response curve at a signal level (fraction of full scale); inf at 0 for ``gamma``."""
    x = min(max(float(signal), 0.0), 1.0)
    if sensor.response == "linear":
        return 1.0
    if sensor.response == "gamma":
        p = 1.0 / sensor.response_gamma
        return p * x ** (p - 1.0) if x > 0 else (1.0 if p == 1.0 else math.inf)
    return _SRGB_SLOPE if x <= _SRGB_X0 else 1.055 / 2.4 * x ** (1 / 2.4 - 1.0)


def _encode_inplace(x: np.ndarray, sensor: SensorSpec) -> None:
    """:func:`encode` on a float32 buffer in place (the sensor's hot path: no float64 copy)."""
    np.clip(x, 0.0, 1.0, out=x)
    if sensor.response == "gamma":
        np.power(x, np.float32(1.0 / sensor.response_gamma), out=x)
    elif sensor.response == "srgb":
        low = x <= np.float32(_SRGB_X0)
        linear_part = x[low] * np.float32(_SRGB_SLOPE)
        np.power(x, np.float32(1 / 2.4), out=x)
        x *= np.float32(1.055)
        x -= np.float32(0.055)
        x[low] = linear_part


# -- exposure -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Exposure:
    """What the sensor did for one frame (the ground truth's ``exposure`` record).

    Attributes
    ----------
    mode : {"auto", "sunlit-white", "fixed"}
    exposure_s : float
        The sensor's integration time (s).
    gain : float
        Analog gain (1 maps the full well to 255 DN).
    shutter_s : float
        The exposure the renderer traced motion blur and the rolling shutter with (s), fixed
        before the render (``exposure_for``); equal to ``exposure_s`` except in ``auto``.
    metered_radiance : float
        The meter's weighted mean radiance (W m^-2 sr^-1).
    metered_signal : float
        The meter's weighted mean signal at this exposure and gain, clipped pixels at full
        scale (fraction of full scale).
    metered_dn : float
        ``metered_signal`` through the black level and the response curve (DN).
    target_signal : float or None
        The auto-exposure's aim (``auto_target_fraction``, fraction of full scale); None for
        the other modes.
    target_dn : float or None
        The same through the black level and the response curve (DN).
    limit : {"none", "min_exposure_s", "max_gain"}
        ``min_exposure_s``: too bright even at the shortest exposure (over-exposed);
        ``max_gain``: too dark at the longest exposure and the highest gain (under-exposed).
    response : str
        The response curve of the digital numbers (``linear``, ``srgb``, ``gamma``).
    response_gamma : float or None
        The gamma of ``gamma`` (DN = 255 x^(1 / gamma)); None otherwise.
    metering : str
        ``centre-weighted`` or ``window``.
    saturated_fraction : float or None
        Share of the image's pixels at 255 DN (None before the image is made).
    """

    mode: str
    exposure_s: float
    gain: float
    shutter_s: float
    metered_radiance: float
    metered_signal: float
    metered_dn: float
    target_signal: float | None
    target_dn: float | None
    limit: str
    response: str
    response_gamma: float | None
    metering: str
    saturated_fraction: float | None = None

    def to_dict(self) -> dict:
        return {k: (float(v) if isinstance(v, (float, np.floating)) else v)
                for k, v in dataclasses.asdict(self).items()}


def _mode(sensor: SensorSpec) -> str:
    return sensor.exposure_s if isinstance(sensor.exposure_s, str) else "fixed"


def _auto_setting(product_s: float, sensor: SensorSpec) -> tuple[float, float, str]:
    """(exposure_s, gain, limit) for a wanted product of exposure time and gain (s, inf for a
    frame no setting can lift to the target): exposure time first, then gain, within the
    sensor's limits."""
    s = sensor
    t = product_s / s.gain
    if t < s.min_exposure_s:
        return s.min_exposure_s, s.gain, "min_exposure_s"
    if t <= s.max_exposure_s:
        return t, s.gain, "none"
    g = product_s / s.max_exposure_s
    if g > s.max_gain:
        return s.max_exposure_s, s.max_gain, "max_gain"
    return s.max_exposure_s, g, "none"


def exposure_for(spec: SceneSpec, T_L_deck: np.ndarray | None = None) -> float:
    """The exposure time (s) fixed before the render: the renderer's shutter interval.

    Parameters
    ----------
    spec : SceneSpec
    T_L_deck : (4, 4), optional
        The deck's pose in the level frame (its tilt changes the sun's irradiance on it).

    Returns
    -------
    float
        A fixed ``exposure_s``; for ``sunlit-white``, the time that puts a sunlit white print at
        ``auto_white_fraction`` of the full well; for ``auto``, the time the auto-exposure
        would choose for a frame of sunlit deck paint (``deck.reflectance``), which the sensor
        replaces with the metered one (see the module's notes on which drives the blur).
    """
    s = spec.sensor
    mode = _mode(s)
    if mode == "fixed":
        return float(s.exposure_s)
    R = responsivity_e_per_radiance_s(spec)
    E = deck_irradiance_w_m2(spec, T_L_deck)
    if mode == "sunlit-white":
        white = spec.marker.white_reflectance if spec.marker is not None else 0.85
        rate = R * white * E / math.pi
        return s.auto_white_fraction * s.full_well_e / rate if rate > 0 else 1e-3
    rate = R * spec.deck.reflectance * E / math.pi          # electrons per second on sunlit deck paint
    t, _, _ = _auto_setting(s.auto_target_fraction * s.full_well_e / rate if rate > 0 else math.inf, s)
    return t


@lru_cache(maxsize=16)
def metering_weights(height_px: int, width_px: int, metering: str, window: float) -> np.ndarray:
    """(H, W) float32 metering weights summing to 1 (see the module's notes), read-only."""
    v = (np.arange(height_px) - (height_px - 1) / 2.0) / (height_px / 2.0)
    u = (np.arange(width_px) - (width_px - 1) / 2.0) / (width_px / 2.0)
    if metering == "centre-weighted":
        w = np.exp(-2.0 * v[:, None] ** 2) * np.exp(-2.0 * u[None, :] ** 2)
    else:
        # a pixel counts when its centre is inside the window; at least the centre pixel(s)
        inside_v = np.abs(v) <= max(window, 1.0 / height_px)
        inside_u = np.abs(u) <= max(window, 1.0 / width_px)
        w = (inside_v[:, None] & inside_u[None, :]).astype(np.float64)
    w = (w / w.sum()).astype(np.float32)
    w.setflags(write=False)
    return w


def _weighted_sum(values: np.ndarray, weights: np.ndarray, buffer: np.ndarray) -> float:
    # numpy's own pairwise sum in float64 rather than a BLAS dot: BLAS threads measured 3-12 ms
    # against 0.2 ms at 640x480 on 2 shared cores, and their split could change the last bits
    np.multiply(values, weights, out=buffer)
    return float(buffer.sum(dtype=np.float64))


def _meter(radiance: np.ndarray, weights: np.ndarray, mean_radiance: float, target: float,
           buffer: np.ndarray) -> tuple[float, float]:
    """(k, mean): k (signal per unit radiance) at which the weighted mean of min(k L, 1) equals
    ``target``, and that mean; k inf where even a saturated frame's mean falls short (too few
    lit pixels).

    ``radiance``, ``weights`` and ``buffer`` flat float32 of one size, radiance non-negative;
    ``mean_radiance`` its weighted mean.
    """
    if not mean_radiance > 0:
        return math.inf, 0.0
    k = target / mean_radiance
    # the mean of min(k L, 1) is concave and increasing in k; Newton from the unclipped
    # solution (which lies below the root) climbs to it without overshooting. A frame with
    # nothing clipped at that first k (most of them) costs one pass.
    lit_weight = None
    signal = np.empty_like(radiance)
    for _ in range(_METER_STEPS):
        np.multiply(radiance, np.float32(k), out=signal)
        np.minimum(signal, np.float32(1.0), out=signal)
        value = _weighted_sum(signal, weights, buffer)
        # float32 signals: the mean is good to about 1e-7 of itself
        if value >= target * (1.0 - 1e-6):
            return k, value
        if lit_weight is None:
            lit_weight = float(weights.sum(where=radiance > 0, dtype=np.float64))
            if lit_weight <= target:
                return math.inf, lit_weight
        clipped_weight = float(weights.sum(where=signal >= 1.0, dtype=np.float64))
        slope = (value - clipped_weight) / k       # the weighted radiance of the unclipped pixels
        if slope <= 0.0:
            return math.inf, value
        k += (target - value) / slope
    return k, value


def choose_exposure(radiance: np.ndarray, spec: SceneSpec, shutter_s: float) -> Exposure:
    """The exposure and gain the sensor uses for a frame, and what its meter read.

    Parameters
    ----------
    radiance : (H, W) float
        Linear radiance at the lens (W m^-2 sr^-1).
    spec : SceneSpec
    shutter_s : float
        The exposure the render traced its shutter with (``Geometry.exposure_s``, s): the
        sensor's exposure in the fixed and sunlit-white modes.

    Returns
    -------
    Exposure
    """
    s = spec.sensor
    mode = _mode(s)
    L = np.maximum(np.asarray(radiance, dtype=np.float32), np.float32(0.0)).ravel()
    shape = np.shape(radiance)
    weights = metering_weights(shape[0], shape[1], s.auto_metering, s.auto_metering_window).ravel()
    buffer = np.empty_like(L)
    R = responsivity_e_per_radiance_s(spec)
    metered_radiance = _weighted_sum(L, weights, buffer)
    signal = None
    if mode == "auto":
        k, reached = _meter(L, weights, metered_radiance, s.auto_target_fraction, buffer)
        # k = R t g / full well, the signal per unit radiance
        t, g, limit = _auto_setting(k * s.full_well_e / R, s)
        target = s.auto_target_fraction
        if limit == "none":
            signal = reached
    else:
        t, g, limit, target = float(shutter_s), s.gain, "none", None
    if signal is None:
        clipped = np.minimum(L * np.float32(R * t * g / s.full_well_e), np.float32(1.0))
        signal = _weighted_sum(clipped, weights, buffer)
    return Exposure(mode=mode, exposure_s=float(t), gain=float(g), shutter_s=float(shutter_s),
                    metered_radiance=metered_radiance, metered_signal=signal,
                    metered_dn=_dn(signal, s), target_signal=target,
                    target_dn=None if target is None else _dn(target, s),
                    limit=limit, response=s.response,
                    response_gamma=s.response_gamma if s.response == "gamma" else None,
                    metering=s.auto_metering)


def _dn(signal: float, sensor: SensorSpec) -> float:
    """A signal (fraction of full scale) as the sensor's unrounded output (DN)."""
    return float(sensor.black_level_dn + 255.0 * encode(signal, sensor))


def electrons(radiance: np.ndarray, spec: SceneSpec, exposure_s: float) -> np.ndarray:
    """Mean signal electrons per pixel (no noise)."""
    return np.asarray(radiance, dtype=np.float64) * responsivity_e_per_radiance_s(spec) * exposure_s


def dn_per_electron(spec: SceneSpec, gain: float | None = None) -> float:
    """Linear DN per electron at ``gain`` (default ``sensor.gain``): the slope before the response curve."""
    return (spec.sensor.gain if gain is None else gain) * 255.0 / spec.sensor.full_well_e


def sensor_image(radiance: np.ndarray, spec: SceneSpec, exposure: Exposure | float, *,
                 rng: np.random.Generator | None = None) -> np.ndarray:
    """The 8-bit image the sensor reads out.

    Parameters
    ----------
    radiance : (H, W) float
        Linear radiance at the lens, W m^-2 sr^-1.
    spec : SceneSpec
        ``spec.sensor`` says the exposure mode, noise, full well, gain, response and black level.
    exposure : Exposure or float
        The sensor's choice (:func:`choose_exposure`, what the render records), or the
        exposure fixed before the render (``Geometry.exposure_s``, s), from which it is chosen
        here: the sensor's own time in the fixed and sunlit-white modes; with
        ``exposure_s: auto`` the sensor meters ``radiance`` and chooses its time and gain.
    rng : numpy Generator
        For the shot and read noise; required when ``spec.sensor.noise``.

    Returns
    -------
    (H, W) uint8
    """
    s = spec.sensor
    if not isinstance(exposure, Exposure):
        exposure = choose_exposure(radiance, spec, float(exposure))
    # One float32 buffer worked in place, the same numbers as with temporaries. Before metering
    # and the response curve the normal draws were most of the time (numpy's ziggurat; the
    # other bit generators measured no faster): 2.9-3.0 of 3.7-4.4 ms per 640x480 frame. The
    # meter adds 2.5 ms under auto (its read-out alone 1.1 ms in the other modes), the sRGB
    # curve 2.7 ms: 10.4 ms against 5.0 ms on thesis-hover, medians of 41 calls on 2 shared cores.
    e = np.maximum(np.asarray(radiance, dtype=np.float32), np.float32(0.0))
    e *= np.float32(responsivity_e_per_radiance_s(spec) * exposure.exposure_s)
    if s.noise:
        # Poisson shot noise plus normal read noise; above 50 electrons the shot noise's normal
        # approximation (skewness under 0.14), drawn together with the read noise in one normal.
        # Pixels with no light at all (outside the lens's image circle) get read noise only.
        z = rng.standard_normal(e.shape, dtype=np.float32)
        low = np.flatnonzero((e < 50.0) & (e > 0.0))
        low_e = e.flat[low]
        sigma = e + np.float32(s.read_noise_e ** 2)
        np.sqrt(sigma, out=sigma)
        sigma *= z
        e += sigma
        e.flat[low] = rng.poisson(low_e) + rng.normal(0.0, s.read_noise_e, low.size)
    np.clip(e, 0.0, s.full_well_e, out=e)
    if s.response == "linear":
        e *= np.float32(dn_per_electron(spec, exposure.gain))
    else:
        e *= np.float32(exposure.gain / s.full_well_e)
        _encode_inplace(e, s)
        e *= np.float32(255.0)
    e += np.float32(s.black_level_dn)
    e += np.float32(0.5)
    np.floor(e, out=e)
    np.clip(e, 0, 255, out=e)
    return e.astype(np.uint8)


def exposure_record(spec: SceneSpec, shutter_s: float, chosen: Exposure | None = None) -> dict:
    """The ground truth's ``exposure`` record: the sensor's choice where it has made one, else
    what is known before the image (the shutter and, outside ``auto``, the sensor's exposure
    and gain; metered values None)."""
    if chosen is not None:
        return chosen.to_dict()
    s = spec.sensor
    mode = _mode(s)
    fixed = mode != "auto"
    return {"mode": mode, "exposure_s": float(shutter_s) if fixed else None, "gain": float(s.gain) if fixed else None,
            "shutter_s": float(shutter_s), "metered_radiance": None, "metered_signal": None, "metered_dn": None,
            "target_signal": None if fixed else s.auto_target_fraction,
            "target_dn": None if fixed else _dn(s.auto_target_fraction, s), "limit": None, "response": s.response,
            "response_gamma": s.response_gamma if s.response == "gamma" else None, "metering": s.auto_metering,
            "saturated_fraction": None}


def noise_std_dn(mean_dn: float, spec: SceneSpec, *, gain: float | None = None) -> float:
    """Standard deviation of the sensor's noise (shot and read, before quantization) at a mean
    level, in DN, at ``gain`` (default ``sensor.gain``).

    Through a non-linear response the electrons' standard deviation is carried by the curve's
    slope at that level (first order: good where the noise is small against the curve's bend,
    not within a few DN of black for ``gamma``).
    """
    s = spec.sensor
    g = s.gain if gain is None else gain
    signal = decode((mean_dn - s.black_level_dn) / 255.0, s)
    e = signal * s.full_well_e / g
    return 255.0 * encode_slope(signal, s) * g / s.full_well_e * math.sqrt(max(e, 0.0) + s.read_noise_e ** 2)
