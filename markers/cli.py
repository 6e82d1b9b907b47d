"""``deckmark markers``: printable tags, recursive arrays, grids and boards, and their array specs.

Every command that writes builds the spec and every print file in memory first, so bad input
(an id outside the family, a size without a unit, a nesting the family cannot host, an
unknown board type) gives one error line and writes nothing.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import click

from deckmark.errors import DeckmarkError
from deckmark.units import parse_length

from .printout import FORMATS
from .spec import SUFFIX, ArraySpec, load_array_spec, spec_path, validate_spec

_UNITS = "with a unit: mm, cm, m, in"


def _length(text: str | None, option: str, *, allow_zero: bool = False) -> float | None:
    if text is None:
        return None
    return parse_length(text, field=option, source="command line", allow_zero=allow_zero)


def _signed_length(text: str, option: str) -> float:
    """A position: a length with a unit that may be negative."""
    text = str(text).strip()
    sign = -1.0 if text.startswith("-") else 1.0
    return sign * parse_length(text.lstrip("+-"), field=option, source="command line", allow_zero=True)


def _ids(text: str, option: str = "--ids") -> list[int]:
    """``0,1,2,3``, ``0-3`` or a mix (``0-3,7``)."""
    from deckmark.families.family import parse_ids

    return parse_ids(text, source="command line", field=option)


def _pair(text: str, option: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not m:
        raise DeckmarkError(f"expected COLSxROWS such as 8x5, got {text!r}", source="command line", field=option)
    return int(m.group(1)), int(m.group(2))


def _formats(text: str) -> tuple[str, ...]:
    formats = tuple(f.strip().lower() for f in text.split(",") if f.strip())
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise DeckmarkError(f"unknown print format {bad[0] if bad else text!r}; expected a comma-separated list "
                            f"of {', '.join(FORMATS)}", source="command line", field="--format")
    return formats


def _out_stem(output: str) -> tuple[Path, str]:
    """``-o NAME`` (a path stem): NAME.svg/pdf/png and NAME.array.json; the array is named after it."""
    p = Path(output)
    name = p.name[: -len(SUFFIX)] if p.name.endswith(SUFFIX) else p.name
    if not name or name.startswith(".") or not re.fullmatch(r"[A-Za-z0-9_.+\-\[\]]+", name):
        raise DeckmarkError(f"expected an output name made of letters, digits and _-.+, got {output!r}",
                            source="command line", field="-o")
    return p.with_name(name), name


def _label(label: str | None, spec: ArraySpec) -> list[str]:
    """``auto``: the array's name, families, ids, and its tag and marker sizes; ``none``: no label."""
    from .sheets import marker_label

    if label is None or label.strip().lower() == "none":
        return []
    return marker_label(spec) if label.strip().lower() == "auto" else [label]


def _as_option(exc: DeckmarkError, options: dict[str, str]) -> DeckmarkError:
    """A library error that names no source, restated for the command-line option behind it."""
    if exc.source is not None:
        return exc
    return DeckmarkError(exc.message, source="command line", field=options.get(exc.field, exc.field))


def _write(spec: ArraySpec, stem: Path, formats: tuple[str, ...], page: dict) -> None:
    """Lay the marker out on its paper, then write its print files and its spec (``page``: the print options)."""
    from deckmark.store import write_json

    from .paper import parse_paper
    from .printout import write_sheet_files
    from .sheets import layout_sheets

    validate_spec(spec)
    target = spec_path(spec, stem.with_name(stem.name + SUFFIX))
    options = {"dpi": "--dpi", "px_per_m": "--dpi", "format": "--format", "paper": "--paper",
               "orientation": "--orientation", "margin": "--page-margin", "overlap": "--overlap", "label": "--label"}
    try:  # lays out and builds every print file in memory before writing the first
        paper, named = (None, True) if page["paper"] is None else parse_paper(page["paper"], field="paper")
        sheets = layout_sheets(spec, paper, named=named, orientation=page["orientation"],
                               margin_m=_length(page["page_margin"], "--page-margin", allow_zero=True),
                               overlap_m=_length(page["overlap"], "--overlap", allow_zero=True),
                               label=_label(page["label"], spec), scale_bar=page["scale_bar"])
        paths = write_sheet_files(sheets, stem, formats, dpi=page["dpi"], title=spec.name)
    except DeckmarkError as exc:
        raise _as_option(exc, options) from None
    if sheets.paper is not None:
        p = sheets.paper
        how = "one sheet" if len(sheets.sheets) == 1 else (
            f"{len(sheets.sheets)} sheets ({sheets.rows} rows x {sheets.cols} columns, overlap "
            f"{sheets.overlap_m * 1000:g} mm; assembly map last)")
        click.echo(f"{spec.name}: {spec.width_m * 1000:g} x {spec.height_m * 1000:g} mm on {how} of {p.describe()}, "
                   f"margins {sheets.margin_m * 1000:g} mm")
    for path in paths:
        click.echo(f"wrote {path}")
    write_json(target, spec.to_dict())
    click.echo(f"wrote {target}")


_PAGE = ("paper", "orientation", "page_margin", "overlap", "dpi", "label", "scale_bar")


def _print_options(f):
    """The print options every writing command takes; they reach it as one ``page`` dict."""
    import functools

    @functools.wraps(f)
    def wrapper(**kw):
        return f(page={k: kw.pop(k) for k in _PAGE}, **kw)

    g = wrapper
    g = click.option("--scale-bar", is_flag=True, help="Add a scale bar to the label strip.")(g)
    g = click.option("--label", default="auto", show_default=True,
                     help="Label under the marker: 'auto' (name, family, ids, tag size at border and in total, "
                          "marker size), 'none', or your own text.")(g)
    g = click.option("--dpi", type=float, default=300.0, show_default=True,
                     help="PNG resolution, dots (pixels) per inch.")(g)
    g = click.option("--overlap", default="10mm", show_default=True,
                     help=f"Where a marker is tiled over several sheets, how far neighbouring sheets overlap, {_UNITS}.")(g)
    g = click.option("--page-margin", default="10mm", show_default=True,
                     help=f"Kept clear on every side of each sheet (most printers leave 3-6 mm unprinted), {_UNITS}.")(g)
    g = click.option("--orientation", default="auto",
                     show_default=True, help="Sheet orientation: auto (the one that needs fewer sheets, portrait on a tie), portrait or "
                          "landscape.")(g)
    g = click.option("--paper", default=None,
                     help="A4, A3, A2, A1, A0, A5, Letter, Legal, Tabloid, or WxH with a unit (600x900mm); the "
                          "marker is printed at exact scale, centred, and tiled over several sheets where it does "
                          "not fit. Default: one page fitted to the marker and its margins.")(g)
    g = click.option("--format", "formats", default="svg,pdf,png", show_default=True,
                     help="Print files to write (comma-separated: svg, pdf, png).")(g)
    g = click.option("-o", "--output", required=True,
                     help="Output name (a path without extension): writes NAME.svg/.pdf/.png and NAME.array.json; "
                          "tiled: NAME.pdf (every sheet) and NAME.r<row>c<col>.svg/.png.")(g)
    return g


@click.group()
def cli() -> None:
    """Printable tags, recursive arrays, ArUco grids and ChArUco boards, with their array specs.

    Lengths take a unit: mm, cm, m, in (e.g. 24in, 609.6mm).
    """


@cli.command("tag")
@click.argument("family")
@click.argument("tag_id", metavar="ID", type=int)
@click.option("--size", default=None, help=f"Total width of the tag, {_UNITS}.")
@click.option("--size-at-border", default=None, help=f"Width at the black/white border (AprilTag's tag size), {_UNITS}.")
@click.option("--quiet-zone", default="0mm", show_default=True, help=f"White margin around the tag, {_UNITS}.")
@_print_options
def tag_cmd(family, tag_id, size, size_at_border, quiet_zone, output, formats, page):
    """One tag of FAMILY (a libapriltag family, a generated one, a family JSON, or aruco:DICT_...)."""
    from .boards import single_tag

    formats = _formats(formats)
    stem, name = _out_stem(output)
    total = _total_size(family, size, size_at_border)
    spec = single_tag(family, tag_id, total, name=name,
                      quiet_zone_m=_length(quiet_zone, "--quiet-zone", allow_zero=True), source="command line")
    _write(spec, stem, formats, page)


def _total_size(family: str, size: str | None, size_at_border: str | None) -> float:
    from .draw import family_geometry

    if (size is None) == (size_at_border is None):
        raise DeckmarkError(f"give exactly one of --size (total width) or --size-at-border, {_UNITS}",
                            source="command line", field="--size")
    geom = family_geometry(family, source="command line")
    if size is not None:
        return _length(size, "--size")
    return _length(size_at_border, "--size-at-border") * geom.total_width / geom.width_at_border


class _KindGroup(click.Group):
    """Unknown board types are one DeckmarkError line, not a usage screen."""

    aliases = {"aruco_grid": "aruco-grid", "gridboard": "aruco-grid"}

    def get_command(self, ctx, cmd_name):
        cmd = super().get_command(ctx, self.aliases.get(cmd_name, cmd_name))
        if cmd is None:
            raise DeckmarkError(f"unknown board type {cmd_name!r}; expected one of "
                                f"{', '.join(self.list_commands(ctx))}", source="command line", field="KIND")
        return cmd


@cli.group("array", cls=_KindGroup)
def array_group() -> None:
    """An array of tags: recursive, grid, bundle, aruco-grid or charuco."""


@array_group.command("recursive")
@click.option("--family", required=True, help="A family with a hole (tagCustom48h12, tagCustom24h13, ...).")
@click.option("--ids", required=True, help="One id per level, outermost first: 0,1,2,3 or 0-3.")
@click.option("--size", default=None, help=f"Total width of the outermost tag, {_UNITS}.")
@click.option("--size-at-border", default=None, help=f"Border width of the outermost tag, {_UNITS}.")
@click.option("--quiet-zone", default="0mm", show_default=True, help=f"White margin around the array, {_UNITS}.")
@_print_options
def recursive_cmd(family, ids, size, size_at_border, quiet_zone, output, formats, page):
    """Tags nested in each other's empty centre, each level its own id."""
    from .recursive import recursive_array

    formats = _formats(formats)
    stem, name = _out_stem(output)
    spec = recursive_array(family, _ids(ids), _total_size(family, size, size_at_border), name=name,
                           quiet_zone_m=_length(quiet_zone, "--quiet-zone", allow_zero=True), source="command line")
    _write(spec, stem, formats, page)


@array_group.command("grid")
@click.option("--family", required=True, help="Family of every tag: a libapriltag family, a generated one, a family JSON or aruco:DICT_*.")
@click.option("--ids", required=True, help="rows*cols ids, row-major from the top left: 0-15.")
@click.option("--rows", type=int, required=True, help="Tags down the grid.")
@click.option("--cols", type=int, required=True, help="Tags across the grid.")
@click.option("--tag-size", required=True, help=f"Total width of each tag, {_UNITS}.")
@click.option("--gap", default="0mm", show_default=True, help=f"Space between tags, {_UNITS}.")
@click.option("--margin", default="0mm", show_default=True, help=f"White margin around the grid, {_UNITS}.")
@_print_options
def grid_cmd(family, ids, rows, cols, tag_size, gap, margin, output, formats, page):
    """Tags on a regular grid."""
    from .boards import grid_array

    formats = _formats(formats)
    stem, name = _out_stem(output)
    spec = grid_array(family, _ids(ids), rows, cols, _length(tag_size, "--tag-size"),
                      _length(gap, "--gap", allow_zero=True), margin_m=_length(margin, "--margin", allow_zero=True),
                      name=name, source="command line")
    _write(spec, stem, formats, page)


@array_group.command("bundle")
@click.option("--family", required=True, help="Family of every tag: a libapriltag family, a generated one, a family JSON or aruco:DICT_*.")
@click.option("--tag", "tags", multiple=True, required=True,
              help="ID:X:Y:SIZE, centre in the array frame (x right, y down from the centre) and total width, "
                   "e.g. 3:-10cm:5cm:8cm. Repeat for each tag.")
@click.option("--width", required=True, help=f"Sheet width, {_UNITS}.")
@click.option("--height", required=True, help=f"Sheet height, {_UNITS}.")
@_print_options
def bundle_cmd(family, tags, width, height, output, formats, page):
    """Tags at given positions on one plane (a tag bundle)."""
    from .boards import bundle_array

    formats = _formats(formats)
    stem, name = _out_stem(output)
    placements = []
    for k, text in enumerate(tags):
        parts = text.split(":")
        if len(parts) != 4 or not parts[0].strip().isdigit():
            raise DeckmarkError(f"expected ID:X:Y:SIZE such as 3:-10cm:5cm:8cm, got {text!r}", source="command line",
                                field=f"--tag[{k}]")
        placements.append((int(parts[0]), _signed_length(parts[1], f"--tag[{k}].x"),
                           _signed_length(parts[2], f"--tag[{k}].y"),
                           parse_length(parts[3], field=f"--tag[{k}].size", source="command line")))
    spec = bundle_array(family, placements, _length(width, "--width"), _length(height, "--height"), name=name,
                        source="command line")
    _write(spec, stem, formats, page)


@array_group.command("aruco-grid")
@click.option("--dictionary", required=True, help="OpenCV dictionary, e.g. DICT_4X4_50.")
@click.option("--markers", required=True, help="Markers across x down, e.g. 4x4.")
@click.option("--marker-length", required=True, help=f"Marker side (outer black edge), {_UNITS}.")
@click.option("--separation", required=True, help=f"Gap between markers, {_UNITS}.")
@click.option("--margin", default="0mm", show_default=True, help=f"White margin around the grid, {_UNITS}.")
@click.option("--first-id", type=int, default=0, show_default=True, help="Id of the first marker; the others follow row by row.")
@_print_options
def aruco_grid_cmd(dictionary, markers, marker_length, separation, margin, first_id, output, formats, page):
    """An OpenCV ArUco GridBoard."""
    from .boards import aruco_grid_board

    formats = _formats(formats)
    stem, name = _out_stem(output)
    nx, ny = _pair(markers, "--markers")
    spec = aruco_grid_board(dictionary, nx, ny, _length(marker_length, "--marker-length"),
                            _length(separation, "--separation", allow_zero=True),
                            margin_m=_length(margin, "--margin", allow_zero=True), first_id=first_id, name=name,
                            source="command line")
    _write(spec, stem, formats, page)


@array_group.command("charuco")
@click.option("--dictionary", required=True, help="OpenCV dictionary, e.g. DICT_4X4_50.")
@click.option("--squares", required=True, help="Squares across x down, e.g. 8x5.")
@click.option("--square-length", required=True, help=f"Chessboard square side, {_UNITS}.")
@click.option("--marker-length", required=True, help=f"Marker side (outer black edge), {_UNITS}.")
@click.option("--margin", default="0mm", show_default=True, help=f"White margin around the board, {_UNITS}.")
@click.option("--legacy-pattern", is_flag=True, help="OpenCV's pre-4.6 pattern for even row counts.")
@_print_options
def charuco_cmd(dictionary, squares, square_length, marker_length, margin, legacy_pattern, output, formats,
                page):
    """An OpenCV ChArUco board (the thesis calibrated with an 8x5 board on A4)."""
    from .boards import charuco_board

    formats = _formats(formats)
    stem, name = _out_stem(output)
    nx, ny = _pair(squares, "--squares")
    spec = charuco_board(dictionary, nx, ny, _length(square_length, "--square-length"),
                         _length(marker_length, "--marker-length"),
                         margin_m=_length(margin, "--margin", allow_zero=True), legacy_pattern=legacy_pattern,
                         name=name, source="command line")
    _write(spec, stem, formats, page)


@cli.command("show")
@click.argument("spec_file", metavar="SPEC")
@click.option("--json", "as_json", is_flag=True, help="Print the validated spec as JSON.")
def show_cmd(spec_file, as_json):
    """Validate an array spec and print its tags."""
    from .draw import family_geometry

    spec = load_array_spec(spec_file)
    if as_json:
        click.echo(json.dumps(spec.to_dict(), indent=2))
        return
    click.echo(f"{spec.name}: {spec.kind}, {spec.width_m * 1000:g} mm x {spec.height_m * 1000:g} mm "
               f"({spec.width_m / 0.0254:g} in x {spec.height_m / 0.0254:g} in), {len(spec.tags)} tags")
    if spec.description:
        click.echo(f"  {spec.description}")
    click.echo(f"{'family':<22} {'id':>5} {'level':>5} {'border_mm':>11} {'total_mm':>11} {'cell_mm':>9} "
               f"{'center_x_mm':>12} {'center_y_mm':>12}")
    for t in spec.tags:
        n = family_geometry(t.family).total_width
        click.echo(f"{t.family:<22} {t.id:>5} {t.level:>5} {t.size_at_border_m * 1000:>11.4f} "
                   f"{t.total_size_m * 1000:>11.4f} {t.total_size_m / n * 1000:>9.4f} "
                   f"{t.center_m[0] * 1000:>12.4f} {t.center_m[1] * 1000:>12.4f}")
    if spec.board:
        b = spec.board
        click.echo(f"board: {b['type']} {b['dictionary']} {b['size'][0]}x{b['size'][1]}"
                   + (f", {len(b['chessboard_corners'])} chessboard corners" if "chessboard_corners" in b else ""))


@cli.command("texture")
@click.argument("spec_file", metavar="SPEC")
@click.option("--px-per-cell", type=int, default=None, help="Pixels per cell of the finest tag (exact to cell edges).")
@click.option("--px-per-m", type=float, default=None, help="Pixels per metre (for boards whose cells are not uniform).")
@click.option("-o", "--output", required=True, help="PNG file; the pixel-to-array matrix goes beside it as .json.")
def texture_cmd(spec_file, px_per_cell, px_per_m, output):
    """A raster of the whole array for the renderer, and its pixel-to-metres matrix."""
    from deckmark.store import atomic_write_bytes, write_json

    from .printout import encode_png
    from .texture import array_texture, array_texture_at

    if (px_per_cell is None) == (px_per_m is None):
        raise DeckmarkError("give exactly one of --px-per-cell or --px-per-m", source="command line",
                            field="--px-per-cell")
    out = Path(output)
    if out.suffix.lower() != ".png":
        raise DeckmarkError(f"expected a .png file name, got {output!r}", source="command line", field="-o")
    spec = load_array_spec(spec_file)
    try:
        img, A = array_texture(spec, px_per_cell) if px_per_cell is not None else array_texture_at(spec, px_per_m)
    except DeckmarkError as exc:
        option = "--px-per-cell" if px_per_cell is not None else "--px-per-m"
        raise _as_option(exc, {"px_per_cell": option, "px_per_m": option}) from None
    atomic_write_bytes(out, encode_png(img))
    write_json(out.with_suffix(".json"), {"spec": str(spec_file), "width_px": img.shape[1], "height_px": img.shape[0],
                                          "pixel_convention": "OpenCV: pixel (0,0) is the centre of the top-left pixel",
                                          "A_array_from_pixel": A.tolist()})
    click.echo(f"wrote {out} ({img.shape[1]} x {img.shape[0]} px) and {out.with_suffix('.json')}")
