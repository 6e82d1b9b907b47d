"""The thesis anchors: its detector configuration on its own array, next to its 48 Hz."""

from __future__ import annotations

import math
from typing import Any, Iterable

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.families.registry import load_family

from ..detect.config import THESIS_BITS_CORRECTED, THESIS_FAMILY, DetectorConfig
from .budget import DEFAULT_BUDGET, Budget, calibrate_ipc
from .cost import frame_costs
from .driver import CONFIG_SOURCE, as_config, as_family

#: Nicholson (2022) section 3.3: the 24-inch recursive tagCustom48h12 array of ids 0..3
#: (Figure 3.4), detected with pose estimation at 48 Hz at 640x480 on the JeVois A33, the
#: family cut to those 4 codes (432 KB of memory), bits corrected 2: the bench's default
#: configuration (THESIS_FAMILY and THESIS_BITS_CORRECTED come from bench.detect).
THESIS_FULL_FAMILY = "tagCustom48h12"
THESIS_RATE_HZ = 48.0


def recursive_array_image(family: Any = THESIS_FAMILY, *, width_px: int = 640, height_px: int = 480,
                          outer_px: float = 460.0, background: int = 150, noise_sigma: float = 3.0,
                          seed: int = 0, supersample: int = 4) -> np.ndarray:
    """A fronto-parallel camera frame of a recursive array: each id nested in the previous one's hole.

    The family's ids in order, outermost first (``tagCustom48h12[0,1,2,3]``: id 0 outside);
    each nested tag fills its parent's hole exactly (tagCustom48h12: 2 of 10 cells, so each
    level is 1/5 of its parent). The outer tag spans ``outer_px`` pixels, centred on a
    uniform ``background`` with Gaussian noise of ``noise_sigma`` grey levels. Pixels are
    the mean of ``supersample``\\ :sup:`2` point samples, so levels smaller than a pixel blur
    as a camera would.

    Returns
    -------
    (height_px, width_px) uint8 array
    """
    fam = as_family(family)
    layout = fam.layout
    if layout.hole is None:
        raise DeckmarkError("this family's layout has no centred hole to nest a tag in", source=fam.name,
                            field="layout")
    hole_start, hole_width = layout.hole
    n = layout.total_width
    # cell values of every level: 0 black, 1 white, -1 hole
    cells = []
    for code in fam.codes:
        g = np.where(layout.grid == "w", 1, 0).astype(np.int8)
        g[layout.grid == "x"] = -1
        bits = [(int(code) >> (layout.nbits - 1 - i)) & 1 for i in range(layout.nbits)]
        for (col, row), bit in zip(layout.bit_cells(), bits):
            g[row, col] = bit
        cells.append(g)
    s = supersample
    ys, xs = np.mgrid[0:height_px * s, 0:width_px * s]
    x0 = (width_px - outer_px) / 2
    y0 = (height_px - outer_px) / 2
    u = ((xs + 0.5) / s - x0) / outer_px * n
    v = ((ys + 0.5) / s - y0) / outer_px * n
    value = np.full(u.shape, background / 255.0)
    active = (u >= 0) & (u < n) & (v >= 0) & (v < n)
    for g in cells:
        col = np.clip(np.floor(u).astype(np.int64), 0, n - 1)
        row = np.clip(np.floor(v).astype(np.int64), 0, n - 1)
        c = g[row, col]
        value = np.where(active & (c >= 0), c.astype(float), value)
        active = active & (c < 0)
        u = (u - hole_start) / hole_width * n
        v = (v - hole_start) / hole_width * n
    value = np.where(active, 0.5, value)   # the innermost hole: mid grey
    image = value.reshape(height_px, s, width_px, s).mean(axis=(1, 3)) * 255.0
    rng = np.random.default_rng(seed)
    image = image + rng.normal(0.0, noise_sigma, image.shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


#: The thesis's detector: the 4-code subset, bits corrected 2, decimate 2 (section 3.3).
THESIS_CONFIG = DetectorConfig(detector="apriltag", family=THESIS_FAMILY, bits_corrected=THESIS_BITS_CORRECTED,
                               quad_decimate=2.0)


def thesis_anchors(budget: Budget = DEFAULT_BUDGET, *, threads: Iterable[int] = (1, 2, 3, 4),
                   config: DetectorConfig | dict = THESIS_CONFIG) -> list[dict]:
    """The thesis configuration next to its 48 Hz, and the full family that cannot fit.

    One record (as ``frame_costs``) per thread count for ``config`` (its ``nthreads``
    replaced; its family must be the thesis's 4-code subset, ``THESIS_FAMILY``) on the
    thesis's recursive array frame, with ``thesis_hz`` (48) and ``implied_ipc`` (the IPC at
    which the model would give 48 Hz); then one for the same settings with the full
    42,211-code family, which at bits corrected 2 is reported as not fitting (its decode
    table exceeds the 32-bit address space).
    """
    config = as_config(config)
    threads = [int(nt) for nt in threads]
    if not threads:
        raise DeckmarkError("no thread counts given; expected e.g. 1, 2, 3, 4", source="thesis_anchors",
                            field="threads")
    if load_family(config.family).name != load_family(THESIS_FAMILY).name:
        raise DeckmarkError(f"family {config.family!r}; the thesis frame shows {THESIS_FAMILY}", source=CONFIG_SOURCE,
                            field="family")
    image = recursive_array_image(THESIS_FAMILY)
    records = []
    for nt in threads:
        rec = frame_costs([image], config.replace(nthreads=nt), budget)[0]
        rec["image"] = "thesis recursive array, 640x480"
        rec["thesis_hz"] = THESIS_RATE_HZ
        rec["implied_ipc"] = (calibrate_ipc(rec["instructions_critical"], THESIS_RATE_HZ, budget.clock_hz)
                              if rec["instructions_critical"] else math.nan)
        records.append(rec)
    full = config.replace(family=THESIS_FULL_FAMILY, nthreads=max(threads))
    rec = frame_costs([image], full, budget)[0]
    rec["image"] = "thesis recursive array, 640x480"
    rec["thesis_hz"] = THESIS_RATE_HZ
    rec["implied_ipc"] = math.nan
    records.append(rec)
    return records
