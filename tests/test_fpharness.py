"""The negatives harness (deckmark.bench.fpharness) with the real libapriltag and a real Mitsuba render.

Properties checked: variations and frames are deterministic per seed and change the image;
the quads the tables report are the detector's own counter summed over the frames used; a
detector shared by several (family, bits) pairings reports per pairing exactly what each
would alone (libapriltag's overlap removal hides nothing); a true code drawn into clutter is
detected at bits_corrected 0 and a random-cell panel that happens to be a code is redrawn;
intervals are exact Clopper-Pearson; an interrupted run (stopped on purpose, or killed)
resumes to the table of an uninterrupted one; bad input is one error line.

Images are 320x240 (or smaller), targets a few thousand quads, so the file runs in well under
a minute on two cores.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from deckmark import stats
from deckmark.bench.detect.registry import detector_class
from deckmark.bench.fpharness import clutter, harness, plan, stream, tables
from deckmark.bench.fpharness.variations import ImageVariation
from deckmark.cli import main
from deckmark.families.registry import load_family

ROOT = Path(__file__).resolve().parents[1]
SMALL = dict(width_px=320, height_px=240, rendered_frames=0, workers=1, progress=False)
AprilTag = detector_class("apriltag")


def small_config(**kw) -> plan.HarnessConfig:
    args = {**SMALL, "families": ("tag16h5", "tag36h11"), "bits": (0, 2), "quads": 3000, "frames_per_chunk": 4, **kw}
    return plan.HarnessConfig(**args)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """One uninterrupted small run (tag16h5 at 2 bits makes false positives; tag36h11 is a second quad group)."""
    out = tmp_path_factory.mktemp("fp-reference")
    return harness.run(small_config(), out), out


# --------------------------------------------------------------------------- variations and frames

def test_variations_are_deterministic_per_seed_and_change_the_image():
    src, _ = clutter.text_clutter(np.random.default_rng(1), 160, 120)
    a = ImageVariation.draw(np.random.default_rng(5), 160, 120, 160, 120)
    b = ImageVariation.draw(np.random.default_rng(5), 160, 120, 160, 120)
    c = ImageVariation.draw(np.random.default_rng(6), 160, 120, 160, 120)
    assert np.array_equal(a.homography, b.homography) and a.as_row() == b.as_row()
    assert np.array_equal(a.apply(src), b.apply(src))
    assert not np.array_equal(a.apply(src), c.apply(src))
    assert not np.array_equal(a.apply(src), src)
    assert a.apply(src).dtype == np.uint8 and a.apply(src).shape == (120, 160)
    # each photometric part alone changes the pixels; none changes them where it is off
    ident = ImageVariation.identity(160, 120)
    assert np.array_equal(ident.apply(src), src)
    for change in ({"gamma": 1.7}, {"blur_sigma_px": 1.0}, {"noise_sigma_dn": 4.0}):
        varied = ImageVariation(np.eye(3), 160, 120, **change).apply(src)
        assert not np.array_equal(varied, src), change


def test_stream_frames_depend_only_on_the_seed_and_index():
    spec = stream.StreamSpec(seed=11, width_px=160, height_px=120, families=("tag36h11",))
    img3, row3 = stream.frame(spec, 3)
    again, row_again = stream.frame(spec, 3)
    assert np.array_equal(img3, again) and row3 == row_again
    assert not np.array_equal(img3, stream.frame(spec, 4)[0])
    other = stream.StreamSpec(seed=12, width_px=160, height_px=120, families=("tag36h11",))
    assert not np.array_equal(img3, stream.frame(other, 3)[0])
    kinds = {stream.frame(spec, j)[1]["source_kind"] for j in range(40)}
    assert kinds == {"panels", "checkerboard", "text", "glint"}   # no rendered source given, none drawn
    assert spec.key() == stream.StreamSpec(seed=11, width_px=160, height_px=120, families=("tag36h11",)).key()
    assert spec.key() != other.key()


def test_rendered_negative_frames_are_rendered_once_and_varied(tmp_path):
    cfg = small_config(rendered_frames=1, render_size=(160, 120), spp=2, families=("tag36h11",), bits=(0,))
    sources, manifest = harness.prepare_sources(cfg, tmp_path)
    assert len(sources) + len(manifest["dropped"]) == 1
    assert len(sources) == 1   # a sea-and-deck frame at 160x120 holds no exact code of tag36h11
    png = Path(sources[0].png_path)
    mtime = png.stat().st_mtime_ns
    again, _ = harness.prepare_sources(cfg, tmp_path)
    assert again == sources and png.stat().st_mtime_ns == mtime   # the manifest is read, nothing re-rendered
    spec = stream.StreamSpec(seed=2, width_px=160, height_px=120, rendered=sources, mix=(("rendered", 1.0),))
    img, row = stream.frame(spec, 0)
    assert row["source_kind"] == "rendered" and row["source_detail"] == sources[0].frame_id
    assert img.shape == (120, 160) and not np.array_equal(img, stream.rendered_image(str(png)))


# --------------------------------------------------------------------------- true codes and code panels

def _paste(canvas: np.ndarray, tag: np.ndarray, x: int, y: int) -> None:
    canvas[y:y + tag.shape[0], x:x + tag.shape[1]] = tag


def test_a_true_code_drawn_into_clutter_is_detected_at_bits_corrected_0():
    from deckmark.markers.draw import tag_image

    clutter_img, _ = clutter.glint_water(np.random.default_rng(4), 480, 360)
    tags = {"tag36h11": 7, "tagStandard41h12": 100, "tagCustom24h13": 1}
    x = 20
    for fam, tag_id in tags.items():
        img = tag_image(fam, tag_id, 10, margin_cells=2)
        _paste(clutter_img, img, x, 100)
        x += img.shape[1] + 20
    groups: dict[str, list] = {}
    for f in tags:
        groups.setdefault(plan.quad_group(load_family(f), 2.0).name, []).extend((f"p-{f}-{k}", f, k) for k in (0, 1))
    assert len(groups) == 2   # tagStandard41h12 and tagCustom24h13 share one detector
    spec = harness.PassSpec("pass-test", stream.StreamSpec(seed=0), 1, plan.DetectorSettings(), 2 ** 31,
                            tuple((g, tuple(m)) for g, m in groups.items()), "/nonexistent")
    detectors, aliases = harness.build_detectors(spec)
    try:
        found = {}
        for _, det in detectors:
            for d in det.detect(clutter_img):
                pkey, fam, k = aliases[d.family]
                found.setdefault((fam, k), []).append((d.id, d.hamming))
    finally:
        for _, det in detectors:
            det.close()
    for fam, tag_id in tags.items():
        for k in (0, 1):
            assert (tag_id, 0) in found.get((fam, k), []), (fam, k, found)


def test_random_cell_panels_that_are_codes_are_redrawn_and_would_have_been_detected():
    # tag16h5: 30 codes of 16 bits, 120 rotated codes, so 1 panel in 546 is a code by chance
    cat = {p.name: p for p in clutter.panel_catalogue()}
    panel = cat["tag16h5"]
    assert panel.layout.string == load_family("tag16h5").layout.string and panel.excluded.size == 120
    rows = cols = 40

    def sheet(exclude: bool):
        return clutter.panel_sheet(np.random.default_rng(2022), panel, rows, cols, margin_cells=1, exclude=exclude)

    clean, info = sheet(True)
    raw, raw_info = sheet(False)
    is_code = clutter.is_excluded(raw_info["words"], panel.excluded)
    assert info["panels_redrawn"] == int(is_code.sum()) >= 1
    assert not clutter.is_excluded(info["words"], panel.excluded).any()
    assert np.array_equal(info["words"][~is_code], raw_info["words"][~is_code])   # only the code panels change

    # drawn crisp (6 px a cell), the code panels of the raw sheet decode at hamming 0 where they are
    px = 6
    pitch = (panel.layout.total_width + 2) * px
    fam = load_family("tag16h5")
    with AprilTag([fam], bits_corrected=0) as det:
        def centres(cells):
            img = np.kron(cells, np.ones((px, px), np.uint8)) * 255
            return {(int(d.center_px[1] // pitch), int(d.center_px[0] // pitch)) for d in det.detect(img)
                    if d.hamming == 0}

        expected = {divmod(int(i), cols) for i in np.flatnonzero(is_code)}
        assert expected <= centres(raw)
        assert not (expected & centres(clean))


# --------------------------------------------------------------------------- sharing the quad search

def test_a_shared_detector_reports_per_pairing_what_each_pairing_alone_reports():
    # tag16h5 and tag25h9 share a quad group at quad_decimate 2 (widths 6 and 7 both give 3 px)
    f16, f25 = load_family("tag16h5"), load_family("tag25h9")
    assert plan.quad_group(f16, 2.0) == plan.quad_group(f25, 2.0)
    pairings = [(f16, 0), (f16, 1), (f16, 2), (f25, 1)]
    aliases = [harness._alias(f, i) for i, (f, _) in enumerate(pairings)]
    spec = stream.StreamSpec(seed=5, width_px=320, height_px=240, families=("tag16h5",),
                             mix=(("panels", 1.0), ("text", 0.3)))
    images = [stream.frame(spec, j)[0] for j in range(12)]
    alone = [AprilTag([f], bits_corrected=k) for f, k in pairings]
    shared = AprilTag(aliases, bits_corrected=[k for _, k in pairings])
    try:
        total = 0
        for img in images:
            res = shared.detect(img)
            for i, det in enumerate(alone):
                own = det.detect(img)
                assert own.nquads == res.nquads
                mine = sorted((d.id, d.hamming, round(float(d.center_px[0]), 3), round(float(d.center_px[1]), 3))
                              for d in res if d.family == aliases[i].name)
                theirs = sorted((d.id, d.hamming, round(float(d.center_px[0]), 3), round(float(d.center_px[1]), 3))
                                for d in own)
                assert mine == theirs
                total += len(theirs)
        assert total > 0   # the comparison saw false positives to compare
    finally:
        shared.close()
        for d in alone:
            d.close()


def test_families_of_different_quad_groups_do_not_share_a_quad_search():
    # tag36h11's 8-cell border gives 4 px at quad_decimate 2, tag16h5's 6 cells 3 px: mixed in one
    # detector the smaller minimum admits quads tag36h11 alone would never see
    f36, f16 = load_family("tag36h11"), load_family("tag16h5")
    assert plan.quad_group(f36, 2.0) != plan.quad_group(f16, 2.0)
    assert plan.quad_group(f36, 2.0) == plan.QuadGroup(False, 4)
    assert plan.quad_group(f16, 2.0) == plan.QuadGroup(False, 3)
    spec = stream.StreamSpec(seed=8, width_px=320, height_px=240, mix=(("panels", 1.0),))
    with AprilTag([f36], bits_corrected=0) as one, AprilTag([f36, f16], bits_corrected=0) as mixed:
        counts = [(one.detect(img).nquads, mixed.detect(img).nquads)
                  for img in (stream.frame(spec, j)[0] for j in range(10))]
    assert all(m >= o for o, m in counts) and any(m > o for o, m in counts)


def test_passes_fit_the_memory_budget_and_unrunnable_pairings_are_reported():
    cfg = plan.HarnessConfig(workers=1, rendered_frames=0, progress=False)
    pairings = plan.load_pairings(cfg)
    budget = int(cfg.max_decode_table_mb * plan.MIB)
    passes, not_run = plan.plan_passes(pairings, cfg.detector, budget, "run-test")
    left = {(n.pairing.name, n.pairing.bits_corrected): n.status for n in not_run}
    assert left == {("tagStandard41h12", 3): "not run", ("tagCustom48h12", 2): "not run",
                    ("tagCustom48h12", 3): "cannot run"}
    placed = [(p.name, p.bits_corrected) for ps in passes for p in ps.pairings]
    assert sorted(placed) == sorted({(p.name, p.bits_corrected) for p in pairings} - set(left))
    assert len(passes) == 1 and passes[0].decode_table_bytes <= budget
    groups = {g.name: {p.name for p in ps} for g, ps in passes[0].groups}
    assert groups == {"normal-border-w4": {"tag36h11"},
                      "reversed-border-w3": {"tagStandard41h12", "tagCustom48h12", "tagCustom48h12[0,1,2,3]",
                                             "tagCustom24h13"}}
    big, left_big = plan.plan_passes(pairings, cfg.detector, 6400 * plan.MIB, "run-test")
    assert [(n.pairing.name, n.pairing.bits_corrected) for n in left_big] == [("tagCustom48h12", 3)]
    assert all(p.decode_table_bytes <= 6400 * plan.MIB for p in big) and len(big) == 2


# --------------------------------------------------------------------------- counts and intervals

def test_quads_are_the_detectors_counter_summed_and_false_positives_every_detection(reference):
    result, _ = reference
    rates = result.tables["fp_rates"].set_index(["family", "bits_corrected"])
    frames = result.tables["fp_frames"]
    spec = stream.StreamSpec(seed=plan.DEFAULT_SEED, width_px=320, height_px=240, families=("tag16h5", "tag36h11"))
    for fam_name in ("tag16h5", "tag36h11"):
        fam = load_family(fam_name)
        group = plan.quad_group(fam, 2.0).name
        used = frames[frames["quad_group"] == group]["frame_index"].tolist()
        assert used == list(range(len(used)))
        for k in (0, 2):
            row = rates.loc[(fam_name, k)]
            with AprilTag([fam], bits_corrected=k) as det:
                results = [det.detect(stream.frame(spec, j)[0]) for j in used]
            assert int(row["quads"]) == sum(r.nquads for r in results) == int(
                frames[frames["quad_group"] == group]["quads"].sum())
            assert int(row["quads"]) >= 3000 and int(row["frames"]) == len(used)
            assert int(row["false_positives"]) == sum(len(r) for r in results)
    assert int(rates.loc[("tag16h5", 2), "false_positives"]) > 0
    dets = result.tables["fp_detections"]
    assert len(dets[(dets["family"] == "tag16h5") & (dets["bits_corrected"] == 2)]) == int(
        rates.loc[("tag16h5", 2), "false_positives"])
    # the split by source adds up to the totals
    by_source = result.tables["fp_by_source"].groupby(["family", "bits_corrected"])[
        ["frames", "quads", "false_positives"]].sum()
    for col in ("frames", "quads", "false_positives"):
        assert (by_source[col] == rates[col].astype(int)).all()


def test_rate_intervals_are_exact_clopper_pearson(reference):
    result, _ = reference
    rates = result.tables["fp_rates"]
    assert (rates["status"] == "measured").all()
    for r in rates.itertuples():
        k, n = int(r.false_positives), int(r.quads)
        lo, hi = stats.clopper_pearson(k, n)
        ci = sps.binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
        assert (r.fp_per_quad_lo, r.fp_per_quad_hi) == (lo, hi)
        assert r.fp_per_quad_lo == pytest.approx(ci.low, rel=1e-9, abs=1e-15)
        assert r.fp_per_quad_hi == pytest.approx(ci.high, rel=1e-9)
        # the detector's theory: exact for tag16h5 (16 bits), the 4-rotation bound for tag36h11 (36 bits)
        assert r.theory_reference == ("exact" if r.family == "tag16h5" else "4rot")
        ref = r.theory_fp_per_quad_exact if r.theory_reference == "exact" else r.theory_fp_per_quad_4rot
        expect = "agrees" if lo <= ref <= hi else ("measured above theory" if ref < lo else "measured below theory")
        assert r.verdict == expect
    # tag16h5 at 2 bits on random-cell panels: random words decode often; theory is not small
    assert rates.set_index(["family", "bits_corrected"]).loc[("tag16h5", 2), "theory_fp_per_quad_4rot"] > 0.2


# --------------------------------------------------------------------------- resuming

def test_a_run_stopped_after_some_chunks_resumes_to_the_uninterrupted_table(reference, tmp_path):
    result, _ = reference
    first = harness.run(small_config(), tmp_path, stop_after_chunks=2)
    assert not first.complete and first.chunks_computed == 2
    assert set(first.tables["fp_rates"]["status"]) == {"incomplete"}
    second = harness.run(small_config(), tmp_path)
    assert second.complete and second.chunks_computed > 0
    pd.testing.assert_frame_equal(second.tables["fp_rates"], result.tables["fp_rates"])
    pd.testing.assert_frame_equal(second.tables["fp_frames"], result.tables["fp_frames"])
    # with two workers the chunks come back in another order: the same table
    two = harness.run(small_config(workers=2), tmp_path / "two")
    pd.testing.assert_frame_equal(two.tables["fp_rates"], result.tables["fp_rates"])


def test_a_killed_run_resumes_and_a_finished_run_reprints_the_same_table(tmp_path, capsys):
    args = ["falsepos", "-o", str(tmp_path / "killed"), "--quads", "8000", "--families", "tag36h11", "--bits", "0",
            "--image-size", "320x240", "--frames-per-chunk", "2", "--workers", "1", "--rendered-frames", "0",
            "--no-progress"]
    proc = subprocess.Popen([sys.executable, "-m", "deckmark", *args], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    chunks = tmp_path / "killed" / "chunks"
    try:
        deadline = time.monotonic() + 60
        while len(list(chunks.glob("*/pass-*/chunk-*.json"))) < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, "the run finished before it could be killed"
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    written = len(list(chunks.glob("*/pass-*/chunk-*.json")))
    assert written >= 2 and not (tmp_path / "killed" / "fp_rates.csv").exists()

    assert main(args) == 0
    resumed = capsys.readouterr()
    assert main([*args[:2], str(tmp_path / "fresh"), *args[3:]]) == 0
    fresh = capsys.readouterr()
    assert resumed.out == fresh.out
    assert pd.read_csv(tmp_path / "killed" / "fp_rates.csv").equals(pd.read_csv(tmp_path / "fresh" / "fp_rates.csv"))
    n_resumed = int(resumed.err.split("chunks computed")[0].split()[-1])
    n_fresh = int(fresh.err.split("chunks computed")[0].split()[-1])
    assert n_resumed <= n_fresh - written + 1   # the resumed run skipped what the killed one wrote

    assert main([*args, "--resume"]) == 0
    again = capsys.readouterr()
    assert again.out == fresh.out and again.err.strip().startswith("0 chunks computed")


# --------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("extra, names", [
    (["--families", "tag36h11,tagNoSuchFamily"], ["--families", "tagNoSuchFamily"]),
    (["--bits", "0,4"], ["--bits", "4 is outside 0-3"]),
    (["--bits", "-1"], ["--bits", "outside 0-3"]),
    (["--quads", "0"], ["--quads", "positive"]),
    (["--quads", "-5"], ["--quads", "positive"]),
    (["--quads", "lots"], ["--quads", "whole number"]),
    (["--image-size", "640"], ["--image-size", "WIDTHxHEIGHT"]),
])
def test_bad_input_is_one_clear_error_line(tmp_path, capsys, extra, names):
    out = tmp_path / "out"
    assert main(["falsepos", "-o", str(out), "--rendered-frames", "0", "--no-progress", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
    for name in names:
        assert name in err[0]
    assert not out.exists()


def test_resume_refuses_a_folder_without_this_run(tmp_path, capsys):
    assert main(["falsepos", "-o", str(tmp_path / "empty"), "--resume", "--rendered-frames", "0", "--no-progress",
                 "--families", "tag36h11", "--bits", "0", "--quads", "100"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--resume" in err[0]


def test_the_text_table_names_settings_and_pairings_that_cannot_run(reference):
    result, _ = reference
    text = tables.format_table(result.tables["fp_rates"], small_config())
    assert "quad_decimate 2" in text and "refine_edges on" in text and "1 thread(s) per detector" in text
    cfg = plan.HarnessConfig(families=("tagCustom48h12",), bits=(3,), **SMALL)
    pairing = plan.load_pairings(cfg)[0]
    why = plan.feasibility(pairing, 2 ** 31)
    assert why.status == "cannot run" and "never returns" in why.reason
    rates = tables.tables(cfg, [pairing], [], [why], plan.Records())["fp_rates"]
    assert rates.loc[0, "status"] == "cannot run" and pd.isna(rates.loc[0, "quads"])
    assert "tagCustom48h12  3" in tables.format_table(rates, cfg) and "cannot run: " in tables.format_table(rates, cfg)
