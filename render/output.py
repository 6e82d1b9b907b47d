"""Frame files: linear radiance as EXR, the sensor's 8-bit image as PNG, ground truth as JSON.

All three are named by the frame's content hash and written atomically; the JSON is written
last, so a frame whose JSON exists is complete.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from deckmark.store import atomic_path, write_json

# OpenEXR compresses 16-scanline ZIP blocks independently, so the bytes do not depend on how
# many threads compress them (checked: identical files with 0, 2 and 8). Measured on a
# 640x480 frame, 2 shared cores, ext4 (bench/speed/render_speed.py, medians of 20): 10.5 ms with 2
# threads against 11.9 ms with none. Mitsuba already uses every core for a frame (see
# bench/sweep.py), so this adds no new contention between frames.
EXR_MAX_THREADS = 8


def _exr_threads() -> None:
    import OpenEXR

    if OpenEXR.global_thread_count() == 0:   # leave a count someone else chose
        try:
            cores = len(os.sched_getaffinity(0))
        except AttributeError:     # not on Linux
            cores = os.cpu_count() or 1
        OpenEXR.set_global_thread_count(max(1, min(EXR_MAX_THREADS, cores)))


def write_exr(path: str | Path, radiance: np.ndarray) -> Path:
    """One-channel (``Y``) float32 EXR, ZIP-compressed (lossless), written atomically."""
    import OpenEXR

    _exr_threads()
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path) as tmp:
        with OpenEXR.File(header, {"Y": np.ascontiguousarray(radiance, dtype=np.float32)}) as f:
            f.write(str(tmp))
    return Path(path)


def read_exr(path: str | Path) -> np.ndarray:
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        return np.array(f.channels()["Y"].pixels, dtype=np.float32)


def png_params() -> list[int]:
    """cv2.imencode parameters of the frame PNGs: zlib level 1, rows unfiltered (lossless).

    Level 1 rather than libpng's default 3 and no row filter rather than the adaptive
    choice: on these renders (flat print, sharp edges, sensor noise) both cost time and save
    little. ``bench/speed/render_speed.py`` prints the comparison.
    """
    import cv2

    return [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """An 8-bit PNG (lossless), written atomically; see ``png_params``."""
    import cv2

    ok, data = cv2.imencode(".png", np.ascontiguousarray(image), png_params())
    if not ok:
        raise RuntimeError(f"PNG encoding failed for {path}")
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data.tobytes())
    return Path(path)


def finite(obj):
    """The same structure with NaN and infinities as None (what the JSON file holds)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    return obj


def write_truth(path: str | Path, truth: dict) -> Path:
    """The ground-truth JSON (NaN and infinities become null)."""
    return write_json(path, finite(truth))
