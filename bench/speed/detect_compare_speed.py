"""Two claims of the newer detectors, measured on the same rendered frames.

- rapidtag 0.1.12 claims about 1.6x OpenCV's ArUco speed with pixel-identical detections;
- napa-vision 0.4.1 claims that the smallest tag it finds is 24 px across against 96 px for
  AprilTag 3 at decimate 2 (4x the range), from its own synthetic benchmark.

The frames: Mitsuba renders (``render_frame``, cached in ``.cache/speed/detect_compare``) of
the single 24-inch tag36h11 (``tag36h11_24in``) seen through the thesis's camera
(JeVois AR0135, 125-degree lens, 640x480, sensor noise on), the camera looking down on the
tag from ``--ranges`` ranges spaced evenly in log range from 2 to 26 m (the tag's border
spans about 96 to 7 px), ``--frames`` frames per range, each with its own seed and an
elevation drawn from 70-90 degrees and an azimuth from 0-360 degrees.

Speed: every detector runs on one thread (``cv2.setNumThreads(1)``, rapidtag's pool of 1),
each frame's calls interleaved in a fresh random order, ``--repeats`` times; a frame's time is
its median over the repeats, and the figures are the median over frames of those (``ms``) and
the median over frames of the per-frame speed-up (OpenCV's time over rapidtag's) in the same
corner-refinement mode (``CORNER_REFINE_SUBPIX``, OpenCV's best practice and deckmark's
default for ``aruco``; and ``CORNER_REFINE_APRILTAG``), with the share of frames where the two
gave the same ids.

Range: a tag counts as found when a detector reports tag36h11 with its id and every corner
within a quarter of its side of the truth. Per detector: frames found per range, the smallest
tag side (pixels, the mean of the four border sides from the rendered truth) it found, the
largest range at which it found the tag in every frame, with the Clopper-Pearson interval of
that range's recall, and false detections.

Run::

    .venv/bin/python bench/speed/detect_compare_speed.py
    .venv/bin/python bench/speed/detect_compare_speed.py --ranges 12 --frames 5 --repeats 3   # a quicker look

Napa is PolyForm Noncommercial 1.0.0; measuring it here is noncommercial research use. Without
the package (``pip install 'deckmark[napa]'``) its rows say so and the rest runs.
"""

from __future__ import annotations

import argparse
import os
import platform
import random
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CACHE = ROOT / ".cache" / "speed" / "detect_compare"
SUBPIX = {"cornerRefinementMethod": "CORNER_REFINE_SUBPIX"}
APRILTAG_MODE = {"cornerRefinementMethod": "CORNER_REFINE_APRILTAG"}


def detector_settings() -> dict[str, dict]:
    """Name -> DetectorConfig fields of every detector timed (one thread each)."""
    return {
        "apriltag d2": dict(detector="apriltag", family="tag36h11", bits_corrected=2, quad_decimate=2.0),
        "apriltag d1": dict(detector="apriltag", family="tag36h11", bits_corrected=2, quad_decimate=1.0),
        "wpilib d2": dict(detector="wpilib", family="tag36h11", bits_corrected=2, quad_decimate=2.0),
        "opencv subpix": dict(detector="aruco", family="DICT_APRILTAG_36h11", aruco_params=SUBPIX),
        "rapidtag subpix": dict(detector="rapidtag", family="DICT_APRILTAG_36h11", aruco_params=SUBPIX),
        "opencv apriltag-mode": dict(detector="aruco", family="DICT_APRILTAG_36h11", aruco_params=APRILTAG_MODE),
        "rapidtag apriltag-mode": dict(detector="rapidtag", family="DICT_APRILTAG_36h11", aruco_params=APRILTAG_MODE),
        "napa default": dict(detector="napa", family="tag36h11", bits_corrected=2),
        "napa min_tag_px=8": dict(detector="napa", family="tag36h11", bits_corrected=2,
                                  aruco_params={"min_tag_px": 8}),
    }


def render_frames(n_ranges: int, per_range: int) -> list[tuple[float, np.ndarray, dict]]:
    """(range m, grey image, the tag's truth) for every frame, rendered once and cached."""
    import deckmark.render  # noqa: F401  (before mitsuba: it finds the LLVM Dr.Jit needs)
    import cv2
    from deckmark.render.frame import render_frame
    from deckmark.render.load import load_scene

    rng = np.random.default_rng(18)
    out = []
    for r in np.geomspace(2.0, 26.0, n_ranges):
        for k in range(per_range):
            scene = load_scene(ROOT / "scenarios/render/thesis-faceon.yaml", overrides={
                "marker.array": "tag36h11_24in", "pose.range_m": float(r), "sensor.noise": True,
                "pose.elevation_deg": float(rng.uniform(70.0, 90.0)),
                "pose.azimuth_deg": float(rng.uniform(0.0, 360.0)), "seed": 1000 + len(out), "render.spp": 8})
            rec = render_frame(scene, CACHE)
            out.append((float(r), cv2.imread(str(rec.png_path), cv2.IMREAD_GRAYSCALE), rec.truth["tags"][0]))
    return out


def side_px(corners: np.ndarray) -> float:
    return float(np.mean(np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1)))


def found(detections, truth: dict) -> tuple[bool, int]:
    """Whether the tag was found with its id near its true corners, and the other detections."""
    true = np.asarray(truth["corners_px"], float)
    tol = side_px(true) / 4.0
    hit = any(d.family == "tag36h11" and d.id == truth["id"] and np.abs(d.corners_px - true).max() < tol
              for d in detections)
    return hit, sum(1 for d in detections if not (d.family == "tag36h11" and d.id == truth["id"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ranges", type=int, default=24, help="ranges from 2 to 26 m, evenly in log range")
    ap.add_argument("--frames", type=int, default=10, help="frames per range")
    ap.add_argument("--repeats", type=int, default=5, help="timed calls per detector and frame")
    args = ap.parse_args()

    os.environ.setdefault("RAYON_NUM_THREADS", "1")
    import cv2

    cv2.setNumThreads(1)
    from deckmark import stats
    from deckmark.bench.detect import DetectorConfig, make_detector
    from deckmark.errors import MissingToolError

    frames = render_frames(args.ranges, args.frames)
    detectors, absent = {}, {}
    for name, settings in detector_settings().items():
        try:
            detectors[name] = make_detector(DetectorConfig(nthreads=1, **settings))
        except MissingToolError as exc:
            absent[name] = exc.message
    names = list(detectors)
    times = {n: [[] for _ in frames] for n in names}
    results = {n: [None] * len(frames) for n in names}
    for _, img, _ in frames[:3]:  # warm up
        for n in names:
            detectors[n].detect(img)
    order = random.Random(0)
    perf = time.perf_counter
    for rep in range(args.repeats):
        for i, (_, img, truth) in enumerate(frames):
            for n in order.sample(names, len(names)):
                t0 = perf()
                dets = detectors[n].detect(img)
                times[n][i].append(perf() - t0)
                if rep == 0:
                    results[n][i] = (found(dets.detections, truth), sorted(d.id for d in dets.detections))
    for d in detectors.values():
        d.close()

    per_frame = {n: np.array([statistics.median(t) for t in times[n]]) for n in names}
    print(f"machine: {platform.node()} {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"{len(frames)} frames (640x480, tag36h11 24 in, {args.ranges} ranges 2-26 m x {args.frames}), "
          f"{args.repeats} repeats, one thread each")
    print("\n== host time per frame (median over frames of each frame's median)")
    for n in names:
        print(f"{n:24s} {1e3 * np.median(per_frame[n]):8.2f} ms")
    for a, b in (("rapidtag subpix", "opencv subpix"), ("rapidtag apriltag-mode", "opencv apriltag-mode")):
        if a in per_frame and b in per_frame:
            ratio = per_frame[b] / per_frame[a]
            same = np.mean([results[a][i][1] == results[b][i][1] for i in range(len(frames))])
            print(f"speed-up of {a} over {b}: median per-frame {np.median(ratio):.2f}x "
                  f"[quartiles {np.quantile(ratio, 0.25):.2f}, {np.quantile(ratio, 0.75):.2f}]; "
                  f"same ids on {100 * same:.0f} % of frames")

    print("\n== range: frames with the tag found (id right, corners within a quarter side), per range")
    ranges = sorted({r for r, _, _ in frames})
    sides = {r: np.median([side_px(np.asarray(t["corners_px"])) for rr, _, t in frames if rr == r]) for r in ranges}
    print("range_m  " + " ".join(f"{r:5.1f}" for r in ranges))
    print("side_px  " + " ".join(f"{sides[r]:5.1f}" for r in ranges))
    for n in names:
        hits = [sum(results[n][i][0][0] for i, (rr, _, _) in enumerate(frames) if rr == r) for r in ranges]
        print(f"{n:24s}" + " ".join(f"{h:5d}" for h in hits))
    print(f"\n{'detector':24s} smallest_side_px  reliable_range_m (all {args.frames} found; recall interval)  "
          f"false_detections")
    smallest, reliable_m = {}, {}
    for n in names:
        hit_sides = [side_px(np.asarray(t["corners_px"])) for i, (_, _, t) in enumerate(frames) if results[n][i][0][0]]
        full = [r for r in ranges if all(results[n][i][0][0] for i, (rr, _, _) in enumerate(frames) if rr == r)]
        reliable = max(full) if full else float("nan")
        lo, hi = stats.clopper_pearson(args.frames, args.frames)
        fp = sum(results[n][i][0][1] for i in range(len(frames)))
        smallest[n], reliable_m[n] = (min(hit_sides) if hit_sides else float("nan")), reliable
        print(f"{n:24s} {min(hit_sides) if hit_sides else float('nan'):16.1f}  {reliable:6.2f} "
              f"[{100 * lo:.0f}, {100 * hi:.0f}] %{'':26s} {fp}")
    for n, why in absent.items():
        print(f"{n:24s} not run: {why}")
    # napa's claim: its smallest tag 24 px against 96 px for AprilTag 3 at decimate 2, 4x the range
    base = "apriltag d2"
    for n in ("napa default", "napa min_tag_px=8"):
        if n in smallest and base in smallest:
            print(f"{n} against {base}: smallest tag {smallest[base]:.1f} / {smallest[n]:.1f} px = "
                  f"{smallest[base] / smallest[n]:.2f}x smaller; reliable range {reliable_m[n]:.2f} / "
                  f"{reliable_m[base]:.2f} m = {reliable_m[n] / reliable_m[base]:.2f}x (the claim: 4x)")


if __name__ == "__main__":
    main()
