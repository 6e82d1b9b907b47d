"""Theory: the thesis's Table 3.1, the rotation-aware rate, and libapriltag 3.4.5's decode-table memory."""

from __future__ import annotations

import math
import time

import pytest

from deckmark.errors import DeckmarkError
from deckmark.families import theory
from deckmark.families.registry import load_family

# Nicholson 2022, Table 3.1 (thesis text line ~555): false positive rate in percent per
# maximum bits corrected k, printed as the apriltag-generation tooling prints it (%.8f).
TABLE_3_1 = {
    "48h12": (48, 42211, ["0.0000001", "0.00000073", "0.00001765", "0.00027703", "0.00319502", "0.02887335"]),
    "24h13": (24, 2, ["0.00001192", "0.00029802", "0.00358820", "0.02771616", "0.15438795", "0.66107512",
                      "2.26558447"]),
}


@pytest.mark.parametrize("family", list(TABLE_3_1))
def test_table_3_1_every_cell(family):
    nbits, ncodes, printed = TABLE_3_1[family]
    for k, text in enumerate(printed):
        pct = 100 * theory.false_positive_rate(nbits, ncodes, k)
        if family == "48h12" and k == 0:
            # The thesis prints 0.0000001; the rate is 1.4996e-8 %, which %.8f prints as
            # 0.00000001: the thesis rounded it up at 7 decimals (ARCHITECTURE.md).
            assert f"{pct:.8f}" == "0.00000001"
            assert math.ceil(pct * 1e7) / 1e7 == float(text)
            continue
        assert f"{pct:.8f}" == text, (family, k)


def test_table_has_k_up_to_half_h():
    # the tooling (and the thesis) list k = 0 .. (h-1)//2
    assert len(TABLE_3_1["48h12"][2]) == (12 - 1) // 2 + 1
    assert len(TABLE_3_1["24h13"][2]) == (13 - 1) // 2 + 1


def test_real_families_give_the_same_numbers():
    assert load_family("tagCustom48h12").ncodes == 42211
    assert load_family("tagCustom24h13").ncodes == 2


@pytest.mark.parametrize("name,k", [("tag16h5", 0), ("tag16h5", 1), ("tag16h5", 2), ("tagCustom24h13", 2),
                                    ("tagCustom24h13", 4)])
def test_rotation_aware_rate_is_bounded_by_four_times(name, k):
    fam = load_family(name)
    exact = theory.false_positive_rate_exact(fam, k)
    single = theory.false_positive_rate(fam.nbits, fam.ncodes, k)
    four = theory.false_positive_rate(fam.nbits, fam.ncodes, k, rotations=4)
    assert four == pytest.approx(4 * single)
    assert single < exact <= four
    if k <= 2:
        # the balls around the 4 rotations barely overlap when k is small against h
        assert exact > 0.9 * four


def test_tag16h5_k0_exact_count_is_120_words():
    # 30 codes, 4 distinct rotations each (h = 5 forces it): 120 of 65536 words decode.
    fam = load_family("tag16h5")
    assert theory.false_positive_rate_exact(fam, 0) == 120 / 65536


def test_decode_table_formula_is_libapriltag_3_4_5():
    # capacity = n(1 + b + b(b-1) + b(b-1)(b-2)) up to k; 3 entries of 16 bytes per slot
    t = theory.decode_table(587, 36, 2)
    assert t.capacity == 587 * (1 + 36 + 36 * 35) and t.nentries == 3 * t.capacity
    assert t.table_bytes == 36_544_272 and t.status == "ok"
    assert t.entries_inserted == 587 * (1 + 36 + math.comb(36, 2))


def test_thesis_4_code_subset_is_432_kib_at_k2():
    # Nicholson 2022, section 3.6: four codes loaded, "memory usage of 432 Kb" (bits corrected 2).
    t = theory.decode_table(4, 48, 2)
    assert t.table_bytes == 442_560
    assert round(t.table_bytes / 1024) == 432


def test_limits_of_the_library():
    # more than 3 bits: refused (the k=3 table is allocated, the family gets none)
    t = theory.decode_table(30, 16, 4)
    assert t.status == "refused_k_above_3" and t.table_bytes == theory.decode_table(30, 16, 3).table_bytes
    # tagCustom48h12 at k=3: the 32-bit capacity wraps and the table is too small
    t = theory.decode_table(42211, 48, 3)
    assert t.status == "hangs_table_too_small"
    assert t.capacity == 182_817_795 and t.entries_inserted == 42211 * 18473 > t.nentries
    # tagCustom48h12 at k=2: 4.67 GB, the table the thesis avoided with a 4-code subset
    assert theory.decode_table(42211, 48, 2).table_bytes == 4_670_225_040
    # tagStandard52h13 at k=3: wraps negative, calloc fails
    fam52 = load_family("tagStandard52h13")
    assert theory.decode_table(fam52.ncodes, 52, 3).status == "calloc_fails"


@pytest.mark.parametrize("spec,k", [("tag36h11", 1), ("tag36h11", 2), ("tagCustom48h12[0-3]", 2),
                                    ("tagCustom48h12[0-3]", 3), ("tag16h5", 3)])
def test_measured_growth_matches_formula(spec, k):
    fam = load_family(spec)
    pred = theory.decode_table(fam.ncodes, fam.nbits, k)
    m = theory.measure_decode_table(fam, k)
    assert m["has_table"]
    # resident memory grows by whole 4 KiB pages, and small blocks come from the heap
    assert abs(m["rss_growth_bytes"] - pred.table_bytes) <= 0.02 * pred.table_bytes + 16384


def test_measured_refusal_above_three_bits():
    fam = load_family("tag16h5")
    m = theory.measure_decode_table(fam, 4)
    assert m["has_table"] is False
    assert m["rss_growth_bytes"] >= 0.9 * theory.decode_table(30, 16, 3).table_bytes


def test_measure_refuses_gigabytes():
    with pytest.raises(DeckmarkError, match="GB"):
        theory.measure_decode_table(load_family("tagCustom48h12"), 2)
    with pytest.raises(DeckmarkError, match="hangs"):
        theory.measure_decode_table(load_family("tagCustom48h12"), 3, limit_bytes=10**11)


def test_bad_bits_corrected():
    with pytest.raises(DeckmarkError, match="bits_corrected"):
        theory.false_positive_rate(48, 10, -1)
    with pytest.raises(DeckmarkError, match="bits_corrected"):
        theory.decode_table(10, 48, -2)


def test_cli_theory(capsys):
    from deckmark.cli import main

    assert main(["families", "theory", "tagCustom48h12[0-3]", "-k", "2"]) == 0
    out = capsys.readouterr().out
    assert "0.443" in out and "ok" in out
    assert main(["families", "theory", "tagCustom48h12", "--no-measure"]) == 0
    out = capsys.readouterr().out
    assert "hangs_table_too_small" in out and "4670.225" in out


def test_wrapped_capacity_really_hangs_the_library():
    # 40488 codes of 48 bits at k = 3: the unsigned 32-bit capacity wraps to 40232, so the
    # library allocates 1.9 MB for 748 million entries and its insertion loop never ends.
    # The codes need not be a good family for this: the table does not look at distances.
    import subprocess

    import numpy as np

    from deckmark.families.family import Family
    from deckmark.families.layout import parse_layout

    layout = parse_layout(load_family("tagCustom48h12").layout.name)
    rng = np.random.default_rng(0)
    codes = np.unique(rng.integers(0, 1 << 48, 41000, dtype=np.uint64))[:40488]
    fam = Family(name="wrap48", layout=layout, h=1, codes=codes, ids=np.arange(codes.size))
    pred = theory.decode_table(fam.ncodes, 48, 3)
    assert pred.status == "hangs_table_too_small" and pred.table_bytes == 1_931_136
    with pytest.raises(DeckmarkError, match="hangs"):
        theory.measure_decode_table(fam, 3)
    # the same codes at k = 1 build a table at once (child start-up included, well under the 6 s)
    t0 = time.perf_counter()
    assert theory.measure_decode_table(fam, 1)["has_table"]
    assert time.perf_counter() - t0 < 6
    with pytest.raises(subprocess.TimeoutExpired):
        theory.measure_decode_table(fam, 3, refuse_hang=False, timeout_s=6)


def test_decode_table_bytes_agrees_with_the_library_model_where_it_does_not_wrap():
    from deckmark.families.theory import decode_table, decode_table_bytes
    # thesis section 3.6: 4 codes at 2 bits corrected load "432 Kb"
    assert decode_table_bytes(4, 48, 2) == 442_560
    for ncodes, nbits, k in [(587, 36, 2), (42211, 48, 1), (42211, 48, 2), (2115, 41, 3), (30, 16, 5)]:
        table = decode_table(ncodes, nbits, k)
        if table.status in ("ok", "refused_k_above_3"):
            assert decode_table_bytes(ncodes, nbits, k) == table.table_bytes
