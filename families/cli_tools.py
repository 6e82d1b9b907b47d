"""``deckmark families generate | export | theory``: click commands the families group adds.

* ``generate --layout L --min-hamming H [--seed-convention public|official] [--max-codes N]
  -o FILE.json``: the lexicode search with a progress bar; the family JSON is written only
  once the search is done, atomically.
* ``export FAMILY --format json|c|opencv -o PATH``: a family (name, ``NAME[ids]`` subset or
  JSON path) as JSON, as libapriltag C source, or as an OpenCV ArUco dictionary file.
* ``theory FAMILY``: the false-positive rate per bits corrected and libapriltag 3.4.5's
  decode-table memory (formula, and measured where it is under 1 GB).
"""

from __future__ import annotations

from pathlib import Path

import click

from deckmark.errors import DeckmarkError


def _output_path(path: str, suffixes: tuple[str, ...], option: str) -> Path:
    p = Path(path)
    if suffixes and p.suffix.lower() not in suffixes:
        raise DeckmarkError(f"{path!r}; expected a file name ending in {' or '.join(suffixes)}",
                            source=option, field="path")
    if p.exists() and p.is_dir():
        raise DeckmarkError(f"{path!r} is a folder; expected a file name", source=option, field="path")
    return p


@click.command("generate")
@click.option("--layout", "layout_spec", required=True,
              help="classic_N, standard_N, circle_N, custom_<dbwx string> or a dbwx string.")
@click.option("--min-hamming", type=int, required=True,
              help="Minimum Hamming distance h between any two codes, in bits.")
@click.option("--seed-convention", type=click.Choice(["public", "official"]), default="public", show_default=True,
              help="public: seed nbits*10000+h*100+7 (the Java source); official: +min_complexity "
                   "(the AprilTag 3 lists).")
@click.option("--min-complexity", type=int, default=None,
              help="The seed's min_complexity, a whole number >= 0 (official convention: known for the "
                   "official families; classic algorithm: also the fewest rectangles a code needs, "
                   "default min(10, nbits // 3)).")
@click.option("--seed", type=int, default=None, help="An explicit java.util.Random seed (overrides the convention).")
@click.option("--max-codes", type=int, default=None,
              help="Stop after this many accepted codes (default: search the whole walk).")
@click.option("--max-candidates", type=int, default=None,
              help="Stop after this many candidates of the walk (default: all 2**nbits).")
@click.option("--algorithm", type=click.Choice(["apriltag3", "classic"]), default="apriltag3", show_default=True,
              help="classic: the older search of tag16h5/tag25h9/tag36h11 (classic_N layouts only).")
@click.option("--name", default=None, help="Family name (default tag<Kind><nbits>h<h>).")
@click.option("-o", "--output", required=True, help="The family JSON to write.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def generate_cmd(layout_spec, min_hamming, seed_convention, min_complexity, seed, max_codes, max_candidates,
                 algorithm, name, output, quiet):
    """Generate a family with the AprilTag 3 lexicode search and write it as JSON."""
    from tqdm import tqdm

    from .generator import check_params, generate, seed_for
    from .layout import parse_layout

    out = _output_path(output, (".json",), "--output")
    layout = parse_layout(layout_spec, source="--layout")
    check_params(layout, min_hamming, source="--min-hamming")
    for opt, value in (("--max-codes", max_codes), ("--max-candidates", max_candidates)):
        if value is not None and value < 1:
            raise DeckmarkError(f"{value}; expected a whole number >= 1", source=opt, field=opt.lstrip("-"))
    if min_complexity is not None and min_complexity < 0:
        raise DeckmarkError(f"{min_complexity}; expected a whole number >= 0", source="--min-complexity",
                            field="min_complexity")
    if seed is not None and not -(1 << 63) <= seed < (1 << 63):
        raise DeckmarkError(f"{seed}; expected a Java long (-2**63 to 2**63 - 1)", source="--seed", field="seed")
    if seed is None and algorithm == "apriltag3":
        seed_for(layout, min_hamming, seed_convention, min_complexity)  # validates before the long run
    total = 1 << layout.nbits
    if max_candidates is not None:
        total = min(total, max_candidates)
    bar = tqdm(total=total, unit="cand", unit_scale=True, disable=quiet, desc=layout.family_name(min_hamming))
    last = [0]

    def progress(done: int, ncodes: int) -> None:
        bar.update(done - last[0])
        last[0] = done
        bar.set_postfix(codes=ncodes, refresh=False)

    try:
        family = generate(layout, min_hamming, name=name, seed=seed, seed_convention=seed_convention,
                          min_complexity=min_complexity, max_codes=max_codes, max_candidates=max_candidates,
                          algorithm=algorithm, progress=progress)
    finally:
        bar.close()
    from .family import save_family

    save_family(family, out)
    g = family.generator
    click.echo(f"{family.name}: {family.ncodes} codes, seed {g['seed']} ({g['seed_convention']}), "
               f"{g['candidates_tested']} candidates{' (complete)' if g['complete'] else ''} -> {out}")


@click.command("export")
@click.argument("family_spec")
@click.option("--format", "fmt", type=click.Choice(["json", "c", "opencv"]), required=True,
              help="json: deckmark family file; c: libapriltag family .c/.h; opencv: cv2.aruco dictionary (square, non-reversed layouts).")
@click.option("-o", "--output", required=True,
              help="json: FILE.json; c: a folder for <name>.c/.h; opencv: FILE.yml/.yaml/.json (cv::FileStorage).")
@click.option("--minimal-header", is_flag=True,
              help="c: also write a minimal apriltag.h (the PyPI wheel ships no headers).")
@click.option("--orientation", type=click.Choice(["opencv", "apriltag"]), default="opencv", show_default=True,
              help="opencv: as OpenCV's DICT_APRILTAG_* (the tag turned 180 degrees); apriltag: as libapriltag draws it.")
def export_cmd(family_spec, fmt, output, minimal_header, orientation):
    """Export a family as JSON, libapriltag C source or an OpenCV ArUco dictionary."""
    from . import export
    from .registry import load_family

    family = load_family(family_spec)
    if fmt == "json":
        paths = [export.export_json(family, _output_path(output, (".json",), "--output"))]
    elif fmt == "c":
        out = Path(output)
        if out.exists() and not out.is_dir():
            raise DeckmarkError(f"{output!r} is a file; expected a folder for the .c and .h files",
                                source="--output", field="path")
        paths = export.export_c(family, out, with_minimal_header=minimal_header)
    else:
        path = _output_path(output, (".yml", ".yaml", ".json"), "--output")
        paths = [export.write_opencv_dictionary(family, path, orientation=orientation)]
    for p in paths:
        click.echo(str(p))


@click.command("theory")
@click.argument("family_spec")
@click.option("-k", "--bits-corrected", "ks", type=int, multiple=True,
              help="Bits corrected to tabulate (repeatable); default 0..(h-1)//2 for the false-positive "
                   "rate and 0..3 for memory.")
@click.option("--measure/--no-measure", default=True, show_default=True,
              help="Build a real detector (child process) where the table is predicted under 1 GB.")
@click.option("--csv", "csv_path", default=None, help="Also write the memory rows as CSV.")
def theory_cmd(family_spec, ks, measure, csv_path):
    """False-positive rate vs bits corrected, and libapriltag 3.4.5's decode-table memory."""
    from deckmark.store import atomic_write_text

    from . import theory
    from .registry import load_family

    family = load_family(family_spec)
    csv_out = _output_path(csv_path, (".csv",), "--csv") if csv_path else None
    fp_ks = list(ks) if ks else list(range((family.h - 1) // 2 + 1))
    for k in fp_ks:
        if k < 0 or k > family.nbits:
            raise DeckmarkError(f"{k}; expected 0 to nbits = {family.nbits}", source="--bits-corrected",
                                field="bits_corrected")
    click.echo(f"{family.name}: nbits {family.nbits}, h {family.h}, {family.ncodes} codes")
    click.echo("bits_corrected  fp_rate_pct   fp_rate_4rot_pct  (4rot: the detector tries 4 rotations; upper bound)")
    for row in theory.false_positive_table(family.nbits, family.ncodes, fp_ks):
        click.echo(f"{row['bits_corrected']:>14d}  {row['fp_rate_pct']:<12.4e}  {row['fp_rate_4rot_pct']:.4e}")
    mem_ks = list(ks) if ks else [0, 1, 2, 3]
    rows = theory.decode_memory_rows([family], mem_ks, measure=measure)
    click.echo("bits_corrected  table_mb      measured_mb   status")
    for r in rows:
        meas = "-" if r["measured_rss_growth_mb"] is None else f"{r['measured_rss_growth_mb']:.3f}"
        click.echo(f"{r['bits_corrected']:>14d}  {r['table_mb']:<12.3f}  {meas:<12}  {r['status']}"
                   + (f" ({r['note']})" if r["note"] else ""))
    if csv_out is not None:
        import csv
        import io

        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
        atomic_write_text(csv_out, buf.getvalue())
        click.echo(str(csv_out))


generate = generate_cmd
export = export_cmd
theory = theory_cmd
