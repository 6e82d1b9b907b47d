"""Built-in generated families: definitions the generator builds on first use.

``tagCustom24h13`` is the thesis's own family (Nicholson 2022, section 3.1.2 and Appendix
B): 24 data bits, minimum Hamming distance 13, made with the public apriltag-generation
code, so with the public seed convention (``nbits*10000 + h*100 + 7``). The thesis reports
two codes and shows them nested (its Figure 3.6) but does not print the layout. The layout
here is a reconstruction: a 7x7 tag with a ring of 24 data cells outside a black ring, a
white ring and a one-cell hole in the middle for nesting,
``ddddddd/dbbbbbd/dbwwwbd/dbwxwbd/dbwwwbd/dbbbbbd/ddddddd``. It is consistent with the
thesis: the full walk of 2**24 candidates gives exactly two codes (tests check this).
"""

from __future__ import annotations

from .family import Family
from .generator import generate

TAG_CUSTOM_24H13_LAYOUT = "ddddddddbbbbbddbwwwbddbwxwbddbwwwbddbbbbbdddddddd"


def tag_custom_24h13() -> Family:
    """tagCustom24h13: the full lexicode search over the reconstructed 7x7 layout, h = 13."""
    return generate("custom_" + TAG_CUSTOM_24H13_LAYOUT, 13, name="tagCustom24h13", seed_convention="public")


# name -> factory; ``registry.load_family`` builds each on first use and keeps it
GENERATED = {"tagCustom24h13": tag_custom_24h13}
