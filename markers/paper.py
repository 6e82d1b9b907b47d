"""Paper sizes for print output: ISO 216 A sizes, ANSI sizes, and custom ``WxH<unit>``.

Every size is held exactly in metres, short side first. ISO 216 defines the A series in whole
millimetres (A4 210 x 297 mm); the ANSI sizes are defined in inches (Letter 8.5 x 11 in,
Legal 8.5 x 14 in, Tabloid 11 x 17 in, ANSI B), converted with the exact 25.4 mm inch.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from deckmark.errors import DeckmarkError
from deckmark.units import INCH_M, parse_length

# ISO 216 A series, millimetres (short x long side)
_ISO_A_MM = {"A0": (841, 1189), "A1": (594, 841), "A2": (420, 594), "A3": (297, 420), "A4": (210, 297),
             "A5": (148, 210)}
# ANSI / North American sizes, inches (short x long side)
_ANSI_IN = {"Letter": (8.5, 11.0), "Legal": (8.5, 14.0), "Tabloid": (11.0, 17.0)}

PAPER_SIZES_M: dict[str, tuple[float, float]] = {
    **{k: (w / 1000, h / 1000) for k, (w, h) in _ISO_A_MM.items()},
    **{k: (round(w * INCH_M, 12), round(h * INCH_M, 12)) for k, (w, h) in _ANSI_IN.items()},
}
ORIENTATIONS = ("auto", "portrait", "landscape")

_CUSTOM = re.compile(r"^\s*([-+]?[\d.]+(?:[eE][-+]?\d+)?)\s*([a-zA-Z\"]*)\s*[xX]\s*"
                     r"([-+]?[\d.]+(?:[eE][-+]?\d+)?)\s*([a-zA-Z\"]+)\s*$")


@dataclass(frozen=True)
class Paper:
    """A sheet of paper as it will be printed.

    Attributes
    ----------
    name : str
        ``A4``, ``Letter`` ... or ``WxH`` in millimetres for a custom size.
    width_m, height_m : float
        The sheet as printed (after orientation), metres.
    """

    name: str
    width_m: float
    height_m: float

    @property
    def orientation(self) -> str:
        return "landscape" if self.width_m > self.height_m else "portrait"

    def turned(self) -> "Paper":
        """The same sheet in the other orientation."""
        return Paper(self.name, self.height_m, self.width_m)

    def describe(self) -> str:
        mm = f"{self.width_m * 1000:.6g} x {self.height_m * 1000:.6g} mm"
        return f"{self.name} {self.orientation} ({mm})" if self.name in PAPER_SIZES_M else mm


def parse_paper(text: str, *, source: str | None = None, field: str = "paper") -> tuple[Paper, bool]:
    """A paper name (``A4``, ``letter``) or size (``600x900mm``, ``24x36in``, ``60cmx90cm``).

    Returns
    -------
    paper : Paper
        Named sizes come portrait; a custom size as written (width x height).
    named : bool
        Whether it is a named size (whose orientation may be chosen to fit).
    """
    if not isinstance(text, str) or not text.strip():
        raise DeckmarkError(f"expected a paper size, got {text!r}", source=source, field=field)
    by_lower = {k.lower(): k for k in PAPER_SIZES_M}
    key = by_lower.get(text.strip().lower())
    if key is not None:
        w, h = PAPER_SIZES_M[key]
        return Paper(key, w, h), True
    m = _CUSTOM.match(text)
    if not m:
        raise DeckmarkError(f"unknown paper {text!r}; expected one of {', '.join(PAPER_SIZES_M)} or a size "
                            "WxH with a unit, e.g. 600x900mm or 24x36in", source=source, field=field)
    unit_w = m.group(2) or m.group(4)
    w = parse_length(m.group(1) + unit_w, field=field, source=source)
    h = parse_length(m.group(3) + m.group(4), field=field, source=source)
    return Paper(f"{w * 1000:.6g}x{h * 1000:.6g}mm", w, h), False


def oriented(paper: Paper, orientation: str, *, source: str | None = None,
             field: str = "orientation") -> Paper:
    """``paper`` turned to ``portrait`` or ``landscape`` (``auto`` leaves it as it is)."""
    if orientation not in ORIENTATIONS:
        raise DeckmarkError(f"unknown orientation {orientation!r}; expected one of {', '.join(ORIENTATIONS)}",
                            source=source, field=field)
    if orientation == "auto" or orientation == paper.orientation or paper.width_m == paper.height_m:
        return paper
    return paper.turned()
