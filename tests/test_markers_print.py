"""Print output (SVG, PDF, PNG) at an exact physical size, textures, and the markers CLI."""

from __future__ import annotations

import re
import struct
import zlib
from pathlib import Path

import numpy as np
import pypdfium2 as pdfium
import pytest

from deckmark.cli import main
from deckmark.errors import DeckmarkError
from deckmark.markers.boards import charuco_board, grid_array, single_tag
from deckmark.markers.draw import tag_cells
from deckmark.markers.printout import array_pdf, array_png, array_png_image, array_svg, vector_rects
from deckmark.markers.recursive import recursive_array
from deckmark.markers.spec import load_array_spec
from deckmark.markers.texture import array_texture, array_texture_at, array_to_pixels, rasterize

READY = Path(__file__).resolve().parents[1] / "scenarios" / "markers"
PT_PER_MM = 72 / 25.4


def _pdf_raster(pdf: bytes, dpi: float) -> np.ndarray:
    doc = pdfium.PdfDocument(pdf)
    try:
        img = doc[0].render(scale=dpi / 72, grayscale=True).to_numpy()
    finally:
        doc.close()
    return img[..., 0] if img.ndim == 3 else img


def _pdf_size_mm(pdf: bytes) -> tuple[float, float]:
    doc = pdfium.PdfDocument(pdf)
    try:
        w, h = doc[0].get_size()
    finally:
        doc.close()
    return w / PT_PER_MM, h / PT_PER_MM


def _svg_size_mm(svg: str) -> tuple[float, float]:
    w = re.search(r'<svg[^>]*\swidth="([\d.]+)mm"', svg).group(1)
    h = re.search(r'<svg[^>]*\sheight="([\d.]+)mm"', svg).group(1)
    return float(w), float(h)


def _specs():
    return [recursive_array("tagCustom48h12", [0, 1, 2], 0.6096, name="r48"),
            recursive_array("tagCustom24h13", [0, 1], 0.2, name="r24"),
            charuco_board("DICT_4X4_50", 8, 5, 0.035, 0.02625, margin_m=0.004375, name="ch"),
            grid_array("tag36h11", [0, 1, 2, 3], 2, 2, 0.05, 0.01, margin_m=0.005, name="g")]


@pytest.mark.parametrize("spec", _specs(), ids=lambda s: s.name)
def test_vector_files_have_the_physical_size(spec):
    w_mm, h_mm = spec.width_m * 1000, spec.height_m * 1000
    assert _svg_size_mm(array_svg(spec)) == pytest.approx((w_mm, h_mm), abs=1e-4)
    assert _pdf_size_mm(array_pdf(spec)) == pytest.approx((w_mm, h_mm), abs=1e-3)


def _cell_centres(spec):
    """(x, y, value, cell_m) of every printed cell's centre, array frame: tags and ChArUco squares."""
    out = []
    for t in spec.tags:
        cells = tag_cells(t.family, t.id)
        n = cells.shape[0]
        x0, y0, _, _ = t.extent_m
        cell = t.total_size_m / n
        r, c = np.nonzero(cells >= 0)
        # a parent's cell may be covered by its child only inside the hole, which is empty (-1)
        out.append(np.stack([x0 + (c + 0.5) * cell, y0 + (r + 0.5) * cell, cells[r, c] * 255.0,
                             np.full(len(r), cell)], axis=1))
    b = spec.board or {}
    if b.get("type") == "charuco":
        ox, oy = b["chessboard_origin_m"]
        sq = b["square_length_m"]
        black = {tuple(v) for v in b["black_squares"]}
        for c, r in black:
            out.append(np.array([[ox + (c + 0.5) * sq, oy + (r + 0.5) * sq, 0.0, sq]]))
    return np.concatenate(out)


@pytest.mark.parametrize("spec", _specs(), ids=lambda s: s.name)
def test_pdf_rasterized_matches_png_cell_for_cell(spec):
    dpi = 3 / (min(t.cell_m for t in spec.tags) / 0.0254)  # the finest cells 3 pixels wide
    dpi = min(max(dpi, 72.0), 600.0)
    png = array_png_image(spec, dpi)
    pdf = _pdf_raster(array_pdf(spec), dpi)
    assert pdf.shape == png.shape
    px_per_m = dpi / 0.0254
    pts = _cell_centres(spec)
    # cells at least 3 px wide (the finest level of r48 is smaller at the clamped dpi)
    pts = pts[pts[:, 3] * px_per_m >= 3]
    assert len(pts) > 50
    u = np.floor((pts[:, 0] + spec.width_m / 2) * px_per_m).astype(int)
    v = np.floor((pts[:, 1] + spec.height_m / 2) * px_per_m).astype(int)
    keep = slice(None)
    assert np.array_equal(png[v[keep], u[keep]] > 127, pts[keep, 2] > 127)
    assert np.array_equal(pdf[v[keep], u[keep]] > 127, pts[keep, 2] > 127)


def test_pdf_has_no_hairline_gaps():
    # At a resolution where cell edges fall between pixel edges, every pixel whose whole footprint
    # lies inside black cells must come out black: one path per colour leaves no seam between
    # neighbouring runs, and the rectangles' coordinates leave no gap between rows.
    spec = recursive_array("tagCustom48h12", [0, 1], 0.2, name="h")
    dpi = 61.3
    pdf = _pdf_raster(array_pdf(spec), dpi)
    point = array_png_image(spec, dpi)
    black = point == 0
    inner = black.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            inner &= np.roll(np.roll(black, dy, axis=0), dx, axis=1)
    inner[[0, -1], :] = False
    inner[:, [0, -1]] = False
    assert inner.sum() > 100
    assert pdf[inner].max() == 0

    # the same rectangles 0.1 pt short of their neighbours show the gap, so the check above can fail
    white, blk = vector_rects(spec)
    H = spec.height_m * 72 / 0.0254
    ops = "1 g 0 0 {0:.4f} {0:.4f} re f\n0 g\n".format(H)
    ops += "".join(f"{x * 72 / 0.0254:.4f} {H - (y + h) * 72 / 0.0254:.4f} {w * 72 / 0.0254:.4f} "
                   f"{h * 72 / 0.0254 - 0.1:.4f} re\n" for x, y, w, h in blk) + "f\n"
    seamy = _pdf_raster(_minimal_pdf(ops, H, H), dpi)
    assert seamy[inner].max() > 0


def _minimal_pdf(content: str, w_pt: float, h_pt: float) -> bytes:
    stream = content.encode()
    objs = [b"<< /Type /Catalog /Pages 2 0 R >>", b"<< /Type /Pages /Kids [3 0 R] /Count 1 >>",
            f"<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {w_pt:.4f} {h_pt:.4f}] /Contents 4 0 R >>".encode(),
            f"<< /Length {len(stream)} >>\nstream\n".encode() + stream + b"\nendstream"]
    out = bytearray(b"%PDF-1.4\n")
    offs = []
    for i, o in enumerate(objs, 1):
        offs.append(len(out))
        out += f"{i} 0 obj\n".encode() + o + b"\nendobj\n"
    x = len(out)
    out += f"xref\n0 {len(objs) + 1}\n0000000000 65535 f \n".encode()
    out += b"".join(f"{o:010d} 00000 n \n".encode() for o in offs)
    out += f"trailer\n<< /Size {len(objs) + 1} /Root 1 0 R >>\nstartxref\n{x}\n%%EOF\n".encode()
    return bytes(out)


def _png_chunks(data: bytes) -> dict[bytes, bytes]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    out, i = {}, 8
    while i < len(data):
        (n,) = struct.unpack(">I", data[i:i + 4])
        tag = data[i + 4:i + 8]
        body = data[i + 8:i + 8 + n]
        assert struct.unpack(">I", data[i + 8 + n:i + 12 + n])[0] == zlib.crc32(tag + body) & 0xFFFFFFFF
        out[tag] = out.get(tag, b"") + body
        i += 12 + n
    return out


def test_png_size_and_dpi_read_back():
    import cv2

    spec = single_tag("tag36h11", 7, 0.1016, name="t")  # 4 in
    data = array_png(spec, 150)
    chunks = _png_chunks(data)
    w, h = struct.unpack(">II", chunks[b"IHDR"][:8])
    assert (w, h) == (600, 600)
    ppm_x, ppm_y, unit = struct.unpack(">IIB", chunks[b"pHYs"])
    assert unit == 1 and ppm_x == ppm_y == round(150 / 0.0254)
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(img, array_png_image(spec, 150))
    # 600 px over 10 cells: exact 60-pixel cells
    assert np.array_equal(img[30::60, 30::60] > 127, tag_cells("tag36h11", 7) == 1)


def test_vector_output_leaves_empty_cells_transparent_and_merges_runs():
    spec = single_tag("tagCustom48h12", 0, 0.1, name="one")
    svg = array_svg(spec)
    assert svg.count("<path") == 2  # one white path, one black path
    # no rectangle of either colour reaches into the hole
    white, black = vector_rects(spec)
    cells = tag_cells("tagCustom48h12", 0)
    runs_black = sum(1 for row in cells for i, v in enumerate(row) if v == 0 and (i == 0 or row[i - 1] != 0))
    assert len(black) == runs_black
    hole = (0.04, 0.04, 0.06, 0.06)  # cells 4..5 of 10, metres from the corner
    for x, y, w, h in white + black:
        assert x + w <= hole[0] + 1e-12 or x >= hole[2] - 1e-12 or y + h <= hole[1] + 1e-12 or y >= hole[3] - 1e-12
    # the white path covers every printed cell: its area is the tag minus the hole
    assert sum(w * h for x, y, w, h in white) == pytest.approx(0.1 ** 2 - 0.02 ** 2)


def test_texture_is_exact_to_cell_edges_and_maps_to_metres():
    spec = recursive_array("tagCustom48h12", [0, 1, 2], 0.6096)
    tex, A = array_texture(spec, 2)
    assert tex.shape == (500, 500)  # 10 * 5 * 5 finest cells, 2 px each
    # pixel centres map to metres; the corners of every tag land on pixel edges
    assert np.allclose(A @ [0, 0, 1], [-0.6096 / 2 + 0.6096 / 1000, -0.6096 / 2 + 0.6096 / 1000, 1])
    for t in spec.tags:
        uv = array_to_pixels(A, t.corners_m)
        assert np.allclose(uv + 0.5, np.round(uv + 0.5), atol=1e-9)
        cells = tag_cells(t.family, t.id)
        k = int(round(t.cell_m / (0.6096 / 500)))
        u0, v0 = np.round(array_to_pixels(A, [[t.extent_m[0], t.extent_m[1]]])[0] + 0.5).astype(int)
        block = tex[v0:v0 + k * cells.shape[0], u0:u0 + k * cells.shape[0]]
        up = np.repeat(np.repeat(cells, k, 0), k, 1)
        printed = up >= 0
        assert np.array_equal(block[printed], np.where(up[printed] == 1, 255, 0))
    # the innermost hole takes fill_empty
    tex7, _ = array_texture(spec, 1, fill_empty=7)
    assert (tex7 == 7).sum() == 2 * 2
    # a board whose squares are not whole cells needs array_texture_at
    odd = charuco_board("DICT_4X4_50", 4, 4, 0.031, 0.02)
    with pytest.raises(DeckmarkError, match="array_texture_at"):
        array_texture(odd, 2)
    img, A2 = array_texture_at(odd, 4000.0)
    assert img.shape == (496, 496)
    assert np.allclose(A2 @ [495.5, 495.5, 1], [0.062, 0.062, 1])


def test_window_raster_matches_full_raster():
    spec = recursive_array("tagCustom48h12", [0, 1], 0.3)
    full, A = rasterize(spec, 1000.0)
    win, Aw = rasterize(spec, 1000.0, window_m=(-0.05, -0.02, 0.1, 0.1))
    u0, v0 = np.round(array_to_pixels(A, [[-0.05, -0.02]])[0] + 0.5).astype(int)
    assert np.array_equal(win, full[v0:v0 + win.shape[0], u0:u0 + win.shape[1]])


# --- the command line -------------------------------------------------------------------------

def _run(args, capsys):
    rc = main(args)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_writes_print_files_and_spec(tmp_path, capsys):
    stem = tmp_path / "thesis"
    rc, out, _ = _run(["markers", "array", "recursive", "--family", "tagCustom48h12", "--ids", "0-3",
                       "--size", "24in", "-o", str(stem), "--dpi", "50", "--label", "auto", "--scale-bar"], capsys)
    assert rc == 0
    for ext in ("svg", "pdf", "png"):
        assert (tmp_path / f"thesis.{ext}").stat().st_size > 0
    spec = load_array_spec(tmp_path / "thesis.array.json")
    assert spec.name == "thesis" and [t.id for t in spec.tags] == [0, 1, 2, 3]
    assert spec.tags[0].total_size_m == pytest.approx(0.6096)
    rc, out, _ = _run(["markers", "show", str(tmp_path / "thesis.array.json")], capsys)
    assert rc == 0 and "tagCustom48h12" in out and "365.7600" in out  # 14.4 in at the border
    rc, out, _ = _run(["markers", "tag", "tag36h11", "5", "--size-at-border", "80mm", "-o", str(tmp_path / "t"),
                       "--format", "svg"], capsys)
    assert rc == 0
    assert load_array_spec(tmp_path / "t.array.json").tags[0].size_at_border_m == pytest.approx(0.08)
    rc, out, _ = _run(["markers", "array", "charuco", "--dictionary", "DICT_4X4_50", "--squares", "8x5",
                       "--square-length", "35mm", "--marker-length", "26.25mm", "-o", str(tmp_path / "c"),
                       "--format", "pdf"], capsys)
    assert rc == 0 and len(load_array_spec(tmp_path / "c.array.json").tags) == 20
    rc, out, _ = _run(["markers", "texture", str(tmp_path / "c.array.json"), "--px-per-cell", "2",
                       "-o", str(tmp_path / "c_tex.png")], capsys)
    assert rc == 0 and (tmp_path / "c_tex.json").exists()


@pytest.mark.parametrize("args,words", [
    (["markers", "tag", "tag36h11", "587", "--size", "10cm"], "id 587 is not in tag36h11 (ids 0 to 586)"),
    (["markers", "tag", "tag36h11", "5", "--size", "10"], "expected a length with a unit"),
    (["markers", "tag", "tag36h11", "5", "--size", "0mm"], "expected a positive length"),
    (["markers", "tag", "tag36h11", "5", "--size", "-3cm"], "expected a positive length"),
    (["markers", "tag", "tag36h11", "5", "--size", "3 furlongs"], "unit"),
    (["markers", "array", "recursive", "--family", "tag36h11", "--ids", "0,1", "--size", "24in"],
     "cannot host a nested tag"),
    (["markers", "array", "recursive", "--family", "tagCustom24h13", "--ids", "0-2", "--size", "24in"],
     "at most 2 levels"),
    (["markers", "array", "recursive", "--family", "tagCustom48h12", "--ids", "3-1", "--size", "24in"],
     "field '--ids': range '3-1' runs backwards"),
    (["markers", "array", "hexagonal", "--size", "1m"], "unknown board type 'hexagonal'"),
    (["markers", "array", "charuco", "--dictionary", "DICT_NOPE", "--squares", "8x5", "--square-length", "35mm",
      "--marker-length", "26mm"], "unknown OpenCV ArUco dictionary"),
    (["markers", "tag", "tag36h11", "5", "--size", "10cm", "--format", "jpg"], "unknown print format"),
    (["markers", "tag", "tag36h11", "5", "--size", "10cm", "--dpi", "0"], "field '--dpi': expected a positive DPI"),
    # the PNG raster follows from --dpi, so its size limit names --dpi (the 100 mm tag, 7.5 mm for crop marks
    # and 10 mm margins on each side: 135 mm)
    (["markers", "tag", "tag36h11", "5", "--size", "10cm", "--dpi", "1e9"], "field '--dpi': a 5314960630 x"),
    (["markers", "tag", "tag36h11", "5", "--size", "10cm", "--paper", "B5"], "field '--paper': unknown paper 'B5'"),
    (["markers", "tag", "tag36h11", "5", "--size", "10cm", "--paper", "A4x"], "expected one of A0, A1"),
    (["markers", "tag", "tag36h11", "5", "--size", "10cm", "--paper", "200x300"], "field '--paper': unknown paper '200x300'"),
    (["markers", "tag", "tag36h11", "5", "--size", "10cm", "--paper", "0x300mm"], "field '--paper': expected a positive"),
    (["markers", "tag", "tag36h11", "5", "--size", "10cm", "--paper", "A4", "--page-margin", "105mm"],
     "field '--page-margin': a margin of 105 mm leaves no printable area on a 210 x 297 mm sheet"),
    # a marker that must be tiled, on a sheet whose margins leave no more than the overlap
    (["markers", "tag", "tag36h11", "5", "--size", "1m", "--paper", "A4", "--page-margin", "95mm"],
     "field '--page-margin': a 210 x 297 mm sheet with 95 mm margins leaves 4 mm for a tile"),
    (["markers", "tag", "tag36h11", "5", "--size", "10cm", "--page-margin", "-1mm"], "field '--page-margin'"),
    (["markers", "tag", "tag36h11", "5", "--size", "10cm", "--overlap", "5"], "field '--overlap': expected a length"),
    (["markers", "tag", "tag36h11", "5", "--size", "10cm", "--label", "caf\u00e9"], "field '--label': expected a label"),
    (["markers", "tag", "tag36h11", "5", "--size", "10cm", "--orientation", "sideways"], "sideways"),
])
def test_cli_bad_input_one_line_nothing_written(tmp_path, capsys, args, words):
    target = tmp_path / "out"
    rc, out, err = _run(args + ["-o", str(target)], capsys)
    assert rc == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args,words", [
    (["--px-per-cell", "0", "-o", "t.png"], "command line, field '--px-per-cell': expected a whole number"),
    (["--px-per-m", "1e9", "-o", "t.png"], "command line, field '--px-per-m': a 609600000 x 609600000"),
    (["--px-per-cell", "2", "-o", "t.jpg"], "command line, field '-o': expected a .png file name"),
])
def test_cli_texture_bad_input_names_the_option(tmp_path, capsys, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    rc, _, err = _run(["markers", "texture", str(READY / "thesis_48h12_24in.array.json")] + args, capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and words in err, err
    assert list(tmp_path.iterdir()) == []


def test_cli_show_bad_spec_names_file(tmp_path, capsys):
    p = tmp_path / "bad.array.json"
    p.write_text('{"name": "bad", "kind": "recursive", "width_m": 1, "height_m": 1, "tags": "none"}')
    rc, _, err = _run(["markers", "show", str(p)], capsys)
    assert rc == 2 and str(p) in err and "field 'tags'" in err and len(err.strip().splitlines()) == 1


def test_ready_files_equal_what_the_script_builds(tmp_path):
    import runpy

    mod = runpy.run_path(str(READY / "make_ready.py"))
    names = set()
    for spec in mod["ready_specs"]():
        names.add(spec.name)
        committed = load_array_spec(READY / f"{spec.name}.array.json")
        assert committed.to_dict() == spec.to_dict()
        assert (READY / f"{spec.name}.svg").read_text() == array_svg(spec)
    assert names == {p.name[: -len(".array.json")] for p in READY.glob("*.array.json")}
    assert {"thesis_48h12_24in", "thesis_24h13_24in", "tag36h11_24in", "tagStandard41h12_24in",
            "aruco_grid_4x4_24in", "charuco_8x8_24in"} <= names
    # like for like: the 24-inch arrays have the same outer size
    for n in names - {"thesis_charuco_8x5_a4"}:
        s = load_array_spec(READY / f"{n}.array.json")
        assert (s.width_m, s.height_m) == pytest.approx((0.6096, 0.6096))


def test_supersampled_texture_averages_cells():
    spec = recursive_array("tagCustom48h12", [0, 1, 2, 3], 0.6096)
    exact, _ = array_texture(spec, 1)  # 1250 px, one per finest cell
    # 250 px across: 5 x 5 finest cells per pixel; 5 samples a side hit each cell centre once
    coarse, A = array_texture_at(spec, 250 / 0.6096, samples=5)
    assert coarse.shape == (250, 250)
    want = exact.reshape(250, 5, 250, 5).astype(float).mean(axis=(1, 3))
    assert np.abs(coarse - want).max() <= 0.5 + 1e-9
    point, _ = array_texture_at(spec, 250 / 0.6096)
    assert set(np.unique(point)) <= {0, 255} and len(np.unique(coarse)) > 2
    with pytest.raises(DeckmarkError, match="samples"):
        array_texture_at(spec, 100.0, samples=0)
