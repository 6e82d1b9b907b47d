"""``deckmark bench SCENARIO.yaml [-o OUT] [--frames N] [--scheduler ADDR]``."""

from __future__ import annotations

from pathlib import Path

import click


@click.command(name="bench")
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Output folder (default out/<scenario name>).")
@click.option("--frames", type=int, default=None,
              help="Frames with the marker per layout, a count (default: the scenario's).")
@click.option("--negatives", type=int, default=None,
              help="Frames without a marker, a count; 0 for none (default: the scenario's).")
@click.option("--spp", type=int, default=None,
              help="Render samples per pixel, a count (default: the scenario's, else the render's).")
@click.option("--scheduler", default=None, metavar="ADDR",
              help="Dask scheduler address (tcp://host:8786); default an in-process local cluster.")
@click.option("--workers", type=int, default=None,
              help="Worker threads of the local cluster, a count (default: one per core); ignored with --scheduler.")
@click.option("--frames-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Folder whose frames/ caches the rendered frames (default OUT); runs may share one.")
@click.option("--no-progress", is_flag=True, help="No progress bars.")
def cli(scenario: Path, out_dir: Path | None, frames: int | None, negatives: int | None, spp: int | None,
        scheduler: str | None, workers: int | None, frames_dir: Path | None, no_progress: bool) -> None:
    """Render, detect and score a scenario; write tidy results.

    Writes OUT/results.parquet, frames.parquet, poses.parquet, summary.csv,
    recall_vs_range.csv, hamming_tradeoff.csv, pose_by_wave.csv, run.json and scenario.json,
    and prints the summary. An
    interrupted run, rerun with the same arguments, does only what is missing.
    """
    from deckmark.scenario import load_scenario

    from .results import format_summary
    from .sweep import run_scenario

    sc = load_scenario(scenario)
    out = out_dir if out_dir is not None else Path("out") / sc.name
    result = run_scenario(sc, out, frames=frames, negatives=negatives, scheduler=scheduler, spp=spp,
                          frames_dir=frames_dir, progress=not no_progress, workers=workers)
    click.echo(format_summary(result.summary))
    click.echo(f"\n{len(result.tables['frames'])} frame x configuration rows; "
               f"{result.frames_rendered} frames rendered, {result.parts_written} parts scored, "
               f"{result.parts_skipped} found done")
    reasons = result.tables["frames"]["armcost_reason"].dropna()
    unavailable = sorted({r for r in reasons if r.startswith("armcost unavailable")})
    if unavailable:
        click.echo(f"warning: no emulated A33 cost: {unavailable[0]}", err=True)
    click.echo(f"results: {out / 'results.parquet'}\nsummary: {out / 'summary.csv'}")
