"""``deckmark report KIND RESULTS... -o report.html``: one sub-command per report kind."""

from __future__ import annotations

import math
from pathlib import Path

import click

from deckmark.errors import DeckmarkError
from deckmark.units import parse_length

from .style import POSE_AXES


def _length(value: str, option: str) -> float:
    try:
        return parse_length(value)
    except DeckmarkError as exc:
        raise DeckmarkError(exc.message, source="command line", field=option) from None


def _envelope(range_min: str | None, range_max: str | None) -> tuple[float | None, float | None]:
    """The range span (m); an end given as None stays open."""
    lo = None if range_min is None else _length(range_min, "--range-min")
    hi = None if range_max is None else _length(range_max, "--range-max")
    if lo is not None and hi is not None and not 0 <= lo < hi:
        raise DeckmarkError(f"range envelope {range_min} .. {range_max}; expected 0 <= min < max",
                            source="command line", field="--range-min")
    return lo, hi


def _camera(value: str):
    """A ``--camera`` value: a preset name or a camera file; its errors name the option."""
    from deckmark.camera import load_camera

    try:
        return load_camera(value)
    except DeckmarkError as exc:
        if exc.field:  # an error inside the file names the file and its field already
            raise
        raise DeckmarkError(f"{value!r}: {exc.message}", source="command line", field="--camera") from None


def _check_out(out: str) -> Path:
    path = Path(out)
    if path.suffix.lower() not in (".html", ".htm"):
        raise DeckmarkError("expected an output file ending in .html", source=out, field="-o")
    return path


def _positive(value: float, option: str) -> float:
    if not (value > 0 and math.isfinite(value)):
        raise DeckmarkError(f"{value}; expected a positive finite number", source="command line", field=option)
    return value


def _fraction(value: float, option: str) -> float:
    if not 0 < value <= 1:
        raise DeckmarkError(f"{value}; expected a fraction in (0, 1]", source="command line", field=option)
    return value


_results = click.argument("results", nargs=-1, required=True, type=click.Path(file_okay=False))
_out = click.option("-o", "--output", "out", required=True, help="report file (.html); tables go beside it as CSV")
_LENGTH = "a length with its unit: m, cm, mm, in or ft"
_budget = click.option("--budget-hz", type=float, default=48.0, show_default=True,
                       help="emulated JeVois A33 frame-rate budget, Hz (the thesis ran at 48 Hz)")
_min_recall = click.option("--min-recall", type=float, default=0.95, show_default=True,
                           help="recall that counts as reliable, a fraction in (0, 1]")
_rmin = click.option("--range-min", default="1m", show_default=True,
                     help=f"near end of the range envelope, camera to array centre; {_LENGTH}")
_rmax = click.option("--range-max", default="5m", show_default=True,
                     help=f"far end of the range envelope; {_LENGTH}")
_pose_axis = click.option("--pose-axis", type=click.Choice(POSE_AXES), default="clip", show_default=True,
                          help="pose-error axes: clip (outliers drawn as marked points at the top edge), log or linear")


def _done(path: Path, report) -> None:
    click.echo(f"wrote {path} and {len(report.tables)} CSV tables beside it")


@click.group("report")
def cli() -> None:
    """HTML reports from bench output folders (each with frames.parquet, results.parquet, poses.parquet)."""


@cli.command("layout")
@_results
@_out
@_rmin
@_rmax
@_budget
@_min_recall
@_pose_axis
def layout_cmd(results, out, range_min, range_max, budget_hz, min_recall, pose_axis):
    """Which marker layout covers the range envelope within the frame-rate budget."""
    from .layout import build_layout_report
    from .load import load_results

    path = _check_out(out)
    lo, hi = _envelope(range_min, range_max)
    budget_hz, min_recall = _positive(budget_hz, "--budget-hz"), _fraction(min_recall, "--min-recall")
    data = load_results(*results)
    report = build_layout_report(data, range_min_m=lo, range_max_m=hi, budget_hz=budget_hz, min_recall=min_recall,
                                 pose_axis=pose_axis)
    _done(report.write(path), report)


@cli.command("sweep")
@_results
@_out
@_budget
@click.option("--range-min", default=None, help=f"only frames at or beyond this range (default: no limit); {_LENGTH}")
@click.option("--range-max", default=None, help=f"only frames up to this range (default: no limit); {_LENGTH}")
@_pose_axis
def sweep_cmd(results, out, budget_hz, range_min, range_max, pose_axis):
    """Recall and pose error against emulated frame rate for every detector configuration."""
    from .load import load_results
    from .sweep import build_sweep_report

    path = _check_out(out)
    lo, hi = _envelope(range_min, range_max)
    budget_hz = _positive(budget_hz, "--budget-hz")
    data = load_results(*results)
    report = build_sweep_report(data, budget_hz=budget_hz, range_min_m=lo, range_max_m=hi, pose_axis=pose_axis)
    _done(report.write(path), report)


@cli.command("lens")
@_results
@_out
@_rmin
@_rmax
@_min_recall
@click.option("--cell-size", default="2.4in", show_default=True,
              help="cell side of the marker's largest tag (the thesis's 24-inch tagCustom48h12 array: 24 in / 10 "
                   f"cells); {_LENGTH}")
@click.option("--marker-width", default="24in", show_default=True, help=f"total width of the marker; {_LENGTH}")
@click.option("--array", "array_name", default=None, help="measure the threshold on this layout only (layout or array_name)")
@click.option("--camera", "cameras", multiple=True, help="extra candidate: a camera preset or YAML/JSON file (repeatable)")
@click.option("--inner-width", default=None,
              help="a nested array's smallest tag that still decodes up close, total width: the minimum range "
                   f"counts the array as seen while it is whole in view; {_LENGTH}")
@click.option("--sensor-width", default="4.8mm", show_default=True,
              help=f"the sensor's active width, for focal lengths in mm (the AR0135: 1280 x 3.75 um); {_LENGTH}")
@_pose_axis
def lens_cmd(results, out, range_min, range_max, min_recall, cell_size, marker_width, array_name, cameras,
             inner_width, sensor_width, pose_axis):
    """Camera and lens sizing: px/bit threshold, range against focal length, candidate cameras."""
    from .lens import build_lens_report
    from .load import load_results

    path = _check_out(out)
    lo, hi = _envelope(range_min, range_max)
    cell, width = _length(cell_size, "--cell-size"), _length(marker_width, "--marker-width")
    min_recall = _fraction(min_recall, "--min-recall")
    extra = [_camera(c) for c in cameras]
    data = load_results(*results)
    names = set(data.frames["array_name"].dropna().astype(str)) - {""}
    if "layout" in data.frames.columns:
        names |= set(data.frames["layout"].dropna().astype(str))
    if array_name is not None and array_name not in names:
        raise DeckmarkError(f"layout {array_name!r} is not in the data; expected one of {sorted(names)}",
                            source="command line",
                            field="--array")
    inner = _length(inner_width, "--inner-width") if inner_width is not None else None
    if inner is not None and not 0 < inner < width:
        raise DeckmarkError(f"{inner_width!r}; expected a width smaller than the marker's ({marker_width})",
                            source="command line", field="--inner-width")
    report = build_lens_report(data, cell_m=cell, marker_width_m=width, range_min_m=lo, range_max_m=hi,
                               min_recall=min_recall, array_name=array_name, cameras=extra,
                               inner_marker_width_m=inner,
                               sensor_width_mm=1e3 * _length(sensor_width, "--sensor-width"), pose_axis=pose_axis)
    _done(report.write(path), report)


@cli.command("thesis")
@_results
@_out
def thesis_cmd(results, out):
    """Side by side with the thesis (Nicholson 2022): Table 3.1, wave tables, accuracy within 5 m, 48 Hz."""
    from .load import load_results
    from .thesis import build_thesis_report

    path = _check_out(out)
    data = load_results(*results)
    report = build_thesis_report(data)
    _done(report.write(path), report)


@cli.command("detectors")
@_results
@click.option("-o", "--output", "out", default=None,
              help="report file (.html; default RESULTS/detectors.html of the first folder); tables go beside it as CSV")
@_budget
@_min_recall
def detectors_cmd(results, out, budget_hz, min_recall):
    """Detectors compared on the same frames: range, accuracy, false positives, host and ARM time, per family."""
    from .detectors import build_detectors_report
    from .load import load_results

    path = _check_out(out if out is not None else str(Path(results[0]) / "detectors.html"))
    budget_hz, min_recall = _positive(budget_hz, "--budget-hz"), _fraction(min_recall, "--min-recall")
    data = load_results(*results)
    report = build_detectors_report(data, budget_hz=budget_hz, min_recall=min_recall)
    _done(report.write(path), report)


@cli.command("sequence")
@click.argument("run", type=click.Path(file_okay=False))
@_out
def sequence_cmd(run, out):
    """Landing approaches as time series (a bench/sequence run folder): timelines, Table 5.3 like-for-like,
    the Table 6.1 landings."""
    from .sequence import build_sequence_report

    path = _check_out(out)
    report = build_sequence_report(run)
    _done(report.write(path), report)
