"""Spray physics: how many drops, how large, from the wind, and the contrast they take away.

- ``spray.source: given`` takes ``density_m3`` as it is. ``whitecap`` reads it as the density
  at ``reference_wind_mps`` and scales it with the whitecap coverage, the source of spray in
  the whitecap method of sea-spray generation functions (Monahan, Spiel & Davidson 1986; de
  Leeuw et al. 2011): W = 3.84e-6 U^3.41 (Monahan & O'Muircheartaigh 1980, U at 10 m in m/s),
  so density(U) = density_m3 W(U) / W(U_ref). The wind is the sea's (``water.wind_speed_mps``:
  ``sea.wind_speed_mps``, else the sea state's WMO wind), taken as the 10 m wind (Cox & Munk
  measured theirs at 12.5 m: 1-2 % more in a neutral log profile).
- Drop diameters are log-normal (median ``diameter_median_m``, geometric standard deviation
  ``diameter_gsd``), so the mean cross-section is pi (d_med / 2)^2 exp(2 ln^2 gsd).
- Contrast through spray falls by Beer-Lambert with that geometric cross-section:
  C / C0 = exp(-n <sigma> l). Millimetre drops diffract into a lobe of about lambda / d
  (0.4 mrad), inside one pixel (2.5 mrad for the AR0135's 125-degree lens), so the camera sees
  the diffracted half of the extinction paradox's Q_ext = 2 as unscattered: Q = 1 here.
"""

from __future__ import annotations

import math

from deckmark.errors import DeckmarkError

from .environment import KOSCHMIEDER
from .water import scene_sea_state, wind_speed_mps

WHITECAP_COEFF = 3.84e-6        # Monahan & O'Muircheartaigh (1980): W = 3.84e-6 U^3.41
WHITECAP_EXPONENT = 3.41


def whitecap_fraction(wind_mps: float) -> float:
    """Share of the sea covered by whitecaps at a 10 m wind speed (m/s), at most 1."""
    return min(WHITECAP_COEFF * max(float(wind_mps), 0.0) ** WHITECAP_EXPONENT, 1.0)


def mean_cross_section_m2(diameter_median_m: float, diameter_gsd: float) -> float:
    """Mean geometric cross-section (m^2) of log-normal drops: pi (d_med / 2)^2 exp(2 ln^2 gsd)."""
    return math.pi * (diameter_median_m / 2) ** 2 * math.exp(2 * math.log(diameter_gsd) ** 2)


def drop_density_m3(spec) -> float:
    """Drops per cubic metre between the camera and the deck for the scene's spray and wind."""
    s = spec.spray
    if s is None:
        return 0.0
    if s.source == "given":
        return float(s.density_m3)
    ref = whitecap_fraction(s.reference_wind_mps)
    if ref <= 0:
        raise DeckmarkError("a reference wind of 0 m/s makes no whitecaps to scale from; expected a reference wind "
                            "above 0", source=spec.source or "scene", field="spray.reference_wind_mps")
    return float(s.density_m3) * whitecap_fraction(wind_speed_mps(spec, scene_sea_state(spec))) / ref


def record(spec) -> dict:
    """The spray's physics for the ground truth: wind, whitecaps, density, extinction, visibility."""
    s = spec.spray
    wind = wind_speed_mps(spec, scene_sea_state(spec))
    n = drop_density_m3(spec)
    sigma = mean_cross_section_m2(s.diameter_median_m, s.diameter_gsd)
    beta = n * sigma
    return {"source": s.source, "wind_speed_mps": wind, "whitecap_fraction": whitecap_fraction(wind),
            "density_m3": n, "mean_cross_section_m2": sigma, "extinction_per_m": beta,
            "visibility_m": KOSCHMIEDER / beta if beta > 0 else None}


def contrast_transmittance(spec, path_m: float) -> float:
    """C / C0 through ``path_m`` metres of the scene's spray (Beer-Lambert, geometric cross-section)."""
    s = spec.spray
    if s is None:
        return 1.0
    return math.exp(-drop_density_m3(spec) * mean_cross_section_m2(s.diameter_median_m, s.diameter_gsd) * path_m)
