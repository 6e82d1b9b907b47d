"""The ARM build under qemu-arm: detections equal the host library's, counts are exact.

Skipped (with the install line) where qemu-user or the armhf cross-compiler is missing;
scripts/setup.d/30-armcost.sh installs them. Images are small (<= 320x240, decimate 2) so
the whole file runs in well under a minute on two cores.
"""

import json
import shutil
import tempfile

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from deckmark.bench.armcost import toolchain
from deckmark.bench.armcost.budget import DEFAULT_IPC, parse_budget
from deckmark.bench.armcost.cost import frame_costs, summarize
from deckmark.bench.armcost.driver import callgrind_instructions, run_driver, write_pgm
from deckmark.bench.armcost.thesis import THESIS_CONFIG, THESIS_FULL_FAMILY, recursive_array_image
from deckmark.bench.armcost.toolchain import APRILTAG_VERSION, CORTEX_A7_FLAGS, cache_dir, find_tools, source_dir
from deckmark.bench.detect import DetectorConfig, make_detector
from deckmark.bench.detect.apriltag import LIBAPRILTAG_PIXEL_OFFSET
from deckmark.errors import DeckmarkError, MissingToolError

try:
    find_tools()
    _MISSING = None
except MissingToolError as exc:
    _MISSING = str(exc)

pytestmark = pytest.mark.skipif(_MISSING is not None, reason=_MISSING or "")

_DICT = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)


def scene(width, height, ids, *, tag_px=80, seed=0, warp=0.0, noise=2.0):
    """White-margined tag36h11 tags on a grey canvas, optionally warped in perspective."""
    rng = np.random.default_rng(seed)
    img = np.full((height, width), 140, np.uint8)
    x = 10
    for tag_id in ids:
        tag = cv2.aruco.generateImageMarker(_DICT, tag_id, tag_px)
        pad = cv2.copyMakeBorder(tag, 8, 8, 8, 8, cv2.BORDER_CONSTANT, value=255)
        y = int(rng.integers(5, max(6, height - pad.shape[0] - 5)))
        if x + pad.shape[1] > width:
            break
        img[y:y + pad.shape[0], x:x + pad.shape[1]] = pad
        x += pad.shape[1] + 10
    if warp:
        h, w = img.shape
        src = np.float32([[0, 0], [w, 0], [w, h], [0, h]])
        dst = src + rng.uniform(-warp, warp, src.shape).astype(np.float32)
        img = cv2.warpPerspective(img, cv2.getPerspectiveTransform(src, dst), (w, h), borderValue=140)
    img = img.astype(float) + rng.normal(0, noise, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def build():
    return toolchain.build()


def test_build_is_the_host_version_with_the_stated_flags(build):
    assert build.flags == CORTEX_A7_FLAGS
    assert build.driver_tasks.is_file() and build.plugin.is_file()
    head = build.driver_tasks.read_bytes()[:20]
    assert head[:4] == b"\x7fELF" and head[4] == 1 and head[18] == 40   # 32-bit, EM_ARM
    from importlib.metadata import version
    from pathlib import Path
    import apriltag
    assert version("apriltag-python") == APRILTAG_VERSION
    assert (Path(apriltag.__file__).parent / f"libapriltag.so.{APRILTAG_VERSION}").exists()
    assert "3.4.5" in (source_dir() / "CMakeLists.txt").read_text()
    # a second build() reuses the folder
    assert toolchain.build().dir == build.dir


@pytest.mark.parametrize("seed,warp", [(0, 0.0), (1, 12.0), (2, 20.0)])
def test_arm_detections_equal_the_host_library(build, seed, warp):
    import apriltag
    images = [scene(320, 240, [3, 7, 11], seed=seed, warp=warp), scene(200, 150, [42], tag_px=60, seed=seed)]
    run = run_driver(images, DetectorConfig(family="tag36h11", quad_decimate=2, bits_corrected=1))
    assert run.status == "ok"
    host = apriltag.apriltag("tag36h11", maxhamming=1, decimate=2, threads=1)
    for image, arm in zip(images, run.detections):
        want = sorted(host.detect(image), key=lambda d: d["id"])
        got = sorted(arm, key=lambda d: d["id"])
        assert [d["id"] for d in got] == [d["id"] for d in want]
        assert len(got) >= 1
        for g, w in zip(got, want):
            assert g["hamming"] == w["hamming"]
            # the binding's 'lb-rb-rt-lt' is libapriltag's p[0..3], the order the driver prints
            assert np.abs(g["corners"] - w["lb-rb-rt-lt"]).max() < 1e-3
            assert np.abs(np.array(g["center"]) - w["center"]).max() < 1e-3


def test_counts_identical_across_runs(build):
    images = [scene(240, 180, [5, 9], seed=3, warp=8.0)]
    for nthreads in (1, 3):
        config = DetectorConfig(family="tag36h11", quad_decimate=2, nthreads=nthreads, bits_corrected=1)
        a = run_driver(images, config)
        b = run_driver(images, config)
        assert a.setup.per_vcpu == b.setup.per_vcpu
        assert [s.per_vcpu for s in a.frames] == [s.per_vcpu for s in b.frames]
        assert [s.phases for s in a.frames] == [s.phases for s in b.frames]
        assert a.frames[0].total > 100_000
        # the tasks build runs every task in one guest thread
        assert list(a.frames[0].per_vcpu) == [0]
        assert sum(map(len, a.frames[0].phases)) >= 4
        # the plugin's two counting modes (inline add, per-thread callback) agree exactly, and
        # the memory cap (an argument of a different length) does not move the counts
        c = run_driver(images, config, per_vcpu=True, memory_mb=1000.125)
        assert [s.per_vcpu for s in c.frames] == [s.per_vcpu for s in a.frames]
        assert [s.phases for s in c.frames] == [s.phases for s in a.frames]


def test_counts_do_not_depend_on_the_callers_environment_or_folders(build, monkeypatch, tmp_path):
    # The guest's glibc allocates for LD_LIBRARY_PATH when it starts, which moved every later
    # heap block and with them the count (importing cv2 sets it: 903 instructions more on the
    # thesis frame); before the driver ran in an environment of its own, each value below gave
    # another count (up to 1,200 of 8.1 M instructions, and heap peaks hundreds of bytes apart).
    images = [scene(240, 180, [5, 9], seed=4)]
    config = DetectorConfig(family="tag36h11", quad_decimate=2, bits_corrected=1)
    a = run_driver(images, config)
    deep = tmp_path / ("a-much-longer-folder-name" * 4)
    deep.mkdir()
    monkeypatch.setenv("TMPDIR", str(deep))
    monkeypatch.setattr(tempfile, "tempdir", None)  # tempfile reads TMPDIR again
    for value in ("/nowhere/xxxx", "/nowhere/" + "x" * 333):
        monkeypatch.setenv("LD_LIBRARY_PATH", value)
        b = run_driver(images, config)
        assert tempfile.gettempdir() == str(deep)
        assert (a.setup.total, [f.total for f in a.frames], a.heap_peak_bytes) == \
            (b.setup.total, [f.total for f in b.frames], b.heap_peak_bytes), value


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(width=st.integers(96, 160), seed=st.integers(0, 1000))
def test_counts_grow_with_size_and_fall_with_decimation(build, width, seed):
    # The same picture at 1x, 2x and 3x its width: per-pixel stages grow with the area (4x,
    # 9x). Steps much smaller than 2x can be swamped by content-dependent quad and decode work
    # (seen: 1.5x wider gave 0.1% fewer instructions at decimate 2).
    small = scene(width, width * 3 // 4, [1], tag_px=40, seed=seed)
    sizes = [small]
    for k in (2, 3):
        w = width * k
        sizes.append(cv2.resize(small, (w, w * 3 // 4), interpolation=cv2.INTER_LINEAR))
    counts = {}
    for dec in (1.0, 2.0):
        # the first frame of a run also sets the detector up (workerpool, buffers): a warm-up
        run = run_driver([small, *sizes], DetectorConfig(family="tag36h11", quad_decimate=dec,
                                                                 bits_corrected=0))
        counts[dec] = [s.total for s in run.frames[1:]]
    for dec, c in counts.items():
        assert c[0] < c[1] < c[2], (dec, c)
        # area grows 9x; per-quad decoding is a fixed part, so less than that
        assert c[2] > 1.5 * c[0], (dec, c)
    # decimation 2 runs quad finding on a quarter of the pixels
    for k in range(3):
        assert counts[2.0][k] < counts[1.0][k] * 0.8


def test_threads_split_is_measured_and_matches_a_real_threaded_run(build):
    image = scene(320, 240, [2, 4, 6], seed=5)
    records = {n: frame_costs([image], DetectorConfig(family="tag36h11", nthreads=n, bits_corrected=1))[0]
               for n in (1, 2, 4)}
    assert len(records[1]["instructions_per_thread"]) == 1
    assert len(records[4]["instructions_per_thread"]) == 5
    crit = [records[n]["instructions_critical"] for n in (1, 2, 4)]
    assert crit[0] > crit[1] > crit[2]
    # not a perfect split: the serial part and uneven tasks keep 4 threads above a quarter
    assert crit[2] > crit[0] / 4
    for n in (1, 2, 4):
        r = records[n]
        assert sum(r["instructions_per_thread"]) == r["instructions_total"]
        assert r["emulated_fps"] == pytest.approx(1.35e9 * DEFAULT_IPC / r["instructions_critical"])
    # the library's own pthread pool: same total work within 3% (locking adds a little)
    real = run_driver([image], DetectorConfig(family="tag36h11", nthreads=4, bits_corrected=1), threads="real")
    assert len(real.frames[0].per_vcpu) == 5      # main thread + 4 workers
    assert real.frames[0].total == pytest.approx(records[4]["instructions_total"], rel=0.03)


def test_subset_family_text_keeps_original_ids(build):
    image = scene(320, 240, [3, 7, 11], seed=6)
    run = run_driver([image], DetectorConfig(family="tag36h11[7,11]", bits_corrected=1))
    assert sorted(d["id"] for d in run.detections[0]) == [7, 11]
    assert run.family_name.startswith("tag36h11")


def test_thesis_subset_fits_and_full_family_does_not(build):
    # the 4-code subset on the thesis's recursive array, one frame; decode table 432 KB (thesis sec. 3.3)
    image = recursive_array_image()
    rec = frame_costs([image], THESIS_CONFIG.replace(nthreads=4))[0]
    assert rec["detected_ids"] == [0, 1]
    assert rec["decode_table_mb"] * 1024 == pytest.approx(432.2, abs=0.1)
    assert 0.4 < rec["peak_rss_mb"] < 16
    assert rec["emulated_fps"] > 0 and rec["fits_budget"] == (rec["emulated_fps"] >= 48)
    # the full 42,211-code family at 2 bits: reported, not run, not crashed
    full = frame_costs([image], THESIS_CONFIG.replace(family=THESIS_FULL_FAMILY, nthreads=4))[0]
    assert full["fits_budget"] is False
    assert "32-bit" in full["reason"] and full["decode_table_mb"] > 4096


def test_table_beyond_the_memory_budget_fails_cleanly(build):
    # tag36h11 at 2 bits needs a 34.9 MB table: a 16 MB camera cannot allocate it
    image = scene(160, 120, [1], tag_px=50)
    budget = parse_budget("48hz,16mb")
    config = DetectorConfig(family="tag36h11", bits_corrected=2)
    rec = frame_costs([image], config, budget, use_cache=False)[0]
    assert rec["fits_budget"] is False and "could not be allocated within 16 MB" in rec["reason"]
    ok = frame_costs([image], config, use_cache=False)[0]
    assert ok["fits_budget"] and 34 < ok["peak_rss_mb"] < 256 and ok["detected_ids"] == [1]


def test_results_are_cached_by_content(build):
    image = scene(160, 120, [8], tag_px=50, seed=9)
    config = DetectorConfig(family="tag36h11", bits_corrected=0)
    first = frame_costs([image], config)
    files = set((cache_dir() / "results").glob("*.json"))
    again = frame_costs([image.copy()], config)
    assert set((cache_dir() / "results").glob("*.json")) == files
    assert [r["instructions_critical"] for r in again] == [r["instructions_critical"] for r in first]
    # another budget rate reuses the counts; the verdict follows the budget
    strict = frame_costs([image], config, parse_budget("100000hz"))
    assert strict[0]["instructions_critical"] == first[0]["instructions_critical"]
    assert strict[0]["fits_budget"] is False and "below the 100000 Hz" in strict[0]["reason"]


def test_a_damaged_cache_entry_is_redone_not_trusted(build, capfd, monkeypatch, tmp_path):
    from deckmark.bench.armcost import cost

    monkeypatch.setattr(cost, "cache_dir", lambda: tmp_path)  # results in a folder of this test's own
    image = scene(160, 120, [5], tag_px=50, seed=11)
    config = DetectorConfig(family="tag36h11", bits_corrected=1)
    first = frame_costs([image], config)
    (entry,) = (tmp_path / "results").glob("*.json")
    sealed = json.loads(entry.read_text())
    # a count changed inside an entry that still parses: its seal no longer matches
    sealed["content"]["setup"] = (sealed["content"]["setup"] or 0) + 1
    entry.write_text(json.dumps(sealed))
    capfd.readouterr()
    again = frame_costs([image], config)
    assert "failed its check" in capfd.readouterr().err
    assert [r["instructions_critical"] for r in again] == [r["instructions_critical"] for r in first]
    assert again[0]["setup_instructions"] == first[0]["setup_instructions"]
    entry.write_text(entry.read_text()[:40])  # cut short
    assert frame_costs([image], config)[0]["instructions_critical"] == first[0]["instructions_critical"]
    assert "failed its check" in capfd.readouterr().err


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed (apt-get install valgrind)")
def test_callgrind_x86_counts_agree_within_15_percent(build):
    images = [scene(240, 180, [3, 7], seed=11, warp=6.0)]
    config = DetectorConfig(family="tag36h11", bits_corrected=1)
    arm = run_driver(images, config, threads="real").frames[0].total
    x86 = callgrind_instructions(images, config)
    assert x86 == pytest.approx(arm, rel=0.15)


def test_bad_inputs_say_what_was_expected(build, tmp_path):
    good = scene(100, 80, [1], tag_px=40)
    tag36 = {"family": "tag36h11"}   # a mapping of DetectorConfig fields serves as well
    with pytest.raises(DeckmarkError, match="uint8"):
        frame_costs([good.astype(np.float32)], tag36)
    with pytest.raises(DeckmarkError, match="grayscale"):
        frame_costs([np.zeros((50, 60, 3), np.uint8)], tag36)
    bad = tmp_path / "frame.jpg"
    bad.write_bytes(b"not an image")
    with pytest.raises(DeckmarkError, match="pgm"):
        frame_costs([bad], tag36)
    broken = tmp_path / "frame.pgm"
    broken.write_bytes(b"garbage")
    with pytest.raises(DeckmarkError, match="readable"):
        frame_costs([broken], tag36)
    with pytest.raises(DeckmarkError, match="unknown family"):
        frame_costs([good], {"family": "tag99h99"})
    from deckmark.families.family import Family
    from deckmark.families.registry import load_family
    layout = load_family("tag36h11").layout
    huge = Family(name="huge36", layout=layout, h=1, codes=np.arange(70000, dtype=np.uint64), ids=None)
    with pytest.raises(DeckmarkError, match="at most 65535"):
        run_driver([good], DetectorConfig(family="huge36"), family=huge)
    with pytest.raises(DeckmarkError, match="the same family"):
        run_driver([good], DetectorConfig(family="tag36h11"), family=huge)
    with pytest.raises(DeckmarkError, match="too small for quad_decimate"):
        run_driver([good[:12]], DetectorConfig(family="tag36h11", quad_decimate=4))
    with pytest.raises(DeckmarkError, match="timeout_s|longer than"):
        run_driver([good], DetectorConfig(family="tag36h11"), timeout_s=0.001)


def test_missing_tools_say_what_to_install(monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(MissingToolError, match="apt-get install qemu-user gcc-arm-linux-gnueabihf"):
        toolchain.build()


def test_cli_runs_and_reports_bad_input_in_one_line(build, tmp_path):
    from deckmark.cli import main
    path = tmp_path / "f.pgm"
    write_pgm(path, scene(160, 120, [4], tag_px=50))
    assert main(["armcost", str(path), "--family", "tag36h11", "--quad-decimate", "2", "--nthreads", "1",
                 "--nthreads", "2", "--bits-corrected", "1", "--budget", "48hz,256mb",
                 "--csv", str(tmp_path / "out.csv")]) == 0
    import pandas as pd
    table = pd.read_csv(tmp_path / "out.csv")
    assert list(table["nthreads"]) == [1, 2] and table["fits_budget"].all()
    assert main(["armcost", str(path), "--family", "tag36h11", "--budget", "fast"]) == 2
    assert main(["armcost", str(tmp_path / "missing.pgm"), "--family", "tag36h11"]) == 2


def test_generated_family_is_built_at_run_time(build):
    # tagCustom24h13 (generated by deckmark, not in libapriltag): handed to the driver as text
    from deckmark.families.registry import load_family
    try:
        fam = load_family("tagCustom24h13")
    except DeckmarkError as exc:
        pytest.skip(f"tagCustom24h13 not available: {exc}")
    image = recursive_array_image(fam, width_px=320, height_px=240, outer_px=230)
    run = run_driver([image], DetectorConfig(family=fam.name, bits_corrected=2), family=fam)
    # two levels: the outer tag and the one filling its 1-cell hole (1/7 of its width)
    assert sorted(d["id"] for d in run.detections[0]) == [int(i) for i in fam.ids[:2]]


def two_contrast_scene(seed=0):
    """A full-contrast tag36h11 id 3 and a faint id 7 (grey levels 110 and 150: 40 apart)."""
    rng = np.random.default_rng(seed)
    img = np.full((180, 320), 128.0)
    for x, tag_id, dark, light in ((10, 3, 0.0, 255.0), (170, 7, 110.0, 150.0)):
        tag = np.pad(cv2.aruco.generateImageMarker(_DICT, tag_id, 80) / 255.0, 8, constant_values=1.0)
        img[30:30 + tag.shape[0], x:x + tag.shape[1]] = dark + (light - dark) * tag
    img += rng.normal(0, 2.0, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def host_detect(config, image):
    with make_detector(config) as det:
        return det.detect(image)


@pytest.mark.parametrize("changes", [
    {"min_white_black_diff": 60},                       # drops the faint tag: the host finds id 3 only
    {"max_line_fit_mse": 0.05, "critical_angle_deg": 68.75, "deglitch": True},  # fewer quads, same tags
    {"min_cluster_pixels": 2000, "max_nmaxima": 4},     # every cluster too small: nothing found
])
def test_arm_driver_runs_the_host_configuration_field_for_field(build, changes):
    image = two_contrast_scene()
    default = DetectorConfig(family="tag36h11", bits_corrected=1)
    config = default.replace(**changes)
    base, host = host_detect(default, image), host_detect(config, image)
    # the setting changes what the host detector does (else this test could not fail)
    assert ([d.id for d in host], host.nquads) != ([d.id for d in base], base.nquads)
    arm = run_driver([image], config)
    assert arm.nquads == [host.nquads]
    got = sorted(arm.detections[0], key=lambda d: d["id"])
    want = sorted(host.detections, key=lambda d: d.id)
    assert [d["id"] for d in got] == [d.id for d in want]
    for g, w in zip(got, want):
        assert g["hamming"] == w.hamming
        # the driver prints libapriltag's coordinates; Detection records are OpenCV's (0.5 px lower)
        assert np.abs(g["corners"] - LIBAPRILTAG_PIXEL_OFFSET - w.corners_px).max() < 1e-3
        assert np.abs(np.array(g["center"]) - LIBAPRILTAG_PIXEL_OFFSET - w.center_px).max() < 1e-3
    # and the cost records follow: another cache entry, with the host's ids
    rec = frame_costs([image], config)[0]
    assert rec["detected_ids"] == sorted(d.id for d in want)
    assert rec["config_id"] == config.config_id and rec["min_white_black_diff"] == config.min_white_black_diff


def test_what_the_arm_build_cannot_run_is_refused_or_flagged(build):
    image = two_contrast_scene(seed=1)
    with pytest.raises(DeckmarkError) as err:
        frame_costs([image], DetectorConfig(detector="aruco", family="DICT_APRILTAG_36h11"))
    assert err.value.field == "detector" and "libapriltag" in err.value.message
    plain = DetectorConfig(family="tag36h11", bits_corrected=1)
    edges = plain.replace(corner_refinement="edges")
    a = frame_costs([image], plain)[0]
    b = frame_costs([image], edges)[0]
    # the refinement is host Python: the count is the detector's alone, and says so
    assert b["instructions_critical"] == a["instructions_critical"]
    assert a["not_counted"] == "" and a["reason"] == ""
    assert "corner_refinement 'edges'" in b["not_counted"] and b["not_counted"] in b["reason"]
    assert b["fits_budget"] == a["fits_budget"] and b["config_id"] != a["config_id"]
    s_plain, s_edges = summarize([a, b])
    assert s_edges["corner_refinement"] == "edges" and s_edges["not_counted"] == b["not_counted"]
    assert s_plain["not_counted"] == ""


def test_cli_takes_a_config_file_and_quad_threshold_options(build, tmp_path, capsys):
    from deckmark.cli import main
    import pandas as pd
    path = tmp_path / "f.pgm"
    write_pgm(path, two_contrast_scene(seed=2))
    cfg = tmp_path / "detector.yaml"
    cfg.write_text("family: tag36h11\nbits_corrected: 1\nmin_white_black_diff: 60\n")
    assert main(["armcost", str(path), "--config", str(cfg), "--csv", str(tmp_path / "a.csv")]) == 0
    assert main(["armcost", str(path), "--config", str(cfg), "--min-white-black-diff", "5",
                 "--csv", str(tmp_path / "b.csv")]) == 0
    a, b = pd.read_csv(tmp_path / "a.csv"), pd.read_csv(tmp_path / "b.csv")
    assert list(a["detected_ids"]) == ["[3]"] and list(b["detected_ids"]) == ["[3, 7]"]
    assert list(a["min_white_black_diff"]) == [60] and list(b["min_white_black_diff"]) == [5]
    capsys.readouterr()
    bad = tmp_path / "bad.yaml"
    bad.write_text("family: tag36h11\nquad_decimate: 0.5\n")
    assert main(["armcost", str(path), "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "quad_decimate" in err
    assert main(["armcost", str(path), "--family", "DICT_4X4_50", "--config", str(tmp_path / "none.yaml")]) == 2
