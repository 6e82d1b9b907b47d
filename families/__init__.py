"""deckmark.families: AprilTag layouts, codes, built-in and generated families.

The core (layouts, code rotation and distance, libapriltag access, the Family type) is
importable from here; the generator, export and theory live in their own modules.
"""

from .codes import complexity, hamming, is_complex_enough, max_complexity, min_distance, rotate90, rotations
from .family import Family, save_family
from .layout import Layout, parse_layout
from .registry import family_names, load_family, register_generated

__all__ = [
    "Family", "Layout", "complexity", "family_names", "hamming", "is_complex_enough", "load_family",
    "max_complexity", "min_distance", "parse_layout", "register_generated", "rotate90", "rotations",
    "save_family",
]
