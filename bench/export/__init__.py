"""deckmark.bench.export: a render folder or bench run as a COCO keypoints or BOP data set.

It reads what the render writes (``frames/<id>.{png,json}``) and, for a bench run, the frames
table (``frames.parquet``) for the scenario, layout and frame index of each frame; it sits in
bench because it reads bench tables, above the sweep engine's tables and below the reports,
and imports no detector.

    from deckmark.bench.export import export_coco, export_bop
"""

from __future__ import annotations

from .bop import export_bop
from .coco import export_coco
from .source import ExportFrame, ExportSource, load_source

__all__ = ["ExportFrame", "ExportSource", "export_bop", "export_coco", "load_source"]
