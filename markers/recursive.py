"""Recursive arrays: a tag nested in the empty centre of another, to any depth.

Each level's tag fills its parent's hole exactly, so its total width is the parent's total
width times ``hole_width / total_width``:

* tagCustom48h12 (10 x 10 cells, a 2 x 2 hole): each level is 1/5 of its parent; one cell of
  level ``k+1`` is 1/5 of a cell of level ``k``.
* tagCustom24h13 (7 x 7 cells, a 1 x 1 hole): each level is 1/7 of its parent, and one parent
  cell holds the whole child.

The thesis's array (Nicholson 2022, Figure 3.4 in section 3.1.2; section 3.6: "the 24-inch
square recursive marker array") is four tagCustom48h12 tags, ids 0 to 3. We read "24-inch" as
the printed side of the whole array, i.e. the total width of the outermost tag: the thesis
speaks of the array as one 24-inch square ("A 24 in AprilTag fiducial array was printed on
Tyvek", section 5.3.2.1), and the outer tag's data ring is the outermost printed cell, so
nothing of the array lies outside the outer tag. So level 0 is 24 in total (14.4 in at the border, the
AprilTag tag size), level 1 4.8 in (2.88 in), level 2 0.96 in (0.576 in), level 3 0.192 in
(0.1152 in at the border).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from deckmark.errors import DeckmarkError
from deckmark.limits import MIN_TAG_SIZE_M

from .draw import check_id, family_geometry, is_aruco
from .spec import ArraySpec, TagPlacement, family_label, place_tag, validate_spec


def nested_fraction(family: str, *, source: str | None = None) -> float:
    """Total width of a nested tag over its parent's total width (hole width / total width).

    Raises
    ------
    DeckmarkError
        If the family has no hole to host a nested tag.
    """
    geom = family_geometry(family, source=source)
    if geom.hole is None:
        what = "ArUco markers have" if is_aruco(family) else f"its layout ({geom.total_width}x{geom.total_width} cells) has"
        raise DeckmarkError(f"{family} cannot host a nested tag: {what} no centred square of empty (x) cells; "
                            "use a family with a hole, e.g. tagCustom48h12 or tagCustom24h13",
                            source=source, field="family")
    return geom.hole[1] / geom.total_width


def nested_levels(family: str, ids: Sequence[int], total_size_m: float, *, center_xy_m=(0.0, 0.0),
                  first_level: int = 0, source: str | None = None) -> list[TagPlacement]:
    """Placements of ``ids`` nested one in another, the first outermost.

    Parameters
    ----------
    family : str
    ids : sequence of int
        One id per level, outermost first; all different (each level must be told apart).
    total_size_m : float
        Total width of the outermost tag, metres.
    center_xy_m : (float, float)
        Centre of the outermost tag in the array frame.
    """
    ids = [int(i) for i in ids]
    if not ids:
        raise DeckmarkError("expected at least one id", source=source, field="ids")
    geom = family_geometry(family, source=source)
    frac = nested_fraction(family, source=source) if len(ids) > 1 else 1.0
    if len(ids) > geom.ncodes:
        raise DeckmarkError(f"{family} has {geom.ncodes} codes, so it can host at most {geom.ncodes} levels "
                            f"with distinct ids; asked for {len(ids)}", source=source, field="ids")
    for i in ids:
        check_id(family, i, source=source, field="ids")
    if len(set(ids)) != len(ids):
        raise DeckmarkError(f"ids {ids} repeat; every level needs its own id so the detector can tell them apart",
                            source=source, field="ids")
    innermost = float(total_size_m) * frac ** (len(ids) - 1)
    if innermost < MIN_TAG_SIZE_M:
        fits = 1 + int(math.floor(math.log(MIN_TAG_SIZE_M / float(total_size_m)) / math.log(frac))) if frac < 1 else 1
        raise DeckmarkError(f"the innermost of {len(ids)} levels would be {innermost:.3g} m across (each level "
                            f"{frac:g} of its parent); expected at least {MIN_TAG_SIZE_M * 1e3:g} mm, so at most "
                            f"{max(fits, 1)} levels at {float(total_size_m):g} m", source=source, field="ids")
    placements = []
    size = float(total_size_m)
    cx, cy = float(center_xy_m[0]), float(center_xy_m[1])
    for level, tag_id in enumerate(ids):
        placements.append(place_tag(family, tag_id, (cx, cy), size, level=first_level + level, source=source))
        if level + 1 < len(ids):
            # the hole is centred (layouts are rotation symmetric), so every level shares the centre
            start, width = geom.hole
            assert 2 * start + width == geom.total_width
            size *= frac
    return placements


def recursive_array(family: str, ids: Sequence[int], total_size_m: float, *, name: str | None = None,
                    quiet_zone_m: float = 0.0, description: str = "", source: str | None = None) -> ArraySpec:
    """A recursive array of ``family`` tags ``ids`` (outermost first).

    Parameters
    ----------
    family : str
        A family with a hole (tagCustom48h12, tagCustom24h13, any custom layout with x cells in
        the centre).
    ids : sequence of int
        One id per level, outermost first.
    total_size_m : float
        Total width of the outermost tag, metres (the array's printed side without quiet zone).
    quiet_zone_m : float
        White margin around the outer tag, metres (0: the outer tag's edge is the print's edge).
    """
    if not (isinstance(total_size_m, (int, float)) and total_size_m > 0):
        raise DeckmarkError(f"expected a positive size in metres, got {total_size_m!r}", source=source, field="size")
    if not (isinstance(quiet_zone_m, (int, float)) and quiet_zone_m >= 0):
        raise DeckmarkError(f"expected a quiet zone >= 0 m, got {quiet_zone_m!r}", source=source, field="quiet_zone")
    tags = nested_levels(family, ids, total_size_m, source=source)
    side = float(total_size_m) + 2 * float(quiet_zone_m)
    name = name or f"{family_label(family)}_recursive_{'-'.join(str(int(i)) for i in ids)}"
    if not description:
        frac = nested_fraction(family) if len(tags) > 1 else 1.0
        description = (f"recursive {family} array, ids {', '.join(str(t.id) for t in tags)} (outermost first); "
                       f"each level's total width is {frac:g} of its parent's")
    spec = ArraySpec(name=name, kind="recursive", width_m=side, height_m=side, tags=tags,
                     background="white" if quiet_zone_m > 0 else None, description=description)
    return validate_spec(spec, source=source)
