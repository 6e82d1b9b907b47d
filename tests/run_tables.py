"""What "equals a clean run" means for the resume, cache and fault tests: the same three tables
and summary, row for row, apart from the host's timings."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

#: columns that time the host: they differ between any two runs
TIMINGS = {"host_time_s", "host_time_median_s"}


def assert_same_run(a: Path, b: Path, *, summary: bool = True) -> None:
    """The bench run in ``a`` has ``b``'s results, frames and poses tables (and summary.csv)."""
    for name in ("results", "frames", "poses"):
        x, y = pd.read_parquet(a / f"{name}.parquet"), pd.read_parquet(b / f"{name}.parquet")
        drop = [c for c in x.columns if c in TIMINGS]
        pd.testing.assert_frame_equal(x.drop(columns=drop), y.drop(columns=drop))
    if summary:
        x, y = pd.read_csv(a / "summary.csv"), pd.read_csv(b / "summary.csv")
        drop = [c for c in x.columns if c in TIMINGS]
        pd.testing.assert_frame_equal(x.drop(columns=drop), y.drop(columns=drop))
