"""Bench throughput with rendering cached, against the detector called directly in a loop.

Measures, on this machine, side by side in one run:

- ``bench``: ``run_scenario`` of a thesis-hover cut (640x480 frames of the 24-inch
  tagCustom48h12 array, already rendered and cached; ``quad_decimate`` 1 and 2; ARM cost off)
  into a fresh output folder, so every part is scored: scene validation, the Dask cluster,
  the cached-frame look-ups, PNG decoding, detection, matching, both pose methods, Parquet
  parts, the merged tables and summaries. Wall time, one worker thread (like the loop) and
  all cores.
- ``direct``: the same detector configurations built and called on the same images
  (decoded once, beforehand) in a plain loop.

Prints (frames x configurations) per second for both, the ratio, and our overhead split into
the fixed part (cluster start, validation, merging) and the part per frame x configuration.
Rendering throughput is the render issue's figure (``bench/speed/render_speed.py``); this script
prints the rendering time of its own frames when it has to render them (first run only).

Run: ``.venv/bin/python bench/speed/bench_speed.py [--frames N] [--repeats R]``.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
CACHE = ROOT / ".cache" / "bench_speed"


def speed_scenario(frames: int, pose_methods=("largest_tag", "joint")):
    from deckmark.scenario import load_scenario

    path = ROOT / "scenarios" / "thesis-hover.yaml"
    data = yaml.safe_load(path.read_text())
    data.update(name="bench-speed", armcost={"enabled": False}, frames=frames, pose_methods=list(pose_methods))
    data["negatives"] = {"frames": 0}
    data["layouts"][0]["detector"] = {"family": "tagCustom48h12[0-3]", "bits_corrected": 2, "nthreads": 1}
    data["detectors"] = {"grid": {"quad_decimate": [1.0, 2.0]}}
    return load_scenario(data, source=str(path))


def direct_loop(images, configs) -> float:
    from deckmark.bench.detect import make_detector

    t0 = time.perf_counter()
    detectors = [make_detector(c) for c in configs]  # a loop builds its detectors (decode tables) too
    for d in detectors:
        for image in images:
            d.detect(image)
    elapsed = time.perf_counter() - t0
    for d in detectors:
        d.close()
    return elapsed


def main() -> None:
    import cv2

    from deckmark.bench.scenario_run import build_plan
    from deckmark.bench.sweep import run_scenario

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    sc = speed_scenario(args.frames)
    t0 = time.perf_counter()
    first = run_scenario(sc, Path(tempfile.mkdtemp(prefix="bench-speed-warm-")), frames_dir=CACHE, progress=False,
                         workers=1)
    fr = first.tables["frames"]
    size = f"{int(fr['width_px'].iloc[0])}x{int(fr['height_px'].iloc[0])}"  # the scenario's camera, as rendered
    if first.frames_rendered:
        print(f"rendered {first.frames_rendered} frames ({size}, {sc.spp} spp) in {time.perf_counter() - t0:.1f} s "
              f"(once; cached under {CACHE})")
    plan = build_plan(sc)
    n_items = len(plan.frames) * len(plan.configs)
    pngs = sorted({str(p) for p in (CACHE / "frames").glob("*.png")})
    ids = list(dict.fromkeys(fr["frame_id"]))
    images = [cv2.imread(str(CACHE / "frames" / f"{fid}.png"), cv2.IMREAD_GRAYSCALE) for fid in ids]
    assert len(images) == len(plan.frames) and len(pngs) >= len(images)
    detect_only = speed_scenario(args.frames, pose_methods=())
    runs = {"bench, detect+score, 1 thread": (detect_only, 1), "bench, +2 pose methods, 1 thread": (sc, 1),
            "bench, +2 pose methods, all cores": (sc, None)}
    rows: dict[str, list[float]] = {"direct loop": [], **{k: [] for k in runs}, "fixed": []}
    for _ in range(args.repeats):
        rows["direct loop"].append(direct_loop(images, plan.detector_configs))
        for key, (scenario, workers) in runs.items():
            out = Path(tempfile.mkdtemp(prefix="bench-speed-"))
            t = time.perf_counter()
            run_scenario(scenario, out, frames_dir=CACHE, progress=False, workers=workers)
            rows[key].append(time.perf_counter() - t)
        # the fixed part: validation, cluster, cache look-ups and merging, with every part done
        t = time.perf_counter()
        run_scenario(sc, out, frames_dir=CACHE, progress=False, workers=1)
        rows["fixed"].append(time.perf_counter() - t)
    med = {k: statistics.median(v) for k, v in rows.items()}
    print(f"{len(plan.frames)} frames x {len(plan.configs)} configurations = {n_items} items, {size}, "
          f"tagCustom48h12[0-3] bits 2, decimate 1 and 2; medians of {args.repeats} runs")
    print(f"{'':36s}{'wall s':>9s}{'items/s':>9s}{'x direct':>10s}{'ms/item':>9s}")
    direct_item = med["direct loop"] / n_items
    fixed = med["fixed"]
    for key in ("direct loop", *runs):
        per_item = (med[key] - (0.0 if key == "direct loop" else fixed)) / n_items
        print(f"{key:36s}{med[key]:9.3f}{n_items / med[key]:9.1f}{med[key] / med['direct loop']:10.3f}"
              f"{1e3 * per_item:9.2f}")
    print(f"fixed cost per run (validation, cluster, cached-frame look-ups, merge; measured as a rerun with "
          f"every part done): {fixed:.3f} s")
    for key in runs:
        if "1 thread" in key:
            per_item = (med[key] - fixed) / n_items
            print(f"per-item overhead over the direct loop, {key}: {100 * (per_item / direct_item - 1):+.1f} %")


if __name__ == "__main__":
    main()
