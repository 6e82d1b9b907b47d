"""A self-contained HTML page: the answer first, then the evidence, every table also as CSV.

Plots are embedded as base64 PNG and the style sheet is inline, so the page opens offline
with no external assets. Each table is written beside the page as
``<page stem>.<table name>.csv`` with full precision; the page shows it rounded.
"""

from __future__ import annotations

import base64
import html
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from deckmark.errors import DeckmarkError
from deckmark.store import atomic_write_text

from . import style

CSS = """
body{font-family:'DejaVu Sans',Helvetica,Arial,sans-serif;max-width:1300px;margin:18px auto;padding:0 16px;color:#1a1a1a;background:#fff}
h1{font-size:22px;margin:4px 0 8px}
h2{font-size:17px;margin:26px 0 6px;border-bottom:1px solid #ccc;padding-bottom:3px}
.answer{font-size:17px;background:#eef5fb;border-left:6px solid #0072B2;padding:12px 14px;margin:10px 0}
.verdict-fail{background:#fdf0ea;border-left-color:#D55E00}
.missing{background:#fff8e1;border-left:6px solid #E69F00;padding:8px 12px;margin:8px 0}
.meta{font-size:12px;color:#444}
figure{margin:10px 0 18px}
figure img{max-width:100%;box-sizing:border-box;border:1px solid #eee}
figcaption,.caption{font-size:12.5px;color:#333;margin-top:4px}
div.table{margin:6px 0 16px;max-width:100%}
table{border-collapse:collapse;font-size:12px;margin:6px 0;max-width:100%}
summary{cursor:pointer;font-size:12.5px;color:#0072B2}
th,td{border:1px solid #ccc;padding:3px 5px;text-align:right;overflow-wrap:anywhere}
th{font-weight:600;font-size:11.5px;background:#f3f3f3}
td.text,th.text{text-align:left}
tr.flag td{background:#fdf0ea}
a{color:#0072B2}
div.sheet{display:grid;grid-template-columns:repeat(auto-fill,minmax(320px,1fr));gap:10px;margin:8px 0}
figure.thumb{margin:0}
p.sheet-head{font-weight:600;margin:14px 0 4px}
figure.thumb img{width:100%}
pre.defs{font-size:12px;white-space:pre-wrap;font-family:inherit;color:#333}
"""


@dataclass
class _Figure:
    name: str
    png: bytes
    caption: str


@dataclass
class _Table:
    name: str
    frame: pd.DataFrame
    caption: str
    digits: dict[str, int]
    flag_column: str | None
    collapsed: bool = False
    shown: list[str] | None = None


@dataclass
class _Sheet:
    name: str
    thumbs: list          # reports.sheet.Thumb: image (JPEG bytes), caption, frame_id
    caption: str


@dataclass
class _Section:
    title: str
    intro: str = ""
    items: list = field(default_factory=list)


# a column's unit from its name's ending, for numbers that need an SI prefix (1.35 GHz, 369 nm)
UNIT_SUFFIXES = {"_hz": "Hz", "_s": "s", "_m": "m", "_px": "px", "_b": "B", "_bytes": "B"}


def unit_of(column: str) -> str:
    """The SI unit a column's name ends in (``emulated_clock_hz`` -> ``Hz``), '' when none."""
    name = str(column).lower()
    for suffix in ("_lo", "_hi"):
        name = name.removesuffix(suffix)
    return next((u for s, u in UNIT_SUFFIXES.items() if name.endswith(s)), "")


def format_value(value, digits: int = 3, unit: str = "") -> str:
    """How a table cell is shown: numbers by :func:`style.number` (``digits`` significant figures,
    engineering notation outside 0.001-9999, with ``unit`` and an SI prefix there), integers with
    thousands separators, NaN as an em dash. Inside that range the unit is left to the header."""
    if value is None or value is pd.NA or value is pd.NaT:
        return "—"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return f"{int(value):,}" if abs(int(value)) >= 100_000 else str(int(value))
    if isinstance(value, (float, np.floating)):
        text = style.number(float(value), digits)
        # a power of ten in a column with a unit reads better as a prefix of that unit
        return style.number(float(value), digits, unit) if unit and "× 10" in text else text
    return str(value)


def display_columns(frame: pd.DataFrame, shown: list[str]) -> list[tuple[str, list[str]]]:
    """The page's columns: (header, source columns); ``X`` with ``X_lo`` and ``X_hi`` shown becomes
    one column ``X [95 %]`` whose cells read ``value [lo, hi]`` (the CSV keeps the three)."""
    present = set(shown)
    merged = {c for c in shown if f"{c}_lo" in present and f"{c}_hi" in present}
    inner = {f"{c}_{end}" for c in merged for end in ("lo", "hi")}
    return [((f"{c} [95 %]" if c in merged else c), ([c, f"{c}_lo", f"{c}_hi"] if c in merged else [c]))
            for c in shown if c not in inner]


def cell_text(values: list, digits: int, unit: str = "") -> str:
    """A page cell from its source values: one value, or ``value [lo, hi]``."""
    if len(values) == 1:
        return format_value(values[0], digits, unit)
    v, lo, hi = (format_value(x, digits, unit) for x in values)
    return v if v == "—" else f"{v} [{lo}, {hi}]"


class Report:
    """Build a report page section by section, then :meth:`write` it (atomically)."""

    def __init__(self, kind: str, title: str):
        self.kind = kind
        self.title = title
        self.answer_text: str = ""
        self.answer_ok: bool = True
        self.missing: list[str] = []
        self.meta_rows: list[tuple[str, str]] = []
        self.sections: list[_Section] = []
        self._names: set[str] = set()
        self.footer: str = ""

    # -- content --------------------------------------------------------------------------
    def answer(self, sentence: str, *, ok: bool = True) -> None:
        """The first-screen answer (recommendation or verdict), one or two sentences."""
        self.answer_text = sentence
        self.answer_ok = ok

    def note_missing(self, text: str) -> None:
        """Say what the data lacks for part of the report (shown under the answer)."""
        if text not in self.missing:
            self.missing.append(text)

    def meta(self, key: str, value) -> None:
        self.meta_rows.append((key, format_value(value, 6)))

    def section(self, title: str, intro: str = "") -> None:
        self.sections.append(_Section(title, intro))

    def _claim(self, kind: str, name: str) -> None:
        if not name.replace("_", "").replace("-", "").isalnum():
            raise ValueError(f"{kind} name {name!r} must be letters, digits, '-' or '_'")
        if (kind, name) in self._names:
            raise ValueError(f"{kind} name {name!r} used twice")
        self._names.add((kind, name))
        if not self.sections:
            self.section("Evidence")

    def figure(self, name: str, fig, caption: str) -> None:
        """Embed a matplotlib figure with a caption saying what was measured, on what and how."""
        self._claim("figure", name)
        self.sections[-1].items.append(_Figure(name, style.png_bytes(fig), caption))

    def table(self, name: str, frame: pd.DataFrame, caption: str, *, digits: dict[str, int] | None = None,
              flag_column: str | None = None, collapsed: bool = False, shown: list[str] | None = None) -> None:
        """Show a table (rounded) and write it beside the page as CSV (full precision, every column).

        ``flag_column`` names a boolean column whose true rows are highlighted; ``collapsed``
        folds a long table of plotted points under its caption; ``shown`` names the columns the
        page shows (default all), so that a wide table fits the page while its CSV keeps the rest.
        """
        self._claim("table", name)
        frame = frame.reset_index(drop=True)
        if shown is not None:
            unknown = [c for c in shown if c not in frame.columns]
            if unknown:
                raise ValueError(f"table {name!r}: shown column(s) {unknown} not in the table")
        self.sections[-1].items.append(_Table(name, frame, caption, digits or {}, flag_column, collapsed,
                                              list(shown) if shown is not None else None))

    def sheet(self, name: str, thumbs: list, caption: str) -> None:
        """Embed a grid of frame thumbnails (``reports.sheet.Thumb``), each with its own caption."""
        self._claim("sheet", name)
        self.sections[-1].items.append(_Sheet(name, list(thumbs), caption))

    def paragraph(self, text: str) -> None:
        if not self.sections:
            self.section("Evidence")
        self.sections[-1].items.append(str(text))

    # -- output ---------------------------------------------------------------------------
    @property
    def tables(self) -> dict[str, pd.DataFrame]:
        return {item.name: item.frame for s in self.sections for item in s.items if isinstance(item, _Table)}

    @property
    def sheets(self) -> dict[str, list]:
        """Sheet name -> its thumbnails."""
        return {item.name: item.thumbs for s in self.sections for item in s.items if isinstance(item, _Sheet)}

    @property
    def figures(self) -> dict[str, str]:
        """Figure name -> caption."""
        return {item.name: item.caption for s in self.sections for item in s.items if isinstance(item, _Figure)}

    def csv_path(self, html_path: str | Path, name: str) -> Path:
        html_path = Path(html_path)
        return html_path.with_name(f"{html_path.stem}.{name}.csv")

    def render_html(self, csv_names: dict[str, str] | None = None) -> str:
        esc = html.escape
        out = ["<!DOCTYPE html>", "<html lang='en'><head><meta charset='utf-8'>",
               f"<title>{esc(self.title)}</title><style>{CSS}</style></head><body>",
               f"<h1>{esc(self.title)}</h1>"]
        klass = "answer" if self.answer_ok else "answer verdict-fail"
        out.append(f"<div class='{klass}' id='answer'>{esc(self.answer_text or 'No answer could be drawn from this data.')}</div>")
        for text in self.missing:
            out.append(f"<div class='missing'>Missing: {esc(text)}</div>")
        if self.meta_rows:
            cells = "".join(f"<tr><th class='text'>{esc(k)}</th><td class='text'>{esc(v)}</td></tr>" for k, v in self.meta_rows)
            out.append(f"<details class='meta'><summary>Run and data</summary><table>{cells}</table></details>")
        for section in self.sections:
            out.append(f"<h2>{esc(section.title)}</h2>")
            if section.intro:
                out.append(f"<p>{esc(section.intro)}</p>")
            for item in section.items:
                if isinstance(item, str):
                    out.append(f"<p>{esc(item)}</p>")
                elif isinstance(item, _Sheet):
                    out.append(self._sheet_html(item))
                elif isinstance(item, _Figure):
                    data = base64.b64encode(item.png).decode("ascii")
                    out.append(f"<figure id='fig-{item.name}'><img alt='{esc(item.name)}' src='data:image/png;base64,{data}'>"
                               f"<figcaption>{esc(item.caption)}</figcaption></figure>")
                else:
                    out.append(self._table_html(item, (csv_names or {}).get(item.name)))
        if self.footer:
            out.append(f"<h2>How the figures were measured</h2><pre class='defs'>{esc(self.footer)}</pre>")
        out.append("</body></html>")
        return "\n".join(out)

    @staticmethod
    def _sheet_html(sheet: _Sheet) -> str:
        esc = html.escape
        cells = []
        for t in sheet.thumbs:
            data = base64.b64encode(t.image).decode("ascii")
            cells.append(f"<figure class='thumb' data-frame='{esc(t.frame_id)}'><img alt='frame {esc(t.frame_id)}' "
                         f"src='data:image/jpeg;base64,{data}'><figcaption>{esc(t.caption)}</figcaption></figure>")
        return (f"<p class='sheet-head'>{esc(sheet.caption)}</p>"
                f"<div class='sheet' id='sheet-{esc(sheet.name)}'>{''.join(cells)}</div>")

    def _table_html(self, t: _Table, csv_name: str | None) -> str:
        esc = html.escape
        frame = t.frame
        base = t.shown if t.shown is not None else list(frame.columns)
        columns = display_columns(frame, [c for c in base if c != t.flag_column])
        text_cols = {c for c in frame.columns
                     if not pd.api.types.is_numeric_dtype(frame[c]) or pd.api.types.is_bool_dtype(frame[c])}

        def header(text: str) -> str:
            # a break opportunity after each underscore: long column names wrap instead of widening the page
            return esc(text).replace("_", "_<wbr>")

        head = "".join(f"<th class='{'text' if src[0] in text_cols else ''}'>{header(h)}</th>" for h, src in columns)
        rows = []
        # cells read column by column: a row Series would turn an integer column into floats
        # wherever the row also holds floats (1000 shown as 1e+03)
        values = {c: list(frame[c].array) for _, src in columns for c in src}
        flags = list(frame[t.flag_column].array) if t.flag_column else [False] * len(frame)
        for i in range(len(frame)):
            flag = bool(flags[i]) if not pd.isna(flags[i]) else False
            cells = "".join(f"<td class='{'text' if src[0] in text_cols else ''}'>"
                            f"{esc(cell_text([values[c][i] for c in src], t.digits.get(src[0], 3), unit_of(src[0])))}</td>"
                            for _, src in columns)
            rows.append(f"<tr class='{'flag' if flag else ''}'>{cells}</tr>")
        notes = []
        if any(len(src) == 3 for _, src in columns):
            notes.append("[95 %]: the value and its 95 % interval [lo, hi] (the CSV's X, X_lo, X_hi)")
        if t.shown is not None and len(t.shown) < len(frame.columns):
            notes.append(f"{len(frame.columns) - len(t.shown)} more columns in the CSV")
        link = f" (CSV: <a href='{esc(csv_name)}'>{esc(csv_name)}</a>{'; ' + esc('; '.join(notes)) if notes else ''})" \
            if csv_name else (f" ({esc('; '.join(notes))})" if notes else "")
        body = f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
        if t.collapsed:
            body = f"<details><summary>the table ({len(frame)} rows)</summary>{body}</details>"
        return f"<div class='table' id='table-{t.name}'>{body}<div class='caption'>{esc(t.caption)}{link}</div></div>"

    def write(self, path: str | Path) -> Path:
        """Write the page and its CSV tables; each file atomically, the page last."""
        path = Path(path)
        if path.suffix.lower() not in (".html", ".htm"):
            raise DeckmarkError("expected an output file ending in .html", source=str(path), field="-o")
        if path.exists() and path.is_dir():
            raise DeckmarkError("is a folder; expected an .html file name", source=str(path), field="-o")
        csv_names = {}
        texts = {}
        for name, frame in self.tables.items():
            csv = self.csv_path(path, name)
            texts[csv] = frame.to_csv(index=False)
            csv_names[name] = csv.name
        page = self.render_html(csv_names)
        for target, text in [*texts.items(), (path, page)]:
            atomic_write_text(target, text)
            # the spine's temporary files are private (0600); a report is meant to be shared
            os.chmod(target, 0o644)
        return path
