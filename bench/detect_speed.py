"""Per-frame time of deckmark's ctypes AprilTag path against the wheel's own Python binding.

Both run the same libapriltag 3.4.5 on the same 640x480 frames (the thesis's 24-inch
tagCustom48h12 array and a 2x2 tag36h11 grid, seen through the thesis's camera at several
ranges and tilts), with the same settings, one thread, interleaved call by call, each
frame's calls in a fresh random order (so that machine load, caches and the allocator
favour none). A third call is the bare C function through deckmark's ctypes binding, with
no readout: what the library itself costs. Both bindings return complete records (the
wheel a dict of numpy arrays per tag, deckmark a Detection with corners, centre and
homography), and the script checks that all three found the same number of tags.

Printed per family and decimation: the median per-frame time of each, the ratio of the
medians (ours / wheel), the median of the per-frame ratios (ours and the wheel on the same
frame, in the same pass), the median extra time per frame over the wheel and over the bare C
call (the cost of deckmark's Python side), and the ratio of the medians when each call is
followed by a first look at every tag's corners (``+use``). The overhead target is a ratio
under 1.05. On a machine shared with other work the ratios move by a few percent between
runs: run it more than once.

Run::

    .venv/bin/python -m deckmark.bench.detect_speed
    .venv/bin/python -m deckmark.bench.detect_speed --repeats 60 --frames 12

tagCustom48h12 is timed at bits_corrected 1 on both sides: at 2 the full family's decode
table is 4.67e9 bytes (3 * 16 * 42211 * (1 + 48 + 48*47)) in each detector, which
deckmark refuses (above 1024 MiB); the wheel cannot load the thesis's 4-code subset.
"""

from __future__ import annotations

import argparse
import os
import platform
import random
import statistics
import time

import numpy as np


def frames(family: str, n: int) -> list[np.ndarray]:
    from deckmark.camera import load_camera
    from deckmark.markers.boards import grid_array
    from deckmark.markers.recursive import recursive_array
    from deckmark.markers.texture import array_texture

    from deckmark.bench.pose import look_at_T_cam_array, render_planar_view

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


def time_rows(family: str, images: list[np.ndarray], decimate: float, bits: int, repeats: int) -> dict:
    import apriltag as wheel

    from deckmark.bench import apriltag_detector as ad
    from deckmark.bench.detect import DetectorConfig, make_detector

    theirs = wheel.apriltag(family, threads=1, maxhamming=bits, decimate=decimate, blur=0.0, refine_edges=True)
    ours = make_detector(DetectorConfig(family=family, bits_corrected=bits, quad_decimate=decimate))
    lib = ad._lib()

    def bare(img: np.ndarray) -> int:
        h, w = img.shape
        za = lib.detect_raw(ours._td_addr, ad._IMAGE_U8.pack(w, h, w, img.__array_interface__["data"][0]))
        n = ad._INT_AT(za + ad._ZARRAY_SIZE_OFFSET).value
        lib.destroy_raw(za)
        return n

    # "+use": the detect call and then a first look at every tag's corners, the least any
    # caller does; whatever Python runs first after the C call finds its caches cold, in the
    # readout or in the caller's code, so this pair compares the bindings as a pipeline sees them.
    looked = []

    def ours_use(img: np.ndarray) -> int:
        dets = ours.detect(img).detections
        looked.append(sum(float(d.corners_px[0, 0]) for d in dets))
        return len(dets)

    def wheel_use(img: np.ndarray) -> int:
        dets = theirs.detect(img)
        looked.append(sum(float(d["lb-rb-rt-lt"][0, 0]) for d in dets))
        return len(dets)

    calls = {"ours": lambda img: len(ours.detect(img)), "wheel": lambda img: len(theirs.detect(img)), "bare": bare,
             "ours_use": ours_use, "wheel_use": wheel_use}
    names = list(calls)
    times = {name: [] for name in names}
    found = {name: 0 for name in names}
    perf = time.perf_counter
    with ours:
        for img in images:  # warm up all of them
            for name in names:
                calls[name](img)
        # Which call runs first on a frame, and which runs just before which, changes the time
        # by a few percent (caches, the allocator): each frame's calls run in a fresh random
        # order (fixed seed), so each call goes first, and follows each other, equally often.
        rng = random.Random(0)
        for _ in range(repeats):
            for img in images:
                for name in rng.sample(names, len(names)):
                    t0 = perf()
                    found[name] += calls[name](img)
                    times[name].append(perf() - t0)
    if len(set(found.values())) != 1:
        raise AssertionError(f"{family}: detections {found} differ between the bindings")
    m = {name: statistics.median(v) for name, v in times.items()}

    def paired(a: str, b: str, op) -> float:
        return statistics.median(op(x, y) for x, y in zip(times[a], times[b]))

    frames_n = len(times["ours"])
    return {"family": family, "decimate": decimate, "bits": bits, "frames": frames_n,
            "detections_per_frame": found["ours"] / frames_n, "ours_median_ms": 1e3 * m["ours"],
            "wheel_median_ms": 1e3 * m["wheel"], "bare_c_median_ms": 1e3 * m["bare"],
            "ratio_of_medians": m["ours"] / m["wheel"],
            "median_of_ratios": paired("ours", "wheel", lambda x, y: x / y),
            "extra_us_per_frame": 1e6 * paired("ours", "wheel", lambda x, y: x - y),
            "python_us_per_frame": 1e6 * paired("ours", "bare", lambda x, y: x - y),
            "use_ratio_of_medians": m["ours_use"] / m["wheel_use"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=30, help="passes over the frames (default 30)")
    ap.add_argument("--frames", type=int, default=12, help="views per family (default 12)")
    args = ap.parse_args(argv)
    print(f"# deckmark detect_speed: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
          f"python {platform.python_version()}, numpy {np.__version__}")
    print(f"# 640x480, 1 thread, {args.frames} frames x {args.repeats} passes per row, calls interleaved")
    header = ("family", "decimate", "bits", "frames", "det/frame", "ours_ms", "wheel_ms", "bare_c_ms", "ratio",
              "med_ratio", "extra_us", "ours-bare_us", "+use_ratio")
    print("  ".join(f"{h:>14}" for h in header))
    worst = worst_paired = worst_use = 0.0
    for family, bits in (("tagCustom48h12", 1), ("tag36h11", 2)):
        imgs = frames(family, args.frames)
        for decimate in (1.0, 2.0, 4.0):
            r = time_rows(family, imgs, decimate, bits, args.repeats)
            worst = max(worst, r["ratio_of_medians"])
            worst_paired = max(worst_paired, r["median_of_ratios"])
            worst_use = max(worst_use, r["use_ratio_of_medians"])
            print("  ".join(f"{v:>14}" if isinstance(v, str) else f"{v:>14.4g}" for v in
                            (r["family"], r["decimate"], r["bits"], r["frames"], r["detections_per_frame"],
                             r["ours_median_ms"], r["wheel_median_ms"], r["bare_c_median_ms"],
                             r["ratio_of_medians"], r["median_of_ratios"], r["extra_us_per_frame"],
                             r["python_us_per_frame"], r["use_ratio_of_medians"])))
    print(f"# worst ratio of medians (ours / wheel): {worst:.3f}, worst median of per-frame ratios: {worst_paired:.3f}; "
          f"target < 1.05: {'met' if max(worst, worst_paired) < 1.05 else 'NOT met'}; worst with a first use of the "
          f"corners: {worst_use:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
