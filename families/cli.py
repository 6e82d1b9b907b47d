"""``deckmark families``: list the families, show one, inspect a layout.

Bad input raises :class:`~deckmark.errors.DeckmarkError`; the ``deckmark`` entry point
prints it as one line and exits with status 2.
"""

from __future__ import annotations

import time

import click

from .codes import complexity, max_complexity, min_distance
from .family import Family
from .layout import Layout, parse_layout
from .libapriltag import BUILTIN_NAMES
from .registry import family_names, load_family

# Text drawing of cells: data, black, white, not part of the tag.
_LAYOUT_GLYPHS = {"d": "[]", "b": "##", "w": "..", "x": "  "}
_TAG_GLYPHS = {0: "##", 1: "..", 2: "  "}


def draw_layout(layout: Layout) -> str:
    """The layout as text, two characters a cell: ``[]`` data, ``##`` black, ``..`` white, blank outside."""
    return "\n".join("".join(_LAYOUT_GLYPHS[c] for c in row) for row in layout.grid)


def draw_tag(code: int, layout: Layout) -> str:
    """One code's tag as text, two characters a cell: ``##`` black, ``..`` white, blank outside."""
    return "\n".join("".join(_TAG_GLYPHS[int(v)] for v in row) for row in layout.render(code))


def _short_layout_name(layout: Layout, width: int = 24) -> str:
    return layout.name if len(layout.name) <= width else layout.name[: width - 3] + "..."


def _layout_lines(layout: Layout) -> list[str]:
    return [
        f"layout           {layout.name}",
        f"nbits            {layout.nbits}",
        f"total_width      {layout.total_width} cells",
        f"width_at_border  {layout.width_at_border} cells",
        f"reversed_border  {str(layout.reversed_border).lower()}",
        f"border_start     {layout.border_start}",
        f"hole             {'none' if layout.hole is None else f'start {layout.hole[0]}, width {layout.hole[1]} cells'}",
        f"max complexity   {max_complexity(layout)}",
    ]


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
def cli() -> None:
    """AprilTag code families: list, show, generate, export, theory."""


@cli.command("list")
def list_command() -> None:
    """The built-in families (read from libapriltag) and the registered generated ones."""
    click.echo(f"{'name':<18} {'layout':<24} {'nbits':>5} {'h':>3} {'ncodes':>7} {'width_at_border':>15} "
               f"{'total_width':>11}")
    for name in BUILTIN_NAMES:
        fam = load_family(name)
        lay = fam.layout
        click.echo(f"{name:<18} {_short_layout_name(lay):<24} {lay.nbits:>5} {fam.h:>3} {fam.ncodes:>7} "
                   f"{lay.width_at_border:>15} {lay.total_width:>11}")
    generated = [n for n in family_names() if n not in BUILTIN_NAMES]
    for name in generated:
        click.echo(f"{name:<18} {'(generated when first used)':<24}")


@cli.command("show")
@click.argument("name")
@click.option("--id", "tag_id", type=int, default=None, help="Also draw the tag with this id.")
@click.option("--distance/--no-distance", default=True, show_default=True,
              help="Measure the minimum Hamming distance over all codes and rotations (seconds for the "
                   "largest families).")
def show_command(name: str, tag_id: int | None, distance: bool) -> None:
    """Show family NAME: its layout drawn as text, its parameters, its measured minimum distance.

    NAME is a built-in or generated family name, a family JSON path, or a subset such as
    'tagCustom48h12[0-3]'.
    """
    fam: Family = load_family(name)
    code = fam.code_of(tag_id) if tag_id is not None else None
    lay = fam.layout
    click.echo(f"family           {fam.name}")
    for line in _layout_lines(lay):
        click.echo(line)
    click.echo(f"h                {fam.h} (as stated)")
    click.echo(f"ncodes           {fam.ncodes}")
    if fam.ncodes:
        click.echo(f"ids              {fam.describe_ids()}")
        energy = complexity(fam.codes, lay)
        click.echo(f"complexity       {int(energy.min())} to {int(energy.max())} (generator keeps >= "
                   f"{0.3333 * max_complexity(lay):.2f})")
    if distance and fam.ncodes:
        t0 = time.perf_counter()
        measured = min_distance(fam.codes, lay)
        dt = time.perf_counter() - t0
        verdict = "matches h" if measured == fam.h else ("above h" if measured > fam.h else "BELOW h")
        click.echo(f"min distance     {measured} measured over all codes and rotations ({verdict}; {dt:.2f} s)")
    if fam.generator:
        for key, value in fam.generator.items():
            click.echo(f"{'generator.' + str(key):<16} {value}")
    click.echo("")
    click.echo("layout ([] data, ## black, .. white, blank outside the tag):")
    click.echo(draw_layout(lay))
    if code is not None:
        click.echo("")
        click.echo(f"tag id {tag_id} (code 0x{code:0{max(1, -(-lay.nbits // 4))}x}):")
        click.echo(draw_tag(code, lay))


@cli.command("layout")
@click.argument("spec")
def layout_command(spec: str) -> None:
    """Parse layout SPEC (classic_N, standard_N, circle_N, custom_<dbwx>, or a dbwx string) and show it."""
    lay = parse_layout(spec, source="SPEC")
    for line in _layout_lines(lay):
        click.echo(line)
    click.echo("")
    click.echo(draw_layout(lay))
    click.echo("")
    click.echo("bit  bit_x  bit_y   (libapriltag convention, most significant bit first)")
    for i, (x, y) in enumerate(zip(lay.bit_x, lay.bit_y)):
        click.echo(f"{i:>3}  {x:>5}  {y:>5}")


# generate, export and theory live with the generator, export and theory modules.
from .cli_tools import export, generate, theory  # noqa: E402

cli.add_command(generate, "generate")
cli.add_command(export, "export")
cli.add_command(theory, "theory")
