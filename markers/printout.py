"""Print output at an exact physical size: SVG and PDF as vectors, PNG at a chosen DPI.

Vector output draws one rectangle per horizontal run of same-coloured cells, and all the
rectangles of one colour as a single filled path (nonzero winding): a rasterizer then computes
the coverage of the whole shape at once, so neighbouring cells never show hairline gaps. The
white path holds every printed cell of every tag (and the whole sheet where the spec has a
white background); the black path is drawn over it. Empty (``x``) cells that no nested tag
fills are left out of both, so they stay transparent.

``array_svg``, ``array_pdf`` and ``array_png`` give the bare array (the page is the array);
``page_svg``, ``pages_pdf`` and ``page_png_image`` write the pages of ``sheets`` (the marker on
paper with margins, marks and label, tiled where it is large), and ``write_sheet_files`` writes
a whole print job. ``png_dpi`` reads a PNG's resolution back.
"""

from __future__ import annotations

import math
import struct
import zlib
from pathlib import Path

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.store import atomic_write_bytes
from deckmark.units import INCH_M

from .pages import Fill, Lines, Page, Ring, Text, marker_fills, vector_rects
from .spec import ArraySpec
from .texture import rasterize

PT_PER_M = 72.0 / INCH_M
FORMATS = ("svg", "pdf", "png")


def _mm(v: float) -> str:
    return f"{v * 1000:.5f}".rstrip("0").rstrip(".") or "0"


def array_svg(spec: ArraySpec) -> str:
    """The bare array as SVG, sized in millimetres (``width="609.6mm"``), one path per colour."""
    white, black = vector_rects(spec)
    w, h = _mm(spec.width_m), _mm(spec.height_m)
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>\n',
        f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{w}mm" height="{h}mm" viewBox="0 0 {w} {h}" '
        '>\n',
        f"<title>{_xml(spec.name)}</title>\n",
        _svg_path(white, "#ffffff"),
        _svg_path(black, "#000000"),
        "</svg>\n",
    ]
    return "".join(out)


def _svg_path(rects, colour: str) -> str:
    d = "".join(f"M{_mm(x)} {_mm(y)}h{_mm(w)}v{_mm(h)}h-{_mm(w)}z" for x, y, w, h in rects)
    return f'<path fill="{colour}" fill-rule="nonzero" d="{d}"/>\n' if rects else ""


def _xml(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def _pdf_text(s: str) -> str:
    s = s.encode("latin-1", "replace").decode("latin-1")
    return s.replace("\\", "\\\\").replace("(", "\\(").replace(")", "\\)")


def _pt(v: float) -> str:
    return f"{v * PT_PER_M:.4f}".rstrip("0").rstrip(".") or "0"


def array_pdf(spec: ArraySpec) -> bytes:
    """The bare array as a one-page vector PDF whose MediaBox is the physical size (points, 1/72 in)."""
    window = (-spec.width_m / 2, -spec.height_m / 2, spec.width_m / 2, spec.height_m / 2)
    page = Page(spec.width_m, spec.height_m, tuple(marker_fills(spec, (spec.width_m / 2, spec.height_m / 2), window)))
    return pages_pdf([page], title=spec.name)


def _pdf_page_content(page) -> str:
    """A page's items as PDF operators (y up from the bottom edge, points)."""
    H = page.height_m
    out = []
    for it in page.items:
        if isinstance(it, Fill):
            body = "\n".join(f"{_pt(x)} {_pt(H - y - h)} {_pt(w)} {_pt(h)} re" for x, y, w, h in it.rects)
            out.append(f"{it.grey / 255:g} g\n{body}\nf\n")
        elif isinstance(it, Lines):
            body = "\n".join(f"{_pt(x0)} {_pt(H - y0)} m {_pt(x1)} {_pt(H - y1)} l" for x0, y0, x1, y1 in it.segments)
            out.append(f"0 G {_pt(it.width_m)} w 0 J\n{body}\nS\n")
        elif isinstance(it, Ring):
            out.append(f"0 G {_pt(it.width_m)} w\n{_pdf_circle(it.cx, H - it.cy, it.r)}S\n")
        elif isinstance(it, Text):
            out.append(f"0 g BT /F1 {_pt(it.size_m)} Tf {_pt(it.x)} {_pt(H - it.y)} Td ({_pdf_text(it.text)}) Tj ET\n")
    return "".join(out)


def _pdf_circle(cx: float, cy: float, r: float) -> str:
    # four cubic Beziers; the control distance 0.5523 r keeps the curve within 0.03 % of a circle
    k = 0.5523 * r
    pts = [(cx + r, cy), (cx, cy + r), (cx - r, cy), (cx, cy - r)]
    ctl = [((cx + r, cy + k), (cx + k, cy + r)), ((cx - k, cy + r), (cx - r, cy + k)),
           ((cx - r, cy - k), (cx - k, cy - r)), ((cx + k, cy - r), (cx + r, cy - k))]
    d = f"{_pt(pts[0][0])} {_pt(pts[0][1])} m\n"
    for i, ((ax, ay), (bx, by)) in enumerate(ctl):
        ex, ey = pts[(i + 1) % 4]
        d += f"{_pt(ax)} {_pt(ay)} {_pt(bx)} {_pt(by)} {_pt(ex)} {_pt(ey)} c\n"
    return d


def pages_pdf(pages, *, title: str) -> bytes:
    """Pages as one vector PDF, each page's MediaBox its physical size (points, 1/72 in)."""
    n = len(pages)
    font = 3 + 2 * n
    objects = [b"<< /Type /Catalog /Pages 2 0 R >>",
               (f"<< /Type /Pages /Kids [{' '.join(f'{3 + 2 * i} 0 R' for i in range(n))}] /Count {n} >>").encode()]
    for i, page in enumerate(pages):
        stream = zlib.compress(_pdf_page_content(page).encode("latin-1"))
        objects.append((f"<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {_pt(page.width_m)} {_pt(page.height_m)}] "
                        f"/Contents {4 + 2 * i} 0 R /Resources << /Font << /F1 {font} 0 R >> >> >>").encode())
        objects.append(f"<< /Length {len(stream)} /Filter /FlateDecode >>\nstream\n".encode() + stream
                       + b"\nendstream")
    objects.append(b"<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica >>")
    objects.append(f"<< /Title ({_pdf_text(title)}) /Producer (deckmark) >>".encode())
    out = bytearray(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")
    offsets = []
    for i, body in enumerate(objects, start=1):
        offsets.append(len(out))
        out += f"{i} 0 obj\n".encode() + body + b"\nendobj\n"
    xref = len(out)
    out += f"xref\n0 {len(objects) + 1}\n0000000000 65535 f \n".encode()
    for off in offsets:
        out += f"{off:010d} 00000 n \n".encode()
    out += (f"trailer\n<< /Size {len(objects) + 1} /Root 1 0 R /Info {len(objects)} 0 R >>\n"
            f"startxref\n{xref}\n%%EOF\n").encode()
    return bytes(out)


def page_svg(page, *, title: str) -> str:
    """One page as SVG in millimetres; text is stretched to its Helvetica width (``textLength``)."""
    w, h = _mm(page.width_m), _mm(page.height_m)
    out = ['<?xml version="1.0" encoding="UTF-8"?>\n',
           f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{w}mm" height="{h}mm" '
           f'viewBox="0 0 {w} {h}">\n', f"<title>{_xml(title)}</title>\n"]
    for it in page.items:
        if isinstance(it, Fill):
            out.append(_svg_path(it.rects, "#ffffff" if it.grey == 255 else "#000000"))
        elif isinstance(it, Lines):
            d = "".join(f"M{_mm(x0)} {_mm(y0)}L{_mm(x1)} {_mm(y1)}" for x0, y0, x1, y1 in it.segments)
            out.append(f'<path fill="none" stroke="#000000" stroke-width="{_mm(it.width_m)}" d="{d}"/>\n')
        elif isinstance(it, Ring):
            out.append(f'<circle cx="{_mm(it.cx)}" cy="{_mm(it.cy)}" r="{_mm(it.r)}" fill="none" '
                       f'stroke="#000000" stroke-width="{_mm(it.width_m)}"/>\n')
        elif isinstance(it, Text):
            out.append(f'<text x="{_mm(it.x)}" y="{_mm(it.y)}" font-family="Helvetica, Arial, sans-serif" '
                       f'font-size="{_mm(it.size_m)}" textLength="{_mm(it.width_m)}" '
                       f'lengthAdjust="spacingAndGlyphs">{_xml(it.text)}</text>\n')
    out.append("</svg>\n")
    return "".join(out)


def _check_raster(w: int, h: int) -> None:
    if w * h > 400_000_000:
        raise DeckmarkError(f"a {w} x {h} pixel raster is too large; lower the resolution", field="dpi")


def page_png_image(page, dpi: float) -> np.ndarray:
    """One page as a uint8 raster at ``dpi``: each filled pixel the colour under its centre, marks anti-aliased."""
    import cv2

    _check_dpi(dpi)
    ppm = dpi / INCH_M
    w, h = int(math.ceil(page.width_m * ppm - 1e-6)), int(math.ceil(page.height_m * ppm - 1e-6))
    _check_raster(w, h)
    img = np.full((h, w), 255, np.uint8)

    def span(a: float, b: float, n: int) -> slice:
        # pixels whose centre (i + 0.5) / ppm lies in [a, b)
        return slice(max(0, int(math.ceil(a * ppm - 0.5))), min(n, int(math.ceil(b * ppm - 0.5))))

    shift = 4  # OpenCV's sub-pixel drawing: coordinates in 1/16 px

    def q(v: float) -> int:
        """A page position in OpenCV's 1/16 px, whose pixel (0, 0) is centred half a pixel in."""
        return int(round((v * ppm - 0.5) * (1 << shift)))

    for it in page.items:
        if isinstance(it, Fill):
            for x, y, rw, rh in it.rects:
                img[span(y, y + rh, h), span(x, x + rw, w)] = it.grey
        elif isinstance(it, Lines):
            t = max(1, int(round(it.width_m * ppm)))
            for x0, y0, x1, y1 in it.segments:
                cv2.line(img, (q(x0), q(y0)), (q(x1), q(y1)), 0, t, cv2.LINE_AA, shift)
        elif isinstance(it, Ring):
            cv2.circle(img, (q(it.cx), q(it.cy)), int(round(it.r * ppm * (1 << shift))), 0,
                       max(1, int(round(it.width_m * ppm))), cv2.LINE_AA, shift)
        elif isinstance(it, Text):
            cap = 0.718 * it.size_m * ppm  # Helvetica's cap height, 718/1000 em
            (_, hershey_cap), _ = cv2.getTextSize("H", cv2.FONT_HERSHEY_SIMPLEX, 1.0, 1)
            scale = cap / hershey_cap
            thick = max(1, int(round(scale * 1.5)))
            (tw, _), _ = cv2.getTextSize(it.text, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
            scale *= min(1.0, it.width_m * ppm / max(tw, 1))  # never wider than the PDF's text
            cv2.putText(img, it.text, (int(round(it.x * ppm)), int(round(it.y * ppm))), cv2.FONT_HERSHEY_SIMPLEX,
                        scale, 0, thick, cv2.LINE_AA)
    return img


def _check_dpi(dpi) -> None:
    if isinstance(dpi, bool) or not isinstance(dpi, (int, float)) or not (dpi > 0 and math.isfinite(dpi)):
        raise DeckmarkError(f"expected a positive DPI, got {dpi!r}", field="dpi")


def array_png_image(spec: ArraySpec, dpi: float, *, fill_empty: int = 255) -> np.ndarray:
    """The bare array as a uint8 raster at ``dpi``: each pixel the cell under its centre."""
    _check_dpi(dpi)
    img, _ = rasterize(spec, dpi / INCH_M, fill_empty=fill_empty, outside=255)
    return img


def encode_png(img: np.ndarray, *, dpi: float | None = None) -> bytes:
    """A greyscale 8-bit PNG, with a pHYs chunk recording ``dpi`` (pixels per metre) when given."""
    img = np.ascontiguousarray(img, dtype=np.uint8)
    h, w = img.shape

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    raw = b"".join(b"\x00" + img[r].tobytes() for r in range(h))
    out = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
    if dpi:
        ppm = int(round(dpi / INCH_M))
        out += chunk(b"pHYs", struct.pack(">IIB", ppm, ppm, 1))
    return out + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")


def png_dpi(path) -> float | None:
    """The resolution a PNG's pHYs chunk records, dots per inch; None where it records none (or no unit).

    Raises DeckmarkError naming the file where it is not a PNG.
    """
    data = Path(path).read_bytes()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise DeckmarkError("not a PNG file; expected a PNG to read its resolution from", source=str(path),
                            field="dpi")
    i = 8
    while i + 8 <= len(data):
        (n,) = struct.unpack(">I", data[i:i + 4])
        tag = data[i + 4:i + 8]
        if tag == b"pHYs" and n == 9:
            ppx, ppy, unit = struct.unpack(">IIB", data[i + 8:i + 17])
            return ppx * INCH_M if unit == 1 and ppx == ppy and ppx > 0 else None
        if tag in (b"IDAT", b"IEND"):  # pHYs must come before the image data
            return None
        i += 12 + n
    return None


def array_png(spec: ArraySpec, dpi: float) -> bytes:
    """The bare array as PNG bytes at ``dpi`` (recorded in the file)."""
    return encode_png(array_png_image(spec, dpi), dpi=dpi)


def sheet_files(sheets, formats=FORMATS, *, dpi: float = 300, title: str) -> dict[str, bytes]:
    """Every print file of a :class:`~deckmark.markers.sheets.SheetSet`, named by suffix, built in memory.

    One sheet: ``.svg``, ``.pdf``, ``.png``. Tiles: one ``.pdf`` of every sheet and the assembly map
    (last), and per page ``.r<row>c<col>.svg/.png`` and ``.assembly.svg/.png``.
    """
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise DeckmarkError(f"unknown print format {unknown[0]!r}; expected one of {', '.join(FORMATS)}",
                            field="format")
    pages = sheets.pages
    out = {}
    if "pdf" in formats:
        out[".pdf"] = pages_pdf(pages, title=title)
    for page in pages:
        suffix = f".{page.name}" if len(pages) > 1 else ""
        if "svg" in formats:
            out[f"{suffix}.svg"] = page_svg(page, title=f"{title} {page.name}".strip()).encode()
        if "png" in formats:
            out[f"{suffix}.png"] = encode_png(page_png_image(page, dpi), dpi=dpi)
    return out


def write_sheet_files(sheets, stem, formats=FORMATS, *, dpi: float = 300, title: str) -> list[Path]:
    """Write every print file of ``sheets`` beside ``stem`` atomically, after all are built; the paths written."""
    files = sheet_files(sheets, formats, dpi=dpi, title=title)
    stem = Path(stem)
    written = []
    for suffix, data in files.items():
        p = stem.with_name(stem.name + suffix)
        atomic_write_bytes(p, data)
        written.append(p)
    return written
