"""Multi-tag arrays on one plane: single tags, grids, bundles, ArUco GridBoards and ChArUco boards.

All are described by the same :class:`~deckmark.markers.spec.ArraySpec`. ArUco GridBoard and
ChArUco placements come from OpenCV's own board objects (``cv2.aruco.GridBoard``,
``cv2.aruco.CharucoBoard``), whose frame is x right, y down from the board's top-left
corner (OpenCV 4.7 and later); the array frame is that frame shifted to the array's centre.

``spec.board`` for these two kinds holds what OpenCV needs to rebuild the board
(:func:`opencv_board`) and what pose estimation needs:

``type``, ``dictionary``, ``size`` (markers or squares across and down), ``marker_length_m``,
``marker_separation_m`` (grid) or ``square_length_m`` and ``legacy_pattern`` (ChArUco),
``ids``, ``board_origin_m`` (the array-frame position of OpenCV's board origin),
``chessboard_origin_m`` and ``black_squares`` ((col, row) of every black square, ChArUco),
``chessboard_corners`` ([{"id", "xyz_m"}], ChArUco's interior corners in the array frame).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from deckmark.errors import DeckmarkError

from .draw import ARUCO_PREFIX, check_id, family_geometry
from .spec import ArraySpec, TagPlacement, family_label, place_tag, validate_spec

def _positive(value, field: str, source: str | None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise DeckmarkError(f"expected a positive length in metres, got {value!r}", source=source, field=field)
    return float(value)


def _non_negative(value, field: str, source: str | None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
        raise DeckmarkError(f"expected a length >= 0 m, got {value!r}", source=source, field=field)
    return float(value)


def _count(value, field: str, source: str | None) -> int:
    if isinstance(value, bool) or int(value) != value or value < 1:
        raise DeckmarkError(f"expected a whole number >= 1, got {value!r}", source=source, field=field)
    return int(value)


def single_tag(family: str, tag_id: int, total_size_m: float, *, name: str | None = None,
               quiet_zone_m: float = 0.0, source: str | None = None) -> ArraySpec:
    """One tag of ``total_size_m`` (whole tag), with an optional white quiet zone around it."""
    total = _positive(total_size_m, "size", source)
    qz = _non_negative(quiet_zone_m, "quiet_zone", source)
    tag = place_tag(family, tag_id, (0.0, 0.0), total, source=source)
    geom = family_geometry(family)
    spec = ArraySpec(name=name or f"{family_label(family)}_{int(tag_id)}", kind="single",
                     width_m=total + 2 * qz, height_m=total + 2 * qz, tags=[tag],
                     background="white" if qz > 0 else None,
                     description=f"single {family} tag {int(tag_id)}, {geom.total_width} cells across "
                                 f"({geom.width_at_border} at the border)")
    return validate_spec(spec, source=source)


def grid_array(family: str, ids: Sequence[int], rows: int, cols: int, tag_total_m: float, gap_m: float, *,
               margin_m: float = 0.0, name: str | None = None, source: str | None = None) -> ArraySpec:
    """``rows`` x ``cols`` tags (whole tag ``tag_total_m``), ``gap_m`` apart, ids row-major from the top left."""
    rows, cols = _count(rows, "rows", source), _count(cols, "cols", source)
    total = _positive(tag_total_m, "tag_size", source)
    gap = _non_negative(gap_m, "gap", source)
    margin = _non_negative(margin_m, "margin", source)
    ids = [int(i) for i in ids]
    if len(ids) != rows * cols:
        raise DeckmarkError(f"a {rows} x {cols} grid needs {rows * cols} ids, got {len(ids)}", source=source,
                            field="ids")
    width = cols * total + (cols - 1) * gap + 2 * margin
    height = rows * total + (rows - 1) * gap + 2 * margin
    tags = []
    for k, tag_id in enumerate(ids):
        r, c = divmod(k, cols)
        cx = -width / 2 + margin + c * (total + gap) + total / 2
        cy = -height / 2 + margin + r * (total + gap) + total / 2
        tags.append(place_tag(family, tag_id, (cx, cy), total, source=source))
    spec = ArraySpec(name=name or f"{family_label(family)}_grid_{rows}x{cols}", kind="grid", width_m=width,
                     height_m=height, tags=tags, background="white",
                     description=f"{rows} x {cols} grid of {family} tags, ids row-major from the top left")
    return validate_spec(spec, source=source)


def bundle_array(family: str, placements: Sequence[tuple[int, float, float, float]], width_m: float,
                 height_m: float, *, name: str | None = None, source: str | None = None) -> ArraySpec:
    """Tags at given positions on one plane (a tag bundle).

    Parameters
    ----------
    placements : sequence of (id, x_m, y_m, total_size_m)
        Each tag's id, centre in the array frame and whole-tag size, metres.
    width_m, height_m : float
        The printed sheet.
    """
    w, h = _positive(width_m, "width", source), _positive(height_m, "height", source)
    if not placements:
        raise DeckmarkError("expected at least one tag", source=source, field="tags")
    tags = [place_tag(family, int(i), (float(x), float(y)), _positive(s, f"tags[{k}].size", source), source=source)
            for k, (i, x, y, s) in enumerate(placements)]
    for a in range(len(tags)):
        for b in range(a + 1, len(tags)):
            ax0, ay0, ax1, ay1 = tags[a].extent_m
            bx0, by0, bx1, by1 = tags[b].extent_m
            if ax0 < bx1 - 1e-12 and bx0 < ax1 - 1e-12 and ay0 < by1 - 1e-12 and by0 < ay1 - 1e-12:
                raise DeckmarkError(f"tags {tags[a].id} and {tags[b].id} overlap", source=source, field="tags")
    spec = ArraySpec(name=name or f"{family_label(family)}_bundle", kind="bundle", width_m=w, height_m=h,
                     tags=tags, background="white", description=f"bundle of {len(tags)} {family} tags")
    return validate_spec(spec, source=source)


def _dictionary(name: str, source: str | None):
    from .draw import _aruco_dictionary

    return _aruco_dictionary(name, source)


def _dict_name(dictionary: str) -> str:
    return dictionary[len(ARUCO_PREFIX):] if dictionary.startswith(ARUCO_PREFIX) else dictionary


def aruco_grid_board(dictionary: str, markers_x: int, markers_y: int, marker_length_m: float,
                     separation_m: float, *, margin_m: float = 0.0, first_id: int = 0,
                     name: str | None = None, source: str | None = None) -> ArraySpec:
    """An OpenCV ArUco GridBoard (``cv2.aruco.GridBoard``) as an array spec.

    Parameters
    ----------
    dictionary : str
        ``DICT_4X4_50`` or ``aruco:DICT_4X4_50`` (any OpenCV predefined dictionary).
    markers_x, markers_y : int
        Markers across and down.
    marker_length_m, separation_m : float
        Marker side (outer black edge) and the gap between markers, metres.
    margin_m : float
        White margin around the grid, metres.
    first_id : int
        Ids run from ``first_id``, row-major from the top left (OpenCV's order).
    """
    import cv2

    nx, ny = _count(markers_x, "markers_x", source), _count(markers_y, "markers_y", source)
    length = _positive(marker_length_m, "marker_length", source)
    sep = _non_negative(separation_m, "separation", source)
    margin = _non_negative(margin_m, "margin", source)
    d = _dictionary(dictionary, source)
    family = ARUCO_PREFIX + _dict_name(dictionary)
    check_id(family, first_id, source=source, field="first_id")
    available = family_geometry(family, source=source).ncodes
    if int(first_id) + nx * ny > available:  # counted before a list of nx * ny ids is made
        raise DeckmarkError(f"a {nx} x {ny} grid from id {first_id} needs ids up to {int(first_id) + nx * ny - 1:,}; "
                            f"{_dict_name(dictionary)} has ids 0 to {available - 1}", source=source, field="markers")
    ids = list(range(int(first_id), int(first_id) + nx * ny))
    board = cv2.aruco.GridBoard((nx, ny), length, sep, d, np.array(ids, dtype=np.int32))
    width = nx * length + (nx - 1) * sep + 2 * margin
    height = ny * length + (ny - 1) * sep + 2 * margin
    origin = np.array([-width / 2 + margin, -height / 2 + margin])
    # OpenCV stores board corners as float32; place the markers from the exact parameters and check.
    tags = []
    for k, tag_id in enumerate(ids):
        r, c = divmod(k, nx)
        tags.append(place_tag(family, tag_id, origin + [c * (length + sep) + length / 2,
                                                         r * (length + sep) + length / 2], length))
    _check_against_opencv(tags, board, origin)
    spec = ArraySpec(
        name=name or f"aruco_grid_{nx}x{ny}_{_dict_name(dictionary)}", kind="aruco_grid", width_m=width,
        height_m=height, tags=tags, background="white",
        board={"type": "aruco_grid", "dictionary": _dict_name(dictionary), "size": [nx, ny],
               "marker_length_m": length, "marker_separation_m": sep, "margin_m": margin, "ids": ids,
               "board_origin_m": [float(origin[0]), float(origin[1]), 0.0]},
        description=f"OpenCV ArUco GridBoard {nx} x {ny}, {_dict_name(dictionary)}, ids {ids[0]}..{ids[-1]}")
    return validate_spec(spec, source=source)


def charuco_board(dictionary: str, squares_x: int, squares_y: int, square_length_m: float,
                  marker_length_m: float, *, margin_m: float = 0.0, legacy_pattern: bool = False,
                  name: str | None = None, source: str | None = None) -> ArraySpec:
    """An OpenCV ChArUco board (``cv2.aruco.CharucoBoard``) as an array spec.

    Markers sit in the white squares, as OpenCV places them (ids from 0 in OpenCV's order); the
    chessboard's interior corners, with their ids, are in ``board['chessboard_corners']``.
    """
    import cv2

    nx, ny = _count(squares_x, "squares_x", source), _count(squares_y, "squares_y", source)
    if nx < 2 or ny < 2:
        raise DeckmarkError(f"a ChArUco board needs at least 2 x 2 squares, got {nx} x {ny}", source=source,
                            field="squares")
    sq = _positive(square_length_m, "square_length", source)
    ml = _positive(marker_length_m, "marker_length", source)
    if ml >= sq:
        raise DeckmarkError(f"marker length {ml} m must be smaller than the square length {sq} m", source=source,
                            field="marker_length")
    margin = _non_negative(margin_m, "margin", source)
    d = _dictionary(dictionary, source)
    family = ARUCO_PREFIX + _dict_name(dictionary)
    # the board holds nx * ny // 2 markers; checked before OpenCV builds it, which for a board
    # far past the dictionary (1000 x 1000) spends minutes
    available = family_geometry(family, source=source).ncodes
    if nx * ny // 2 > available:
        raise DeckmarkError(f"a {nx} x {ny} board holds {nx * ny // 2:,} markers; {_dict_name(dictionary)} has "
                            f"{available}", source=source, field="squares")
    board = cv2.aruco.CharucoBoard((nx, ny), sq, ml, d)
    board.setLegacyPattern(bool(legacy_pattern))
    ids = [int(i) for i in np.asarray(board.getIds()).ravel()]
    check_id(family, max(ids), source=source, field="squares")
    width, height = nx * sq + 2 * margin, ny * sq + 2 * margin
    origin = np.array([-width / 2 + margin, -height / 2 + margin])
    tags = []
    occupied = set()
    for tag_id, pts in zip(ids, board.getObjPoints()):
        pts = np.asarray(pts, dtype=np.float64).reshape(4, 3)
        c, r = (int(v) for v in np.floor(pts[:, :2].mean(axis=0) / sq))
        occupied.add((c, r))
        tags.append(place_tag(family, tag_id, origin + [(c + 0.5) * sq, (r + 0.5) * sq], ml))
    _check_against_opencv(tags, board, origin)
    black = [[c, r] for r in range(ny) for c in range(nx) if (c, r) not in occupied]
    corners = np.asarray(board.getChessboardCorners(), dtype=np.float64).reshape(-1, 3)
    # exact positions: interior corner k is at ((k % (nx-1)) + 1, (k // (nx-1)) + 1) squares
    k = np.arange((nx - 1) * (ny - 1))
    exact = np.stack([(k % (nx - 1) + 1) * sq, (k // (nx - 1) + 1) * sq, 0 * k], axis=1).astype(float)
    if np.max(np.abs(exact - corners)) > 1e-6:
        raise AssertionError("OpenCV's ChArUco corner order differs from the one assumed here")
    chess = [{"id": int(i), "xyz_m": [float(exact[i, 0] + origin[0]), float(exact[i, 1] + origin[1]), 0.0]}
             for i in k]
    spec = ArraySpec(
        name=name or f"charuco_{nx}x{ny}_{_dict_name(dictionary)}", kind="charuco", width_m=width,
        height_m=height, tags=tags, background="white",
        board={"type": "charuco", "dictionary": _dict_name(dictionary), "size": [nx, ny],
               "square_length_m": sq, "marker_length_m": ml, "margin_m": margin,
               "legacy_pattern": bool(legacy_pattern), "ids": ids,
               "board_origin_m": [float(origin[0]), float(origin[1]), 0.0],
               "chessboard_origin_m": [float(origin[0]), float(origin[1])],
               "black_squares": black, "chessboard_corners": chess},
        description=f"OpenCV ChArUco board {nx} x {ny} squares, {_dict_name(dictionary)}, square {sq} m, "
                    f"marker {ml} m")
    return validate_spec(spec, source=source)


def _check_against_opencv(tags: list[TagPlacement], board, origin) -> None:
    # OpenCV's board corners are float32: agree to a micrometre.
    for t, pts in zip(tags, board.getObjPoints()):
        pts = np.asarray(pts, dtype=np.float64).reshape(4, 3)
        if np.max(np.abs(pts[:, :2] + origin - t.corners_m[:, :2])) > 1e-6:
            raise AssertionError(f"marker {t.id}: placement differs from OpenCV's board")


def opencv_board(spec: ArraySpec):
    """The ``cv2.aruco.GridBoard`` or ``cv2.aruco.CharucoBoard`` a board spec was made from.

    Its frame is OpenCV's (origin at the board's top-left, x right, y down); add
    ``spec.board['board_origin_m']`` to go to the array frame.
    """
    import cv2

    b = spec.board
    if not b or b.get("type") not in ("aruco_grid", "charuco"):
        raise DeckmarkError(f"array {spec.name!r} is a {spec.kind} array, not an OpenCV board", source=spec.name,
                            field="board")
    d = _dictionary(b["dictionary"], spec.name)
    nx, ny = b["size"]
    if b["type"] == "aruco_grid":
        return cv2.aruco.GridBoard((nx, ny), b["marker_length_m"], b["marker_separation_m"], d,
                                   np.array(b["ids"], dtype=np.int32))
    board = cv2.aruco.CharucoBoard((nx, ny), b["square_length_m"], b["marker_length_m"], d)
    board.setLegacyPattern(bool(b.get("legacy_pattern", False)))
    return board
