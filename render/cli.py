"""``deckmark render SCENE.yaml... -o OUT``: frames with ground truth, and a contact-sheet preview."""

from __future__ import annotations

import json
from pathlib import Path

import click
import yaml

from deckmark.errors import DeckmarkError

from .variant import KNOWN_VARIANTS


def _overrides(sets: tuple[str, ...], width: int | None, height: int | None) -> dict:
    out: dict = {}
    for item in sets:
        if "=" not in item:
            raise DeckmarkError(f"expected FIELD=VALUE (e.g. pose.range_m=3), got {item!r}", source="--set")
        key, value = item.split("=", 1)
        out[key.strip()] = yaml.safe_load(value)
    if width is not None:
        out["camera.width_px"] = width
    if height is not None:
        out["camera.height_px"] = height
    return out


@click.command(name="render")
@click.argument("scenes", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("-o", "--out", "out_dir", required=True, type=click.Path(file_okay=False), help="Output folder (frames/ inside).")
@click.option("--spp", type=click.IntRange(1, 4096), default=None, help="Samples per pixel (default: the scene's).")
@click.option("--variant", type=click.Choice(KNOWN_VARIANTS), default=None, help="Mitsuba variant (default: best available).")
@click.option("--width", type=click.IntRange(1, 16384), default=None, help="Image width in pixels (rescales the camera).")
@click.option("--height", type=click.IntRange(1, 16384), default=None, help="Image height in pixels.")
@click.option("--set", "sets", multiple=True, metavar="FIELD=VALUE", help="Override a scene field, e.g. --set pose.range_m=3.")
@click.option("--sweep", "sweeps", multiple=True, metavar="FIELD=V1,V2,...",
              help="Render a grid over a field's values (repeatable: the grid is the product).")
@click.option("--preview", "preview", type=click.Path(dir_okay=False), default=None,
              help="Also write a contact sheet PNG of every frame here.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def cli(scenes, out_dir, spp, variant, width, height, sets, sweeps, preview, quiet):
    """Render SCENE.yaml files (see scenarios/render/) into OUT/frames/<id>.{exr,png,json}.

    Frames already rendered are not rendered again; an interrupted run resumes.
    """
    from .batch import contact_sheet, render_batch, scene_grid
    from .scene import apply_overrides, load_scene

    overrides = _overrides(sets, width, height)
    grid = {}
    for item in sweeps:
        if "=" not in item:
            raise DeckmarkError(f"expected FIELD=V1,V2,..., got {item!r}", source="--sweep")
        key, values = item.split("=", 1)
        grid[key.strip()] = [yaml.safe_load(v) for v in values.split(",")]
    specs = []
    for path in scenes:
        if not grid:
            specs.append(load_scene(path, overrides=overrides))
            continue
        if not Path(path).is_file():
            load_scene(path)  # raises the missing-file error
        data = yaml.safe_load(Path(path).read_text()) or {}
        data.setdefault("name", Path(path).stem)
        specs += scene_grid(apply_overrides(data, overrides, source=path), grid)
    records = render_batch(specs, out_dir, spp=spp, progress=not quiet, variant=variant)
    for rec in records:
        tags = rec.truth.get("tags", [])
        click.echo(json.dumps({"frame_id": rec.frame_id, "scene": rec.truth["scene"]["name"], "png": str(rec.png_path),
                               "rendered": rec.rendered, "range_m": round(rec.truth["range_m"], 4),
                               "tags_in_image": sum(all(t["corners_in_image"]) for t in tags)}))
    if preview:
        click.echo(f"contact sheet: {contact_sheet(records, preview)}")
