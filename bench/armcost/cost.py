"""The one call for the bench: what each frame of a configuration costs on the A33, and whether it fits.

:func:`frame_costs` runs the driver (``driver``), schedules each frame's tasks on the
configuration's threads (``schedule``) and turns the critical path into time and the heap
into memory against a :class:`~deckmark.bench.armcost.budget.Budget`; results are cached
under ``.cache/armcost/`` by the content hash of everything they depend on. A configuration
that does not fit is reported with the reason.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Any, Sequence

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.families.theory import decode_table_bytes
from deckmark.store import content_hash, report_redo, seal, unseal, write_json

from ..detect.config import DetectorConfig
from .budget import ADDRESS_SPACE_BYTES, DEFAULT_BUDGET, MIB, Budget, emulated_time_s, parse_budget
from .driver import (CONFIG_SOURCE, DRIVER_FIELDS, Segment, as_config, driver_key, family_key, not_counted, read_image,
                     resolve_family, run_driver)
from .schedule import split_threads
from .toolchain import APRILTAG_VERSION, build, cache_dir

# sizeof(struct quick_decode_entry) is 16 bytes on ARM EABI too (uint64 rcode, uint16 id,
# uint8 hamming, uint8 rotation, padded to the 8-byte alignment of uint64), so the host's
# decode_table_bytes (families.theory) holds on the target.

#: Bumped whenever the driver, plugin or model changes what a cached result means.
# 3: counts no longer depend on the caller's environment; 4: sealed cache entries; 5: the
# critical angle is given in degrees
CODE_VERSION = "armcost-5"


def _image_key(image: np.ndarray) -> str:
    return hashlib.sha256(np.asarray(image.shape, dtype=np.int64).tobytes() + image.tobytes()).hexdigest()[:16]


def frame_costs(images: Sequence[Any], config: DetectorConfig | dict, budget: Budget | str = DEFAULT_BUDGET, *,
                family: Any = None, use_cache: bool = True, timeout_s: float | None = None) -> list[dict]:
    """Emulated A33 cost of the host detector ``config`` on each image: one tidy record per frame.

    Parameters
    ----------
    images : sequence of (H, W) uint8 arrays or PGM/PNG paths
    config : deckmark.bench.detect.DetectorConfig or dict of its fields
        The bench's configuration, run as it is on the host (``run_driver``); its family is
        the family costed. ``detector`` other than ``"apriltag"`` is refused;
        ``corner_refinement="edges"`` is costed without the refinement and flagged in
        ``not_counted`` and ``reason`` (see ``not_counted``).
    budget : Budget or str (``"48hz,256mb"``, see ``parse_budget``)
    family : Family, optional
        As in ``run_driver``: a family object of the configuration's family name.
    use_cache : bool
        Reuse the counts of an identical earlier run, kept under ``.cache/armcost/results/``
        by the content hash of the images, family, the configuration's ``DRIVER_FIELDS``,
        memory cap and build.

    Returns
    -------
    list of dict, one per frame, with keys ``frame``, ``image``, ``width_px``, ``height_px``,
    the configuration's fields (its names, without ``aruco_params``) and ``config_id``,
    ``family`` (the family run, its name normalised), ``ncodes``, ``arm_flags``,
    ``setup_instructions`` (adding the family: its decode table, once per detector),
    ``instructions_total``, ``instructions_per_thread`` (list: calling thread, then each
    worker), ``instructions_critical``, ``ipc``, ``clock_hz``, ``cores``,
    ``emulated_time_s``, ``emulated_fps`` (Hz), ``peak_rss_mb`` (MiB), ``decode_table_mb``
    (MiB), ``ndetections``, ``detected_ids``, ``budget_hz``, ``budget_mb``, ``margin_hz``
    (emulated_fps - budget_hz), ``margin_mb`` (budget_mb - peak_rss_mb), ``fits_budget``,
    ``not_counted`` (what of the host's work the count leaves out; '' if nothing) and
    ``reason`` (why it does not fit, then ``not_counted``; '' when it fits and all is counted).
    """
    config = as_config(config)
    if isinstance(budget, str):
        budget = parse_budget(budget, source="budget")
    if not isinstance(budget, Budget):
        raise DeckmarkError(f"expected a Budget or a text like 48hz,256mb, got {type(budget).__name__}",
                            source="budget", field="budget")
    fam = resolve_family(config, family, CONFIG_SOURCE)
    loaded = [read_image(im, i) for i, im in enumerate(images)]
    if not loaded:
        raise DeckmarkError("no images given; expected at least one", source="images")
    table = decode_table_bytes(fam.ncodes, fam.nbits, int(config.bits_corrected))
    note = not_counted(config)
    b = build()
    key = content_hash(CODE_VERSION, b.id, family_key(fam), driver_key(config), float(budget.memory_mb),
                       [_image_key(im) for im, _ in loaded])
    cached = cache_dir() / "results" / f"{key}.json"
    run: dict | None = None
    if use_cache and cached.is_file():
        try:
            run = unseal(json.loads(cached.read_text()), name=key)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, ValueError) as exc:
            report_redo(f"emulated A33 cost {cached.name}", [f"{exc.__class__.__name__}: {exc}"])
            run = None
    if run is None:
        if table >= ADDRESS_SPACE_BYTES:
            run = {"status": "too_big", "frames": [], "setup": None, "detections": [], "heap_peak_bytes": 0,
                   "image_bytes": b.image_bytes["armcost_driver_tasks"]}
        else:
            r = run_driver([im for im, _ in loaded], config, family=fam, memory_mb=budget.memory_mb,
                           timeout_s=timeout_s)
            run = {"status": r.status,
                   "setup": r.setup.total if r.setup else None,
                   "frames": [{"per_vcpu": {str(k): v for k, v in s.per_vcpu.items()}, "phases": s.phases}
                              for s in r.frames],
                   "detections": [[{"id": d["id"], "hamming": d["hamming"]} for d in f] for f in r.detections],
                   "heap_peak_bytes": r.heap_peak_bytes, "image_bytes": r.image_bytes}
        if use_cache:
            write_json(cached, seal(run, name=key))  # checked on reuse: a damaged entry is redone, not trusted
    settings = {k: v for k, v in config.to_dict().items() if k != "aruco_params"}
    records = []
    peak_mb = (run["heap_peak_bytes"] + run["image_bytes"]) / MIB
    for k, (image, where) in enumerate(loaded):
        rec: dict[str, Any] = {
            "frame": k, "image": where, "width_px": int(image.shape[1]), "height_px": int(image.shape[0]),
            **settings, "config_id": config.config_id, "family": fam.name, "ncodes": fam.ncodes,
            "arm_flags": " ".join(b.flags), "apriltag_version": APRILTAG_VERSION,
            "setup_instructions": run["setup"], "ipc": budget.ipc, "clock_hz": budget.clock_hz,
            "cores": budget.cores, "decode_table_mb": table / MIB,
            "budget_hz": budget.rate_hz, "budget_mb": budget.memory_mb, "not_counted": note,
        }
        if run["status"] != "ok":
            if run["status"] == "too_big":
                reason = (f"decode table of {table / MIB:.0f} MB cannot be allocated on the 32-bit target "
                          f"(its whole address space is {ADDRESS_SPACE_BYTES // MIB} MB)")
            else:
                reason = (f"decode table of {table / MIB:.0f} MB could not be allocated within "
                          f"{budget.memory_mb:g} MB")
            rec.update(instructions_total=None, instructions_per_thread=None, instructions_critical=None,
                       emulated_time_s=math.nan, emulated_fps=math.nan, peak_rss_mb=math.nan, ndetections=0,
                       detected_ids=[], margin_hz=math.nan, margin_mb=math.nan, fits_budget=False,
                       reason="; ".join(r for r in (reason, note) if r))
            records.append(rec)
            continue
        seg = Segment({int(v): n for v, n in run["frames"][k]["per_vcpu"].items()}, run["frames"][k]["phases"])
        per_thread, critical = split_threads(seg, int(config.nthreads), budget.cores)
        t = emulated_time_s(critical, budget)
        fps = 1.0 / t
        reasons = []
        if fps < budget.rate_hz:
            reasons.append(f"emulated {fps:.1f} Hz is below the {budget.rate_hz:g} Hz budget")
        if peak_mb > budget.memory_mb:
            reasons.append(f"peak memory {peak_mb:.1f} MB exceeds {budget.memory_mb:g} MB")
        fits = not reasons
        if note:
            reasons.append(note)
        dets = run["detections"][k]
        rec.update(instructions_total=seg.total, instructions_per_thread=per_thread, instructions_critical=critical,
                   emulated_time_s=t, emulated_fps=fps, peak_rss_mb=peak_mb, ndetections=len(dets),
                   detected_ids=sorted(d["id"] for d in dets), margin_hz=fps - budget.rate_hz,
                   margin_mb=budget.memory_mb - peak_mb, fits_budget=fits, reason="; ".join(reasons))
        records.append(rec)
    return records


#: Record fields that name a configuration (``config_id`` identifies it; the rest say what it is).
_CONFIG_KEYS = ("family", "config_id", "detector", *DRIVER_FIELDS, "corner_refinement")


def summarize(records: Sequence[dict]) -> list[dict]:
    """One record per (family, detector configuration) over its frames: does the image set fit?

    Frames are grouped by ``family`` and ``config_id``; the configuration's fields are
    copied from the group's first record. ``fits_budget`` only if every frame fits;
    ``emulated_fps_min`` is the slowest frame and ``margin_hz`` its margin (the budget must
    hold for every frame, not on average); ``peak_rss_mb_max`` and ``margin_mb`` likewise;
    ``reason`` is the first non-empty frame reason.
    """
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault((r["family"], r["config_id"]), []).append(r)
    out = []
    for rows in groups.values():
        fps = [r["emulated_fps"] for r in rows if not math.isnan(r["emulated_fps"])]
        peak = [r["peak_rss_mb"] for r in rows if not math.isnan(r["peak_rss_mb"])]
        first = rows[0]
        worst = min(fps) if len(fps) == len(rows) else math.nan
        out.append({
            **{k: first.get(k) for k in _CONFIG_KEYS}, "nframes": len(rows),
            "emulated_fps_median": float(np.median(fps)) if fps else math.nan,
            "emulated_fps_min": worst,
            "peak_rss_mb_max": max(peak) if len(peak) == len(rows) else math.nan,
            "budget_hz": first["budget_hz"], "budget_mb": first["budget_mb"],
            "margin_hz": worst - first["budget_hz"],
            "margin_mb": (first["budget_mb"] - max(peak)) if len(peak) == len(rows) else math.nan,
            "fits_budget": all(r["fits_budget"] for r in rows),
            "not_counted": first.get("not_counted", ""),
            "reason": next((r["reason"] for r in rows if r["reason"]), ""),
        })
    return out
