"""The generator reproduces libapriltag 3.4.5's families bit for bit, and tagCustom24h13 has 2 codes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from deckmark.errors import DeckmarkError
from deckmark.families import codes as fcodes
from deckmark.families import generator as g
from deckmark.families.generated import TAG_CUSTOM_24H13_LAYOUT
from deckmark.families.layout import parse_layout
from deckmark.families.libapriltag import BUILTIN_LAYOUTS, read_builtin
from deckmark.families.registry import load_family


def test_java_random_next_long_matches_java():
    # Values of `new java.util.Random(seed).nextLong()` printed by a JVM.
    assert g.java_random_next_long(0) == -4962768465676381896
    assert g.java_random_next_long(42) == -5025562857975149833


def test_walk_visits_every_word_once_and_starts_after_v0():
    nbits = 12
    v0 = g.walk_start(1234, nbits)
    walk = g.walk_block(v0, 0, 1 << nbits, nbits)
    assert int(walk[0]) == (g.java_random_next_long(1234) + g.PRIME) % (1 << nbits)
    assert np.array_equal(np.sort(walk), np.arange(1 << nbits, dtype=np.uint64))
    # a block starting mid-walk continues the same sequence
    assert np.array_equal(g.walk_block(v0, 100, 50, nbits), walk[100:150])


@pytest.mark.parametrize("spec", ["classic_10", "circle_9", "standard_10", BUILTIN_LAYOUTS["tagCustom48h12"]])
def test_quadrant_rotation_matches_core_rotate90(spec):
    layout = parse_layout(spec)
    rng = np.random.default_rng(3)
    c = rng.integers(0, 1 << layout.nbits, 500, dtype=np.uint64)
    r1 = g.quadrant_rotate90(c, layout.nbits)
    assert np.array_equal(r1, np.asarray(fcodes.rotate90(c, layout), dtype=np.uint64))
    assert not np.array_equal(r1, c)
    r = c
    for _ in range(4):
        r = g.quadrant_rotate90(r, layout.nbits)
    assert np.array_equal(r, c)  # four quarter turns are the identity


@pytest.mark.parametrize("spec", ["classic_8", "circle_9", "standard_9", "standard_10", TAG_CUSTOM_24H13_LAYOUT,
                                  BUILTIN_LAYOUTS["tagCustom48h12"]])
def test_vectorised_energy_equals_cell_by_cell_count(spec):
    layout = parse_layout(spec)
    model = g.complexity_model(layout)
    rng = np.random.default_rng(7)
    c = rng.integers(0, 1 << layout.nbits, 60, dtype=np.uint64)
    e = model.energy(c)
    assert [int(x) for x in e] == [g.energy_reference(int(v), layout) for v in c]
    if layout.total_width % 2 == 0 or layout.nbits % 4 == 1:
        # no undrawn centre cell: the core's complexity agrees
        assert [int(x) for x in e] == [fcodes.complexity(int(v), layout) for v in c]


def test_undrawn_centre_cell_counts_as_black_like_the_tooling():
    # renderToArray never draws a non-data centre cell, which stays 0 (black): it counts in
    # the area and against its white neighbours.
    layout = parse_layout(TAG_CUSTOM_24H13_LAYOUT)
    m = g.render_map(layout)
    assert m[3, 3] == 0
    assert g.complexity_model(layout).area == 49


def _lib_codes(name):
    return read_builtin(name)["codes"]


def test_tagcircle21h7_all_38_codes_equal_the_library():
    fam = g.generate("circle_9", 7, seed_convention="official")
    lib = _lib_codes("tagCircle21h7")
    assert fam.ncodes == 38
    assert np.array_equal(fam.codes, lib)
    assert fam.generator["complete"] and fam.generator["seed"] == 21 * 10000 + 7 * 100 + 10


def test_public_seed_gives_a_different_tagcircle21h7():
    res = g.generate_codes("circle_9", 7, seed_convention="public", max_codes=5)
    assert not np.array_equal(res.codes, _lib_codes("tagCircle21h7")[:5])


def test_tagcustom48h12_first_300_codes_equal_the_library():
    res = g.generate_codes(BUILTIN_LAYOUTS["tagCustom48h12"], 12, seed_convention="official", max_codes=300)
    assert np.array_equal(res.codes, _lib_codes("tagCustom48h12")[:300])
    assert not res.complete


@pytest.mark.parametrize("name,count", [("tagStandard41h12", 200), ("tagStandard52h13", 50), ("tagCircle49h12", 50)])
def test_other_official_families_start_like_the_library(name, count):
    lib = read_builtin(name)
    res = g.generate_codes(BUILTIN_LAYOUTS[name], lib["h"], seed_convention="official", max_codes=count)
    assert np.array_equal(res.codes, lib["codes"][:count])


def test_tagcustom24h13_has_exactly_two_codes():
    # Nicholson 2022, section 3.1.2: "The resulting family tagCustom24h13 has two members".
    fam = load_family("tagCustom24h13")
    assert fam.ncodes == 2
    assert fam.layout.nbits == 24 and fam.h == 13
    assert fam.layout.string == TAG_CUSTOM_24H13_LAYOUT
    assert fam.generator["seed_convention"] == "public" and fam.generator["seed"] == 240000 + 1300 + 7
    assert fam.generator["complete"]
    assert fcodes.min_distance(fam.codes, fam.layout) >= 13
    assert fam.layout.hole == (3, 1)


def test_generated_codes_respect_h_over_rotations():
    fam = g.generate("classic_8", 5)
    assert fam.generator["complete"] and fam.ncodes >= 20
    assert fcodes.min_distance(fam.codes, fam.layout) >= 5
    # the search is greedy: no word of the walk could be added afterwards
    model = g.complexity_model(fam.layout)
    words = np.arange(1 << 16, dtype=np.uint64)
    r1 = g.quadrant_rotate90(words, 16)
    r2 = g.quadrant_rotate90(r1, 16)
    ok = (np.bitwise_count(words ^ r1) >= 5) & (np.bitwise_count(words ^ r2) >= 5) & model.complex_enough(words)
    rots = [fam.codes]
    for _ in range(3):
        rots.append(g.quadrant_rotate90(rots[-1], 16))
    allrot = np.concatenate(rots)
    far = np.bitwise_count(words[ok][:, None] ^ allrot[None, :]).min(axis=1) >= 5
    assert not far.any()


def test_max_candidates_stops_the_walk():
    res = g.generate_codes("circle_9", 7, seed_convention="official", max_candidates=1000)
    assert res.candidates_tested == 1000
    full = _lib_codes("tagCircle21h7")
    assert np.array_equal(res.codes, full[:res.codes.size])


def test_bad_parameters_give_one_clear_error():
    with pytest.raises(DeckmarkError, match="h <= nbits"):
        g.generate_codes("classic_8", 17)
    with pytest.raises(DeckmarkError, match=">= 1"):
        g.generate_codes("classic_8", 0)
    with pytest.raises(DeckmarkError, match="at most 63"):
        g.generate_codes("classic_12", 5)  # 64 data bits
    with pytest.raises(DeckmarkError, match="seed convention"):
        g.generate_codes("classic_8", 5, seed_convention="nope")
    with pytest.raises(DeckmarkError, match="min-complexity"):
        g.generate_codes("classic_8", 5, seed_convention="official")


def test_cli_generate_writes_json_and_reports_bad_input(tmp_path, capsys):
    from deckmark.cli import main

    out = tmp_path / "c21.json"
    rc = main(["families", "generate", "--layout", "circle_9", "--min-hamming", "7", "--seed-convention",
               "official", "--quiet", "-o", str(out)])
    assert rc == 0
    d = json.loads(out.read_text())
    assert d["name"] == "tagCircle21h7" and len(d["codes"]) == 38
    assert d["generator"]["seed"] == 210710 and d["generator"]["seed_convention"] == "official"
    assert [int(c, 16) for c in d["codes"]] == [int(c) for c in _lib_codes("tagCircle21h7")]

    capsys.readouterr()
    rc = main(["families", "generate", "--layout", "classic_8", "--min-hamming", "30", "-o", str(tmp_path / "x.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--min-hamming" in err[0] and "h <= nbits" in err[0]
    assert not (tmp_path / "x.json").exists()

    rc = main(["families", "generate", "--layout", "classic_12", "--min-hamming", "3", "-o", str(tmp_path / "x.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "63" in err[0]

    for opt, value, field in (("--min-complexity", "-5", "min_complexity"), ("--seed", str(1 << 63), "seed")):
        rc = main(["families", "generate", "--layout", "classic_8", "--min-hamming", "5", "--seed-convention",
                   "official", opt, value, "--quiet", "-o", str(tmp_path / "x.json")])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and err[0].startswith(f"error: {opt}, field '{field}': {value}; expected")
    assert not (tmp_path / "x.json").exists()


# --------------------------------------------------------------------------- classic (stretch goal)

def test_classic_rotation_is_the_old_row_major_quarter_turn():
    # the old tooling's picture for d = 3: the cells holding bits 8 7 6 / 5 4 3 / 2 1 0
    # hold, after the turn, the old bits 2 5 8 / 1 4 7 / 0 3 6
    grid = np.array([[8, 7, 6], [5, 4, 3], [2, 1, 0]])
    turned = np.array([[2, 5, 8], [1, 4, 7], [0, 3, 6]])
    for b in range(9):
        out = int(g.classic_rotate90(np.array([1 << b], dtype=np.uint64), 3)[0])
        r, c = map(int, np.argwhere(turned == b)[0])
        assert out == 1 << int(grid[r, c])


def test_rectangle_complexity_small_cases():
    # all black or all white: one rectangle; a 2x2 diagonal: the whole square, then two cells
    assert g.rectangle_complexity(np.array([0], dtype=np.uint64), 4)[0] == 1
    assert g.rectangle_complexity(np.array([0xFFFF], dtype=np.uint64), 4)[0] == 1
    assert g.rectangle_complexity(np.array([0b0110], dtype=np.uint64), 2)[0] == 3
    # left half white: two rectangles at most (the greedy paints the whole grid one colour first)
    assert g.rectangle_complexity(np.array([0x3333], dtype=np.uint64), 4)[0] == 2


def test_tag16h5_all_30_codes_equal_the_library():
    fam = g.generate("classic_8", 5, algorithm="classic")
    assert fam.generator["seed"] == 160000 + 500 + 5 and fam.generator["complete"]
    assert np.array_equal(fam.codes, _lib_codes("tag16h5"))


@pytest.mark.parametrize("name,d,h,count", [("tag25h9", 5, 9, 12), ("tag36h11", 6, 11, 50)])
def test_other_classic_families_start_like_the_library(name, d, h, count):
    res = g.generate_classic_codes(d, h, max_codes=count)
    assert np.array_equal(res.codes, _lib_codes(name)[:count])


def test_classic_algorithm_needs_a_classic_layout():
    with pytest.raises(DeckmarkError, match="classic_N"):
        g.generate("circle_9", 7, algorithm="classic")
