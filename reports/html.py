"""A self-contained HTML page: the answer first, then the evidence, every table also as CSV.

Plots are embedded as base64 PNG and the style sheet is inline, so the page opens offline
with no external assets. Each table is written beside the page as
``<page stem>.<table name>.csv`` with full precision; the page shows it rounded.
"""

from __future__ import annotations

import base64
import html
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from deckmark.errors import DeckmarkError
from deckmark.store import atomic_write_text

from . import style

CSS = """
body{font-family:'DejaVu Sans',Helvetica,Arial,sans-serif;max-width:1100px;margin:18px auto;padding:0 16px;color:#1a1a1a;background:#fff}
h1{font-size:22px;margin:4px 0 8px}
h2{font-size:17px;margin:26px 0 6px;border-bottom:1px solid #ccc;padding-bottom:3px}
.answer{font-size:17px;background:#eef5fb;border-left:6px solid #0072B2;padding:12px 14px;margin:10px 0}
.verdict-fail{background:#fdf0ea;border-left-color:#D55E00}
.missing{background:#fff8e1;border-left:6px solid #E69F00;padding:8px 12px;margin:8px 0}
.meta{font-size:12px;color:#444}
figure{margin:10px 0 18px}
figure img{max-width:100%;border:1px solid #eee}
figcaption,.caption{font-size:12.5px;color:#333;margin-top:4px}
div.table{overflow-x:auto;margin:6px 0 16px}
table{border-collapse:collapse;font-size:12.5px;margin:6px 0}
summary{cursor:pointer;font-size:12.5px;color:#0072B2}
th,td{border:1px solid #ccc;padding:3px 7px;text-align:right}
th{background:#f3f3f3}
td.text,th.text{text-align:left}
tr.flag td{background:#fdf0ea}
a{color:#0072B2}
div.sheet{display:grid;grid-template-columns:repeat(auto-fill,minmax(320px,1fr));gap:10px;margin:8px 0}
figure.thumb{margin:0}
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


def format_value(value, digits: int = 3) -> str:
    """How a table cell is shown: floats to ``digits`` significant figures, NaN as an em dash."""
    if value is None or value is pd.NA or value is pd.NaT:
        return "—"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if math.isnan(value):
            return "—"
        if math.isinf(value):
            return "∞" if value > 0 else "−∞"
        return f"{value:.{digits}g}"
    return str(value)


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
              flag_column: str | None = None, collapsed: bool = False) -> None:
        """Show a table (rounded) and write it beside the page as CSV (full precision).

        ``flag_column`` names a boolean column whose true rows are highlighted; ``collapsed``
        folds a long table of plotted points under its caption.
        """
        self._claim("table", name)
        self.sections[-1].items.append(_Table(name, frame.reset_index(drop=True), caption, digits or {}, flag_column, collapsed))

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
        return (f"<div class='sheet' id='sheet-{esc(sheet.name)}'>{''.join(cells)}</div>"
                f"<div class='caption'>{esc(sheet.caption)}</div>")

    def _table_html(self, t: _Table, csv_name: str | None) -> str:
        esc = html.escape
        frame = t.frame
        shown = [c for c in frame.columns if c != t.flag_column] if t.flag_column else list(frame.columns)
        text_cols = {c for c in shown if not pd.api.types.is_numeric_dtype(frame[c]) or pd.api.types.is_bool_dtype(frame[c])}
        head = "".join(f"<th class='{'text' if c in text_cols else ''}'>{esc(str(c))}</th>" for c in shown)
        rows = []
        # cells read column by column: a row Series would turn an integer column into floats
        # wherever the row also holds floats (1000 shown as 1e+03)
        columns = {c: list(frame[c].array) for c in shown}
        flags = list(frame[t.flag_column].array) if t.flag_column else [False] * len(frame)
        for i in range(len(frame)):
            flag = bool(flags[i]) if not pd.isna(flags[i]) else False
            cells = "".join(f"<td class='{'text' if c in text_cols else ''}'>{esc(format_value(columns[c][i], t.digits.get(c, 3)))}</td>"
                            for c in shown)
            rows.append(f"<tr class='{'flag' if flag else ''}'>{cells}</tr>")
        link = f" (CSV: <a href='{esc(csv_name)}'>{esc(csv_name)}</a>)" if csv_name else ""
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
