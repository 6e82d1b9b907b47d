"""Print output at an exact physical size: SVG and PDF as vectors, PNG at a chosen DPI.

Vector output draws one rectangle per horizontal run of same-coloured cells, and all the
rectangles of one colour as a single filled path (nonzero winding): a rasterizer then computes
the coverage of the whole shape at once, so neighbouring cells never show hairline gaps. The
white path holds every printed cell of every tag (and the whole sheet where the spec has a
white background); the black path is drawn over it. Empty (``x``) cells that no nested tag
fills are left out of both, so they stay transparent.

An optional label and scale bar go in a strip below the array, outside its quiet zone; the
array itself keeps its exact size and position at the top of the page.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.store import atomic_write_bytes
from deckmark.units import INCH_M

from .draw import BLACK, EMPTY, cell_runs, tag_cells
from .spec import ArraySpec
from .texture import board_black_rects, rasterize

PT_PER_M = 72.0 / INCH_M
FORMATS = ("svg", "pdf", "png")


@dataclass(frozen=True)
class PageLayout:
    """Where things go on the page; metres from the page's top-left corner."""

    width_m: float
    height_m: float
    array_m: float              # height of the array part (the array spans [0, width] x [0, array_m])
    label: str | None
    scale_bar_m: float | None   # length of the scale bar, or None
    strip_m: float              # height of the strip below the array (0 without label and scale bar)

    @property
    def text_size_m(self) -> float:
        return 0.4 * self.strip_m

    @property
    def label_width_m(self) -> float:
        """Room for the label: the page width less the scale bar and a gap."""
        return self.width_m - ((self.scale_bar_m or 0) * 1.1 if self.scale_bar_m else 0)

    @property
    def label_size_m(self) -> float:
        """Label text size: the strip's, smaller where a long label must fit its room."""
        if not self.label:
            return self.text_size_m
        # Helvetica's glyphs average 0.55 em over letters, digits and " _-.,:/" (widths from its
        # AFM metrics, matplotlib's phvr8a.afm); 0.6 leaves a margin
        return min(self.text_size_m, self.label_width_m / (0.6 * len(self.label)))

    @property
    def baseline_m(self) -> float:
        return self.array_m + 0.7 * self.strip_m


def _nice_length(limit_m: float) -> float:
    """The largest 1, 2 or 5 times a power of ten not above ``limit_m``."""
    e = math.floor(math.log10(limit_m))
    for m in (5, 2, 1):
        if m * 10 ** e <= limit_m:
            return m * 10 ** e
    return 10 ** e


def page_layout(spec: ArraySpec, *, label: str | None = None, scale_bar: bool = False) -> PageLayout:
    strip = 0.0
    if label or scale_bar:
        strip = min(max(0.012, 0.06 * min(spec.width_m, spec.height_m)), 0.04)
    bar = _nice_length(spec.width_m / 3) if scale_bar else None
    return PageLayout(spec.width_m, spec.height_m + strip, spec.height_m, label or None, bar, strip)


def _length_text(m: float) -> str:
    if m >= 1:
        return f"{m:g} m"
    if m >= 0.01:
        return f"{m * 100:g} cm"
    return f"{m * 1000:g} mm"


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


def _mm(v: float) -> str:
    return f"{v * 1000:.5f}".rstrip("0").rstrip(".") or "0"


def array_svg(spec: ArraySpec, *, label: str | None = None, scale_bar: bool = False) -> str:
    """The array as SVG, sized in millimetres (``width="609.6mm"``), one path per colour."""
    page = page_layout(spec, label=label, scale_bar=scale_bar)
    white, black = vector_rects(spec)

    def path(rects, colour):
        d = "".join(f"M{_mm(x)} {_mm(y)}h{_mm(w)}v{_mm(h)}h-{_mm(w)}z" for x, y, w, h in rects)
        return f'<path fill="{colour}" fill-rule="nonzero" d="{d}"/>\n' if rects else ""

    out = [
        '<?xml version="1.0" encoding="UTF-8"?>\n',
        f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{_mm(page.width_m)}mm" '
        f'height="{_mm(page.height_m)}mm" viewBox="0 0 {_mm(page.width_m)} {_mm(page.height_m)}" '
        '>\n',
        f"<title>{_xml(spec.name)}</title>\n",
        path(white, "#ffffff"),
        path(black, "#000000"),
    ]
    if page.strip_m:
        ts = page.text_size_m
        if page.label:
            out.append(f'<text x="0" y="{_mm(page.baseline_m)}" font-family="Helvetica, Arial, sans-serif" '
                       f'font-size="{_mm(page.label_size_m)}">{_xml(page.label)}</text>\n')
        if page.scale_bar_m:
            x = page.width_m - page.scale_bar_m
            y = page.array_m + 0.2 * page.strip_m
            out.append(f'<path fill="#000000" d="M{_mm(x)} {_mm(y)}h{_mm(page.scale_bar_m)}v{_mm(0.12 * page.strip_m)}'
                       f'h-{_mm(page.scale_bar_m)}z"/>\n')
            out.append(f'<text x="{_mm(x)}" y="{_mm(page.baseline_m + 0.1 * page.strip_m)}" '
                       f'font-family="Helvetica, Arial, sans-serif" font-size="{_mm(ts)}">'
                       f'{_length_text(page.scale_bar_m)}</text>\n')
    out.append("</svg>\n")
    return "".join(out)


def _xml(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def _pdf_text(s: str) -> str:
    s = s.encode("latin-1", "replace").decode("latin-1")
    return s.replace("\\", "\\\\").replace("(", "\\(").replace(")", "\\)")


def _pt(v: float) -> str:
    return f"{v * PT_PER_M:.4f}".rstrip("0").rstrip(".") or "0"


def array_pdf(spec: ArraySpec, *, label: str | None = None, scale_bar: bool = False) -> bytes:
    """The array as a one-page vector PDF whose MediaBox is the physical size (points, 1/72 in)."""
    page = page_layout(spec, label=label, scale_bar=scale_bar)
    white, black = vector_rects(spec)
    H = page.height_m

    def fill(rects, grey):
        if not rects:
            return ""
        body = "\n".join(f"{_pt(x)} {_pt(H - y - h)} {_pt(w)} {_pt(h)} re" for x, y, w, h in rects)
        return f"{grey} g\n{body}\nf\n"

    content = fill(white, 1) + fill(black, 0)
    if page.strip_m:
        ts = page.text_size_m
        if page.label:
            content += (f"0 g BT /F1 {_pt(page.label_size_m)} Tf 0 {_pt(H - page.baseline_m)} Td "
                        f"({_pdf_text(page.label)}) Tj ET\n")
        if page.scale_bar_m:
            x = page.width_m - page.scale_bar_m
            y = page.array_m + 0.2 * page.strip_m
            hh = 0.12 * page.strip_m
            content += f"0 g {_pt(x)} {_pt(H - y - hh)} {_pt(page.scale_bar_m)} {_pt(hh)} re f\n"
            content += (f"BT /F1 {_pt(ts)} Tf {_pt(x)} {_pt(H - page.baseline_m - 0.1 * page.strip_m)} Td "
                        f"({_length_text(page.scale_bar_m)}) Tj ET\n")
    stream = zlib.compress(content.encode("latin-1"))
    objects = [
        b"<< /Type /Catalog /Pages 2 0 R >>",
        b"<< /Type /Pages /Kids [3 0 R] /Count 1 >>",
        (f"<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {_pt(page.width_m)} {_pt(page.height_m)}] "
         f"/Contents 4 0 R /Resources << /Font << /F1 5 0 R >> >> >>").encode(),
        f"<< /Length {len(stream)} /Filter /FlateDecode >>\nstream\n".encode() + stream + b"\nendstream",
        b"<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica >>",
        f"<< /Title ({_pdf_text(spec.name)}) /Producer (deckmark) >>".encode(),
    ]
    out = bytearray(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")
    offsets = []
    for i, body in enumerate(objects, start=1):
        offsets.append(len(out))
        out += f"{i} 0 obj\n".encode() + body + b"\nendobj\n"
    xref = len(out)
    out += f"xref\n0 {len(objects) + 1}\n0000000000 65535 f \n".encode()
    for off in offsets:
        out += f"{off:010d} 00000 n \n".encode()
    out += (f"trailer\n<< /Size {len(objects) + 1} /Root 1 0 R /Info 6 0 R >>\n"
            f"startxref\n{xref}\n%%EOF\n").encode()
    return bytes(out)


def array_png_image(spec: ArraySpec, dpi: float, *, label: str | None = None, scale_bar: bool = False,
                    fill_empty: int = 255) -> np.ndarray:
    """The page as a uint8 raster at ``dpi``: each pixel the cell under its centre."""
    if isinstance(dpi, bool) or not isinstance(dpi, (int, float)) or not (dpi > 0 and math.isfinite(dpi)):
        raise DeckmarkError(f"expected a positive DPI, got {dpi!r}", field="dpi")
    page = page_layout(spec, label=label, scale_bar=scale_bar)
    ppm = dpi / INCH_M
    x0, y0 = -spec.width_m / 2, -spec.height_m / 2
    img, _ = rasterize(spec, ppm, window_m=(x0, y0, x0 + page.width_m, y0 + page.height_m),
                       fill_empty=fill_empty, outside=255)
    if page.strip_m:
        import cv2

        ts_px = page.text_size_m * ppm
        if page.label:
            scale = ts_px / 22.0  # Hershey simplex capitals are about 22 px tall at scale 1
            (w_px, _), _ = cv2.getTextSize(page.label, cv2.FONT_HERSHEY_SIMPLEX, scale, max(1, int(round(scale * 2))))
            scale *= min(1.0, page.label_width_m * ppm / max(w_px, 1))
            cv2.putText(img, page.label, (0, int(round(page.baseline_m * ppm))), cv2.FONT_HERSHEY_SIMPLEX,
                        scale, 0, max(1, int(round(scale * 2))), cv2.LINE_AA)
        if page.scale_bar_m:
            x = page.width_m - page.scale_bar_m
            y = page.array_m + 0.2 * page.strip_m
            c0, c1 = int(round(x * ppm)), int(round(page.width_m * ppm))
            r0, r1 = int(round(y * ppm)), int(round((y + 0.12 * page.strip_m) * ppm))
            img[r0:max(r1, r0 + 1), c0:c1] = 0
            scale = ts_px / 22.0
            cv2.putText(img, _length_text(page.scale_bar_m),
                        (c0, int(round((page.baseline_m + 0.1 * page.strip_m) * ppm))),
                        cv2.FONT_HERSHEY_SIMPLEX, scale, 0, max(1, int(round(scale * 2))), cv2.LINE_AA)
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


def array_png(spec: ArraySpec, dpi: float, *, label: str | None = None, scale_bar: bool = False) -> bytes:
    """The page as PNG bytes at ``dpi`` (recorded in the file)."""
    return encode_png(array_png_image(spec, dpi, label=label, scale_bar=scale_bar), dpi=dpi)


def render_print_files(spec: ArraySpec, formats=FORMATS, *, dpi: float = 300, label: str | None = None,
                       scale_bar: bool = False) -> dict[str, bytes]:
    """Every requested print file's bytes, built in memory first (so bad input writes nothing)."""
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise DeckmarkError(f"unknown print format {unknown[0]!r}; expected one of {', '.join(FORMATS)}",
                            field="format")
    out = {}
    if "svg" in formats:
        out["svg"] = array_svg(spec, label=label, scale_bar=scale_bar).encode()
    if "pdf" in formats:
        out["pdf"] = array_pdf(spec, label=label, scale_bar=scale_bar)
    if "png" in formats:
        out["png"] = array_png(spec, dpi, label=label, scale_bar=scale_bar)
    return out


def write_print_files(spec: ArraySpec, stem, formats=FORMATS, *, dpi: float = 300, label: str | None = None,
                      scale_bar: bool = False) -> list[Path]:
    """Write ``<stem>.svg/.pdf/.png`` atomically; returns the paths written."""
    files = render_print_files(spec, formats, dpi=dpi, label=label, scale_bar=scale_bar)
    stem = Path(stem)
    written = []
    for ext, data in files.items():
        p = stem.with_name(f"{stem.name}.{ext}")
        atomic_write_bytes(p, data)
        written.append(p)
    return written
