"""Print sheets: a marker laid out on paper at exact scale, tiled over several sheets where it is larger.

A sheet is a :class:`~deckmark.markers.pages.Page` of drawing items in page coordinates (metres
from the page's top-left corner, y down); ``printout`` writes pages as SVG, PDF and PNG. Nothing
is drawn in the margins.

One sheet
    The marker is centred on the page (pushed up where the label needs the room below it),
    with crop marks at its corners where there is room, and the label and scale bar in a strip
    under it, all inside the margins.
Tiles
    A marker larger than the printable area is cut into ``rows x cols`` equal windows that
    overlap their neighbours by ``overlap_m``. Each sheet prints its window at exact scale inside
    a band of marks: crop marks on every cut line (the seams, in the middle of each overlap, and
    the marker's outer edges) and, on each seam, a registration cross in the bands on either end,
    at the same marker coordinates on both sheets. Cutting one sheet through its seam's crosses and
    laying it over its neighbour makes the half crosses meet; ``assembly`` is a map of the sheets
    with these steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from deckmark.errors import DeckmarkError
from deckmark.limits import MAX_PRINT_SIDE_M

from .pages import STROKE_M, Fill, Lines, Page, Ring, Text, marker_fills, text_width_m
from .paper import ORIENTATIONS, Paper, oriented
from .spec import ArraySpec

MARGIN_M = 0.010        # kept clear on every side: more than the 3-6 mm common printers leave unprinted
OVERLAP_M = 0.010       # printed on both neighbouring tiles
BAND_M = 0.008          # the marks' band around a tile's window
GAP_M = 0.002           # between the marker (or its band) and the label strip
TEXT_M = 0.0035         # label text size (about 10 pt)
MIN_TEXT_M = 0.002      # smallest text a label may shrink to (under 6 pt)
ROW = 1.4               # label rows, in text sizes: room for Helvetica's ascent (0.93) and descent (0.23)
CROP_GAP_M = 0.001      # crop marks start this far from the edge they mark
CROP_LEN_M = 0.006
TARGET_R_M = 0.002      # registration cross: a ring and two arms of CROP_LEN_M / 2 each way


@dataclass(frozen=True)
class Sheet:
    """A printed sheet and where the marker lies on it.

    Attributes
    ----------
    page : Page
    row, col : int
        Zero-based place in the tiling (0, 0 for a single sheet).
    window_m : (x0, y0, x1, y1)
        The part of the marker printed here, array frame, metres.
    origin_m : (x, y)
        Page position of the array frame's origin: page = array + origin.
    """
    page: Page
    row: int
    col: int
    window_m: tuple
    origin_m: tuple


@dataclass(frozen=True)
class SheetSet:
    """Every sheet of one print job, and the assembly map where the marker is tiled."""
    paper: Paper | None
    rows: int
    cols: int
    margin_m: float
    overlap_m: float
    sheets: list
    assembly: Page | None = None

    @property
    def pages(self) -> list:
        return [s.page for s in self.sheets] + ([self.assembly] if self.assembly else [])


# --- text ------------------------------------------------------------------------------------

def check_label(text: str, *, source: str | None = None, field: str = "label") -> str:
    """A label as printed: one line of printable ASCII (what the PDF's standard font can show)."""
    if not isinstance(text, str) or not text or any(not (32 <= ord(ch) < 127) for ch in text):
        raise DeckmarkError(f"expected a label of printable ASCII characters on one line, got {text!r}",
                            source=source, field=field)
    return text


def _fit(x: float, y: float, size: float, text: str, room: float) -> Text:
    return Text(x, y, min(size, room / max(text_width_m(text, 1.0), 1e-9)), text)


def _mm_text(v: float) -> str:
    return f"{v * 1000:.2f}".rstrip("0").rstrip(".")


def length_text(m: float) -> str:
    return f"{m * 1000:g} mm" if m < 1 else f"{m:g} m"


def nice_length(limit_m: float) -> float:
    """The largest 1, 2 or 5 times a power of ten not above ``limit_m``."""
    e = math.floor(math.log10(limit_m))
    for k in (5, 2, 1):
        if k * 10 ** e <= limit_m:
            return k * 10 ** e
    return 10 ** e


def marker_label(spec: ArraySpec) -> list[str]:
    """Two lines: what the marker is (name, families, ids) and its sizes, not the page's.

    The second line gives the tag size at the border (AprilTag's tag size) and in total, of
    the outer tag for a recursive array and of the largest tag otherwise, and the size of the
    whole printed marker.
    """
    families = sorted({t.family for t in spec.tags})
    ids = [t.id for t in spec.tags]
    id_text = ",".join(map(str, ids)) if len(ids) <= 8 else f"{min(ids)}-{max(ids)} ({len(ids)} tags)"
    big = max(spec.tags, key=lambda t: (t.total_size_m, -t.level))
    if len(spec.tags) == 1:
        which = "tag"
    elif len({round(t.total_size_m, 9) for t in spec.tags}) == 1:
        which = "each tag"
    else:
        which = "outer tag" if spec.kind == "recursive" else "largest tag"
    sizes = f"{which} {_mm_text(big.size_at_border_m)} mm at border, {_mm_text(big.total_size_m)} mm total"
    if spec.kind == "recursive" and len(spec.tags) > 1:
        inner = min(spec.tags, key=lambda t: t.total_size_m)
        sizes += f" (innermost {_mm_text(inner.size_at_border_m)} mm at border)"
    b = spec.board or {}
    if b.get("type") == "charuco":
        sizes += f"; squares {_mm_text(b['square_length_m'])} mm"
    sizes += f"; marker {_mm_text(spec.width_m)} x {_mm_text(spec.height_m)} mm"
    return [f"{spec.name}: {'/'.join(families)} ids {id_text}", sizes]


def _strip(x: float, top: float, room: float, lines: list[str], size: float, bar_m: float | None) -> list:
    """The label strip's items: the scale bar's row (if any), then one row per line."""
    items, row = [], 0
    if bar_m:
        items.append(Fill(((x, top + 0.3 * size, bar_m, 0.5 * size),), 0))
        items.append(_fit(x + bar_m + 0.5 * size, top + 0.95 * size, size, length_text(bar_m),
                          room - bar_m - 0.5 * size))
        row = 1
    for line in lines:
        items.append(_fit(x, top + row * ROW * size + 0.95 * size, size, line, room))
        row += 1
    return items


def _strip_height(n_lines: int, bar: bool, size: float) -> float:
    return (n_lines + bool(bar)) * ROW * size


# --- the marker on a page ----------------------------------------------------------------------

def _corner_marks(x0, y0, x1, y1, room) -> Lines | None:
    """Crop marks pointing out from the corners of (x0, y0, x1, y1); room: (left, top, right) free space."""
    left, top, right = room
    segs = []
    for free, make in ((left, lambda L: [(x0 - CROP_GAP_M, y, x0 - CROP_GAP_M - L, y) for y in (y0, y1)]),
                       (right, lambda L: [(x1 + CROP_GAP_M, y, x1 + CROP_GAP_M + L, y) for y in (y0, y1)]),
                       (top, lambda L: [(x, y0 - CROP_GAP_M, x, y0 - CROP_GAP_M - L) for x in (x0, x1)])):
        L = min(CROP_LEN_M, free - CROP_GAP_M - 0.0005)
        if L >= 0.0015:
            segs += make(L)
    return Lines(tuple(segs)) if segs else None


def _printable(paper_w, paper_h, margin, source) -> tuple[float, float]:
    pw, ph = paper_w - 2 * margin, paper_h - 2 * margin
    if pw <= 0 or ph <= 0:
        raise DeckmarkError(f"a margin of {_mm_text(margin)} mm leaves no printable area on a "
                            f"{_mm_text(paper_w)} x {_mm_text(paper_h)} mm sheet; expected a margin under "
                            f"{_mm_text(min(paper_w, paper_h) / 2)} mm", source=source, field="margin")
    return pw, ph


def _single_sheet(spec, W, H, margin, lines, scale_bar, name="") -> Sheet | None:
    """The marker on one page, or None where it (with a label no smaller than MIN_TEXT_M) does not fit."""
    pw, ph = W - 2 * margin, H - 2 * margin
    if spec.width_m > pw + 1e-12 or spec.height_m > ph + 1e-12:
        return None
    size, strip = TEXT_M, 0.0
    if lines or scale_bar:
        rows = len(lines) + bool(scale_bar)
        size = min(TEXT_M, (ph - spec.height_m - GAP_M) / (rows * ROW))
        if size < MIN_TEXT_M:
            return None
        strip = _strip_height(len(lines), scale_bar, size) + GAP_M
    x = (W - spec.width_m) / 2
    y = max(margin, min((H - spec.height_m) / 2, H - margin - strip - spec.height_m))
    origin = (x + spec.width_m / 2, y + spec.height_m / 2)
    window = (-spec.width_m / 2, -spec.height_m / 2, spec.width_m / 2, spec.height_m / 2)
    items = marker_fills(spec, origin, window)
    marks = _corner_marks(x, y, x + spec.width_m, y + spec.height_m, (x - margin, y - margin, x - margin))
    if marks:
        items.append(marks)
    if strip:
        bar = nice_length(0.4 * pw) if scale_bar else None
        items += _strip(margin, y + spec.height_m + GAP_M, pw, lines, size, bar)
    return Sheet(Page(W, H, tuple(items), name), 0, 0, window, origin)


def _tiles(n_length: float, room: float, overlap: float) -> tuple[int, float]:
    """(count, window) of equal windows overlapping by ``overlap`` that cover ``n_length`` within ``room``."""
    if n_length <= room + 1e-12:
        return 1, n_length
    n = math.ceil((n_length - overlap) / (room - overlap) - 1e-9)
    return n, (n_length + (n - 1) * overlap) / n


def _tile_room(W, H, margin, overlap, n_lines, scale_bar, source) -> tuple[float, float, float]:
    pw, ph = _printable(W, H, margin, source)
    strip = _strip_height(n_lines, scale_bar, TEXT_M) + GAP_M
    cw, ch = pw - 2 * BAND_M, ph - 2 * BAND_M - strip
    if min(cw, ch) <= overlap:
        raise DeckmarkError(f"a {_mm_text(W)} x {_mm_text(H)} mm sheet with {_mm_text(margin)} mm margins leaves "
                            f"{_mm_text(max(min(cw, ch), 0))} mm for a tile, no more than the {_mm_text(overlap)} mm "
                            "overlap; expected smaller margins or overlap, or a larger paper", source=source,
                            field="margin")
    return cw, ch, strip


def _tiled(spec, W, H, margin, overlap, lines, scale_bar, source) -> SheetSet:
    cw, ch, strip = _tile_room(W, H, margin, overlap, len(lines) + 1, scale_bar, source)
    nc, tw = _tiles(spec.width_m, cw, overlap)
    nr, th = _tiles(spec.height_m, ch, overlap)
    pw = W - 2 * margin
    x_win = margin + BAND_M + (cw - tw) / 2
    y_win = margin + BAND_M + (ch - th) / 2
    ax, ay = -spec.width_m / 2, -spec.height_m / 2

    def cut(k, n, step, full):
        """Cut lines (array frame) before and after tile k: seams mid-overlap, the marker's edges outside."""
        lo = k * step + overlap / 2 if k > 0 else 0.0
        hi = (k + 1) * step + overlap / 2 if k < n - 1 else full
        return lo, hi

    sheets = []
    for r in range(nr):
        for c in range(nc):
            wx0, wy0 = ax + c * (tw - overlap), ay + r * (th - overlap)
            window = (wx0, wy0, wx0 + tw, wy0 + th)
            origin = (x_win - wx0, y_win - wy0)
            items = marker_fills(spec, origin, window)
            left, right = (ax + v + origin[0] for v in cut(c, nc, tw - overlap, spec.width_m))
            top, bottom = (ay + v + origin[1] for v in cut(r, nr, th - overlap, spec.height_m))
            segs, rings = [], []
            y_top, y_bot = y_win - BAND_M / 2, y_win + th + BAND_M / 2
            x_left, x_right = x_win - BAND_M / 2, x_win + tw + BAND_M / 2
            half = CROP_LEN_M / 2
            for x, seam in ((left, c > 0), (right, c < nc - 1)):
                for yc in (y_top, y_bot):
                    segs.append((x, yc - half, x, yc + half))
                    if seam:
                        segs.append((x - half, yc, x + half, yc))
                        rings.append(Ring(x, yc, TARGET_R_M))
            for y, seam in ((top, r > 0), (bottom, r < nr - 1)):
                for xc in (x_left, x_right):
                    segs.append((xc - half, y, xc + half, y))
                    if seam:
                        segs.append((xc, y - half, xc, y + half))
                        rings.append(Ring(xc, y, TARGET_R_M))
            items.append(Lines(tuple(segs)))
            items += rings
            k = r * nc + c + 1
            sheet_line = (f"sheet {k} of {nr * nc}: row {r + 1} of {nr}, column {c + 1} of {nc}; overlap "
                          f"{_mm_text(overlap)} mm; print at 100 % (actual size); assembly map on the last page")
            bar = nice_length(0.4 * pw) if scale_bar else None
            items += _strip(margin, H - margin - strip + GAP_M, pw, lines + [sheet_line], TEXT_M, bar)
            sheets.append(Sheet(Page(W, H, tuple(items), f"r{r + 1}c{c + 1}"), r, c, window, origin))
    return SheetSet(None, nr, nc, margin, overlap, sheets)


def _assembly(spec: ArraySpec, paper: Paper, tiles: SheetSet, lines: list[str], scale_bar: bool) -> Page:
    """A map of the sheets over the marker, and how to put them together."""
    W, H, m = paper.width_m, paper.height_m, tiles.margin_m
    pw = W - 2 * m
    bar = length_text(nice_length(0.4 * pw))
    steps = [f"Assembly of {spec.name}: {tiles.rows} x {tiles.cols} sheets of {paper.describe()}, "
             f"overlap {_mm_text(tiles.overlap_m)} mm.",
             "1. Print every sheet at 100 % (actual size, no fit to page)"
             + (f"; check that each scale bar measures {bar}." if scale_bar else "."),
             "2. In each row, left to right: cut every sheet but the first along its left crop line, through",
             "   the registration crosses, and lay it over its left neighbour so the half crosses meet; tape it.",
             "3. Cut every row but the first along its top crop line and lay it over the row above the same way.",
             "4. Cut the marker out along its outer crop marks."] + lines
    text_h = len(steps) * ROW * TEXT_M
    room_w, room_h = pw, H - 2 * m - text_h - 4 * GAP_M
    s = min(room_w / spec.width_m, room_h / spec.height_m)
    ox = m + (room_w - s * spec.width_m) / 2
    oy = m + text_h + 2 * GAP_M
    items = [_fit(m, m + i * ROW * TEXT_M + 0.95 * TEXT_M, TEXT_M, t, pw) for i, t in enumerate(steps)]

    def to_map(x, y):
        return ox + s * (x + spec.width_m / 2), oy + s * (y + spec.height_m / 2)

    segs = []
    for t in spec.tags:  # each tag's border square, for a picture of which way up the marker goes
        a, b = to_map(*t.corners_m[:, :2].min(axis=0))
        c, d = to_map(*t.corners_m[:, :2].max(axis=0))
        segs += [(a, b, c, b), (c, b, c, d), (c, d, a, d), (a, d, a, b)]
    wide = []
    x0, y0 = to_map(-spec.width_m / 2, -spec.height_m / 2)
    x1, y1 = to_map(spec.width_m / 2, spec.height_m / 2)
    wide += [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]
    for sh in tiles.sheets:
        if sh.col > 0:
            x = to_map(sh.window_m[0] + tiles.overlap_m / 2, 0)[0]
            wide.append((x, to_map(0, sh.window_m[1])[1], x, to_map(0, sh.window_m[3])[1]))
        if sh.row > 0:
            y = to_map(0, sh.window_m[1] + tiles.overlap_m / 2)[1]
            wide.append((to_map(sh.window_m[0], 0)[0], y, to_map(sh.window_m[2], 0)[0], y))
    items += [Lines(tuple(segs), STROKE_M), Lines(tuple(wide), 3 * STROKE_M)]
    for sh in tiles.sheets:
        cx, cy = to_map((sh.window_m[0] + sh.window_m[2]) / 2, (sh.window_m[1] + sh.window_m[3]) / 2)
        k = sh.row * tiles.cols + sh.col + 1
        big = min(0.012, s * (sh.window_m[2] - sh.window_m[0]) / 4)
        label = f"{k}"
        items.append(Text(cx - text_width_m(label, big) / 2, cy, big, label))
        sub = f"row {sh.row + 1}, col {sh.col + 1}"
        small = min(TEXT_M, s * (sh.window_m[2] - sh.window_m[0]) * 0.8 / text_width_m(sub, 1.0))
        items.append(Text(cx - text_width_m(sub, small) / 2, cy + big * 0.5 + 1.2 * small, small, sub))
    return Page(W, H, tuple(items), "assembly")


def layout_sheets(spec: ArraySpec, paper: Paper | None = None, *, named: bool = True, orientation: str = "auto",
                  margin_m: float = MARGIN_M, overlap_m: float = OVERLAP_M, label: list[str] | None = None,
                  scale_bar: bool = False, source: str | None = None) -> SheetSet:
    """Lay ``spec`` out at exact scale on ``paper``, tiled where it does not fit one sheet.

    Parameters
    ----------
    spec : ArraySpec
    paper : Paper, optional
        None: one page fitted to the marker, its margins and its label.
    named : bool
        A named size, whose orientation ``auto`` may turn to need fewer sheets (portrait on a tie).
    orientation : str
        ``auto``, ``portrait`` or ``landscape``.
    margin_m, overlap_m : float
        Kept clear on every side of each sheet; printed on both neighbouring tiles; metres.
    label : list of str, optional
        Label lines (``marker_label(spec)`` for the marker's sizes); none without.
    scale_bar : bool
        A scale bar in the label strip.
    """
    lines = [check_label(t, source=source) for t in (label or [])]
    for value, name in ((margin_m, "margin"), (overlap_m, "overlap")):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (value >= 0 and math.isfinite(value)):
            raise DeckmarkError(f"expected a length >= 0, got {value!r}", source=source, field=name)
    if orientation not in ORIENTATIONS:  # refused even where no paper is given
        raise DeckmarkError(f"unknown orientation {orientation!r}; expected one of {', '.join(ORIENTATIONS)}",
                            source=source, field="orientation")
    if not max(spec.width_m, spec.height_m) <= MAX_PRINT_SIDE_M:
        # beyond this no sheet count or page is meaningful, and lengths lose the millimetres
        # the layout adds to them
        raise DeckmarkError(f"a {spec.width_m:g} x {spec.height_m:g} m marker is too large to print; expected "
                            f"sides up to {MAX_PRINT_SIDE_M:g} m", source=source, field="size")
    if paper is None:
        # room for the crop marks around the marker, and for a label of full-size text under it
        extra = bool(lines or scale_bar)
        crop = CROP_GAP_M + CROP_LEN_M + 0.0005
        w = max(spec.width_m + 2 * crop, 0.09 if extra else 0.0) + 2 * margin_m
        h = spec.height_m + 2 * margin_m + crop + ((_strip_height(len(lines), scale_bar, TEXT_M) + GAP_M) if extra
                                                   else crop)
        return SheetSet(None, 1, 1, margin_m, overlap_m, [_single_sheet(spec, w, h, margin_m, lines, scale_bar)])
    candidates = [oriented(paper, orientation, source=source)]
    if named and orientation == "auto":
        candidates = [oriented(paper, "portrait"), oriented(paper, "landscape")]
    best, refused = None, []
    for p in candidates:
        try:
            _printable(p.width_m, p.height_m, margin_m, source)
            one = _single_sheet(spec, p.width_m, p.height_m, margin_m, lines, scale_bar)
            if one is not None:
                return SheetSet(p, 1, 1, margin_m, overlap_m, [one])
            tiles = _tiled(spec, p.width_m, p.height_m, margin_m, overlap_m, lines, scale_bar, source)
        except DeckmarkError as exc:  # the other orientation may still hold it
            refused.append(exc)
            continue
        if best is None or tiles.rows * tiles.cols < best[1].rows * best[1].cols:
            best = (p, tiles)
    if best is None:
        raise refused[0]
    p, tiles = best
    return SheetSet(p, tiles.rows, tiles.cols, margin_m, overlap_m, tiles.sheets,
                    _assembly(spec, p, tiles, lines, scale_bar))
