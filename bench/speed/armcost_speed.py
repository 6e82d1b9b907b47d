"""Wall time of one counted ARM frame against one native frame, side by side.

    .venv/bin/python bench/speed/armcost_speed.py [--frames 10] [--repeats 5]

One 640x480 frame (the thesis's recursive tagCustom48h12 array, 4-code subset, bits
corrected 2, decimate 2, one thread) is detected by the same driver source run three ways:
native x86-64, ARM under plain qemu-arm, and ARM under qemu-arm with the counting plugin,
in its default inline mode (what the counted build uses) and in the per-thread callback
mode (which serves only the real-threads check). Per-frame time is (time for 1 + N copies -
time for 1 copy) / N, so start-up and the decode table are not in it; medians over the
repeats of wall time and of CPU time (user + system of the child, the figure least disturbed
by other work on the machine). Last, the frame's instruction count under the model's flags
and under Debian's generic armhf flags.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from deckmark.bench.armcost.driver import MARKERS, driver_args, parse_plugin, run_driver, write_family_text, write_pgm
from deckmark.bench.armcost.thesis import THESIS_CONFIG, recursive_array_image
from deckmark.bench.armcost.toolchain import CORTEX_A7_FLAGS, GENERIC_ARMHF_FLAGS, build
from deckmark.bench.detect.config import THESIS_FAMILY


def _times(cmd: list[str]) -> tuple[float, float]:
    """(wall, CPU) seconds of one run; CPU time (user + system of the child) is the figure
    least disturbed when other work shares the machine's cores."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=600)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=10,
                    help="N: copies of the frame in the long run, per-frame time = difference / N (default 10)")
    ap.add_argument("--repeats", type=int, default=5, help="runs of each variant; medians over them (default 5)")
    args = ap.parse_args(argv)
    b = build(quiet=False)
    config = THESIS_CONFIG      # the bench's DetectorConfig: decimate 2, 1 thread, 2 bits
    with tempfile.TemporaryDirectory(prefix="armcost-speed-") as tmp:
        tmpdir = Path(tmp)
        frame = tmpdir / "frame.pgm"
        write_pgm(frame, recursive_array_image())
        from deckmark.families.registry import load_family
        fam_file = tmpdir / "family.txt"
        write_family_text(load_family(THESIS_FAMILY), fam_file)
        counts = tmpdir / "counts.txt"
        markers = b.markers[b.driver_tasks.name]
        marks = [f"{m}={markers[m]:#x}" for m in MARKERS]
        plugin = ",".join([str(b.plugin), f"out={counts}", "per_vcpu=0", *marks])
        plugin_vcpu = ",".join([str(b.plugin), f"out={counts}.vcpu", "per_vcpu=1", *marks])
        tail = [*driver_args(config), "-F", str(fam_file)]
        variants = {
            "native x86-64": [str(b.host_driver), *tail],
            "qemu-arm": [b.qemu_arm, str(b.driver_tasks), *tail],
            "qemu-arm + plugin": [b.qemu_arm, "-plugin", plugin, "-d", "plugin", str(b.driver_tasks), *tail],
            "  (per-thread mode)": [b.qemu_arm, "-plugin", plugin_vcpu, "-d", "plugin", str(b.driver_tasks), *tail],
        }
        per_frame: dict[str, list[float]] = {k: [] for k in variants}
        per_frame_cpu: dict[str, list[float]] = {k: [] for k in variants}
        for _ in range(args.repeats):
            for name, cmd in variants.items():
                one = _times(cmd + [str(frame)])
                many = _times(cmd + [str(frame)] * (1 + args.frames))
                per_frame[name].append((many[0] - one[0]) / args.frames)
                per_frame_cpu[name].append((many[1] - one[1]) / args.frames)
        instructions = parse_plugin(counts.read_text())[1].total
    image = recursive_array_image()
    generic = run_driver([image], config, flags=GENERIC_ARMHF_FLAGS)
    tuned = run_driver([image], config)
    med = {k: statistics.median(v) for k, v in per_frame.items()}
    cpu = {k: statistics.median(v) for k, v in per_frame_cpu.items()}
    print(f"one 640x480 frame, {THESIS_FAMILY}, decimate 2, 1 thread, bits corrected 2; "
          f"{instructions / 1e6:.1f} M ARM instructions; {args.repeats} repeats of {args.frames} frames")
    print(f"  {'':<20s} {'wall':>9s} {'CPU':>9s}  ms/frame, medians")
    for name in med:
        print(f"  {name:<20s} {med[name] * 1e3:9.2f} {cpu[name] * 1e3:9.2f}")
    for label, stat in (("wall", med), ("CPU", cpu)):
        print(f"  {label:>4s}: counted ARM / native {stat['qemu-arm + plugin'] / stat['native x86-64']:5.1f}x; "
              f"plain qemu-arm / native {stat['qemu-arm'] / stat['native x86-64']:5.1f}x; "
              f"plugin over plain qemu {(stat['qemu-arm + plugin'] / stat['qemu-arm'] - 1) * 100:+5.1f}% "
              f"(target < 10%); per-thread mode {(stat['  (per-thread mode)'] / stat['qemu-arm'] - 1) * 100:+5.1f}%")
    print(f"instructions for the same frame: {' '.join(CORTEX_A7_FLAGS)}: "
          f"{tuned.frames[0].total / 1e6:.2f} M; Debian generic {' '.join(GENERIC_ARMHF_FLAGS)}: "
          f"{generic.frames[0].total / 1e6:.2f} M ({(generic.frames[0].total / tuned.frames[0].total - 1) * 100:+.1f}%)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
