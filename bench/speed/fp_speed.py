"""Throughput of the negatives harness (``deckmark falsepos``) and the time it projects to 10^7 quads.

Runs each pass the harness would run for the given families, bits and memory limit, for a
few chunks (fresh frames each repeat: the seed changes), on all cores unless told otherwise,
from the real image stream (random-cell panels, checkerboards, text, glints and rendered
negative frames, each varied) through the real libapriltag. Detector building (the decode
tables) is timed apart from the chunks.

Prints, per pass: its pairings, quad groups and decode-table memory (predicted, and the
resident growth measured when it is built); quads per second of wall time of each quad group
(median of the repeats; the slowest group is the pass's pace), quads per second of worker
processor time (what one core keeps up when nothing else runs), the cores the workers really
got (processor time over wall time: under the worker count when other work shares the
machine) and the load average, frames per second, and the projected wall time to 10^7 quads
for every pairing of the pass (they are measured together), at the pace measured and on idle
cores (quads per processor-second times the workers: it assumes the cores do not slow each
other down). Then the same projection for the whole measurement (all passes, one after another)
and the pairings this memory limit leaves out.

The rendered negative frames are rendered once into ``.cache/fp_speed`` (a few seconds each;
not timed) and reused.

Run: ``.venv/bin/python bench/speed/fp_speed.py [--chunks 8] [--repeats 3] [--workers N]
[--max-decode-table-mb 2048]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CACHE = ROOT / ".cache" / "fp_speed"
TARGET = 10_000_000


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min" if seconds < 5400 else f"{seconds / 3600:.2f} h"


def main() -> None:
    from deckmark.bench.fpharness import harness, plan, stream

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chunks", type=int, default=None,
                        help="chunks per repeat and pass (default: 4 per worker)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--frames-per-chunk", type=int, default=plan.DEFAULT_FRAMES_PER_CHUNK)
    parser.add_argument("--max-decode-table-mb", type=float, default=plan.DEFAULT_MAX_DECODE_TABLE_MB)
    parser.add_argument("--families", default=",".join(plan.DEFAULT_FAMILIES))
    parser.add_argument("--bits", default=",".join(str(b) for b in plan.DEFAULT_BITS))
    parser.add_argument("--rendered-frames", type=int, default=plan.DEFAULT_RENDERED_FRAMES)
    args = parser.parse_args()
    from deckmark.bench.fpharness.cli import parse_bits, split_families

    chunks = args.chunks or 4 * args.workers
    config = plan.HarnessConfig(families=split_families(args.families), bits=parse_bits(args.bits), quads=TARGET,
                                workers=args.workers, frames_per_chunk=args.frames_per_chunk,
                                max_decode_table_mb=args.max_decode_table_mb, rendered_frames=args.rendered_frames,
                                frames_dir=str(CACHE), progress=False)
    t0 = time.perf_counter()
    sources, manifest = harness.prepare_sources(config, CACHE)
    print(f"rendered sources: {len(sources)} negative frames ready in {time.perf_counter() - t0:.1f} s "
          f"(cached under {CACHE}; {len(manifest.get('dropped', []))} dropped as holding an exact code)")
    pairings = plan.load_pairings(config)
    passes, not_run = plan.plan_passes(pairings, config.detector, int(config.max_decode_table_mb * plan.MIB),
                                       "fp-speed")
    m = plan.machine()
    s = config.detector
    print(f"machine: {m['processor']}, {m['cpus']} cores, {m.get('memory_bytes', 0) / 2**30:.0f} GiB; "
          f"{config.workers} worker processes")
    print(f"settings: libapriltag 3.4.5, quad_decimate {s.quad_decimate:g}, quad_sigma {s.quad_sigma:g} px, "
          f"refine_edges {'on' if s.refine_edges else 'off'}, decode_sharpening {s.decode_sharpening:g}, "
          f"{s.nthreads} thread per detector; {config.width_px}x{config.height_px} images, "
          f"{config.frames_per_chunk} frames a chunk, {chunks} chunks a repeat, medians of {args.repeats} repeats")
    total_s = total_idle_s = 0.0
    for p in passes:
        qps: dict[str, list[float]] = {}
        per_cpu: dict[str, list[float]] = {}
        fps, builds, rss, cores, loads = [], [], [], [], []
        for r in range(args.repeats):
            spec = stream.StreamSpec(seed=int(config.seed) + 1000 + r, width_px=config.width_px,
                                     height_px=config.height_px, rendered=sources,
                                     families=tuple(sorted(config.families)))
            root = Path(tempfile.mkdtemp(prefix="fp-speed-"))
            pspec = harness.PassSpec(p.key, spec, config.frames_per_chunk, config.detector,
                                     int(config.max_decode_table_mb * plan.MIB),
                                     tuple((g.name, tuple((q.key, q.spec, q.bits_corrected) for q in ps))
                                           for g, ps in p.groups), str(root))
            report = harness.run_pass(p, pspec, plan.Records(), config, budget=[chunks], log=lambda _line: None)
            loads.append(os.getloadavg()[0])
            for g, q in report.quads_computed.items():
                qps.setdefault(g, []).append(q / report.wall_s)
                per_cpu.setdefault(g, []).append(q / report.cpu_s)
            fps.append(report.frames_computed / report.wall_s)
            cores.append(report.cpu_s / report.wall_s)
            builds.append(report.build_s)
            if report.rss_growth_bytes is not None:
                rss.append(report.rss_growth_bytes)
        med = {g: statistics.median(v) for g, v in qps.items()}
        med_cpu = {g: statistics.median(v) for g, v in per_cpu.items()}
        build = statistics.median(builds)
        wall = build + TARGET / min(med.values())
        idle = build + TARGET / (min(med_cpu.values()) * config.workers)
        total_s += wall
        total_idle_s += idle
        print(f"\npass {p.index + 1}: {len(p.pairings)} pairings, decode tables {p.decode_table_bytes / 1e6:,.1f} MB "
              f"predicted" + (f", {statistics.median(rss) / 1e6:,.1f} MB measured" if rss else "")
              + f", built in {build:.1f} s")
        for g in sorted(med):
            print(f"  {g:22s} {med[g]:9,.0f} quads/s  {med_cpu[g]:9,.0f} quads per processor-second  "
                  f"(repeats: {', '.join(f'{x:,.0f}' for x in qps[g])} quads/s)")
        print(f"  {statistics.median(fps):.1f} frames/s; the workers got {statistics.median(cores):.2f} of "
              f"{config.workers} cores (load average {statistics.median(loads):.2f})")
        print(f"  10^7 quads for every pairing below: {_minutes(wall)} at this pace, {_minutes(idle)} on "
              f"{config.workers} idle cores")
        print("   " + ", ".join(f"{q.name}@{q.bits_corrected}" for q in p.pairings))
    n = sum(len(p.pairings) for p in passes)
    print(f"\nprojected wall time to 10^7 quads for all {n} pairings that run ({len(passes)} "
          f"pass{'es' if len(passes) != 1 else ''}, one after another): {_minutes(total_s)} at the pace measured, "
          f"{_minutes(total_idle_s)} on {config.workers} idle cores")
    for n in not_run:
        print(f"  {n.pairing.name}@{n.pairing.bits_corrected}: {n.status}: {n.reason}")


if __name__ == "__main__":
    main()
