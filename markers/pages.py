"""What a printed page holds: filled paths, stroked marks, rings and Helvetica text, in page metres.

``sheets`` lays pages out and ``printout`` writes them; both import this module, which imports
neither. Coordinates are metres from the page's top-left corner, y down.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .draw import BLACK, EMPTY, cell_runs, tag_cells
from .spec import ArraySpec
from .texture import board_black_rects

STROKE_M = 0.0002       # marks' line width


@dataclass(frozen=True)
class Fill:
    """Rectangles (x, y, w, h) filled with one grey (0 black, 255 white), as one path."""
    rects: tuple
    grey: int


@dataclass(frozen=True)
class Lines:
    """Line segments (x0, y0, x1, y1) stroked black."""
    segments: tuple
    width_m: float = STROKE_M


@dataclass(frozen=True)
class Ring:
    """A circle of radius ``r`` around (cx, cy), stroked black; metres."""
    cx: float
    cy: float
    r: float
    width_m: float = STROKE_M


@dataclass(frozen=True)
class Text:
    """Helvetica at ``size_m`` (em), left end of its baseline at (x, y); ``width_m`` its advance."""
    x: float
    y: float
    size_m: float
    text: str

    @property
    def width_m(self) -> float:
        return text_width_m(self.text, self.size_m)


@dataclass(frozen=True)
class Page:
    """One page: its size and what is drawn on it, in page metres (top-left origin, y down)."""
    width_m: float
    height_m: float
    items: tuple
    name: str = ""


@lru_cache(maxsize=1)
def _helvetica_advances() -> dict[int, float]:
    """Helvetica's advance widths (em) by character code, read from matplotlib's copy of its AFM."""
    from pathlib import Path

    import matplotlib

    afm = Path(matplotlib.get_data_path()) / "fonts" / "afm" / "phvr8a.afm"
    widths = {}
    for line in afm.read_text(encoding="latin-1").splitlines():
        if not line.startswith("C "):
            continue
        parts = dict(p.strip().split(" ", 1) for p in line.split(";") if p.strip())
        code = int(parts["C"])
        if code >= 0:
            widths[code] = float(parts["WX"]) / 1000
    return widths


def text_width_m(text: str, size_m: float) -> float:
    """The advance of ``text`` set in Helvetica at ``size_m``, metres."""
    w = _helvetica_advances()
    # labels are printable ASCII (sheets.check_label), all in the AFM; 0.667 em is its median capital
    return size_m * sum(w.get(ord(ch), 0.667) for ch in text)


def vector_rects(spec: ArraySpec) -> tuple[list[tuple[float, float, float, float]], list[tuple[float, float, float, float]]]:
    """(white, black) rectangles (x, y, w, h) in metres from the array's top-left corner.

    One rectangle per horizontal run of cells of one colour in a tag; white runs cover every
    printed cell (black ones too) so the black path drawn over them meets white, not paper.
    """
    ox, oy = -spec.width_m / 2, -spec.height_m / 2
    white, black = [], []
    if spec.background == "white":
        white.append((0.0, 0.0, spec.width_m, spec.height_m))
    for x0, y0, x1, y1 in board_black_rects(spec):
        black.append((x0 - ox, y0 - oy, x1 - x0, y1 - y0))
    for t in sorted(spec.tags, key=lambda t: t.level):
        cells = tag_cells(t.family, t.id)
        n = cells.shape[0]
        cell = t.total_size_m / n
        tx0, ty0, _, _ = t.extent_m
        printed = (cells != EMPTY).astype(np.int8)
        if spec.background != "white":
            for r, c, k in cell_runs(printed, 1):
                white.append((tx0 - ox + c * cell, ty0 - oy + r * cell, k * cell, cell))
        for r, c, k in cell_runs(cells, BLACK):
            black.append((tx0 - ox + c * cell, ty0 - oy + r * cell, k * cell, cell))
    return white, black


def marker_fills(spec: ArraySpec, origin, window) -> list:
    """The marker's white and black paths on a page, clipped to a window.

    Parameters
    ----------
    spec : ArraySpec
    origin : (x, y)
        Page position of the array frame's origin, metres from the page's top-left corner.
    window : (x0, y0, x1, y1)
        The part of the marker to draw, array frame, metres.
    """
    white, black = vector_rects(spec)
    sx, sy = origin[0] - spec.width_m / 2, origin[1] - spec.height_m / 2
    wx0, wy0, wx1, wy1 = window
    out = []
    for rects, grey in ((white, 255), (black, 0)):
        clipped = []
        for x, y, w, h in rects:
            x0, y0 = max(x - spec.width_m / 2, wx0), max(y - spec.height_m / 2, wy0)
            x1, y1 = min(x + w - spec.width_m / 2, wx1), min(y + h - spec.height_m / 2, wy1)
            if x1 > x0 and y1 > y0:
                clipped.append((x0 + spec.width_m / 2 + sx, y0 + spec.height_m / 2 + sy, x1 - x0, y1 - y0))
        if clipped:
            out.append(Fill(tuple(clipped), grey))
    return out
