"""Layouts, codes, built-in families, subsets and JSON, against the real libapriltag 3.4.5."""

from __future__ import annotations

import ctypes
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from deckmark.cli import main
from deckmark.errors import DeckmarkError, MissingToolError
from deckmark.families import codes as C
from deckmark.families import registry as R
from deckmark.families.family import Family, save_family
from deckmark.families.layout import generated_layout_string, parse_layout
from deckmark.families.libapriltag import BUILTIN_NAMES, CFamily, apriltag_family_t, library_path, read_builtin
from deckmark.families.registry import family_names, load_family, register_generated


def _private_library():
    # A CDLL object of our own: setting restype/argtypes on the shared load_library() handle
    # would change the function types every other user of it relies on.
    from deckmark.families.libapriltag import library_path
    return ctypes.CDLL(str(library_path()))

CUSTOM48 = ("dddddddddddbbbbbbbbddbwwwwwwbddbwddddwbddbwdxxdwbddbwdxxdwbddbwddddwbddbwwwwwwbddbbbbbbbbddddddddddd")

# The layout each libapriltag family was generated from (the list; apriltag-generation Tag*.java).
LAYOUT_OF = {
    "tag16h5": "classic_8",
    "tag25h9": "classic_9",
    "tag36h11": "classic_10",
    "tagCircle21h7": "circle_9",
    "tagCircle49h12": "circle_11",
    "tagStandard41h12": "standard_9",
    "tagStandard52h13": "standard_10",
    "tagCustom48h12": "custom_" + CUSTOM48,
}


# ---------------------------------------------------------------------------- layouts

@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_layout_fields_equal_libapriltag(name):
    lib = read_builtin(name)
    layout = parse_layout(LAYOUT_OF[name])
    assert lib["name"] == name
    for key in ("nbits", "width_at_border", "total_width", "reversed_border", "bit_x", "bit_y"):
        assert getattr(layout, key) == lib[key], key
    assert lib["ncodes"] == len(lib["codes"]) and lib["codes"].dtype == np.uint64
    assert layout.family_name(lib["h"]) == name


def test_layout_known_values():
    lay = parse_layout(CUSTOM48)
    assert lay.name == "custom_" + CUSTOM48
    # ARCHITECTURE.md: total_width / width_at_border = 10 / 6 = 1.67 for tagCustom48h12
    assert (lay.total_width, lay.width_at_border, lay.border_start, lay.nbits) == (10, 6, 2, 48)
    assert lay.hole == (4, 2) and lay.reversed_border
    assert parse_layout("classic_10").hole is None and parse_layout("circle_9").hole is None
    # apriltag-generation's own usage text: this custom string is the classic 8x8 tag.
    assert generated_layout_string("classic", 8) == (
        "wwwwwwwwwbbbbbbwwbddddbwwbddddbwwbddddbwwbddddbwwbbbbbbwwwwwwwww")
    cells = lay.bit_cells()
    assert cells.shape == (48, 2)
    assert np.all(lay.grid[cells[:, 1], cells[:, 0]] == "d")
    assert len({tuple(c) for c in cells}) == 48
    assert lay.grid.shape == (10, 10) and lay.grid[4, 4] == "x"


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_render_equals_apriltag_to_image_and_rotation_direction(name):
    lib = _private_library()
    lib.apriltag_to_image.restype = ctypes.POINTER(_Image)
    lib.apriltag_to_image.argtypes = [ctypes.POINTER(apriltag_family_t), ctypes.c_uint32]
    lib.image_u8_destroy.argtypes = [ctypes.POINTER(_Image)]
    fam = load_family(name)
    cf = CFamily(fam)
    inside = fam.layout.grid != "x"
    for index in (0, fam.ncodes // 2, fam.ncodes - 1):
        code = int(fam.codes[index])
        im = lib.apriltag_to_image(cf.ptr, index).contents
        pixels = np.ctypeslib.as_array(im.buf, shape=(im.height, im.stride))[:, :im.width].copy()
        lib.image_u8_destroy(ctypes.byref(im))
        cells = fam.layout.render(code)
        assert np.array_equal((pixels == 255)[inside], (cells == 1)[inside])
        assert np.array_equal(C.render_cells(fam.codes[index], fam.layout), cells)
        # libapriltag's rotate90 is the tag turned a quarter turn counter-clockwise.
        assert np.array_equal(fam.layout.render(C.rotate90(code, fam.layout)), np.rot90(cells))


# ---------------------------------------------------------------------------- codes

@settings(max_examples=200, deadline=None)
@given(nbits=st.sampled_from([n for n in range(1, 64) if n % 4 in (0, 1)]), data=st.data())
def test_rotate90_four_times_is_identity(nbits, data):
    code = data.draw(st.integers(0, (1 << nbits) - 1))
    r = code
    seen = []
    for _ in range(4):
        r = C.rotate90(r, nbits)
        seen.append(r)
        assert 0 <= r < (1 << nbits)
    assert r == code
    arr = C.rotate90(np.array([code, code], dtype=np.uint64), nbits)
    assert arr.dtype == np.uint64 and int(arr[0]) == seen[0]
    assert [int(x) for x in C.rotations(np.array([code], dtype=np.uint64), nbits)[3]] == [seen[2]]
    assert C.hamming(code, seen[0]) == C.hamming(seen[1], seen[2])  # rotation permutes bits


def test_rotate90_not_identity_for_generic_code():
    lay = parse_layout("classic_10")
    code = 0b1 << 35  # the most significant (first-quarter) bit moves to the last quarter
    assert C.rotate90(code, lay) == 1 << 8
    assert C.rotate90(1, parse_layout("classic_9")) == 1  # 25 bits: the centre bit stays
    with pytest.raises(DeckmarkError, match="nbits % 4"):
        C.rotate90(1, 10)


def test_hamming_vectorised():
    rng = np.random.default_rng(1)
    a = rng.integers(0, 2**63, size=100, dtype=np.uint64)
    b = rng.integers(0, 2**63, size=100, dtype=np.uint64)
    d = C.hamming(a, b)
    assert d.shape == (100,)
    assert [int(x) for x in d] == [bin(int(x) ^ int(y)).count("1") for x, y in zip(a, b)]
    assert C.hamming(0b1011, 0b0001) == 2


@pytest.mark.parametrize("name,h", [("tag16h5", 5), ("tag25h9", 9), ("tag36h11", 11), ("tagCircle21h7", 7),
                                    ("tagStandard41h12", 12)])
def test_min_distance_of_builtins_equals_h(name, h):
    fam = load_family(name)
    assert fam.h == h
    assert C.min_distance(fam.codes, fam.layout) == h


def test_min_distance_sees_rotations_and_near_codes():
    lay = parse_layout("classic_8")
    code = 0x27C8
    rotated = C.rotate90(code, lay)
    # A code next to a rotation of another is at distance 0 to it.
    assert C.min_distance(np.array([code, rotated], dtype=np.uint64), lay) == 0
    assert C.min_distance(np.array([code, code ^ 1], dtype=np.uint64), lay) == 1
    # All zeros is its own rotation; blocks A B A B are their own half turn but not quarter turn.
    assert C.min_distance(np.array([0], dtype=np.uint64), lay) == 0
    assert C.hamming(0xA5A5, C.rotate90(0xA5A5, lay)) == 16
    assert C.min_distance(np.array([0xA5A5], dtype=np.uint64), lay) == 0
    # The blocked loop agrees with a direct computation on a family larger than one block.
    fam = load_family("tagStandard41h12")
    codes = fam.codes[:300]
    rots = np.stack(C.rotations(codes, fam.layout))
    d = C.hamming(codes[None, :, None], rots[:, None, :])
    iu = np.triu_indices(len(codes), 1)
    direct = min(int(d[:, iu[0], iu[1]].min()), int(C.self_distance(codes, fam.layout).min()))
    old = C._BLOCK_ELEMENTS
    try:
        C._BLOCK_ELEMENTS = 4000  # force many small blocks
        assert C.min_distance(codes, fam.layout) == direct
    finally:
        C._BLOCK_ELEMENTS = old


@pytest.mark.parametrize("name", ["tag25h9", "tagCircle21h7", "tagCircle49h12", "tagStandard41h12",
                                  "tagStandard52h13", "tagCustom48h12"])
def test_complexity_matches_the_generator_threshold(name):
    # These families come from the AprilTag 3 generator, which keeps a code only when its
    # energy is >= 0.3333 * 2 * (tag cells); every code passes, and the least complex sits at
    # the threshold (measured: 54/54 for 41h12, 64/64 for 48h12 ...), so an edge miscounted
    # by one shows.
    fam = load_family(name)
    energy = C.complexity(fam.codes, fam.layout)
    threshold = 0.3333 * C.max_complexity(fam.layout)
    assert np.all(energy >= threshold)
    assert int(energy.min()) == math.ceil(threshold)
    assert C.complexity(int(fam.codes[0]), fam.layout) == int(energy[0])
    assert C.is_complex_enough(int(fam.codes[0]), fam.layout)
    assert not C.is_complex_enough(0, fam.layout) or name.startswith("tagCircle")


def test_complexity_counts_edges_of_a_known_tag():
    lay = parse_layout("classic_8")
    # All-black data: only the 6x6 black/white border boundary has edges: 4 sides * 6 cells.
    assert C.complexity(0, lay) == 24
    # All-white data: also the 4x4 data block's boundary against the black ring: 4 * 4 more.
    assert C.complexity((1 << 16) - 1, lay) == 24 + 16
    assert C.max_complexity(lay) == 128


# ---------------------------------------------------------------------------- families

def test_builtin_family_and_code_of():
    fam = load_family("tag36h11")
    lib = read_builtin("tag36h11")
    assert fam.ncodes == 587 == lib["ncodes"]
    assert np.array_equal(fam.codes, lib["codes"]) and np.array_equal(fam.ids, np.arange(587))
    assert fam.code_of(0) == int(lib["codes"][0])
    with pytest.raises(DeckmarkError, match=r"tag36h11.*no tag id 587; expected one of 0 to 586"):
        fam.code_of(587)


def test_subset_keeps_original_ids():
    full = load_family("tagCustom48h12")
    sub = load_family("tagCustom48h12[0-3]")
    assert sub.name == "tagCustom48h12[0,1,2,3]" and sub.ncodes == 4
    assert list(sub.ids) == [0, 1, 2, 3] and np.array_equal(sub.codes, full.codes[:4])
    picked = full.subset([4000, 17, 42210])
    assert picked.name == "tagCustom48h12[4000,17,42210]"
    assert list(picked.ids) == [4000, 17, 42210]
    assert picked.code_of(17) == full.code_of(17) and picked.index_of(17) == 1
    again = picked.subset([42210])
    assert again.name == "tagCustom48h12[42210]" and again.code_of(42210) == full.code_of(42210)
    assert load_family("tagCustom48h12[0, 2-3]").ids.tolist() == [0, 2, 3]
    with pytest.raises(DeckmarkError, match=r"no tag id 5"):
        picked.code_of(5)
    with pytest.raises(DeckmarkError, match=r"no tag id 42211"):
        full.subset([1, 42211])
    with pytest.raises(DeckmarkError, match="repeat"):
        full.subset([1, 1])


def test_json_round_trip(tmp_path):
    for fam in (load_family("tagStandard41h12"), load_family("tagCustom48h12[7,3,9]")):
        path = save_family(fam, tmp_path / f"{fam.base_name}.json")
        back = load_family(str(path))
        assert back == fam and back.layout == fam.layout
        d = json.loads(path.read_text())
        assert d["codes"][0] == f"0x{int(fam.codes[0]):0{math.ceil(fam.nbits / 4)}x}"
        assert d["ids"] == [int(i) for i in fam.ids]
    gen = Family(name="tagCustom24h13", layout=parse_layout("custom_" + CUSTOM48), h=12,
                 codes=load_family("tagCustom48h12").codes[:5], ids=np.arange(5),
                 generator={"seed": 123, "seed_convention": "java", "min_complexity": 0.3333})
    back = Family.from_dict(json.loads(json.dumps(gen.to_dict())))
    assert back == gen and back.generator["seed"] == 123
    # a layout given by name round-trips to the named layout
    d = load_family("tag36h11").to_dict()
    assert d["layout"]["name"] == "classic_10"
    assert Family.from_dict(d).layout.name == "classic_10"


def test_cfamily_detected_by_libapriltag():
    fam = load_family("tag36h11")
    assert _detect_ids(fam, tag_id=42) == [42]
    # A subset with bits outside the border (negative bit_x) and ids not starting at 0.
    sub = load_family("tagStandard41h12[100,7,2000]")
    assert _detect_ids(sub, tag_id=7) == [7]


def test_register_generated(monkeypatch):
    # a throw-away copy of the registry: the test's family must not outlive it
    monkeypatch.setattr(R, "_GENERATED", dict(R._GENERATED))
    monkeypatch.setattr(R, "_GENERATED_CACHE", {})
    calls = []

    def build():
        calls.append(1)
        base = load_family("tag16h5")
        return Family(name="tagTestOnly16h5", layout=base.layout, h=5, codes=base.codes[:6], ids=np.arange(6))

    register_generated("tagTestOnly16h5", build)
    assert "tagTestOnly16h5" in family_names()
    assert "tagCustom24h13" in family_names()  # the package's own generated definitions stay
    assert load_family("tagTestOnly16h5").ncodes == 6
    assert load_family("tagTestOnly16h5[1-2]").ids.tolist() == [1, 2]
    assert len(calls) == 1
    with pytest.raises(DeckmarkError, match="built-in"):
        register_generated("tag36h11", build)


# ---------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("spec,expect", [
    ("ddddbwwbd" + "d", "not a square number"),
    ("wwwwwwwwwbbbbbbwwbddddbwwbddddbwwbdddbbwwbddddbwwbbbbbbwwwwwwwww", "90-degree rotation"),
    ("dddddddddddddddd", "no border ring"),
    ("wwwwwwwwwbbbbbbwwbddddbwwbdqddbwwbddddbwwbddddbwwbbbbbbwwwwwwwww", "unknown cell character 'q'"),
    ("classic_12", "at most 63"),
    ("classic_x", "whole number"),
    ("hexagon_9", "unknown layout"),
    ("", "empty layout"),
])
def test_bad_layouts(spec, expect):
    with pytest.raises(DeckmarkError, match=expect) as info:
        parse_layout(spec, source="--layout")
    err = info.value
    assert err.source == "--layout" and err.field == "layout" and "expected" in err.message


def _family_dict():
    return load_family("tagCircle21h7[0-4]").to_dict()


@pytest.mark.parametrize("field,value,expect", [
    ("h", 22, r"field 'h'.*expected a whole number from 1 to nbits = 21"),
    ("h", "seven", r"field 'h'.*expected a whole number"),
    ("nbits", 64, r"field 'nbits'.*at most 63"),
    ("nbits", 20, r"field 'nbits'.*expected 21"),
    ("codes", ["0x1", "zz"], r"field 'codes\[1\]'.*expected a hex string"),
    ("codes", ["0x" + "f" * 7], r"field 'codes\[0\]'.*does not fit in nbits = 21"),
    ("ids", [0, 1], r"field 'ids'.*one per code"),
    ("ncodes", 9, r"field 'ncodes'.*expected 5"),
    ("layout", {"name": "circle_9", "string": "ddddd"}, r"field 'layout'.*not a square"),
    ("total_width", 11, r"field 'total_width'.*expected 9"),
    ("colour", "red", r"field 'colour'.*unknown field"),
    ("generator", 3, r"field 'generator'"),
])
def test_bad_family_json(tmp_path, field, value, expect):
    d = _family_dict()
    d[field] = value
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(DeckmarkError, match=expect) as info:
        load_family(str(path))
    assert info.value.source == str(path)


def test_bad_family_constructor_and_names(tmp_path):
    lay = parse_layout("classic_8")
    with pytest.raises(DeckmarkError, match=r"field 'h'.*1 to nbits = 16"):
        Family(name="x", layout=lay, h=17, codes=np.zeros(1, np.uint64), ids=np.zeros(1, np.int64))
    with pytest.raises(DeckmarkError, match=r"field 'codes'.*more than nbits = 16"):
        Family(name="x", layout=lay, h=5, codes=np.array([1 << 16], np.uint64), ids=np.zeros(1, np.int64))
    codes = np.array([1, 2, 3], np.uint64)
    assert list(Family(name="x", layout=lay, h=1, codes=codes, ids=np.array([0, 7, 3])).ids) == [0, 7, 3]
    with pytest.raises(DeckmarkError, match=r"field 'ids': ids must be unique"):
        Family(name="x", layout=lay, h=1, codes=codes, ids=np.array([5, 2, 5]))
    with pytest.raises(DeckmarkError, match=r"field 'ids': ids must be unique"):
        Family(name="x", layout=lay, h=1, codes=codes, ids=np.array([4, 4, 9]))
    with pytest.raises(DeckmarkError, match=r"tag99h1, field 'family': unknown family 'tag99h1'; expected one of"):
        load_family("tag99h1")
    with pytest.raises(DeckmarkError, match=r"bad id list item 'a'"):
        load_family("tag36h11[a]")
    with pytest.raises(DeckmarkError, match=r"cannot read"):
        load_family(str(tmp_path / "missing.json"))
    (tmp_path / "broken.json").write_text("{not json")
    with pytest.raises(DeckmarkError, match=r"broken.json: not valid JSON"):
        load_family(str(tmp_path / "broken.json"))
    with pytest.raises(DeckmarkError, match="unknown built-in family"):
        read_builtin("tag99h1")


def test_missing_library_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("DECKMARK_LIBAPRILTAG", str(tmp_path / "nope.so"))
    with pytest.raises(MissingToolError, match="DECKMARK_LIBAPRILTAG"):
        library_path()
    monkeypatch.delenv("DECKMARK_LIBAPRILTAG")
    assert library_path().name.startswith("libapriltag")


# ---------------------------------------------------------------------------- command line

@pytest.mark.parametrize("argv", [
    ["families", "show", "tag99h1"],
    ["families", "show", "tag36h11", "--id", "600"],
    ["families", "show", "tagCustom48h12[0-x]"],
    ["families", "layout", "ddddbwwbdd"],
    ["families", "layout", "classic_12"],
])
def test_cli_bad_input_one_line_exit_2(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err and "expected" in err


def test_cli_bad_json_file(tmp_path, capsys):
    d = _family_dict()
    d["h"] = 99
    path = tmp_path / "f.json"
    path.write_text(json.dumps(d))
    assert main(["families", "show", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {path}, field 'h':") and "\n" not in err


def test_cli_group_has_the_generator_commands():
    from deckmark.families.cli import cli

    assert {"list", "show", "layout", "generate", "export", "theory"} <= set(cli.commands)


def test_cli_list_and_show(capsys):
    assert main(["families", "list"]) == 0
    out = capsys.readouterr().out
    for name in BUILTIN_NAMES:
        assert name in out
    assert main(["families", "show", "tag36h11", "--id", "3"]) == 0
    out = capsys.readouterr().out
    assert "min distance     11 measured" in out and "width_at_border  8 cells" in out
    assert "tag id 3 (code 0x" in out
    assert main(["families", "show", "tagCustom48h12[0-3]", "--no-distance"]) == 0
    out = capsys.readouterr().out
    assert "ncodes           4" in out and "hole             start 4, width 2 cells" in out
    assert "min distance" not in out
    assert main(["families", "layout", "circle_9"]) == 0
    out = capsys.readouterr().out
    assert "reversed_border  true" in out and "\n  0      1     -2" in out


# ---------------------------------------------------------------------------- helpers

class _Image(ctypes.Structure):
    _fields_ = [("width", ctypes.c_int32), ("height", ctypes.c_int32), ("stride", ctypes.c_int32),
                ("buf", ctypes.POINTER(ctypes.c_uint8))]


class _Zarray(ctypes.Structure):
    _fields_ = [("el_sz", ctypes.c_size_t), ("size", ctypes.c_int), ("alloc", ctypes.c_int),
                ("data", ctypes.c_void_p)]


class _Detection(ctypes.Structure):
    _fields_ = [("family", ctypes.POINTER(apriltag_family_t)), ("id", ctypes.c_int), ("hamming", ctypes.c_int),
                ("decision_margin", ctypes.c_float), ("H", ctypes.c_void_p), ("c", ctypes.c_double * 2),
                ("p", (ctypes.c_double * 2) * 4)]


def _detect_ids(fam: Family, tag_id: int) -> list[int]:
    """Render tag_id with libapriltag's apriltag_to_image, pad it white, detect it with a CFamily."""
    lib = _private_library()
    lib.apriltag_to_image.restype = ctypes.POINTER(_Image)
    lib.apriltag_to_image.argtypes = [ctypes.POINTER(apriltag_family_t), ctypes.c_uint32]
    lib.image_u8_destroy.argtypes = [ctypes.POINTER(_Image)]
    lib.apriltag_detector_create.restype = ctypes.c_void_p
    lib.apriltag_detector_create.argtypes = []
    lib.apriltag_detector_add_family_bits.argtypes = [ctypes.c_void_p, ctypes.POINTER(apriltag_family_t),
                                                      ctypes.c_int]
    lib.apriltag_detector_detect.restype = ctypes.POINTER(_Zarray)
    lib.apriltag_detector_detect.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Image)]
    lib.apriltag_detections_destroy.argtypes = [ctypes.POINTER(_Zarray)]
    lib.apriltag_detector_destroy.argtypes = [ctypes.c_void_p]

    cf = CFamily(fam)
    im = lib.apriltag_to_image(cf.ptr, fam.index_of(tag_id)).contents
    cells = np.ctypeslib.as_array(im.buf, shape=(im.height, im.stride))[:, :im.width].copy()
    lib.image_u8_destroy(ctypes.byref(im))
    pixels = np.ascontiguousarray(np.pad(np.kron(cells, np.ones((10, 10), np.uint8)), 40, constant_values=255))
    image = _Image(pixels.shape[1], pixels.shape[0], pixels.shape[1],
                   pixels.ctypes.data_as(ctypes.POINTER(ctypes.c_uint8)))
    detector = lib.apriltag_detector_create()
    try:
        lib.apriltag_detector_add_family_bits(detector, cf.ptr, 1)
        detections = lib.apriltag_detector_detect(detector, ctypes.byref(image))
        z = detections.contents
        pointers = (ctypes.c_void_p * z.size).from_address(z.data) if z.size else []
        ids = [int(fam.ids[ctypes.cast(p, ctypes.POINTER(_Detection)).contents.id]) for p in pointers]
        lib.apriltag_detections_destroy(detections)
    finally:
        lib.apriltag_detector_destroy(detector)
    return ids
