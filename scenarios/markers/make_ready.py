"""Build the ready array specs (and their SVG print files) in this folder.

Run ``.venv/bin/python scenarios/markers/make_ready.py`` to regenerate; ``tests/test_markers_print.py``
checks the committed files equal what this script builds. Every array but the thesis's A4
calibration board is 24 in (609.6 mm) across, the size of the thesis's recursive array, so
layouts compare like for like.
"""

from __future__ import annotations

import sys
from pathlib import Path

from deckmark.markers.boards import aruco_grid_board, charuco_board, single_tag
from deckmark.markers.printout import array_svg
from deckmark.markers.recursive import recursive_array
from deckmark.markers.spec import ArraySpec, save_array_spec
from deckmark.store import atomic_write_text
from deckmark.units import parse_length

HERE = Path(__file__).resolve().parent
SIDE_M = parse_length("24in")


def ready_specs() -> list[ArraySpec]:
    """The ready arrays, built from their parameters."""
    return [
        # Nicholson 2022, Figure 3.4 and section 3.6: four tagCustom48h12 tags, ids 0-3, in a
        # 24-inch square recursive array (24 in = the outer tag's total width).
        recursive_array("tagCustom48h12", [0, 1, 2, 3], SIDE_M, name="thesis_48h12_24in",
                        description="the thesis's 24-inch recursive tagCustom48h12 array, ids 0-3 outermost "
                                    "first (Nicholson 2022, Figure 3.4); each level 1/5 of its parent"),
        # Figure 3.6: the two tagCustom24h13 codes nested (its size is not given; 24 in here).
        recursive_array("tagCustom24h13", [0, 1], SIDE_M, name="thesis_24h13_24in",
                        description="two-level tagCustom24h13 array, ids 0 and 1 (Nicholson 2022, Figure 3.6); "
                                    "the inner tag is 1/7 of the outer"),
        single_tag("tag36h11", 0, SIDE_M, name="tag36h11_24in"),
        single_tag("tagStandard41h12", 0, SIDE_M, name="tagStandard41h12_24in"),
        # 4 markers of 6 cells (0.75 in) with 2-cell gaps and a 1-cell margin: 32 cells = 24 in.
        aruco_grid_board("DICT_4X4_50", 4, 4, parse_length("4.5in"), parse_length("1.5in"),
                         margin_m=parse_length("0.75in"), name="aruco_grid_4x4_24in"),
        # 8 x 8 squares of 3 in; 6-cell markers of 2.25 in leave one cell of white around each.
        charuco_board("DICT_4X4_50", 8, 8, parse_length("3in"), parse_length("2.25in"),
                      name="charuco_8x8_24in"),
        # Section 3.4, Figure 3.9: an 8 x 5 ChArUco board on A4. The thesis gives neither the
        # dictionary nor the square size; 35 mm squares (280 x 175 mm) fit A4. Markers of 6 cells
        # of 4.375 mm, one cell of white around each, and a one-cell margin: 288.75 x 183.75 mm.
        charuco_board("DICT_4X4_50", 8, 5, parse_length("35mm"), parse_length("26.25mm"),
                      margin_m=parse_length("4.375mm"), name="thesis_charuco_8x5_a4"),
    ]


def main(out: Path = HERE) -> list[Path]:
    written = []
    for spec in ready_specs():
        written.append(save_array_spec(spec, out))
        written.append(atomic_write_text(out / f"{spec.name}.svg", array_svg(spec)))
    return written


if __name__ == "__main__":
    for p in main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE):
        print(p)
