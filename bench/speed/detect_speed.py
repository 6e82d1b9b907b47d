"""Per-frame time of deckmark's ctypes AprilTag path against the wheel's own Python binding.

Both run the same libapriltag 3.4.5 on the same 640x480 frames (the thesis's 24-inch
tagCustom48h12 array and a 2x2 tag36h11 grid, seen through the thesis's camera at several
ranges and tilts), with the same settings, one thread, interleaved call by call, each
frame's calls in a fresh random order (so that machine load, caches and the allocator
favour none). A third call is the bare C function through deckmark's ctypes binding, with
no readout: what the library itself costs. Both bindings return complete records (the
wheel a dict of numpy arrays per tag, deckmark a Detection with corners, centre and
homography), and the script checks that every call found the same number of tags.

Printed per family and decimation: the median per-frame time of each, and three ratios of
ours to the wheel: of those medians (``ratio``), the median of the per-frame ratios (ours and
the wheel on the same frame in the same pass, ``med_ratio``) and of the summed per-view
medians (each view's time is its median over the passes, ``view_ratio``). The overhead
target is ``med_ratio`` and ``view_ratio`` under 1.05; ``ratio`` is printed but is not the
overhead: the views differ up to 3x in time, so a median pooled over all of them falls
between two views and jumps with either. Then the median extra time per frame over the wheel
and over the bare C call (the cost of deckmark's Python side).

A second pass, interleaved the same way, times what a caller sees and what the fallback
costs: ``+use_ratio``, each binding's call followed by a first look at every tag's corners,
and ``py_readout``, deckmark with its readout in Python (``readout="python"``, what runs
where ``apriltag_frame.c`` cannot be compiled) against the wheel; both ``view_ratio``-style.
It runs apart so that its extra Python work does not cool the caches of the first pass's
calls. On a machine shared with other work the ratios move by a few percent between runs:
run it more than once.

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

    from deckmark.bench.detect.pose import look_at_T_cam_array, render_planar_view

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

    from deckmark.bench.detect import apriltag as ad
    from deckmark.bench.detect import DetectorConfig

    theirs = wheel.apriltag(family, threads=1, maxhamming=bits, decimate=decimate, blur=0.0, refine_edges=True)
    config = DetectorConfig(family=family, bits_corrected=bits, quad_decimate=decimate)
    ours = ad.AprilTagDetector.from_config(config)
    ours_py = ad.AprilTagDetector.from_config(config, readout="python")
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

    passes = {
        # the comparison the target is about: the two bindings and the bare C call
        "target": {"ours": lambda img: len(ours.detect(img)), "wheel": lambda img: len(theirs.detect(img)),
                   "bare": bare},
        # what a caller sees, and what the Python readout would cost: in a pass of their own,
        # so that their extra Python work does not cool the caches of the target pass's calls
        "context": {"ours_use": ours_use, "wheel_use": wheel_use,
                    "ours_py": lambda img: len(ours_py.detect(img)), "wheel_ctx": lambda img: len(theirs.detect(img))},
    }
    # times[name][view]: one list of seconds per view
    times = {name: [[] for _ in images] for calls in passes.values() for name in calls}
    found = dict.fromkeys(times, 0)
    perf = time.perf_counter
    with ours, ours_py:
        for calls in passes.values():
            names = list(calls)
            for img in images:  # warm up all of them
                for name in names:
                    calls[name](img)
            # Which call runs first on a frame, and which runs just before which, changes the
            # time by a few percent (caches, the allocator): each frame's calls run in a fresh
            # random order (fixed seed), so each goes first, and follows each other, equally often.
            rng = random.Random(0)
            for _ in range(repeats):
                for view, img in enumerate(images):
                    for name in rng.sample(names, len(names)):
                        t0 = perf()
                        found[name] += calls[name](img)
                        times[name][view].append(perf() - t0)
    if len(set(found.values())) != 1:
        raise AssertionError(f"{family}: detections {found} differ between the bindings")
    pooled = {name: [t for per_view in v for t in per_view] for name, v in times.items()}
    m = {name: statistics.median(v) for name, v in pooled.items()}
    # each view's median over the passes, summed over the views (``view_ratio``, see above)
    per_view = {name: sum(statistics.median(t) for t in v) for name, v in times.items()}

    def paired(a: str, b: str, op) -> float:
        return statistics.median(op(x, y) for x, y in zip(pooled[a], pooled[b]))

    frames_n = len(pooled["ours"])
    return {"family": family, "decimate": decimate, "bits": bits, "frames": frames_n, "readout": ours.readout,
            "detections_per_frame": found["ours"] / frames_n, "ours_median_ms": 1e3 * m["ours"],
            "wheel_median_ms": 1e3 * m["wheel"], "bare_c_median_ms": 1e3 * m["bare"],
            "ratio_of_medians": m["ours"] / m["wheel"],
            "median_of_ratios": paired("ours", "wheel", lambda x, y: x / y),
            "per_view_ratio": per_view["ours"] / per_view["wheel"],
            "extra_us_per_frame": 1e6 * paired("ours", "wheel", lambda x, y: x - y),
            "python_us_per_frame": 1e6 * paired("ours", "bare", lambda x, y: x - y),
            "use_ratio": per_view["ours_use"] / per_view["wheel_use"],
            "py_readout_ratio": per_view["ours_py"] / per_view["wheel_ctx"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=30, help="passes over the frames (default 30)")
    ap.add_argument("--frames", type=int, default=12, help="views per family (default 12)")
    args = ap.parse_args(argv)
    print(f"# deckmark detect_speed: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
          f"python {platform.python_version()}, numpy {np.__version__}")
    print(f"# 640x480, 1 thread, {args.frames} frames x {args.repeats} passes per row, calls interleaved")
    header = ("family", "decimate", "bits", "frames", "det/frame", "ours_ms", "wheel_ms", "bare_c_ms", "ratio",
              "med_ratio", "view_ratio", "extra_us", "ours-bare_us", "+use_ratio", "py_readout")
    print("  ".join(f"{h:>12}" for h in header))
    worst = dict.fromkeys(("ratio_of_medians", "median_of_ratios", "per_view_ratio", "use_ratio",
                           "py_readout_ratio"), 0.0)
    readouts = set()
    for family, bits in (("tagCustom48h12", 1), ("tag36h11", 2)):
        imgs = frames(family, args.frames)
        for decimate in (1.0, 2.0, 4.0):
            r = time_rows(family, imgs, decimate, bits, args.repeats)
            readouts.add(r["readout"])
            for key in worst:
                worst[key] = max(worst[key], r[key])
            print("  ".join(f"{v:>12}" if isinstance(v, str) else f"{v:>12.4g}" for v in
                            (r["family"], r["decimate"], r["bits"], r["frames"], r["detections_per_frame"],
                             r["ours_median_ms"], r["wheel_median_ms"], r["bare_c_median_ms"],
                             r["ratio_of_medians"], r["median_of_ratios"], r["per_view_ratio"],
                             r["extra_us_per_frame"], r["python_us_per_frame"], r["use_ratio"],
                             r["py_readout_ratio"])))
    target = max(worst["median_of_ratios"], worst["per_view_ratio"])
    print(f"# readout: {', '.join(sorted(readouts))}; worst ours / wheel: per-view medians "
          f"{worst['per_view_ratio']:.3f}, median of the per-frame ratios {worst['median_of_ratios']:.3f} "
          f"(target < 1.05: {'met' if target < 1.05 else 'NOT met'}); pooled medians {worst['ratio_of_medians']:.3f}")
    print(f"# worst with a first use of the corners {worst['use_ratio']:.3f}; with the Python readout instead of "
          f"the compiled one {worst['py_readout_ratio']:.3f} (per-view medians)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
