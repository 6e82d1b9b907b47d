"""The array spec (``<name>.array.json``): every printed tag's family, id, size and 3D corners.

It is the single source of truth for printing, rendering and pose estimation.

Array frame
    Origin at the centre of the printed array (including its quiet zone), x right and y down as
    the print is viewed, z into the print; metres. Lying face-up on a deck, z points down like
    the deck frame's z.

Corner order (the order detectors report corners in)
    AprilTag families: libapriltag's ``apriltag_detection.p[0..3]``, which its pose code pairs
    with the tag-frame points (-s/2, +s/2), (+s/2, +s/2), (+s/2, -s/2), (-s/2, -s/2) (tag frame x
    right, y down): bottom-left, bottom-right, top-right, top-left as the print is viewed
    (the Python binding's ``lb-rb-rt-lt``). The corners lie on the black/white border,
    ``s = size_at_border_m`` apart. ``tests/test_markers_detect.py`` checks this order against the
    real library.
    ArUco (``aruco:DICT_...``): OpenCV's order, top-left, top-right, bottom-right, bottom-left,
    on the marker's outer black edge.
    Every tag is printed upright (its x axis along the array's x); loading checks the corners
    form that square, in that order, to 0.1 micrometre.

Sizes
    ``size_at_border_m`` is AprilTag's tag size (the black/white border edge,
    ``width_at_border`` cells); ``total_size_m`` is the whole tag (``total_width`` cells). For
    ArUco both are the marker length (outer black edge).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.limits import MIN_TAG_SIZE_M, load_json_document
from deckmark.store import write_json

from .draw import check_id, family_geometry, is_aruco

FORMAT = "deckmark.array_spec"
VERSION = 1
KINDS = ("recursive", "grid", "bundle", "aruco_grid", "charuco", "single")
SUFFIX = ".array.json"

CONVENTIONS = {
    "frame": "origin at the centre of the printed array (incl. quiet zone); x right, y down as the "
             "print is viewed; z into the print; metres",
    "corner_order_apriltag": "libapriltag detection order p[0..3]: bottom-left, bottom-right, top-right, "
                             "top-left as viewed, i.e. tag-frame (-s/2,+s/2), (+s/2,+s/2), (+s/2,-s/2), "
                             "(-s/2,-s/2) with x right, y down; on the black/white border",
    "corner_order_aruco": "OpenCV order: top-left, top-right, bottom-right, bottom-left, on the outer "
                          "black edge",
    "size_at_border_m": "AprilTag's tag size: the black/white border edge (width_at_border cells)",
    "total_size_m": "the whole tag (total_width cells)",
}

# unit square corners in each detector's order, x right, y down
_APRILTAG_UNIT = np.array([[-0.5, 0.5], [0.5, 0.5], [0.5, -0.5], [-0.5, -0.5]])
_ARUCO_UNIT = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])

# geometric checks on loaded specs: 0.1 micrometre, far below any print or render resolution
_TOL_M = 1e-7


def family_label(family: str) -> str:
    """A family name fit for a file name (``aruco:DICT_4X4_50`` -> ``aruco_DICT_4X4_50``, a JSON path -> its stem)."""
    text = Path(family).stem if family.lower().endswith(".json") else family
    return re.sub(r"[^A-Za-z0-9_.+\-]+", "_", text).strip("._") or "array"


def unit_corners(family: str) -> np.ndarray:
    """(4, 2) corners of a unit square centred at 0, in the order ``family``'s detector reports them."""
    return (_ARUCO_UNIT if is_aruco(family) else _APRILTAG_UNIT).copy()


@dataclass(frozen=True, eq=False)
class TagPlacement:
    """One printed tag.

    Attributes
    ----------
    family : str
        Family name (``load_family`` understands it) or ``aruco:DICT_...``.
    id : int
        The tag's id in its family.
    level : int
        Nesting level, 0 = outermost.
    size_at_border_m : float
        AprilTag's tag size (black/white border edge), metres.
    total_size_m : float
        Whole tag, metres.
    corners_m : numpy.ndarray
        (4, 3) corners on the border in the array frame, in the detector's order (module doc).
    center_m : numpy.ndarray
        (3,) centre in the array frame.
    """

    family: str
    id: int
    level: int
    size_at_border_m: float
    total_size_m: float
    corners_m: np.ndarray
    center_m: np.ndarray

    def __post_init__(self) -> None:
        # read-only float copies: a placement is shared by the print, the renderer and pose code
        for name in ("corners_m", "center_m"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def cell_m(self) -> float:
        """Width of one cell, metres."""
        return self.total_size_m / family_geometry(self.family).total_width

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of the whole tag in the array frame (upright tags)."""
        cx, cy = float(self.center_m[0]), float(self.center_m[1])
        h = self.total_size_m / 2
        return (cx - h, cy - h, cx + h, cy + h)

    def to_dict(self) -> dict:
        return {
            "family": self.family,
            "id": int(self.id),
            "level": int(self.level),
            "size_at_border_m": float(self.size_at_border_m),
            "total_size_m": float(self.total_size_m),
            "center_m": [float(v) for v in self.center_m],
            "corners_m": [[float(v) for v in c] for c in self.corners_m],
        }


def place_tag(family: str, tag_id: int, center_xy_m, total_size_m: float, *, level: int = 0,
              source: str | None = None) -> TagPlacement:
    """An upright tag of ``total_size_m`` centred at ``center_xy_m`` (array frame, metres)."""
    geom = family_geometry(family, source=source)
    check_id(family, tag_id, source=source)
    if not (isinstance(total_size_m, (int, float)) and math.isfinite(total_size_m) and total_size_m > 0):
        raise DeckmarkError(f"expected a positive tag size in metres, got {total_size_m!r}",
                            source=source, field="total_size_m")
    if total_size_m < MIN_TAG_SIZE_M:
        raise DeckmarkError(f"a tag {total_size_m * 1e3:.3g} mm across cannot be printed or seen; expected at "
                            f"least {MIN_TAG_SIZE_M * 1e3:g} mm", source=source, field="total_size_m")
    at_border = total_size_m * geom.width_at_border / geom.total_width
    c = np.array([float(center_xy_m[0]), float(center_xy_m[1]), 0.0])
    corners = np.zeros((4, 3))
    corners[:, :2] = c[:2] + unit_corners(family) * at_border
    return TagPlacement(family, int(tag_id), int(level), float(at_border), float(total_size_m), corners, c)


@dataclass(frozen=True, eq=False)
class ArraySpec:
    """A printable array of tags on one plane.

    Attributes
    ----------
    name : str
        Array name; the spec file is ``<name>.array.json``.
    kind : str
        ``recursive``, ``grid``, ``bundle``, ``aruco_grid``, ``charuco`` or ``single``.
    width_m, height_m : float
        Printed outer size including the quiet zone, metres.
    tags : list of TagPlacement
        Drawn in order (a nested tag after its parent).
    board : dict or None
        OpenCV board parameters for ``aruco_grid``/``charuco`` (see ``boards.py``).
    background : str or None
        ``"white"``: the whole ``width_m`` x ``height_m`` rectangle is printed white under the
        tags (quiet zone, gaps, ChArUco's white squares); None: only the tags are printed, so
        the empty cells of the innermost tag stay empty.
    description : str
        Free text: where the layout comes from.
    """

    name: str
    kind: str
    width_m: float
    height_m: float
    tags: list[TagPlacement]
    board: dict | None = None
    background: str | None = None
    description: str = ""
    extra: dict = field(default_factory=dict)

    def tag(self, family: str, id: int) -> TagPlacement:
        """The placement of ``family`` tag ``id``; DeckmarkError if the array has no such tag."""
        for t in self.tags:
            if t.family == family and t.id == int(id):
                return t
        have = ", ".join(f"{t.family}:{t.id}" for t in self.tags[:12])
        raise DeckmarkError(f"array has no tag {family}:{id} (it has {have})", source=self.name, field="tags")

    @property
    def levels(self) -> int:
        return 1 + max(t.level for t in self.tags)

    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "version": VERSION,
            "name": self.name,
            "kind": self.kind,
            "width_m": float(self.width_m),
            "height_m": float(self.height_m),
            "background": self.background,
            "description": self.description,
            "conventions": CONVENTIONS,
            "tags": [t.to_dict() for t in self.tags],
            "board": self.board,
            **({"extra": self.extra} if self.extra else {}),
        }


def _num(value, src, fld, *, positive=True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise DeckmarkError(f"expected a number (metres), got {value!r}", source=src, field=fld)
    if positive and value <= 0:
        raise DeckmarkError(f"expected a positive size in metres, got {value!r}", source=src, field=fld)
    return float(value)


def _array(value, shape, src, fld) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != shape or not np.all(np.isfinite(arr)):
        raise DeckmarkError(f"expected a list of numbers of shape {shape}, got {value!r}", source=src, field=fld)
    return arr


def validate_tag(t: TagPlacement, *, src: str | None, fld: str, width_m: float, height_m: float) -> None:
    """Check one placement: known family and id, consistent sizes, a square of the stated size in order."""
    try:
        geom = family_geometry(t.family, source=src)
    except DeckmarkError as exc:
        raise DeckmarkError(exc.message, source=src, field=f"{fld}.family") from None
    check_id(t.family, t.id, source=src, field=f"{fld}.id")
    if isinstance(t.level, bool) or not isinstance(t.level, (int, np.integer)) or t.level < 0:
        raise DeckmarkError(f"expected a nesting level >= 0, got {t.level!r}", source=src, field=f"{fld}.level")
    s = _num(t.size_at_border_m, src, f"{fld}.size_at_border_m")
    total = _num(t.total_size_m, src, f"{fld}.total_size_m")
    want = total * geom.width_at_border / geom.total_width
    if abs(s - want) > _TOL_M:
        raise DeckmarkError(f"size_at_border_m {s!r} does not match total_size_m {total!r} for {t.family} "
                            f"({geom.width_at_border} of {geom.total_width} cells: expected {want!r})",
                            source=src, field=f"{fld}.size_at_border_m")
    corners = _array(t.corners_m, (4, 3), src, f"{fld}.corners_m")
    center = _array(t.center_m, (3,), src, f"{fld}.center_m")
    if np.max(np.abs(corners[:, 2])) > _TOL_M or abs(center[2]) > _TOL_M:
        raise DeckmarkError("expected every corner on the array plane (z = 0)", source=src, field=f"{fld}.corners_m")
    if np.max(np.abs(corners.mean(axis=0) - center)) > _TOL_M:
        raise DeckmarkError(f"center_m {center.tolist()} is not the mean of the corners "
                            f"{corners.mean(axis=0).tolist()}", source=src, field=f"{fld}.center_m")
    # The detector's order fixes where the tag's x and y axes point: check them, not only the
    # square. Tags are printed upright (tag x along array x), which the rasterizers rely on.
    expected = center[:2] + s * unit_corners(t.family)
    if np.max(np.abs(expected - corners[:, :2])) > _TOL_M:
        order = ("top-left, top-right, bottom-right, bottom-left" if is_aruco(t.family)
                 else "bottom-left, bottom-right, top-right, top-left")
        raise DeckmarkError(f"corners do not form an upright square of side size_at_border_m = {s!r} around "
                            f"center_m in the detector's order ({order} as viewed, y down)",
                            source=src, field=f"{fld}.corners_m")
    half = total / 2
    if (abs(center[0]) + half > width_m / 2 + _TOL_M) or (abs(center[1]) + half > height_m / 2 + _TOL_M):
        raise DeckmarkError(f"tag {t.family}:{t.id} ({total} m at {center[:2].tolist()}) does not fit inside the "
                            f"array ({width_m} m x {height_m} m, centred at 0)", source=src, field=f"{fld}.center_m")


def validate_spec(spec: ArraySpec, *, source: str | None = None) -> ArraySpec:
    """Check a whole spec; DeckmarkError naming the source and the field."""
    src = source or spec.name
    if not isinstance(spec.name, str) or not spec.name or any(c in spec.name for c in "/\\\0") \
            or spec.name.startswith("."):
        raise DeckmarkError(f"expected a plain file name for the array, got {spec.name!r}", source=src, field="name")
    if spec.kind not in KINDS:
        raise DeckmarkError(f"unknown array kind {spec.kind!r}; expected one of {', '.join(KINDS)}",
                            source=src, field="kind")
    w = _num(spec.width_m, src, "width_m")
    h = _num(spec.height_m, src, "height_m")
    if spec.background not in (None, "white"):
        raise DeckmarkError(f"expected background 'white' or null, got {spec.background!r}", source=src,
                            field="background")
    if not isinstance(spec.tags, list) or not spec.tags:
        raise DeckmarkError("expected at least one tag", source=src, field="tags")
    seen = set()
    for i, t in enumerate(spec.tags):
        if not isinstance(t, TagPlacement):
            raise DeckmarkError(f"expected a TagPlacement, got {type(t).__name__}", source=src, field=f"tags[{i}]")
        validate_tag(t, src=src, fld=f"tags[{i}]", width_m=w, height_m=h)
        key = (t.family, t.id)
        if key in seen:
            raise DeckmarkError(f"tag {t.family}:{t.id} appears twice; every printed tag needs its own id",
                                source=src, field=f"tags[{i}].id")
        seen.add(key)
    if spec.kind in ("aruco_grid", "charuco"):
        if not isinstance(spec.board, dict) or spec.board.get("type") != spec.kind:
            raise DeckmarkError(f"a {spec.kind} array needs a board object with type {spec.kind!r}",
                                source=src, field="board")
    elif spec.board is not None and not isinstance(spec.board, dict):
        raise DeckmarkError("expected an object or null", source=src, field="board")
    return spec


_SPEC_KEYS = {"format", "version", "name", "kind", "width_m", "height_m", "background", "description",
              "conventions", "tags", "board", "extra"}
_TAG_KEYS = ("family", "id", "level", "size_at_border_m", "total_size_m", "corners_m", "center_m")


def spec_from_dict(d: dict, *, source: str | None = None) -> ArraySpec:
    """An ArraySpec from its JSON object, validated."""
    src = source or "array spec"
    if not isinstance(d, dict):
        raise DeckmarkError("expected a JSON object", source=src)
    if d.get("format", FORMAT) != FORMAT:
        raise DeckmarkError(f"expected format {FORMAT!r}, got {d.get('format')!r}", source=src, field="format")
    if d.get("version", VERSION) != VERSION:
        raise DeckmarkError(f"expected version {VERSION}, got {d.get('version')!r}", source=src, field="version")
    for key in ("name", "kind", "width_m", "height_m", "tags"):
        if key not in d:
            raise DeckmarkError("missing", source=src, field=key)
    # a misspelt field (widht_m) would otherwise be dropped without a word
    unknown = sorted(set(d) - _SPEC_KEYS, key=str)
    if unknown:
        raise DeckmarkError(f"unknown field; expected only {', '.join(sorted(_SPEC_KEYS))}", source=src,
                            field=str(unknown[0]))
    if not isinstance(d["tags"], list):
        raise DeckmarkError("expected a list of tags", source=src, field="tags")
    tags = []
    for i, td in enumerate(d["tags"]):
        fld = f"tags[{i}]"
        if not isinstance(td, dict):
            raise DeckmarkError("expected an object", source=src, field=fld)
        for key in _TAG_KEYS:
            if key not in td:
                raise DeckmarkError("missing", source=src, field=f"{fld}.{key}")
        for key in td:
            if key not in _TAG_KEYS:
                raise DeckmarkError(f"unknown field; expected only {', '.join(_TAG_KEYS)}", source=src,
                                    field=f"{fld}.{key}")
        if not isinstance(td["family"], str):
            raise DeckmarkError(f"expected a family name, got {td['family']!r}", source=src, field=f"{fld}.family")
        for key in ("id", "level"):
            if isinstance(td[key], bool) or not isinstance(td[key], int):
                raise DeckmarkError(f"expected an integer, got {td[key]!r}", source=src, field=f"{fld}.{key}")
        tags.append(TagPlacement(
            family=td["family"], id=td["id"], level=td["level"],
            size_at_border_m=_num(td["size_at_border_m"], src, f"{fld}.size_at_border_m"),
            total_size_m=_num(td["total_size_m"], src, f"{fld}.total_size_m"),
            corners_m=_array(td["corners_m"], (4, 3), src, f"{fld}.corners_m"),
            center_m=_array(td["center_m"], (3,), src, f"{fld}.center_m")))
    if not isinstance(d["name"], str):
        raise DeckmarkError(f"expected a string, got {d['name']!r}", source=src, field="name")
    if not isinstance(d.get("extra") or {}, dict):
        raise DeckmarkError(f"expected an object or null, got {d['extra']!r}", source=src, field="extra")
    spec = ArraySpec(name=d["name"], kind=d["kind"], width_m=d["width_m"], height_m=d["height_m"], tags=tags,
                     board=d.get("board"), background=d.get("background"),
                     description=str(d.get("description", "")), extra=dict(d.get("extra") or {}))
    return validate_spec(spec, source=src)


def load_array_spec(path) -> ArraySpec:
    """Read and validate ``<name>.array.json``.

    Raises
    ------
    DeckmarkError
        The file is missing, is not JSON, or a field is wrong (the message names the file and field).
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise DeckmarkError("no such array spec file", source=str(p)) from None
    except OSError as exc:
        raise DeckmarkError(f"cannot read the array spec ({exc.__class__.__name__}); expected a UTF-8 JSON file",
                            source=str(p)) from None
    d = load_json_document(raw, source=str(p), what="array spec")
    return spec_from_dict(d, source=str(p))


def spec_path(spec: ArraySpec, path) -> Path:
    """Where :func:`save_array_spec` writes: ``path`` if it ends in .array.json, else ``path/<name>.array.json``."""
    p = Path(path)
    if p.name.endswith(SUFFIX):
        return p
    if p.suffix and not p.is_dir():
        raise DeckmarkError(f"expected a folder or a file name ending in {SUFFIX}", source=str(p), field="path")
    return p / f"{spec.name}{SUFFIX}"


def save_array_spec(spec: ArraySpec, path) -> Path:
    """Validate ``spec`` and write it atomically; returns the file written."""
    validate_spec(spec)
    return write_json(spec_path(spec, path), spec.to_dict())
