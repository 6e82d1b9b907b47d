"""deckmark.bench.detect: the detectors, their settings, their records and pose from them.

One module per stage, imports pointing one way (each imports only those above it here)::

    config.py          DetectorConfig: every setting a sweep may vary (imports no detector)
    interface.py       Detection, FrameDetections, the Detector protocol (imports no detector)
    refine.py          sub-pixel corner refinement shared by every detector
    apriltag_frame.py  the compiled per-frame readout of libapriltag (apriltag_frame.c)
    apriltag.py        libapriltag 3.4.5 through ctypes
    aruco.py           OpenCV ArUco and ChArUco
    registry.py        detector names -> classes; make_detector
    pose.py            tag and array pose from detections
    cli.py             ``deckmark detect``

A new detector is a new module beside ``apriltag.py`` and one line in ``registry.DETECTORS``.
The names most callers need are importable from here::

    from deckmark.bench.detect import DetectorConfig, make_detector

They are loaded on first use, so importing ``deckmark.bench.detect.config`` alone (the ARM
cost model does) loads no detector.
"""

from __future__ import annotations

_EXPORTS = {
    "DetectorConfig": "config",
    "Detection": "interface", "FrameDetections": "interface", "Detector": "interface",
    "as_image_u8": "interface",
    "DETECTORS": "registry", "make_detector": "registry",
    "estimate_array_pose": "pose",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
