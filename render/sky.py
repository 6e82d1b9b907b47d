"""The sky's radiance over the hemisphere, as an environment map in the sensor's band.

Mitsuba's ``sunsky`` emitter renders only in RGB and spectral variants ("Unsupported spectrum
type, can only render in Spectral or RGB modes!", measured with Mitsuba 3.9.1 on
``llvm_ad_mono``); deckmark renders monochrome, so the sky is an ``envmap`` evaluated here
from a documented analytic model, and the sun stays the ``directional`` emitter:

- ``perez`` (clear sky): the Perez et al. (1993) all-weather distribution with Preetham,
  Shirley & Smits's (1999) luminance coefficients for turbidity T,
  L / L_z = F(theta, gamma) / F(0, theta_s), F = (1 + A e^(B / cos theta)) (1 + C e^(D gamma) + E cos^2 gamma),
  (theta: the view's zenith angle, gamma: its angle from the sun, theta_s: the sun's zenith angle);
- ``cie-overcast``: the CIE standard overcast sky (Moon & Spencer 1942), L / L_z = (1 + 2 cos theta) / 3;
- ``uniform``: one radiance everywhere (the first version's sky).

The shape is luminance (photopic), taken as the shape over the sensor's 400-700 nm band (a
monochrome sensor integrates the band; the sky's colour gradient is not modelled). Every model
is scaled so that the sky gives ``sun.sky_irradiance_w_m2`` on a horizontal plane (the
irradiance model's in-band figure, ``solar.py``). Below the horizon (hidden by the sea) each
column holds its horizon's radiance.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

ENV_ROWS = 128      # 1.4 degrees a row
ENV_COLS = 256
# Mitsuba's envmap has +y up; the level frame z down: its x is the bow, its y up (-z), its z starboard
R_L_ENV = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def sky_model(spec) -> str:
    """The sky's model: ``sky.model``, or for ``auto`` the CIE overcast sky under an overcast
    irradiance model and Perez's clear sky otherwise."""
    m = spec.sky.model
    if m != "auto":
        return m
    return "cie-overcast" if spec.sun.irradiance_model == "overcast" else "perez"


def perez_coefficients(turbidity: float) -> tuple[float, float, float, float, float]:
    """A..E of Perez's luminance distribution for a turbidity (Preetham et al. 1999, appendix A.2)."""
    T = float(turbidity)
    return (0.1787 * T - 1.4630, -0.3554 * T + 0.4275, -0.0227 * T + 5.3251, 0.1206 * T - 2.5771,
            -0.0670 * T + 0.3703)


def perez_relative(cos_theta: np.ndarray, gamma: np.ndarray, sun_zenith: float, turbidity: float) -> np.ndarray:
    """Perez's L / L_zenith at view zenith cosines ``cos_theta`` (> 0) and sun angles ``gamma`` (rad)."""
    A, B, C, D, E = perez_coefficients(turbidity)

    def F(ct, g):
        return (1 + A * np.exp(B / ct)) * (1 + C * np.exp(D * g) + E * np.cos(g) ** 2)
    return F(np.asarray(cos_theta, float), np.asarray(gamma, float)) / F(1.0, sun_zenith)


def cie_overcast_relative(cos_theta: np.ndarray) -> np.ndarray:
    """The CIE standard overcast sky's L / L_zenith = (1 + 2 cos theta) / 3."""
    return (1.0 + 2.0 * np.asarray(cos_theta, float)) / 3.0


def env_directions() -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols, 3) level-frame unit directions of the map's texel centres, and their polar angles.

    Mitsuba's lat-long convention: u = phi / 2 pi, v = theta / pi, local direction
    (sin phi sin theta, cos theta, -cos phi sin theta), +y up.
    """
    th = (np.arange(ENV_ROWS) + 0.5) / ENV_ROWS * math.pi
    ph = (np.arange(ENV_COLS) + 0.5) / ENV_COLS * 2 * math.pi
    PH, TH = np.meshgrid(ph, th)
    local = np.stack([np.sin(PH) * np.sin(TH), np.cos(TH), -np.cos(PH) * np.sin(TH)], axis=-1)
    return local @ R_L_ENV.T, TH


def sky_radiance_map(model: str, sun_dir_L: np.ndarray, turbidity: float, sky_irradiance_w_m2: float) -> np.ndarray:
    """(ENV_ROWS, ENV_COLS) radiance (W/m^2/sr, in band) scaled to the horizontal irradiance given."""
    return _sky_map(model, tuple(float(v) for v in sun_dir_L), float(turbidity), float(sky_irradiance_w_m2))


@lru_cache(maxsize=8)
def _sky_map(model: str, sun: tuple, turbidity: float, E: float) -> np.ndarray:
    d, TH = env_directions()
    up = np.array([0.0, 0.0, -1.0])
    cos_t = np.clip(d @ up, 1e-3, 1.0)     # below the horizon: the horizon's value
    if model == "perez":
        s = np.asarray(sun)
        gamma = np.arccos(np.clip(d @ s, -1.0, 1.0))
        # below the horizon, the angle from the sun of the horizon point straight above
        h = d.copy()
        h[..., 2] = np.minimum(h[..., 2], 0.0)
        h /= np.linalg.norm(h, axis=-1, keepdims=True)
        gamma = np.where(d @ up > 0, gamma, np.arccos(np.clip(h @ s, -1.0, 1.0)))
        rel = perez_relative(cos_t, gamma, math.acos(min(max(-s[2], -1.0), 1.0)), turbidity)
    elif model == "cie-overcast":
        rel = cie_overcast_relative(np.where(d @ up > 0, cos_t, 0.0))
    else:
        rel = np.ones(TH.shape)
    # horizontal irradiance of the relative map over the upper hemisphere: sum L cos(theta) d(omega)
    upper = TH < math.pi / 2
    d_omega = (math.pi / ENV_ROWS) * (2 * math.pi / ENV_COLS) * np.sin(TH)
    E_rel = float(np.sum((rel * np.cos(TH) * d_omega)[upper]))
    return (rel * (E / E_rel)).astype(np.float32)


def sky_emitter(spec, sun_dir_L: np.ndarray) -> dict:
    """Mitsuba's emitter for the sky: ``constant`` for a uniform sky, else an ``envmap``."""
    E = spec.sun.sky_irradiance_w_m2
    model = sky_model(spec)
    if model == "uniform":
        return {"type": "constant", "radiance": {"type": "uniform", "value": E / math.pi}, "sampling_weight": 1.0}
    import mitsuba as mi

    L = sky_radiance_map(model, sun_dir_L, spec.sky.turbidity, E)
    M = np.eye(4)
    M[:3, :3] = R_L_ENV
    return {"type": "envmap", "bitmap": mi.Bitmap(np.ascontiguousarray(L[:, :, None])),
            "to_world": mi.ScalarTransform4f(M), "sampling_weight": 1.0}
