"""Synthetic clutter that makes many candidate quads: the worst cases for a tag decoder.

* **Random-cell panels**: prints laid out exactly like a tag (a tag layout's black and white
  rings, its data cells random), tiled into a sheet. Each looks like a tag to the quad
  detector and reads as a random word to the decoder, which is the situation the
  theoretical false-positive rate describes. Panels whose word is a real code of any known
  family with that layout (in any of its four rotations) are drawn again: such a panel would
  be a real tag, not clutter (:func:`random_words`).
* **Checkerboards**: tiled small boards or one large board.
* **Text-like blobs**: strings in OpenCV's Hershey fonts and filled shapes, dark on light or
  light on dark.
* **Glints on dark water**: a dim, smoothly varying sea with bright specks and short streaks,
  denser along a sun-glitter band.

Sheets are made at one value per cell (0 black, 1 white) and turned into pixels by the
stream (:mod:`deckmark.bench.fpharness.stream`), which scales, rotates and warps them; the
text and glint images are drawn in pixels. Every function draws from the generator it is
given, so a seed gives the same clutter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Iterable

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.families.codes import rotations
from deckmark.families.family import Family
from deckmark.families.layout import Layout, parse_layout

# Layouts of the families the thesis and the suite compare: drawn twice as often as the rest.
MAIN_FAMILIES = ("tag36h11", "tagStandard41h12", "tagCustom48h12", "tagCustom24h13")
MAIN_WEIGHT = 2.0
# Tag-like layouts no known family uses: random-cell grids with a border that match no code
# geometry, so every decoder reads them off its own grid.
GENERIC_LAYOUTS = ("classic_7", "classic_11", "standard_7", "standard_8")
# A random draw that lands on a code is drawn again; this many rounds without success means
# the layout's words are (nearly) all codes, which no real family is.
MAX_REDRAW_ROUNDS = 64


@dataclass(frozen=True, eq=False)
class PanelLayout:
    """A tag layout to draw random-cell panels on, with the words that are real codes on it.

    Attributes
    ----------
    layout : Layout
    weight : float
        Relative chance that a panel sheet uses this layout.
    families : tuple of str
        Known families whose layout this is (empty for a generic grid).
    excluded : ndarray of uint64
        Sorted words that are a code of one of ``families`` in one of its four rotations.
    """

    layout: Layout
    weight: float
    families: tuple[str, ...]
    excluded: np.ndarray

    @property
    def name(self) -> str:
        """A short name: the family that uses the layout, else the layout's own name."""
        return self.families[0] if self.families else self.layout.name


def rotated_codes(family: Family) -> np.ndarray:
    """Every code of ``family`` in each of its four rotations, sorted and unique (uint64)."""
    codes = np.asarray(family.codes, dtype=np.uint64)
    if codes.size == 0:
        return codes
    return np.unique(np.concatenate([np.asarray(r, dtype=np.uint64) for r in rotations(codes, family.layout)]))


def _known_families(extra: Iterable[Family]) -> list[Family]:
    from deckmark.families.registry import family_names, load_family

    out = [load_family(n) for n in family_names()]
    names = {f.name for f in out}
    for f in extra:
        if f.base_name not in names:
            out.append(f)
            names.add(f.base_name)
    return out


def panel_catalogue(extra_families: Iterable[Family] = ()) -> tuple[PanelLayout, ...]:
    """The layouts panels are drawn on: every known family's, the generic grids, and those of ``extra_families``.

    A layout shared by several families (none of the built-ins share one) excludes all of
    their codes. A subset (``tagCustom48h12[0-3]``) excludes its whole base family's codes,
    since those panels would be real tags of the full family.

    Returns
    -------
    tuple of PanelLayout
        Ordered by layout name, so the catalogue does not depend on the order families are given.
    """
    by_string: dict[str, tuple[Layout, list[Family]]] = {}
    for fam in _known_families(extra_families):
        by_string.setdefault(fam.layout.string, (fam.layout, []))[1].append(fam)
    for name in GENERIC_LAYOUTS:
        layout = parse_layout(name)
        by_string.setdefault(layout.string, (layout, []))
    out = []
    for string in sorted(by_string, key=lambda s: (by_string[s][0].name, s)):
        layout, fams = by_string[string]
        excluded = (np.unique(np.concatenate([rotated_codes(f) for f in fams])) if fams
                    else np.zeros(0, dtype=np.uint64))
        excluded.setflags(write=False)
        names = tuple(sorted(f.base_name for f in fams))
        weight = MAIN_WEIGHT if any(n in MAIN_FAMILIES for n in names) else 1.0
        out.append(PanelLayout(layout, weight, names, excluded))
    return tuple(out)


@lru_cache(maxsize=64)
def _bit_weights(nbits: int) -> np.ndarray:
    return (np.uint64(1) << np.arange(nbits - 1, -1, -1, dtype=np.uint64)).astype(np.uint64)


def words_of(bits: np.ndarray) -> np.ndarray:
    """(n,) uint64 words of (n, nbits) bits, most significant first (a layout's bit order)."""
    b = np.asarray(bits, dtype=bool)
    return (b.astype(np.uint64) * _bit_weights(b.shape[1])[None, :]).sum(axis=1, dtype=np.uint64)


def is_excluded(words: np.ndarray, excluded: np.ndarray) -> np.ndarray:
    """Whether each word is in the sorted array ``excluded`` (a binary search: ``np.isin``
    hashes the 260,000 rotated codes of tagCircle49h12 on every call, 20 ms a sheet)."""
    if excluded.size == 0:
        return np.zeros(np.shape(words), dtype=bool)
    idx = np.minimum(np.searchsorted(excluded, words), excluded.size - 1)
    return excluded[idx] == words


def random_words(rng: np.random.Generator, n: int, panel: PanelLayout, *, exclude: bool = True
                 ) -> tuple[np.ndarray, int]:
    """``n`` uniformly random data words for ``panel``, none of them a code if ``exclude``.

    Returns
    -------
    bits : ndarray of bool, shape (n, nbits)
        Most significant bit first.
    redrawn : int
        Draws that were a code (in some rotation) and were replaced.
    """
    nbits = panel.layout.nbits
    bits = rng.random((n, nbits)) < 0.5
    redrawn = 0
    if not exclude or panel.excluded.size == 0:
        return bits, 0
    for _ in range(MAX_REDRAW_ROUNDS):
        hit = np.flatnonzero(is_excluded(words_of(bits), panel.excluded))
        if hit.size == 0:
            return bits, redrawn
        redrawn += int(hit.size)
        bits[hit] = rng.random((hit.size, nbits)) < 0.5
    raise DeckmarkError(f"after {MAX_REDRAW_ROUNDS} rounds random words on layout {panel.layout.name} are still "
                        f"codes; expected a layout whose words are mostly not codes", source="clutter",
                        field="layout")


def panel_cells(panel: PanelLayout, bits: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(n, total_width, total_width) uint8 cells (0 black, 1 white) of panels with data ``bits``.

    Cells outside the tag (a layout's ``x``: the hole of a recursive layout, the corners of a
    circle layout) get random values too: a print of random cells fills them.
    """
    layout = panel.layout
    grid = layout.grid
    n = bits.shape[0]
    cells = np.broadcast_to((grid == "w").astype(np.uint8), (n,) + grid.shape).copy()
    pos = layout.bit_cells()
    cells[:, pos[:, 1], pos[:, 0]] = bits
    free = grid == "x"
    if free.any():
        cells[:, free] = rng.random((n, int(free.sum()))) < 0.5
    return cells


def panel_sheet(rng: np.random.Generator, panel: PanelLayout, rows: int, cols: int, *, margin_cells: int = 1,
                exclude: bool = True) -> tuple[np.ndarray, dict]:
    """A sheet of ``rows`` x ``cols`` random-cell panels, each ringed by ``margin_cells`` white cells.

    Returns
    -------
    sheet : ndarray of uint8, shape (rows * P, cols * P), P = total_width + 2 * margin_cells
        0 black, 1 white.
    info : dict
        ``panels`` (count), ``panels_redrawn`` (draws that were codes and were replaced),
        ``words`` (uint64 (rows * cols,), row-major: the data word of each panel).
    """
    if min(rows, cols) < 1 or margin_cells < 0:
        raise DeckmarkError(f"expected at least one row and column of panels and a margin >= 0, got {rows}x{cols}, "
                            f"margin {margin_cells}", source="clutter", field="panel_sheet")
    n = rows * cols
    bits, redrawn = random_words(rng, n, panel, exclude=exclude)
    cells = panel_cells(panel, bits, rng)
    if margin_cells:
        cells = np.pad(cells, ((0, 0), (margin_cells, margin_cells), (margin_cells, margin_cells)), constant_values=1)
    p = cells.shape[1]
    sheet = cells.reshape(rows, cols, p, p).transpose(0, 2, 1, 3).reshape(rows * p, cols * p)
    return np.ascontiguousarray(sheet), {"panels": n, "panels_redrawn": redrawn, "words": words_of(bits)}


def checkerboard_sheet(rng: np.random.Generator, side_cells: int) -> tuple[np.ndarray, dict]:
    """A square sheet of ``side_cells`` cells: tiled small checkerboards, or one large board (even odds).

    Returns
    -------
    sheet : ndarray of uint8 (0 black, 1 white)
    info : dict
        ``boards`` (count) and ``squares_per_side`` of each board.
    """
    side = int(side_cells)
    if side < 4:
        raise DeckmarkError(f"expected a sheet of at least 4 cells, got {side}", source="clutter",
                            field="checkerboard_sheet")
    if rng.random() < 0.5:
        squares = int(rng.integers(2, 9))
        tile = squares + 2
        board = ((np.arange(squares)[:, None] + np.arange(squares)[None, :]) % 2).astype(np.uint8)
        board = np.pad(board, 1, constant_values=1)
        reps = max(1, math.ceil(side / tile))
        sheet = np.tile(board, (reps, reps))[:side, :side]
        return np.ascontiguousarray(sheet), {"boards": reps * reps, "squares_per_side": squares}
    i = np.arange(side)
    sheet = ((i[:, None] + i[None, :]) % 2).astype(np.uint8)
    return sheet, {"boards": 1, "squares_per_side": side}


_TEXT_CHARS = np.array(list("ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789#%&@+=-/[]()<>"))


def text_clutter(rng: np.random.Generator, width_px: int, height_px: int) -> tuple[np.ndarray, dict]:
    """Text-like blobs: random strings in Hershey fonts and filled shapes, on a plain background.

    Dark on light or light on dark (even odds), as deck markings, labels and stencils are.

    Returns
    -------
    image : ndarray of uint8, shape (height_px, width_px)
    info : dict
        ``strings`` and ``shapes`` drawn.
    """
    import cv2

    fonts = (cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_PLAIN, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_COMPLEX,
             cv2.FONT_HERSHEY_TRIPLEX, cv2.FONT_HERSHEY_SCRIPT_SIMPLEX)
    dark_on_light = rng.random() < 0.5
    bg = int(rng.integers(150, 256)) if dark_on_light else int(rng.integers(0, 90))
    img = np.full((height_px, width_px), bg, dtype=np.uint8)

    def ink() -> int:
        return int(rng.integers(0, 80)) if dark_on_light else int(rng.integers(170, 256))

    area = width_px * height_px / (640 * 480)
    n_shapes = int(rng.integers(4, 16) * area) + 1
    for _ in range(n_shapes):
        x, y = int(rng.integers(0, width_px)), int(rng.integers(0, height_px))
        size = int(rng.integers(4, max(6, min(width_px, height_px) // 6)))
        kind = rng.integers(3)
        if kind == 0:
            box = ((x, y), (size, int(size * rng.uniform(0.3, 1.5))), float(rng.uniform(0, 180)))
            cv2.fillPoly(img, [cv2.boxPoints(box).astype(np.int32)], ink(), lineType=cv2.LINE_AA)
        elif kind == 1:
            cv2.ellipse(img, (x, y), (size, max(1, int(size * rng.uniform(0.3, 1.0)))), float(rng.uniform(0, 180)),
                        0, 360, ink(), -1, lineType=cv2.LINE_AA)
        else:
            k = int(rng.integers(3, 8))
            pts = np.stack([x + rng.normal(0, size, k), y + rng.normal(0, size, k)], axis=1).astype(np.int32)
            cv2.fillPoly(img, [pts], ink(), lineType=cv2.LINE_AA)
    n_strings = int(rng.integers(6, 24) * area) + 1
    for _ in range(n_strings):
        length = int(rng.integers(1, 12))
        text = "".join(rng.choice(_TEXT_CHARS, length))
        scale = float(math.exp(rng.uniform(math.log(0.4), math.log(3.0))))
        thickness = int(rng.integers(1, 5))
        org = (int(rng.integers(-20, width_px)), int(rng.integers(0, height_px + 20)))
        cv2.putText(img, text, org, fonts[int(rng.integers(len(fonts)))], scale, ink(), thickness, cv2.LINE_AA)
    return img, {"strings": n_strings, "shapes": n_shapes}


def glint_water(rng: np.random.Generator, width_px: int, height_px: int) -> tuple[np.ndarray, dict]:
    """Dark water with bright glints: a dim sea, swell streaks, and specks along a glitter band.

    Returns
    -------
    image : ndarray of uint8, shape (height_px, width_px)
    info : dict
        ``glints`` drawn.
    """
    import cv2

    base = float(rng.uniform(8, 70))
    coarse = rng.standard_normal((max(2, height_px // 60), max(2, width_px // 60))).astype(np.float32)
    swell = rng.standard_normal((max(2, height_px // 6), max(2, width_px // 40))).astype(np.float32)
    sea = cv2.resize(coarse, (width_px, height_px), interpolation=cv2.INTER_CUBIC)
    sea *= np.float32(rng.uniform(3, 20))
    sea += np.float32(rng.uniform(1, 8)) * cv2.resize(swell, (width_px, height_px), interpolation=cv2.INTER_CUBIC)
    sea += np.float32(base)
    img = np.clip(sea, 0, 255).astype(np.uint8)
    area = width_px * height_px / (640 * 480)
    n = int(rng.integers(40, 400) * area) + 1
    # the glitter path: a band across the image, at a random angle and offset
    theta = rng.uniform(0, math.pi)
    d = rng.uniform(-0.3, 0.3) * min(width_px, height_px)
    along = rng.uniform(-1.0, 1.0, n) * math.hypot(width_px, height_px) / 2
    across = d + rng.normal(0, rng.uniform(0.05, 0.3) * min(width_px, height_px), n)
    cx = width_px / 2 + along * math.cos(theta) - across * math.sin(theta)
    cy = height_px / 2 + along * math.sin(theta) + across * math.cos(theta)
    for x, y in zip(cx, cy):
        if not (0 <= x < width_px and 0 <= y < height_px):
            continue
        a = float(rng.uniform(0.5, 4.0))
        b = a * float(rng.uniform(0.2, 1.0))
        cv2.ellipse(img, (int(x), int(y)), (max(1, int(round(a))), max(1, int(round(b)))),
                    math.degrees(theta) + float(rng.normal(0, 15)), 0, 360, int(rng.integers(120, 256)), -1,
                    lineType=cv2.LINE_AA)
    return img, {"glints": n}
