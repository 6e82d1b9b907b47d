"""``deckmark bench SCENARIO.yaml [-o OUT] [--frames N] [--scheduler ADDR] [--plan [--json]]``."""

from __future__ import annotations

from pathlib import Path

import click

from deckmark.render.cli import SppParam


@click.command(name="bench")
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Output folder (default out/<scenario name>).")
@click.option("--frames", type=int, default=None,
              help="Frames with the marker per layout, a count (default: the scenario's). Sampled stratified, "
                   "never truncated: N frames over a grid of G points take the whole grid N // G times and the "
                   "N mod G left at distinct points chosen from the seed so that every value of every grid axis "
                   "gets as many frames as the others of its axis, within one (a multiple of G repeats each "
                   "point N / G times, as before).")
@click.option("--negatives", type=int, default=None,
              help="Frames without a marker, a count; 0 for none (default: the scenario's).")
@click.option("--spp", type=SppParam(), default=None,
              help="Render samples per pixel, a count, or 'auto': the fewest keeping the Monte Carlo noise "
                   "under the scenario's target_noise_ratio of the sensor's noise, from pilot renders of the "
                   "nearest and farthest frames, once per run (kept in OUT/spp_auto/) (default: the "
                   "scenario's spp, else each scene's render.spp).")
@click.option("--target-noise-ratio", type=click.FloatRange(0.0, 10.0, min_open=True), default=None,
              help="With spp auto: Monte Carlo noise over sensor noise, rms, dimensionless (default: the "
                   "scenario's target_noise_ratio, 0.4).")
@click.option("--scheduler", default=None, metavar="ADDR",
              help="Dask scheduler address (tcp://host:8786); default an in-process local cluster.")
@click.option("--workers", type=int, default=None,
              help="Worker threads of the local cluster, a count (default: one per core); ignored with --scheduler.")
@click.option("--frames-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Folder whose frames/ caches the rendered frames (default OUT); runs may share one.")
@click.option("--no-progress", is_flag=True, help="No progress bars.")
@click.option("--plan", "show_plan", is_flag=True,
              help="Print the plan and write nothing: frames per layout and per bin (every grid value, every range "
                   "bin, negatives too), the expected 95 % interval width per bin and the bins too small for a "
                   "verdict, and the wall time on this machine from a few calibration renders and detector runs "
                   "timed now (in a temporary folder). Honours --frames, --negatives, --spp and --workers.")
@click.option("--json", "as_json", is_flag=True, help="With --plan: print the plan as JSON.")
@click.option("--until-decided", is_flag=True,
              help="After the run, add frames to every grid point whose recall is not decided against the "
                   "scenario's summary.recall_threshold (its 95 % Clopper-Pearson interval straddles it, or it "
                   "holds fewer than 10 frames), round after round, until every point is decided or "
                   "--frame-budget is spent; resumable; OUT/adaptive.json lists the rounds.")
@click.option("--frame-budget", type=int, default=None,
              help="With --until-decided: frames with the marker per layout over all rounds, a count.")
def cli(scenario: Path, out_dir: Path | None, frames: int | None, negatives: int | None, spp: int | str | None,
        target_noise_ratio: float | None, scheduler: str | None, workers: int | None, frames_dir: Path | None, no_progress: bool, show_plan: bool,
        as_json: bool, until_decided: bool, frame_budget: int | None) -> None:
    """Render, detect and score a scenario; write tidy results.

    Writes OUT/results.parquet, frames.parquet, poses.parquet, summary.csv,
    recall_vs_range.csv, hamming_tradeoff.csv, pose_by_wave.csv, run.json and scenario.json,
    and prints the summary. An
    interrupted run, rerun with the same arguments, does only what is missing.

    With --plan nothing is rendered into OUT and nothing is written: it prints what the
    run would do and how long it would take here.
    """
    from deckmark.errors import DeckmarkError
    from deckmark.scenario import load_scenario

    if as_json and not show_plan:
        raise DeckmarkError("--json prints the plan; expected it together with --plan", source="--json")
    if (frame_budget is not None) != until_decided:
        raise DeckmarkError("--until-decided and --frame-budget go together; expected both or neither",
                            source="--frame-budget" if frame_budget is not None else "--until-decided")
    if until_decided and (show_plan or frames_dir is not None):
        raise DeckmarkError("--until-decided keeps its frames in OUT/frames and runs; expected it without "
                            "--plan and --frames-dir", source="--until-decided")
    sc = load_scenario(scenario)
    if target_noise_ratio is not None:
        sc = sc.model_copy(update={"target_noise_ratio": float(target_noise_ratio)})
    if show_plan:
        _print_plan(sc, frames=frames, negatives=negatives, spp=spp, workers=workers, scheduler=scheduler,
                    as_json=as_json)
        return

    import pandas as pd

    from .results import format_summary
    from .sweep import run_scenario

    out = out_dir if out_dir is not None else Path("out") / sc.name
    if until_decided:
        from .adaptive import run_until_decided

        record = run_until_decided(sc, out, frame_budget=frame_budget, frames=frames, negatives=negatives, spp=spp,
                                   scheduler=scheduler, workers=workers, progress=not no_progress)
        click.echo(format_summary(pd.read_csv(out / "summary.csv")))
        added = sum(r["frames"] for r in record["rounds"])
        click.echo(f"\n{'decided' if record['decided'] else 'not decided'}: {record['reason']}; "
                   f"{record['frames_per_layout']} frames per layout ({added} added in {len(record['rounds'])} "
                   f"top-up(s)); open points: {record['open_points'] or 'none'}")
        click.echo(f"results: {out / 'results.parquet'}\nrounds: {out / 'adaptive.json'}")
        return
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


def _print_plan(sc, *, frames: int | None, negatives: int | None, spp: int | None, workers: int | None,
                scheduler: str | None, as_json: bool) -> None:
    import json

    from .plan import format_plan, plan_report, plan_to_dict

    if frames is not None or negatives is not None:
        sc = sc.with_frames(frames, negatives)
    report = plan_report(sc, spp=spp, workers=workers)
    if as_json:
        click.echo(json.dumps(plan_to_dict(report), indent=1))
    else:
        click.echo(format_plan(report))
    if scheduler:
        # a remote cluster's workers are not known here: the figure is for this machine
        click.echo("note: the wall time is for the local cluster on this machine, not for --scheduler "
                   f"{scheduler}", err=True)
