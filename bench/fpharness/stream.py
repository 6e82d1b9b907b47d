"""The image stream: frame ``j`` of a seeded, endless sequence of marker-free images.

Each frame is one source, varied: a sheet of random-cell panels, checkerboards, text-like
blobs, glints on dark water (:mod:`.clutter`), or a rendered negative frame (sea, deck,
clutter without the marker) cut, scaled, turned and warped (:mod:`.variations`), then given
its own gamma, blur and noise. Frame ``j`` depends only on the :class:`StreamSpec` and ``j``
(its generator is seeded with ``(seed, j)``), so any worker makes any frame, in any order,
and a resumed run sees exactly the frames an uninterrupted one would.

How distinct the quads are: a synthetic frame draws all of its content afresh (new panel
words, positions, fonts, glints), so no two frames share a panel; a rendered frame reuses one
of a handful of renders, so its quads are the same few objects seen at new crops, scales,
angles, warps and exposures. The frames table keeps the source of every frame, and the
results are split by source (``fp_by_source``), so the two kinds can be read apart.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.store import content_hash

from . import clutter
from .variations import ImageVariation

STREAM_TAG = 0x46505153  # a fixed word in every frame's seed sequence, apart from other uses of the seed
SOURCE_KINDS = ("panels", "checkerboard", "text", "glint", "rendered")
# Relative frequency of each source; "rendered" only where rendered frames are given. Panels
# make most of the quads (and are the case the theory describes); the others keep the quads
# varied and put numbers on what real clutter does.
DEFAULT_MIX = (("panels", 0.6), ("checkerboard", 0.1), ("text", 0.1), ("glint", 0.1), ("rendered", 0.1))
# Panel cells, pixels across (log-uniform): from barely resolved at quad_decimate 2 to large.
# Small cells pack more panels into a frame and the detector's time grows more slowly than its
# quads (about 56 us a quad at 2.5 px a cell, 195 us at 9 px, on the 2-core dev machine).
PX_PER_CELL_RANGE = (2.0, 7.0)
# Sheets are drawn at about their output scale in whole pixels a cell (2 to 4), then warped
# (bilinear) to the exact scale: drawing them larger only makes the warp read more pixels.
SHEET_UPSAMPLE = (2, 4)
# Margin around the output's diagonal that a sheet covers, for the rotation and perspective.
SHEET_COVER = 1.3


@dataclass(frozen=True)
class RenderedSource:
    """A rendered negative frame the stream varies.

    Attributes
    ----------
    frame_id : str
        The render's content hash (``render.frame.frame_id``).
    png_path : str
        Its 8-bit sensor image.
    pixel_sha256 : str
        Hash of the decoded pixels: the stream's key changes if a re-render differs.
    """

    frame_id: str
    png_path: str
    pixel_sha256: str


@dataclass(frozen=True)
class StreamSpec:
    """What the stream's frames are made of.

    Attributes
    ----------
    seed : int
        Seeds every frame (with the frame's index).
    width_px, height_px : int
        Size of every frame.
    rendered : tuple of RenderedSource
        Rendered negative frames; none drops the ``rendered`` source from the mix.
    families : tuple of str
        Family specs the run decodes; their layouts and codes join the panel catalogue
        (:func:`clutter.panel_catalogue`; the known families are always in it).
    mix : tuple of (str, float)
        Relative frequency of each source kind.
    """

    seed: int
    width_px: int = 640
    height_px: int = 480
    rendered: tuple[RenderedSource, ...] = ()
    families: tuple[str, ...] = ()
    mix: tuple[tuple[str, float], ...] = field(default=DEFAULT_MIX)

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 32 <= v <= 8192:
                raise DeckmarkError(f"expected a whole number of pixels from 32 to 8192, got {v!r}",
                                    source="--image-size", field=name)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise DeckmarkError(f"expected a whole number >= 0, got {self.seed!r}", source="--seed")
        kinds = [k for k, _ in self.mix]
        bad = sorted(set(kinds) - set(SOURCE_KINDS))
        if bad or any(w < 0 or not math.isfinite(w) for _, w in self.mix):
            raise DeckmarkError(f"bad source mix {self.mix!r}; expected weights >= 0 for some of "
                                f"{', '.join(SOURCE_KINDS)}", source="stream", field="mix")

    @property
    def kinds(self) -> tuple[tuple[str, ...], np.ndarray]:
        """The source kinds in use and their probabilities (``rendered`` only with rendered frames)."""
        pairs = [(k, float(w)) for k, w in self.mix if w > 0 and (k != "rendered" or self.rendered)]
        if not pairs:
            raise DeckmarkError("the source mix leaves no source to draw from", source="stream", field="mix")
        w = np.array([p[1] for p in pairs])
        return tuple(p[0] for p in pairs), w / w.sum()

    def key(self) -> str:
        """Content hash of everything a frame depends on (the clutter code's version included)."""
        cat = [(p.layout.string, p.weight, list(p.families), hashlib.sha256(p.excluded.tobytes()).hexdigest()[:16])
               for p in catalogue(self.families)]
        return content_hash("fpharness-stream/1", code_version(), self.seed, self.width_px, self.height_px,
                            [(r.frame_id, r.pixel_sha256) for r in self.rendered], [list(m) for m in self.mix], cat)


@lru_cache(maxsize=1)
def code_version() -> str:
    """Hash of the modules that make the frames: a change to them makes new frames (and new results)."""
    from pathlib import Path

    h = hashlib.sha256()
    here = Path(__file__).parent
    for name in ("stream.py", "clutter.py", "variations.py"):
        h.update(name.encode())
        h.update((here / name).read_bytes())
    return h.hexdigest()[:12]


@lru_cache(maxsize=8)
def catalogue(families: tuple[str, ...]) -> tuple[clutter.PanelLayout, ...]:
    """The panel catalogue for a run's family specs (cached per process)."""
    from deckmark.families.registry import load_family

    return clutter.panel_catalogue([load_family(f) for f in families])


@lru_cache(maxsize=64)
def rendered_image(path: str) -> np.ndarray:
    """A rendered frame's PNG as 8-bit grayscale (cached per process)."""
    import cv2

    img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise DeckmarkError("cannot read the rendered frame; expected an 8-bit PNG (render it again by deleting "
                            "the sources manifest)", source=path)
    img.setflags(write=False)
    return img


def pixel_sha256(img: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(img).tobytes() + str(img.shape).encode()).hexdigest()


def frame_rng(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, STREAM_TAG, int(index)]))


def sheet_upsample(px_per_cell: float) -> int:
    """Whole pixels a cell a sheet is drawn at before it is warped to ``px_per_cell``."""
    return int(min(SHEET_UPSAMPLE[1], max(SHEET_UPSAMPLE[0], round(px_per_cell))))


def _sheet_pixels(rng: np.random.Generator, sheet: np.ndarray, k: int) -> tuple[np.ndarray, bool]:
    """Cells (0/1) to grey levels, ``k`` pixels a cell: a random black and white level, inverted half the time."""
    import cv2

    lo, hi = float(rng.uniform(0, 80)), float(rng.uniform(150, 255))
    inverted = bool(rng.random() < 0.5)
    if inverted:
        lo, hi = hi, lo
    lut = np.array([lo, hi]).round().astype(np.uint8)
    px = lut[sheet]
    return cv2.resize(px, (px.shape[1] * k, px.shape[0] * k), interpolation=cv2.INTER_NEAREST), inverted


def frame(spec: StreamSpec, index: int) -> tuple[np.ndarray, dict]:
    """Frame ``index`` of the stream and its row for the frames table.

    Returns
    -------
    image : ndarray of uint8, shape (height_px, width_px), C-contiguous
    row : dict
        ``frame_index``, ``source_kind``, ``source_detail`` (the panel layout's family or name,
        the rendered frame's id, or the kind), ``px_per_cell`` (panel and checkerboard cells,
        pixels across; NaN otherwise), ``panels`` and ``panels_redrawn`` (random-cell panels
        drawn, and draws replaced because they were codes), ``inverted``, and the variation's
        parameters (:meth:`ImageVariation.as_row`).
    """
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or index < 0:
        raise DeckmarkError(f"expected a frame index >= 0, got {index!r}", source="stream", field="index")
    W, H = spec.width_px, spec.height_px
    rng = frame_rng(spec.seed, index)
    kinds, p = spec.kinds
    kind = kinds[int(rng.choice(len(kinds), p=p))]
    row = {"frame_index": int(index), "source_kind": kind, "source_detail": kind, "px_per_cell": math.nan,
           "panels": 0, "panels_redrawn": 0, "inverted": False}
    if kind in ("panels", "checkerboard"):
        s = math.exp(rng.uniform(math.log(PX_PER_CELL_RANGE[0]), math.log(PX_PER_CELL_RANGE[1])))
        side_cells = int(math.ceil(SHEET_COVER * math.hypot(W, H) / s))
        if kind == "panels":
            cat = catalogue(spec.families)
            w = np.array([c.weight for c in cat])
            panel = cat[int(rng.choice(len(cat), p=w / w.sum()))]
            margin = int(rng.integers(1, 3))
            pitch = panel.layout.total_width + 2 * margin
            n = max(1, math.ceil(side_cells / pitch))
            sheet, info = clutter.panel_sheet(rng, panel, n, n, margin_cells=margin)
            row.update(source_detail=panel.name, panels=info["panels"], panels_redrawn=info["panels_redrawn"])
        else:
            sheet, info = clutter.checkerboard_sheet(rng, side_cells)
        k = sheet_upsample(s)
        src, inverted = _sheet_pixels(rng, sheet, k)
        row.update(px_per_cell=float(s), inverted=inverted)
        var = ImageVariation.draw(rng, src.shape[1], src.shape[0], W, H, scale=s / k)
    elif kind in ("text", "glint"):
        src, _ = (clutter.text_clutter if kind == "text" else clutter.glint_water)(rng, W, H)
        var = ImageVariation.draw(rng, W, H, W, H, scale=float(rng.uniform(1.0, 1.6)))
    else:
        source = spec.rendered[int(rng.integers(len(spec.rendered)))]
        src = rendered_image(source.png_path)
        row["source_detail"] = source.frame_id
        var = ImageVariation.draw(rng, src.shape[1], src.shape[0], W, H, stretch=True)
    image = var.apply(src)
    row.update(var.as_row())
    return image, row
