"""Reading an image file with OpenCV, quietly: a broken or hostile file is the caller's one
error line, never OpenCV's own log line or exception before it."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def imread_quiet(path: str | Path) -> np.ndarray | None:
    """``cv2.imread(path, IMREAD_UNCHANGED)`` with OpenCV's logging silenced for the call.

    Returns
    -------
    numpy.ndarray or None
        The image as stored (8 or 16 bit, 1 to 4 channels), or None where OpenCV cannot decode
        it, including a header that claims more pixels than OpenCV will allocate.
    """
    import cv2

    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        return None
    finally:
        cv2.utils.logging.setLogLevel(level)
