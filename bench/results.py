"""The bench's tables on disk: result parts (the unit of resumption) and the merged tables.

Layout of an output folder::

    OUT/parts/<part_id>/{results,frames,poses}.parquet   # one (configuration, frame chunk) each
    OUT/results.parquet  OUT/frames.parquet  OUT/poses.parquet
    OUT/summary.csv  OUT/recall_vs_range.csv  OUT/hamming_tradeoff.csv  OUT/pose_by_wave.csv
    OUT/run.json  OUT/scenario.json

A part's id is the content hash of everything that produced it (the bench's code version,
the configuration, the frames' content hashes, the pose methods and cost options), so a
rerun finds finished parts and does not redo or rewrite them. A part is written into a
temporary folder and renamed into place: it is either all there or not at all. The merged
tables are rebuilt on every run from the parts of that run's plan, in the plan's order, each
written atomically; parts of an earlier, different plan are left in place and not merged.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Iterable

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from deckmark.store import (atomic_path, atomic_write_text, content_hash, report_redo, verify_manifest,
                            write_manifest)

from .schema import FRAMES, POSES, RESULTS

PART_TABLES = ("results", "frames", "poses")

# Columns the bench adds to the schema's (allowed: the schema fixes names, not the whole set).
EXTRA = {
    "results": {
        "layout": ("string", "layout name in the scenario (config ids are per layout)"),
        "on_tag_id": ("int64", "false detection: id of the array tag it sits on (-1: none)"),
    },
    "frames": {
        "layout": ("string", "layout name in the scenario"),
        "frame_index": ("int64", "position of the frame in the scenario's expansion"),
        "wrong_ids": ("int64", "false detections sitting on a tag of the array (a wrong id)"),
        "nedges": ("int64", "libapriltag's edge count (-1 for other detectors)"),
        "nsegments": ("int64", "libapriltag's segment count (-1 for other detectors)"),
        "wave_kind": ("string", "deck motion: 'regular', 'irregular' or 'none'"),
        "wave_amplitude_m": ("float64", "model-scale wave amplitude of the deck motion, metres (0 = none)"),
        "motion_time_s": ("float64", "time in the deck motion at which the frame was taken, seconds"),
        "deck_roll_deg": ("float64", "deck roll at that time, degrees"),
        "deck_pitch_deg": ("float64", "deck pitch at that time, degrees"),
        "deck_heave_m": ("float64", "deck heave at that time, metres (up)"),
        "emulated": ("bool", "the frame's cost was emulated (armcost sample)"),
        "instructions_critical_path": ("float64", "emulated Cortex-A7 instructions on the critical path"),
        "armcost_reason": ("string", "why the emulated configuration does not fit, then what the cost leaves out ('' if it fits and all is counted)"),
    },
    "poses": {
        "layout": ("string", "layout name in the scenario"),
        "tags_used": ("int64", "tags the pose method used"),
        "ambiguous": ("bool", "the solver flagged the pose as ambiguous"),
    },
}

# frames.parquet's emulated-cost flags are missing (NA) on frames that were not emulated.
NULLABLE_BOOL = {"fits_budget"}


def table_columns(table: str) -> dict[str, tuple[str, str]]:
    """The columns of a bench table: the schema's, then the bench's extra ones."""
    base = {"results": RESULTS, "frames": FRAMES, "poses": POSES}[table]
    return {**base, **EXTRA[table]}


# Part ids include the columns and their types, so a part written with others is never mixed in.
SCHEMA_ID = content_hash({t: [[c, d] for c, (d, _) in table_columns(t).items()] for t in PART_TABLES})


_ARROW = {"string": pa.string(), "int64": pa.int64(), "float64": pa.float64(), "bool": pa.bool_()}


def _check_rows(table: str, rows: list[dict[str, Any]], cols: dict) -> None:
    for row in rows:
        missing = [c for c in cols if c not in row]
        if missing:
            raise ValueError(f"{table} row lacks column(s) {missing}")


def to_arrow(table: str, rows: Iterable[dict[str, Any]]) -> pa.Table:
    """Rows as an Arrow table with exactly the table's columns and types (how parts are written)."""
    cols = table_columns(table)
    rows = list(rows)
    _check_rows(table, rows, cols)
    arrays = []
    for name, (dtype, _) in cols.items():
        values = [row[name] for row in rows]
        if dtype == "bool":
            values = [None if v is None or v is pd.NA else bool(v) for v in values]
        arrays.append(pa.array(values, type=_ARROW[dtype]))
    return pa.Table.from_arrays(arrays, names=list(cols))


def normalize(table: str, df: pd.DataFrame) -> pd.DataFrame:
    """The table's columns, in order, with their pandas dtypes (``fits_budget`` nullable)."""
    cols = table_columns(table)
    out = {}
    for name, (dtype, _) in cols.items():
        col = df[name]
        if dtype == "bool":
            out[name] = col.astype("boolean") if name in NULLABLE_BOOL else col.astype(bool)
        elif dtype == "string":
            out[name] = col.astype("string")
        else:
            out[name] = col.astype(dtype)
    return pd.DataFrame(out, columns=list(cols))


def to_table(table: str, rows: Iterable[dict[str, Any]]) -> pd.DataFrame:
    """Rows as a DataFrame with exactly the table's columns, in order, with their dtypes."""
    return normalize(table, to_arrow(table, rows).to_pandas())


def parts_dir(out_dir: str | os.PathLike) -> Path:
    return Path(out_dir) / "parts"


def part_path(out_dir: str | os.PathLike, part_id: str) -> Path:
    return parts_dir(out_dir) / part_id


PART_FILES = [f"{t}.parquet" for t in PART_TABLES]


def part_done(out_dir: str | os.PathLike, part_id: str) -> bool:
    """Whether the part is written and its files are those its manifest lists.

    A part folder whose files fail the check (truncated, replaced, manifest missing) is
    reported once and moved aside to ``parts/.failed/``, so the part is scored again and
    nothing is deleted.
    """
    path = part_path(out_dir, part_id)
    if not path.is_dir():
        return False
    problems = verify_manifest(path, PART_FILES)
    if not problems:
        return True
    aside = parts_dir(out_dir) / ".failed"
    aside.mkdir(parents=True, exist_ok=True)
    try:
        os.rename(path, Path(tempfile.mkdtemp(prefix=f"{part_id}.", dir=aside)) / part_id)
    except FileNotFoundError:
        return part_done(out_dir, part_id)  # another worker moved it first
    report_redo(f"result part parts/{part_id}", problems)
    return False


def write_part(out_dir: str | os.PathLike, part_id: str, tables: dict[str, pa.Table]) -> bool:
    """Write one part atomically, with its manifest; returns False (writing nothing) if it exists."""
    final = part_path(out_dir, part_id)
    if part_done(out_dir, part_id):
        return False
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{part_id}.", dir=final.parent))
    try:
        for name in PART_TABLES:
            pq.write_table(tables[name], tmp / f"{name}.parquet")
        write_manifest(tmp, PART_FILES)
        try:
            os.rename(tmp, final)
        except OSError:
            # Another worker finished the same part first (same inputs, same content).
            if part_done(out_dir, part_id):
                return False
            raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return True


def read_parts(out_dir: str | os.PathLike, part_ids: list[str]) -> dict[str, pd.DataFrame]:
    """The parts, concatenated in the order given (the scenario's order, not finish order)."""
    tables: dict[str, list[pa.Table]] = {t: [] for t in PART_TABLES}
    for pid in part_ids:
        for t in PART_TABLES:
            tables[t].append(pq.read_table(part_path(out_dir, pid) / f"{t}.parquet"))
    out = {}
    for t in PART_TABLES:
        merged = pa.concat_tables(tables[t]) if tables[t] else to_arrow(t, [])
        out[t] = normalize(t, merged.to_pandas())
    return out


def write_parquet(path: str | os.PathLike, df: pd.DataFrame) -> Path:
    with atomic_path(path) as tmp:
        df.to_parquet(tmp, index=False)
    return Path(path)


def write_csv(path: str | os.PathLike, df: pd.DataFrame) -> Path:
    return atomic_write_text(path, df.to_csv(index=False, float_format="%.6g"))


def format_summary(summary: pd.DataFrame) -> str:
    """The summary as a plain text table for the terminal: a few key columns, and every detector
    setting (``schema.CONFIG``) that differs between rows of one layout."""
    if summary.empty:
        return "(no configurations scored)"
    from .schema import CONFIG

    # every setting the scenario sweeps, beside the layout: rows that differ only there must not look alike
    within = summary.groupby("layout") if "layout" in summary else [(None, summary)]
    swept = [c for c in CONFIG if c in summary and c not in ("family", "bits_corrected", "quad_decimate")
             and any(g[c].astype(str).nunique() > 1 for _, g in within)]
    cols = [c for c in ("layout", "family", *swept, "bits_corrected", "quad_decimate", "positive_frames", "recall",
                        "max_reliable_range_m", "min_range_m", "trans_err_p95_m", "rot_err_p95_deg",
                        "false_positives_per_mquad", "emulated_frames", "emulated_fps_median", "fits_budget")
            if c in summary]
    view = summary[cols].copy()
    # a figure with its 95 % interval, as summary.csv holds it (*_lo, *_hi)
    for c in cols:
        if f"{c}_lo" in summary and f"{c}_hi" in summary:
            view[c] = [f"{v:.3g} [{lo:.3g}, {hi:.3g}]" if pd.notna(v) else "-"
                       for v, lo, hi in zip(summary[c], summary[f"{c}_lo"], summary[f"{c}_hi"])]

    def fmt(v: Any) -> str:
        if v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v)):
            return "-"
        if isinstance(v, float):
            return f"{v:.3g}"
        return str(v)

    cells = [[fmt(v) for v in row] for row in view.itertuples(index=False)]
    heads = [c.replace("_", " ") for c in cols]
    widths = [max(len(h), *(len(r[i]) for r in cells)) for i, h in enumerate(heads)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(heads, widths))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in cells]
    return "\n".join(lines)
