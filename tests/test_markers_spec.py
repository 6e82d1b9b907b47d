"""The array spec: building, nesting, saving, loading and validating, with property tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from deckmark.errors import DeckmarkError
from deckmark.limits import MIN_TAG_SIZE_M
from deckmark.families.family import Family, save_family
from deckmark.families.layout import layout_from_string
from deckmark.markers.boards import aruco_grid_board, bundle_array, charuco_board, grid_array, single_tag
from deckmark.markers.draw import family_geometry, tag_cells
from deckmark.markers.recursive import nested_fraction, recursive_array
from deckmark.markers.spec import (TagPlacement, load_array_spec, save_array_spec, spec_from_dict,
                                   validate_spec)
from deckmark.units import parse_length

INCH = 0.0254


def _assert_square(t: TagPlacement):
    c = t.corners_m[:, :2]
    sides = np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1)
    assert np.allclose(sides, t.size_at_border_m, rtol=1e-12, atol=1e-15)
    assert np.allclose(np.linalg.norm(c[0] - c[2]), t.size_at_border_m * np.sqrt(2), rtol=1e-12)
    assert np.allclose(c.mean(axis=0), t.center_m[:2], atol=1e-15)
    assert np.all(t.corners_m[:, 2] == 0)


def test_thesis_48h12_array_sizes():
    # Nicholson 2022, Figure 3.4 / section 3.6: a 24-inch array of tagCustom48h12 ids 0-3.
    spec = recursive_array("tagCustom48h12", [0, 1, 2, 3], parse_length("24in"))
    assert spec.width_m == pytest.approx(0.6096)
    assert nested_fraction("tagCustom48h12") == pytest.approx(1 / 5)
    totals = [t.total_size_m / INCH for t in spec.tags]
    borders = [t.size_at_border_m / INCH for t in spec.tags]
    assert totals == pytest.approx([24, 4.8, 0.96, 0.192])
    # AprilTag's tag size is 6 of 10 cells: the 1.67x range error of mixing them up (ARCHITECTURE.md)
    assert borders == pytest.approx([14.4, 2.88, 0.576, 0.1152])
    assert [t.level for t in spec.tags] == [0, 1, 2, 3]
    for t in spec.tags:
        _assert_square(t)
    # libapriltag's order: bottom-left, bottom-right, top-right, top-left (y down)
    c = spec.tags[0].corners_m
    h = 0.36576 / 2
    assert np.allclose(c[:, :2], [[-h, h], [h, h], [h, -h], [-h, -h]])


def test_thesis_24h13_array_sizes():
    spec = recursive_array("tagCustom24h13", [0, 1], parse_length("24in"))
    assert nested_fraction("tagCustom24h13") == pytest.approx(1 / 7)
    assert spec.tags[1].total_size_m == pytest.approx(spec.tags[0].total_size_m / 7)
    assert spec.tags[0].size_at_border_m == pytest.approx(0.6096 * 3 / 7)


def test_family_without_hole_cannot_nest():
    for fam in ("tag36h11", "tagStandard41h12", "aruco:DICT_4X4_50"):
        with pytest.raises(DeckmarkError, match="cannot host a nested tag"):
            recursive_array(fam, [0, 1], 0.5)
    # one level of any family is fine
    assert len(recursive_array("tag36h11", [5], 0.5).tags) == 1
    # tagCustom24h13 has two codes: three distinct levels cannot be told apart
    with pytest.raises(DeckmarkError, match="at most 2 levels"):
        recursive_array("tagCustom24h13", [0, 1, 0], 0.5)


def test_bad_ids_and_sizes():
    with pytest.raises(DeckmarkError, match=r"id 587 is not in tag36h11 \(ids 0 to 586\)"):
        single_tag("tag36h11", 587, 0.1)
    with pytest.raises(DeckmarkError, match="is not in tagCustom24h13"):
        recursive_array("tagCustom24h13", [0, 2], 0.5)
    with pytest.raises(DeckmarkError, match="repeat"):
        recursive_array("tagCustom48h12", [1, 1], 0.5)
    for bad in (0.0, -1.0):
        with pytest.raises(DeckmarkError, match="positive"):
            recursive_array("tagCustom48h12", [0], bad)
    with pytest.raises(DeckmarkError, match="unknown family"):
        single_tag("tagNope", 0, 0.1)
    with pytest.raises(DeckmarkError, match="unknown OpenCV ArUco dictionary"):
        single_tag("aruco:DICT_NOPE", 0, 0.1)
    with pytest.raises(DeckmarkError, match="needs 4 ids"):
        grid_array("tag36h11", [0, 1, 2], 2, 2, 0.1, 0.01)
    with pytest.raises(DeckmarkError, match="overlap"):
        bundle_array("tag36h11", [(0, 0, 0, 0.1), (1, 0.05, 0, 0.1)], 0.3, 0.3)
    with pytest.raises(DeckmarkError, match="does not fit"):
        bundle_array("tag36h11", [(0, 0.2, 0, 0.1)], 0.3, 0.3)


def test_round_trip_and_atomic_name(tmp_path):
    for spec in (recursive_array("tagCustom48h12", [0, 1, 2, 3], 0.6096, name="a"),
                 charuco_board("DICT_4X4_50", 5, 4, 0.04, 0.03, margin_m=0.01, name="b"),
                 aruco_grid_board("DICT_5X5_100", 3, 2, 0.05, 0.01, first_id=10, name="c")):
        path = save_array_spec(spec, tmp_path)
        assert path == tmp_path / f"{spec.name}.array.json"
        back = load_array_spec(path)
        assert back.to_dict() == json.loads(path.read_text())
        assert back.to_dict() == spec.to_dict()
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left
    assert load_array_spec(tmp_path / "a.array.json").tag("tagCustom48h12", 2).level == 2
    with pytest.raises(DeckmarkError, match="no tag tagCustom48h12:9"):
        load_array_spec(tmp_path / "a.array.json").tag("tagCustom48h12", 9)


def _spec_dict():
    return recursive_array("tagCustom48h12", [0, 1], 0.5, name="x").to_dict()


@pytest.mark.parametrize("mutate,field,words", [
    (lambda d: d.pop("width_m"), "width_m", "missing"),
    (lambda d: d.update(kind="hexagon"), "kind", "unknown array kind"),
    (lambda d: d.update(width_m=0), "width_m", "positive"),
    (lambda d: d.update(height_m="24in"), "height_m", "expected a number"),
    (lambda d: d["tags"][1].update(id=42211), "tags[1].id", "not in tagCustom48h12"),
    (lambda d: d["tags"][1].update(family="tagNope"), "tags[1].family", "unknown family"),
    (lambda d: d["tags"][0].update(corners_m=np.roll(d["tags"][0]["corners_m"], 1, axis=0).tolist()),
     "tags[0].corners_m", "detector's order"),
    (lambda d: d["tags"][0].update(level=-1), "tags[0].level", "level"),
    (lambda d: d["tags"][0].update(size_at_border_m=0.5), "tags[0].size_at_border_m", "does not match"),
    (lambda d: d["tags"][0].update(total_size_m=-0.5), "tags[0].total_size_m", "positive"),
    (lambda d: d["tags"][0].update(corners_m=[[0, 0, 0]] * 3), "tags[0].corners_m", "shape"),
    (lambda d: d["tags"][0].update(corners_m=d["tags"][0]["corners_m"][::-1]), "tags[0].corners_m",
     "detector's order"),
    (lambda d: d["tags"][0].update(center_m=[0.01, 0, 0]), "tags[0].center_m", "mean of the corners"),
    (lambda d: d["tags"][1].update(id=0), "tags[1].id", "appears twice"),
    (lambda d: d.update(tags=[]), "tags", "at least one"),
    (lambda d: d.update(width_m=0.1, height_m=0.1), "tags[0].center_m", "does not fit"),
    (lambda d: d.update(format="other"), "format", "expected format"),
    (lambda d: d.update(extra=[1, 2]), "extra", "expected an object or null"),
])
def test_bad_spec_fields_name_file_and_field(tmp_path, mutate, field, words):
    d = _spec_dict()
    mutate(d)
    path = tmp_path / "x.array.json"
    path.write_text(json.dumps(d))
    with pytest.raises(DeckmarkError) as exc:
        load_array_spec(path)
    assert exc.value.source == str(path)
    assert field in (exc.value.field or "")
    assert words in str(exc.value)


def test_unreadable_spec_files(tmp_path):
    with pytest.raises(DeckmarkError, match="no such array spec"):
        load_array_spec(tmp_path / "missing.array.json")
    p = tmp_path / "broken.array.json"
    p.write_text("{not json")
    with pytest.raises(DeckmarkError, match="not valid JSON"):
        load_array_spec(p)
    with pytest.raises(DeckmarkError, match="cannot read the array spec"):
        load_array_spec(p / "inside_a_file.array.json")  # NotADirectoryError


def test_board_specs_record_opencv_geometry():
    spec = charuco_board("DICT_4X4_50", 8, 5, 0.035, 0.02625)
    b = spec.board
    assert len(spec.tags) == 20 and len(b["black_squares"]) == 20
    assert len(b["chessboard_corners"]) == 7 * 4
    # OpenCV 4.7+: the top-left square is black; corner 0 is the first interior corner
    assert [0, 0] in b["black_squares"]
    assert np.allclose(b["chessboard_corners"][0]["xyz_m"], [-0.14 + 0.035, -0.0875 + 0.035, 0])
    for t in spec.tags:
        assert t.size_at_border_m == t.total_size_m == pytest.approx(0.02625)
        # OpenCV's corner order: top-left, top-right, bottom-right, bottom-left (y down)
        c = t.corners_m
        assert c[0, 0] < c[1, 0] and c[0, 1] < c[3, 1]


# --- property tests -----------------------------------------------------------------------------

def _hole_layout(n: int, hole: int) -> str | None:
    """A data ring, a black ring, a white ring, data rings, then a centred hole of ``hole`` cells."""
    start = (n - hole) // 2
    if (n - hole) % 2 or start < 3:
        return None
    i = np.arange(n)
    ring = np.minimum.outer(np.minimum(i, n - 1 - i), np.minimum(i, n - 1 - i))
    cells = np.where(ring == 1, "b", np.where(ring == 2, "w", np.where(ring >= start, "x", "d")))
    return "".join(cells.ravel())


_CUSTOM_CACHE: dict[tuple, str] = {}


def _custom_family(tmp_dir: Path, n: int, hole: int, seed: int) -> str | None:
    key = (n, hole, seed)
    if key in _CUSTOM_CACHE:
        return _CUSTOM_CACHE[key]
    string = _hole_layout(n, hole)
    if string is None:
        return None
    try:
        layout = layout_from_string(string)
    except DeckmarkError:  # more than 63 data bits
        return None
    rng = np.random.default_rng(seed)
    codes = np.unique(rng.integers(0, 2 ** min(layout.nbits, 62), size=6, dtype=np.uint64))
    fam = Family(name=f"tagTest{n}x{hole}s{seed}", layout=layout, h=1, codes=codes, ids=None)
    path = save_family(fam, tmp_dir / f"{fam.name}.json")
    _CUSTOM_CACHE[key] = str(path)
    return str(path)


@pytest.fixture(scope="module")
def family_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("families")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(which=st.sampled_from(["tagCustom48h12", "tagCustom24h13", "custom"]),
       n=st.integers(7, 12), hole=st.integers(1, 4), seed=st.integers(0, 3),
       depth=st.integers(1, 5), size_exp=st.floats(-3, 1), id_seed=st.integers(0, 10 ** 6))
def test_recursive_specs_are_nested_squares(family_dir, which, n, hole, seed, depth, size_exp, id_seed):
    family = which if which != "custom" else _custom_family(family_dir, n, hole, seed)
    assume(family is not None)
    geom = family_geometry(family)
    depth = min(depth, geom.ncodes)
    rng = np.random.default_rng(id_seed)
    ids = [int(i) for i in rng.choice(min(geom.ncodes, 1000), size=depth, replace=False)]
    size = 10.0 ** size_exp
    innermost = size * (geom.hole[1] / geom.total_width) ** (depth - 1) if depth > 1 else size
    if innermost < MIN_TAG_SIZE_M:
        # below the smallest printable tag: refused, naming how many levels would fit
        with pytest.raises(DeckmarkError, match="expected at least 1 mm"):
            recursive_array(family, ids, size)
        return
    spec = recursive_array(family, ids, size)
    validate_spec(spec)
    assert [t.id for t in spec.tags] == ids
    for t in spec.tags:
        _assert_square(t)
        assert t.size_at_border_m == pytest.approx(t.total_size_m * geom.width_at_border / geom.total_width,
                                                   rel=1e-12)
    for parent, child in zip(spec.tags, spec.tags[1:]):
        start, width = geom.hole
        cell = parent.total_size_m / geom.total_width
        px0, py0, _, _ = parent.extent_m
        hole_box = (px0 + start * cell, py0 + start * cell, px0 + (start + width) * cell,
                    py0 + (start + width) * cell)
        # the child fills the hole exactly
        assert np.allclose(child.extent_m, hole_box, rtol=0, atol=1e-12 * size)
        assert child.total_size_m == pytest.approx(parent.total_size_m * width / geom.total_width, rel=1e-12)
        assert np.all(child.corners_m[:, 0] >= hole_box[0] - 1e-12) and np.all(child.corners_m[:, 0] <= hole_box[2] + 1e-12)
        # and the hole is empty in the parent's drawing
        cells = tag_cells(family, parent.id)
        assert np.all(cells[start:start + width, start:start + width] == -1)
    back = spec_from_dict(json.loads(json.dumps(spec.to_dict())))
    assert back.to_dict() == spec.to_dict()


@settings(max_examples=40, deadline=None)
@given(family=st.sampled_from(["tag36h11", "tag16h5", "tagStandard52h13", "tagCircle21h7", "aruco:DICT_6X6_250"]),
       rows=st.integers(1, 4), cols=st.integers(1, 4), size=st.floats(0.005, 2.0), gap=st.floats(0, 0.5),
       margin=st.floats(0, 0.2))
def test_grid_specs_are_squares_of_the_stated_size(family, rows, cols, size, gap, margin):
    ids = list(range(3, 3 + rows * cols))
    spec = grid_array(family, ids, rows, cols, size, gap * size, margin_m=margin * size)
    geom = family_geometry(family)
    assert spec.width_m == pytest.approx(cols * size + (cols - 1) * gap * size + 2 * margin * size)
    for t in spec.tags:
        _assert_square(t)
        assert t.total_size_m == pytest.approx(size)
        assert t.size_at_border_m == pytest.approx(size * geom.width_at_border / geom.total_width)
    extents = np.array([t.extent_m for t in spec.tags])
    assert extents[:, 0].min() >= -spec.width_m / 2 - 1e-12 and extents[:, 2].max() <= spec.width_m / 2 + 1e-12
