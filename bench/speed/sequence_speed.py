"""Frames per second of a sequence rendered by moving one loaded scene, against frames built one by one.

The sequence: the thesis's hover (2 m behind and 2 m above the deck, the camera on the
mount of eqs. 4.6-4.7) over the deck of Table 5.2's fourth row (0.24 m, 0.5 Hz), with hover
sway, at 48 Hz, the single 24-inch tag36h11, sun at 60 degrees. Each frame is rendered twice
in this one process, the two ways interleaved frame by frame so that machine load favours
neither: by ``render.sequence.SequenceRenderer`` (the loaded scene moved through
``mi.traverse``) and by ``render.frame.render_radiance`` (the scene dictionary loaded
afresh), both on the camera plugin, both timed from the scene spec to the radiance
(geometry, dictionary, load or update, render). Printed: frames per second of each, their
ratio, how many frames the sequence renderer had to load afresh, how many frames were not
bit-identical between the two ways, the largest share of a frame's pixels that differ by more
than 1e-5 of its brightest, and the largest difference. Vertices moved in place round in
float32 differently from a fresh build's; most pixels agree to a few 1e-7, and now and then
a sample grazing an edge lands on its other side (one of a pixel's samples changes).

The camera plugin's pose and motion are opaque Dr.Jit values (render/camera_sensor.py), so
neither way compiles a new kernel for a moved camera; before that change each frame of a
sequence compiled its own (about 1.4 s on 2 cores at 160x120), whichever way it was built.

Run::

    .venv/bin/python bench/speed/sequence_speed.py                  # 480 frames, 160x120, 4 spp
    .venv/bin/python bench/speed/sequence_speed.py --frames 48 --width 640 --height 480
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=480)
    ap.add_argument("--width", type=int, default=160)
    ap.add_argument("--height", type=int, default=120)
    ap.add_argument("--spp", type=int, default=4)
    a = ap.parse_args(argv)

    from deckmark.bench.detect.pose import T_vehicle_cam_thesis
    from deckmark.bench.sequence.frames import frame_scene
    from deckmark.bench.sequence.trajectory import THESIS_FRAME_RATE_HZ, Hover, Sway
    from deckmark.render.frame import render_radiance
    from deckmark.render.geometry import scene_geometry
    from deckmark.render.load import load_scene
    from deckmark.render.scene import load_marker
    from deckmark.render.seastate import THESIS_TABLE_5_2
    from deckmark.render.sequence import SequenceRenderer
    from deckmark.render.variant import ensure_variant

    variant = ensure_variant(None)
    wave = THESIS_TABLE_5_2[4]
    base = load_scene({"camera": {"preset": "jevois-ar0135-125deg", "width_px": a.width, "height_px": a.height},
                       "marker": {"array": "tag36h11_24in"}, "sun": {"elevation_deg": 60.0, "azimuth_deg": 135.0},
                       "render": {"spp": a.spp}, "seed": 1})
    array = load_marker(base)
    traj = Hover(duration_s=(a.frames - 1) / THESIS_FRAME_RATE_HZ, point_m=(-2.0, 0.0, -2.0), wave=wave, sway=Sway(seed=1))
    motion = traj.at(traj.frame_times())
    T_V_C = T_vehicle_cam_thesis()
    seq = SequenceRenderer()
    t_seq = t_fresh = 0.0
    unequal, worst, share = 0, 0.0, 0.0
    for i in range(len(motion.t_s)):
        spec = frame_scene(base, motion, i, T_V_C, wave)
        t0 = time.perf_counter()
        moved, _ = seq.render(spec, scene_geometry(spec, array), a.spp)
        t1 = time.perf_counter()
        fresh, _ = render_radiance(spec, scene_geometry(spec, array), a.spp, force_plugin=True)
        t2 = time.perf_counter()
        t_seq += t1 - t0
        t_fresh += t2 - t1
        diff = np.abs(moved - fresh) / max(float(fresh.max()), 1e-12)
        worst = max(worst, float(diff.max()))
        share = max(share, float(np.mean(diff > 1e-5)))
        unequal += int(not np.array_equal(moved, fresh))
    n = len(motion.t_s)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs; variant {variant}; "
          f"{n} frames {a.width}x{a.height} at {a.spp} spp")
    print(f"moved in place: {n / t_seq:.2f} frames/s ({seq.rebuilds} loaded afresh, {seq.updates} moved)")
    print(f"built one by one: {n / t_fresh:.2f} frames/s")
    print(f"ratio: {t_fresh / t_seq:.2f}x; frames not bit-identical: {unequal} of {n}; at most {100 * share:.3f} % "
          f"of a frame's pixels differ by more than 1e-5 of its brightest, the largest by {worst:.1e}")


if __name__ == "__main__":
    main()
