"""The cost model's arithmetic and input checks (no emulation: runs without qemu)."""

import numpy as np
import pytest

from deckmark.bench.armcost.budget import (ADDRESS_SPACE_BYTES, DEFAULT_BUDGET, DEFAULT_IPC, Budget, calibrate_ipc,
                                           emulated_time_s, parse_budget)
from deckmark.bench.armcost.cost import summarize
from deckmark.bench.armcost.driver import (DRIVER_FIELDS, HOST_ONLY_FIELDS, Segment, as_config, driver_args,
                                           driver_key, not_counted, write_family_text, write_pgm)
from deckmark.bench.armcost.schedule import schedule_phase, split_threads
from deckmark.bench.armcost.thesis import recursive_array_image
from deckmark.families.theory import decode_table_bytes
from deckmark.errors import DeckmarkError


def test_budget_default_is_the_thesis_camera():
    b = DEFAULT_BUDGET
    # Nicholson 2022 sec. 3.3: 48 Hz, 256 MB, quad-core Cortex-A7 at 1.35 GHz
    assert (b.rate_hz, b.memory_mb, b.clock_hz, b.cores) == (48.0, 256.0, 1.35e9, 4)
    assert b.ipc == DEFAULT_IPC


def test_parse_budget_items_and_units():
    b = parse_budget("30hz,128mb")
    assert (b.rate_hz, b.memory_mb, b.clock_hz) == (30.0, 128.0, 1.35e9)
    b = parse_budget("1.2ghz, 2cores, 0.7ipc, 1gb")
    assert (b.clock_hz, b.cores, b.ipc, b.memory_mb, b.rate_hz) == (1.2e9, 2, 0.7, 1024.0, 48.0)
    assert parse_budget("1350mhz").clock_hz == pytest.approx(1.35e9)


@pytest.mark.parametrize("text", ["48", "48 parsecs", "", "48hz,30hz", "1.5cores", "-3hz", "0mb"])
def test_parse_budget_rejects(text):
    with pytest.raises(DeckmarkError) as err:
        parse_budget(text)
    assert "--budget" in str(err.value)


def test_decode_table_matches_the_thesis_and_the_library_formula():
    # The thesis (sec. 3.3): 4 codes of tagCustom48h12 at bits corrected 2 used 432 KB.
    # quick_decode_init: 3 x 4 x (1 + 48 + 48*47) entries of 16 bytes = 442,560 B = 432.2 KiB.
    assert decode_table_bytes(4, 48, 2) == 442_560
    assert decode_table_bytes(4, 48, 2) / 1024 == pytest.approx(432.2, abs=0.05)
    # The full family (42,211 codes) needs 4.67e9 bytes: more than a 32-bit address space.
    full = decode_table_bytes(42211, 48, 2)
    assert full == 3 * 42211 * 2305 * 16
    assert full > ADDRESS_SPACE_BYTES
    assert decode_table_bytes(42211, 48, 1) < ADDRESS_SPACE_BYTES
    assert decode_table_bytes(10, 36, 0) == 3 * 10 * 16


def test_schedule_phase_is_in_order_greedy():
    # worker 0 takes 5, worker 1 takes 3; worker 1 frees first and takes 4; then worker 0 takes 1
    assert schedule_phase([5, 3, 4, 1], 2) == [6, 7]
    assert schedule_phase([5, 3, 4, 1], 1) == [13]
    assert schedule_phase([], 3) == [0, 0, 0]
    # 7, 1, 9, 2 start on workers 0-3; the next 2 goes to worker 1 (free at 1), the 8 to worker 3 (free at 2)
    assert schedule_phase([7, 1, 9, 2, 2, 8], 4) == [7, 3, 9, 10]


def test_split_threads_critical_path():
    seg = Segment({0: 100}, phases=[[10, 10, 10, 10], [30]])
    per, crit = split_threads(seg, 1, cores=4)
    assert per == [100] and crit == 100
    per, crit = split_threads(seg, 2, cores=4)
    # serial 30; phase 1 on 2 workers: 20 each; phase 2: 30 on one worker
    assert per == [30, 50, 20] and crit == 30 + 20 + 30
    # more threads than cores: the work split as for 4 threads, but 2 run at once
    per, crit = split_threads(seg, 4, cores=2)
    assert per[0] == 30 and sum(per) == 100 and crit == 30 + 20 + 30


def test_time_and_calibration_are_inverse():
    b = Budget(ipc=0.8, clock_hz=1.0e9)
    t = emulated_time_s(20_000_000, b)
    assert t == pytest.approx(0.025)
    assert calibrate_ipc(20_000_000, 1 / t, 1.0e9) == pytest.approx(0.8)
    with pytest.raises(DeckmarkError):
        calibrate_ipc(1e6, 0.0)


@pytest.mark.parametrize("config,field", [
    ({"family": "tag36h11", "quad_decimate": 0.5}, "quad_decimate"),     # the bench config's own checks
    ({"family": "tag36h11", "decimate": 2.0}, "decimate"),               # the removed copy's names: unknown
    ({"family": "tag36h11", "bits_corrected": 4}, "bits_corrected"),     # libapriltag corrects at most 3
    ({"detector": "aruco", "family": "DICT_4X4_50"}, "detector"),        # not in the ARM build
    ({"detector": "charuco", "family": "DICT_4X4_50"}, "detector"),
    ("tag36h11", "config"),
])
def test_as_config_refuses_what_the_arm_build_cannot_run(config, field):
    with pytest.raises(DeckmarkError) as err:
        as_config(config)
    assert err.value.field == field


def test_driver_args_carry_every_libapriltag_field_exactly():
    from dataclasses import fields

    from deckmark.bench.detect import DetectorConfig
    # every field of the bench's config is either given to the driver or handled on purpose
    handled = set(DRIVER_FIELDS) | set(HOST_ONLY_FIELDS)
    assert {f.name for f in fields(DetectorConfig)} - handled == set()
    config = DetectorConfig(family="tag36h11", quad_decimate=1.5, quad_sigma=0.8, refine_edges=False,
                            decode_sharpening=0.1, nthreads=3, bits_corrected=1, min_cluster_pixels=17,
                            max_nmaxima=4, critical_angle_deg=25.0, max_line_fit_mse=0.3,
                            min_white_black_diff=40, deglitch=True)
    args = driver_args(config)
    options = dict(zip(args[::2], args[1::2]))
    assert len(options) == len(DRIVER_FIELDS)
    assert options == {"-d": "1.5", "-s": "0.8", "-r": "0", "-k": "0.1", "-t": "3", "-b": "1", "-c": "17",
                       "-n": "4", "-a": "25.0", "-e": "0.3", "-w": "40", "-g": "1"}
    # the angle reaches the driver as the same double (repr round-trips), in degrees; the
    # driver converts it as the host does (armcost_driver.c, option -a)
    assert float(options["-a"]) == config.critical_angle_deg
    # the cache key sees every field that changes the run, and not the host-only ones
    key = driver_key(config)
    for name in DRIVER_FIELDS:
        assert key != driver_key(config.replace(**{name: not getattr(config, name)
                                                             if isinstance(getattr(config, name), bool)
                                                             else getattr(config, name) + 1}))
    assert key == driver_key(config.replace(corner_refinement="edges"))
    assert not_counted(config) == ""
    assert "host Python" in not_counted(config.replace(corner_refinement="edges"))


def test_family_text_format(tmp_path):
    from deckmark.families.registry import load_family
    fam = load_family("tag36h11[3,7]")
    path = tmp_path / "f.txt"
    write_family_text(fam, path)
    lines = path.read_text().splitlines()
    head = lines[0].split()
    assert head[0] == "DMFAM1" and head[2:] == ["2", "36", "11", "8", "10", "0"]
    assert [int(v) for v in lines[1].split()] == list(fam.layout.bit_x)
    assert [int(c, 16) for c in lines[3:]] == [int(c) for c in fam.codes]


def test_recursive_array_image_is_detected_by_the_host_library():
    import apriltag
    img = recursive_array_image()
    # maxhamming 0: the full family's table at 2 bits would take the host 4.7 GB
    assert img.shape == (480, 640) and img.dtype == np.uint8
    found = {d["id"]: d for d in apriltag.apriltag("tagCustom48h12", maxhamming=0).detect(img)}
    # outer tag 460 px wide (46 px a cell); the nested one fills its 2-cell hole: 92 px wide,
    # i.e. its 6-cell border square spans 6/10 of that. Levels 2 and 3 (18 px, 4 px) are too small.
    assert set(found) == {0, 1}
    c0, c1 = found[0]["lb-rb-rt-lt"], found[1]["lb-rb-rt-lt"]
    assert np.ptp(c0[:, 0]) == pytest.approx(460 * 6 / 10, abs=1.0)
    assert np.ptp(c1[:, 0]) == pytest.approx(92 * 6 / 10, abs=1.0)
    assert np.allclose(found[0]["center"], found[1]["center"], atol=1.0)


def test_summarize_needs_every_frame_to_fit():
    base = {"family": "f", "config_id": "c1", "quad_decimate": 2.0, "nthreads": 1, "bits_corrected": 2,
            "budget_hz": 48.0, "budget_mb": 256.0}
    recs = [{**base, "emulated_fps": 60.0, "peak_rss_mb": 10.0, "fits_budget": True, "reason": ""},
            {**base, "emulated_fps": 40.0, "peak_rss_mb": 12.0, "fits_budget": False, "reason": "slow"},
            {**base, "config_id": "c2", "nthreads": 2, "emulated_fps": 90.0, "peak_rss_mb": 12.0, "fits_budget": True, "reason": ""}]
    one, two = summarize(recs)
    assert one["nframes"] == 2 and one["fits_budget"] is False and one["reason"] == "slow"
    assert one["emulated_fps_min"] == 40.0 and one["margin_hz"] == -8.0 and one["emulated_fps_median"] == 50.0
    assert one["peak_rss_mb_max"] == 12.0 and one["margin_mb"] == 244.0
    assert two["nthreads"] == 2 and two["fits_budget"] is True and two["margin_hz"] == 42.0


def test_cli_refuses_bad_options_before_any_work(tmp_path, capsys):
    # checked before the ARM build or the emulation runs (so it needs neither)
    from deckmark.cli import main
    image = tmp_path / "f.pgm"
    write_pgm(image, np.full((60, 80), 128, np.uint8))
    cases = [
        (["armcost", str(image), "--family", "tag36h11", "--csv", str(tmp_path)], "'--csv'", "folder"),
        (["armcost", "calibrate", str(image), "--family", "tag36h11", "--measured-hz", "0"], "'--measured-hz'",
         "positive frame rate"),
        (["armcost", str(image), "--family", "tag36h11", "--critical-angle-deg", "100"], "'--critical-angle-deg'",
         "0 to 90 degrees"),
        (["armcost", str(image), "--family", "tag36h11", "--ipc", "-1"], "--ipc, field 'ipc'", "positive number"),
        (["armcost", "thesis", "--cores", "0"], "--cores, field 'cores'", "whole number >= 1"),
    ]
    for args, where, words in cases:
        assert main(args) == 2, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and where in err[0] and words in err[0], (args, err)


def test_every_cli_option_is_explained():
    import click
    from deckmark.bench.armcost.cli import cli
    for name, command in cli.commands.items():
        for param in command.params:
            # hidden options are the renamed flags, which only refuse themselves
            if isinstance(param, click.Option) and "--help" not in param.opts and not param.hidden:
                assert param.help and len(param.help) > 20, (name, param.opts)
