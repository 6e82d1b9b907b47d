"""Lengths and angles at the edges of the suite: parsed once into SI units.

Inside the code everything is metres and radians; degrees, inches and millimetres
appear only on the command line, in scenario files, reports and print sizes.
"""

from __future__ import annotations

import math
import re

from .errors import DeckmarkError

INCH_M = 0.0254

_LENGTH_UNITS_M = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "in": INCH_M,
    "inch": INCH_M,
    "inches": INCH_M,
    '"': INCH_M,
    "ft": 12 * INCH_M,
}

_NUMBER_UNIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([a-zA-Z\"]*)\s*$")


def parse_length(text: str | float | int, *, field: str = "length", source: str | None = None,
                 allow_zero: bool = False) -> float:
    """Parse a length with its unit into metres.

    Parameters
    ----------
    text : str
        A number followed by a unit: ``m``, ``cm``, ``mm``, ``in`` or ``ft`` (``"24in"``,
        ``"0.6096 m"``). A bare number is refused: a unit must be said.
    field, source : str
        Named in the error message.
    allow_zero : bool
        Whether 0 is an acceptable length (sizes are not; offsets are).

    Returns
    -------
    float
        The length in metres.

    Examples
    --------
    >>> parse_length("24in")
    0.6096
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        raise DeckmarkError(f"got the bare number {text!r}; give a unit (m, cm, mm, in, ft), e.g. '24in'",
                            source=source, field=field)
    match = _NUMBER_UNIT.match(str(text))
    if not match or not match.group(2):
        raise DeckmarkError(f"expected a length with a unit (m, cm, mm, in, ft), e.g. '24in' or '0.61m'; "
                            f"got {text!r}", source=source, field=field)
    value, unit = float(match.group(1)), match.group(2).lower()
    if unit not in _LENGTH_UNITS_M:
        raise DeckmarkError(f"unknown length unit {match.group(2)!r} in {text!r}; expected one of "
                            "m, cm, mm, in, ft", source=source, field=field)
    metres = value * _LENGTH_UNITS_M[unit]
    if metres < 0 or (metres == 0 and not allow_zero) or not math.isfinite(metres):
        raise DeckmarkError(f"expected a positive length, got {text!r}", source=source, field=field)
    return round(metres, 12)


def deg(angle_rad: float) -> float:
    """Radians to degrees (for output only)."""
    return math.degrees(angle_rad)


def rad(angle_deg: float) -> float:
    """Degrees to radians (for input only)."""
    return math.radians(angle_deg)
