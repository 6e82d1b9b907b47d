"""``deckmark sequence``: a landing-approach scenario rendered frame by frame, detected and filtered."""

from __future__ import annotations

import click


@click.command()
@click.argument("scenario", type=click.Path(dir_okay=False))
@click.option("-o", "--output", "out", required=True, type=click.Path(file_okay=False),
              help="run folder: sequences.parquet, sequence_summary.csv, the parts and their filter states "
                   "(a rerun resumes)")
@click.option("--condition", "conditions", multiple=True,
              help="only this wave condition, e.g. 5.2:4 (Table 5.2, row 4); repeatable")
@click.option("--max-frames", type=click.IntRange(min=1), default=None,
              help="only the first N frames of each sequence")
@click.option("--progress/--no-progress", default=True, show_default=True, help="a line per frame on stderr")
def cli(scenario, out, conditions, max_frames, progress):
    """Render, detect and filter (the thesis's UKF) every sequence of SCENARIO; read it with
    `deckmark report sequence OUT`."""
    from .run import run_sequences

    table = run_sequences(scenario, out, conditions=list(conditions) or None, max_frames=max_frames,
                          progress=progress)
    click.echo(f"{len(table)} frames of {table['condition'].nunique()} sequence(s) in {out}")
