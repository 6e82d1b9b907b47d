"""deckmark.bench.armcost: what a detector configuration costs on the JeVois A33 (Cortex-A7).

``model.py`` builds libapriltag 3.4.5 for ARMv7 with a driver and a QEMU plugin of its own
(C sources in ``csrc/``), counts the instructions each frame executes under emulation and
turns them into time on N cores at a stated IPC and clock; ``cli.py`` is ``deckmark armcost``.
It reads detector settings from ``deckmark.bench.detect.config`` and sits below the sweep
engine, which costs frames through it.
"""
