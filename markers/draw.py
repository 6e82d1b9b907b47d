"""A tag as cells and pixels: any family's code drawn on its layout.

A tag is drawn as a square of cells, indexed ``[row, col]`` as the print is viewed (row 0 at
the top). Each cell is black (0), white (1) or empty (-1, a layout ``x`` cell that is not part
of the tag, where a recursive array puts a smaller tag).

Orientation and bit order are libapriltag's: data bit ``i`` (most significant first) sits in
layout column ``bit_x[i] + border_start`` and row ``bit_y[i] + border_start``, white for a
one, which is how the library's own ``apriltag_to_image`` draws a tag and how its decoder
samples one. OpenCV's ``generateImageMarker`` draws its AprilTag dictionaries turned 180
degrees from this; the drawing here is the reference (``tests/test_markers_detect.py`` checks
both against the real libraries).

ArUco markers from OpenCV's predefined dictionaries are named ``aruco:DICT_...``; they are
drawn as OpenCV draws them, with a one-cell black border, so ``total_width`` is the
dictionary's ``markerSize + 2`` and the marker's size is measured at its outer black edge.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from deckmark.errors import DeckmarkError

ARUCO_PREFIX = "aruco:"
BLACK, WHITE, EMPTY = 0, 1, -1


@dataclass(frozen=True)
class TagGeometry:
    """Cell geometry of one family's tags (no code): what placement and nesting need.

    Attributes
    ----------
    family : str
        The family name as given (``tagCustom48h12``, ``aruco:DICT_4X4_50``).
    kind : str
        ``apriltag`` or ``aruco``.
    total_width : int
        Cells across the whole tag.
    width_at_border : int
        Cells across the tag's detected square: the black/white border edge for AprilTag,
        the outer black edge for ArUco (``total_width``).
    border_start : int
        Layout index of the first cell of that square.
    hole : tuple of int or None
        (start, width) in cells of the centred square of empty cells, or None.
    ncodes : int
        Number of ids in the family (ids run ``0 .. ncodes-1`` for full families).
    """

    family: str
    kind: str
    total_width: int
    width_at_border: int
    border_start: int
    hole: tuple[int, int] | None
    ncodes: int

    @property
    def hole_fraction(self) -> float | None:
        """Width of the hole over the total width: the size of a nested tag relative to its parent."""
        return None if self.hole is None else self.hole[1] / self.total_width


def _aruco_dictionary(name: str, source: str | None = None):
    import cv2

    dict_name = name[len(ARUCO_PREFIX):] if name.startswith(ARUCO_PREFIX) else name
    if not dict_name.startswith("DICT_") or not hasattr(cv2.aruco, dict_name):
        known = sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))
        raise DeckmarkError(f"unknown OpenCV ArUco dictionary {dict_name!r}; expected one of "
                            f"{', '.join(known)}", source=source, field="family")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dict_name))


@lru_cache(maxsize=64)
def _family(name: str):
    # Loading a built-in family reads its code list from libapriltag; do it once per name.
    from deckmark.families.registry import load_family

    return load_family(name)


@lru_cache(maxsize=64)
def _aruco(name: str):
    return _aruco_dictionary(name)


def is_aruco(family: str) -> bool:
    return family.startswith(ARUCO_PREFIX)


def family_geometry(family: str, *, source: str | None = None) -> TagGeometry:
    """The cell geometry of ``family``'s tags.

    Parameters
    ----------
    family : str
        A name ``deckmark.families.registry.load_family`` understands, or ``aruco:DICT_...``.
    source : str, optional
        Named in error messages.
    """
    if not isinstance(family, str) or not family:
        raise DeckmarkError(f"expected a family name, got {family!r}", source=source, field="family")
    if is_aruco(family):
        try:
            dictionary = _aruco(family)
        except DeckmarkError as exc:
            raise DeckmarkError(exc.message, source=source, field="family") from None
        n = int(dictionary.markerSize) + 2
        return TagGeometry(family, "aruco", n, n, 0, None, int(dictionary.bytesList.shape[0]))
    try:
        fam = _family(family)
    except DeckmarkError as exc:
        # a family file's own fault names that file and its field
        raise DeckmarkError(exc.message, source=exc.source or source, field=exc.field or "family") from None
    layout = fam.layout
    return TagGeometry(family, "apriltag", int(layout.total_width), int(layout.width_at_border),
                       int(layout.border_start), layout.hole, int(fam.ncodes))


def check_id(family: str, tag_id: int, *, source: str | None = None, field: str = "id") -> None:
    """Raise DeckmarkError unless ``tag_id`` is an id of ``family``."""
    if isinstance(tag_id, bool) or not isinstance(tag_id, (int, np.integer)):
        raise DeckmarkError(f"expected an integer tag id, got {tag_id!r}", source=source, field=field)
    if is_aruco(family):
        n = family_geometry(family, source=source).ncodes
        if not 0 <= int(tag_id) < n:
            raise DeckmarkError(f"id {tag_id} is not in {family} (ids 0 to {n - 1})", source=source, field=field)
        return
    fam = _family(family)
    ids = np.asarray(fam.ids)
    if not np.any(ids == int(tag_id)):
        if len(ids) and np.array_equal(ids, np.arange(len(ids))):
            valid = f"ids 0 to {len(ids) - 1}"
        else:
            valid = f"ids {', '.join(str(int(i)) for i in ids[:20])}{' ...' if len(ids) > 20 else ''}"
        raise DeckmarkError(f"id {tag_id} is not in {family} ({valid})", source=source, field=field)


@lru_cache(maxsize=4096)
def _cells_cached(family: str, tag_id: int) -> np.ndarray:
    if is_aruco(family):
        import cv2

        dictionary = _aruco(family)
        n = int(dictionary.markerSize) + 2
        # One pixel per cell: generateImageMarker scales its bit grid by nearest neighbour.
        img = cv2.aruco.generateImageMarker(dictionary, int(tag_id), n, borderBits=1)
        cells = (img > 127).astype(np.int8)
    else:
        fam = _family(family)
        cells = fam.layout.render(fam.code_of(int(tag_id)))  # 0 black, 1 white, 2 not in the tag
        cells[cells == 2] = EMPTY
    cells.setflags(write=False)
    return cells


def tag_cells(family: str, tag_id: int, *, source: str | None = None) -> np.ndarray:
    """The cells of one tag as the print is viewed.

    Parameters
    ----------
    family : str
        Family name (``tag36h11``, ``tagCustom48h12``, ``aruco:DICT_4X4_50`` ...).
    tag_id : int
        The tag's id in the family.

    Returns
    -------
    numpy.ndarray
        (total_width, total_width) int8, ``[row, col]``: 0 black, 1 white, -1 empty.
    """
    family_geometry(family, source=source)
    check_id(family, tag_id, source=source)
    return _cells_cached(family, int(tag_id))


def cells_to_image(cells: np.ndarray, px_per_cell: int, *, fill_empty: int = 255,
                   margin_cells: int = 0, margin_value: int = 255) -> np.ndarray:
    """Cells (0 black, 1 white, -1 empty) to a uint8 raster, each cell ``px_per_cell`` pixels square."""
    if int(px_per_cell) != px_per_cell or px_per_cell < 1:
        raise DeckmarkError(f"expected a whole number of pixels per cell >= 1, got {px_per_cell!r}",
                            field="px_per_cell")
    lut = np.array([0, 255, fill_empty], dtype=np.uint8)  # index -1 picks fill_empty
    img = lut[cells.astype(np.int64)]
    if margin_cells:
        img = np.pad(img, margin_cells, constant_values=margin_value)
    k = int(px_per_cell)
    return np.repeat(np.repeat(img, k, axis=0), k, axis=1)


def tag_image(family: str, tag_id: int, px_per_cell: int, *, fill_empty: int = 255,
              margin_cells: int = 0) -> np.ndarray:
    """One tag as a uint8 raster, exact to its cell edges.

    Parameters
    ----------
    family, tag_id
        As for :func:`tag_cells`.
    px_per_cell : int
        Pixels across one cell.
    fill_empty : int
        Grey value of empty (``x``) cells.
    margin_cells : int
        White cells added around the tag (a quiet zone, e.g. for reversed-border families whose
        outer ring is data).
    """
    return cells_to_image(tag_cells(family, tag_id), px_per_cell, fill_empty=fill_empty,
                          margin_cells=margin_cells)


def cell_runs(cells: np.ndarray, value: int) -> list[tuple[int, int, int]]:
    """Horizontal runs of ``value`` in each row: (row, col_start, length).

    Print output draws one rectangle per run, so neighbouring cells of one colour never meet at
    an edge of their own.
    """
    runs = []
    for r, row in enumerate(np.asarray(cells)):
        hit = np.concatenate([[False], row == value, [False]])
        edges = np.flatnonzero(hit[1:] != hit[:-1])
        for start, stop in zip(edges[::2], edges[1::2]):
            runs.append((r, int(start), int(stop - start)))
    return runs
