"""What every report says about its data: provenance for captions and the run block."""

from __future__ import annotations

import pandas as pd

from . import measure
from .html import Report, format_value
from .load import RUN_KEYS, BenchData


def _text(value) -> str:
    if isinstance(value, dict):
        return ", ".join(f"{k}={_text(v)}" for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return ", ".join(_text(v) for v in value)
    return format_value(value, 6)


def _values(runs: list[dict], key: str) -> str:
    vals = sorted({_text(r[key]) for r in runs if key in r and r[key] is not None})
    return ", ".join(vals) if vals else "not recorded"


def provenance(data: BenchData, frames: pd.DataFrame | None = None) -> str:
    """One sentence: scenario(s), frames (with/without marker), camera(s), image size, spp, variant.

    Counts are of distinct ``frame_id`` in ``frames`` (default: all frames read).
    """
    frames = data.frames if frames is None else frames
    if frames.empty:
        return "no frames"
    unique = frames.drop_duplicates(["scenario", "frame_id"])
    n_pos = int((~unique["is_negative"]).sum())
    n_neg = int(unique["is_negative"].sum())
    scen = ", ".join(sorted(map(str, unique["scenario"].unique())))
    cams = ", ".join(sorted(f"{c} {w}x{h}" for c, w, h in
                            unique[["camera", "width_px", "height_px"]].drop_duplicates().itertuples(index=False)))
    counts = " and ".join(t for t in (f"{n_pos} rendered frames with the marker" if n_pos else "",
                                      (f"{n_neg} without" if n_pos else f"{n_neg} rendered frames without the marker")
                                      if n_neg else "") if t)
    return (f"scenario {scen}; {counts}; camera {cams}; "
            f"{_values(data.runs, 'spp')} samples per pixel; render variant {_values(data.runs, 'render_variant')}; "
            f"machine {_values(data.runs, 'machine')}")


def fill_meta(report: Report, data: BenchData) -> None:
    """The run block: folders read, run.json fields, table sizes; and what is missing."""
    report.meta("results folders", ", ".join(map(str, data.sources)))
    for key in RUN_KEYS:
        report.meta(f"run.json {key}", _values(data.runs, key))
    extra = sorted({k for r in data.runs for k in r} - set(RUN_KEYS) - {"folder"})
    for key in extra:
        report.meta(f"run.json {key}", _values(data.runs, key))
    report.meta("frames.parquet rows", len(data.frames))
    for name in ("results", "poses", "summary"):
        table = getattr(data, name)
        report.meta(f"{name} rows", "absent" if table is None else len(table))
    for text in data.missing:
        report.note_missing(text)
    report.footer = plain_text(measure.__doc__.split("\n\n", 1)[1].strip())


def plain_text(doc: str) -> str:
    """A docstring as a reader sees it: reST's ``literals`` and :role:`targets` without their marks."""
    import re

    doc = re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", doc)
    doc = re.sub(r"``([^`]+)``", r"\1", doc)
    # a docstring's line breaks are the source's width, not the page's: lines of a paragraph or
    # of a list item are joined, so the text wraps to the page
    out = []
    for block in doc.split("\n\n"):
        lines: list[str] = []
        for line in block.splitlines():
            if lines and not line.lstrip().startswith("- "):
                lines[-1] += " " + line.strip()
            else:
                lines.append(line.strip())
        out.append("\n".join(lines))
    return "\n\n".join(out)


def detector_settings(frames: pd.DataFrame) -> str:
    """One sentence per detector: the settings it ran at, as every comparing report states them."""
    if frames.empty or "detector" not in frames.columns:
        return "Detector settings: not recorded."
    parts = []
    shown = [c for c in ("family", "bits_corrected", "quad_decimate", "quad_sigma", "refine_edges",
                         "decode_sharpening", "nthreads", "corner_refinement") if c in frames.columns]
    for detector, g in frames.groupby("detector", sort=True):
        settings = []
        for c in shown:
            if detector != "apriltag" and c in ("bits_corrected", "quad_decimate", "quad_sigma", "refine_edges",
                                                "decode_sharpening"):
                continue  # libapriltag's settings: an OpenCV detector does not read them
            values = sorted({_text(v) for v in g[c].dropna()})
            settings.append(f"{c}={'/'.join(values)}")
        if detector in ("aruco", "charuco"):
            params = sorted({str(v) for v in g.get("aruco_params", pd.Series(dtype=str)).dropna() if str(v)})
            settings.append(f"OpenCV DetectorParameters {' / '.join(params)}" if params else
                            "OpenCV DetectorParameters not recorded (runs before sub-pixel refinement was the default)")
        parts.append(f"{detector}: {', '.join(settings)}")
    return ("Detector settings compared (each detector at the project's best-practice defaults unless the scenario "
            "set them: libapriltag as the thesis ran it, OpenCV ArUco with CORNER_REFINE_SUBPIX): "
            + "; ".join(parts) + ".")


def frame_rate_basis(frames: pd.DataFrame) -> str:
    """What the emulated rates assume: threads, cores, clock and IPC, and where the IPC comes from."""
    emulated = frames[pd.to_numeric(frames.get("emulated_fps"), errors="coerce").notna()] if "emulated_fps" in frames else frames.iloc[:0]
    if emulated.empty:
        return "No frame was emulated on the A33 model."

    def values(col: str, fmt=_text) -> str:
        if col not in emulated.columns:
            return "not recorded"
        vals = sorted({fmt(v) for v in emulated[col].dropna()})
        return "/".join(vals) if vals else "not recorded"

    clock = values("emulated_clock_hz", lambda v: f"{float(v) / 1e9:.3g} GHz")
    return (f"Emulated JeVois A33 rates: {len(emulated)} frames; detector threads {values('nthreads')}, "
            f"cores {values('emulated_cores')}, clock {clock}, IPC {values('emulated_ipc')} "
            f"({values('emulated_ipc_source')}); time = critical-path Cortex-A7 instructions / (IPC x clock).")


def numeric_targets(table: pd.DataFrame) -> pd.DataFrame:
    """The emulated target's columns (``measure.TARGET_COLUMNS``, joined as text) as numbers where
    each row holds one value, so that the page shows ``1.35 GHz``, not ``1350000000.0``."""
    out = table.copy()
    for c in measure.TARGET_COLUMNS:
        if c in out.columns and c != "emulated_ipc_source":
            values = pd.to_numeric(out[c], errors="coerce")
            if values.notna().all():
                out[c] = values
    return out
