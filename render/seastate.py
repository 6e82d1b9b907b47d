"""Deck motion from sea state: WMO codes, the thesis's wave conditions, Froude scaling.

The deck of a ship model in waves rolls, pitches and heaves; a regular wave moves it as one
sinusoid, an irregular sea as a sum of sinusoids. The thesis (Nicholson 2022, section
5.3.2) tested a 19.5 ft model of the 505 ft DDG-51 and scaled waves by Froude's law with
N = 505 / 19.5 = 25.9 (its eq. 5.3): amplitudes scale by N, frequencies by 1 / sqrt(N)
(eqs. 5.5-5.6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from deckmark.errors import DeckmarkError

# Thesis eq. 5.3: DDG-51 hull length over the model's, 505 ft / 19.5 ft.
DDG51_SCALE = 25.9

# Thesis Table 5.1 (WMO Code Table 3700, line ~913): code -> (wave amplitude range in m,
# wind speed range in m/s). The thesis labels the WMO height ranges "wave amplitude"; they are
# kept as printed. Code 9's upper bound is open ("14.00 +").
WMO_SEA_STATES: dict[int, dict] = {
    0: {"amplitude_m": (0.0, 0.0), "wind_mps": (0.0, 0.2), "description": "no waves"},
    1: {"amplitude_m": (0.00, 0.10), "wind_mps": (0.3, 1.5)},
    2: {"amplitude_m": (0.10, 0.50), "wind_mps": (1.6, 3.3)},
    3: {"amplitude_m": (0.50, 1.25), "wind_mps": (3.4, 5.4)},
    4: {"amplitude_m": (1.25, 2.50), "wind_mps": (8.0, 10.7)},
    5: {"amplitude_m": (2.50, 4.00), "wind_mps": (13.9, 17.1)},
    6: {"amplitude_m": (4.00, 6.00), "wind_mps": (20.8, 24.4)},
    7: {"amplitude_m": (6.00, 9.00), "wind_mps": (24.5, 28.4)},
    8: {"amplitude_m": (9.00, 14.00), "wind_mps": (28.5, 32.6)},
    9: {"amplitude_m": (14.00, math.inf), "wind_mps": (46.2, 50.9)},
}


@dataclass(frozen=True)
class WaveCondition:
    """One row of a thesis wave table: model-scale wave and the deck's measured response.

    ``*_scaled`` are the thesis's full-scale (DDG-51) values as printed.
    """

    table: str
    row: int
    kind: str                      # "none", "regular" or "irregular"
    amplitude_m: float
    amplitude_scaled_m: float
    frequency_hz: float | None
    frequency_scaled_hz: float | None
    roll_amplitude_deg: float | None
    pitch_amplitude_deg: float | None
    direction_deg: float | None
    landings: tuple[int, int] | None = None   # Table 6.1: (successful, attempts)


# Thesis Table 5.2 (hover tests, line ~953). Irregular rows list the dominant mode only.
# Row 1's printed scaled frequency 0.100 Hz is not 0.660 / sqrt(25.9) = 0.130 Hz (every other
# row follows eq. 5.6; ARCHITECTURE.md); it is kept as printed.
THESIS_TABLE_5_2: tuple[WaveCondition, ...] = (
    WaveCondition("5.2", 0, "none", 0.0, 0.0, None, None, None, None, None),
    WaveCondition("5.2", 1, "regular", 0.06, 1.6, 0.660, 0.100, 0.75, 1.74, 0.0),
    WaveCondition("5.2", 2, "regular", 0.12, 3.1, 0.500, 0.0983, 0.64, 5.47, 0.0),
    WaveCondition("5.2", 3, "regular", 0.18, 4.7, 0.400, 0.0786, 0.59, 5.91, 0.0),
    WaveCondition("5.2", 4, "regular", 0.24, 6.2, 0.500, 0.0983, 0.87, 6.54, 0.0),
    WaveCondition("5.2", 5, "irregular", 0.22, 5.7, 0.315, 0.0620, 0.61, 4.48, 0.0),
    WaveCondition("5.2", 6, "irregular", 0.33, 8.5, 0.281, 0.0552, 0.91, 6.53, 0.0),
)

# Thesis Table 6.1 (landing tests, line ~1038): regular, noisy sinusoids. The thesis prints
# the model frequencies with the unit "m"; they are frequencies in Hz (ARCHITECTURE.md).
THESIS_TABLE_6_1: tuple[WaveCondition, ...] = (
    WaveCondition("6.1", 0, "none", 0.0, 0.0, None, None, None, None, None, (3, 3)),
    WaveCondition("6.1", 1, "regular", 0.15, 3.9, 0.333, 0.0654, 0.469, 3.96, 0.0, (2, 2)),
    WaveCondition("6.1", 2, "regular", 0.20, 5.2, 0.333, 0.0654, 0.690, 5.35, 0.0, (2, 4)),
    WaveCondition("6.1", 3, "regular", 0.15, 3.9, 0.500, 0.0983, 0.595, 4.27, 0.0, (2, 2)),
    WaveCondition("6.1", 4, "regular", 0.10, 2.6, 0.250, 0.0497, 0.800, 1.32, 30.0, (1, 2)),
    WaveCondition("6.1", 5, "regular", 0.10, 2.6, 0.500, 0.0983, 1.840, 4.12, 30.0, (2, 2)),
    WaveCondition("6.1", 6, "regular", 0.15, 3.9, 0.500, 0.0983, 3.060, 6.05, 30.0, (3, 4)),
)


def froude_scale(amplitude_m: float, frequency_hz: float, N: float = DDG51_SCALE) -> tuple[float, float]:
    """Model-scale wave to full scale by Froude's law (thesis eqs. 5.5-5.6).

    Returns
    -------
    (amplitude_m, frequency_hz) at full scale: N * A and f / sqrt(N).
    """
    if not N > 0:
        raise DeckmarkError(f"expected a positive scale factor, got {N!r}", field="N")
    return N * amplitude_m, frequency_hz / math.sqrt(N)


def froude_unscale(amplitude_m: float, frequency_hz: float, N: float = DDG51_SCALE) -> tuple[float, float]:
    """Full-scale wave to model scale (the inverse of :func:`froude_scale`)."""
    return amplitude_m / N, frequency_hz * math.sqrt(N)


def sea_state_code(amplitude_m: float) -> int:
    """The WMO code (Table 5.1) whose amplitude range holds a full-scale amplitude (lower bound inclusive)."""
    if amplitude_m <= 0:
        return 0
    for code in range(1, 10):
        lo, hi = WMO_SEA_STATES[code]["amplitude_m"]
        if lo <= amplitude_m < hi or (code == 1 and amplitude_m < hi):
            return code
    return 9


def thesis_condition(sea_state: int) -> WaveCondition:
    """The thesis's model-scale condition for a WMO sea state.

    Sea state 5 is the one the thesis names (Table 6.1's last row: "quartering waves
    representing a scaled sea state of five", section 6.1.3). Other codes take the first row
    of Table 6.1, then Table 5.2, whose scaled amplitude falls in the code's range.
    """
    if sea_state not in WMO_SEA_STATES:
        raise DeckmarkError(f"expected a WMO sea state code 0..9, got {sea_state!r}", field="motion.sea_state")
    if sea_state == 0:
        return THESIS_TABLE_6_1[0]
    if sea_state == 5:
        return THESIS_TABLE_6_1[6]
    for row in THESIS_TABLE_6_1[1:] + THESIS_TABLE_5_2[1:]:
        if sea_state_code(row.amplitude_scaled_m) == sea_state:
            return row
    covered = sorted({sea_state_code(r.amplitude_scaled_m) for r in THESIS_TABLE_6_1 + THESIS_TABLE_5_2})
    raise DeckmarkError(f"the thesis tested no wave condition in sea state {sea_state} (it covers {covered}); "
                        "give motion.wave explicitly", field="motion.sea_state")


@dataclass(frozen=True)
class DeckMotion:
    """Deck attitude and heave over time (level frame; roll and pitch in radians, heave up in m)."""

    time_s: np.ndarray
    roll_rad: np.ndarray
    pitch_rad: np.ndarray
    heave_m: np.ndarray


SPECTRA = ("pierson-moskowitz", "jonswap")
JONSWAP_GAMMA = 3.3                 # the JONSWAP peak enhancement of its mean North Sea fit
_JONSWAP_SIGMA = (0.07, 0.09)       # spectral width below / above the peak
IRREGULAR_BAND = (0.5, 3.0)         # component frequencies, in peak frequencies
IRREGULAR_COMPONENTS = 64


def wave_spectrum(f, fp: float, spectrum: str = "pierson-moskowitz", gamma: float = JONSWAP_GAMMA) -> np.ndarray:
    """Shape of a wave elevation spectrum S(f) with peak frequency ``fp`` (Hz), unnormalized.

    Pierson-Moskowitz, written in its peak frequency: ``f^-5 exp(-5/4 (fp/f)^4)`` (the
    constants ``alpha g^2 (2 pi)^-4`` drop out: the motion is scaled to its significant
    amplitude). JONSWAP: the same times ``gamma^r``, ``r = exp(-(f - fp)^2 / (2 sigma^2 fp^2))``
    with ``sigma`` 0.07 below the peak and 0.09 above (Hasselmann et al. 1973).
    """
    f = np.asarray(f, dtype=float)
    if spectrum not in SPECTRA:
        raise DeckmarkError(f"expected one of {', '.join(SPECTRA)}, got {spectrum!r}", field="motion.wave.spectrum")
    shape = f ** -5.0 * np.exp(-1.25 * (fp / f) ** 4)
    if spectrum == "jonswap":
        if not gamma >= 1.0:
            raise DeckmarkError(f"expected a peak enhancement of at least 1, got {gamma!r}",
                                field="motion.wave.peak_enhancement")
        sigma = np.where(f <= fp, _JONSWAP_SIGMA[0], _JONSWAP_SIGMA[1])
        shape = shape * gamma ** np.exp(-((f - fp) ** 2) / (2.0 * sigma ** 2 * fp ** 2))
    return shape


def irregular_components(frequency_hz: float, *, components: int = IRREGULAR_COMPONENTS,
                         spectrum: str = "pierson-moskowitz", gamma: float = JONSWAP_GAMMA,
                         seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frequencies (Hz), unit-significant-amplitude weights and phases (3, n) of an irregular sea.

    ``components`` frequencies over ``IRREGULAR_BAND`` peak frequencies, one per equal band,
    placed at random within its band (so the sum does not repeat within a record of many
    band widths); weights ``sqrt(2 S(f_i) df)`` scaled so that a motion ``A sum w_i sin(...)``
    has the significant amplitude ``A``: ``2 sqrt(m0) = A``, i.e. ``sum w_i^2 = 1 / 2``.
    Independent random phases for heave, pitch and roll, from ``seed``.
    """
    if isinstance(components, bool) or not isinstance(components, (int, np.integer)) or components < 1:
        raise DeckmarkError(f"expected a positive number of components, got {components!r}",
                            field="motion.wave.components")
    rng = np.random.default_rng(seed)
    lo, hi = IRREGULAR_BAND
    df = (hi - lo) * frequency_hz / components
    freqs = lo * frequency_hz + df * (np.arange(components) + rng.uniform(0.0, 1.0, components))
    weights = np.sqrt(2.0 * wave_spectrum(freqs, frequency_hz, spectrum, gamma) * df)
    weights *= math.sqrt(0.5 / float(np.sum(weights ** 2)))
    phases = rng.uniform(0.0, 2.0 * math.pi, size=(3, components))
    return freqs, weights, phases


def significant_amplitude(x) -> float:
    """Significant amplitude of a zero-mean record: ``2 sqrt(m0)``, half of ``H_s = 4 sqrt(m0)``."""
    x = np.asarray(x, dtype=float)
    return float(2.0 * np.sqrt(np.mean((x - x.mean()) ** 2)))


def deck_motion(time_s, *, amplitude_m: float, frequency_hz: float, roll_amplitude_deg: float,
                pitch_amplitude_deg: float, kind: str = "regular", components: int = IRREGULAR_COMPONENTS,
                spectrum: str = "pierson-moskowitz", peak_enhancement: float = JONSWAP_GAMMA,
                seed: int = 0) -> DeckMotion:
    """Deck roll, pitch and heave at the given times.

    Parameters
    ----------
    time_s : float or array
        Seconds.
    amplitude_m : float
        Regular: the wave's (and the heave's) amplitude, metres. Irregular: the significant
        amplitude ``2 sqrt(m0)`` (half the significant wave height ``H_s = 4 sqrt(m0)``). The
        thesis lists only the dominant mode of its irregular waves ("a sum of sinusoids and
        only the frequency and amplitude of the dominant mode is listed", Table 5.2), and
        defines no spectrum: deckmark reads its amplitude as the significant one. The deck is
        taken to heave with the wave (long waves compared with the hull).
    frequency_hz : float
        Regular: the wave's frequency; irregular: the spectrum's peak frequency.
    roll_amplitude_deg, pitch_amplitude_deg : float
        The deck's response: regular, the amplitudes; irregular, the significant amplitudes
        of roll and pitch (the thesis measured them with motion capture, Tables 5.2 and 6.1).
        Roll and pitch follow the same spectrum as the heave (a response flat over the band).
    kind : "regular" or "irregular"
        Regular: one sinusoid. Irregular: ``components`` sinusoids from ``spectrum`` (see
        :func:`irregular_components`), random phases from ``seed``.
    spectrum : "pierson-moskowitz" or "jonswap"
    peak_enhancement : float
        JONSWAP's gamma (1 gives Pierson-Moskowitz).

    Notes
    -----
    Phases are assumed for a regular wave: pitch and roll lead heave by 90 degrees (a head or
    quartering sea); the thesis gives amplitudes only. An irregular sea draws each motion's
    phases independently.
    """
    t = np.atleast_1d(np.asarray(time_s, dtype=float))
    if kind == "regular":
        freqs = np.array([frequency_hz])
        weights = np.array([1.0])
        phases = np.array([[0.0], [math.pi / 2], [math.pi / 2]])
    elif kind == "irregular":
        freqs, weights, phases = irregular_components(frequency_hz, components=components, spectrum=spectrum,
                                                      gamma=peak_enhancement, seed=seed)
    else:
        raise DeckmarkError(f"expected 'regular' or 'irregular', got {kind!r}", field="motion.wave.kind")
    arg = 2 * math.pi * np.outer(t, freqs)
    heave = (amplitude_m * weights * np.sin(arg + phases[0])).sum(axis=1)
    pitch = (math.radians(pitch_amplitude_deg) * weights * np.sin(arg + phases[1])).sum(axis=1)
    roll = (math.radians(roll_amplitude_deg) * weights * np.sin(arg + phases[2])).sum(axis=1)
    return DeckMotion(t, roll, pitch, heave)


def condition_motion(cond: WaveCondition, time_s, *, seed: int = 0) -> DeckMotion:
    """Deck motion of a thesis table row at model scale."""
    if cond.kind == "none":
        t = np.atleast_1d(np.asarray(time_s, dtype=float))
        z = np.zeros_like(t)
        return DeckMotion(t, z, z, z)
    return deck_motion(time_s, amplitude_m=cond.amplitude_m, frequency_hz=cond.frequency_hz,
                       roll_amplitude_deg=cond.roll_amplitude_deg, pitch_amplitude_deg=cond.pitch_amplitude_deg,
                       kind=cond.kind, seed=seed)
