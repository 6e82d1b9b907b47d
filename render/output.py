"""Frame files: linear radiance as EXR, the sensor's 8-bit image as PNG, ground truth as JSON.

All three are named by the frame's content hash and written atomically; the JSON is written
last, so a frame whose JSON exists is complete.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from deckmark.store import atomic_path, write_json


def write_exr(path: str | Path, radiance: np.ndarray) -> Path:
    """One-channel (``Y``) float32 EXR, ZIP-compressed, written atomically."""
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path) as tmp:
        with OpenEXR.File(header, {"Y": np.ascontiguousarray(radiance, dtype=np.float32)}) as f:
            f.write(str(tmp))
    return Path(path)


def read_exr(path: str | Path) -> np.ndarray:
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        return np.array(f.channels()["Y"].pixels, dtype=np.float32)


def write_png(path: str | Path, image: np.ndarray) -> Path:
    import cv2

    # level 1: lossless like any PNG, 3x faster to write than the default 3 at a few % more bytes
    ok, data = cv2.imencode(".png", np.ascontiguousarray(image), [cv2.IMWRITE_PNG_COMPRESSION, 1])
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
