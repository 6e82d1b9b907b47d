"""The image sensor: scene radiance -> electrons -> noisy, quantized 8-bit numbers.

Model (monochrome, one band):

- signal electrons per pixel  N = L * R * t, with L the radiance reaching the lens
  (W m^-2 sr^-1, in the sensor's band), t the exposure (s) and the responsivity
  R = QE * A_pix * pi / (4 F^2) / (h c / lambda): the on-axis image irradiance of a lens of
  f-number F (pi L / (4 F^2)) over a pixel of area A_pix, in photons at lambda = 550 nm;
- shot noise: Poisson(N) (its normal approximation above 50 electrons); read noise: Normal(0, read_noise_e); clipped at the full well;
- digital number DN = round(black_level + e * gain * 255 / full_well), clipped to 0..255.

``exposure_s: auto`` sets t so that a sunlit white print (sun and sky on the deck, no shadow;
the sun's beam dimmed by any haze layer above the deck) reaches ``auto_white_fraction`` of the
full well: content-independent, so a frame's exposure does not change when spray or a shadow
is added.
"""

from __future__ import annotations

import math

import numpy as np

from .scene import SceneSpec

PLANCK_J_S = 6.62607015e-34
LIGHT_M_S = 299792458.0
WAVELENGTH_M = 550e-9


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


def exposure_for(spec: SceneSpec, T_L_deck: np.ndarray | None = None) -> float:
    """The exposure time (s) the spec asks for, resolving ``auto``."""
    s = spec.sensor
    if s.exposure_s != "auto":
        return float(s.exposure_s)
    white = spec.marker.white_reflectance if spec.marker is not None else 0.85
    L_white = white * deck_irradiance_w_m2(spec, T_L_deck) / math.pi
    rate = responsivity_e_per_radiance_s(spec) * L_white
    return s.auto_white_fraction * s.full_well_e / rate if rate > 0 else 1e-3


def electrons(radiance: np.ndarray, spec: SceneSpec, exposure_s: float) -> np.ndarray:
    """Mean signal electrons per pixel (no noise)."""
    return np.asarray(radiance, dtype=np.float64) * responsivity_e_per_radiance_s(spec) * exposure_s


def dn_per_electron(spec: SceneSpec) -> float:
    return spec.sensor.gain * 255.0 / spec.sensor.full_well_e


def sensor_image(radiance: np.ndarray, spec: SceneSpec, exposure_s: float, *,
                 rng: np.random.Generator | None = None) -> np.ndarray:
    """The 8-bit image the sensor reads out.

    Parameters
    ----------
    radiance : (H, W) float
        Linear radiance at the lens, W m^-2 sr^-1.
    spec : SceneSpec
        ``spec.sensor`` says the noise, full well, gain and black level.
    exposure_s : float
    rng : numpy Generator
        For the shot and read noise; required when ``spec.sensor.noise``.

    Returns
    -------
    (H, W) uint8
    """
    s = spec.sensor
    # One float32 buffer worked in place, the same numbers as with temporaries. Most of the
    # time is the normal draws (numpy's ziggurat; the other bit generators measured no faster):
    # 2.9-3.0 of 3.7-4.4 ms per 640x480 frame, medians of 41 calls on 2 shared cores.
    e = np.maximum(np.asarray(radiance, dtype=np.float32), np.float32(0.0))
    e *= np.float32(responsivity_e_per_radiance_s(spec) * exposure_s)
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
    e *= np.float32(dn_per_electron(spec))
    e += np.float32(s.black_level_dn)
    e += np.float32(0.5)
    np.floor(e, out=e)
    np.clip(e, 0, 255, out=e)
    return e.astype(np.uint8)


def noise_std_dn(mean_dn: float, spec: SceneSpec) -> float:
    """Standard deviation of the sensor's noise (shot and read, before quantization) at a mean level, in DN."""
    g = dn_per_electron(spec)
    e = max(mean_dn - spec.sensor.black_level_dn, 0.0) / g
    return g * math.sqrt(e + spec.sensor.read_noise_e ** 2)
