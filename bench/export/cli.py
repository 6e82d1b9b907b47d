"""``deckmark export coco|bop RUN_DIR -o DIR``: a render folder or bench run as a COCO or BOP data set."""

from __future__ import annotations

from pathlib import Path

import click

_RUN_DIR = click.argument("run_dir", type=click.Path(path_type=Path))
_OPTIONS = [
    click.option("-o", "--out", "out_dir", required=True, type=click.Path(path_type=Path),
                 help="The data set's folder; written whole or not at all."),
    click.option("--force", is_flag=True, help="Replace the output folder if it exists and is not empty."),
    click.option("--link", is_flag=True,
                 help="Hard-link the images that are exported unchanged instead of copying them (copies "
                      "where the file system does not allow links)."),
    click.option("--frames-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
                 help="A bench run's frame cache, where it ran with --frames-dir (default RUN_DIR)."),
    click.option("--arrays", "array_dirs", multiple=True, type=click.Path(exists=True, file_okay=False, path_type=Path),
                 help="Folder with the frames' array specs (<name>.array.json), searched before "
                      "scenarios/markers (repeatable)."),
    click.option("--no-progress", is_flag=True, help="No progress bars."),
]


def _common(fn):
    for option in reversed(_OPTIONS):
        fn = option(fn)
    return _RUN_DIR(fn)


@click.group(name="export")
def cli() -> None:
    """Export a render folder (deckmark render -o OUT) or a bench run (deckmark bench -o OUT) as a
    COCO keypoints or BOP data set. Bad input stops the export before anything is written."""


@cli.command(name="coco", short_help="COCO keypoints: one category per family, 4 corners per tag.")
@_common
def coco(run_dir: Path, out_dir: Path, force: bool, link: bool, frames_dir: Path | None,
         array_dirs: tuple[Path, ...], no_progress: bool) -> None:
    """COCO keypoints: DIR/images/<scenario>_<layout>_<index>_r<range>m.png and
    DIR/annotations/keypoints.json, one category per tag family (the id is the annotation's
    tag_id), each visible tag's 4 corners as keypoints in COCO's pixel convention (the truth's
    + 0.5 px)."""
    from .coco import export_coco

    s = export_coco(run_dir, out_dir, link=link, force=force, frames_dir=frames_dir, array_dirs=array_dirs,
                    progress=not no_progress)
    click.echo(f"wrote {s['out_dir']}: {s['images']} images, {s['annotations']} tag annotations, "
               f"{s['categories']} categories ({s['annotations_file']})")


@cli.command(name="bop", short_help="BOP-scenewise: one object per array, undistorted pinhole images.")
@_common
@click.option("--split", default="test", show_default=True, help="BOP split folder the scenes go into.")
@click.option("--pinhole-scale", type=float, default=1.0, show_default=True,
              help="Focal lengths of the pinhole camera the images are undistorted to, as a multiple of the "
                   "camera's (below 1 keeps more of a wide lens's edge).")
def bop(run_dir: Path, out_dir: Path, force: bool, link: bool, frames_dir: Path | None,
        array_dirs: tuple[Path, ...], no_progress: bool, split: str, pinhole_scale: float) -> None:
    """BOP-scenewise: one object per marker array (its frame the array frame, mm), one scene per
    scenario and layout, images undistorted to a pinhole cam_K, cam_R_m2c / cam_t_m2c from the
    truth's T_cam_array."""
    from .bop import export_bop

    s = export_bop(run_dir, out_dir, split=split, pinhole_scale=pinhole_scale, link=link, force=force,
                   frames_dir=frames_dir, array_dirs=array_dirs, progress=not no_progress)
    click.echo(f"wrote {s['out_dir']}: {s['images']} images in {s['scenes']} scenes, {s['objects']} objects, "
               f"{s['targets']} targets")
