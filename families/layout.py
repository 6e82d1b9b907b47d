"""AprilTag 3 tag layouts: which cell of a tag is data, black, white or not part of it.

A layout is a square string of cells, row-major, one character a cell:

``d`` data bit, ``b`` black, ``w`` white, ``x`` not part of the tag.

It must look the same after a quarter turn (the detector tries all four rotations of a
code, so the cell types cannot depend on which way up the tag is) and it must hold one
ring of black next to one ring of white: the edge the quad detector finds.

The derived fields follow the apriltag-generation tooling (``ImageLayout`` and
``LayoutUtil``), so that a layout parsed here gives the same ``nbits``, bit order,
``width_at_border``, ``total_width`` and ``reversed_border`` as the family files that
libapriltag compiles:

* ``border_start`` is the index of the outer ring of the black/white border pair, counted
  from the layout's edge; ``width_at_border = total_width - 2 * border_start``.
* The data bits are numbered most significant first, one quarter of the tag at a time:
  first the cells of the top triangle (rows ``y < total_width // 2``, columns
  ``y <= x < total_width - 1 - y``, row by row), then the same cells turned a quarter turn
  clockwise, three times, then the centre cell if it is a data cell. This is why
  libapriltag can rotate a code by rotating its bits in blocks of ``nbits // 4``.
* ``bit_x``/``bit_y`` are layout columns/rows minus ``border_start``: libapriltag samples bit
  ``i`` at ``((bit_x[i] + 0.5) / width_at_border, (bit_y[i] + 0.5) / width_at_border)`` of the
  border square, so bits outside the border (tagStandard, tagCircle) have negative values.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from deckmark.errors import DeckmarkError

CELL_TYPES = "dbwx"
MAX_NBITS = 63  # codes live in uint64 and libapriltag builds masks with (1 << nbits) - 1
_GENERATED = re.compile(r"^(classic|standard|circle)_(\d+)$")


@dataclass(frozen=True)
class Layout:
    """A parsed tag layout with the fields libapriltag's ``apriltag_family_t`` stores.

    Attributes
    ----------
    name : str
        ``classic_N``, ``standard_N``, ``circle_N`` or ``custom_<string>``.
    string : str
        Row-major cells, ``total_width ** 2`` characters from ``dbwx``.
    total_width : int
        Cells across the whole layout.
    width_at_border : int
        Cells across the outer edge of the black/white border pair (AprilTag's tag size).
    reversed_border : bool
        True when the border is white inside and black outside (tagStandard, tagCircle).
    nbits : int
        Number of data cells.
    bit_x, bit_y : tuple of int
        Cell of each data bit, most significant first, relative to ``border_start``.
    """

    name: str
    string: str
    total_width: int
    width_at_border: int
    reversed_border: bool
    nbits: int
    bit_x: tuple[int, ...]
    bit_y: tuple[int, ...]

    @cached_property
    def grid(self) -> np.ndarray:
        """(total_width, total_width) array of ``'d' 'b' 'w' 'x'``, indexed ``[row, col]``."""
        g = np.array(list(self.string), dtype="<U1").reshape(self.total_width, self.total_width)
        g.setflags(write=False)
        return g

    @property
    def border_start(self) -> int:
        """Layout index of the outer border ring; ``layout_x = bit_x + border_start``."""
        return (self.total_width - self.width_at_border) // 2

    def bit_cells(self) -> np.ndarray:
        """(nbits, 2) int array: layout (col, row) of each data bit, most significant first."""
        s = self.border_start
        return np.stack([np.asarray(self.bit_x, dtype=np.int64) + s,
                         np.asarray(self.bit_y, dtype=np.int64) + s], axis=1)

    @cached_property
    def hole(self) -> tuple[int, int] | None:
        """(start, width) in layout cells of the largest centred square of ``x`` cells, or None.

        A recursive array puts a smaller tag in this hole (tagCustom48h12: (4, 2)).
        """
        n = self.total_width
        best = None
        for width in range(n % 2 or 2, n + 1, 2):
            start = (n - width) // 2
            if np.all(self.grid[start:start + width, start:start + width] == "x"):
                best = (start, width)
            else:
                break
        return best

    @property
    def kind(self) -> str:
        """``classic``, ``standard``, ``circle`` or ``custom``."""
        return self.name.split("_", 1)[0]

    def family_name(self, h: int) -> str:
        """The name the AprilTag tooling gives a family of this layout: ``tag<Kind><nbits>h<h>``.

        The classic layout has no kind in the name (``tag36h11``), for backward compatibility.
        """
        kind = "" if self.kind == "classic" else self.kind.capitalize()
        return f"tag{kind}{self.nbits}h{h}"

    def render(self, code: int) -> np.ndarray:
        """(total_width, total_width) int8 cells of ``code``: 0 black, 1 white, 2 not part of the tag."""
        img = np.where(self.grid == "w", 1, np.where(self.grid == "x", 2, 0)).astype(np.int8)
        code = int(code)
        if code >> self.nbits:
            raise DeckmarkError(f"code {code:#x} has more than {self.nbits} bits", source=self.name, field="code")
        bits = (code >> np.arange(self.nbits - 1, -1, -1, dtype=np.int64)) & 1
        cells = self.bit_cells()
        img[cells[:, 1], cells[:, 0]] = bits
        return img


def _bad(message: str, source: str | None) -> DeckmarkError:
    return DeckmarkError(message, source=source or "layout", field="layout")


def _l1_dist_to_edge(size: int) -> np.ndarray:
    i = np.arange(size)
    edge = np.minimum(i, size - 1 - i)
    return np.minimum(edge[:, None], edge[None, :])


def generated_layout_string(kind: str, size: int) -> str:
    """The cell string the AprilTag tooling builds for ``classic``, ``standard`` or ``circle`` of ``size``."""
    dist = _l1_dist_to_edge(size)
    if kind == "classic":
        cells = np.where(dist == 0, "w", np.where(dist == 1, "b", "d"))
    elif kind == "standard":
        cells = np.where(dist == 1, "b", np.where(dist == 2, "w", "d"))
    elif kind == "circle":
        # Data cells are those whose centre lies within a circle just inside the square;
        # the border sits where that circle's inscribed square ends.
        cutoff = size / 2.0 - 0.25
        border = int(math.ceil(size / 2.0 - cutoff * math.sqrt(0.5) - 0.5))
        c = np.arange(size) + 0.5 - size / 2.0
        r = np.sqrt(c[:, None] ** 2 + c[None, :] ** 2)
        cells = np.where(dist == border, "b",
                         np.where(dist == border + 1, "w", np.where(r <= cutoff, "d", "x")))
    else:
        raise ValueError(kind)
    return "".join(cells.ravel())


def _find_border(grid: np.ndarray) -> tuple[int, bool] | None:
    """(border_start, reversed_border) of the first black/white ring pair from the outside."""
    n = grid.shape[0]
    for i in range((n - 1) // 2):
        for outside, inside, reversed_border in (("w", "b", False), ("b", "w", True)):
            if grid[i, i] != outside or grid[i + 1, i + 1] != inside:
                continue
            # One side of each ring is enough: the layout is already known to be rotation symmetric.
            if np.all(grid[i, i:n - i - 1] == outside) and np.all(grid[i + 1, i + 1:n - i - 2] == inside):
                return i + 1, reversed_border
    return None


def _bit_locations(grid: np.ndarray) -> list[tuple[int, int]]:
    n = grid.shape[0]
    quarter = [(x, y) for y in range(n // 2) for x in range(y, n - 1 - y) if grid[y, x] == "d"]
    locations = list(quarter)
    for _ in range(3):
        # a quarter turn clockwise: (x, y) -> (n - 1 - y, x)
        quarter = [(n - 1 - y, x) for x, y in quarter]
        locations.extend(quarter)
    if n % 2 == 1 and grid[n // 2, n // 2] == "d":
        locations.append((n // 2, n // 2))
    return locations


def layout_from_string(string: str, *, name: str | None = None, source: str | None = None) -> Layout:
    """Validate a ``dbwx`` cell string and derive the libapriltag fields.

    Raises
    ------
    DeckmarkError
        Not square, an unknown character, not unchanged by a quarter turn, no black/white
        border ring, no data cell, or more than 63 data cells.
    """
    where = source or (name if name else "layout")
    if not isinstance(string, str) or not string:
        raise _bad("empty layout; expected a square string of the cells d, b, w, x", where)
    bad_chars = sorted(set(string) - set(CELL_TYPES))
    if bad_chars:
        pos = min(string.index(c) for c in bad_chars)
        extra = " ('r', recursive cells, is not supported)" if "r" in bad_chars else ""
        raise _bad(f"unknown cell character {string[pos]!r} at position {pos}; expected only d (data), "
                   f"b (black), w (white), x (not part of the tag){extra}", where)
    size = math.isqrt(len(string))
    if size * size != len(string):
        raise _bad(f"layout string has {len(string)} cells, which is not a square number; expected "
                   f"total_width**2 cells (e.g. 64 for an 8x8 layout)", where)
    grid = np.array(list(string), dtype="<U1").reshape(size, size)
    # np.rot90 turns counter-clockwise; symmetry under one quarter turn implies all four.
    diff = np.argwhere(grid != np.rot90(grid))
    if len(diff):
        r, c = diff[0]
        raise _bad(f"layout is not unchanged by a 90-degree rotation (cell row {r}, column {c} is "
                   f"{grid[r, c]!r} but its rotated partner is {np.rot90(grid)[r, c]!r}); expected a "
                   f"rotation-symmetric layout", where)
    border = _find_border(grid)
    if border is None:
        raise _bad("layout has no border ring; expected a ring of w next to a ring of b (classic: white "
                   "outside black) or of b next to w (standard/circle: black outside white)", where)
    border_start, reversed_border = border
    locations = _bit_locations(grid)
    nbits = len(locations)
    if nbits == 0:
        raise _bad("layout has no data cells; expected at least one d", where)
    if nbits > MAX_NBITS:
        raise _bad(f"layout has {nbits} data cells; expected at most {MAX_NBITS} (codes are 64-bit words)", where)
    return Layout(
        name=name or f"custom_{string}",
        string=string,
        total_width=size,
        width_at_border=size - 2 * border_start,
        reversed_border=reversed_border,
        nbits=nbits,
        bit_x=tuple(int(x) - border_start for x, _ in locations),
        bit_y=tuple(int(y) - border_start for _, y in locations),
    )


def parse_layout(spec: str, *, source: str | None = None) -> Layout:
    """A layout from its name or its cell string.

    Parameters
    ----------
    spec : str
        ``classic_N``, ``standard_N``, ``circle_N`` (N cells across), ``custom_<string>`` or a
        bare ``dbwx`` string.
    source : str, optional
        Where ``spec`` came from, named in error messages.

    Examples
    --------
    >>> parse_layout("classic_10").width_at_border
    8
    """
    where = source or "layout"
    if not isinstance(spec, str) or not spec.strip():
        raise _bad(f"empty layout {spec!r}; expected classic_N, standard_N, circle_N, custom_<dbwx string> "
                   f"or a dbwx string", where)
    spec = spec.strip()
    m = _GENERATED.match(spec)
    if m:
        kind, size = m.group(1), int(m.group(2))
        if not 3 <= size <= 64:
            raise _bad(f"layout {spec!r}: size {size} out of range; expected 3 to 64 cells", where)
        return layout_from_string(generated_layout_string(kind, size), name=spec, source=where)
    if spec.startswith("custom_"):
        string = spec[len("custom_"):]
        return layout_from_string(string, name=spec, source=where)
    if re.fullmatch(r"(classic|standard|circle)_.*", spec):
        raise _bad(f"layout {spec!r}: expected a whole number of cells after the underscore (e.g. "
                   f"{spec.split('_')[0]}_10)", where)
    if set(spec) <= set(CELL_TYPES + "r") or len(spec) >= 16:
        return layout_from_string(spec, name=f"custom_{spec}", source=where)
    raise _bad(f"unknown layout {spec!r}; expected classic_N, standard_N, circle_N, custom_<dbwx string> "
               f"or a dbwx string", where)
