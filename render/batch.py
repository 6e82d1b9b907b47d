"""Many frames: a list or grid of scene specs, rendered with a progress bar, resumable.

Each frame is cached by its content hash (``frame.render_frame``), so a batch that was
interrupted renders only what is missing when run again.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Iterable

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.store import read_mapping

from .frame import FRAMES_DIR, FrameRecord, render_frame
from .load import load_scene
from .scene import SceneSpec


def scene_grid(base: SceneSpec | str | Path | dict, grid: dict[str, Iterable]) -> list[SceneSpec]:
    """Every combination of dotted-field values over a base scene.

    Every scene is validated; an error names the base's file (if it came from one) and the field.
    An empty grid gives the base scene alone.

    >>> scene_grid("scenarios/render/thesis-hover.yaml", {"pose.range_m": [2, 3], "sun.elevation_deg": [30, 60]})  # doctest: +SKIP
    """
    if isinstance(base, SceneSpec):
        data, source = base.to_dict(), base.source
    elif isinstance(base, dict):
        data, source = base, None
    else:
        source = str(base)
        data = read_mapping(base, what="scene", allow_empty=True)
        data.setdefault("name", Path(base).stem)
    keys = list(grid)
    return [load_scene(data, overrides=dict(zip(keys, values)), source=source)
            for values in itertools.product(*(list(grid[k]) for k in keys))]


def render_batch(scenes: Iterable[SceneSpec | str | Path | dict], out_dir: str | Path, *, spp: int | None = None,
                 progress: bool = True, variant: str | None = None) -> list[FrameRecord]:
    """Render every scene (validating all of them first), skipping frames already on disk."""
    specs = [s if isinstance(s, SceneSpec) else load_scene(s) for s in scenes]
    try:   # an unwritable output folder is found before the first frame renders, not after
        (Path(out_dir) / FRAMES_DIR).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DeckmarkError(f"cannot create the frames folder here ({exc.strerror}); expected a writable folder",
                            source=str(out_dir), field="out_dir") from None
    from tqdm import tqdm

    records = []
    for spec in tqdm(specs, desc="render", unit="frame", disable=not progress):
        records.append(render_frame(spec, out_dir, spp=spp, variant=variant))
    return records


def contact_sheet(records: list[FrameRecord], path: str | Path, *, columns: int = 4, tile_width_px: int = 320) -> Path:
    """A PNG of the frames' sensor images side by side, each labelled with its scene name and id."""
    import cv2

    from .output import write_png

    if not records:
        raise DeckmarkError("no frames to put on a contact sheet", field="records")
    tiles = []
    for rec in records:
        img = cv2.imread(str(rec.png_path), cv2.IMREAD_GRAYSCALE)
        h = int(round(img.shape[0] * tile_width_px / img.shape[1]))
        tile = cv2.resize(img, (tile_width_px, h), interpolation=cv2.INTER_AREA)
        tile = cv2.copyMakeBorder(tile, 0, 18, 0, 0, cv2.BORDER_CONSTANT, value=0)
        label = f"{rec.truth.get('scene', {}).get('name', '')} {rec.frame_id[:8]}"
        cv2.putText(tile, label, (4, h + 13), cv2.FONT_HERSHEY_SIMPLEX, 0.4, 255, 1, cv2.LINE_AA)
        tiles.append(tile)
    th = max(t.shape[0] for t in tiles)
    tiles = [cv2.copyMakeBorder(t, 0, th - t.shape[0], 0, 0, cv2.BORDER_CONSTANT, value=0) for t in tiles]
    rows = []
    for i in range(0, len(tiles), columns):
        row = tiles[i:i + columns]
        row += [np.zeros_like(tiles[0])] * (columns - len(row))
        rows.append(np.hstack(row))
    return write_png(path, np.vstack(rows))
