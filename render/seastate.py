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


def _pierson_moskowitz(f: np.ndarray, fp: float) -> np.ndarray:
    """Shape of the Pierson-Moskowitz spectrum with peak fp (unnormalized)."""
    return f ** -5.0 * np.exp(-1.25 * (fp / f) ** 4)


def deck_motion(time_s, *, amplitude_m: float, frequency_hz: float, roll_amplitude_deg: float,
                pitch_amplitude_deg: float, kind: str = "regular", components: int = 12,
                seed: int = 0) -> DeckMotion:
    """Deck roll, pitch and heave at the given times.

    Parameters
    ----------
    time_s : float or array
        Seconds.
    amplitude_m : float
        Wave (and heave) amplitude of the dominant mode, metres. The deck is taken to heave
        with the wave (long waves compared with the hull).
    frequency_hz : float
        Frequency of the dominant mode.
    roll_amplitude_deg, pitch_amplitude_deg : float
        The deck's response amplitudes to the dominant mode (the thesis measured them with
        motion capture, Tables 5.2 and 6.1).
    kind : "regular" or "irregular"
        Regular: one sinusoid. Irregular: ``components`` sinusoids from about 0.65 to 1.95 times
        the peak frequency (the peak among them), amplitudes following the Pierson-Moskowitz spectrum's shape with the
        dominant (peak) mode at the given amplitude, random phases from ``seed``.

    Notes
    -----
    Phases are assumed: pitch leads heave by 90 degrees and roll by 90 degrees as well (a
    head or quartering sea); the thesis gives amplitudes only.
    """
    t = np.atleast_1d(np.asarray(time_s, dtype=float))
    if kind == "regular":
        freqs = np.array([frequency_hz])
        ratios = np.array([1.0])
        phases = np.zeros((3, 1))
    elif kind == "irregular":
        # evenly spaced over about 0.65-1.95 fp, with fp itself one of the components
        step = 1.3 / max(components - 1, 1)
        freqs = (1.0 + (np.arange(components) - components // 4) * step) * frequency_hz
        shape = np.sqrt(_pierson_moskowitz(freqs, frequency_hz) / _pierson_moskowitz(np.array([frequency_hz]), frequency_hz))
        ratios = shape
        rng = np.random.default_rng(seed)
        phases = rng.uniform(0, 2 * math.pi, size=(3, len(freqs)))
    else:
        raise DeckmarkError(f"expected 'regular' or 'irregular', got {kind!r}", field="motion.wave.kind")
    arg = 2 * math.pi * np.outer(t, freqs)
    heave = (amplitude_m * ratios * np.sin(arg + phases[0])).sum(axis=1)
    pitch = (math.radians(pitch_amplitude_deg) * ratios * np.sin(arg + phases[1] + math.pi / 2)).sum(axis=1)
    roll = (math.radians(roll_amplitude_deg) * ratios * np.sin(arg + phases[2] + math.pi / 2)).sum(axis=1)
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
