"""The negatives run: millions of candidate quads per family and bits corrected, and their false positives.

Every image the harness makes holds no marker (:mod:`.stream`), so every detection is a
false positive. Quads are libapriltag's own count (``FrameDetections.nquads``, the
library's ``td->nquads``), summed over frames. How pairings share a detector and how the
work is split is :mod:`.plan`'s docstring; the tables are :mod:`.tables`.

Resuming: each chunk a pass finishes is written at once (atomically) as
``OUT/chunks/<run key>/<pass key>/chunk-<c>.json``, with every pairing of the pass in it. A
rerun reads what is there and computes only what is missing; a rerun after completion
computes nothing and writes the same tables.

Workers: a pass's detectors are built once in the main process and the workers are forked
from it, so a multi-gigabyte decode table is held once (copy-on-write pages the decoder only
reads); where fork is not available each spawned worker builds its own.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.families.family import Family
from deckmark.store import atomic_write_text, content_hash, write_json

from . import stream
from . import tables as report
from .plan import (CHUNK_FORMAT, MIB, DetectorSettings, HarnessConfig, NotRun, Pairing, PassPlan, PassReport,
                   QuadGroup, Records, chunk_path, load_pairings, load_records, pairing_prefix, plan_passes, quad_group,
                   run_key)

# --------------------------------------------------------------------------- sources

def prepare_sources(config: HarnessConfig, out_dir: Path) -> tuple[tuple[stream.RenderedSource, ...], dict]:
    """The rendered negative frames of the run: rendered once, checked, listed in a manifest.

    The manifest ``OUT/sources/manifest-<key>.json`` is keyed by the scenario's content, the
    frame count, spp and size; a rerun reads it and renders nothing. Each render is checked
    with the detector at bits_corrected 0 for every family of the run: a frame where a code
    decodes exactly is dropped (a random texture of the scene that happens to be a code is a
    real tag, not clutter) and listed in the manifest's ``dropped``.

    Returns
    -------
    sources : tuple of RenderedSource
    manifest : dict
    """
    if config.rendered_frames == 0:
        return (), {"sources": [], "dropped": [], "rendered_frames": 0}
    from deckmark.scenario import load_scenario

    path = Path(config.scenario)
    sc = load_scenario(path)
    data = sc.to_dict()
    data["negatives"]["frames"] = int(config.rendered_frames)
    if config.render_size is not None:
        w, h = config.render_size
        data["negatives"]["scene"] = {**data["negatives"].get("scene", {}), "camera.width_px": int(w),
                                      "camera.height_px": int(h)}
    spp = int(config.spp) if config.spp is not None else (sc.spp or None)
    key = content_hash("fpharness-sources/1", data, spp, sorted(config.families), config.detector.result_key())
    manifest_path = out_dir / "sources" / f"manifest-{key}.json"
    if manifest_path.is_file():
        manifest = json.loads(manifest_path.read_text())
        if all(Path(s["png_path"]).is_file() for s in manifest["sources"]):
            return tuple(stream.RenderedSource(**s) for s in manifest["sources"]), manifest
    sc = load_scenario(data, source=str(path))
    from deckmark.bench.scenario_run import build_plan

    plan = build_plan(sc)
    scenes = [s for f, s in zip(plan.frames, plan.scenes) if f.is_negative]
    from deckmark.render.frame import render_frame  # deckmark.render loads first: it finds LLVM for Dr.Jit

    frames_root = Path(config.frames_dir) if config.frames_dir else out_dir / "sources"
    if spp == "auto":   # once for the negatives, as a bench run chooses it once (bench.sweep)
        from deckmark.render.frame import choose_spp

        spp = choose_spp(scenes, frames_root, target=sc.target_noise_ratio).spp
    checker = _ExactCodeChecker(config)
    sources, dropped = [], []
    bar = _bar(config.progress, total=len(scenes), desc="render negatives", unit="frame")
    try:
        for scene in scenes:
            rec = render_frame(scene, frames_root, spp=spp)
            img = stream.rendered_image(str(rec.png_path.resolve()))
            hits = checker.exact_codes(img)
            if hits:
                dropped.append({"frame_id": rec.frame_id, "png_path": str(rec.png_path.resolve()),
                                "reason": "a code decodes at hamming 0: " + ", ".join(hits)})
            else:
                sources.append({"frame_id": rec.frame_id, "png_path": str(rec.png_path.resolve()),
                                "pixel_sha256": stream.pixel_sha256(img)})
            if bar is not None:
                bar.update(1)
    finally:
        checker.close()
        if bar is not None:
            bar.close()
    manifest = {"format": "deckmark.fpharness.sources/1", "scenario": str(path), "rendered_frames":
                int(config.rendered_frames), "spp": spp, "render_size": list(config.render_size or ()),
                "sources": sources, "dropped": dropped}
    write_json(manifest_path, manifest)
    return tuple(stream.RenderedSource(**s) for s in sources), manifest


class _ExactCodeChecker:
    """Detectors at bits_corrected 0 for every family of the run, one per quad group."""

    def __init__(self, config: HarnessConfig):
        from deckmark.bench.detect.registry import detector_class

        from deckmark.families.registry import load_family

        fams = [load_family(f) for f in config.families]
        groups: dict[QuadGroup, list[Family]] = {}
        for f in fams:
            groups.setdefault(quad_group(f, config.detector.quad_decimate), []).append(f)
        s = config.detector
        cls = detector_class("apriltag")
        self._detectors = [cls(fs, bits_corrected=0, quad_decimate=s.quad_decimate, quad_sigma=s.quad_sigma,
                               refine_edges=s.refine_edges, decode_sharpening=s.decode_sharpening, nthreads=1)
                           for fs in groups.values()]

    def exact_codes(self, image: np.ndarray) -> list[str]:
        return [f"{d.family} id {d.id}" for det in self._detectors for d in det.detect(image) if d.hamming == 0]

    def close(self) -> None:
        for d in self._detectors:
            d.close()


# --------------------------------------------------------------------------- the work of one chunk

@dataclass(frozen=True)
class PassSpec:
    """What a worker needs to compute any chunk of a pass (picklable)."""

    key: str
    stream: stream.StreamSpec
    frames_per_chunk: int
    detector: DetectorSettings
    budget_bytes: int
    groups: tuple[tuple[str, tuple[tuple[str, str, int], ...]], ...]  # (group, ((pairing key, family spec, bits)))
    root: str


_ACTIVE: dict[str, Any] = {}   # pass key -> (detectors by group, alias -> (pairing key, family, bits))


def _alias(family: Family, index: int) -> Family:
    # A renamed copy is a family struct of its own inside libapriltag: its own decode table,
    # its own detections; the name maps each detection back to its pairing.
    return Family(name=f"fpharness{index}", layout=family.layout, h=family.h, codes=family.codes, ids=family.ids)


def build_detectors(spec: PassSpec) -> tuple[list[tuple[str, Any]], dict[str, tuple[str, str, int]]]:
    """One libapriltag detector per quad group of the pass, every pairing a family struct of its own."""
    from deckmark.bench.detect.registry import detector_class

    from deckmark.families.registry import load_family

    cls = detector_class("apriltag")
    s = spec.detector
    detectors, aliases = [], {}
    index = 0
    try:
        for group, members in spec.groups:
            fams, bits = [], []
            for pkey, fspec, k in members:
                fam = load_family(fspec)
                a = _alias(fam, index)
                index += 1
                aliases[a.name] = (pkey, fam.name, int(k))
                fams.append(a)
                bits.append(int(k))
            det = cls(fams, bits_corrected=bits, quad_decimate=s.quad_decimate, quad_sigma=s.quad_sigma,
                      refine_edges=s.refine_edges, decode_sharpening=s.decode_sharpening, nthreads=s.nthreads,
                      max_decode_table_bytes=spec.budget_bytes)
            detectors.append((group, det))
    except BaseException:
        for _, d in detectors:
            d.close()
        raise
    return detectors, aliases


def _active(spec: PassSpec):
    if spec.key not in _ACTIVE:
        for old in list(_ACTIVE):
            for _, d in _ACTIVE.pop(old)[0]:
                d.close()
        _ACTIVE[spec.key] = build_detectors(spec)
    return _ACTIVE[spec.key]


def _release(spec_key: str) -> None:
    entry = _ACTIVE.pop(spec_key, None)
    if entry is not None:
        for _, d in entry[0]:
            d.close()


def compute_chunk(spec: PassSpec, chunk: int) -> dict:
    """Run chunk ``chunk`` of a pass: make its frames, detect with every group, write the record."""
    detectors, aliases = _active(spec)
    F = spec.frames_per_chunk
    frames: dict[str, list] = {}
    quads: dict[str, list[int]] = {g: [] for g, _ in detectors}
    fps = {pkey: 0 for _, members in spec.groups for pkey, _, _ in members}
    dets = []
    gen_s = detect_s = 0.0
    cpu0 = time.process_time()
    for j in range(chunk * F, (chunk + 1) * F):
        t0 = time.perf_counter()
        image, row = stream.frame(spec.stream, j)
        t1 = time.perf_counter()
        gen_s += t1 - t0
        for name, value in row.items():
            frames.setdefault(name, []).append(_plain(value))
        for group, det in detectors:
            result = det.detect(image)
            quads[group].append(int(result.nquads))
            for d in result.detections:
                pkey, fam, k = aliases[d.family]
                fps[pkey] += 1
                dets.append({"pairing": pkey, "family": fam, "bits_corrected": k, "quad_group": group,
                             "chunk": int(chunk), "frame_index": int(j), "id": int(d.id), "hamming": int(d.hamming),
                             "decision_margin": float(d.decision_margin), "center_x_px": float(d.center_px[0]),
                             "center_y_px": float(d.center_px[1]), "side_px": float(d.side_px)})
        detect_s += time.perf_counter() - t1
    record = {"format": CHUNK_FORMAT, "pass": spec.key, "chunk": int(chunk), "first_frame": chunk * F,
              "frames_per_chunk": F, "groups": quads,
              "pairings": {pkey: {"false_positives": n} for pkey, n in fps.items()},
              "detections": dets, "frames": frames, "gen_s": gen_s, "detect_s": detect_s,
              "cpu_s": time.process_time() - cpu0, "pid": os.getpid()}
    # compact: a 10^7-quad pass writes some 1,500 of these
    atomic_write_text(chunk_path(Path(spec.root), spec.key, chunk), json.dumps(record, separators=(",", ":")))
    return record


def _plain(v: Any) -> Any:
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return None if not math.isfinite(float(v)) else float(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _worker_init(spec: PassSpec | None) -> None:
    import cv2

    cv2.setNumThreads(1)  # one core per worker: OpenCV's own pool would fight the other workers
    if spec is not None:  # spawned (not forked): build this process's own detectors
        _active(spec)


@contextmanager
def _opencv_single_threaded():
    """OpenCV on one thread while a pass runs, restored after.

    A worker forked from a process whose OpenCV thread pool has run waits forever on the
    pool's threads, which fork does not copy (seen: a run with workers=2 after one with
    workers=1 in the same process hung in its first warp). With one thread OpenCV runs
    every call in the calling thread, before and after the fork.
    """
    import cv2

    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


def _worker_chunk(args: tuple[PassSpec, int]) -> dict:
    spec, chunk = args
    return compute_chunk(spec, chunk)


@dataclass
class RunResult:
    """A finished (or stopped) invocation: the tables, and what was done."""

    out_dir: Path
    run_key: str
    tables: dict[str, Any]
    passes: list[PassReport]
    not_run: list[NotRun]
    chunks_computed: int
    complete: bool
    sources: dict


def _bar(progress: bool, **kw):
    if not progress:
        return None
    from tqdm import tqdm

    tqdm.monitor_interval = 0  # no monitor thread: worker processes are forked while bars exist
    return tqdm(leave=False, dynamic_ncols=True, **kw)


def _rss_bytes() -> int | None:
    try:
        import psutil

        return int(psutil.Process().memory_info().rss)
    except Exception:  # psutil missing or the platform hides it: the growth is then not reported
        return None


def _next_record(spec: PassSpec, pool: Any, inflight: dict[int, Any]) -> dict:
    """The next finished chunk: computed here when there is no pool, else the first a worker returns."""
    if pool is None:
        c = next(iter(inflight))
        del inflight[c]
        return compute_chunk(spec, c)
    while True:
        for c, res in list(inflight.items()):
            if res.ready():
                del inflight[c]
                return res.get()
        next(iter(inflight.values())).wait(0.05)


def run_pass(plan: PassPlan, spec: PassSpec, records: Records, config: HarnessConfig, *,
             budget: list[int] | None = None, log: Callable[[str], None] = print) -> PassReport:
    """Compute the chunks ``plan`` still needs, in order, ``config.workers`` at a time.

    ``budget`` (a one-item list: chunks this invocation may still compute) stops the pass
    early; it is shared between passes.
    """
    target = config.quads
    group_of = {p.key: g.name for g, ps in plan.groups for p in ps}
    report = PassReport(plan.key, [g.name for g, _ in plan.groups],
                        [f"{p.name}@{p.bits_corrected}" for p in plan.pairings], plan.decode_table_bytes)

    def state() -> tuple[list[Pairing], int]:
        todo, low = [], None
        report_min[0] = None
        for p in plan.pairings:
            c, q, done = pairing_prefix(records, p.key, group_of[p.key], target)
            if not done:
                todo.append(p)
                low = c if low is None else min(low, c)
            progress = min(q, target)
            report_min[0] = progress if report_min[0] is None else min(report_min[0], progress)
        return todo, (low or 0)

    report_min: list[int | None] = [None]
    todo, _ = state()
    if not todo:
        return report
    t_build = time.perf_counter()
    rss0 = _rss_bytes()
    detectors_built = False
    use_pool = config.workers > 1
    ctx = None
    if use_pool:
        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context("spawn")
    if not use_pool or ctx.get_start_method() == "fork":
        _active(spec)   # in this process: forked workers share its decode tables (copy-on-write, only read)
        detectors_built = True
    rss1 = _rss_bytes()
    report.build_s = time.perf_counter() - t_build
    report.rss_growth_bytes = (rss1 - rss0) if (detectors_built and rss0 is not None and rss1 is not None) else None
    write_json(Path(spec.root) / plan.key / "pass.json",
               {"pass": plan.key, "groups": report.groups, "pairings": report.pairings,
                "decode_table_bytes": plan.decode_table_bytes, "rss_growth_bytes": report.rss_growth_bytes,
                "build_s": report.build_s})
    log(f"pass {plan.index + 1}: {', '.join(report.pairings)}; decode tables {plan.decode_table_bytes / 1e6:.1f} MB "
        f"predicted" + (f", {report.rss_growth_bytes / 1e6:.1f} MB measured (resident growth), built in "
                        f"{report.build_s:.1f} s" if report.rss_growth_bytes is not None else ""))
    bar = _bar(config.progress, total=target, desc=f"pass {plan.index + 1} quads", unit="quad", unit_scale=True)
    pool = None
    t0 = time.perf_counter()
    with _opencv_single_threaded():
        try:
            if use_pool:
                init_spec = None if ctx.get_start_method() == "fork" else spec
                pool = ctx.Pool(config.workers, initializer=_worker_init, initargs=(init_spec,))
            inflight: dict[int, Any] = {}
            while True:
                todo, low = state()
                if bar is not None:
                    bar.n = int(report_min[0] or 0)
                    bar.refresh()
                can_submit = bool(todo) and not (budget is not None and budget[0] <= 0)
                if not can_submit and not inflight:
                    break
                c = low
                while can_submit and len(inflight) < config.workers:
                    while c in inflight or all((p.key, c) in records.pairing_fps for p in todo):
                        c += 1
                    inflight[c] = None if pool is None else pool.apply_async(_worker_chunk, ((spec, c),))
                    if budget is not None:
                        budget[0] -= 1
                        can_submit = budget[0] > 0
                rec = _next_record(spec, pool, inflight)
                records.add(rec, source=str(chunk_path(Path(spec.root), spec.key, rec["chunk"])))
                report.chunks_computed += 1
                report.frames_computed += spec.frames_per_chunk
                report.gen_s += rec["gen_s"]
                report.detect_s += rec["detect_s"]
                report.cpu_s += rec["cpu_s"]
                for g, q in rec["groups"].items():
                    report.quads_computed[g] = report.quads_computed.get(g, 0) + int(sum(q))
        except BaseException:
            if pool is not None:
                pool.terminate()
                pool = None
            raise
        finally:
            if pool is not None:
                pool.close()
                pool.join()
            if bar is not None:
                bar.close()
            report.wall_s = time.perf_counter() - t0
            _release(spec.key)
    return report


def run(config: HarnessConfig, out_dir: str | os.PathLike, *, stop_after_chunks: int | None = None,
        require_existing: bool = False, log: Callable[[str], None] | None = None) -> RunResult:
    """Measure false positives per candidate quad for every pairing of ``config``; resumable.

    Parameters
    ----------
    config : HarnessConfig
    out_dir : path
        Output folder: ``chunks/`` (the work, as it finishes), ``sources/`` (rendered frames'
        manifest and, by default, the renders), the tables (``fp_rates``, ``fp_by_source``,
        ``fp_by_hamming``, ``fp_detections``, ``fp_frames``, ``decode_memory``) and ``run.json``.
    stop_after_chunks : int, optional
        Compute at most this many chunks in this invocation, then write the tables of what is
        there (rows not yet at the target say ``incomplete``): an interruption on purpose.
    require_existing : bool
        Refuse to start when ``out_dir`` holds no chunk of this configuration (``--resume``:
        a mistyped folder would otherwise start over silently).
    log : callable, optional
        Receives one line per pass (default: print when ``config.progress``).
    """
    if log is None:
        log = print if config.progress else (lambda _line: None)
    if stop_after_chunks is not None and (isinstance(stop_after_chunks, bool) or not isinstance(
            stop_after_chunks, (int, np.integer)) or stop_after_chunks < 0):
        raise DeckmarkError(f"expected a whole number of chunks >= 0, got {stop_after_chunks!r}",
                            source="--stop-after-chunks")
    started = time.time()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise DeckmarkError("is a file; expected an output folder", source=str(out), field="-o")
    pairings = load_pairings(config)
    sources, manifest = prepare_sources(config, out)
    spec = stream.StreamSpec(seed=int(config.seed), width_px=int(config.width_px), height_px=int(config.height_px),
                             rendered=sources, families=tuple(sorted(config.families)))
    key = run_key(config, spec)
    root = out / "chunks" / key
    records = load_records(root)
    if require_existing and records.chunks_read == 0:
        raise DeckmarkError(f"holds no chunks of this configuration (run key {key}); expected a folder written by an "
                            f"earlier run with the same settings (drop --resume to start one)",
                            source=str(out), field="--resume")
    budget_bytes = int(config.max_decode_table_mb * MIB)
    passes, not_run = plan_passes(pairings, config.detector, budget_bytes, key)
    budget = None if stop_after_chunks is None else [int(stop_after_chunks)]
    reports = []
    for plan in passes:
        pspec = PassSpec(plan.key, spec, int(config.frames_per_chunk), config.detector, budget_bytes,
                         tuple((g.name, tuple((p.key, p.spec, p.bits_corrected) for p in ps)) for g, ps in plan.groups),
                         str(root))
        reports.append(run_pass(plan, pspec, records, config, budget=budget, log=log))
    measured = report.pass_measurements(root)
    tbls = report.tables(config, pairings, passes, not_run, records, measured, out)
    report.write_tables(out, tbls)
    complete = bool((tbls["fp_rates"]["status"] != "incomplete").all())
    write_json(out / "run.json", report.run_metadata(config, key, spec, passes, reports, not_run, manifest, records,
                                                     started, complete, measured))
    return RunResult(out, key, tbls, reports, not_run, sum(r.chunks_computed for r in reports), complete, manifest)
