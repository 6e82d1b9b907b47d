"""``deckmark armcost``: emulated JeVois A33 (Cortex-A7) cost of detector configurations.

    deckmark armcost IMAGES... --family tagCustom48h12[0-3] --quad-decimate 2 --nthreads 4 --budget 48hz,256mb
    deckmark armcost IMAGES... --config detector.yaml --min-white-black-diff 20
    deckmark armcost thesis                 # the thesis configuration next to its 48 Hz
    deckmark armcost calibrate IMAGES... --family ... --measured-hz 48
    deckmark armcost build                  # fetch and build once (make test does this)

The first form is also ``deckmark armcost run IMAGES...``. The configuration is the bench's
``DetectorConfig``: ``--config`` reads a YAML/JSON mapping of its fields (or the ``config`` of
a ``deckmark detect --json`` file); options given on the command line replace its fields.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import click

from deckmark.cli import refuse_renamed
from deckmark.errors import DeckmarkError
from deckmark.store import check_output_file

from ..detect.config import CORNER_REFINEMENTS, PARAMETER_HELP, RENAMED_FLAGS, DetectorConfig
from .budget import A33_CLOCK_HZ, A33_CORES, DEFAULT_BUDGET, DEFAULT_IPC, Budget, calibrate_ipc, parse_budget
from .cost import frame_costs, summarize
from .driver import as_config
from .thesis import THESIS_CONFIG, thesis_anchors
from .toolchain import APRILTAG_VERSION, CORTEX_A7_FLAGS, build


class _DefaultRun(click.Group):
    """A group whose first argument, when it is not a sub-command, starts ``run``."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and args[0] not in ("-h", "--help"):
            args = ["run", *args]
        return super().parse_args(ctx, args)


def _budget(budget: str | None, clock: str | None, cores: int | None, ipc: float | None) -> Budget:
    b = parse_budget(budget) if budget else DEFAULT_BUDGET
    if clock:
        if not clock.strip().lower().endswith(("mhz", "ghz")):
            raise DeckmarkError(f"{clock!r}; expected a clock like 1.35ghz or 1350mhz", source="--clock",
                                field="clock")
        b = parse_budget(clock, base=b, source="--clock")
    for option, name, value in (("--cores", "cores", cores), ("--ipc", "ipc", ipc)):
        if value is not None:
            try:
                b = dataclasses.replace(b, **{name: value})
            except DeckmarkError as exc:
                raise DeckmarkError(exc.message, source=option, field=name) from None
    return b


def _read_config_file(path: str) -> dict:
    """The mapping of DetectorConfig fields in a YAML/JSON file (or its ``config`` mapping)."""
    from deckmark.limits import load_document

    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise DeckmarkError(f"cannot read it ({exc.strerror}); expected a YAML or JSON file", source=path,
                            field="config") from None
    data = load_document(raw, source=path, what="detector config")
    if isinstance(data, dict) and isinstance(data.get("config"), dict) and "config_id" in data:
        data = data["config"]      # a `deckmark detect --json` file
    if not isinstance(data, dict):
        raise DeckmarkError(f"expected a mapping of detector settings, got {type(data).__name__}", source=path,
                            field="config")
    return dict(data)


def _configs(config_path: str | None, family: str | None, decimate: tuple, threads: tuple,
             settings: dict) -> list[DetectorConfig]:
    """One DetectorConfig per --decimate x --threads value; options replace the file's fields."""
    base = _read_config_file(config_path) if config_path else {}
    source = config_path or "command line"
    if family is not None:
        base["family"] = family
    elif "family" not in base:
        raise DeckmarkError("no family; give --family NAME or a --config file with a family", source="--family",
                            field="family")
    base.update({k: v for k, v in settings.items() if v is not None})
    decimates = decimate or (base.get("quad_decimate", DetectorConfig.quad_decimate),)
    threads = threads or (base.get("nthreads", DetectorConfig.nthreads),)
    configs = []
    for d in decimates:
        for t in threads:
            config = DetectorConfig.from_dict({**base, "quad_decimate": d, "nthreads": t}, source=source)
            configs.append(as_config(config, source=source))
    return configs


def _settings(sigma, refine_edges, sharpening, bits, min_cluster_pixels, max_nmaxima, critical_angle_deg,
              max_line_fit_mse, min_white_black_diff, deglitch, corner_refinement) -> dict:
    if critical_angle_deg is not None and not 0.0 <= critical_angle_deg <= 90.0:
        raise DeckmarkError(f"expected an angle from 0 to 90 degrees, got {critical_angle_deg:g}",
                            source="command line", field="--critical-angle-deg")
    return {"quad_sigma": sigma, "refine_edges": refine_edges, "decode_sharpening": sharpening,
            "bits_corrected": bits, "min_cluster_pixels": min_cluster_pixels, "max_nmaxima": max_nmaxima,
            "critical_angle_deg": critical_angle_deg,
            "max_line_fit_mse": max_line_fit_mse, "min_white_black_diff": min_white_black_diff,
            "deglitch": deglitch, "corner_refinement": corner_refinement}


def _fmt(v, spec: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return format(v, spec)


def _echo_table(head: list[str], rows: list[list[str]]) -> None:
    """Left-aligned columns as wide as their widest cell."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    click.echo("  ".join(h.ljust(w) for h, w in zip(head, widths)))
    for r in rows:
        click.echo("  ".join(v.ljust(w) for v, w in zip(r, widths)))


def _print_records(records: list[dict], extra: list[tuple[str, str, str]] = ()) -> None:
    cols = [("family", "family", "s"), ("config", "config_id", "s"), ("dec", "quad_decimate", "g"),
            ("thr", "nthreads", "d"),
            ("bits", "bits_corrected", "d"), ("frame", "frame", "d"), ("size", None, "s"),
            ("Minstr_crit", "instructions_critical", ".2f"), ("Minstr_per_thread", "instructions_per_thread", ""), ("fps_Hz", "emulated_fps", ".1f"),
            ("budget_Hz", "budget_hz", "g"), ("margin_Hz", "margin_hz", "+.1f"), ("peak_MB", "peak_rss_mb", ".1f"),
            ("table_MB", "decode_table_mb", ".2f"), ("ids", "detected_ids", "s"), ("fits", "fits_budget", "s"),
            *extra]
    rows = []
    for r in records:
        row = []
        for _, key, spec in cols:
            if key is None:
                row.append(f"{r['width_px']}x{r['height_px']}")
            elif key == "instructions_critical":
                row.append(_fmt(None if r[key] is None else r[key] / 1e6, spec))
            elif key == "instructions_per_thread":
                row.append("/".join(f"{n / 1e6:.2f}" for n in r[key]) if r[key] else "-")
            elif key == "detected_ids":
                row.append(",".join(str(i) for i in r[key]) or "-")
            elif key == "fits_budget":
                row.append("yes" if r[key] else "no")
            elif key == "config_id":
                row.append(r[key][:8])
            else:
                row.append(_fmt(r.get(key), spec))
        rows.append(row)
    _echo_table([h for h, _, _ in cols], rows)
    for r in records:
        if r["reason"]:
            click.echo(f"  {r['family']} config {r['config_id'][:8]} decimate {r['quad_decimate']:g} threads "
                       f"{r['nthreads']} frame {r['frame']}: {r['reason']}")


def _print_summary(summary: list[dict]) -> None:
    head = ["family", "config", "dec", "thr", "bits", "frames", "fps_median_Hz", "fps_min_Hz", "margin_Hz",
            "peak_MB", "margin_MB", "fits"]
    rows = [[s["family"], s["config_id"][:8], f"{s['quad_decimate']:g}", str(s["nthreads"]), str(s["bits_corrected"]),
             str(s["nframes"]),
             _fmt(s["emulated_fps_median"], ".1f"), _fmt(s["emulated_fps_min"], ".1f"), _fmt(s["margin_hz"], "+.1f"),
             _fmt(s["peak_rss_mb_max"], ".1f"), _fmt(s["margin_mb"], "+.1f"), "yes" if s["fits_budget"] else "no"]
            for s in summary]
    _echo_table(head, rows)


def _model_line(budget: Budget) -> str:
    return (f"model: AprilTag {APRILTAG_VERSION} built with {' '.join(CORTEX_A7_FLAGS)}; "
            f"time = critical-path instructions / (IPC {budget.ipc:g} x {budget.clock_hz / 1e9:g} GHz), "
            f"{budget.cores} cores; budget {budget.rate_hz:g} Hz, {budget.memory_mb:g} MB")


_H = PARAMETER_HELP


def _default(name: str, shown=None) -> str:
    return f" (default {getattr(DetectorConfig, name) if shown is None else shown})"


_BUDGET_HELP = ("Frame budget, comma-separated items with units: rate in hz, memory in mb (MiB; also kb, gb), "
                "and optionally clock (mhz, ghz), cores, ipc (default: the thesis camera, 48hz,256mb).")
_CLOCK_HELP = f"Core clock with its unit, e.g. 1.35ghz or 1350mhz (default: the A33's {A33_CLOCK_HZ / 1e9:g} GHz)."
_CORES_HELP = f"Cores the detector threads may run on at once (default: the A33's {A33_CORES})."
_IPC_HELP = (f"Instructions per cycle of one core (default {DEFAULT_IPC:g}, nominal; measure it with "
             f"'deckmark armcost calibrate').")

_common = [
    click.option("--config", "config_path", default=None,
                 help="YAML/JSON mapping of DetectorConfig fields (or a `deckmark detect --json` file); the options "
                      "below replace its fields."),
    click.option("--family", "-f", default=None, help=_H["family"].split("; for aruco")[0] + "."),
    click.option("--quad-decimate", "decimate", type=float, multiple=True,
                 help=_H["quad_decimate"] + " Repeat for several." + _default("quad_decimate", "2")),
    click.option("--nthreads", "threads", type=int, multiple=True,
                 help=_H["nthreads"] + " Repeat for several." + _default("nthreads")),
    click.option("--quad-sigma", "sigma", type=float, default=None, help=_H["quad_sigma"] + _default("quad_sigma", "0")),
    click.option("--refine-edges/--no-refine-edges", default=None, help=_H["refine_edges"] + " (default on)"),
    click.option("--decode-sharpening", "sharpening", type=float, default=None,
                 help=_H["decode_sharpening"] + _default("decode_sharpening")),
    click.option("--bits-corrected", "bits", type=int, default=None,
                 help=_H["bits_corrected"] + _default("bits_corrected")),
    click.option("--min-cluster-pixels", type=int, default=None,
                 help=_H["min_cluster_pixels"] + _default("min_cluster_pixels")),
    click.option("--max-nmaxima", type=int, default=None, help=_H["max_nmaxima"] + _default("max_nmaxima")),
    click.option("--critical-angle-deg", type=float, default=None,
                 help=_H["critical_angle_deg"] + _default("critical_angle_deg",
                                                          f"{DetectorConfig.critical_angle_deg:g}")),
    click.option("--max-line-fit-mse", type=float, default=None,
                 help=_H["max_line_fit_mse"] + _default("max_line_fit_mse", f"{DetectorConfig.max_line_fit_mse:g}")),
    click.option("--min-white-black-diff", type=int, default=None,
                 help=_H["min_white_black_diff"] + _default("min_white_black_diff")),
    click.option("--deglitch/--no-deglitch", default=None, help=_H["deglitch"] + " (default off)"),
    click.option("--corner-refinement", type=click.Choice(CORNER_REFINEMENTS), default=None,
                 help=_H["corner_refinement"] + " Not in the ARM build: costed without it, and flagged."),
    click.option("--budget", default=None, help=_BUDGET_HELP),
    click.option("--clock", default=None, help=_CLOCK_HELP),
    click.option("--cores", type=int, default=None, help=_CORES_HELP),
    click.option("--ipc", type=float, default=None, help=_IPC_HELP),
]


def _with_common(f):
    for opt in reversed(_common):
        f = opt(f)
    return refuse_renamed(RENAMED_FLAGS)(f)


@click.group(cls=_DefaultRun, context_settings={"help_option_names": ["-h", "--help"]})
def cli() -> None:
    """Emulated JeVois A33 cost: the detector's C code run as Cortex-A7 code under qemu-arm, counted."""


@cli.command("run")
@click.argument("images", nargs=-1, required=True)
@_with_common
@click.option("--csv", "csv_path", default=None,
              help="Also write the per-frame records (units in the column names) to this CSV file.")
def run_cmd(images, config_path, family, decimate, threads, budget, clock, cores, ipc, csv_path, **settings) -> None:
    """Fits / does not fit, emulated frame rate and margin, per configuration and frame."""
    if csv_path:
        check_output_file(csv_path, "--csv")
    b = _budget(budget, clock, cores, ipc)
    records = []
    for config in _configs(config_path, family, decimate, threads, _settings(**settings)):
        records += frame_costs(list(images), config, b)
    click.echo(_model_line(b))
    _print_records(records)
    click.echo("")
    click.echo("per configuration (every frame must fit):")
    _print_summary(summarize(records))
    if csv_path:
        import pandas as pd
        from deckmark.store import atomic_path
        with atomic_path(csv_path) as tmp:
            pd.DataFrame(records).to_csv(tmp, index=False)
        click.echo(f"wrote {csv_path}")


@cli.command("thesis")
@click.option("--config", "config_path", default=None,
              help="YAML/JSON mapping of DetectorConfig fields replacing the thesis's (family: the 4-code subset).")
@click.option("--budget", default=None, help=_BUDGET_HELP)
@click.option("--clock", default=None, help=_CLOCK_HELP)
@click.option("--cores", type=int, default=None, help=_CORES_HELP)
@click.option("--ipc", type=float, default=None, help=_IPC_HELP)
def thesis_cmd(config_path, budget, clock, cores, ipc) -> None:
    """The thesis configuration (4-code tagCustom48h12 array, 640x480, 2 bits) next to its 48 Hz."""
    b = _budget(budget, clock, cores, ipc)
    config = THESIS_CONFIG
    if config_path:
        config = DetectorConfig.from_dict({**config.to_dict(), **_read_config_file(config_path)}, source=config_path)
    records = thesis_anchors(b, config=as_config(config, source=config_path or "thesis"))
    click.echo(_model_line(b))
    click.echo("thesis (Nicholson 2022, sec. 3.3): 48 Hz at 640x480 on the A33, 4 of 42,211 codes, 432 KB")
    _print_records(records, [("thesis_Hz", "thesis_hz", "g"), ("implied_IPC", "implied_ipc", ".2f")])


@cli.command("calibrate")
@click.argument("images", nargs=-1, required=True)
@_with_common
@click.option("--measured-hz", type=float, required=True,
              help="Frame rate measured on the real camera for these images, Hz.")
def calibrate_cmd(images, config_path, family, decimate, threads, budget, clock, cores, ipc, measured_hz,
                  **settings) -> None:
    """The IPC that makes the model reproduce a frame rate measured on a real camera for these images."""
    if not (math.isfinite(measured_hz) and measured_hz > 0):
        raise DeckmarkError(f"expected a positive frame rate in Hz, got {measured_hz:g}", source="command line",
                            field="--measured-hz")
    b = _budget(budget, clock, cores, ipc)
    configs = _configs(config_path, family, decimate, threads, _settings(**settings))
    if len(configs) != 1:
        raise DeckmarkError("calibrate takes one configuration; give --decimate and --threads once",
                            source="calibrate", field="decimate")
    records = frame_costs(list(images), configs[0], b)
    crit = [r["instructions_critical"] for r in records if r["instructions_critical"]]
    if not crit:
        raise DeckmarkError(records[0]["reason"] or "nothing counted", source="calibrate", field="family")
    mean = sum(crit) / len(crit)
    ipc_value = calibrate_ipc(mean, measured_hz, b.clock_hz)
    click.echo(f"mean critical path {mean / 1e6:.3f} M instructions per frame over {len(crit)} frames; "
               f"measured {measured_hz:g} Hz at {b.clock_hz / 1e9:g} GHz")
    if records[0]["not_counted"]:
        click.echo(f"note: {records[0]['not_counted']}")
    click.echo(f"IPC = {ipc_value:.3f}   (use --ipc {ipc_value:.3f})")


@cli.command("build")
def build_cmd() -> None:
    """Fetch AprilTag C and build the ARM drivers, host driver and plugin into .cache/armcost/."""
    b = build(quiet=False)
    click.echo(f"armcost build {b.id}: {b.dir}")
