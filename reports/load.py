"""Read one or more bench output folders into tables the reports use.

A bench run writes ``results.parquet``, ``frames.parquet``, ``poses.parquet`` and
``summary.csv`` (columns: :mod:`deckmark.bench.schema`) and, optionally, ``run.json`` with
the run's metadata (scenario, frames, spp, render_variant, machine). ``frames.parquet`` is
required; a missing other table is recorded in :attr:`BenchData.missing` so that a report
can say which part it cannot show. A table that is there must have every documented column.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from deckmark.bench import schema
from deckmark.errors import DeckmarkError

RUN_KEYS = ("scenario", "frames", "spp", "render_variant", "machine")


@dataclass
class BenchData:
    """The tables of one or more bench runs, concatenated.

    Attributes
    ----------
    sources : list of Path
        The folders read.
    frames : DataFrame
        ``frames.parquet`` rows (always present, may be empty).
    results, poses, summary : DataFrame or None
        The other tables; None when a folder lacked them.
    runs : list of dict
        Each folder's ``run.json`` (with ``folder`` added); empty where none was written.
    missing : list of str
        What was absent, in words.
    """

    sources: list[Path]
    frames: pd.DataFrame
    results: pd.DataFrame | None
    poses: pd.DataFrame | None
    summary: pd.DataFrame | None
    runs: list[dict] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)

    @property
    def positives(self) -> pd.DataFrame:
        return self.frames[~self.frames["is_negative"].astype(bool)]

    @property
    def negatives(self) -> pd.DataFrame:
        return self.frames[self.frames["is_negative"].astype(bool)]


def _read_table(path: Path, table: str) -> pd.DataFrame:
    try:
        if path.suffix == ".csv":
            frame = pd.read_csv(path)
        else:
            frame = pd.read_parquet(path)
    except Exception as exc:  # pyarrow and pandas raise many types for a damaged file
        raise DeckmarkError(f"cannot be read as a {table} table: {exc}", source=str(path)) from None
    absent = schema.check_columns(table, frame.columns)
    if absent:
        raise DeckmarkError(f"missing column(s) {absent}; a bench {table} table has the columns of "
                            f"deckmark.bench.schema.{table.upper()}", source=str(path), field=absent[0])
    return frame


def _read_run(path: Path) -> dict:
    from deckmark.limits import load_json_document

    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise DeckmarkError(f"cannot read it ({exc.strerror or exc.__class__.__name__})", source=str(path)) from None
    # not UTF-8, nested too deep or not JSON: one line naming the file
    run = load_json_document(raw, source=str(path), what="run metadata")
    if not isinstance(run, dict):
        raise DeckmarkError("expected a JSON object with the run's metadata "
                            f"(keys such as {list(RUN_KEYS)})", source=str(path))
    return run


def load_results(*folders: str | Path) -> BenchData:
    """Read bench output folders (validated before anything is computed).

    Raises
    ------
    DeckmarkError
        A folder is not there, lacks ``frames.parquet``, or a table lacks a documented column.
    """
    if not folders:
        raise DeckmarkError("expected at least one bench output folder", field="RESULTS")
    parts: dict[str, list[pd.DataFrame]] = {"frames": [], "results": [], "poses": [], "summary": []}
    runs, missing, sources = [], [], []
    files = {"frames": "frames.parquet", "results": "results.parquet", "poses": "poses.parquet", "summary": "summary.csv"}
    for folder in folders:
        folder = Path(folder)
        if not folder.is_dir():
            raise DeckmarkError("no such folder; expected a bench output folder holding frames.parquet",
                                source=str(folder), field="RESULTS")
        sources.append(folder)
        for table, name in files.items():
            path = folder / name
            if not path.exists():
                if table == "frames":
                    raise DeckmarkError("no frames.parquet here; expected a bench output folder "
                                        "(frames.parquet, results.parquet, poses.parquet, summary.csv)",
                                        source=str(folder), field="RESULTS")
                missing.append(f"{folder}/{name} is not there")
                continue
            parts[table].append(_read_table(path, table))
        run_path = folder / "run.json"
        if run_path.exists():
            runs.append({**_read_run(run_path), "folder": str(folder)})
        else:
            missing.append(f"{folder}/run.json is not there (render samples per pixel, variant and machine unknown)")

    def concat(table):
        return pd.concat(parts[table], ignore_index=True) if parts[table] else None

    frames = _booleans(concat("frames"), ("is_negative", "array_detected", "fits_budget", "refine_edges"))
    results = _booleans(concat("results"), ("detected", "wrong_id"))
    poses = _booleans(concat("poses"), ("pose_ok", "flip"))
    return BenchData(sources=sources, frames=frames, results=results, poses=poses,
                     summary=concat("summary"), runs=runs, missing=missing)


def _booleans(table: pd.DataFrame | None, columns) -> pd.DataFrame | None:
    # nullable booleans (NA) would make masks fail; an unknown flag counts as not set
    if table is not None:
        for column in columns:
            table[column] = table[column].fillna(False).astype(bool)
    return table
