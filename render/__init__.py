"""deckmark.render: physically based frames of a marker on a deck (Mitsuba 3), with exact ground truth.

The names the bench uses::

    from deckmark.render import load_scene, render_frame, render_batch, FrameRecord

Importing this package does not import Mitsuba; rendering sets the variant once per process
(``variant.ensure_variant``).
"""

from __future__ import annotations

_EXPORTS = {
    "load_scene": "load", "SceneSpec": "scene",
    "render_frame": "frame", "FrameRecord": "frame",
    "render_batch": "batch", "scene_grid": "batch", "contact_sheet": "batch",
    "ensure_variant": "variant",
}

__all__ = sorted(_EXPORTS)

# Dr.Jit loads LLVM when first imported: point it at an LLVM >= 18 before anyone imports it.
from .variant import prepare_llvm as _prepare_llvm  # noqa: E402

_prepare_llvm()


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(name)
