"""The console summary of ``deckmark bench``: rows that differ only in a swept setting say so."""

from __future__ import annotations

import pandas as pd

from deckmark.bench.results import format_summary


def _summary(**varying):
    base = dict(layout="tag36h11", family="tag36h11", detector="apriltag", bits_corrected=2, quad_decimate=2.0,
                refine_edges=True, corner_refinement="none", positive_frames=10, recall=1.0, recall_lo=0.69,
                recall_hi=1.0)
    rows = [dict(base), dict(base)]
    for column, values in varying.items():
        for row, value in zip(rows, values):
            row[column] = value
    return pd.DataFrame(rows)


def test_a_swept_setting_is_a_column_and_the_rows_differ():
    text = format_summary(_summary(corner_refinement=["none", "edges"]))
    head, _, *rows = text.splitlines()
    assert "corner refinement" in head
    assert len(rows) == 2 and rows[0] != rows[1]
    assert "none" in rows[0] and "edges" in rows[1]
    assert "recall" in head and "1 [0.69, 1]" in rows[0]


def test_settings_that_differ_only_between_layouts_stay_out():
    table = _summary(layout=["a", "b"], refine_edges=[True, False])
    head = format_summary(table).splitlines()[0]
    assert "refine edges" not in head  # the layout column already tells the rows apart
    both = pd.concat([table, table.assign(refine_edges=[False, True])], ignore_index=True)
    assert "refine edges" in format_summary(both).splitlines()[0]
