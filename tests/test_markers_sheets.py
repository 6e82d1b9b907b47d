"""Print sheets measured in the PDF they make: paper sizes, exact scale, margins, tiles reassembled.

Sizes are read back with pypdfium2 (page size in points, page objects' bounds) and from its
anti-aliased rendering at a known dpi: a black/white edge's position is the pixel edge where a
scan starts plus the coverage of the first colour summed along the scan, exact to a small
fraction of a pixel wherever the rasterizer's coverage is area-true.
"""

from __future__ import annotations

import math

import numpy as np
import pypdfium2 as pdfium
import pytest

from deckmark.errors import DeckmarkError
from deckmark.markers.boards import charuco_board, single_tag
from deckmark.markers.draw import family_geometry, tag_cells
from deckmark.markers.paper import parse_paper
from deckmark.markers.printout import page_png_image, page_svg, pages_pdf
from deckmark.markers.recursive import recursive_array
from deckmark.markers.sheets import BAND_M, layout_sheets, marker_label

MM_PER_PT = 25.4 / 72
TOL_MM = 0.1


# --- paper sizes against the standards -------------------------------------------------------------

@pytest.mark.parametrize("name,mm", [
    # ISO 216:2007, A series
    ("A4", (210, 297)), ("a3", (297, 420)), ("A2", (420, 594)),
    # ANSI/ASME Y14.1 and the North American sizes: Letter 8.5 x 11 in, Legal 8.5 x 14 in, Tabloid (ANSI B) 11 x 17 in
    ("Letter", (215.9, 279.4)), ("legal", (215.9, 355.6)), ("Tabloid", (279.4, 431.8)),
    # custom sizes, as written
    ("600x900mm", (600, 900)), ("24x36in", (609.6, 914.4)), ("60cmx90cm", (600, 900)), ("90 x 60 cm", (900, 600)),
])
def test_paper_sizes_are_the_standards(name, mm):
    paper, named = parse_paper(name)
    assert (paper.width_m * 1000, paper.height_m * 1000) == pytest.approx(mm, abs=1e-9)
    assert named == (not name[0].isdigit())


def _pdf_pages(pdf: bytes):
    doc = pdfium.PdfDocument(pdf)
    return doc, [doc[i] for i in range(len(doc))]


def _page_size_mm(page) -> tuple[float, float]:
    w, h = page.get_size()
    return w * MM_PER_PT, h * MM_PER_PT


def _render(page, dpi: float) -> np.ndarray:
    img = page.render(scale=dpi / 72, grayscale=True).to_numpy()
    return (img[..., 0] if img.ndim == 3 else img).astype(float) / 255


def _objects_mm(page, height_mm: float):
    """(type, x0, y0, x1, y1) of every page object, mm from the top-left corner."""
    out = []
    for obj in page.get_objects():
        left, bottom, right, top = obj.get_bounds()
        out.append((obj.type, left * MM_PER_PT, height_mm - top * MM_PER_PT, right * MM_PER_PT,
                    height_mm - bottom * MM_PER_PT))
    return out


def test_a4_sheet_is_a4_and_everything_lies_inside_the_margins():
    spec = single_tag("tag36h11", 3, 0.15, name="t150")
    sheets = layout_sheets(spec, parse_paper("A4")[0], label=marker_label(spec), scale_bar=True)
    assert len(sheets.sheets) == 1 and sheets.paper.orientation == "portrait"
    doc, (page,) = _pdf_pages(pages_pdf(sheets.pages, title="t"))
    try:
        w, h = _page_size_mm(page)
        assert (w, h) == pytest.approx((210.0, 297.0), abs=1e-3)  # ISO 216 A4, measured in the PDF
        objs = _objects_mm(page, h)
        texts = [o for o in objs if o[0] == pdfium.raw.FPDF_PAGEOBJ_TEXT]
        assert len(texts) == 3  # the scale bar's length and two label lines
        for _, x0, y0, x1, y1 in objs:
            assert 10 - 1e-6 <= x0 and x1 <= w - 10 + 1e-6 and 10 - 1e-6 <= y0 and y1 <= h - 10 + 1e-6
        # the label and scale bar stay clear of the tag, under its lower edge
        for _, x0, y0, x1, y1 in texts:
            assert y0 > sheets.sheets[0].origin_m[1] * 1000 + 75 + 1
    finally:
        doc.close()


def _coverage_edge(line: np.ndarray, ppmm: float, a_mm: float, b_mm: float, first: float) -> float:
    """Where along ``line`` (a rendered row or column) colour ``first`` (0 or 1) gives way to the other, mm.

    The scan from ``a_mm`` to ``b_mm`` must hold one edge, with pure colours at both ends.
    """
    a, b = int(math.floor(a_mm * ppmm)), int(math.ceil(b_mm * ppmm))
    seg = line[a:b]
    assert abs(seg[0] - first) < 0.02 and abs(seg[-1] - (1 - first)) < 0.02, "scan does not cross one edge"
    cover = seg if first == 1 else 1 - seg
    return (a + cover.sum()) / ppmm


def _border_edges(t):
    """The scan lines across tag ``t``'s border, array frame, metres.

    Returns (ring_mid, lo, hi, inner): the border square runs from ``lo`` to ``hi`` along the row (or
    column) through the middle of its first ring of cells, ``ring_mid``; ``inner`` the ring's colour.
    """
    g = family_geometry(t.family)
    cells = tag_cells(t.family, t.id)
    b, n = g.border_start, g.width_at_border
    inner = int(cells[b, b])
    ring = cells[b, b:b + n]
    # the scan below is valid only where the ring is one colour and its neighbours the other (or outside)
    assert (ring == inner).all() and (b == 0 or cells[b, b - 1] == 1 - inner) and (
        b + n == cells.shape[0] or cells[b, b + n] == 1 - inner)
    c = t.cell_m
    x0, y0, _, _ = t.extent_m
    return (b + 0.5) * c, b * c, (b + n) * c, inner, (x0, y0), c


def _measure_tag(img_of, to_common, ppmm, t):
    """The tag's border width and height, and where its border starts across and down, on the sheets, mm.

    ``img_of(x_mm, y_mm)`` gives (image, page offset) of a sheet holding that array point with half a
    cell around it; ``to_common(sheet)`` that sheet's translation into the common frame, mm.
    """
    mid, lo, hi, inner, (x0, y0), c = _border_edges(t)
    outer = 1 - inner
    sizes, starts = [], []
    for axis in (0, 1):
        ends = []
        for at, first in ((lo, outer), (hi, inner)):
            p = [x0 + at, y0 + mid] if axis == 0 else [x0 + mid, y0 + at]
            sheet, img, (ox, oy) = img_of(p[0] * 1000, p[1] * 1000, c * 1000)
            px, py = p[0] * 1000 + ox, p[1] * 1000 + oy  # the page position the layout claims: a place to look
            if axis == 0:
                e = _coverage_edge(img[int(py * ppmm)], ppmm, px - c * 500, px + c * 500, first)
            else:
                e = _coverage_edge(img[:, int(px * ppmm)], ppmm, py - c * 500, py + c * 500, first)
            ends.append(e + to_common(sheet)[axis])
        sizes.append(ends[1] - ends[0])
        starts.append(ends[0])
    return sizes, starts


def _check_single(spec, paper_name: str, dpi: float, **kw):
    paper, named = parse_paper(paper_name)
    sheets = layout_sheets(spec, paper, named=named, label=marker_label(spec), **kw)
    assert len(sheets.sheets) == 1
    (sheet,) = sheets.sheets
    doc, (page,) = _pdf_pages(pages_pdf(sheets.pages, title=spec.name))
    try:
        w_mm, h_mm = _page_size_mm(page)
        assert (w_mm, h_mm) == pytest.approx((sheets.paper.width_m * 1000, sheets.paper.height_m * 1000), abs=1e-3)
        img = _render(page, dpi)
    finally:
        doc.close()
    ppmm = dpi / 25.4
    ox, oy = (v * 1000 for v in sheet.origin_m)
    # centred across the page, exactly: the layout's claimed origin is where the marker's centre should be
    assert ox == pytest.approx(w_mm / 2, abs=1e-4)
    measured = 0
    for t in spec.tags:
        if t.cell_m * 1000 * ppmm < 4:
            continue
        (bw, bh), _ = _measure_tag(lambda x, y, c: (0, img, (ox, oy)), lambda s: (0.0, 0.0), ppmm, t)
        want = t.size_at_border_m * 1000
        assert bw == pytest.approx(want, abs=TOL_MM) and bh == pytest.approx(want, abs=TOL_MM), (t.id, bw, bh, want)
        measured += 1
    return measured, sheets


@pytest.mark.parametrize("case", ["tag36h11_A4", "recursive48h12_Letter", "charuco_A4_4mm", "41h12_custom"])
def test_single_sheet_prints_the_tag_at_its_spec_size(case):
    if case == "tag36h11_A4":
        spec, paper, kw = single_tag("tag36h11", 3, 0.15, name="t"), "A4", {}
    elif case == "recursive48h12_Letter":
        spec, paper, kw = recursive_array("tagCustom48h12", [0, 1, 2], 0.18, name="r"), "Letter", {"scale_bar": True}
    elif case == "charuco_A4_4mm":
        # the thesis's 8 x 5 calibration board (scenarios/markers/make_ready.py): 288.75 mm across fits A4
        # landscape inside 4 mm margins, not inside the 10 mm default
        spec = charuco_board("DICT_4X4_50", 8, 5, 0.035, 0.02625, margin_m=0.004375, name="ch")
        paper, kw = "A4", {"margin_m": 0.004}
    else:
        spec, paper, kw = single_tag("tagStandard41h12", 9, 0.1, name="s", quiet_zone_m=0.01), "160x170mm", {}
    measured, sheets = _check_single(spec, paper, 400, **kw)
    assert measured >= min(len(spec.tags), 2)
    if case == "charuco_A4_4mm":
        assert sheets.paper.orientation == "landscape"
        assert len(layout_sheets(spec, parse_paper("A4")[0]).sheets) == 2  # 10 mm margins: tiled


def _find_crosses(img: np.ndarray, ppmm: float) -> np.ndarray:
    """Centres (x, y), mm, of the registration crosses on a rendered sheet: ring-and-cross marks about
    6 mm across and mostly empty, each centre its ink's centroid."""
    import cv2

    dark = (img < 0.5).astype(np.uint8)
    n, _, stats, _ = cv2.connectedComponentsWithStats(dark, connectivity=8)
    out = []
    for i in range(1, n):
        x, y, w, h, area = stats[i]
        if not (5.5 <= w / ppmm <= 7 and 5.5 <= h / ppmm <= 7 and area < 0.3 * w * h):
            continue
        win = 1 - img[y - 2:y + h + 2, x - 2:x + w + 2]
        yy, xx = np.mgrid[y - 2:y + h + 2, x - 2:x + w + 2]
        # pixel (i, j) covers [j, j + 1) x [i, i + 1) in pixel units: its centre is at +0.5
        out.append(((xx + 0.5) * win).sum() / win.sum() / ppmm)
        out[-1] = (out[-1], ((yy + 0.5) * win).sum() / win.sum() / ppmm)
    return np.array(out)


def test_tiled_thesis_array_reassembles_to_its_spec_size_by_the_registration_marks():
    # the thesis's 24-inch array (609.6 mm) on A3: 2 rows x 3 columns, portrait on the tie
    spec = recursive_array("tagCustom48h12", [0, 1, 2, 3], 0.6096, name="thesis")
    sheets = layout_sheets(spec, parse_paper("A3")[0], label=marker_label(spec), scale_bar=True)
    assert (sheets.rows, sheets.cols, sheets.paper.orientation) == (2, 3, "portrait")
    dpi = 300
    ppmm = dpi / 25.4
    doc, pages = _pdf_pages(pages_pdf(sheets.pages, title="thesis"))
    try:
        assert len(pages) == 7  # six sheets, then the assembly map
        for page in pages:
            assert _page_size_mm(page) == pytest.approx((297.0, 420.0), abs=1e-3)
        imgs = {(s.row, s.col): _render(pages[k], dpi) for k, s in enumerate(sheets.sheets)}
        for k, s in enumerate(sheets.sheets):  # nothing in the margins, the label under the marks' band
            objs = _objects_mm(pages[k], 420.0)
            for _, x0, y0, x1, y1 in objs:
                assert 10 - 1e-6 <= x0 and x1 <= 287 + 1e-6 and 10 - 1e-6 <= y0 and y1 <= 410 + 1e-6
            bottom_of_band = (s.window_m[3] + s.origin_m[1] + BAND_M) * 1000
            assert all(y0 > bottom_of_band for t, x0, y0, x1, y1 in objs if t == pdfium.raw.FPDF_PAGEOBJ_TEXT)
    finally:
        doc.close()
    by_place = {(s.row, s.col): s for s in sheets.sheets}
    crosses = {rc: _find_crosses(img, ppmm) for rc, img in imgs.items()}
    # every seam has a cross at each end, on both of its sheets: 7 seams (4 vertical, 3 horizontal) x 2 x 2
    assert sum(len(c) for c in crosses.values()) == 28

    def registration(a, b):
        """Translation from sheet b's page to sheet a's, mm, from the crosses they share."""
        expect = np.subtract(by_place[a].origin_m, by_place[b].origin_m) * 1000
        d = crosses[a][:, None, :] - crosses[b][None, :, :] - expect  # pairs the layout says coincide
        ia, ib = np.nonzero(np.linalg.norm(d, axis=2) < 2.0)
        assert len(ia) == 2, (a, b)
        return (crosses[a][ia] - crosses[b][ib]).mean(axis=0)

    to_common = {(0, 0): np.zeros(2)}
    for r in range(sheets.rows):
        if r:
            to_common[(r, 0)] = to_common[(r - 1, 0)] + registration((r - 1, 0), (r, 0))
        for c in range(1, sheets.cols):
            to_common[(r, c)] = to_common[(r, c - 1)] + registration((r, c - 1), (r, c))

    def img_of(x_mm, y_mm, cell_mm):
        for rc, s in by_place.items():
            wx0, wy0, wx1, wy1 = (v * 1000 for v in s.window_m)
            if wx0 + cell_mm / 2 <= x_mm <= wx1 - cell_mm / 2 and wy0 + cell_mm / 2 <= y_mm <= wy1 - cell_mm / 2:
                return rc, imgs[rc], tuple(v * 1000 for v in s.origin_m)
        raise AssertionError(f"no sheet holds {x_mm}, {y_mm}")

    starts = []
    for t in spec.tags[:3]:  # the innermost's cells are 2.9 px at 300 dpi
        (bw, bh), start = _measure_tag(img_of, lambda rc: to_common[rc], ppmm, t)
        want = t.size_at_border_m * 1000
        assert bw == pytest.approx(want, abs=TOL_MM) and bh == pytest.approx(want, abs=TOL_MM), (t.level, bw, bh)
        starts.append(start)
    # and in place: the nested tags (printed on the middle sheets) sit where the spec puts them in the outer tag
    for t, start in zip(spec.tags[1:3], starts[1:]):
        want = (t.corners_m[:, :2].min(axis=0) - spec.tags[0].corners_m[:, :2].min(axis=0)) * 1000
        assert np.subtract(start, starts[0]) == pytest.approx(want, abs=TOL_MM), t.level
    # the outer tag's border lies on sheets 1 and 3 across, on rows 1 and 2 down: measured through the seams
    mid, lo, hi, *_ = _border_edges(spec.tags[0])
    assert (img_of(-304.8 + lo * 1000, -200, 30)[0], img_of(-304.8 + hi * 1000, -200, 30)[0]) == ((0, 0), (0, 2))


def test_tiles_overlap_by_the_overlap_and_cover_the_marker():
    spec = recursive_array("tagCustom48h12", [0, 1], 0.6096, name="big")
    for paper, overlap in (("Letter", 0.010), ("Tabloid", 0.015), ("A4", 0.0)):
        s = layout_sheets(spec, parse_paper(paper)[0], overlap_m=overlap, label=["x"])
        xs = sorted({sh.window_m[0] for sh in s.sheets})
        widths = {round(sh.window_m[2] - sh.window_m[0], 12) for sh in s.sheets}
        assert len(widths) == 1 and s.cols == len(xs) and s.rows * s.cols == len(s.sheets) > 1
        w = widths.pop()
        assert xs[0] == pytest.approx(-0.3048) and xs[-1] + w == pytest.approx(0.3048)
        assert np.diff(xs) == pytest.approx(w - overlap)
        # each window fits its sheet inside the margins and the marks' band
        assert w <= s.paper.width_m - 2 * (0.010 + BAND_M) + 1e-12
        # fewer columns could not cover the marker with this overlap
        assert (s.cols - 1) * (s.paper.width_m - 2 * (0.010 + BAND_M)) - (s.cols - 2) * overlap < 0.6096


def test_label_states_the_marker_not_the_page():
    spec = recursive_array("tagCustom48h12", [0, 1, 2, 3], 0.6096, name="thesis")
    lines = marker_label(spec)
    assert lines[0] == "thesis: tagCustom48h12 ids 0,1,2,3"
    # outer tag: 6 of 10 cells at the border, 24 in total; the innermost 1/125 of that
    assert "outer tag 365.76 mm at border, 609.6 mm total" in lines[1]
    assert "innermost 2.93 mm at border" in lines[1] and "marker 609.6 x 609.6 mm" in lines[1]
    ch = charuco_board("DICT_4X4_50", 8, 5, 0.035, 0.02625, margin_m=0.004375, name="ch")
    assert marker_label(ch)[1] == "each tag 26.25 mm at border, 26.25 mm total; squares 35 mm; marker 288.75 x 183.75 mm"
    # the text on the tiled sheets says which sheet it is
    sheets = layout_sheets(spec, parse_paper("A3")[0], label=lines)
    svg = page_svg(sheets.sheets[1].page, title="x")
    assert "sheet 2 of 6: row 1 of 2, column 2 of 3" in svg and "660.4" not in svg


def test_sheet_png_matches_the_pdf_and_records_its_dpi():
    spec = single_tag("tag36h11", 3, 0.1, name="t")
    sheets = layout_sheets(spec, parse_paper("A5")[0], label=["t"])
    dpi = 150
    png = page_png_image(sheets.sheets[0].page, dpi)
    assert png.shape == (math.ceil(210 / 25.4 * dpi), math.ceil(148 / 25.4 * dpi))
    doc, (page,) = _pdf_pages(pages_pdf(sheets.pages, title="t"))
    try:
        pdf = _render(page, dpi)
    finally:
        doc.close()
    ppmm = dpi / 25.4
    ox, oy = (v * 1000 for v in sheets.sheets[0].origin_m)
    cells = tag_cells("tag36h11", 3)
    cell = 10.0
    for r in range(10):
        for c in range(10):
            u = int((ox - 50 + (c + 0.5) * cell) * ppmm)
            v = int((oy - 50 + (r + 0.5) * cell) * ppmm)
            assert (png[v, u] > 127) == (pdf[v, u] > 0.5) == bool(cells[r, c])


def test_layout_refuses_bad_sizes():
    spec = single_tag("tag36h11", 3, 0.15, name="t")
    a4 = parse_paper("A4")[0]
    with pytest.raises(DeckmarkError, match="field 'margin'.*no printable area"):
        layout_sheets(spec, a4, margin_m=0.2)
    with pytest.raises(DeckmarkError, match="field 'overlap'"):
        layout_sheets(spec, a4, overlap_m=-0.001)
    with pytest.raises(DeckmarkError, match="leaves 174 mm for a tile, no more than the 180 mm overlap"):
        layout_sheets(single_tag("tag36h11", 3, 1.0), a4, overlap_m=0.18)
    with pytest.raises(DeckmarkError, match="field 'label'"):
        layout_sheets(spec, a4, label=["two\nlines"])


def test_print_job_files_one_pdf_and_a_page_each(tmp_path, capsys):
    import xml.etree.ElementTree as ET

    from deckmark.cli import main

    assert main(["markers", "array", "recursive", "--family", "tagCustom48h12", "--ids", "0-1", "--size", "24in",
                 "--paper", "Tabloid", "--dpi", "20", "-o", str(tmp_path / "big")]) == 0
    out = capsys.readouterr().out
    # 609.6 mm over 243.4 mm windows (279.4 less margins and bands) with 10 mm overlaps: 3 across, 2 down
    assert "on 6 sheets (2 rows x 3 columns" in out and "Tabloid portrait (279.4 x 431.8 mm)" in out
    names = sorted(p.name for p in tmp_path.iterdir())
    pages = [f"r{r}c{c}" for r in (1, 2) for c in (1, 2, 3)] + ["assembly"]
    assert names == sorted(["big.pdf", "big.array.json"] + [f"big.{p}.{e}" for p in pages for e in ("svg", "png")])
    doc, pdf_pages = _pdf_pages((tmp_path / "big.pdf").read_bytes())
    try:
        assert len(pdf_pages) == 7
        assert all(_page_size_mm(p) == pytest.approx((279.4, 431.8), abs=1e-3) for p in pdf_pages)
    finally:
        doc.close()
    for p in pages:
        root = ET.parse(tmp_path / f"big.{p}.svg").getroot()
        assert (root.get("width"), root.get("height")) == ("279.4mm", "431.8mm")
    # one sheet: NAME.svg/.pdf/.png, the page the paper
    assert main(["markers", "tag", "tag36h11", "1", "--size", "5cm", "--paper", "A5", "--format", "svg,pdf",
                 "-o", str(tmp_path / "small")]) == 0
    root = ET.parse(tmp_path / "small.svg").getroot()
    assert (root.get("width"), root.get("height")) == ("148mm", "210mm")
    assert (tmp_path / "small.pdf").exists() and not (tmp_path / "small.png").exists()


def test_a_long_label_shrinks_to_stay_inside_the_margins():
    # 'W' is Helvetica's widest capital (0.944 em): 80 of them at 3.5 mm would run 264 mm, past A5's 128 mm
    spec = single_tag("tag36h11", 3, 0.05, name="t")
    label = ["W" * 80, "m" * 60 + " 50 mm at border"]
    sheets = layout_sheets(spec, parse_paper("A5")[0], label=label, scale_bar=True)
    doc, (page,) = _pdf_pages(pages_pdf(sheets.pages, title="t"))
    try:
        w, h = _page_size_mm(page)
        texts = [o for o in _objects_mm(page, h) if o[0] == pdfium.raw.FPDF_PAGEOBJ_TEXT]
        assert len(texts) == 3
        assert max(x1 for _, x0, y0, x1, y1 in texts) > w - 10 - 2  # the long lines use the room they have
        for _, x0, y0, x1, y1 in texts:
            assert 10 - 1e-6 <= x0 and x1 <= w - 10 + 1e-6 and y1 <= h - 10 + 1e-6
    finally:
        doc.close()
    png = page_png_image(sheets.sheets[0].page, 200)
    m = int(10 / 25.4 * 200)
    assert png[:m].min() == png[-m:].min() == png[:, :m].min() == png[:, -m:].min() == 255  # margins blank
    assert png[m:-m, m:-m].min() == 0
