"""deckmark.bench.armcost: what a detector configuration costs on the JeVois A33 (Cortex-A7).

The thesis's camera ran AprilTag on its own quad-core Cortex-A7 at 1.35 GHz and reached 48 Hz
at 640x480 (Nicholson 2022, section 3.3). Host timings cannot say whether another layout or
setting keeps that rate, so this room runs the detector's own C code compiled for ARMv7 and
counts what it executes. One stage per module, each importing only those above it here::

    budget.py     the target (cores, clock, IPC) and what a frame must fit in; time from instructions
    toolchain.py  AprilTag C 3.4.5 cross-built for the Cortex-A7 with the driver and the QEMU plugin
    driver.py     one emulated run of the driver: its options from a DetectorConfig, its inputs, counts
    schedule.py   the counted workerpool tasks placed on N cores, the critical path of a frame
    cost.py       frame_costs, the bench's one call: time, memory and the verdict per frame, cached
    thesis.py     the thesis's configuration on its own array, next to its 48 Hz
    cli.py        deckmark armcost
    csrc/         the driver, the counting plugin and the allocation and task markers (C)

It reads detector settings from ``deckmark.bench.detect.config`` (and the library's limits
from ``detect.apriltag``) and sits below the sweep engine, which costs frames through
``cost.frame_costs``.
"""
