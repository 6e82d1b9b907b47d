"""``deckmark render SCENE.yaml... -o OUT``: frames with ground truth, and a contact-sheet preview."""

from __future__ import annotations

import json
import math

import click

from deckmark.errors import DeckmarkError
from deckmark.limits import MAX_FRAMES_PER_LAYOUT, MAX_IMAGE_SIDE_PX, MAX_SAMPLES_PER_PIXEL, load_document

from .variant import KNOWN_VARIANTS


def _split(item: str, option: str, form: str) -> tuple[str, str]:
    key, sep, value = item.partition("=")
    if not sep or not key.strip():
        raise DeckmarkError(f"expected {form}, got {item!r}", source=option)
    return key.strip(), value


def _value(text: str, option: str, field: str):
    """A command-line value read as YAML (``3``, ``24in``, ``[1.0, 2.0]``, ``null``)."""
    try:
        return load_document(text, source=option, what="value")
    except DeckmarkError:
        raise DeckmarkError(f"expected a YAML value (a number, a string such as 24in, or a list [a, b]), "
                            f"got {text!r}", source=option, field=field) from None


def _grid(sets: tuple[str, ...], sweeps: tuple[str, ...], width: int | None, height: int | None) -> dict[str, list]:
    """--set, --width and --height as one-value axes, then the --sweep axes (which win on the same field)."""
    grid: dict[str, list] = {}
    for item in sets:
        key, value = _split(item, "--set", "FIELD=VALUE (e.g. pose.range_m=3m)")
        grid[key] = [_value(value, "--set", key)]
    if width is not None:
        grid["camera.width_px"] = [width]
    if height is not None:
        grid["camera.height_px"] = [height]
    for item in sweeps:
        key, values = _split(item, "--sweep", "FIELD=V1,V2,... (e.g. pose.range_m=2m,3m)")
        if any(not v.strip() for v in values.split(",")):
            raise DeckmarkError(f"an empty value in {item!r}; expected FIELD=V1,V2,... (e.g. pose.range_m=2m,3m)",
                                source="--sweep", field=key)
        grid[key] = [_value(v, "--sweep", key) for v in values.split(",")]
    # the product is counted before a scene is made for each point of it
    total = math.prod(len(v) for v in grid.values())
    if total > MAX_FRAMES_PER_LAYOUT:
        raise DeckmarkError(f"the sweep is {total:,} frames per scene; expected at most {MAX_FRAMES_PER_LAYOUT:,}",
                            source="--sweep")
    return grid


class SppParam(click.ParamType):
    """``--spp``: a whole number of samples per pixel, or ``auto``."""

    name = "N|auto"

    def convert(self, value, param, ctx):
        if isinstance(value, int) or str(value).strip().lower() == "auto":
            return value if isinstance(value, int) else "auto"
        try:
            n = int(str(value).strip())
        except ValueError:
            n = None
        if n is None or not 1 <= n <= MAX_SAMPLES_PER_PIXEL:
            self.fail(f"expected a whole number of samples per pixel from 1 to {MAX_SAMPLES_PER_PIXEL} or 'auto', "
                      f"got {value!r}", param, ctx)
        return n


@click.command(name="render")
@click.argument("scenes", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("-o", "--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Output folder; frames go to OUT/frames/<id>.{exr,png,json}.")
@click.option("--spp", type=SppParam(), default=None,
              help="Samples per pixel, or 'auto': the fewest keeping the Monte Carlo noise under "
                   "--target-noise-ratio of the sensor's, from pilot renders once per group of frames "
                   "that differ only in pose (default: the scene's render.spp).")
@click.option("--target-noise-ratio", type=click.FloatRange(0.0, 10.0, min_open=True), default=None,
              help="With --spp auto: Monte Carlo noise over sensor noise, rms, dimensionless "
                   "(default: the scene's render.target_noise_ratio, 0.4).")
@click.option("--variant", type=click.Choice(KNOWN_VARIANTS), default=None,
              help="Mitsuba variant (default: $DECKMARK_RENDER_VARIANT, else CUDA with a GPU, else LLVM, else scalar).")
@click.option("--width", type=click.IntRange(1, MAX_IMAGE_SIDE_PX), default=None,
              help="Image width in pixels; the camera's intrinsics are rescaled (keep the camera's aspect "
                   "ratio: give --height too unless it stays the same).")
@click.option("--height", type=click.IntRange(1, MAX_IMAGE_SIDE_PX), default=None, help="Image height in pixels (see --width).")
@click.option("--set", "sets", multiple=True, metavar="FIELD=VALUE",
              help="Override a dotted scene field, e.g. --set pose.range_m=3m (repeatable). Lengths (*_m) take "
                   "a unit (m, cm, mm, in, ft; a bare number is metres); angles (*_deg) are degrees.")
@click.option("--sweep", "sweeps", multiple=True, metavar="FIELD=V1,V2,...",
              help="Render every value of a field, same units as --set (repeatable: the grid is the product).")
@click.option("--preview", "preview", type=click.Path(dir_okay=False), default=None,
              help="Also write a contact sheet PNG of every frame to this file.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def cli(scenes, out_dir, spp, target_noise_ratio, variant, width, height, sets, sweeps, preview, quiet):
    """Render SCENE.yaml files (see scenarios/render/) into OUT/frames/<id>.{exr,png,json}.

    Every scene is validated before anything renders. Frames already rendered are not rendered
    again; an interrupted run resumes. Prints one JSON line per frame (frame_id, scene, png,
    rendered, range_m, tags_in_image).
    """
    from deckmark.store import check_output_file

    from .batch import contact_sheet, render_batch, scene_grid

    if preview:  # -o is checked by render_batch, before any frame too
        check_output_file(preview, "--preview")
    grid = _grid(sets, sweeps, width, height)
    specs = [spec for path in scenes for spec in scene_grid(path, grid)]
    records = render_batch(specs, out_dir, spp=spp, progress=not quiet, variant=variant,
                           target_noise_ratio=target_noise_ratio)
    for rec in records:
        tags = rec.truth.get("tags", [])
        click.echo(json.dumps({"frame_id": rec.frame_id, "scene": rec.truth["scene"]["name"], "png": str(rec.png_path),
                               "rendered": rec.rendered, "range_m": round(rec.truth["range_m"], 4),
                               "tags_in_image": sum(all(t["corners_in_image"]) for t in tags)}))
    if preview:
        click.echo(f"contact sheet: {contact_sheet(records, preview)}")
