"""Per-frame time of deckmark's ctypes AprilTag path against the wheel's own Python binding.

Both run the same libapriltag 3.4.5 on the same 640x480 frames (the thesis's 24-inch
tagCustom48h12 array and a 2x2 tag36h11 grid, seen through the thesis's camera at several
ranges and tilts), with the same settings, one thread, alternating call by call (and which
goes first) so that machine load and caches favour neither. Printed: the median per-frame
time of each and their ratio for every family and decimation; the overhead target is a
ratio under 1.05.

Run::

    .venv/bin/python -m deckmark.bench.detect_speed
    .venv/bin/python -m deckmark.bench.detect_speed --repeats 50

tagCustom48h12 is timed at bits_corrected 1 on both sides: at 2 its decode table is
4.67 GB (3 * 42211 * 2305 slots of 16 bytes) in each of the two detectors.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np


def frames(family: str, n: int) -> list[np.ndarray]:
    from deckmark.camera import load_camera
    from deckmark.markers.boards import grid_array
    from deckmark.markers.recursive import recursive_array
    from deckmark.markers.texture import array_texture

    from .pose import look_at_T_cam_array, render_planar_view

    cam = load_camera("jevois-ar0135-125deg")
    if family == "tagCustom48h12":
        spec = recursive_array("tagCustom48h12", [0, 1, 2, 3], 0.6096)
    else:
        spec = grid_array(family, [0, 1, 2, 3], 2, 2, 0.25, 0.05)
    tex, A = array_texture(spec, 2)
    rng = np.random.default_rng(7)
    out = []
    for k in range(n):
        r = 0.8 + 2.2 * k / max(1, n - 1)
        tilt = np.radians(10 + 40 * rng.random())
        az = 2 * np.pi * rng.random()
        pos = r * np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), -np.cos(tilt)])
        out.append(render_planar_view(tex, A, look_at_T_cam_array(pos), cam, supersample=2))
    return out


def time_pair(family: str, images: list[np.ndarray], decimate: float, bits: int, repeats: int) -> dict:
    import apriltag as wheel

    from .detect import DetectorConfig, make_detector

    theirs = wheel.apriltag(family, threads=1, maxhamming=bits, decimate=decimate, blur=0.0, refine_edges=True)
    ours = make_detector(DetectorConfig(family=family, bits_corrected=bits, quad_decimate=decimate))
    t_ours, t_theirs, n_ours, n_theirs = [], [], 0, 0
    with ours:
        for img in images:  # warm up both
            ours.detect(img)
            theirs.detect(img)
        for rep in range(repeats):
            for k, img in enumerate(images):
                # whichever runs second finds the frame in cache: take turns going first
                if (rep + k) % 2 == 0:
                    t0 = time.perf_counter()
                    n_ours += len(ours.detect(img))
                    t1 = time.perf_counter()
                    n_theirs += len(theirs.detect(img))
                    t2 = time.perf_counter()
                    t_ours.append(t1 - t0)
                    t_theirs.append(t2 - t1)
                else:
                    t0 = time.perf_counter()
                    n_theirs += len(theirs.detect(img))
                    t1 = time.perf_counter()
                    n_ours += len(ours.detect(img))
                    t2 = time.perf_counter()
                    t_theirs.append(t1 - t0)
                    t_ours.append(t2 - t1)
    if n_ours != n_theirs:
        raise AssertionError(f"{family}: {n_ours} detections here, {n_theirs} by the wheel's binding")
    per_frame = [a / b for a, b in zip(t_ours, t_theirs)]
    m_ours, m_theirs = statistics.median(t_ours), statistics.median(t_theirs)
    return {"family": family, "decimate": decimate, "bits": bits, "frames": len(t_ours),
            "detections_per_frame": n_ours / len(t_ours), "ours_median_ms": 1e3 * m_ours,
            "wheel_median_ms": 1e3 * m_theirs, "ratio_of_medians": m_ours / m_theirs,
            "median_of_ratios": statistics.median(per_frame)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=20, help="passes over the frames (default 20)")
    ap.add_argument("--frames", type=int, default=6, help="views per family (default 6)")
    args = ap.parse_args(argv)
    print(f"# deckmark detect_speed: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    print(f"# 640x480, 1 thread, {args.frames} frames x {args.repeats} passes per row, alternating calls")
    header = ("family", "decimate", "bits", "frames", "det/frame", "ours_ms", "wheel_ms", "ratio", "med_ratio")
    print("  ".join(f"{h:>14}" for h in header))
    worst = 0.0
    for family, bits in (("tagCustom48h12", 1), ("tag36h11", 2)):
        imgs = frames(family, args.frames)
        for decimate in (1.0, 2.0, 4.0):
            r = time_pair(family, imgs, decimate, bits, args.repeats)
            worst = max(worst, r["ratio_of_medians"])
            print("  ".join(f"{v:>14}" if isinstance(v, str) else f"{v:>14.4g}" for v in
                            (r["family"], r["decimate"], r["bits"], r["frames"], r["detections_per_frame"],
                             r["ours_median_ms"], r["wheel_median_ms"], r["ratio_of_medians"],
                             r["median_of_ratios"])))
    print(f"# worst ratio of medians (ours / wheel): {worst:.3f}; target < 1.05: {'met' if worst < 1.05 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
