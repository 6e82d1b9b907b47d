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


def render_batch(scenes: Iterable[SceneSpec | str | Path | dict], out_dir: str | Path, *,
                 spp: int | str | None = None, progress: bool = True, variant: str | None = None,
                 target_noise_ratio: float | None = None) -> list[FrameRecord]:
    """Render every scene (validating all of them first), skipping frames already on disk.

    ``spp="auto"`` (or a scene's ``render.spp: auto``) chooses the sample count once per group of
    scenes that differ only in pose, motion, seed and name (``frame.spp_class``), from pilot renders
    of the group's nearest and farthest frames at ``target_noise_ratio`` (default each scene's
    ``render.target_noise_ratio``), cached in ``out_dir/spp_auto/``.
    """
    specs = [s if isinstance(s, SceneSpec) else load_scene(s) for s in scenes]
    if target_noise_ratio is not None and not (isinstance(target_noise_ratio, (int, float))
                                               and 0 < target_noise_ratio <= 10):
        raise DeckmarkError(f"expected a Monte Carlo to sensor noise ratio above 0 and at most 10, "
                            f"got {target_noise_ratio!r}", source="--target-noise-ratio")
    try:   # an unwritable output folder is found before the first frame renders, not after
        (Path(out_dir) / FRAMES_DIR).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DeckmarkError(f"cannot create the frames folder here ({exc.strerror}); expected a writable folder",
                            source=str(out_dir), field="out_dir") from None
    from tqdm import tqdm

    choices = _auto_choices(specs, out_dir, spp, variant, target_noise_ratio)
    records = []
    for i, spec in enumerate(tqdm(specs, desc="render", unit="frame", disable=not progress)):
        choice = choices.get(i)
        records.append(render_frame(spec, out_dir, spp=choice.spp if choice else spp, variant=variant,
                                    spp_choice=choice))
    return records


def _auto_choices(specs: list[SceneSpec], out_dir, spp, variant, target) -> dict:
    """Frame index -> ``frame.SppChoice`` for every frame whose sample count is ``auto``."""
    auto = [i for i, s in enumerate(specs) if spp == "auto" or (spp is None and s.render.spp == "auto")]
    if not auto:
        return {}
    from .frame import choose_spp, spp_class
    from .variant import ensure_variant

    ensure_variant(variant)
    groups: dict[str, list[int]] = {}
    for i in auto:
        groups.setdefault(spp_class(specs[i]), []).append(i)
    choices = {}
    for members in groups.values():
        t = target if target is not None else specs[members[0]].render.target_noise_ratio
        choice = choose_spp([specs[i] for i in members], out_dir, target=t)
        choices.update({i: choice for i in members})
    return choices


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
