"""``deckmark falsepos -o OUT [--quads N] [--families ...] [--bits 0,1,2,3] [--resume]``.

Puts at least ``--quads`` candidate quads per (family, bits corrected) through libapriltag on
marker-free images (random-cell panels, checkerboards, text, glints, rendered negative frames,
each varied) and reports false positives per quad with exact 95 % intervals next to the
theory. Progress goes to stderr; the table to stdout. Work is written chunk by chunk as it
finishes: rerun the same command to resume; after completion a rerun computes nothing and
prints the same table.

Example: the full measurement, every pairing libapriltag 3.4.5 can build (all but
tagCustom48h12 at 3 bits), in two passes, about 6.8 GB of memory at most; projected by
``bench/speed/fp_speed.py`` at 57 min on 2 idle cores of the dev machine (33 min for the
17 pairings of the default 2048 MiB limit, one pass)::

    deckmark falsepos -o out/falsepos --quads 10000000 --max-decode-table-mb 6400
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import click

from deckmark.errors import DeckmarkError

from . import harness, plan, tables


def split_families(text: str) -> tuple[str, ...]:
    """Comma-separated family specs; commas inside ``[...]`` (a subset's ids) stay with their family."""
    parts, depth, cur = [], 0, []
    for ch in text:
        if ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
    parts.append("".join(cur).strip())
    if depth != 0 or any(not p for p in parts):
        raise DeckmarkError(f"{text!r}; expected family names separated by commas, e.g. "
                            f"'tag36h11,tagCustom48h12[0-3]'", source="--families")
    return tuple(parts)


def parse_bits(text: str) -> tuple[int, ...]:
    """``0,1,2,3`` or ``0-3`` to bits-corrected values (each checked by HarnessConfig)."""
    out = []
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"(-?\d+)\s*-\s*(-?\d+)", part)
        try:
            if m:
                lo, hi = int(m.group(1)), int(m.group(2))
                out.extend(range(lo, hi + 1) if hi >= lo else [lo, hi])
            else:
                out.append(int(part))
        except ValueError:
            raise DeckmarkError(f"{text!r}; expected whole numbers from 0 to 3 separated by commas, e.g. '0,1,2,3'",
                                source="--bits") from None
    return tuple(out)


def parse_count(text: str, option: str) -> int:
    """A whole number, written ``10000000``, ``10_000_000`` or ``1e7``."""
    try:
        v = float(text.replace("_", ""))
    except ValueError:
        raise DeckmarkError(f"{text!r}; expected a whole number such as 10000000 or 1e7", source=option) from None
    if not math.isfinite(v) or v != int(v):
        raise DeckmarkError(f"{text!r}; expected a whole number such as 10000000 or 1e7", source=option)
    return int(v)


def parse_size(text: str, option: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise DeckmarkError(f"{text!r}; expected WIDTHxHEIGHT in pixels, e.g. 640x480", source=option)
    return int(m.group(1)), int(m.group(2))


@click.command(name="falsepos")
@click.option("-o", "--out", "out_dir", type=click.Path(path_type=Path), required=True,
              help="Output folder: chunks/ (the work, as it finishes), sources/, the tables (Parquet + CSV), run.json.")
@click.option("--quads", default=str(plan.DEFAULT_QUADS), show_default=True,
              help="Candidate quads per (family, bits corrected) to reach, a count (1e7 is accepted).")
@click.option("--families", default=",".join(plan.DEFAULT_FAMILIES), show_default=True,
              help="Family names, subsets NAME[ids] or family JSON paths, separated by commas.")
@click.option("--bits", default=",".join(str(b) for b in plan.DEFAULT_BITS), show_default=True,
              help="Bits corrected, 0-3 (libapriltag's limit), separated by commas.")
@click.option("--resume", is_flag=True,
              help="Continue a run: fail if OUT holds no chunk of this configuration (a rerun resumes anyway; "
                   "this guards against a mistyped folder).")
@click.option("--seed", default=plan.DEFAULT_SEED, show_default=True, type=int, help="Seed of the image stream.")
@click.option("--image-size", default="640x480", show_default=True,
              help="Size of every image the detector sees, WIDTHxHEIGHT pixels.")
@click.option("--frames-per-chunk", default=plan.DEFAULT_FRAMES_PER_CHUNK, show_default=True, type=int,
              help="Frames per unit of work written at once, a count.")
@click.option("--workers", default=None, type=int, help="Worker processes, a count (default: one per core).")
@click.option("--max-decode-table-mb", default=plan.DEFAULT_MAX_DECODE_TABLE_MB, show_default=True, type=float,
              help="Most decode-table memory one pass holds, MiB; larger pairings are reported as not run "
                   "(tagStandard41h12 at 3 bits needs 6,356 MiB, tagCustom48h12 at 2 bits 4,454 MiB).")
@click.option("--quad-decimate", default=2.0, show_default=True, type=float,
              help="Quads are searched on the image shrunk by this factor (>= 1).")
@click.option("--quad-sigma", default=0.0, show_default=True, type=float,
              help="Gaussian blur before the quad search, pixels (0 = none).")
@click.option("--refine-edges/--no-refine-edges", default=True, show_default=True,
              help="Snap quad sides to the strongest full-resolution gradient.")
@click.option("--decode-sharpening", default=0.25, show_default=True, type=float,
              help="Sharpening of the sampled bits (dimensionless gain).")
@click.option("--threads", default=1, show_default=True, type=int, help="libapriltag threads per detector.")
@click.option("--scenario", default=str(plan.DEFAULT_SCENARIO), show_default=True,
              type=click.Path(dir_okay=False, path_type=Path),
              help="Scenario whose negative frames (no marker) are rendered as a source.")
@click.option("--rendered-frames", default=plan.DEFAULT_RENDERED_FRAMES, show_default=True, type=int,
              help="Negative frames rendered once and cached (0: synthetic clutter only).")
@click.option("--spp", default=None, type=int, help="Samples per pixel of those renders (default: the scenario's).")
@click.option("--render-size", default=None, help="Size of the renders, WIDTHxHEIGHT (default: the scenario's camera).")
@click.option("--frames-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Folder whose frames/ caches the renders (default OUT/sources); runs may share one.")
@click.option("--no-progress", is_flag=True, help="No progress bars.")
@click.option("--stop-after-chunks", type=int, default=None, hidden=True,
              help="Stop after computing this many chunks (tests an interruption).")
def cli(out_dir: Path, quads: str, families: str, bits: str, resume: bool, seed: int, image_size: str,
        frames_per_chunk: int, workers: int | None, max_decode_table_mb: float, quad_decimate: float,
        quad_sigma: float, refine_edges: bool, decode_sharpening: float, threads: int, scenario: Path,
        rendered_frames: int, spp: int | None, render_size: str | None, frames_dir: Path | None, no_progress: bool,
        stop_after_chunks: int | None) -> None:
    """False positives per candidate quad on marker-free images, per family and bits corrected.

    Writes OUT/fp_rates, fp_by_source, fp_by_hamming, fp_detections, fp_frames and
    decode_memory (each .parquet and .csv) and run.json, and prints the rates next to the
    theory (families.theory: Table 3.1's formula, 4 rotations, exact where offered).
    """
    import os

    width, height = parse_size(image_size, "--image-size")
    config = plan.HarnessConfig(
        families=split_families(families), bits=parse_bits(bits), quads=parse_count(quads, "--quads"),
        seed=seed, width_px=width, height_px=height, frames_per_chunk=frames_per_chunk,
        workers=workers if workers is not None else (os.cpu_count() or 1),
        detector=plan.DetectorSettings(quad_decimate=quad_decimate, quad_sigma=quad_sigma, refine_edges=refine_edges,
                                       decode_sharpening=decode_sharpening, nthreads=threads),
        max_decode_table_mb=max_decode_table_mb, scenario=str(scenario), rendered_frames=rendered_frames, spp=spp,
        render_size=parse_size(render_size, "--render-size") if render_size else None,
        frames_dir=str(frames_dir) if frames_dir else None, progress=not no_progress)
    if rendered_frames > 0 and not scenario.is_file():
        raise DeckmarkError("no such scenario file; expected the scenario whose negative frames are rendered "
                            "(or --rendered-frames 0)", source=str(scenario), field="--scenario")
    result = harness.run(config, out_dir, stop_after_chunks=stop_after_chunks, require_existing=resume,
                         log=lambda line: click.echo(line, err=True))
    click.echo(tables.format_table(result.tables["fp_rates"], config))
    done = sum(r.chunks_computed for r in result.passes)
    rate = [r.quads_per_s for r in result.passes if r.chunks_computed and math.isfinite(r.quads_per_s)]
    speed = f"; {min(rate):,.0f} quads/s (slowest pass, its slowest quad group)" if rate else ""
    state = "complete" if result.complete else "incomplete: rerun the same command to resume"
    click.echo(f"\n{done} chunks computed in this run{speed}; {state}; tables in {out_dir}/fp_rates.csv "
               f"(and .parquet), run.json", err=True)
