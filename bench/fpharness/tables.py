"""The negatives run's tables, its run.json and the text table the command line prints.

One row per observation, units in the column names:

``fp_rates``       one row per (family, bits_corrected): quads, false positives, the rate per
                   quad with its exact 95 % interval, the theory, and whether they agree
``fp_by_source``   one row per (family, bits_corrected, source_kind, source_detail): the detail
                   is a panel sheet's layout (the family whose layout it is, or a generic grid),
                   a rendered frame's id, or the kind again
``fp_by_hamming``  one row per (family, bits_corrected, hamming) that fired
``fp_detections``  one row per false detection
``fp_frames``      one row per (quad group, frame): the frame's source, variation and quads
``decode_memory``  one row per (family, bits_corrected): the decode table, predicted and measured

Rates are ``deckmark.stats.clopper_pearson`` intervals. Theory: ``families.theory``'s
``false_positive_rate`` with 1 rotation (the thesis's Table 3.1 formula) and 4 (the detector
tries every rotation; a union bound), and ``false_positive_rate_exact`` for families of at
most 26 bits. A verdict compares the detector's theory (exact where offered, else 4
rotations) with the measured interval; ``verdict_table_3_1`` does the same for Table 3.1's
formula.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import pandas as pd

from deckmark.stats import clopper_pearson
from deckmark.store import atomic_path, atomic_write_text, write_json

from .plan import (COUNTING_VERSION, HarnessConfig, NotRun, PassPlan, PassReport, Pairing, Records, machine,
                   pairing_prefix, quad_group)

EXACT_MAX_NBITS = 26   # false_positive_rate_exact enumerates 2**nbits words
TABLES = ("fp_rates", "fp_by_source", "fp_by_hamming", "fp_detections", "fp_frames", "decode_memory")
FRAME_COLUMNS = ("quad_group", "chunk", "frame_index", "source_kind", "source_detail", "px_per_cell", "panels",
                 "panels_redrawn", "inverted", "rotation_deg", "scale", "perspective", "gamma", "blur_sigma_px",
                 "noise_sigma_dn", "quads")
DETECTION_COLUMNS = ("family", "bits_corrected", "quad_group", "chunk", "frame_index", "source_kind", "source_detail",
                     "id", "hamming", "decision_margin", "center_x_px", "center_y_px", "side_px")


EXACT_CACHE = "theory_exact.json"


def theory(pairing: Pairing, exact_cache: dict[str, float] | None = None) -> dict:
    """The theoretical false-positive rates per quad of a pairing (fractions).

    ``exact_cache`` (pairing key -> rate) keeps the exact count, which enumerates every word
    (about a second for a 24-bit family), from one run to the next.
    """
    from deckmark.families.theory import false_positive_rate, false_positive_rate_exact

    f, k = pairing.family, pairing.bits_corrected
    exact = math.nan
    if f.nbits <= EXACT_MAX_NBITS:
        cache = {} if exact_cache is None else exact_cache
        if pairing.key not in cache:
            cache[pairing.key] = false_positive_rate_exact(f, k)
        exact = float(cache[pairing.key])
    return {"theory_fp_per_quad_1rot": false_positive_rate(f.nbits, f.ncodes, k),
            "theory_fp_per_quad_4rot": false_positive_rate(f.nbits, f.ncodes, k, rotations=4),
            "theory_fp_per_quad_exact": exact,
            "theory_reference": "exact" if math.isfinite(exact) else "4rot"}


def verdict(theory_rate: float, lo: float, hi: float) -> str:
    """Where a theoretical rate falls against a measured interval."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "no data"
    if theory_rate < lo:
        return "measured above theory"
    if theory_rate > hi:
        return "measured below theory"
    return "agrees"


def _frames_frame(records: Records, group: str, chunks: int) -> pd.DataFrame:
    parts = []
    for c in range(chunks):
        cols = records.frames[c]
        df = pd.DataFrame(cols)
        df["quads"] = records.group_quads[(group, c)]
        df["chunk"] = c
        df["quad_group"] = group
        parts.append(df)
    if not parts:
        return pd.DataFrame(columns=list(FRAME_COLUMNS))
    out = pd.concat(parts, ignore_index=True)
    return out[[c for c in FRAME_COLUMNS if c in out.columns]]


def tables(config: HarnessConfig, pairings: list[Pairing], passes: list[PassPlan], not_run: list[NotRun],
           records: Records, measured: dict[str, dict] | None = None, out_dir: Path | None = None
           ) -> dict[str, pd.DataFrame]:
    """Every table of the run from the chunks recorded (see the module docstring).

    ``measured``: pass key -> its ``pass.json`` (:func:`pass_measurements`), for the decode
    memory measured when the pass's detectors were built. ``out_dir``: where the exact
    theory is cached (``theory_exact.json``).
    """
    measured = measured or {}
    cache_path = None if out_dir is None else Path(out_dir) / EXACT_CACHE
    exact_cache: dict[str, float] = {}
    if cache_path is not None and cache_path.is_file():
        try:
            exact_cache = {str(k): float(v) for k, v in json.loads(cache_path.read_text()).items()}
        except (OSError, ValueError, AttributeError):
            exact_cache = {}
    cached_before = dict(exact_cache)
    s = config.detector
    settings = {"quad_decimate": s.quad_decimate, "quad_sigma_px": s.quad_sigma, "refine_edges": s.refine_edges,
                "decode_sharpening": s.decode_sharpening, "detector_threads": s.nthreads,
                "width_px": config.width_px, "height_px": config.height_px}
    why = {n.pairing.key: n for n in not_run}
    pass_of = {p.key: plan for plan in passes for p in plan.pairings}
    rate_rows, source_rows, hamming_rows, det_frames, frame_parts, memory_rows = [], [], [], [], {}, []
    for p in pairings:
        fam, k = p.family, p.bits_corrected
        group = quad_group(fam, s.quad_decimate).name
        t = theory(p, exact_cache)
        dt = p.decode_table
        base = {"family": fam.name, "bits_corrected": int(k)}
        row = {**base, "quad_group": group, "nbits": fam.nbits, "ncodes": fam.ncodes, "h": fam.h,
               "target_quads": int(config.quads)}
        memory_rows.append({**base, "ncodes": fam.ncodes, "nbits": fam.nbits, "decode_table_bytes": int(dt.table_bytes),
                            "decode_table_status": dt.status,
                            "status": why[p.key].status if p.key in why else "run",
                            "pass": pass_of[p.key].key if p.key in pass_of else "",
                            "pass_decode_table_bytes": pass_of[p.key].decode_table_bytes if p.key in pass_of else None,
                            "pass_rss_growth_bytes": (measured.get(pass_of[p.key].key, {}).get("rss_growth_bytes")
                                                      if p.key in pass_of else None),
                            "reason": why[p.key].reason if p.key in why else ""})
        if p.key in why:
            rate_rows.append({**row, "status": why[p.key].status, "reason": why[p.key].reason, "frames": None,
                              "quads": None, "false_positives": None, "fp_per_quad": math.nan,
                              "fp_per_quad_lo": math.nan, "fp_per_quad_hi": math.nan, **t, "verdict": why[p.key].status,
                              "verdict_table_3_1": why[p.key].status, "distinct_ids": None, **settings})
            continue
        chunks, quads, complete = pairing_prefix(records, p.key, group, config.quads)
        frames = _frames_frame(records, group, chunks)
        frame_parts[group] = frames if group not in frame_parts or len(frames) > len(frame_parts[group]) \
            else frame_parts[group]
        n_fp = sum(records.pairing_fps[(p.key, c)] for c in range(chunks))
        dets = [d for c in range(chunks) for d in records.detections[(p.key, c)]]
        lo, hi = clopper_pearson(n_fp, quads) if quads else (math.nan, math.nan)
        ref = t["theory_fp_per_quad_exact"] if t["theory_reference"] == "exact" else t["theory_fp_per_quad_4rot"]
        status = "measured" if complete else "incomplete"
        rate_rows.append({**row, "status": status,
                          "reason": "" if complete else f"{quads} of {config.quads} quads recorded; rerun to resume",
                          "frames": int(len(frames)), "quads": int(quads), "false_positives": int(n_fp),
                          "fp_per_quad": n_fp / quads if quads else math.nan, "fp_per_quad_lo": lo,
                          "fp_per_quad_hi": hi, **t,
                          "verdict": verdict(ref, lo, hi) if complete else "incomplete",
                          "verdict_table_3_1": verdict(t["theory_fp_per_quad_1rot"], lo, hi) if complete
                          else "incomplete",
                          "distinct_ids": int(len({d["id"] for d in dets})), **settings})
        by_source = (frames.groupby(["source_kind", "source_detail"], sort=True)["quads"].agg(["size", "sum"])
                     if len(frames) else None)
        kind_of = dict(zip(frames["frame_index"], frames["source_kind"])) if len(frames) else {}
        detail_of = dict(zip(frames["frame_index"], frames["source_detail"])) if len(frames) else {}
        fp_source: dict[tuple[str, str], int] = {}
        for d in dets:
            src = (kind_of[d["frame_index"]], detail_of[d["frame_index"]])
            fp_source[src] = fp_source.get(src, 0) + 1
            det_frames.append({**{c: d.get(c) for c in DETECTION_COLUMNS if c in d},
                               "source_kind": src[0], "source_detail": src[1]})
        if by_source is not None:
            for (kind, detail), (n_frames, q) in by_source.iterrows():
                m = fp_source.get((kind, detail), 0)
                klo, khi = clopper_pearson(m, int(q)) if q else (math.nan, math.nan)
                source_rows.append({**base, "source_kind": kind, "source_detail": detail, "frames": int(n_frames),
                                    "quads": int(q), "false_positives": int(m), "fp_per_quad": m / q if q else math.nan,
                                    "fp_per_quad_lo": klo, "fp_per_quad_hi": khi,
                                    "theory_fp_per_quad_4rot": t["theory_fp_per_quad_4rot"]})
        by_h: dict[int, list[int]] = {}
        for d in dets:
            by_h.setdefault(int(d["hamming"]), []).append(int(d["id"]))
        for h, ids in sorted(by_h.items()):
            hamming_rows.append({**base, "hamming": h, "false_positives": len(ids), "distinct_ids": len(set(ids))})
    if cache_path is not None and exact_cache != cached_before:
        write_json(cache_path, exact_cache)
    rates = pd.DataFrame(rate_rows)
    for col in ("frames", "quads", "false_positives", "distinct_ids"):
        rates[col] = rates[col].astype("Int64")
    detections = pd.DataFrame(det_frames, columns=list(DETECTION_COLUMNS))
    if len(detections):
        detections = detections.sort_values(["family", "bits_corrected", "frame_index", "id", "center_x_px"],
                                            kind="stable").reset_index(drop=True)
    frames_all = (pd.concat(list(frame_parts.values()), ignore_index=True) if frame_parts
                  else pd.DataFrame(columns=list(FRAME_COLUMNS)))
    memory = pd.DataFrame(memory_rows)
    for col in ("pass_decode_table_bytes", "pass_rss_growth_bytes"):
        memory[col] = memory[col].astype("Int64")
    return {"fp_rates": rates,
            "fp_by_source": pd.DataFrame(source_rows, columns=["family", "bits_corrected", "source_kind",
                                                               "source_detail", "frames", "quads", "false_positives",
                                                               "fp_per_quad", "fp_per_quad_lo", "fp_per_quad_hi",
                                                               "theory_fp_per_quad_4rot"]),
            "fp_by_hamming": pd.DataFrame(hamming_rows, columns=["family", "bits_corrected", "hamming",
                                                                 "false_positives", "distinct_ids"]),
            "fp_detections": detections, "fp_frames": frames_all, "decode_memory": memory}


def write_tables(out: Path, tbls: dict[str, pd.DataFrame]) -> None:
    """Each table as Parquet and CSV (atomically)."""
    for name in TABLES:
        df = tbls[name]
        with atomic_path(out / f"{name}.parquet") as tmp:
            df.to_parquet(tmp, index=False)
        atomic_write_text(out / f"{name}.csv", df.to_csv(index=False, float_format="%.6g"))


def pass_measurements(root: Path) -> dict[str, dict]:
    """pass key -> its pass.json (decode memory measured when its detectors were last built)."""
    out = {}
    for path in sorted(root.glob("pass-*/pass.json")):
        try:
            out[path.parent.name] = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
    return out


def run_metadata(config: HarnessConfig, key: str, spec, passes: list[PassPlan], reports: list[PassReport],
                 not_run: list[NotRun], manifest: dict, records: Records, started: float, complete: bool,
                 measured: dict[str, dict]) -> dict:
    """What ran, on what, how fast: run.json."""
    from dataclasses import asdict

    cfg = asdict(config)
    return {
        "format": "deckmark.fpharness.run/1",
        "counting_version": COUNTING_VERSION,
        "run_key": key,
        "stream_key": spec.key(),
        "started_unix_s": started,
        "finished_unix_s": time.time(),
        "complete": bool(complete),
        "config": cfg,
        "detector": {"library": "libapriltag 3.4.5", **config.detector.as_row(),
                     "note": "each (family, bits) pairing is a family struct of its own in a shared detector per "
                             "quad group (same border polarity and smallest quad width)"},
        "stream": {"seed": spec.seed, "width_px": spec.width_px, "height_px": spec.height_px,
                   "mix": [list(m) for m in spec.mix], "rendered_sources": len(spec.rendered)},
        "machine": machine(),
        "passes": [{"key": p.key, "pairings": [f"{q.name}@{q.bits_corrected}" for q in p.pairings],
                    "groups": [g.name for g, _ in p.groups], "decode_table_bytes": p.decode_table_bytes}
                   for p in passes],
        "this_invocation": [{"key": r.key, "chunks_computed": r.chunks_computed, "frames_computed": r.frames_computed,
                             "quads_computed": r.quads_computed, "wall_s": r.wall_s, "build_s": r.build_s,
                             "rss_growth_bytes": r.rss_growth_bytes, "gen_s": r.gen_s, "detect_s": r.detect_s,
                             "cpu_s": r.cpu_s,
                             "quads_per_s": None if not math.isfinite(r.quads_per_s) else r.quads_per_s,
                             "quads_per_cpu_s": None if not math.isfinite(r.quads_per_cpu_s) else r.quads_per_cpu_s}
                            for r in reports],
        "not_run": [{"family": n.pairing.name, "bits_corrected": n.pairing.bits_corrected, "status": n.status,
                     "reason": n.reason} for n in not_run],
        "sources": manifest,
        "chunks_on_disk": records.chunks_read,
        "measured_passes": measured,
    }


def _sci(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)) or v is pd.NA:
        return "-"
    v = float(v)
    return "0" if v == 0 else f"{v:.3g}"


def format_table(rates: pd.DataFrame, config: HarnessConfig) -> str:
    """The rates as a plain text table, with the settings it was measured under."""
    s = config.detector
    head = [f"False positives per candidate quad, 95 % Clopper-Pearson interval; target {config.quads:,} quads per "
            f"(family, bits corrected)",
            f"detector: libapriltag 3.4.5, quad_decimate {s.quad_decimate:g}, quad_sigma {s.quad_sigma:g} px, "
            f"refine_edges {'on' if s.refine_edges else 'off'}, decode_sharpening {s.decode_sharpening:g}, "
            f"{s.nthreads} thread(s) per detector",
            f"images: {config.width_px}x{config.height_px} px, seed {config.seed}, no marker in any (every detection "
            f"is false); theory per quad: Table 3.1 (1 rotation), 4 rotations, exact (<= {EXACT_MAX_NBITS} bits)"]
    cols = ["family", "bits", "quads", "FP", "fp/quad [95 % CI]", "1 rot", "4 rot", "exact", "verdict"]
    measured, unmeasured = [], []
    for r in rates.itertuples(index=False):
        if r.status in ("not run", "cannot run"):
            # the reason takes the rest of the line: it is longer than any column
            unmeasured.append(([r.family, str(r.bits_corrected), "-", "-"], f"{r.status}: {r.reason}"))
            continue
        ci = f"{_sci(r.fp_per_quad)} [{_sci(r.fp_per_quad_lo)}, {_sci(r.fp_per_quad_hi)}]"
        measured.append([r.family, str(r.bits_corrected), f"{int(r.quads):,}", f"{int(r.false_positives):,}", ci,
                         _sci(r.theory_fp_per_quad_1rot), _sci(r.theory_fp_per_quad_4rot),
                         _sci(r.theory_fp_per_quad_exact), r.verdict])
    widths = [max([len(c)] + [len(b[i]) for b in measured] + [len(u[0][i]) for u in unmeasured if i < 4])
              for i, c in enumerate(cols)]
    lines = head + ["", "  ".join(c.ljust(w) for c, w in zip(cols, widths)).rstrip()]
    order = {(r.family, str(r.bits_corrected)): i for i, r in enumerate(rates.itertuples(index=False))}
    rows = [(order[(b[0], b[1])], "  ".join(x.ljust(w) for x, w in zip(b, widths)).rstrip()) for b in measured]
    rows += [(order[(u[0][0], u[0][1])], "  ".join(x.ljust(w) for x, w in zip(u[0], widths[:4])) + "  " + u[1])
             for u in unmeasured]
    lines += [text for _, text in sorted(rows)]
    return "\n".join(lines)
