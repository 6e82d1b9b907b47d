"""The default detector is the thesis's, and decode tables beyond a fixed limit are refused."""

from __future__ import annotations

import numpy as np
import psutil
import pytest

from deckmark.bench.detect import apriltag as ad
from deckmark.errors import DeckmarkError
from deckmark.families.registry import load_family
from deckmark.bench.detect.apriltag import (DEFAULT_MAX_DECODE_TABLE_MB, MAX_DECODE_TABLE_ENV, check_config,
                                              decode_table_bytes, decode_table_limit_bytes, family_image)
from deckmark.bench.detect import DetectorConfig, make_detector

# tag36h11 at 1 bit: 3 * 16 * 587 * (1 + 36) bytes = 1,042,512 bytes = 0.994 MiB
TAG36H11_1BIT_BYTES = 3 * 16 * 587 * 37


@pytest.fixture(autouse=True)
def no_limit_from_the_environment(monkeypatch):
    monkeypatch.delenv(MAX_DECODE_TABLE_ENV, raising=False)


def test_default_is_the_thesis_configuration():
    # Nicholson 2022, section 3.6: only the four printed tagCustom48h12 codes were loaded
    # ("432 Kb"), maximum Hamming distance two.
    c = DetectorConfig()
    assert (c.detector, c.family, c.bits_corrected) == ("apriltag", "tagCustom48h12[0-3]", 2)
    fam = load_family("tagCustom48h12")
    img = np.full((200, 520), 255, np.uint8)
    for k, tag_id in enumerate([0, 1, 2, 3]):
        img[40:40 + 100, 20 + 125 * k:20 + 125 * k + 100] = np.kron(family_image(fam, tag_id), np.ones((10, 10), np.uint8))
    with make_detector(c) as det:
        assert det.decode_table_bytes == [442_560]
        found = sorted((d.family, d.id, d.hamming) for d in det.detect(img))
    assert found == [("tagCustom48h12", i, 0) for i in range(4)]
    assert 442_560 / 1024 == pytest.approx(432.2, abs=0.05)  # the thesis's 432 Kb, as KiB
    assert check_config(c) == 442_560


def test_full_family_at_two_bits_is_refused_with_size_and_formula_before_allocating():
    rss = psutil.Process().memory_info().rss
    with pytest.raises(DeckmarkError) as e:
        make_detector(DetectorConfig(family="tagCustom48h12"))
    msg = str(e.value)
    assert e.value.field == "bits_corrected"
    assert decode_table_bytes(42211, 48, 2) == 4_670_225_040
    for words in ("4454 MiB", "4.67 GB", "3 slots x 16 bytes x 42211 codes x (1 + 48 + 48*47) = 4670225040 bytes",
                  "limit of 1024 MiB", "max_decode_table_mb", MAX_DECODE_TABLE_ENV, "'tagCustom48h12[0-3]': 0.42 MiB"):
        assert words in msg, (words, msg)
    assert psutil.Process().memory_info().rss - rss < 64 * 2**20
    with pytest.raises(DeckmarkError, match="4454 MiB"):
        check_config(DetectorConfig(family="tagCustom48h12"))


def test_default_limit_is_a_fixed_gibibyte():
    assert DEFAULT_MAX_DECODE_TABLE_MB == 1024.0 and decode_table_limit_bytes() == 2**30
    assert decode_table_limit_bytes(0.5) == 2**19
    # the full family at 1 bit (99 MB) is under it, at 2 bits (4.67 GB) over it
    fam = load_family("tagCustom48h12")
    assert ad.check_bits_corrected(fam, 1) == decode_table_bytes(42211, 48, 1) == 3 * 16 * 42211 * 49
    with pytest.raises(DeckmarkError, match="decode table"):
        ad.check_bits_corrected(fam, 2)


def test_limit_from_the_config_field():
    with pytest.raises(DeckmarkError, match="limit of 0.50 MiB") as e:
        make_detector(DetectorConfig(family="tag36h11", bits_corrected=1, max_decode_table_mb=0.5))
    assert e.value.field == "bits_corrected" and str(TAG36H11_1BIT_BYTES) in str(e.value)
    with make_detector(DetectorConfig(family="tag36h11", bits_corrected=1, max_decode_table_mb=2)) as det:
        assert det.decode_table_bytes == [TAG36H11_1BIT_BYTES]
    with pytest.raises(DeckmarkError) as e:
        DetectorConfig(max_decode_table_mb=0)
    assert e.value.field == "max_decode_table_mb"
    with pytest.raises(DeckmarkError) as e:
        DetectorConfig(max_decode_table_mb="lots")
    assert e.value.field == "max_decode_table_mb"


def test_limit_from_the_environment(monkeypatch):
    monkeypatch.setenv(MAX_DECODE_TABLE_ENV, "0.5")
    assert decode_table_limit_bytes() == 2**19
    with pytest.raises(DeckmarkError, match="decode table"):
        make_detector(DetectorConfig(family="tag36h11", bits_corrected=1))
    # the config's own field wins over the environment
    with make_detector(DetectorConfig(family="tag36h11", bits_corrected=1, max_decode_table_mb=2.0)) as det:
        assert det.decode_table_bytes == [TAG36H11_1BIT_BYTES]
    for bad in ("lots", "-3", "0", "nan"):
        monkeypatch.setenv(MAX_DECODE_TABLE_ENV, bad)
        with pytest.raises(DeckmarkError) as e:
            make_detector(DetectorConfig(family="tag36h11", bits_corrected=1))
        assert e.value.source == "environment" and e.value.field == MAX_DECODE_TABLE_ENV


def test_limit_field_is_not_part_of_the_configuration_identity():
    a = DetectorConfig(family="tag36h11")
    b = a.replace(max_decode_table_mb=64)
    assert b.max_decode_table_mb == 64.0
    assert a == b and hash(a) == hash(b) and a.config_id == b.config_id
    # unset, it is not written: dicts (and hashes of them) from before the field are unchanged
    assert "max_decode_table_mb" not in a.to_dict()
    assert DetectorConfig.from_dict(b.to_dict()).max_decode_table_mb == 64.0
    assert b.replace(nthreads=2).max_decode_table_mb == 64.0


def test_check_config_refuses_what_the_detector_would():
    with pytest.raises(DeckmarkError, match="at most 3"):
        check_config(DetectorConfig(family="tag16h5", bits_corrected=4))
    with pytest.raises(DeckmarkError, match="not 'apriltag'"):
        check_config(DetectorConfig(detector="aruco", family="DICT_4X4_50"))
    with pytest.raises(DeckmarkError, match="unknown family"):
        check_config(DetectorConfig(family="tagNoSuch99h9"))
    assert check_config(DetectorConfig(family="tag36h11", bits_corrected=1)) == TAG36H11_1BIT_BYTES
