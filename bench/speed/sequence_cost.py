"""What a sequence scenario's frames cost in CPU time, split into rendering, detection and the rest.

Runs the first ``--frames`` frames of one condition of a sequence scenario (``deckmark
sequence``'s own code, into a fresh folder, so nothing comes from the frame cache) and
measures the process's CPU seconds (user plus system, every thread and waited-for child,
``resource.getrusage``) spent in ``render.frame.render_frame`` (the Mitsuba render, its
sensor model and its files), in the detector's ``detect`` and in everything else (pose,
IMU, UKF, overlay, parts). CPU time, unlike wall time, hardly depends on what else shares
the cores, which is why it is the figure to scale from on a shared machine.

Printed: frames, CPU s per frame of each share, wall s per frame, the 1-minute load
average before and after, and an estimate for the whole scenario (every condition at its
stride) on 2 idle cores: the render's CPU over 2 (Mitsuba's LLVM backend keeps every core
busy) plus detection and the rest taken as serial (libapriltag's worker pool and the
Python around it use one core for much of a frame): a pessimistic split, and an estimate,
not a timing of an idle run.

Run::

    .venv/bin/python bench/speed/sequence_cost.py scenarios/thesis-hover-sequence.yaml --condition 5.2:4 --frames 24
"""

from __future__ import annotations

import argparse
import contextlib
import os
import resource
import tempfile
import time


def _cpu() -> float:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("--condition", required=True, help="one wave condition, e.g. 5.2:4")
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--cores", type=int, default=2, help="idle cores the estimate is for")
    args = ap.parse_args(argv)

    import deckmark.render.frame as frame_mod
    import deckmark.bench.detect.registry as registry
    from deckmark.bench.sequence.run import build_trajectory, load_sequence_scenario, run_sequences
    from deckmark.render.seastate import THESIS_TABLE_5_2, THESIS_TABLE_6_1

    spent = {"render": 0.0, "detect": 0.0}
    render_frame, make_detector = frame_mod.render_frame, registry.make_detector

    def timed_render(*a, **kw):
        c0 = _cpu()
        try:
            return render_frame(*a, **kw)
        finally:
            spent["render"] += _cpu() - c0

    @contextlib.contextmanager
    def timed_detector(cfg):
        with make_detector(cfg) as det:
            class Timed:
                def __getattr__(self, name):
                    return getattr(det, name)

                def detect(self, image):
                    c0 = _cpu()
                    try:
                        return det.detect(image)
                    finally:
                        spent["detect"] += _cpu() - c0
            yield Timed()

    frame_mod.render_frame, registry.make_detector = timed_render, timed_detector
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="sequence-cost-") as out:
        c0, w0 = _cpu(), time.perf_counter()
        table = run_sequences(args.scenario, out, conditions=[args.condition], max_frames=args.frames)
        cpu, wall = _cpu() - c0, time.perf_counter() - w0
    n = len(table)
    rest = cpu - spent["render"] - spent["detect"]
    print(f"{args.scenario} {args.condition}: {n} frames, load {load0:.1f} -> {os.getloadavg()[0]:.1f}")
    print(f"CPU s/frame: all {cpu / n:.2f}, render {spent['render'] / n:.2f}, detect {spent['detect'] / n:.2f}, "
          f"rest {rest / n:.2f} (render share {spent['render'] / cpu:.0%}); wall s/frame {wall / n:.2f} (shared cores)")

    sc = load_sequence_scenario(args.scenario)
    tables = {"5.2": THESIS_TABLE_5_2, "6.1": THESIS_TABLE_6_1}
    total = 0
    for c in sc["conditions"]:
        t, r = c.split(":")
        traj = build_trajectory(sc["trajectory"], tables[t][int(r)], 0)
        total += len(traj.frame_times(rate_hz=float(sc["trajectory"].get("rate_hz", 48.0)),
                                      stride=int(sc["trajectory"].get("stride", 1))))
    per_frame = spent["render"] / n / args.cores + (spent["detect"] + rest) / n
    print(f"estimate for all {total} frames of {sc['name']} at stride {sc['trajectory'].get('stride', 1)}: "
          f"{total * cpu / n / 60:.1f} CPU-minutes; on {args.cores} idle cores about {total * per_frame / 60:.1f} min "
          f"(render over {args.cores} cores, the rest serial; {total * cpu / n / args.cores / 60:.1f} min if "
          f"everything used every core) -- an estimate from this condition's CPU time, not an idle run")


if __name__ == "__main__":
    main()
